// The radiance-field render kernel, one invocation per pixel (or per ray job): ray from
// the camera, the fixed sample lattice of the ray through the occupancy grid (empty
// cells jumped in one step), hash-grid encoding, density MLP, and — for samples whose
// compositing weight matters — SH view encoding and the colour MLP, composited front to
// back with early termination.
//
// The kernel is one WGSL module written in five files, joined in this order at build
// time (crates/display/src/shader_types.rs, RENDER_PARTS):
//   params.wgsl  constants, the uniforms, the bindings and per-invocation scratch;
//   grid.wgsl    the scene box and the occupancy grid;
//   field.wgsl   the hash encoding and both MLPs;
//   deform.wgsl  the deformation's uniform, the world → canonical map of a deformed
//                sheet and the polar rotation (shared with shaders/surface/);
//   shading.wgsl a lit model's reshading (shared with shaders/surface/);
//   march.wgsl   the `march` and `resolve` entry points, and `coarse`, the
//                hierarchical query's coarse pass.
//
// Deformed scenes (`deform.deformed == 1`): lattice points in the cells marked as
// possibly meeting the fabric's rest or deformed band go through the exact world →
// canonical map (in-plane Newton safeguarded by the contraction step, band
// classification), and fabric samples see their view direction turned by Rᵀ of
// F = R S. Everything else is the static renderer.
//
// A view is rendered in passes: `march` advances every ray by at most
// `samples_per_pass` samples and `walk_per_pass` units of walking work (one per lattice
// point and per in-plane iteration), keeping its state (lattice index, transmittance,
// sums) in `ray_state`, and counts the rays still going in `active_rays`; `resolve`
// writes the pixels. llvmpipe (lavapipe) stops a SIMD group's shader after 65535 loop
// iterations in all (nested and divergent ones included); a whole ray of field
// evaluations would exceed that, one pass's worth does not. Hardware adapters get
// unlimited passes: one. The same maths as selvedge-core's CPU reference renderer
// (render/, sampler.rs, field/, deform/); the Rust mirrors of the structs and constants
// here are in crates/display/src/shader_types.rs, checked against the joined module by
// naga.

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
// A coarse bin whose coarse weight reaches this is marched by the full model
// (hierarchical.rs CRITICAL_WEIGHT).
const CRITICAL_WEIGHT: f32 = 1e-3;
// Most lattice points one coarse bin holds (its middle one is kept).
const MAX_BIN_POINTS: u32 = 16u;
// Words of ray state per ray (vec4s).
const STATE_WORDS: u32 = 4u;

// One uniform per view. Every scalar is named; vec3 members are followed by a scalar
// that fills their 16-byte slot, so the Rust mirror (shader_types.rs) needs no padding
// rules beyond the explicit `_pad` words.
struct RenderParams {
    // Rows of the 3×4 camera-to-world matrix (rotation | translation), OpenGL axes.
    c2w: array<vec4<f32>, 3>,
    // Pinhole intrinsics in pixels.
    fx: f32,
    fy: f32,
    cx: f32,
    cy: f32,
    // Image size in pixels.
    width: u32,
    height: u32,
    // Hash-grid levels and features per level.
    grid_levels: u32,
    grid_features: u32,
    // Scene box minimum corner, and the distance between lattice points along a ray.
    box_min: vec3<f32>,
    step: f32,
    // Scene box maximum corner, and the lattice offset in steps (point k is at
    // t = (k + jitter) · step).
    box_max: vec3<f32>,
    jitter: f32,
    // The unit cube the hash grid encodes: its origin and edge length.
    cube_origin: vec3<f32>,
    cube_size: f32,
    // Occupancy grid cells along x, y, z, and the most samples per ray.
    occupancy_cells: vec3<u32>,
    max_samples: u32,
    // Occupancy cell edge; the compositing weight below which a sample's colour is not
    // evaluated; the transmittance below which a ray stops.
    cell_size: f32,
    min_weight: f32,
    min_transmittance: f32,
    _pad0: f32,
    // Density MLP input and hidden widths, colour MLP hidden width and hidden layers.
    density_in: u32,
    density_hidden: u32,
    colour_hidden: u32,
    colour_layers: u32,
    // Offsets (in floats) of the density and colour MLP weights in `weights`.
    density_offset: u32,
    colour_offset: u32,
    // Offset in floats of a lit model's lighting (SH2 × rgb, appearance/lighting.rs) in
    // `weights`; 0: the radiance appearance (no reshading).
    lighting_offset: u32,
    _pad2: u32,
    // This pass: the first of the view (1) or a later one (0); the walking work and the
    // samples a ray may take in it; the number of ray jobs in `jobs` (0: one whole ray
    // per pixel).
    first_pass: u32,
    walk_per_pass: u32,
    samples_per_pass: u32,
    job_count: u32,
    // The hierarchical query's light decoder (selvedge-core hierarchical.rs): the first
    // `coarse_levels` hash levels and a constant 1 → `coarse_hidden` (ReLU) → log-density,
    // weights at `coarse_offset` in `weights`; a coarse bin is `coarse_factor` lattice
    // steps. 0 levels: the model has no decoder.
    coarse_offset: u32,
    coarse_levels: u32,
    coarse_hidden: u32,
    coarse_factor: u32,
}

