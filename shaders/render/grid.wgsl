// The render kernel's geometry: the ray against the scene box, and the occupancy grid's
// cells (which are occupied, which the deformation marks, where a ray leaves one).
// Part of the render kernel; see params.wgsl.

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
    let lo = params.box_min;
    let hi = params.box_max;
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
    let q = (p - params.box_min) / params.cell_size;
    let r = params.occupancy_cells;
    let inside = all(q >= vec3<f32>(0.0)) && all(q <= vec3<f32>(r));
    // Points on the far faces belong to the last cell.
    let c = min(vec3<u32>(max(q, vec3<f32>(0.0))), r - vec3<u32>(1u));
    return Cell(c, inside);
}

fn cell_index(c: vec3<u32>) -> u32 {
    return c.x + params.occupancy_cells.x * (c.y + params.occupancy_cells.y * c.z);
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
    let size = params.cell_size;
    let lo = params.box_min + vec3<f32>(c) * size;
    return min(exit_axis(lo.x, size, o.x, d.x), min(exit_axis(lo.y, size, o.y, d.y), exit_axis(lo.z, size, o.z, d.z)));
}
