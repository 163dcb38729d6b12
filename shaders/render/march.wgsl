// The kernel's entry points: `march` walks each ray's sample lattice and composites the
// samples front to back; `resolve` turns the sums into pixels and ray records; `coarse`
// is the hierarchical query's coarse pass, which plans each pixel's fine job.
// Part of the render kernel; see params.wgsl.

struct Ray {
    origin: vec3<f32>,
    dir: vec3<f32>,
}

// The ray through the centre of `pixel` (camera.rs: Camera::ray_through).
fn pixel_ray(pixel: u32) -> Ray {
    let width = params.width;
    let i = pixel % width;
    let j = pixel / width;
    let dc = vec3<f32>((f32(i) + 0.5 - params.cx) / params.fx, -((f32(j) + 0.5 - params.cy) / params.fy), -1.0);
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
    // The rest normal of a turning fabric sample (for reshading).
    rest_normal: vec3<f32>,
    // Lattice index of the next point to visit.
    next_k: f32,
    // Loop iterations the in-plane solves took.
    work: u32,
}

// Decides lattice point k of the ray (sampler.rs walk_lattice + deform/sampler.rs march).
fn visit_point(origin: vec3<f32>, dir: vec3<f32>, kk: f32, t: f32) -> Visit {
    let id = mat3x3<f32>(vec3<f32>(1.0, 0.0, 0.0), vec3<f32>(0.0, 1.0, 0.0), vec3<f32>(0.0, 0.0, 1.0));
    let p = origin + dir * t;
    var v = Visit(false, p, false, id, vec3<f32>(0.0, 0.0, 1.0), kk + 1.0, 0u);
    let cell = cell_of(p);
    if !cell.inside {
        return v;
    }
    let i = cell_index(cell.c);
    if deform.deformed == 0u || !marked_index(i) {
        if occupied_index(i) {
            v.sampled = true;
        } else {
            // Jump to the first lattice point past the empty cell's exit.
            let step = params.step;
            let k_next = ceil(exit_distance(cell.c, origin, dir) / step - params.jitter);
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
            v.rest_normal = m.rest_normal;
        }
    } else if m.kind == MAP_STATIC {
        v.sampled = occupied_index(i);
    }
    return v;
}

