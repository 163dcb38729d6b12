// The radiance-field renderer, one invocation per pixel: ray from the camera, the fixed
// sample lattice of the ray through the occupancy grid (empty cells jumped in one step),
// hash-grid encoding, density MLP, and — for samples whose compositing weight matters —
// SH view encoding and the colour MLP, composited front to back with early termination.
//
// Deformed scenes (`deform.flags.x == 1`): lattice points in the cells marked as possibly
// meeting the fabric's rest or deformed band go through the exact world → canonical map
// of selvedge-core's deform/canonical_map.rs (in-plane Newton safeguarded by the
// contraction step, band classification), and fabric samples see their view direction
// turned by Rᵀ of F = R S (deform/polar.rs). Everything else is the static renderer.
//
// A view is rendered in passes: `march` advances every ray by at most `pass_info.z`
// samples and `pass_info.y` units of walking work (one per lattice point and per
// in-plane iteration), keeping its state (lattice index, transmittance, sums) in
// `ray_state`, and counts the rays still going in `active_rays`; `resolve` writes the
// pixels. llvmpipe (lavapipe) stops a SIMD group's shader after 65535 loop iterations
// in all (nested and divergent ones included); a whole ray of field evaluations would
// exceed that, one pass's worth does not. Hardware adapters get unlimited passes: one. The same maths as
// selvedge-core's CPU reference renderer (render.rs, sampler.rs, field/, deform/); the
// Rust mirrors of `RenderParams`, `DeformParams` and the constants below are in
// crates/display/src/shader_types.rs and are checked against this file by naga.

// Widest MLP layer and encoding the shader holds in registers.
const MAX_WIDTH: u32 = 64u;
// Density MLP output: log-density plus 15 geometry features.
const DENSITY_OUT: u32 = 16u;
// Degree-4 spherical harmonics.
const SH_COEFFS: u32 = 16u;
// Log-density is clamped to ±this before exp.
const MAX_LOG_DENSITY: f32 = 15.0;
// Spatial-hash primes of levels too fine to index densely (the first is 1).
const HASH_PRIME_1: u32 = 2654435761u;
const HASH_PRIME_2: u32 = 805459861u;
// Pixels per workgroup.
const WORKGROUP_SIZE: u32 = 64u;
// A ray is finished (bit 31 of its packed sample count).
const RAY_DONE: u32 = 0x80000000u;
// Compositing weight above which a sample belongs to a ray's key interval
// (render.rs KEY_WEIGHT).
const KEY_WEIGHT: f32 = 1e-3;
// Words of ray state per ray (vec4s).
const STATE_WORDS: u32 = 4u;

