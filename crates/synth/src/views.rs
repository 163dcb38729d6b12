//! Camera placement: views on a spherical cap in front of the sheet (+n side), all looking
//! at the sheet centre with the sheet's t axis up.

use glam::Vec3;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use selvedge_types::camera::Camera;
use selvedge_types::scene::SheetSpec;

/// Horizontal field of view of every generated camera, radians.
pub const CAMERA_ANGLE_X: f32 = 0.8;
/// Largest angle between a view direction and the sheet normal, radians (35°).
pub const MAX_POLAR: f64 = 35.0 * std::f64::consts::PI / 180.0;
/// Relative spread of camera distances around the rig's distance (±5 %).
const DISTANCE_SPREAD: f64 = 0.05;
/// Out-of-plane margin (folds, deformation) the framing allows for, metres.
const FRAMING_DEPTH_M: f64 = 0.04;
/// Fraction of the half-image the sheet may use from the worst view (the rest is margin).
const FRAMING_FILL: f64 = 0.9;

/// The cap of camera positions around a sheet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewRig {
    /// World point every camera looks at (the sheet centre).
    pub center: [f64; 3],
    /// Sheet normal (the cap's axis).
    pub normal: [f64; 3],
    /// Sheet s axis.
    pub s_axis: [f64; 3],
    /// Sheet t axis (the cameras' up direction).
    pub t_axis: [f64; 3],
    /// Nominal distance from the centre, metres; each view is within ±5 % of it.
    pub distance_m: f64,
    /// Largest polar angle from the normal, radians.
    pub max_polar: f64,
    /// Horizontal field of view, radians.
    pub camera_angle_x: f32,
    /// Image width and height, pixels.
    pub resolution: u32,
}

impl ViewRig {
    /// A rig for `sheet` with square `resolution`² images, its distance chosen as the
    /// smallest that keeps the whole sheet (± a few cm of folds) inside the central 90 % of
    /// the image from every position on the cap.
    pub fn for_sheet(sheet: &SheetSpec, resolution: u32) -> Self {
        let mut rig = ViewRig {
            center: sheet.center(),
            normal: sheet.normal(),
            s_axis: sheet.s_axis,
            t_axis: sheet.t_axis,
            distance_m: 0.0,
            max_polar: MAX_POLAR,
            camera_angle_x: CAMERA_ANGLE_X,
            resolution: resolution.max(1),
        };
        let mut corners = Vec::with_capacity(8);
        for s in [0.0, sheet.width_m] {
            for t in [0.0, sheet.height_m] {
                for n in [-FRAMING_DEPTH_M, FRAMING_DEPTH_M] {
                    corners.push(sheet.world_point(s, t, [0.0, 0.0, n]));
                }
            }
        }
        let diag = sheet.width_m.hypot(sheet.height_m);
        let limit = FRAMING_FILL * (0.5 * f64::from(CAMERA_ANGLE_X)).tan();
        let mut d = 0.5 * diag;
        'search: for _ in 0..2000 {
            rig.distance_m = d;
            for polar in [0.0, 0.5 * MAX_POLAR, MAX_POLAR] {
                for a in 0..24 {
                    let cam = rig.camera(polar, a as f64 * std::f64::consts::TAU / 24.0, 1.0 - DISTANCE_SPREAD);
                    if corners.iter().any(|&p| projected_extent(&cam, p) > limit) {
                        d *= 1.01;
                        continue 'search;
                    }
                }
            }
            break;
        }
        rig
    }

    /// The camera at polar angle `polar` from the normal, azimuth `azimuth` (from the s
    /// axis towards t) and `distance_scale` × the rig's distance.
    pub fn camera(&self, polar: f64, azimuth: f64, distance_scale: f64) -> Camera {
        let (sp, cp) = polar.sin_cos();
        let (sa, ca) = azimuth.sin_cos();
        let r = self.distance_m * distance_scale;
        let eye: [f64; 3] = std::array::from_fn(|k| {
            self.center[k] + r * (cp * self.normal[k] + sp * (ca * self.s_axis[k] + sa * self.t_axis[k]))
        });
        Camera::look_at(
            v3(eye),
            v3(self.center),
            v3(self.t_axis),
            self.camera_angle_x,
            self.resolution,
            self.resolution,
        )
    }

    /// `count` training views spread evenly over the cap (a Fibonacci spiral of equal-area
    /// cells), each jittered within its cell by `seed`.
    pub fn train_cameras(&self, count: usize, seed: u64) -> Vec<Camera> {
        let mut rng = Pcg64::seed_from_u64(seed ^ 0x7a41_0000_0000_0001);
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        let phi0 = rng.gen_range(0.0..std::f64::consts::TAU);
        let one_minus_cos = 1.0 - self.max_polar.cos();
        (0..count)
            .map(|k| {
                let f = (k as f64 + 0.5 + rng.gen_range(-0.35..0.35)) / count as f64;
                let polar = (1.0 - f.clamp(0.0, 1.0) * one_minus_cos).acos();
                let azimuth = phi0 + golden * k as f64 + rng.gen_range(-0.15..0.15);
                let scale = 1.0 + DISTANCE_SPREAD * rng.gen_range(-1.0..1.0);
                self.camera(polar, azimuth, scale)
            })
            .collect()
    }

    /// `count` held-out views at seeded random positions on the cap (uniform by area).
    pub fn test_cameras(&self, count: usize, seed: u64) -> Vec<Camera> {
        let mut rng = Pcg64::seed_from_u64(seed ^ 0x7e57_0000_0000_0002);
        let one_minus_cos = 1.0 - self.max_polar.cos();
        (0..count)
            .map(|_| {
                let polar = (1.0 - rng.gen_range(0.0..1.0) * one_minus_cos).acos();
                let azimuth = rng.gen_range(0.0..std::f64::consts::TAU);
                let scale = 1.0 + DISTANCE_SPREAD * rng.gen_range(-1.0..1.0);
                self.camera(polar, azimuth, scale)
            })
            .collect()
    }

    /// Size of one pixel on the sheet, metres, from the nearest camera position looking
    /// straight at the centre.
    pub fn pixel_footprint_m(&self) -> f64 {
        let d = self.distance_m * (1.0 - DISTANCE_SPREAD);
        2.0 * d * (0.5 * f64::from(self.camera_angle_x)).tan() / f64::from(self.resolution)
    }
}

