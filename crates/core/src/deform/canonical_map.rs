//! The exact map from a world point of the deformed scene back to the canonical (rest)
//! scene the radiance field was trained on.
//!
//! Geometry (sheet frame (s, t, n), [`SheetSpec`]): the rest mid-surface is
//! P(s, t) = world_point(s, t, r(s, t)) with r the rest offset, and the band
//! |c| ≤ `band_m` of points P(s, t) + c·n̂ (n̂ the sheet normal, c the offset along it)
//! moves rigidly along n̂ with its mid-surface point: canonical X = P(s, t) + c·n̂ maps to
//! world x = world_point(s, t, r + u) + c·n̂ = X + u(s, t), u constant across the band.
//!
//! Inverse: with (a, b, h) the sheet-frame coordinates of x, the material point solves the
//! in-plane equation (s, t) + w(s, t) = (a, b), w = r_in + u_in, then
//! c = h − r_n(s, t) − u_n(s, t) and X = x − u(s, t). The in-plane solve is Newton's method
//! safeguarded by the fixed-point iteration p ← (a, b) − w(p): whenever ‖∇w‖ ≤ L < 1 that
//! map is a contraction (Banach), so it converges from any start and each of its steps
//! shrinks the residual g(p) = p + w(p) − (a, b) by at least L (g(p − g) = w(p − g) − w(p)).
//! A Newton step is kept only when it shrinks the residual by max(L, ½) at least, so the
//! combined iteration converges at least linearly with rate max(L, ½), and quadratically
//! once Newton takes over; the error in (s, t) is at most ‖g‖/(1 − L). L is bounded per
//! field from its node differences ([`InPlaneConvergence`]); where the bound is ≥ 1 the
//! map may fold and the solve may fail: that is reported, per point
//! ([`SampleMap::Unresolved`]) and per field. Points converge to a residual of 1e-11 of the
//! sheet size; anything above [`RESIDUAL_TOLERANCE`] × size counts as unresolved.
//!
//! Classification of x, in this order: in the deformed band (material point within the
//! sheet grown by `band_m` on every edge, |c| ≤ band) → [`SampleMap::Fabric`]; else in the
//! rest band (the same test with u = 0) → [`SampleMap::Vacated`], empty space the fabric
//! left; else [`SampleMap::Static`], the rest of the scene, mapped by the identity. Beyond
//! the sheet's edges the field is clamped (constant, as [`DisplacementField`] samples it),
//! so the border strip moves with the edge it belongs to.
//!
//! Deformation gradient: F = ∂x/∂X = I + ∇u in the sheet frame (∂u/∂c = 0; with an in-plane
//! rest offset the material derivatives are chained through (I + ∇r_in)⁻¹), expressed in
//! world axes. View directions go to the canonical frame by the rotation of its polar
//! decomposition F = R S ([`super::polar`]), d_c = Rᵀ d; normals go to the world by F⁻ᵀ.

use glam::{DMat2, DMat3, DVec2, DVec3};
use selvedge_types::scene::{DisplacementField, FieldSample};

use super::rest_sheet::{check_finite, zero_sample, DeformError, InPlaneConvergence, RestSheet, SlopeBounds};

use super::polar::polar_decomposition;

/// Largest in-plane residual ‖(s, t) + w(s, t) − (a, b)‖ a mapped point may keep, as a
/// fraction of the sheet size max(width, height).
pub const RESIDUAL_TOLERANCE: f64 = 1e-6;
/// Residual the solve iterates down to, as a fraction of the sheet size.
const SOLVE_TOLERANCE: f64 = 1e-11;
/// Most iterations of the in-plane solve (the GPU renderer uses the same bound).
pub const MAX_ITERATIONS: u32 = 60;
/// Most halvings of a Newton step when neither it nor the fixed-point step helps.
pub const MAX_HALVINGS: u32 = 12;

/// A world point mapped onto the moving fabric band.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FabricPoint {
    /// Material coordinates (s, t) of the point's mid-surface point.
    pub material: [f64; 2],
    /// Offset c along the sheet normal from the mid-surface (|c| ≤ band).
    pub normal_offset: f64,
    /// u(s, t) in world axes: the canonical point is X = x − this.
    pub displacement_world: DVec3,
    /// F = ∂x/∂X in world axes.
    pub gradient: DMat3,
    /// In-plane residual of the solve, metres.
    pub residual_m: f64,
    /// Iterations the solve took.
    pub iterations: u32,
}

