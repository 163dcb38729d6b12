// The baked surface of the sheet drawn by wgpu's render pipeline (selvedge-surface's CPU
// reference renderer, raster.rs and sheet.rs, does the same maths): a grid mesh over the
// texel lattice, each vertex at its baked surface point moved by the displacement
// (forward, exact: no inverse map) with the rotation of F and the normals computed per
// node, each fragment coloured from the texels at its material coordinates, seen along
// the view direction turned into the canonical frame.
//
// One WGSL module written in four files, joined in this order at build time
// (crates/display/src/shader_types.rs, SURFACE_PARTS):
//   surface/params.wgsl  the per-view uniform, the bindings, the lighting accessor;
//   render/deform.wgsl   the deformation's uniform, bilinear fields, the polar rotation;
//   render/shading.wgsl  a lit model's reshading at the deformed normal;
//   surface/sheet.wgsl   the texels and the `vs_main` / `fs_main` entry points.

// One uniform per view. vec3 members are followed by a scalar that fills their 16-byte
// slot; the Rust mirror is shader_types.rs `SurfaceParams`.
struct SurfaceParams {
    // World → clip (column-major), from the pinhole camera: pixel centres land where
    // `Camera::ray_through` casts its rays.
    view_proj: mat4x4<f32>,
    // Camera centre; deformed (1: `deform.u_grid` holds the displacement) or at rest (0).
    eye: vec3<f32>,
    deformed: u32,
    // The texel lattice's first and last node (s, t), metres.
    grid_min: vec2<f32>,
    grid_max: vec2<f32>,
    // Texel nodes along s and t (the mesh's nodes come as vertices).
    grid_nu: u32,
    grid_nv: u32,
    _pad2: u32,
    _pad3: u32,
    // The sheet normal n̂ (world; the canonical frame's), and the floor of |d_c·n̂| in
    // the opacity law.
    normal: vec3<f32>,
    min_cos: f32,
    // SH coefficients per channel; a lit bake (1) or a radiance one (0).
    sh_coeffs: u32,
    lit: u32,
    // Layer 0's alpha is the transmittance e^(−τ) (1: 8-bit texels) or τ (0).
    transmittance: u32,
    _pad1: u32,
    // A lit bake's SH2 lighting, rgb per coefficient (w unused).
    lighting: array<vec4<f32>, 9>,
    // The sheet's in-plane axes (world; the canonical frame's), the longest parallax
    // step (metres) and the floor of |d_c·n̂| in it.
    s_axis: vec3<f32>,
    parallax_limit: f32,
    t_axis: vec3<f32>,
    parallax_min_cos: f32,
    // What `fs_display` composites the sheet over.
    background: vec3<f32>,
    _pad5: f32,
    // How a stored texel decodes, per layer: value = stored × scale + offset (half-float
    // texels: 1 and 0; 8-bit ones: each layer's and channel's range).
    texel_scale: array<vec4<f32>, 16>,
    texel_offset: array<vec4<f32>, 16>,
}

@group(0) @binding(0) var<uniform> surface: SurfaceParams;
// The texels: layer k holds SH coefficient k's rgb per node (texel (i, j) is node (i, j)),
// layer 0's alpha τ (half floats) or e^(−τ) (8-bit); either
// (decoded by `texel_scale` and `texel_offset`), sampled bilinearly by `texel_sampler`
// (the CPU reference's bilinear interpolation). The mesh's nodes carry their own heights;
// `heights` holds every texel's, for the parallax step.
@group(0) @binding(1) var texels: texture_2d_array<f32>;
@group(0) @binding(4) var texel_sampler: sampler;
// The baked height per texel node (half floats, bilinear): where the parallax step goes.
@group(0) @binding(5) var heights: texture_2d<f32>;
// The rest offset and the displacement (render/deform.wgsl reads these by name).
@group(0) @binding(2) var<uniform> deform: DeformParams;
@group(0) @binding(3) var<storage, read> field_nodes: array<vec4<f32>>;

// SH2 coefficient `k` of the bake's lighting (render/shading.wgsl reads it through this).
fn lighting_coefficient(k: u32) -> vec3<f32> {
    return surface.lighting[k].xyz;
}
