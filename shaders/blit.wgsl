// Shows a rendered view in the window: a fullscreen triangle whose fragments read the
// renderer's RGBA buffer (straight alpha) at the matching image pixel (nearest, stretched
// to the window) and composite it over the background. The Rust mirror of `BlitParams`
// is in crates/display/src/shader_types.rs.

struct BlitParams {
    // Image width, height; surface width, height.
    size: vec4<u32>,
    // Background colour (rgb), unused.
    background: vec4<f32>,
}

@group(0) @binding(0) var<uniform> blit: BlitParams;
@group(0) @binding(1) var<storage, read> image: array<vec4<f32>>;

@vertex
fn vs(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    // (-1, -1), (3, -1), (-1, 3): one triangle covering the viewport.
    let x = f32((i << 1u) & 2u) * 2.0 - 1.0;
    let y = f32(i & 2u) * 2.0 - 1.0;
    return vec4<f32>(x, y, 0.0, 1.0);
}

@fragment
fn fs(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    let iw = blit.size.x;
    let ih = blit.size.y;
    let x = min(u32(pos.x * f32(iw) / f32(max(blit.size.z, 1u))), iw - 1u);
    let y = min(u32(pos.y * f32(ih) / f32(max(blit.size.w, 1u))), ih - 1u);
    let p = image[y * iw + x];
    let bg = blit.background.xyz;
    return vec4<f32>(p.xyz * p.w + bg * (1.0 - p.w), 1.0);
}