impl FabricPoint {
    /// The canonical point of world point `x`.
    pub fn canonical(&self, x: DVec3) -> DVec3 {
        x - self.displacement_world
    }

    /// The rotation R of F = R S (world axes); the identity where F is.
    pub fn rotation(&self) -> DMat3 {
        polar_decomposition(self.gradient).map_or(DMat3::IDENTITY, |p| p.rotation)
    }

    /// A world view direction carried into the canonical frame, d_c = Rᵀ d (unchanged,
    /// bit for bit, where F = I).
    pub fn view_to_canonical(&self, d: DVec3) -> DVec3 {
        if self.gradient == DMat3::IDENTITY {
            return d;
        }
        self.rotation().transpose() * d
    }

    /// A canonical surface normal carried to the world, normalize(F⁻ᵀ n)
    /// ([`crate::appearance::deformed_normal`]).
    pub fn normal_to_world(&self, n: DVec3) -> DVec3 {
        crate::appearance::deformed_normal(self.gradient, n)
    }
}

/// Where a world sample of the deformed scene comes from in the canonical scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SampleMap {
    /// On the moving band: evaluate the field at [`FabricPoint::canonical`].
    Fabric(FabricPoint),
    /// In the rest band the fabric has left: empty (density 0).
    Vacated,
    /// Outside both bands: the static rest of the scene, at the same point.
    Static,
    /// The in-plane solve did not reach [`RESIDUAL_TOLERANCE`] (only possible where the
    /// field is not a contraction) or the point is not finite: treated as empty.
    Unresolved,
}

/// The result of the in-plane solve at one point.
#[derive(Debug, Clone, Copy)]
struct InPlane {
    p: DVec2,
    rest: FieldSample,
    u: FieldSample,
    residual: f64,
    iterations: u32,
}

/// dL/d(node value) for every node of a [`DisplacementField`]'s grid, per component
/// (u_s, u_t, u_n; s varying fastest): what the photometric fit descends along.
#[derive(Debug, Clone, PartialEq)]
pub struct NodalGradient {
    /// Nodes along s.
    pub nx: usize,
    /// Nodes along t.
    pub ny: usize,
    /// One value per node for u_s, u_t and u_n.
    pub components: [Vec<f64>; 3],
}

impl NodalGradient {
    /// A zero gradient on `field`'s grid.
    pub fn zeros_like(field: &DisplacementField) -> Self {
        let n = field.nx() * field.ny();
        NodalGradient { nx: field.nx(), ny: field.ny(), components: [vec![0.0; n], vec![0.0; n], vec![0.0; n]] }
    }

    /// Adds `other` (same grid) into this one.
    pub fn add(&mut self, other: &NodalGradient) {
        for (a, b) in self.components.iter_mut().zip(&other.components) {
            for (x, y) in a.iter_mut().zip(b) {
                *x += y;
            }
        }
    }

    /// Multiplies every entry by `k`.
    pub fn scale(&mut self, k: f64) {
        self.components.iter_mut().flatten().for_each(|v| *v *= k);
    }
}

/// One deformation of a [`RestSheet`]: the world ↔ canonical map of its band.
#[derive(Debug, Clone)]
pub struct SheetDeformation<'a> {
    rest: &'a RestSheet,
    u: &'a DisplacementField,
    in_plane: bool,
    slopes: SlopeBounds,
    convergence: InPlaneConvergence,
    max_abs: f64,
}

impl<'a> SheetDeformation<'a> {
    /// The deformation of `rest` by `displacement` (sheet frame, spanning the sheet,
    /// finite; checked here); errors name `origin` (the field's file).
    pub(super) fn new(
        rest: &'a RestSheet,
        displacement: &'a DisplacementField,
        origin: &str,
    ) -> Result<Self, DeformError> {
        displacement.check_extent(rest.sheet.width_m, rest.sheet.height_m, origin)?;
        check_finite(displacement, origin)?;
        let u_slopes = SlopeBounds::of(displacement);
        let total = rest.rest_slopes.plus(&u_slopes);
        let l = total.in_plane_norm();
        let u_in_plane = displacement.u_s().iter().chain(displacement.u_t()).any(|v| *v != 0.0);
        Ok(SheetDeformation {
            rest,
            u: displacement,
            in_plane: u_in_plane || rest.rest_in_plane,
            slopes: total,
            convergence: InPlaneConvergence { lipschitz_bound: l, contraction: l < 1.0 },
            max_abs: displacement.max_abs(),
        })
    }