/// Largest |x|, |y| of a world point in the camera's normalised image plane (the image
/// edge is at tan(fov/2)); infinite for points behind the camera.
fn projected_extent(cam: &Camera, p: [f64; 3]) -> f64 {
    match cam.project(v3(p)) {
        Some(([px, py], _)) => f64::from(((px - cam.cx) / cam.fx).abs().max(((py - cam.cy) / cam.fy).abs())),
        None => f64::INFINITY,
    }
}

fn v3(a: [f64; 3]) -> Vec3 {
    Vec3::new(a[0] as f32, a[1] as f32, a[2] as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sheet() -> SheetSpec {
        SheetSpec { rest_offset: None, ..crate::dataset::tapestry_scene().sheet }
    }

    #[test]
    fn every_view_frames_the_sheet_with_a_margin() {
        let sh = sheet();
        let rig = ViewRig::for_sheet(&sh, 64);
        assert!(rig.distance_m > 1.5 && rig.distance_m < 3.5, "{}", rig.distance_m);
        let limit = (0.5 * f64::from(CAMERA_ANGLE_X)).tan();
        let mut cams = rig.train_cameras(60, 1);
        cams.extend(rig.test_cameras(12, 1));
        let mut worst = 0.0f64;
        for cam in &cams {
            let eye = cam.position();
            let off = [eye.x as f64 - rig.center[0], eye.y as f64 - rig.center[1], eye.z as f64 - rig.center[2]];
            let r = (off[0] * off[0] + off[1] * off[1] + off[2] * off[2]).sqrt();
            assert!(off[2] / r >= MAX_POLAR.cos() - 1e-6, "outside the cap");
            for s in [0.0, 1.0] {
                for t in [0.0, 1.4] {
                    worst = worst.max(projected_extent(cam, sh.world_point(s, t, [0.0; 3])) / limit);
                }
            }
        }
        // In view with a margin, and filling a good part of the image.
        assert!(worst < 0.92 && worst > 0.6, "worst extent {worst}");
    }

    #[test]
    fn views_are_seeded() {
        let rig = ViewRig::for_sheet(&sheet(), 32);
        assert_eq!(rig.train_cameras(5, 3), rig.train_cameras(5, 3));
        assert_ne!(rig.train_cameras(5, 3), rig.train_cameras(5, 4));
        assert_ne!(rig.test_cameras(5, 3), rig.train_cameras(5, 3));
    }
}
