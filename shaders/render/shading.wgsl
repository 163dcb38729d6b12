// Reshading a lit model's samples at their deformed normal (appearance/shading.rs): the
// trained radiance times E(n_now) / E(n_rest) in linear light, E the model's SH2 lighting
// (appearance/lighting.rs), whose coefficient k the joining module gives as
// `lighting_coefficient(k)`. Part of the render kernel (see params.wgsl) and of the
// surface shader (shaders/surface/).

// Largest factor a sample may get (shading.rs: MAX_FACTOR).
const MAX_SHADING_FACTOR: f32 = 8.0;

// E(n) per channel at unit normal `n`.
fn irradiance(n: vec3<f32>) -> vec3<f32> {
    let x = n.x;
    let y = n.y;
    let z = n.z;
    var b: array<f32, 9>;
    b[0] = 0.28209479;
    b[1] = -0.48860251 * y;
    b[2] = 0.48860251 * z;
    b[3] = -0.48860251 * x;
    b[4] = 1.09254843 * x * y;
    b[5] = -1.09254843 * y * z;
    b[6] = 0.31539157 * (3.0 * z * z - 1.0);
    b[7] = -1.09254843 * x * z;
    b[8] = 0.54627422 * (x * x - y * y);
    var e = vec3<f32>(0.0);
    for (var k = 0u; k < 9u; k++) {
        e += b[k] * lighting_coefficient(k);
    }
    return e;
}

fn srgb_to_linear(c: vec3<f32>) -> vec3<f32> {
    return select(pow((c + 0.055) / 1.055, vec3<f32>(2.4)), c / 12.92, c <= vec3<f32>(0.04045));
}

fn linear_to_srgb(l: vec3<f32>) -> vec3<f32> {
    let c = clamp(l, vec3<f32>(0.0), vec3<f32>(1.0));
    return select(1.055 * pow(c, vec3<f32>(1.0 / 2.4)) - 0.055, c * 12.92, c <= vec3<f32>(0.0031308));
}

// normalize(F⁻ᵀ n): the cofactor matrix of F is det(F)·F⁻ᵀ, so its direction serves
// (det F > 0 for any deformation the map resolves); `n` where that degenerates.
fn deformed_normal(f: mat3x3<f32>, n: vec3<f32>) -> vec3<f32> {
    let cof = mat3x3<f32>(cross(f[1], f[2]), cross(f[2], f[0]), cross(f[0], f[1]));
    let m = cof * n * sign(determinant(f));
    let l = length(m);
    if !(l > 0.0 && l < 3.0e38) {
        return n;
    }
    return m / l;
}

// `rgb` (sRGB-encoded, as the colour network gives it) of a sample with rest normal
// `n_rest` seen along canonical direction `dir_c`, now with normal `n_now` seen along `dir`.
fn reshade(rgb: vec3<f32>, n_rest: vec3<f32>, dir_c: vec3<f32>, n_now: vec3<f32>, dir: vec3<f32>) -> vec3<f32> {
    let a = select(n_rest, -n_rest, dot(n_rest, dir_c) > 0.0);
    let b = select(n_now, -n_now, dot(n_now, dir) > 0.0);
    let mean = 0.28209479 * lighting_coefficient(0u);
    let floor_e = 0.01 * max(abs(mean), vec3<f32>(1e-6));
    let k = clamp(max(irradiance(b), floor_e) / max(irradiance(a), floor_e), vec3<f32>(0.0), vec3<f32>(MAX_SHADING_FACTOR));
    return linear_to_srgb(srgb_to_linear(rgb) * k);
}
