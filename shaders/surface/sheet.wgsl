// The texels, the vertex stage (the displaced grid mesh) and the fragment stage (colour,
// opacity and shading at the fragment's material point). Part of the surface shader; see
// surface/params.wgsl.

// Cell index and fraction of coordinate `x` on `n` nodes over [lo, hi], clamped (grid.rs).
fn lattice_axis(x: f32, n: u32, lo: f32, hi: f32) -> vec2<f32> {
    let cells = f32(n - 1u);
    var g = clamp((x - lo) / (hi - lo) * cells, 0.0, cells);
    if g != g {
        g = 0.0;
    }
    let i = min(floor(g), cells - 1.0);
    return vec2<f32>(i, g - i);
}

// The four texel nodes around (s, t) (x: i, y: j of the first) and the fractions.
fn texel_cell(s: f32, t: f32) -> vec4<f32> {
    let a = lattice_axis(s, surface.grid_nu, surface.grid_min.x, surface.grid_max.x);
    let b = lattice_axis(t, surface.grid_nv, surface.grid_min.y, surface.grid_max.y);
    return vec4<f32>(a.x, b.x, a.y, b.y);
}

fn texel_stride() -> u32 {
    return 2u + 3u * surface.sh_coeffs;
}

// Value `slot` of the bilinear texels at (s, t).
fn texel(c: vec4<f32>, slot: u32) -> f32 {
    let stride = texel_stride();
    let k00 = (u32(c.y) * surface.grid_nu + u32(c.x)) * stride + slot;
    let k10 = k00 + stride;
    let k01 = k00 + surface.grid_nu * stride;
    let k11 = k01 + stride;
    let lo = texels[k00] * (1.0 - c.z) + texels[k10] * c.z;
    let hi = texels[k01] * (1.0 - c.z) + texels[k11] * c.z;
    return lo * (1.0 - c.w) + hi * c.w;
}

// Mesh node `k` of `n` over [lo, hi] (raster.rs SheetMesh::layout).
fn mesh_coord(k: u32, n: u32, lo: f32, hi: f32) -> f32 {
    if k + 1u >= n {
        return hi;
    }
    return lo + (hi - lo) * f32(k) / f32(n - 1u);
}

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) material: vec2<f32>,
    @location(1) world: vec3<f32>,
}

// World position of the baked surface at (s, t), moved by the displacement when deformed
// (SheetDeformation::world_from_material).
fn surface_point(s: f32, t: f32) -> vec3<f32> {
    let h = texel(texel_cell(s, t), 0u);
    let r = rest_sample(vec2<f32>(s, t)).value;
    var u = vec3<f32>(0.0);
    if surface.deformed == 1u {
        u = sample_field(deform.u_grid, s, t).value;
    }
    return deform.origin + deform.axes * vec3<f32>(s + r.x + u.x, t + r.y + u.y, r.z + u.z + h);
}

@vertex
fn vs_main(@builtin(vertex_index) vi: u32) -> VertexOut {
    let i = vi % surface.mesh_nx;
    let j = vi / surface.mesh_nx;
    let s = mesh_coord(i, surface.mesh_nx, surface.grid_min.x, surface.grid_max.x);
    let t = mesh_coord(j, surface.mesh_ny, surface.grid_min.y, surface.grid_max.y);
    let world = surface_point(s, t);
    var out: VertexOut;
    out.clip = surface.view_proj * vec4<f32>(world, 1.0);
    out.material = vec2<f32>(s, t);
    out.world = world;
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

// The unit world normal of the rest mid-surface at (s, t) (RestSheet::normal_at).
fn rest_normal(s: f32, t: f32) -> vec3<f32> {
    let r = rest_sample(vec2<f32>(s, t));
    let ps = vec3<f32>(1.0 + r.d_ds.x, r.d_ds.y, r.d_ds.z);
    let pt = vec3<f32>(r.d_dt.x, 1.0 + r.d_dt.y, r.d_dt.z);
    let n = deform.axes * cross(ps, pt);
    let l = length(n);
    if !(l > 0.0 && l < 3.0e38) {
        return deform.axes[2];
    }
    return n / l;
}

// Real SH basis function `k` (0..16) at unit direction `d` (field/sh.rs sh_degree4).
fn sh_basis(d: vec3<f32>, k: u32) -> f32 {
    let x = d.x;
    let y = d.y;
    let z = d.z;
    switch k {
        case 0u: { return 0.28209479; }
        case 1u: { return -0.4886025 * y; }
        case 2u: { return 0.4886025 * z; }
        case 3u: { return -0.4886025 * x; }
        case 4u: { return 1.0925484 * x * y; }
        case 5u: { return -1.0925484 * y * z; }
        case 6u: { return 0.31539157 * (3.0 * z * z - 1.0); }
        case 7u: { return -1.0925484 * x * z; }
        case 8u: { return 0.5462742 * (x * x - y * y); }
        case 9u: { return -0.5900436 * y * (3.0 * x * x - y * y); }
        case 10u: { return 2.8906114 * x * y * z; }
        case 11u: { return -0.4570458 * y * (5.0 * z * z - 1.0); }
        case 12u: { return 0.37317633 * z * (5.0 * z * z - 3.0); }
        case 13u: { return -0.4570458 * x * (5.0 * z * z - 1.0); }
        case 14u: { return 1.4453057 * z * (x * x - y * y); }
        default: { return -0.5900436 * x * (x * x - 3.0 * y * y); }
    }
}

struct FragmentOut {
    // Straight-alpha colour.
    @location(0) rgba: vec4<f32>,
    // Distance from the camera centre (the CPU reference's hit distance).
    @location(1) distance: f32,
}

@fragment
fn fs_main(in: VertexOut) -> FragmentOut {
    let s = in.material.x;
    let t = in.material.y;
    let to_point = in.world - surface.eye;
    let d = normalize(to_point);
    let g = gradient_at(s, t);
    var dir_c = d;
    if g.moved {
        dir_c = transpose(polar_rotation(g.f)) * d;
    }
    let c = texel_cell(s, t);
    let tau = texel(c, 1u);
    var rgb = vec3<f32>(0.0);
    for (var k = 0u; k < surface.sh_coeffs; k++) {
        let y = sh_basis(dir_c, k);
        rgb += y * vec3<f32>(texel(c, 2u + 3u * k), texel(c, 3u + 3u * k), texel(c, 4u + 3u * k));
    }
    rgb = clamp(rgb, vec3<f32>(0.0), vec3<f32>(1.0));
    let cos_n = max(abs(dot(dir_c, surface.normal)), surface.min_cos);
    let alpha = clamp(1.0 - exp(-tau / cos_n), 0.0, 1.0);
    if surface.lit == 1u && g.moved {
        let n_rest = rest_normal(s, t);
        rgb = reshade(rgb, n_rest, dir_c, deformed_normal(g.f, n_rest), d);
    }
    var out: FragmentOut;
    out.rgba = vec4<f32>(rgb, alpha);
    out.distance = length(to_point);
    return out;
}
