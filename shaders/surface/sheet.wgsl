// The texels, the vertex stage (the grid mesh's nodes moved by the displacement, with R
// of F and the normals per node) and the fragment stage (colour, opacity and shading at
// the fragment's material point). Part of the surface shader; see
// surface/params.wgsl.

// Whether this pipeline draws a deformed sheet (the renderer builds one of each): a
// pipeline constant, so the sheet at rest runs none of the deformation's code — a
// software rasteriser would otherwise run both sides of every branch.
override DEFORMED: bool = true;

// Texture coordinates of material point (s, t): node i's texel centre is (i + ½) / nu,
// clamped to the first and last nodes as grid.rs clamps.
fn texel_uv(s: f32, t: f32) -> vec2<f32> {
    let n = vec2<f32>(f32(surface.grid_nu), f32(surface.grid_nv));
    let g = clamp((vec2<f32>(s, t) - surface.grid_min) / (surface.grid_max - surface.grid_min), vec2<f32>(0.0), vec2<f32>(1.0));
    return (g * (n - 1.0) + 0.5) / n;
}

// A mesh node at rest (raster.rs SheetMesh over the bake, computed once on the host):
// its baked surface point, material coordinates and rest normal.
struct VertexIn {
    @location(0) rest_world: vec3<f32>,
    @location(1) material: vec2<f32>,
    @location(2) n_rest: vec3<f32>,
    // The node's height along the sheet normal.
    @location(3) height: f32,
}

// The node moved by the displacement, with its frame (the rotation R of F by columns and
// the normals), interpolated across the triangle as the CPU reference interpolates it.
struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) material: vec2<f32>,
    @location(1) world: vec3<f32>,
    @location(2) n_rest: vec3<f32>,
    @location(3) n_now: vec3<f32>,
    @location(4) r0: vec3<f32>,
    @location(5) r1: vec3<f32>,
    @location(6) r2: vec3<f32>,
    // 1 where F ≠ I at the node (interpolated: > 0 where some node of the triangle moved).
    @location(7) moved: f32,
    // The mesh's height along the sheet normal.
    @location(8) height: f32,
}

@vertex
fn vs_main(v: VertexIn) -> VertexOut {
    var out: VertexOut;
    var world = v.rest_world;
    var r = mat3x3<f32>(vec3<f32>(1.0, 0.0, 0.0), vec3<f32>(0.0, 1.0, 0.0), vec3<f32>(0.0, 0.0, 1.0));
    var n_now = v.n_rest;
    var moved = 0.0;
    if DEFORMED && surface.deformed == 1u {
        // SheetDeformation::world_from_material: the rest point moved by u(s, t).
        world += deform.axes * sample_field(deform.u_grid, v.material.x, v.material.y).value;
        let g = gradient_at(v.material.x, v.material.y);
        if g.moved {
            r = polar_rotation(g.f);
            n_now = deformed_normal(g.f, v.n_rest);
            moved = 1.0;
        }
    }
    out.clip = surface.view_proj * vec4<f32>(world, 1.0);
    out.material = v.material;
    out.world = world;
    out.n_rest = v.n_rest;
    out.n_now = n_now;
    out.r0 = r[0];
    out.r1 = r[1];
    out.r2 = r[2];
    out.moved = moved;
    out.height = v.height;
    return out;
}

// F = ∂x/∂X in world axes at (s, t) (SheetDeformation::gradient_at); `moved` is false
// where the displacement has no gradient (F = I exactly).
struct Gradient {
    f: mat3x3<f32>,
    moved: bool,
}

fn gradient_at(s: f32, t: f32) -> Gradient {
    let id = mat3x3<f32>(vec3<f32>(1.0, 0.0, 0.0), vec3<f32>(0.0, 1.0, 0.0), vec3<f32>(0.0, 0.0, 1.0));
    if surface.deformed == 0u {
        return Gradient(id, false);
    }
    let u = sample_field(deform.u_grid, s, t);
    if all(u.d_ds == vec3<f32>(0.0)) && all(u.d_dt == vec3<f32>(0.0)) {
        return Gradient(id, false);
    }
    var du_da = u.d_ds;
    var du_db = u.d_dt;
    if deform.rest_in_plane == 1u {
        // ∂(s, t)/∂(A, B) = (I + ∇r_in)⁻¹ by the 2×2 adjugate.
        let r = rest_sample(vec2<f32>(s, t));
        let j = mat2x2<f32>(vec2<f32>(1.0 + r.d_ds.x, r.d_ds.y), vec2<f32>(r.d_dt.x, 1.0 + r.d_dt.y));
        let k = mat2x2<f32>(vec2<f32>(j[1].y, -j[0].y), vec2<f32>(-j[1].x, j[0].x)) * (1.0 / determinant(j));
        du_da = u.d_ds * k[0].x + u.d_dt * k[0].y;
        du_db = u.d_ds * k[1].x + u.d_dt * k[1].y;
    }
    let f_sheet = mat3x3<f32>(vec3<f32>(1.0, 0.0, 0.0) + du_da, vec3<f32>(0.0, 1.0, 0.0) + du_db, vec3<f32>(0.0, 0.0, 1.0));
    return Gradient(deform.axes * f_sheet * transpose(deform.axes), true);
}

