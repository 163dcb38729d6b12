//! The scene box derived from the cameras when the file gives none.
//!
//! Centre: the point closest, in least squares, to every camera's optical axis (where an
//! inward-looking capture converges). Half-extent of the cube: mean camera distance to
//! that centre × tan(half the horizontal field of view) × 1.1, i.e. a little more than
//! what a camera sees at the centre's depth, capped at 0.9 × the smallest L∞ distance
//! from a camera to the centre so that every camera stays outside the box. For the
//! Blender synthetic scenes (radius ≈ 4.03, camera_angle_x ≈ 0.6911) this is ≈ ±1.6.

use glam::{DMat3, DVec3, Vec3};

use selvedge_types::camera::{Aabb, Camera};

/// Margin on the visible half-width at the centre's depth.
const FOV_MARGIN: f64 = 1.1;
/// Largest half-extent, as a fraction of the nearest camera's L∞ distance to the centre.
const CAMERA_CLEARANCE: f64 = 0.9;
/// Below this determinant of the mean normal matrix, the optical axes are (nearly)
/// parallel and do not meet anywhere.
const MIN_AXIS_SPREAD: f64 = 1e-6;

/// Derives the cube described in the module docs, or says why the cameras cannot give one.
pub(super) fn box_from_cameras<'a>(cams: impl IntoIterator<Item = &'a Camera>) -> Result<Aabb, String> {
    let cams: Vec<&Camera> = cams.into_iter().collect();
    if cams.is_empty() {
        return Err("there are no cameras".into());
    }
    let n = cams.len() as f64;
    let pos = |c: &Camera| c.position().as_dvec3();
    let dir = |c: &Camera| c.forward().as_dvec3().normalize();

    // Σ (I − d dᵀ) p = Σ (I − d dᵀ) o minimises the squared distances to the axes.
    let mut a = DMat3::ZERO;
    let mut rhs = DVec3::ZERO;
    for c in &cams {
        let d = dir(c);
        let proj = DMat3::IDENTITY - DMat3::from_cols(d * d.x, d * d.y, d * d.z);
        a += proj;
        rhs += proj * pos(c);
    }
    let mean = a * (1.0 / n);
    if mean.determinant() < MIN_AXIS_SPREAD {
        return Err("the optical axes are (nearly) parallel, so they meet nowhere".into());
    }
    let centre = mean.inverse() * (rhs / n);
    if !centre.is_finite() {
        return Err("the optical axes have no well-defined closest point".into());
    }
    let ahead: f64 = cams.iter().map(|c| (centre - pos(c)).dot(dir(c))).sum::<f64>() / n;
    if ahead <= 0.0 {
        return Err("the point nearest the optical axes lies behind the cameras".into());
    }
    let mean_dist = cams.iter().map(|c| (centre - pos(c)).length()).sum::<f64>() / n;
    let mean_tan = cams.iter().map(|c| 0.5 * c.width as f64 / c.fx as f64).sum::<f64>() / n;
    let min_linf = cams.iter().map(|c| (pos(c) - centre).abs().max_element()).fold(f64::INFINITY, f64::min);
    let half = (mean_dist * mean_tan * FOV_MARGIN).min(CAMERA_CLEARANCE * min_linf);
    if !(half > 0.0 && half.is_finite()) {
        return Err(format!("a camera sits at the derived centre {centre:?}"));
    }
    let c = centre.as_vec3();
    let h = Vec3::splat(half as f32);
    Ok(Aabb::new(c - h, c + h))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Cameras on a sphere of `radius` looking at `target`, spread over the upper
    /// hemisphere like the Blender synthetic scenes.
    fn sphere_cameras(radius: f32, target: Vec3, angle_x: f32) -> Vec<Camera> {
        let mut out = Vec::new();
        for k in 0..40 {
            let az = k as f32 * 2.399_963; // golden angle
            let el = 0.1 + 1.3 * (k as f32 / 40.0);
            let dir = Vec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
            out.push(Camera::look_at(target + radius * dir, target, Vec3::Z, angle_x, 800, 800));
        }
        out
    }

    #[test]
    fn blender_like_cameras_give_about_plus_minus_1_6() {
        let cams = sphere_cameras(4.031_129, Vec3::ZERO, 0.691_111_2);
        let b = box_from_cameras(&cams).expect("box");
        assert!(b.center().length() < 1e-4, "{b:?}");
        let half = 0.5 * b.size();
        for k in 0..3 {
            assert!(half[k] > 1.4 && half[k] < 1.65, "{b:?}");
        }
        assert!(b.contains(Vec3::splat(1.5)) && b.contains(Vec3::splat(-1.5)));
        for c in &cams {
            assert!(!b.contains(c.position()));
        }
    }

    #[test]
    fn off_centre_target_moves_the_box() {
        let t = Vec3::new(1.0, -2.0, 0.5);
        let b = box_from_cameras(&sphere_cameras(3.0, t, 0.8)).expect("box");
        assert!((b.center() - t).length() < 1e-4, "{b:?}");
    }

    #[test]
    fn close_cameras_cap_the_box() {
        // A very wide lens would give a box reaching past the cameras; the cap keeps it inside.
        let cams = sphere_cameras(2.0, Vec3::ZERO, 3.0);
        let b = box_from_cameras(&cams).expect("box");
        for c in &cams {
            assert!(!b.contains(c.position()), "{b:?} holds {:?}", c.position());
        }
    }

    #[test]
    fn parallel_or_outward_cameras_are_refused() {
        let id = |x: f32| [[1.0, 0.0, 0.0, x], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]];
        let cams: Vec<Camera> = (0..5).map(|k| Camera::from_fov_x(id(k as f32), 0.7, 8, 8)).collect();
        assert!(box_from_cameras(&cams).expect_err("parallel").contains("parallel"));
        let out: Vec<Camera> = (0..8)
            .map(|k| {
                let a = k as f32 * 0.785;
                let p = Vec3::new(a.cos(), a.sin(), 0.0);
                Camera::look_at(p, 2.0 * p, Vec3::Z, 0.7, 8, 8)
            })
            .collect();
        assert!(box_from_cameras(&out).expect_err("outward").contains("behind"));
    }
}
