//! `physics fit-sheet`: the rest frame of a sheet recovered from a trained density, for
//! scenes that come without a `scene.toml`: a plane by density-weighted principal
//! components, its extent from robust percentiles, and the folds as a height field
//! along the normal (the density-weighted mean normal offset on a grid).

use glam::Vec3;
use selvedge_types::scene::{DisplacementField, SheetSpec};

use selvedge_physics::PhysicsError;
use selvedge_types::camera::Aabb;

/// How finely to look.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SheetFitOptions {
    /// Density samples per axis of the scene box.
    pub grid: usize,
    /// Height-field nodes along the sheet's longer side.
    pub nodes: usize,
    /// Densities below this count as empty space.
    pub threshold: f32,
}

impl Default for SheetFitOptions {
    fn default() -> Self {
        Self { grid: 96, nodes: 65, threshold: 5.0 }
    }
}

/// The fitted rest frame and folds.
#[derive(Debug, Clone)]
pub struct FittedSheet {
    /// Extent, origin, axes and band (rest_offset names `rest_offset.csv`).
    pub sheet: SheetSpec,
    /// u_n of the rest shape on a regular grid.
    pub rest_offset: DisplacementField,
    /// Occupied samples the plane was fitted to.
    pub occupied: usize,
    /// RMS of the rest offset, metres.
    pub rms_offset_m: f64,
}

/// Fits a sheet to `density` (world points → σ, evaluated in batches) inside `aabb`. The
/// normal is turned towards `facing` (e.g. the cameras' centroid) when given, else
/// towards +z; t is the in-plane direction closest to world +y (a hanging piece's up).
pub fn fit_sheet(
    density: &(dyn Fn(&[Vec3]) -> Vec<f32> + Sync),
    aabb: &Aabb,
    facing: Option<Vec3>,
    opts: SheetFitOptions,
) -> Result<FittedSheet, PhysicsError> {
    let n = opts.grid.clamp(8, 512);
    let size = aabb.size();
    let cell = size / n as f32;
    let occupied = occupied_samples(density, aabb, n, opts.threshold)?;
    let plane = Plane::fit(&occupied, facing);
    let (origin, width, height) = plane.extent(&occupied)?;
    // Height field: one node line per grid node, the rendered depth along the normal.
    let long = width.max(height);
    let nodes_long = opts.nodes.max(3);
    let nx = ((nodes_long as f64 - 1.0) * width / long).round() as usize + 1;
    let ny = ((nodes_long as f64 - 1.0) * height / long).round() as usize + 1;
    let reach = (3.0 * plane.thickness_variance.max(0.0).sqrt())
        .max(2.0 * cell.max_element() as f64)
        .min(0.5 * size.max_element() as f64);
    let (mut offset, mut spread) = surface_offsets(density, &plane, origin, [width, height], [nx, ny], reach);
    fill_missing(&mut offset, nx, ny);
    // Put the plane through the mean surface: offsets then have zero mean.
    let mean = offset.iter().sum::<f64>() / offset.len() as f64;
    offset.iter_mut().for_each(|x| *x -= mean);
    let origin = origin + plane.normal * mean as f32;
    spread.sort_by(f64::total_cmp);
    let p95 = spread.get((spread.len() as f64 * 0.95) as usize).copied().unwrap_or(0.0);
    let band = (2.0 * p95 + 0.005).max(0.01);
    let rest = DisplacementField::from_fn(nx, ny, width, height, |s, t| {
        let i = ((s / width) * (nx - 1) as f64).round() as usize;
        let j = ((t / height) * (ny - 1) as f64).round() as usize;
        [0.0, 0.0, offset[i.min(nx - 1) + j.min(ny - 1) * nx]]
    })
    .map_err(PhysicsError::Scene)?;
    let rms = (offset.iter().map(|x| x * x).sum::<f64>() / offset.len() as f64).sqrt();
    let v = |x: Vec3| [x.x as f64, x.y as f64, x.z as f64];
    Ok(FittedSheet {
        sheet: SheetSpec {
            width_m: width,
            height_m: height,
            origin_m: v(origin),
            s_axis: v(plane.s_axis),
            t_axis: v(plane.t_axis),
            band_m: band,
            rest_offset: Some("rest_offset.csv".into()),
        },
        rest_offset: rest,
        occupied: occupied.len(),
        rms_offset_m: rms,
    })
}