// One hash-grid level: its resolution, its first entry in `table`, its entries, and
// whether it is indexed densely (1) or hashed (0).
struct GridLevel {
    resolution: u32,
    first_entry: u32,
    entries: u32,
    dense: u32,
}

@group(0) @binding(0) var<uniform> params: RenderParams;
// Hash-grid features: level-major, then entry, then feature.
@group(0) @binding(1) var<storage, read> table: array<f32>;
@group(0) @binding(2) var<storage, read> levels: array<GridLevel>;
// Both MLPs' weights, each layer [out × in] row-major.
@group(0) @binding(3) var<storage, read> weights: array<f32>;
// Occupancy bits: bit i % 32 of word i / 32 is cell i (x fastest).
@group(0) @binding(4) var<storage, read> occupancy_bits: array<u32>;
// Straight-alpha RGBA per pixel, row-major from the top-left. Between the hierarchical
// query's coarse and fine passes it carries each pixel's fine job instead (the bits of
// (pixel, range start, range end, 1); start > end: nothing to march), which the host
// copies into `jobs`: the adapter's storage-buffer count has no room for a buffer of its
// own.
@group(0) @binding(5) var<storage, read_write> out_rgba: array<vec4<f32>>;
// Expected ray distance of the visible surface (0 where nothing was hit).
@group(0) @binding(6) var<storage, read_write> out_depth: array<f32>;
// Per ray, STATE_WORDS vec4: (Σw·r, Σw·g, Σw·b, Σw), (lattice index k, transmittance,
// Σw·t, bitcast of samples taken | RAY_DONE), (first and last t with weight > KEY_WEIGHT,
// largest weight, end of the ray's range), (canonical point of the largest weight, start
// of the range). `resolve` turns it into the ray's record: (rgba), (depth, first t,
// last t, bitcast of samples), (canonical key point, largest weight), unused.
@group(0) @binding(7) var<storage, read_write> ray_state: array<vec4<f32>>;
// The deformation (ignored when `deform.deformed == 0`).
@group(0) @binding(8) var<uniform> deform: DeformParams;
// Field nodes (u_s, u_t, u_n, 0), s fastest: the rest offset, then the displacement.
@group(0) @binding(9) var<storage, read> field_nodes: array<vec4<f32>>;
// Cells whose lattice points go through the map, laid out as `occupancy_bits`.
@group(0) @binding(10) var<storage, read> marked_bits: array<u32>;
// Rays not finished after this pass (the host zeroes it before each pass).
@group(0) @binding(11) var<storage, read_write> active_rays: atomic<u32>;
// Ray jobs (pixel, bitcast range start, bitcast range end, ranged (1) or whole (0)),
// read when `params.job_count > 0` (a ray cache's repairs and re-marches).
@group(0) @binding(12) var<storage, read> jobs: array<vec4<u32>>;

// SH2 coefficient `k` (rgb) of a lit model's lighting, which shading.wgsl reads through
// this: stored after the MLP weights at `params.lighting_offset`.
fn lighting_coefficient(k: u32) -> vec3<f32> {
    let c = params.lighting_offset + 3u * k;
    return vec3<f32>(weights[c], weights[c + 1u], weights[c + 2u]);
}

// Per-invocation scratch, declared once at module scope: function-local arrays in the
// helpers below would be allocated anew on every sample on some compilers (llvmpipe's
// allocas in the march loop overflowed its coroutine stack after ~20 samples).
var<private> enc: array<f32, MAX_WIDTH>;
var<private> dens: array<f32, DENSITY_OUT>;
var<private> layer_a: array<f32, MAX_WIDTH>;
var<private> layer_b: array<f32, MAX_WIDTH>;
// The hierarchical query's coarse pass: the canonical points of one bin's samples.
var<private> bin_points: array<vec3<f32>, MAX_BIN_POINTS>;
