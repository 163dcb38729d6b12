// The deformation: the world → canonical map of a deformed sheet (selvedge-core
// deform/canonical_map.rs) and the rotation of F = R S that turns the view direction
// (deform/polar.rs). Part of the render kernel (see params.wgsl) and of the surface
// shader (shaders/surface/): a module that joins it declares `deform: DeformParams` and
// `field_nodes: array<vec4<f32>>`.

// The deformation, written when it changes (ignored unless `deformed == 1`).
struct DeformParams {
    // Sheet-frame origin and the fabric band's half-thickness along the normal.
    origin: vec3<f32>,
    band: f32,
    // World directions of the sheet axes: columns s, t and the normal n.
    axes: mat3x3<f32>,
    // Sheet width and height, the edge margin (the band strip beyond each edge), and
    // the sheet size max(width, height).
    sheet_width: f32,
    sheet_height: f32,
    edge_margin: f32,
    sheet_size: f32,
    // Deformed (1) or static (0); a rest offset is present; the rest offset moves points
    // in plane; the rest offset or the displacement moves points in plane.
    deformed: u32,
    has_rest: u32,
    rest_in_plane: u32,
    any_in_plane: u32,
    // The rest offset's and the displacement's node grids in `field_nodes`.
    rest_grid: NodeGrid,
    u_grid: NodeGrid,
    // Newton acceptance rate with the displacement; solve tolerance (m); largest residual
    // of a resolved point (m); acceptance rate of the rest offset alone.
    accept_rate: f32,
    tolerance: f32,
    max_residual: f32,
    rest_accept_rate: f32,
}

// A bilinear field's nodes in `field_nodes`: nx × ny of them from `first`, s fastest.
struct NodeGrid {
    nx: u32,
    ny: u32,
    first: u32,
    _pad: u32,
}

// Most iterations of the in-plane solve (canonical_map.rs MAX_ITERATIONS).
const MAX_SOLVE_ITERATIONS: u32 = 60u;
// Most halvings of a Newton step (canonical_map.rs MAX_HALVINGS).
const MAX_HALVINGS: u32 = 12u;
// Most scaled-Newton steps of the polar decomposition.
const MAX_POLAR_STEPS: u32 = 16u;
// How a world point maps (canonical_map.rs SampleMap).
const MAP_STATIC: u32 = 0u;
const MAP_FABRIC: u32 = 1u;
const MAP_VACATED: u32 = 2u;
const MAP_UNRESOLVED: u32 = 3u;

// A bilinear field value and its derivatives along s and t (DisplacementField::
// sample_with_gradient): zero derivative along an axis where the point lies outside the
// sheet, since the clamped field is constant there.
struct FieldSample {
    value: vec3<f32>,
    d_ds: vec3<f32>,
    d_dt: vec3<f32>,
}

fn zero_sample() -> FieldSample {
    return FieldSample(vec3<f32>(0.0), vec3<f32>(0.0), vec3<f32>(0.0));
}

// Cell index, fraction and derivative scale of coordinate `x` on `n` nodes over `extent`.
fn field_axis(x: f32, n: u32, extent: f32) -> vec3<f32> {
    let cells = f32(n - 1u);
    let scale = cells / extent;
    let inside = x >= 0.0 && x <= extent;
    var g = clamp(clamp(x, 0.0, extent) * scale, 0.0, cells);
    // NaN clamps to NaN: cell 0 keeps the index in range.
    if g != g {
        g = 0.0;
    }
    let i = min(floor(g), f32(n - 2u));
    return vec3<f32>(i, g - i, select(0.0, scale, inside));
}

// The bilinear field on `grid` at material point (s, t).
fn sample_field(grid: NodeGrid, s: f32, t: f32) -> FieldSample {
    let a = field_axis(s, grid.nx, deform.sheet_width);
    let b = field_axis(t, grid.ny, deform.sheet_height);
    let k00 = grid.first + u32(b.x) * grid.nx + u32(a.x);
    let v00 = field_nodes[k00].xyz;
    let v10 = field_nodes[k00 + 1u].xyz;
    let v01 = field_nodes[k00 + grid.nx].xyz;
    let v11 = field_nodes[k00 + grid.nx + 1u].xyz;
    let lo = v00 + a.y * (v10 - v00);
    let hi = v01 + a.y * (v11 - v01);
    let d_ds = ((v10 - v00) * (1.0 - b.y) + (v11 - v01) * b.y) * a.z;
    return FieldSample(lo + b.y * (hi - lo), d_ds, (hi - lo) * b.z);
}

fn rest_sample(p: vec2<f32>) -> FieldSample {
    if deform.has_rest == 0u {
        return zero_sample();
    }
    return sample_field(deform.rest_grid, p.x, p.y);
}

// The in-plane offset w = r_in (+ u_in) at p, its Jacobian, and the samples it came from.
struct InPlaneEval {
    rest: FieldSample,
    u: FieldSample,
    w: vec2<f32>,
    j: mat2x2<f32>,
}