/// The centres of an `n`³ grid of cells over `aabb` whose density exceeds `threshold`,
/// each with its density (capped at 100 × threshold) as weight.
fn occupied_samples(
    density: &(dyn Fn(&[Vec3]) -> Vec<f32> + Sync),
    aabb: &Aabb,
    n: usize,
    threshold: f32,
) -> Result<Vec<(Vec3, f64)>, PhysicsError> {
    let cell = aabb.size() / n as f32;
    let mut pts = Vec::with_capacity(n * n);
    let mut occupied: Vec<(Vec3, f64)> = Vec::new();
    for k in 0..n {
        pts.clear();
        for j in 0..n {
            for i in 0..n {
                pts.push(aabb.min + cell * Vec3::new(i as f32 + 0.5, j as f32 + 0.5, k as f32 + 0.5));
            }
        }
        let sigma = density(&pts);
        for (p, s) in pts.iter().zip(sigma) {
            if s.is_finite() && s > threshold {
                occupied.push((*p, s.min(100.0 * threshold) as f64));
            }
        }
    }
    if occupied.len() < 16 {
        return Err(PhysicsError::Unsupported(format!(
            "only {} samples of the scene box have density above {}: the model shows no sheet to fit",
            occupied.len(),
            threshold
        )));
    }
    Ok(occupied)
}

/// The weighted principal plane of the occupied samples.
struct Plane {
    centre: Vec3,
    normal: Vec3,
    s_axis: Vec3,
    t_axis: Vec3,
    /// Weighted variance along the normal (the sheet's apparent thickness squared).
    thickness_variance: f64,
}

impl Plane {
    /// Through the weighted centroid, normal the covariance's least direction turned
    /// towards `facing` (else +z), t the in-plane direction closest to world +y.
    fn fit(occupied: &[(Vec3, f64)], facing: Option<Vec3>) -> Self {
        let wsum: f64 = occupied.iter().map(|o| o.1).sum();
        let mut c = [0.0f64; 3];
        for (p, w) in occupied {
            for a in 0..3 {
                c[a] += w * p[a] as f64 / wsum;
            }
        }
        let mut cov = [[0.0f64; 3]; 3];
        for (p, w) in occupied {
            let d = [p.x as f64 - c[0], p.y as f64 - c[1], p.z as f64 - c[2]];
            for a in 0..3 {
                for b in 0..3 {
                    cov[a][b] += w * d[a] * d[b] / wsum;
                }
            }
        }
        let (evals, evecs) = symmetric_eigen3(cov);
        let mut normal = Vec3::from_array(evecs[0].map(|x| x as f32)).normalize();
        let centre = Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32);
        let towards = facing.map_or(Vec3::Z, |f| f - centre);
        if normal.dot(towards) < 0.0 {
            normal = -normal;
        }
        let up = Vec3::Y - normal * normal.dot(Vec3::Y);
        let t_axis =
            if up.length() > 0.3 { up.normalize() } else { Vec3::from_array(evecs[2].map(|x| x as f32)).normalize() };
        let s_axis = t_axis.cross(normal).normalize();
        Plane { centre, normal, s_axis, t_axis, thickness_variance: evals[0] }
    }

    /// The sheet's origin (material point (0, 0)), width and height from the weighted
    /// 0.1 % / 99.9 % percentiles of the in-plane coordinates.
    fn extent(&self, occupied: &[(Vec3, f64)]) -> Result<(Vec3, f64, f64), PhysicsError> {
        let wsum: f64 = occupied.iter().map(|o| o.1).sum();
        let coords: Vec<(f64, f64, f64)> = occupied
            .iter()
            .map(|(p, w)| {
                (((*p - self.centre).dot(self.s_axis)) as f64, ((*p - self.centre).dot(self.t_axis)) as f64, *w)
            })
            .collect();
        let pct = |sel: &dyn Fn(&(f64, f64, f64)) -> f64, q: f64| {
            let mut v: Vec<(f64, f64)> = coords.iter().map(|x| (sel(x), x.2)).collect();
            v.sort_by(|a, b| a.0.total_cmp(&b.0));
            let target = q * wsum;
            let mut acc = 0.0;
            for (x, w) in &v {
                acc += w;
                if acc >= target {
                    return *x;
                }
            }
            v.last().map_or(0.0, |x| x.0)
        };
        let (s_lo, s_hi) = (pct(&|x| x.0, 0.001), pct(&|x| x.0, 0.999));
        let (t_lo, t_hi) = (pct(&|x| x.1, 0.001), pct(&|x| x.1, 0.999));
        let (width, height) = (s_hi - s_lo, t_hi - t_lo);
        if !(width > 0.0 && height > 0.0) {
            return Err(PhysicsError::Unsupported("the dense region has no extent in a plane".into()));
        }
        Ok((self.centre + self.s_axis * s_lo as f32 + self.t_axis * t_lo as f32, width, height))
    }
}