// Advances each ray by at most `samples_per_pass` samples and `walk_per_pass` units of walking
// work. The outer loop takes one sample per iteration, so the invocations of a SIMD
// group evaluate their networks together (on llvmpipe a group's loop iterations, the
// lanes' divergent ones included, count towards its cap).
@compute @workgroup_size(WORKGROUP_SIZE)
fn march(@builtin(global_invocation_id) gid: vec3<u32>) {
    let index = gid.x;
    let pixels = params.width * params.height;
    var pixel = index;
    var range = vec2<f32>(-3.0e38, 3.0e38);
    if params.job_count > 0u {
        if index >= params.job_count {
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
    let step = params.step;
    let jitter = params.jitter;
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
    if params.first_pass == 1u {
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
        for (var n = 0u; n < params.samples_per_pass; n++) {
            // Walk to the next sample.
            var v: Visit;
            var t = 0.0;
            var found = false;
            loop {
                t = (kk + jitter) * step;
                if t > t_end || taken >= params.max_samples || trans < params.min_transmittance {
                    taken |= RAY_DONE;
                    break;
                }
                if walked >= params.walk_per_pass {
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
            let u = (v.at - params.cube_origin) / params.cube_size;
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
            if w > params.min_weight {
                var view = dir;
                if v.turns {
                    // The colour network sees the direction in the canonical frame, Rᵀ d.
                    view = transpose(polar_rotation(v.gradient)) * dir;
                }
                var rgb = colour_mlp(view);
                if v.turns && params.lighting_offset != 0u {
                    // A lit model's sample shaded at its deformed normal.
                    rgb = reshade(rgb, v.rest_normal, view, deformed_normal(v.gradient, v.rest_normal), dir);
                }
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
    let pixels = params.width * params.height;
    var pixel = index;
    if params.job_count > 0u {
        if index >= params.job_count {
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

// The hierarchical query's coarse pass (hierarchical.rs; render/view.rs
// hierarchical_samples): walks each pixel's lattice as `march` does, groups its samples
// into bins of `coarse_factor` steps, evaluates the light decoder once per bin at its
// middle sample over the bin's occupied length, and composites the coarse weights until
// the coarse transmittance runs out. The fine job is the hull of the critical bins (each
// with the bin after it, two after the last), written to `out_rgba` (see params.wgsl). Passes end only between
// bins; the state is (lattice index, coarse transmittance, first bin, last bin) and
// (done, ., ., .).
@compute @workgroup_size(WORKGROUP_SIZE)
fn coarse(@builtin(global_invocation_id) gid: vec3<u32>) {
    let index = gid.x;
    let pixels = params.width * params.height;
    if index >= pixels {
        return;
    }
    let ray = pixel_ray(index);
    let origin = ray.origin;
    let dir = ray.dir;
    let hit = intersect_box(origin, dir);
    let step = params.step;
    let jitter = params.jitter;
    let bin = step * f32(params.coarse_factor);
    let base = STATE_WORDS * index;
    var kk = 0.0;
    var trans = 1.0;
    var first_bin = 3.0e38;
    var last_bin = -3.0e38;
    var done = false;
    if params.first_pass == 1u {
        if !(hit.ok && step > 0.0 && params.coarse_factor > 0u) {
            done = true;
        } else {
            kk = max(ceil(hit.t0 / step - jitter), 0.0);
        }
    } else {
        let s0 = ray_state[base];
        kk = s0.x;
        trans = s0.y;
        first_bin = s0.z;
        last_bin = s0.w;
        done = ray_state[base + 1u].x != 0.0;
    }
    var walked = 0u;
    var bins = 0u;
    while !done && walked < params.walk_per_pass && bins < params.samples_per_pass {
        // The next sampled lattice point: the first of a bin.
        var v: Visit;
        var t = 0.0;
        var found = false;
        loop {
            t = (kk + jitter) * step;
            if t > hit.t1 {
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
            done = true;
            break;
        }
        // The rest of its bin.
        let k_bin = floor(t / bin);
        var count = 1u;
        bin_points[0] = v.at;
        loop {
            let tn = (kk + jitter) * step;
            if tn > hit.t1 || floor(tn / bin) != k_bin {
                break;
            }
            let w = visit_point(origin, dir, kk, tn);
            walked += 1u + w.work;
            kk = w.next_k;
            if w.sampled {
                bin_points[min(count, MAX_BIN_POINTS - 1u)] = w.at;
                count += 1u;
            }
        }
        bins += 1u;
        // The bin's middle sample, index count / 2 (as the CPU picks it).
        let middle = bin_points[min(count / 2u, MAX_BIN_POINTS - 1u)];
        let sigma = coarse_density((middle - params.cube_origin) / params.cube_size);
        let alpha = 1.0 - exp(-sigma * (f32(count) * step));
        let weight = trans * alpha;
        trans = trans * (1.0 - alpha);
        let last = trans < params.min_transmittance;
        if weight >= CRITICAL_WEIGHT || last {
            first_bin = min(first_bin, k_bin);
            last_bin = max(last_bin, k_bin + select(1.0, 2.0, last));
        }
        if last {
            done = true;
        }
    }
    if done {
        var job = vec4<u32>(index, bitcast<u32>(1.0), bitcast<u32>(0.0), 1u);
        if first_bin <= last_bin {
            job.y = bitcast<u32>(first_bin * bin);
            job.z = bitcast<u32>((last_bin + 1.0) * bin - 0.5 * step);
        }
        out_rgba[index] = bitcast<vec4<f32>>(job);
    } else {
        atomicAdd(&active_rays, 1u);
    }
    ray_state[base] = vec4<f32>(kk, trans, first_bin, last_bin);
    ray_state[base + 1u] = vec4<f32>(select(0.0, 1.0, done), 0.0, 0.0, 0.0);
}
