//! A fingertip's screen position → the material point of the fabric under it: through
//! the camera of the frame the visitor was looking at, to the visible surface of that
//! frame's ray records (its depth), mapped back through the deformation it showed; where
//! that frame saw no fabric at the pixel, to the first crossing of the deformed
//! mid-surface instead.

use glam::{DVec3, Vec3};
use selvedge_core::deform::{RestSheet, SheetDeformation};
use selvedge_types::camera::Camera;

/// What the render stage hands back to interaction after each frame: its camera and
/// per-pixel depth (the ray distance of the visible surface, 0 where it saw nothing).
#[derive(Debug, Clone, PartialEq)]
pub struct PickFrame {
    /// The frame's camera.
    pub camera: Camera,
    /// Row-major depth, `camera.width × camera.height`.
    pub depth: Vec<f32>,
}

/// Where a fingertip touches the fabric.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TouchHit {
    /// Material coordinates (s, t), metres.
    pub material: [f64; 2],
    /// Distance from the camera along the ray, metres.
    pub distance_m: f64,
    /// The ray's unit direction (world).
    pub dir: [f64; 3],
    /// Whether the last frame's depth gave it (else the mid-surface crossing did).
    pub from_frame: bool,
}

/// Screen (x, y in 0..1, y down) → the continuous pixel position of `camera`.
pub fn screen_to_pixel(camera: &Camera, screen: [f64; 2]) -> [f32; 2] {
    [(screen[0] * f64::from(camera.width)) as f32, (screen[1] * f64::from(camera.height)) as f32]
}

/// The fabric point under `screen` in `frame`, on the sheet deformed as `map` says (the
/// deformation `frame` showed). `None` when the finger is off the image, the ray misses
/// the fabric, or the input is not finite.
pub fn pick(frame: &PickFrame, map: &SheetDeformation<'_>, screen: [f64; 2]) -> Option<TouchHit> {
    if !screen.iter().all(|v| v.is_finite() && (0.0..=1.0).contains(v)) {
        return None;
    }
    let cam = &frame.camera;
    let [px, py] = screen_to_pixel(cam, screen);
    let ray = cam.ray_through(px, py);
    let dir = ray.dir.as_dvec3();
    let (i, j) = ((px as u32).min(cam.width.saturating_sub(1)), (py as u32).min(cam.height.saturating_sub(1)));
    let depth = frame.depth.get((i + j * cam.width) as usize).copied().unwrap_or(0.0);
    if depth > 0.0 && depth.is_finite() {
        let x = ray.origin.as_dvec3() + dir * f64::from(depth);
        if let Some(material) = map.material_at(x) {
            return Some(TouchHit { material, distance_m: f64::from(depth), dir: dir.to_array(), from_frame: true });
        }
    }
    let far = scene_reach(cam, map.rest());
    map.intersect(&ray, 0.0, far).map(|h| TouchHit {
        material: h.material,
        distance_m: h.t,
        dir: dir.to_array(),
        from_frame: false,
    })
}

/// How far along a ray the sheet can be: the camera's distance to the sheet's farthest
/// corner plus the band and a deep press's margin.
fn scene_reach(cam: &Camera, rest: &RestSheet) -> f64 {
    let o = cam.position().as_dvec3();
    let s = rest.sheet();
    let corners = [[0.0, 0.0], [s.width_m, 0.0], [0.0, s.height_m], [s.width_m, s.height_m]];
    let far = corners.iter().map(|c| (rest.world_from_material(c[0], c[1], 0.0) - o).length()).fold(0.0, f64::max);
    far + s.band_m + 1.0
}

/// The metres one pixel of `camera` spans on a surface `distance_m` away along `dir`,
/// facing `normal` (world): the footprint along the ray divided by the incidence cosine
/// (capped at 80°, where a contact would smear across the sheet).
pub fn pixel_footprint(camera: &Camera, distance_m: f64, dir: DVec3, normal: DVec3) -> f64 {
    let f = f64::from(camera.fx.max(1e-6));
    let cos = dir.dot(normal).abs().max(80f64.to_radians().cos());
    distance_m / f / cos.sqrt()
}

/// A camera's right and down axes in the world (screen x and y).
pub fn screen_axes(camera: &Camera) -> (DVec3, DVec3) {
    let m = camera.c2w;
    let right = Vec3::new(m[0][0], m[1][0], m[2][0]).as_dvec3();
    let up = Vec3::new(m[0][1], m[1][1], m[2][1]).as_dvec3();
    (right, -up)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use selvedge_types::scene::{DisplacementField, SheetSpec};

    /// The demo tapestry's flat rest sheet (1.0 × 1.4 m, facing +z), for the tests here
    /// and in the interaction stage.
    pub(crate) fn rest() -> RestSheet {
        let sheet = SheetSpec {
            width_m: 1.0,
            height_m: 1.4,
            origin_m: [-0.5, -0.7, 0.0],
            s_axis: [1.0, 0.0, 0.0],
            t_axis: [0.0, 1.0, 0.0],
            band_m: 0.02,
            rest_offset: None,
        };
        RestSheet::new(&sheet, None).unwrap_or_else(|e| panic!("{e}"))
    }

    fn camera() -> Camera {
        Camera::look_at(Vec3::new(0.0, 0.0, 2.0), Vec3::ZERO, Vec3::Y, 0.8, 64, 64)
    }

    #[test]
    fn depth_and_the_mid_surface_give_the_same_point_and_off_screen_is_none() {
        let rest = rest();
        let zero = DisplacementField::zeros(3, 3, 1.0, 1.4).unwrap_or_else(|e| panic!("{e}"));
        let map = rest.deform(&zero, "zero").unwrap_or_else(|e| panic!("{e}"));
        let cam = camera();
        let blank = PickFrame { camera: cam, depth: vec![0.0; 64 * 64] };
        let screen = [0.7, 0.25];
        let by_surface = pick(&blank, &map, screen).unwrap_or_else(|| panic!("missed"));
        assert!(!by_surface.from_frame);
        // A depth image with the same surface at that pixel.
        let mut depth = vec![0.0; 64 * 64];
        let [px, py] = screen_to_pixel(&cam, screen);
        depth[(px as usize) + 64 * (py as usize)] = by_surface.distance_m as f32;
        let by_frame = pick(&PickFrame { camera: cam, depth }, &map, screen).unwrap_or_else(|| panic!("missed"));
        assert!(by_frame.from_frame);
        for k in 0..2 {
            assert!((by_frame.material[k] - by_surface.material[k]).abs() < 1e-6);
        }
        // Screen right of centre and up: material s > 0.5, t > 0.7 (t runs up the sheet).
        assert!(by_surface.material[0] > 0.5 && by_surface.material[1] > 0.7, "{:?}", by_surface.material);
        assert_eq!(pick(&blank, &map, [1.2, 0.5]), None);
        assert_eq!(pick(&blank, &map, [f64::NAN, 0.5]), None);
    }
}