    /// The rest sheet.
    pub fn rest(&self) -> &'a RestSheet {
        self.rest
    }

    /// The displacement field.
    pub fn displacement(&self) -> &'a DisplacementField {
        self.u
    }

    /// Convergence guarantee of the in-plane solve for this field.
    pub fn convergence(&self) -> InPlaneConvergence {
        self.convergence
    }

    /// Largest |component| of the displacement.
    pub fn max_abs_displacement(&self) -> f64 {
        self.max_abs
    }

    /// World position of material point (s, t) at offset c along the normal, deformed.
    pub fn world_from_material(&self, s: f64, t: f64, c: f64) -> DVec3 {
        let r = self.rest.rest_sample(s, t).value;
        let u = self.u.sample(s, t);
        self.rest.frame.world_of(DVec3::new(s + r[0] + u[0], t + r[1] + u[1], r[2] + u[2] + c))
    }

    /// Rest offset (+ displacement when `with_u`) at p, and the in-plane part w and its
    /// Jacobian. The rest offset is only sampled when it has an in-plane part (otherwise
    /// the returned rest sample is zero: callers sample it once at the solution).
    #[inline]
    fn eval(&self, p: DVec2, with_u: bool) -> (FieldSample, FieldSample, DVec2, DMat2) {
        let rest = if self.rest.rest_in_plane { self.rest.rest_sample(p.x, p.y) } else { zero_sample() };
        let u = if with_u { self.u.sample_with_gradient(p.x, p.y) } else { zero_sample() };
        let w = DVec2::new(rest.value[0] + u.value[0], rest.value[1] + u.value[1]);
        let j = DMat2::from_cols(
            DVec2::new(rest.d_ds[0] + u.d_ds[0], rest.d_ds[1] + u.d_ds[1]),
            DVec2::new(rest.d_dt[0] + u.d_dt[0], rest.d_dt[1] + u.d_dt[1]),
        );
        (rest, u, w, j)
    }

    /// Solves (s, t) + w(s, t) = y (w = rest in-plane offset, plus u when `with_u`).
    fn solve_in_plane(&self, y: DVec2, with_u: bool) -> InPlane {
        let moves = if with_u { self.in_plane } else { self.rest.rest_in_plane };
        if !moves {
            let u = if with_u { self.u.sample_with_gradient(y.x, y.y) } else { zero_sample() };
            return InPlane { p: y, rest: self.rest.rest_sample(y.x, y.y), u, residual: 0.0, iterations: 0 };
        }
        let size = self.rest.size();
        let tol = SOLVE_TOLERANCE * size;
        let l = if with_u { self.convergence.lipschitz_bound } else { self.rest.rest_slopes.in_plane_norm() };
        let q = if l < 1.0 { l.max(0.5) } else { 1.0 };
        // Start from one fixed-point step off y (where w(y) = 0, y itself is the solution
        // and its evaluation is reused).
        let e0 = self.eval(y, with_u);
        let mut p = y - e0.2;
        let (mut rest, mut u, w, mut j) = if p == y { e0 } else { self.eval(p, with_u) };
        let mut g = p + w - y;
        let mut gn = g.length();
        let mut iterations = 1;
        while gn > tol && iterations < MAX_ITERATIONS && gn.is_finite() {
            iterations += 1;
            let jac = DMat2::IDENTITY + j;
            let det = jac.determinant();
            let newton = (det.is_finite() && det.abs() > 1e-300).then(|| -(jac.inverse() * g));
            let mut next = None;
            if let Some(step) = newton {
                let pn = p + step;
                let e = self.eval(pn, with_u);
                let g2 = pn + e.2 - y;
                if g2.length() <= q * gn && g2.length() < gn {
                    next = Some((pn, e, g2));
                }
            }
            if next.is_none() {
                // The contraction step p ← y − w(p) = p − g.
                let pf = p - g;
                let e = self.eval(pf, with_u);
                let g2 = pf + e.2 - y;
                if g2.length() < gn {
                    next = Some((pf, e, g2));
                }
            }
            if next.is_none() {
                if let Some(step) = newton {
                    let mut lambda = 0.5;
                    for _ in 0..MAX_HALVINGS {
                        let pd = p + step * lambda;
                        let e = self.eval(pd, with_u);
                        let g2 = pd + e.2 - y;
                        if g2.length() < gn {
                            next = Some((pd, e, g2));
                            break;
                        }
                        lambda *= 0.5;
                    }
                }
            }
            let Some((pn, e, g2)) = next else { break };
            p = pn;
            (rest, u, _, j) = e;
            g = g2;
            gn = g.length();
        }
        if !self.rest.rest_in_plane {
            rest = self.rest.rest_sample(p.x, p.y);
        }
        InPlane { p, rest, u, residual: if gn.is_finite() { gn } else { f64::INFINITY }, iterations }
    }

    /// Maps world point `x` (see the module docs for the classification).
    pub fn map_point(&self, x: DVec3) -> SampleMap {
        if !x.is_finite() {
            return SampleMap::Unresolved;
        }
        let sheet = &self.rest.sheet;
        let band = sheet.band_m;
        let ab = self.rest.frame.sheet_of(x);
        let y = DVec2::new(ab.x, ab.y);
        let sol = self.solve_in_plane(y, true);
        if sol.residual > RESIDUAL_TOLERANCE * self.rest.size() {
            return SampleMap::Unresolved;
        }
        let (s, t) = (sol.p.x, sol.p.y);
        if self.rest.inside(s, t) {
            let c = ab.z - sol.rest.value[2] - sol.u.value[2];
            if c.abs() <= band {
                return SampleMap::Fabric(self.fabric_point(&sol, c));
            }
        }
        let rest_sol = if self.rest.rest_in_plane {
            self.solve_in_plane(y, false)
        } else {
            // The rest sheet does not move in-plane: its material point is y itself.
            let rest = if sol.p == y { sol.rest } else { self.rest.rest_sample(y.x, y.y) };
            InPlane { p: y, rest, u: zero_sample(), residual: 0.0, iterations: 0 }
        };
        if rest_sol.residual <= RESIDUAL_TOLERANCE * self.rest.size()
            && self.rest.inside(rest_sol.p.x, rest_sol.p.y)
            && (ab.z - rest_sol.rest.value[2]).abs() <= band
        {
            return SampleMap::Vacated;
        }
        SampleMap::Static
    }

    /// F = ∂x/∂X in world axes at material point (s, t) (constant across the band): the
    /// forward map's gradient, which a renderer that draws the deformed sheet directly
    /// (the baked surface) uses as the inverse map's [`FabricPoint::gradient`].
    pub fn gradient_at(&self, s: f64, t: f64) -> DMat3 {
        let u = self.u.sample_with_gradient(s, t);
        let rest = if self.rest.rest_in_plane { self.rest.rest_sample(s, t) } else { zero_sample() };
        self.gradient_of(&u, &rest)
    }

    /// F in world axes from the displacement's and rest offset's samples at one point.
    fn gradient_of(&self, u: &FieldSample, rest: &FieldSample) -> DMat3 {
        let has_gradient = u.d_ds.iter().chain(&u.d_dt).any(|v| *v != 0.0);
        if has_gradient {
            // ∂u/∂(A, B) = ∂u/∂(s, t) · ∂(s, t)/∂(A, B), A, B the canonical in-plane
            // coordinates (s, t) + r_in(s, t).
            let du_ds = DVec3::from_array(u.d_ds);
            let du_dt = DVec3::from_array(u.d_dt);
            let (du_da, du_db) = if self.rest.rest_in_plane {
                let r = rest;
                let k =
                    DMat2::from_cols(DVec2::new(1.0 + r.d_ds[0], r.d_ds[1]), DVec2::new(r.d_dt[0], 1.0 + r.d_dt[1]))
                        .inverse();
                (du_ds * k.x_axis.x + du_dt * k.x_axis.y, du_ds * k.y_axis.x + du_dt * k.y_axis.y)
            } else {
                (du_ds, du_dt)
            };
            let f_sheet = DMat3::from_cols(DVec3::X + du_da, DVec3::Y + du_db, DVec3::Z);
            self.rest.frame.matrix_to_world(f_sheet)
        } else {
            DMat3::IDENTITY
        }
    }

    fn fabric_point(&self, sol: &InPlane, c: f64) -> FabricPoint {
        let u = &sol.u;
        let u_sheet = DVec3::from_array(u.value);
        let gradient = self.gradient_of(u, &sol.rest);
        let displacement_world = if u_sheet == DVec3::ZERO { DVec3::ZERO } else { self.rest.frame.q * u_sheet };
        FabricPoint {
            material: [sol.p.x, sol.p.y],
            normal_offset: c,
            displacement_world,
            gradient,
            residual_m: sol.residual,
            iterations: sol.iterations,
        }
    }

    /// Backward of one fabric sample (reverse mode): carries dL/dX (its canonical point,
    /// world axes), dL/dF (its deformation gradient, world axes) and dL/dn (the rest normal
    /// at its material point, world axes) back to the displacement's node values, added
    /// to `grad`. Everything the sample's forward pass read from u is differentiated:
    /// X = x − u(p), F = I + ∇u·K with K = (I + ∇r_in)⁻¹, the rest normal at p, and the
    /// material point p itself, which moves with the in-plane field by implicit
    /// differentiation of p + w(p) = y: (I + ∇w) δp = −δu_in(p). Within a cell the
    /// bilinear ∇u and ∇r change along p only through their mixed derivative.
    pub fn fabric_backward(
        &self,
        point: &FabricPoint,
        d_canonical: DVec3,
        d_gradient: DMat3,
        d_rest_normal: DVec3,
        grad: &mut NodalGradient,
    ) {
        let [s, t] = point.material;
        let q = self.rest.frame.q;
        let qt = q.transpose();
        let g_x = qt * d_canonical;
        let g_f = qt * d_gradient * q;
        let stencil = self.u.stencil(s, t);
        let comp = |c: usize, w: &[f64; 4]| stencil.apply(w, self.u.component(c));
        let du_ds = DVec3::new(comp(0, &stencil.d_ds), comp(1, &stencil.d_ds), comp(2, &stencil.d_ds));
        let du_dt = DVec3::new(comp(0, &stencil.d_dt), comp(1, &stencil.d_dt), comp(2, &stencil.d_dt));
        let u_st = DVec3::new(comp(0, &stencil.d_dsdt), comp(1, &stencil.d_dsdt), comp(2, &stencil.d_dsdt));
        let rest = self.rest.rest_sample(s, t);
        let rest_stencil = self.rest.rest_offset().map(|r| (r, r.stencil(s, t)));
        let r_st = rest_stencil.as_ref().map_or(DVec3::ZERO, |(r, st)| {
            DVec3::new(st.apply(&st.d_dsdt, r.u_s()), st.apply(&st.d_dsdt, r.u_t()), st.apply(&st.d_dsdt, r.u_n()))
        });
        // F's columns for s and t: ∂u/∂(A, B) = [∂u/∂s ∂u/∂t] K.
        let k = if self.rest.rest_in_plane {
            DMat2::from_cols(DVec2::new(1.0 + rest.d_ds[0], rest.d_ds[1]), DVec2::new(rest.d_dt[0], 1.0 + rest.d_dt[1]))
                .inverse()
        } else {
            DMat2::IDENTITY
        };
        let (h_a, h_b) = (g_f.x_axis, g_f.y_axis);
        let d_du_ds = h_a * k.x_axis.x + h_b * k.y_axis.x;
        let d_du_dt = h_a * k.x_axis.y + h_b * k.y_axis.y;
        // dL/d(∇r): through K (in-plane rows only) and through the rest normal.
        let mut d_dr_ds = DVec3::ZERO;
        let mut d_dr_dt = DVec3::ZERO;
        if self.rest.rest_in_plane {
            let d_k = DMat2::from_cols(
                DVec2::new(h_a.dot(du_ds), h_a.dot(du_dt)),
                DVec2::new(h_b.dot(du_ds), h_b.dot(du_dt)),
            );
            let d_j = -(k.transpose() * d_k * k.transpose());
            d_dr_ds += DVec3::new(d_j.x_axis.x, d_j.x_axis.y, 0.0);
            d_dr_dt += DVec3::new(d_j.y_axis.x, d_j.y_axis.y, 0.0);
        }
        let ps = DVec3::new(1.0 + rest.d_ds[0], rest.d_ds[1], rest.d_ds[2]);
        let pt = DVec3::new(rest.d_dt[0], 1.0 + rest.d_dt[1], rest.d_dt[2]);
        let m = ps.cross(pt);
        let ml = m.length();
        if ml > 0.0 && ml.is_finite() && d_rest_normal != DVec3::ZERO {
            let n = m / ml;
            let g_n = qt * d_rest_normal;
            let g_m = (g_n - n * n.dot(g_n)) / ml;
            d_dr_ds += pt.cross(g_m);
            d_dr_dt += g_m.cross(ps);
        }
        // dL/dp: X = x − u(p), and ∇u(p), ∇r(p) through their mixed derivatives.
        let d_p = DVec2::new(
            -du_ds.dot(g_x) + d_du_dt.dot(u_st) + d_dr_dt.dot(r_st),
            -du_dt.dot(g_x) + d_du_ds.dot(u_st) + d_dr_ds.dot(r_st),
        );
        // (I + ∇w) δp = −δu_in(p).
        let a = DMat2::from_cols(
            DVec2::new(1.0 + rest.d_ds[0] + du_ds.x, rest.d_ds[1] + du_ds.y),
            DVec2::new(rest.d_dt[0] + du_dt.x, 1.0 + rest.d_dt[1] + du_dt.y),
        );
        let det = a.determinant();
        let via_p = if det.is_finite() && det.abs() > 1e-300 { -(a.transpose().inverse() * d_p) } else { DVec2::ZERO };
        let d_value = DVec3::new(-g_x.x + via_p.x, -g_x.y + via_p.y, -g_x.z);
        for (node, ((w, ws), wt)) in
            stencil.nodes.iter().zip(stencil.weight.iter().zip(&stencil.d_ds).zip(&stencil.d_dt))
        {
            for c in 0..3 {
                grad.components[c][*node] += w * d_value[c] + ws * d_du_ds[c] + wt * d_du_dt[c];
            }
        }
    }

    /// Visits world boxes (min, max corners) that together cover the deformed band and the
    /// rest band, each from one patch of material coordinates no larger than `patch_m`
    /// on a side. Conservative: the field's value over a patch is bounded by its value at
    /// the patch centre ± the slope bounds × the half-size.
    pub fn cover_bands(&self, patch_m: f64, mut visit: impl FnMut(DVec3, DVec3)) {
        let sheet = &self.rest.sheet;
        let m = self.rest.edge_margin();
        let band = sheet.band_m;
        let (w, h) = (sheet.width_m + 2.0 * m, sheet.height_m + 2.0 * m);
        let patch = if patch_m.is_finite() && patch_m > 0.0 { patch_m } else { w.max(h) };
        let ns = ((w / patch).ceil() as usize).clamp(1, 4096);
        let nt = ((h / patch).ceil() as usize).clamp(1, 4096);
        let (hs, ht) = (0.5 * w / ns as f64, 0.5 * h / nt as f64);
        let rest_slopes = self.rest.rest_slopes;
        for jt in 0..nt {
            let tc = -m + (2 * jt + 1) as f64 * ht;
            for is in 0..ns {
                let sc = -m + (2 * is + 1) as f64 * hs;
                let r = self.rest.rest_sample(sc, tc).value;
                let u = self.u.sample(sc, tc);
                for (off, sl) in [(r, rest_slopes), (std::array::from_fn(|c| r[c] + u[c]), self.slopes)] {
                    let (wmin, wmax) = self.patch_box([sc, tc], [hs, ht], off, &sl, band);
                    visit(wmin, wmax);
                }
            }
        }
    }

    /// World box (min, max corners) of the band over the material patch `centre` ±
    /// `half`, whose sheet-frame offset at the centre is `off` and varies by at most
    /// `slopes` × the half-size: the 8 corners of that sheet-frame box, carried to the
    /// world.
    fn patch_box(
        &self,
        centre: [f64; 2],
        half: [f64; 2],
        off: [f64; 3],
        slopes: &SlopeBounds,
        band: f64,
    ) -> (DVec3, DVec3) {
        let ([sc, tc], [hs, ht]) = (centre, half);
        let rho: [f64; 3] = std::array::from_fn(|c| slopes.d_ds[c] * hs + slopes.d_dt[c] * ht);
        let lo = DVec3::new(sc - hs + off[0] - rho[0], tc - ht + off[1] - rho[1], off[2] - rho[2] - band);
        let hi = DVec3::new(sc + hs + off[0] + rho[0], tc + ht + off[1] + rho[1], off[2] + rho[2] + band);
        let (mut wmin, mut wmax) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for k in 0..8 {
            let p = DVec3::new(
                if k & 1 == 0 { lo.x } else { hi.x },
                if k & 2 == 0 { lo.y } else { hi.y },
                if k & 4 == 0 { lo.z } else { hi.z },
            );
            let q = self.rest.frame.world_of(p);
            wmin = wmin.min(q);
            wmax = wmax.max(q);
        }
        (wmin, wmax)
    }

    /// A conservative world box (min, max corners) of the moving band over material
    /// `region` under this deformation: every world point whose material point lies in
    /// the region and whose normal offset is within the band lies inside, so a ray cache
    /// re-marches every ray that may see the changed fabric (union it with the box under
    /// the previous deformation: the fabric's old and new places). Like
    /// [`cover_bands`](Self::cover_bands), the region is cut into patches (about 1 cm,
    /// at most 64 × 64) bounded by the field at the patch centre ± slope bounds ×
    /// half-size, ± the band; the union is padded by `pad_m`. The region is first grown
    /// by one node spacing of the field (a changed node moves the bilinear field up to a
    /// cell away), out to the border strip beyond an edge it reaches (the clamped field
    /// moves it with the edge), and clipped to the sheet grown by that strip; a NaN bound
    /// counts as the whole sheet on that side. `None` when nothing is left (an empty or
    /// inverted region, or one wholly off the sheet).
    pub fn region_bounds(
        &self,
        region: &selvedge_types::deformation::MaterialRegion,
        pad_m: f64,
    ) -> Option<(DVec3, DVec3)> {
        let sheet = &self.rest.sheet;
        let m = self.rest.edge_margin();
        let band = sheet.band_m;
        let (w, h) = (sheet.width_m, sheet.height_m);
        let ds = w / (self.u.nx().max(2) - 1) as f64;
        let dt = h / (self.u.ny().max(2) - 1) as f64;
        // Grow, reach the border strip, clip; NaN opens the side.
        let side = |lo: f64, hi: f64, grow: f64, extent: f64| -> Option<(f64, f64)> {
            let lo = if lo.is_nan() { -m } else { lo - grow };
            let hi = if hi.is_nan() { extent + m } else { hi + grow };
            let lo = if lo <= 0.0 { -m } else { lo };
            let hi = if hi >= extent { extent + m } else { hi };
            let (lo, hi) = (lo.max(-m), hi.min(extent + m));
            (lo <= hi).then_some((lo, hi))
        };
        if region.s_min > region.s_max || region.t_min > region.t_max {
            return None;
        }
        let (s0, s1) = side(region.s_min, region.s_max, ds, w)?;
        let (t0, t1) = side(region.t_min, region.t_max, dt, h)?;
        let patch = 0.01;
        let ns = (((s1 - s0) / patch).ceil() as usize).clamp(1, 64);
        let nt = (((t1 - t0) / patch).ceil() as usize).clamp(1, 64);
        let (hs, ht) = (0.5 * (s1 - s0) / ns as f64, 0.5 * (t1 - t0) / nt as f64);
        let (mut wmin, mut wmax) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for jt in 0..nt {
            let tc = t0 + (2 * jt + 1) as f64 * ht;
            for is in 0..ns {
                let sc = s0 + (2 * is + 1) as f64 * hs;
                let r = self.rest.rest_sample(sc, tc).value;
                let u = self.u.sample(sc, tc);
                let off: [f64; 3] = std::array::from_fn(|c| r[c] + u[c]);
                let (lo, hi) = self.patch_box([sc, tc], [hs, ht], off, &self.slopes, band);
                wmin = wmin.min(lo);
                wmax = wmax.max(hi);
            }
        }
        let pad = DVec3::splat(if pad_m.is_finite() { pad_m.max(0.0) } else { 0.0 });
        (wmin.is_finite() && wmax.is_finite()).then_some((wmin - pad, wmax + pad))
    }
}

#[cfg(test)]
mod tests;