// One parallax step from the mesh (at `mesh_height`) to the baked height along the
// canonical view direction `dir_c` (sheet.rs BakedSheet::parallax): the material point
// the ray meets the bake at.
fn parallax(s: f32, t: f32, dir_c: vec3<f32>, mesh_height: f32) -> vec2<f32> {
    let dn = dot(dir_c, surface.normal);
    let h = textureSampleLevel(heights, texel_sampler, texel_uv(s, t), 0.0).x;
    let step = (h - mesh_height) * sign(dn) / max(abs(dn), surface.parallax_min_cos);
    var shift = vec2<f32>(dot(dir_c, surface.s_axis), dot(dir_c, surface.t_axis)) * step;
    let l = length(shift);
    if l > surface.parallax_limit {
        shift *= surface.parallax_limit / l;
    }
    return vec2<f32>(s, t) + shift;
}

// Coefficient record `k` at texture coordinates `uv`, decoded (rgb; for k = 0, τ or the
// transmittance e^(−τ) in w, as `surface.transmittance` says).
fn coefficient(uv: vec2<f32>, k: u32) -> vec4<f32> {
    return textureSampleLevel(texels, texel_sampler, uv, k, 0.0) * surface.texel_scale[k] + surface.texel_offset[k];
}

// The SH series of the colour at unit direction `d` (field/sh.rs sh_degree4's basis),
// written out band by band.
fn sh_colour(q: vec2<f32>, d: vec3<f32>) -> vec3<f32> {
    let x = d.x;
    let y = d.y;
    let z = d.z;
    let n = surface.sh_coeffs;
    var rgb = 0.28209479 * coefficient(q, 0u).xyz;
    if n > 1u {
        rgb += -0.4886025 * y * coefficient(q, 1u).xyz + 0.4886025 * z * coefficient(q, 2u).xyz
            - 0.4886025 * x * coefficient(q, 3u).xyz;
    }
    if n > 4u {
        rgb += 1.0925484 * x * y * coefficient(q, 4u).xyz - 1.0925484 * y * z * coefficient(q, 5u).xyz
            + 0.31539157 * (3.0 * z * z - 1.0) * coefficient(q, 6u).xyz - 1.0925484 * x * z * coefficient(q, 7u).xyz
            + 0.5462742 * (x * x - y * y) * coefficient(q, 8u).xyz;
    }
    if n > 9u {
        rgb += -0.5900436 * y * (3.0 * x * x - y * y) * coefficient(q, 9u).xyz
            + 2.8906114 * x * y * z * coefficient(q, 10u).xyz
            - 0.4570458 * y * (5.0 * z * z - 1.0) * coefficient(q, 11u).xyz
            + 0.37317633 * z * (5.0 * z * z - 3.0) * coefficient(q, 12u).xyz
            - 0.4570458 * x * (5.0 * z * z - 1.0) * coefficient(q, 13u).xyz
            + 1.4453057 * z * (x * x - y * y) * coefficient(q, 14u).xyz
            - 0.5900436 * x * (x * x - 3.0 * y * y) * coefficient(q, 15u).xyz;
    }
    return rgb;
}

struct FragmentOut {
    // Straight-alpha colour.
    @location(0) rgba: vec4<f32>,
    // Distance from the camera centre (the CPU reference's hit distance).
    @location(1) distance: f32,
}

// The straight-alpha colour at the fragment's material point.
fn shade_fragment(in: VertexOut) -> vec4<f32> {
    let d = normalize(in.world - surface.eye);
    let n_rest = normalize(in.n_rest);
    var dir_c = d;
    var n_now = n_rest;
    let moved = DEFORMED && in.moved > 0.0;
    if moved {
        dir_c = normalize(transpose(mat3x3<f32>(in.r0, in.r1, in.r2)) * d);
        n_now = normalize(in.n_now);
    }
    // The texels where the ray meets the bake, bilinear.
    let st = parallax(in.material.x, in.material.y, dir_c, in.height);
    let q = texel_uv(st.x, st.y);
    // 1 − e^(−τ/cos), from τ or from T₀ = e^(−τ) as 1 − T₀^(1/cos).
    let w = coefficient(q, 0u).w;
    var tau_n = w;
    if surface.transmittance == 1u {
        tau_n = -log(max(w, 1e-30));
    }
    var rgb = sh_colour(q, dir_c);
    rgb = clamp(rgb, vec3<f32>(0.0), vec3<f32>(1.0));
    let cos_n = max(abs(dot(dir_c, surface.normal)), surface.min_cos);
    let alpha = clamp(1.0 - exp(-tau_n / cos_n), 0.0, 1.0);
    if surface.lit == 1u && moved {
        rgb = reshade(rgb, n_rest, dir_c, n_now, d);
    }
    return vec4<f32>(rgb, alpha);
}

// The reference output: straight alpha and the hit distance, read back exactly.
@fragment
fn fs_main(in: VertexOut) -> FragmentOut {
    var out: FragmentOut;
    out.rgba = shade_fragment(in);
    out.distance = length(in.world - surface.eye);
    return out;
}

// The display output: the nearest surface (the depth test keeps it, as the CPU
// reference keeps its nearest hit) composited over the background, opaque.
@fragment
fn fs_display(in: VertexOut) -> @location(0) vec4<f32> {
    let c = shade_fragment(in);
    return vec4<f32>(mix(surface.background, c.xyz, c.w), 1.0);
}