/// Along each node's normal line (within ±`reach` of the plane), from the front: the
/// offset where the accumulated opacity crosses ½ (a rendered depth, not the density's
/// mean — a radiance field leaves whatever it likes behind an opaque surface, which no
/// camera sees); NaN where it never does. Also the half-width between the 5 % and 95 %
/// crossings of every node that has both (how thick the surface looks).
fn surface_offsets(
    density: &(dyn Fn(&[Vec3]) -> Vec<f32> + Sync),
    plane: &Plane,
    origin: Vec3,
    [width, height]: [f64; 2],
    [nx, ny]: [usize; 2],
    reach: f64,
) -> (Vec<f64>, Vec<f64>) {
    let steps = 256;
    let dc = 2.0 * reach / steps as f64;
    let mut offset = vec![f64::NAN; nx * ny];
    let mut spread = Vec::new();
    let mut line = Vec::with_capacity(steps);
    for j in 0..ny {
        for i in 0..nx {
            let (s, t) = (width * i as f64 / (nx - 1).max(1) as f64, height * j as f64 / (ny - 1).max(1) as f64);
            let base = origin + plane.s_axis * s as f32 + plane.t_axis * t as f32;
            line.clear();
            for k in 0..steps {
                let c = reach - dc * (k as f64 + 0.5);
                line.push(base + plane.normal * c as f32);
            }
            let sigma = density(&line);
            let mut opacity = 0.0f64;
            let (mut c05, mut c95, mut c50) = (None, None, None);
            for (k, sg) in sigma.iter().enumerate() {
                let sg = if sg.is_finite() { sg.max(0.0) as f64 } else { 0.0 };
                let before = opacity;
                opacity = 1.0 - (1.0 - opacity) * (-sg * dc).exp();
                let c_front = reach - dc * k as f64;
                let cross =
                    |q: f64| (before < q && opacity >= q).then(|| c_front - dc * (q - before) / (opacity - before));
                c05 = c05.or(cross(0.05));
                c50 = c50.or(cross(0.5));
                c95 = c95.or(cross(0.95));
            }
            if let Some(c) = c50 {
                offset[i + j * nx] = c;
                if let (Some(a), Some(b)) = (c05, c95) {
                    spread.push(0.5 * (a - b).abs());
                }
            }
        }
    }
    (offset, spread)
}

/// Fills NaN nodes by repeated averaging of their known neighbours (0 if none at all).
fn fill_missing(v: &mut [f64], nx: usize, ny: usize) {
    if v.iter().all(|x| x.is_nan()) {
        v.iter_mut().for_each(|x| *x = 0.0);
        return;
    }
    for _ in 0..(nx + ny) {
        let snapshot = v.to_vec();
        let mut changed = false;
        for j in 0..ny {
            for i in 0..nx {
                if !snapshot[i + j * nx].is_nan() {
                    continue;
                }
                let mut acc = (0.0, 0);
                for (di, dj) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)] {
                    let (a, b) = (i as i64 + di, j as i64 + dj);
                    if a >= 0 && b >= 0 && (a as usize) < nx && (b as usize) < ny {
                        let x = snapshot[a as usize + b as usize * nx];
                        if !x.is_nan() {
                            acc = (acc.0 + x, acc.1 + 1);
                        }
                    }
                }
                if acc.1 > 0 {
                    v[i + j * nx] = acc.0 / acc.1 as f64;
                    changed = true;
                }
            }
        }
        if !changed {
            break;
        }
    }
    v.iter_mut().filter(|x| x.is_nan()).for_each(|x| *x = 0.0);
}