fn eval_in_plane(p: vec2<f32>, with_u: bool) -> InPlaneEval {
    var rest = zero_sample();
    if deform.rest_in_plane == 1u {
        rest = rest_sample(p);
    }
    var u = zero_sample();
    if with_u {
        u = sample_field(deform.u_grid, p.x, p.y);
    }
    let w = rest.value.xy + u.value.xy;
    let j = mat2x2<f32>(rest.d_ds.xy + u.d_ds.xy, rest.d_dt.xy + u.d_dt.xy);
    return InPlaneEval(rest, u, w, j);
}

struct InPlane {
    p: vec2<f32>,
    rest: FieldSample,
    u: FieldSample,
    residual: f32,
    // Loop iterations spent (the pass budget counts them).
    work: u32,
}

fn finite(x: f32) -> bool {
    return x == x && abs(x) <= 3.0e38;
}

// Solves (s, t) + w(s, t) = y by Newton's method safeguarded by the contraction step
// p ← y − w(p) and step halving (canonical_map.rs: solve_in_plane).
fn solve_in_plane(y: vec2<f32>, with_u: bool) -> InPlane {
    let moves = select(deform.rest_in_plane == 1u, deform.any_in_plane == 1u, with_u);
    if !moves {
        var u = zero_sample();
        if with_u {
            u = sample_field(deform.u_grid, y.x, y.y);
        }
        return InPlane(y, rest_sample(y), u, 0.0, 0u);
    }
    let tol = deform.tolerance;
    let q = select(deform.rest_accept_rate, deform.accept_rate, with_u);
    let e0 = eval_in_plane(y, with_u);
    var p = y - e0.w;
    var e = e0;
    if any(p != y) {
        e = eval_in_plane(p, with_u);
    }
    var g = p + e.w - y;
    var gn = length(g);
    var iterations = 1u;
    var work = 1u;
    while gn > tol && iterations < MAX_SOLVE_ITERATIONS && finite(gn) {
        iterations += 1u;
        work += 1u;
        let jac = mat2x2<f32>(vec2<f32>(1.0, 0.0) + e.j[0], vec2<f32>(0.0, 1.0) + e.j[1]);
        let det = determinant(jac);
        let newton_ok = finite(det) && abs(det) > 1e-30;
        var step = vec2<f32>(0.0);
        if newton_ok {
            // −J⁻¹ g with the 2×2 adjugate.
            let inv = mat2x2<f32>(vec2<f32>(jac[1].y, -jac[0].y), vec2<f32>(-jac[1].x, jac[0].x)) * (1.0 / det);
            step = -(inv * g);
        }
        var found = false;
        var pn = p;
        var en = e;
        var g2 = g;
        if newton_ok {
            pn = p + step;
            en = eval_in_plane(pn, with_u);
            g2 = pn + en.w - y;
            found = length(g2) <= q * gn && length(g2) < gn;
        }
        if !found {
            pn = p - g;
            en = eval_in_plane(pn, with_u);
            g2 = pn + en.w - y;
            found = length(g2) < gn;
        }
        if !found && newton_ok {
            var lambda = 0.5;
            for (var h = 0u; h < MAX_HALVINGS; h++) {
                work += 1u;
                pn = p + step * lambda;
                en = eval_in_plane(pn, with_u);
                g2 = pn + en.w - y;
                if length(g2) < gn {
                    found = true;
                    break;
                }
                lambda *= 0.5;
            }
        }
        if !found {
            break;
        }
        p = pn;
        e = en;
        g = g2;
        gn = length(g);
    }
    var rest = e.rest;
    if deform.rest_in_plane == 0u {
        rest = rest_sample(p);
    }
    var residual = gn;
    if !finite(gn) {
        residual = 3.0e38;
    }
    return InPlane(p, rest, e.u, residual, work);
}

// Whether material point (s, t) lies on the sheet grown by the edge margin.
fn on_sheet(p: vec2<f32>) -> bool {
    let m = deform.edge_margin;
    return p.x >= -m && p.x <= deform.sheet_width + m && p.y >= -m && p.y <= deform.sheet_height + m;
}

// Where a world lattice point comes from (canonical_map.rs: SampleMap and FabricPoint).
struct Mapped {
    kind: u32,
    // The canonical point (fabric only).
    canonical: vec3<f32>,
    // F = ∂x/∂X in world axes (fabric only).
    gradient: mat3x3<f32>,
    // Whether F differs from the identity (the view direction then turns).
    turns: bool,
    // The rest sheet's unit world normal at the point's material point (fabric points
    // whose F turns; RestSheet::normal_at).
    rest_normal: vec3<f32>,
    work: u32,
}

