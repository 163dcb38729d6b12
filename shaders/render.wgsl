// The static radiance-field renderer, one invocation per pixel: ray from the camera,
// the fixed sample lattice of the ray through the occupancy grid (empty cells jumped in
// one step), hash-grid encoding, density MLP, and — for samples whose compositing weight
// matters — SH view encoding and the colour MLP, composited front to back with early
// termination.
//
// A view is rendered in passes: `march` advances every ray by at most
// `params.pass_info.y` samples, keeping its state (lattice index, transmittance, sums)
// in `ray_state`, and `resolve` writes the pixels. llvmpipe (lavapipe) caps the loop
// iterations of one outermost loop, nested loops included, at 65535; a whole ray of
// field evaluations would exceed it, one pass's worth does not. The same maths as selvedge-core's CPU reference renderer (render.rs,
// sampler.rs, field/); the Rust mirror of `RenderParams` and the constants below is in
// crates/display/src/shader_types.rs and is checked against this file by naga.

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
    // First pass (1) or a later one (0), samples per pass, lattice points per pass, unused.
    pass_info: vec4<u32>,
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
// Per ray, two vec4: (Σw·r, Σw·g, Σw·b, Σw) and (lattice index k, transmittance, Σw·t,
// bitcast of samples taken | RAY_DONE).
@group(0) @binding(7) var<storage, read_write> ray_state: array<vec4<f32>>;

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

fn occupied(c: vec3<u32>) -> bool {
    let i = c.x + params.occupancy.x * (c.y + params.occupancy.y * c.z);
    return ((occupancy_bits[i >> 5u] >> (i & 31u)) & 1u) == 1u;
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

// Advances each ray by up to pass_info.y samples.
@compute @workgroup_size(WORKGROUP_SIZE)
fn march(@builtin(global_invocation_id) gid: vec3<u32>) {
    let pixel = gid.x;
    if pixel >= params.image.x * params.image.y {
        return;
    }
    let ray = pixel_ray(pixel);
    let origin = ray.origin;
    let dir = ray.dir;
    let hit = intersect_box(origin, dir);
    let step = params.box_min.w;
    let jitter = params.box_max.w;
    var s0 = vec4<f32>(0.0);
    var kk = 0.0;
    var trans = 1.0;
    var depth_acc = 0.0;
    var taken = 0u;
    if params.pass_info.x == 1u {
        if !(hit.ok && step > 0.0) {
            taken = RAY_DONE;
        } else {
            kk = max(ceil(hit.t0 / step - jitter), 0.0);
        }
    } else {
        s0 = ray_state[2u * pixel];
        let s1 = ray_state[2u * pixel + 1u];
        kk = s1.x;
        trans = s1.y;
        depth_acc = s1.z;
        taken = bitcast<u32>(s1.w);
    }
    if (taken & RAY_DONE) == 0u {
        var acc = s0.xyz;
        var opacity = s0.w;
        var sampled = 0u;
        for (var iter = 0u; iter < params.pass_info.z; iter++) {
            let t = (kk + jitter) * step;
            if t > hit.t1 || taken >= params.occupancy.w || trans < params.thresholds.z {
                taken |= RAY_DONE;
                break;
            }
            if sampled >= params.pass_info.y {
                break;
            }
            let p = origin + dir * t;
            let cell = cell_of(p);
            if !cell.inside {
                kk += 1.0;
            } else if !occupied(cell.c) {
                // Jump to the first lattice point past the empty cell's exit.
                let k_next = ceil(exit_distance(cell.c, origin, dir) / step - jitter);
                kk = select(kk + 1.0, k_next, k_next > kk);
            } else {
                taken += 1u;
                sampled += 1u;
                kk += 1.0;
                let u = (p - params.cube.xyz) / params.cube.w;
                encode(u);
                density_mlp();
                let sigma = density_activation(dens[0]);
                let alpha = 1.0 - exp(-sigma * step);
                let w = trans * alpha;
                trans = trans * (1.0 - alpha);
                if w > params.thresholds.y {
                    let rgb = colour_mlp(dir);
                    acc += w * rgb;
                    opacity += w;
                    depth_acc += w * t;
                }
            }
        }
        s0 = vec4<f32>(acc, opacity);
    }
    ray_state[2u * pixel] = s0;
    ray_state[2u * pixel + 1u] = vec4<f32>(kk, trans, depth_acc, bitcast<f32>(taken));
}

// Writes each pixel from its ray's sums.
@compute @workgroup_size(WORKGROUP_SIZE)
fn resolve(@builtin(global_invocation_id) gid: vec3<u32>) {
    let pixel = gid.x;
    if pixel >= params.image.x * params.image.y {
        return;
    }
    let s0 = ray_state[2u * pixel];
    let s1 = ray_state[2u * pixel + 1u];
    let opacity = s0.w;
    var px = vec4<f32>(0.0);
    var depth = 0.0;
    if opacity > 1e-6 {
        px = vec4<f32>(clamp(s0.xyz / opacity, vec3<f32>(0.0), vec3<f32>(1.0)), 0.0);
        depth = s1.z / opacity;
    }
    px.w = clamp(opacity, 0.0, 1.0);
    out_rgba[pixel] = px;
    out_depth[pixel] = depth;
}