/// Eigenvalues (ascending) and unit eigenvectors of a symmetric 3×3 matrix (Jacobi).
fn symmetric_eigen3(mut a: [[f64; 3]; 3]) -> ([f64; 3], [[f64; 3]; 3]) {
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _ in 0..50 {
        let off = a[0][1].abs() + a[0][2].abs() + a[1][2].abs();
        if off < 1e-30 {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q].abs() < 1e-300 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let (c, s) = (1.0 / (t * t + 1.0).sqrt(), t / (t * t + 1.0).sqrt());
            for k in 0..3 {
                let (akp, akq) = (a[k][p], a[k][q]);
                a[k][p] = c * akp - s * akq;
                a[k][q] = s * akp + c * akq;
            }
            for k in 0..3 {
                let (apk, aqk) = (a[p][k], a[q][k]);
                a[p][k] = c * apk - s * aqk;
                a[q][k] = s * apk + c * aqk;
            }
            for k in 0..3 {
                let (vkp, vkq) = (v[k][p], v[k][q]);
                v[k][p] = c * vkp - s * vkq;
                v[k][q] = s * vkp + c * vkq;
            }
        }
    }
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&x, &y| a[x][x].total_cmp(&a[y][y]));
    let vals = idx.map(|i| a[i][i]);
    let vecs = idx.map(|i| [v[0][i], v[1][i], v[2][i]]);
    (vals, vecs)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_a_tilted_folded_sheet() {
        // A 0.8 × 1.1 m sheet tilted about two axes with folds of 3 cm, as a thin density shell.
        let n = Vec3::new(0.3, 0.1, 1.0).normalize();
        let t = (Vec3::Y - n * n.dot(Vec3::Y)).normalize();
        let s = t.cross(n);
        let origin = Vec3::new(-0.4, -0.5, 0.05);
        let fold = |a: f32, b: f32| 0.03 * (std::f32::consts::TAU * a / 0.4).sin() * (b / 1.1);
        let density = |pts: &[Vec3]| -> Vec<f32> {
            pts.iter()
                .map(|p| {
                    let d = *p - origin;
                    let (a, b, c) = (d.dot(s), d.dot(t), d.dot(n));
                    if !(0.0..=0.8).contains(&a) || !(0.0..=1.1).contains(&b) {
                        return 0.0;
                    }
                    let e = (c - fold(a, b)) / 0.004;
                    200.0 * (-0.5 * e * e).exp()
                })
                .collect()
        };
        let aabb = Aabb::new(Vec3::new(-0.8, -0.8, -0.5), Vec3::new(0.8, 0.8, 0.6));
        let fit = fit_sheet(
            &density,
            &aabb,
            Some(Vec3::new(0.0, 0.0, 3.0)),
            SheetFitOptions { grid: 128, ..Default::default() },
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let sh = &fit.sheet;
        let fs = Vec3::from_array(sh.s_axis.map(|x| x as f32));
        let ft = Vec3::from_array(sh.t_axis.map(|x| x as f32));
        assert!(fs.cross(ft).dot(n) > 0.999, "normal {:?}", fs.cross(ft));
        assert!(ft.dot(t) > 0.999 && fs.dot(s) > 0.999);
        assert!(
            (sh.width_m - 0.8).abs() < 0.03 && (sh.height_m - 1.1).abs() < 0.03,
            "{} × {}",
            sh.width_m,
            sh.height_m
        );
        // Folds recovered up to the plane's offset and tilt (the mean fold is not zero).
        let o = Vec3::from_array(sh.origin_m.map(|x| x as f32));
        let mut err = 0.0f64;
        let mut count = 0;
        for j in 2..fit.rest_offset.ny() - 2 {
            for i in 2..fit.rest_offset.nx() - 2 {
                let (a, b) = (fit.rest_offset.node_s(i), fit.rest_offset.node_t(j));
                let world = o + fs * a as f32 + ft * b as f32 + (fs.cross(ft)) * fit.rest_offset.node(i, j)[2] as f32;
                let d = world - origin;
                let truth = fold(d.dot(s), d.dot(t));
                err += ((d.dot(n) - truth) as f64).powi(2);
                count += 1;
            }
        }
        let rms = (err / count as f64).sqrt();
        assert!(rms < 0.003, "fold RMS error {rms} m");
        assert!(sh.band_m >= 0.01 && sh.band_m < 0.05);
    }

    #[test]
    fn empty_space_is_a_clear_error() {
        let aabb = Aabb::new(Vec3::splat(-1.0), Vec3::splat(1.0));
        let e = fit_sheet(&|p: &[Vec3]| vec![0.0; p.len()], &aabb, None, SheetFitOptions::default());
        assert!(e.err().map(|e| e.to_string()).unwrap_or_default().contains("no sheet"));
    }
}