// Maps world point `x` of the deformed scene (canonical_map.rs: SheetDeformation::map_point).
fn map_point(x: vec3<f32>) -> Mapped {
    let id = mat3x3<f32>(vec3<f32>(1.0, 0.0, 0.0), vec3<f32>(0.0, 1.0, 0.0), vec3<f32>(0.0, 0.0, 1.0));
    var out = Mapped(MAP_STATIC, x, id, false, vec3<f32>(0.0, 0.0, 1.0), 0u);
    if !(finite(x.x) && finite(x.y) && finite(x.z)) {
        out.kind = MAP_UNRESOLVED;
        return out;
    }
    let q = deform.axes;
    let ab = transpose(q) * (x - deform.origin);
    let y = ab.xy;
    let band = deform.band;
    let sol = solve_in_plane(y, true);
    out.work = sol.work;
    if sol.residual > deform.max_residual {
        out.kind = MAP_UNRESOLVED;
        return out;
    }
    if on_sheet(sol.p) {
        let c = ab.z - sol.rest.value.z - sol.u.value.z;
        if abs(c) <= band {
            out.kind = MAP_FABRIC;
            let u = sol.u;
            out.canonical = x - q * u.value;
            let turns = any(u.d_ds != vec3<f32>(0.0)) || any(u.d_dt != vec3<f32>(0.0));
            if turns {
                // ∂u/∂(A, B) with A, B the canonical in-plane coordinates (s, t) + r_in.
                var du_da = u.d_ds;
                var du_db = u.d_dt;
                if deform.rest_in_plane == 1u {
                    let r = sol.rest;
                    let m = mat2x2<f32>(vec2<f32>(1.0 + r.d_ds.x, r.d_ds.y), vec2<f32>(r.d_dt.x, 1.0 + r.d_dt.y));
                    let det = determinant(m);
                    let k = mat2x2<f32>(vec2<f32>(m[1].y, -m[0].y), vec2<f32>(-m[1].x, m[0].x)) * (1.0 / det);
                    du_da = u.d_ds * k[0].x + u.d_dt * k[0].y;
                    du_db = u.d_ds * k[1].x + u.d_dt * k[1].y;
                }
                let f_sheet = mat3x3<f32>(
                    vec3<f32>(1.0, 0.0, 0.0) + du_da,
                    vec3<f32>(0.0, 1.0, 0.0) + du_db,
                    vec3<f32>(0.0, 0.0, 1.0),
                );
                out.gradient = q * f_sheet * transpose(q);
                out.turns = true;
                let r = sol.rest;
                let ps = vec3<f32>(1.0 + r.d_ds.x, r.d_ds.y, r.d_ds.z);
                let pt = vec3<f32>(r.d_dt.x, 1.0 + r.d_dt.y, r.d_dt.z);
                let nr = q * cross(ps, pt);
                let ln = length(nr);
                out.rest_normal = select(q[2], nr / ln, ln > 0.0 && ln < 3.0e38);
            }
            return out;
        }
    }
    // The rest band the fabric left.
    var rest_sol = InPlane(y, zero_sample(), zero_sample(), 0.0, 0u);
    if deform.rest_in_plane == 1u {
        rest_sol = solve_in_plane(y, false);
        out.work += rest_sol.work;
    } else {
        rest_sol.rest = rest_sample(y);
    }
    if rest_sol.residual <= deform.max_residual && on_sheet(rest_sol.p) && abs(ab.z - rest_sol.rest.value.z) <= band {
        out.kind = MAP_VACATED;
        return out;
    }
    return out;
}

fn frobenius(m: mat3x3<f32>) -> f32 {
    return sqrt(dot(m[0], m[0]) + dot(m[1], m[1]) + dot(m[2], m[2]));
}

// R of F = R S by Higham's scaled Newton iteration X ← ½(ζX + X⁻ᵀ/ζ) (deform/polar.rs).
// Where det F is not clearly positive (a folded sheet, a point the solve rejects anyway)
// the columns are orthonormalised instead.
fn polar_rotation(f: mat3x3<f32>) -> mat3x3<f32> {
    let scale = max(max(max(abs(f[0].x), abs(f[0].y)), max(abs(f[0].z), abs(f[1].x))),
        max(max(abs(f[1].y), abs(f[1].z)), max(max(abs(f[2].x), abs(f[2].y)), abs(f[2].z))));
    var x = f * (1.0 / scale);
    if !(determinant(x) > 1e-6) {
        let c0 = normalize(x[0]);
        let c1 = normalize(x[1] - dot(x[1], c0) * c0);
        return mat3x3<f32>(c0, c1, cross(c0, c1));
    }
    for (var i = 0u; i < MAX_POLAR_STEPS; i++) {
        let det = determinant(x);
        // X⁻ᵀ = cofactor matrix / det.
        let inv_t = mat3x3<f32>(cross(x[1], x[2]), cross(x[2], x[0]), cross(x[0], x[1])) * (1.0 / det);
        let nx = frobenius(x);
        let ni = frobenius(inv_t);
        var zeta = 1.0;
        if abs(nx - ni) > 1e-2 * nx {
            zeta = sqrt(ni / nx);
        }
        let next = (x * zeta + inv_t * (1.0 / zeta)) * 0.5;
        let change = frobenius(next - x);
        x = next;
        if change <= 1e-6 {
            break;
        }
    }
    return x;
}
