//! How the visitor moves the view: an orbit about a point of interest (a drag, arrow
//! keys, a scripted turn) and a pinch zoom that narrows the field of view (the paper's
//! "dynamic scaling"), applied to a dataset's or the station's [`Camera`]. The window and
//! the ray-cache benchmarks move their cameras through it.

use glam::{Mat3, Quat, Vec3};
use selvedge_types::camera::Camera;

/// Narrowest and widest zoom relative to the starting camera.
const ZOOM_RANGE: (f32, f32) = (0.25, 8.0);

/// A camera orbiting `target` about the world `up` axis and zooming by focal length.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraRig {
    start: Camera,
    target: Vec3,
    up: Vec3,
    yaw: f32,
    pitch: f32,
    zoom: f32,
}

fn rotation(c: &Camera) -> Mat3 {
    let m = c.c2w;
    Mat3::from_cols(
        Vec3::new(m[0][0], m[1][0], m[2][0]),
        Vec3::new(m[0][1], m[1][1], m[2][1]),
        Vec3::new(m[0][2], m[1][2], m[2][2]),
    )
}

impl CameraRig {
    /// A rig that starts at `camera` and orbits `target`; the orbit's vertical axis is
    /// the camera's own up direction (a tapestry stays upright while the visitor walks
    /// round it).
    pub fn new(camera: Camera, target: Vec3) -> Self {
        let up = rotation(&camera).y_axis.normalize_or(Vec3::Y);
        CameraRig { start: camera, target, up, yaw: 0.0, pitch: 0.0, zoom: 1.0 }
    }

    /// A rig about the point of the view axis closest to `centre` (e.g. the scene box's
    /// centre), so the start view is unchanged and the orbit keeps the scene in view.
    pub fn about(camera: Camera, centre: Vec3) -> Self {
        let (o, f) = (camera.position(), camera.forward());
        let d = (centre - o).dot(f).max(1e-3);
        Self::new(camera, o + f * d)
    }

    /// Turns the view by `yaw` about the vertical axis and `pitch` about the camera's
    /// right axis (radians); pitch stays within ±85° of the start.
    pub fn orbit(&mut self, yaw: f32, pitch: f32) {
        if yaw.is_finite() && pitch.is_finite() {
            self.yaw += yaw;
            self.pitch = (self.pitch + pitch).clamp(-1.48, 1.48);
        }
    }

    /// Multiplies the zoom (focal length) by `factor` (a pinch's scale), within 1/4–8×
    /// of the start.
    pub fn pinch(&mut self, factor: f32) {
        if factor.is_finite() && factor > 0.0 {
            self.zoom = (self.zoom * factor).clamp(ZOOM_RANGE.0, ZOOM_RANGE.1);
        }
    }

    /// Back to the starting view.
    pub fn reset(&mut self) {
        (self.yaw, self.pitch, self.zoom) = (0.0, 0.0, 1.0);
    }

    /// The current zoom relative to the start.
    pub fn zoom(&self) -> f32 {
        self.zoom
    }

    /// The camera now, at `width`×`height` (the start camera's intrinsics rescaled).
    pub fn camera(&self, width: u32, height: u32) -> Camera {
        let base = self.start.resized(width, height);
        let r0 = rotation(&base);
        let right = r0.x_axis;
        let turn = Quat::from_axis_angle(self.up, self.yaw) * Quat::from_axis_angle(right, self.pitch);
        let r = Mat3::from_quat(turn) * r0;
        let eye = self.target + turn * (base.position() - self.target);
        let mut c = base;
        for (row, v) in c.c2w.iter_mut().enumerate() {
            *v = [r.x_axis[row], r.y_axis[row], r.z_axis[row], eye[row]];
        }
        c.fx *= self.zoom;
        c.fy *= self.zoom;
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn start() -> Camera {
        Camera::look_at(Vec3::new(0.0, 0.2, 3.0), Vec3::ZERO, Vec3::Y, 0.8, 64, 48)
    }

    #[test]
    fn no_motion_is_the_start_camera() {
        let rig = CameraRig::about(start(), Vec3::ZERO);
        let c = rig.camera(64, 48);
        let s = start();
        for r in 0..3 {
            for k in 0..4 {
                assert!((c.c2w[r][k] - s.c2w[r][k]).abs() < 1e-6, "{:?} vs {:?}", c.c2w, s.c2w);
            }
        }
        assert_eq!((c.fx, c.cx), (s.fx, s.cx));
    }

    #[test]
    fn an_orbit_keeps_the_target_centred_and_the_distance() {
        let mut rig = CameraRig::new(start(), Vec3::ZERO);
        rig.orbit(0.3, 0.1);
        let c = rig.camera(64, 48);
        let to_target = (Vec3::ZERO - c.position()).normalize();
        assert!(to_target.dot(c.forward()) > 0.9999, "the target stays on the view axis");
        assert!((c.position().length() - start().position().length()).abs() < 1e-5);
        // A quarter turn about the vertical axis moves the eye from +z to +x.
        let mut rig = CameraRig::new(Camera::look_at(Vec3::Z * 3.0, Vec3::ZERO, Vec3::Y, 0.8, 8, 8), Vec3::ZERO);
        rig.orbit(std::f32::consts::FRAC_PI_2, 0.0);
        let p = rig.camera(8, 8).position();
        assert!((p - Vec3::X * 3.0).length() < 1e-5, "{p}");
    }

    #[test]
    fn pinch_scales_the_focal_length_within_limits() {
        let mut rig = CameraRig::new(start(), Vec3::ZERO);
        rig.pinch(1.5);
        assert!((rig.camera(64, 48).fx - 1.5 * start().fx).abs() < 1e-3);
        for _ in 0..40 {
            rig.pinch(2.0);
        }
        assert_eq!(rig.zoom(), 8.0);
        rig.pinch(f32::NAN);
        rig.pinch(-1.0);
        rig.orbit(f32::INFINITY, 0.0);
        assert_eq!(rig.zoom(), 8.0);
        assert!(rig.camera(64, 48).c2w.iter().flatten().all(|v| v.is_finite()));
        rig.reset();
        assert_eq!(rig.camera(64, 48).fx, start().fx);
    }
}