struct RenderParams {
    // Rows of the 3×4 camera-to-world matrix (rotation | translation), OpenGL axes.
    c2w: array<vec4<f32>, 3>,
    // fx, fy, cx, cy in pixels.
    intrinsics: vec4<f32>,
    // width, height, hash-grid levels, features per level.
    image: vec4<u32>,
    // Scene box minimum corner, and the sampling step.
    box_min: vec4<f32>,
    // Scene box maximum corner, and the lattice offset (jitter) in steps.
    box_max: vec4<f32>,
    // Unit-cube origin and edge length.
    cube: vec4<f32>,
    // Occupancy grid cells along x, y, z, and the most samples per ray.
    occupancy: vec4<u32>,
    // Occupancy cell edge, minimum colour weight, minimum transmittance, unused.
    thresholds: vec4<f32>,
    // Density MLP input and hidden widths, colour hidden width, colour hidden layers.
    mlp: vec4<u32>,
    // Offsets (in floats) of the density and colour MLP weights in `weights`, unused ×2.
    weight_offsets: vec4<u32>,
    // First pass (1) or a later one (0), walking work per pass, samples per pass, and the
    // number of ray jobs in `jobs` (0: one whole ray per pixel).
    pass_info: vec4<u32>,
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

struct DeformParams {
    // Sheet-frame origin (xyz) and band half-thickness (w).
    origin: vec4<f32>,
    // World directions of the sheet axes s, t and the normal n (xyz).
    axes: array<vec4<f32>, 3>,
    // Sheet width, height, edge margin (the band strip beyond each edge), size max(w, h).
    sheet: vec4<f32>,
    // Deformed (1) or static (0); rest offset present; rest offset moves in plane;
    // rest offset or displacement moves in plane.
    flags: vec4<u32>,
    // Rest-offset nodes along s and t, index of its first node in `field_nodes`, unused.
    rest_grid: vec4<u32>,
    // Displacement nodes along s and t, index of its first node, unused.
    u_grid: vec4<u32>,
    // Newton acceptance rate with the displacement, solve tolerance (m), largest residual
    // of a resolved point (m), acceptance rate of the rest offset alone.
    solve: vec4<f32>,
}

@group(0) @binding(0) var<uniform> params: RenderParams;
// Hash-grid features: level-major, then entry, then feature.
@group(0) @binding(1) var<storage, read> table: array<f32>;
// Per level: resolution, first entry, entries, dense (1) or hashed (0).
@group(0) @binding(2) var<storage, read> levels: array<vec4<u32>>;
// Both MLPs' weights, each layer [out × in] row-major.
@group(0) @binding(3) var<storage, read> weights: array<f32>;
// Occupancy bits: bit i % 32 of word i / 32 is cell i (x fastest).
@group(0) @binding(4) var<storage, read> occupancy_bits: array<u32>;
// Straight-alpha RGBA per pixel, row-major from the top-left.
@group(0) @binding(5) var<storage, read_write> out_rgba: array<vec4<f32>>;
// Expected ray distance of the visible surface (0 where nothing was hit).
@group(0) @binding(6) var<storage, read_write> out_depth: array<f32>;
// Per ray, STATE_WORDS vec4: (Σw·r, Σw·g, Σw·b, Σw), (lattice index k, transmittance,
// Σw·t, bitcast of samples taken | RAY_DONE), (first and last t with weight > KEY_WEIGHT,
// largest weight, end of the ray's range), (canonical point of the largest weight, start
// of the range). `resolve` turns it into the ray's record: (rgba), (depth, first t,
// last t, bitcast of samples), (canonical key point, largest weight), unused.
@group(0) @binding(7) var<storage, read_write> ray_state: array<vec4<f32>>;
// The deformation (ignored when `deform.flags.x == 0`).
@group(0) @binding(8) var<uniform> deform: DeformParams;
// Field nodes (u_s, u_t, u_n, 0), s fastest: the rest offset, then the displacement.
@group(0) @binding(9) var<storage, read> field_nodes: array<vec4<f32>>;
// Cells whose lattice points go through the map, laid out as `occupancy_bits`.
@group(0) @binding(10) var<storage, read> marked_bits: array<u32>;
// Rays not finished after this pass (the host zeroes it before each pass).
@group(0) @binding(11) var<storage, read_write> active_rays: atomic<u32>;
// Ray jobs (pixel, bitcast range start, bitcast range end, ranged (1) or whole (0)),
// read when `params.pass_info.w > 0` (a ray cache's repairs and re-marches).
@group(0) @binding(12) var<storage, read> jobs: array<vec4<u32>>;

// Per-invocation scratch, declared once at module scope: function-local arrays in the
// helpers below would be allocated anew on every sample on some compilers (llvmpipe's
// allocas in the march loop overflowed its coroutine stack after ~20 samples).
var<private> enc: array<f32, MAX_WIDTH>;
var<private> dens: array<f32, DENSITY_OUT>;
var<private> layer_a: array<f32, MAX_WIDTH>;
var<private> layer_b: array<f32, MAX_WIDTH>;

struct Hit {
    t0: f32,
    t1: f32,
    ok: bool,
}

// One axis of the slab test: the ray's entry and exit distances of [lo, hi] on this
// axis (±∞ for a ray parallel to it that lies inside; an empty range when outside).
fn slab(o: f32, d: f32, lo: f32, hi: f32) -> vec2<f32> {
    if d == 0.0 {
        if o < lo || o > hi {
            return vec2<f32>(3.0e38, -3.0e38);
        }
        return vec2<f32>(-3.0e38, 3.0e38);
    }
    let inv = 1.0 / d;
    let ta = (lo - o) * inv;
    let tb = (hi - o) * inv;
    return vec2<f32>(min(ta, tb), max(ta, tb));
}

// Slab intersection with the scene box, clipped to t ≥ 0 (camera.rs's Aabb::intersect).
fn intersect_box(o: vec3<f32>, d: vec3<f32>) -> Hit {
    let lo = params.box_min.xyz;
    let hi = params.box_max.xyz;
    let x = slab(o.x, d.x, lo.x, hi.x);
    let y = slab(o.y, d.y, lo.y, hi.y);
    let z = slab(o.z, d.z, lo.z, hi.z);
    let t0 = max(0.0, max(x.x, max(y.x, z.x)));
    let t1 = min(x.y, min(y.y, z.y));
    return Hit(t0, t1, t0 <= t1 && t1 < 3.0e38);
}

struct Cell {
    c: vec3<u32>,
    inside: bool,
}

fn cell_of(p: vec3<f32>) -> Cell {
    let q = (p - params.box_min.xyz) / params.thresholds.x;
    let r = params.occupancy.xyz;
    let inside = all(q >= vec3<f32>(0.0)) && all(q <= vec3<f32>(r));
    // Points on the far faces belong to the last cell.
    let c = min(vec3<u32>(max(q, vec3<f32>(0.0))), r - vec3<u32>(1u));
    return Cell(c, inside);
}

fn cell_index(c: vec3<u32>) -> u32 {
    return c.x + params.occupancy.x * (c.y + params.occupancy.y * c.z);
}

fn occupied_index(i: u32) -> bool {
    return ((occupancy_bits[i >> 5u] >> (i & 31u)) & 1u) == 1u;
}

fn marked_index(i: u32) -> bool {
    return ((marked_bits[i >> 5u] >> (i & 31u)) & 1u) == 1u;
}

// Whether world point `p` lies in an occupied cell (occupancy.rs: is_occupied).
fn occupied_point(p: vec3<f32>) -> bool {
    let cell = cell_of(p);
    return cell.inside && occupied_index(cell_index(cell.c));
}

// Distance along the ray to where it leaves cell `c` on one axis (∞ when parallel).
fn exit_axis(lo: f32, size: f32, o: f32, d: f32) -> f32 {
    if d == 0.0 {
        return 3.0e38;
    }
    let inv = 1.0 / d;
    let bound = select(lo, lo + size, inv > 0.0);
    return (bound - o) * inv;
}

// Distance along the ray to where it leaves cell `c`.
fn exit_distance(c: vec3<u32>, o: vec3<f32>, d: vec3<f32>) -> f32 {
    let size = params.thresholds.x;
    let lo = params.box_min.xyz + vec3<f32>(c) * size;
    return min(exit_axis(lo.x, size, o.x, d.x), min(exit_axis(lo.y, size, o.y, d.y), exit_axis(lo.z, size, o.z, d.z)));
}

// Hash-grid encoding of unit-cube point `u` (field/hash_grid.rs: GridLevel::cell).
fn encode(u: vec3<f32>) {
    let nl = params.image.z;
    let nf = params.image.w;
    for (var l = 0u; l < nl; l++) {
        let lv = levels[l];
        let res = lv.x;
        let n = f32(res);
        // Clamp so points on or slightly past the faces stay in the outermost cell.
        let xs = min(max(u * n, vec3<f32>(0.0)), vec3<f32>(n));
        let base = min(vec3<u32>(xs), vec3<u32>(res - 1u));
        let frac = xs - vec3<f32>(base);
        for (var k = 0u; k < nf; k++) {
            enc[l * nf + k] = 0.0;
        }
        let s = res + 1u;
        for (var c = 0u; c < 8u; c++) {
            let dx = c & 1u;
            let dy = (c >> 1u) & 1u;
            let dz = (c >> 2u) & 1u;
            let x = base.x + dx;
            let y = base.y + dy;
            let z = base.z + dz;
            var local: u32;
            if lv.w == 1u {
                local = x + y * s + z * s * s;
            } else {
                local = (x ^ (y * HASH_PRIME_1) ^ (z * HASH_PRIME_2)) & (lv.z - 1u);
            }
            let wx = select(1.0 - frac.x, frac.x, dx == 1u);
            let wy = select(1.0 - frac.y, frac.y, dy == 1u);
            let wz = select(1.0 - frac.z, frac.z, dz == 1u);
            let w = wx * wy * wz;
            let e = (lv.y + local) * nf;
            for (var k = 0u; k < nf; k++) {
                enc[l * nf + k] += w * table[e + k];
            }
        }
    }
}

// Density MLP: `enc` → hidden (ReLU) → `dens` (log-density, 15 geometry features).
fn density_mlp() {
    let din = params.mlp.x;
    let hid = params.mlp.y;
    let w0 = params.weight_offsets.x;
    for (var o = 0u; o < hid; o++) {
        var s = 0.0;
        let row = w0 + o * din;
        for (var i = 0u; i < din; i++) {
            s += weights[row + i] * enc[i];
        }
        layer_a[o] = max(s, 0.0);
    }
    let w1 = w0 + hid * din;
    for (var o = 0u; o < DENSITY_OUT; o++) {
        var s = 0.0;
        let row = w1 + o * hid;
        for (var i = 0u; i < hid; i++) {
            s += weights[row + i] * layer_a[i];
        }
        dens[o] = s;
    }
}

fn density_activation(raw: f32) -> f32 {
    // NaN (raw != raw) is empty space.
    if raw != raw {
        return 0.0;
    }
    return exp(clamp(raw, -MAX_LOG_DENSITY, MAX_LOG_DENSITY));
}

// Real SH basis up to degree 4 of unit direction d (field/sh.rs).
fn sh_degree4(d: vec3<f32>) {
    let xx = d.x * d.x;
    let yy = d.y * d.y;
    let zz = d.z * d.z;
    layer_a[0] = 0.28209479;
    layer_a[1] = -0.4886025 * d.y;
    layer_a[2] = 0.4886025 * d.z;
    layer_a[3] = -0.4886025 * d.x;
    layer_a[4] = 1.0925484 * d.x * d.y;
    layer_a[5] = -1.0925484 * d.y * d.z;
    layer_a[6] = 0.31539157 * (3.0 * zz - 1.0);
    layer_a[7] = -1.0925484 * d.x * d.z;
    layer_a[8] = 0.5462742 * (xx - yy);
    layer_a[9] = -0.5900436 * d.y * (3.0 * xx - yy);
    layer_a[10] = 2.8906114 * d.x * d.y * d.z;
    layer_a[11] = -0.4570458 * d.y * (5.0 * zz - 1.0);
    layer_a[12] = 0.37317633 * d.z * (5.0 * zz - 3.0);
    layer_a[13] = -0.4570458 * d.x * (5.0 * zz - 1.0);
    layer_a[14] = 1.4453057 * d.z * (xx - yy);
    layer_a[15] = -0.5900436 * d.x * (xx - 3.0 * yy);
}

// Colour MLP: SH(dir) ‖ geometry features (`dens` 1..16) → hidden layers (ReLU) → 3,
// sigmoid. Works in `layer_a` / `layer_b`.
fn colour_mlp(dir: vec3<f32>) -> vec3<f32> {
    sh_degree4(dir);
    for (var k = 1u; k < DENSITY_OUT; k++) {
        layer_a[SH_COEFFS + k - 1u] = dens[k];
    }
    var din = SH_COEFFS + DENSITY_OUT - 1u;
    let hid = params.mlp.z;
    var off = params.weight_offsets.y;
    for (var l = 0u; l < params.mlp.w; l++) {
        for (var o = 0u; o < hid; o++) {
            var s = 0.0;
            let row = off + o * din;
            for (var i = 0u; i < din; i++) {
                s += weights[row + i] * layer_a[i];
            }
            layer_b[o] = max(s, 0.0);
        }
        off += hid * din;
        din = hid;
        for (var i = 0u; i < hid; i++) {
            layer_a[i] = layer_b[i];
        }
    }
    var r = 0.0;
    var g = 0.0;
    var bl = 0.0;
    for (var i = 0u; i < din; i++) {
        let x = layer_a[i];
        r += weights[off + i] * x;
        g += weights[off + din + i] * x;
        bl += weights[off + 2u * din + i] * x;
    }
    return 1.0 / (1.0 + exp(-vec3<f32>(r, g, bl)));
}

// ---- Deformation: the world → canonical map (selvedge-core deform/canonical_map.rs) ----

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

// `grid` = (nodes along s, nodes along t, first node, unused).
fn sample_field(grid: vec4<u32>, s: f32, t: f32) -> FieldSample {
    let a = field_axis(s, grid.x, deform.sheet.x);
    let b = field_axis(t, grid.y, deform.sheet.y);
    let k00 = grid.z + u32(b.x) * grid.x + u32(a.x);
    let v00 = field_nodes[k00].xyz;
    let v10 = field_nodes[k00 + 1u].xyz;
    let v01 = field_nodes[k00 + grid.x].xyz;
    let v11 = field_nodes[k00 + grid.x + 1u].xyz;
    let lo = v00 + a.y * (v10 - v00);
    let hi = v01 + a.y * (v11 - v01);
    let d_ds = ((v10 - v00) * (1.0 - b.y) + (v11 - v01) * b.y) * a.z;
    return FieldSample(lo + b.y * (hi - lo), d_ds, (hi - lo) * b.z);
}

fn rest_sample(p: vec2<f32>) -> FieldSample {
    if deform.flags.y == 0u {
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
    if deform.flags.z == 1u {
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
    let moves = select(deform.flags.z == 1u, deform.flags.w == 1u, with_u);
    if !moves {
        var u = zero_sample();
        if with_u {
            u = sample_field(deform.u_grid, y.x, y.y);
        }
        return InPlane(y, rest_sample(y), u, 0.0, 0u);
    }
    let tol = deform.solve.y;
    let q = select(deform.solve.w, deform.solve.x, with_u);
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
    if deform.flags.z == 0u {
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
    let m = deform.sheet.z;
    return p.x >= -m && p.x <= deform.sheet.x + m && p.y >= -m && p.y <= deform.sheet.y + m;
}

fn sheet_axes() -> mat3x3<f32> {
    return mat3x3<f32>(deform.axes[0].xyz, deform.axes[1].xyz, deform.axes[2].xyz);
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
    work: u32,
}

// Maps world point `x` of the deformed scene (canonical_map.rs: SheetDeformation::map_point).
fn map_point(x: vec3<f32>) -> Mapped {
    let id = mat3x3<f32>(vec3<f32>(1.0, 0.0, 0.0), vec3<f32>(0.0, 1.0, 0.0), vec3<f32>(0.0, 0.0, 1.0));
    var out = Mapped(MAP_STATIC, x, id, false, 0u);
    if !(finite(x.x) && finite(x.y) && finite(x.z)) {
        out.kind = MAP_UNRESOLVED;
        return out;
    }
    let q = sheet_axes();
    let ab = transpose(q) * (x - deform.origin.xyz);
    let y = ab.xy;
    let band = deform.origin.w;
    let sol = solve_in_plane(y, true);
    out.work = sol.work;
    if sol.residual > deform.solve.z {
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
                if deform.flags.z == 1u {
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
            }
            return out;
        }
    }
    // The rest band the fabric left.
    var rest_sol = InPlane(y, zero_sample(), zero_sample(), 0.0, 0u);
    if deform.flags.z == 1u {
        rest_sol = solve_in_plane(y, false);
        out.work += rest_sol.work;
    } else {
        rest_sol.rest = rest_sample(y);
    }
    if rest_sol.residual <= deform.solve.z && on_sheet(rest_sol.p) && abs(ab.z - rest_sol.rest.value.z) <= band {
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

struct Ray {
    origin: vec3<f32>,
    dir: vec3<f32>,
}

// The ray through the centre of `pixel` (camera.rs: Camera::ray_through).
fn pixel_ray(pixel: u32) -> Ray {
    let width = params.image.x;
    let i = pixel % width;
    let j = pixel / width;
    let k = params.intrinsics;
    let dc = vec3<f32>((f32(i) + 0.5 - k.z) / k.x, -((f32(j) + 0.5 - k.w) / k.y), -1.0);
    let m = params.c2w;
    let dw = vec3<f32>(dot(m[0].xyz, dc), dot(m[1].xyz, dc), dot(m[2].xyz, dc));
    return Ray(vec3<f32>(m[0].w, m[1].w, m[2].w), normalize(dw));
}

// One lattice point's verdict.
struct Visit {
    sampled: bool,
    // The point the field is evaluated at (the canonical one on the fabric).
    at: vec3<f32>,
    turns: bool,
    gradient: mat3x3<f32>,
    // Lattice index of the next point to visit.
    next_k: f32,
    // Loop iterations the in-plane solves took.
    work: u32,
}

// Decides lattice point k of the ray (sampler.rs walk_lattice + deform/sampler.rs march).
fn visit_point(origin: vec3<f32>, dir: vec3<f32>, kk: f32, t: f32) -> Visit {
    let id = mat3x3<f32>(vec3<f32>(1.0, 0.0, 0.0), vec3<f32>(0.0, 1.0, 0.0), vec3<f32>(0.0, 0.0, 1.0));
    let p = origin + dir * t;
    var v = Visit(false, p, false, id, kk + 1.0, 0u);
    let cell = cell_of(p);
    if !cell.inside {
        return v;
    }
    let i = cell_index(cell.c);
    if deform.flags.x == 0u || !marked_index(i) {
        if occupied_index(i) {
            v.sampled = true;
        } else {
            // Jump to the first lattice point past the empty cell's exit.
            let step = params.box_min.w;
            let k_next = ceil(exit_distance(cell.c, origin, dir) / step - params.box_max.w);
            v.next_k = select(kk + 1.0, k_next, k_next > kk);
        }
        return v;
    }
    // A cell the fabric may meet: every lattice point goes through the map.
    let m = map_point(p);
    v.work = m.work;
    if m.kind == MAP_FABRIC {
        if occupied_point(m.canonical) {
            v.sampled = true;
            v.at = m.canonical;
            v.turns = m.turns;
            v.gradient = m.gradient;
        }
    } else if m.kind == MAP_STATIC {
        v.sampled = occupied_index(i);
    }
    return v;
}

// Advances each ray by at most `pass_info.z` samples and `pass_info.y` units of walking
// work. The outer loop takes one sample per iteration, so the invocations of a SIMD
// group evaluate their networks together (on llvmpipe a group's loop iterations, the
// lanes' divergent ones included, count towards its cap).
@compute @workgroup_size(WORKGROUP_SIZE)
fn march(@builtin(global_invocation_id) gid: vec3<u32>) {
    let index = gid.x;
    let pixels = params.image.x * params.image.y;
    var pixel = index;
    var range = vec2<f32>(-3.0e38, 3.0e38);
    if params.pass_info.w > 0u {
        if index >= params.pass_info.w {
            return;
        }
        let job = jobs[index];
        pixel = job.x;
        if job.w == 1u {
            range = vec2<f32>(bitcast<f32>(job.y), bitcast<f32>(job.z));
        }
    } else if index >= pixels {
        return;
    }
    let ray = pixel_ray(min(pixel, pixels - 1u));
    let origin = ray.origin;
    let dir = ray.dir;
    let hit = intersect_box(origin, dir);
    let step = params.box_min.w;
    let jitter = params.box_max.w;
    let base = STATE_WORDS * index;
    var s0 = vec4<f32>(0.0);
    var kk = 0.0;
    var trans = 1.0;
    var depth_acc = 0.0;
    var taken = 0u;
    // First and last key t, largest weight, range end; the largest weight's canonical
    // point and the range start.
    var key = vec4<f32>(3.0e38, 0.0, 0.0, 0.0);
    var best = vec4<f32>(0.0);
    if params.pass_info.x == 1u {
        key.w = min(hit.t1, range.y);
        best.w = range.x;
        if !(hit.ok && step > 0.0) || pixel >= pixels || !(range.x <= range.y) {
            taken = RAY_DONE;
        } else {
            kk = max(ceil(hit.t0 / step - jitter), 0.0);
            if range.x > hit.t0 {
                kk = max(kk, ceil(range.x / step - jitter));
            }
        }
    } else {
        s0 = ray_state[base];
        let s1 = ray_state[base + 1u];
        kk = s1.x;
        trans = s1.y;
        depth_acc = s1.z;
        taken = bitcast<u32>(s1.w);
        key = ray_state[base + 2u];
        best = ray_state[base + 3u];
    }
    let t_end = key.w;
    if (taken & RAY_DONE) == 0u {
        var acc = s0.xyz;
        var opacity = s0.w;
        var walked = 0u;
        for (var n = 0u; n < params.pass_info.z; n++) {
            // Walk to the next sample.
            var v: Visit;
            var t = 0.0;
            var found = false;
            loop {
                t = (kk + jitter) * step;
                if t > t_end || taken >= params.occupancy.w || trans < params.thresholds.z {
                    taken |= RAY_DONE;
                    break;
                }
                if walked >= params.pass_info.y {
                    break;
                }
                v = visit_point(origin, dir, kk, t);
                walked += 1u + v.work;
                kk = v.next_k;
                if v.sampled {
                    found = true;
                    break;
                }
            }
            if !found {
                break;
            }
            taken += 1u;
            let u = (v.at - params.cube.xyz) / params.cube.w;
            encode(u);
            density_mlp();
            let sigma = density_activation(dens[0]);
            let alpha = 1.0 - exp(-sigma * step);
            let w = trans * alpha;
            trans = trans * (1.0 - alpha);
            if w > KEY_WEIGHT {
                key.x = min(key.x, t);
                key.y = t;
            }
            if w > key.z {
                key.z = w;
                best = vec4<f32>(v.at, best.w);
            }
            if w > params.thresholds.y {
                var view = dir;
                if v.turns {
                    // The colour network sees the direction in the canonical frame, Rᵀ d.
                    view = transpose(polar_rotation(v.gradient)) * dir;
                }
                let rgb = colour_mlp(view);
                acc += w * rgb;
                opacity += w;
                depth_acc += w * t;
            }
        }
        s0 = vec4<f32>(acc, opacity);
    }
    if (taken & RAY_DONE) == 0u {
        atomicAdd(&active_rays, 1u);
    }
    ray_state[base] = s0;
    ray_state[base + 1u] = vec4<f32>(kk, trans, depth_acc, bitcast<f32>(taken));
    ray_state[base + 2u] = key;
    ray_state[base + 3u] = best;
}

// Writes each ray's pixel from its sums, and its record over its state.
@compute @workgroup_size(WORKGROUP_SIZE)
fn resolve(@builtin(global_invocation_id) gid: vec3<u32>) {
    let index = gid.x;
    let pixels = params.image.x * params.image.y;
    var pixel = index;
    if params.pass_info.w > 0u {
        if index >= params.pass_info.w {
            return;
        }
        pixel = jobs[index].x;
    } else if index >= pixels {
        return;
    }
    let base = STATE_WORDS * index;
    let s0 = ray_state[base];
    let s1 = ray_state[base + 1u];
    let key = ray_state[base + 2u];
    let best = ray_state[base + 3u];
    let opacity = s0.w;
    var px = vec4<f32>(0.0);
    var depth = 0.0;
    if opacity > 1e-6 {
        px = vec4<f32>(clamp(s0.xyz / opacity, vec3<f32>(0.0), vec3<f32>(1.0)), 0.0);
        depth = s1.z / opacity;
    }
    px.w = clamp(opacity, 0.0, 1.0);
    if pixel < pixels {
        out_rgba[pixel] = px;
        out_depth[pixel] = depth;
    }
    var interval = vec2<f32>(0.0);
    if key.x <= key.y {
        interval = key.xy;
    }
    ray_state[base] = px;
    ray_state[base + 1u] = vec4<f32>(depth, interval, bitcast<f32>(bitcast<u32>(s1.w) & ~RAY_DONE));
    ray_state[base + 2u] = vec4<f32>(best.xyz, key.z);
    ray_state[base + 3u] = vec4<f32>(0.0);
}
