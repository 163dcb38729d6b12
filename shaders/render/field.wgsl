// The radiance field: the multiresolution hash encoding, the density MLP, the SH view
// encoding and the colour MLP (selvedge-core field/). Part of the render kernel; see
// params.wgsl.

// Hash-grid encoding of unit-cube point `u` (field/hash_grid.rs: GridLevel::cell).
fn encode(u: vec3<f32>) {
    encode_levels(u, params.grid_levels);
}

// The first `nl` levels of the encoding of `u` into `enc`.
fn encode_levels(u: vec3<f32>, nl: u32) {
    let nf = params.grid_features;
    for (var l = 0u; l < nl; l++) {
        let lv = levels[l];
        let res = lv.resolution;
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
            if lv.dense == 1u {
                local = x + y * s + z * s * s;
            } else {
                local = (x ^ (y * HASH_PRIME_1) ^ (z * HASH_PRIME_2)) & (lv.entries - 1u);
            }
            let wx = select(1.0 - frac.x, frac.x, dx == 1u);
            let wy = select(1.0 - frac.y, frac.y, dy == 1u);
            let wz = select(1.0 - frac.z, frac.z, dz == 1u);
            let w = wx * wy * wz;
            let e = (lv.first_entry + local) * nf;
            for (var k = 0u; k < nf; k++) {
                enc[l * nf + k] += w * table[e + k];
            }
        }
    }
}

// Density MLP: `enc` → hidden (ReLU) → `dens` (log-density, 15 geometry features).
fn density_mlp() {
    let din = params.density_in;
    let hid = params.density_hidden;
    let w0 = params.density_offset;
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

// The hierarchical query's light decoder at unit-cube point `u`: the coarse levels and a
// constant 1 → hidden (ReLU) → density (hierarchical.rs CoarseDensity::density).
fn coarse_density(u: vec3<f32>) -> f32 {
    let nl = params.coarse_levels;
    encode_levels(u, nl);
    let d = nl * params.grid_features;
    let din = d + 1u;
    let hid = params.coarse_hidden;
    let w0 = params.coarse_offset;
    var raw = 0.0;
    let w1 = w0 + hid * din;
    for (var o = 0u; o < hid; o++) {
        let row = w0 + o * din;
        var s = weights[row + d];
        for (var i = 0u; i < d; i++) {
            s += weights[row + i] * enc[i];
        }
        raw += weights[w1 + o] * max(s, 0.0);
    }
    return density_activation(raw);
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
    let hid = params.colour_hidden;
    var off = params.colour_offset;
    for (var l = 0u; l < params.colour_layers; l++) {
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
