use super::*;
use crate::rgba::RgbaImage;
use glam::Vec3;
use selvedge_types::camera::Camera;
use selvedge_types::scene::{DisplacementField, SheetSpec};

const LIGHT: [f64; 3] = [-0.55, 0.45, 0.70];
const RES: u32 = 128;

fn truth(n: DVec3) -> f64 {
    0.3 + 0.75 * n.dot(DVec3::from_array(LIGHT).normalize()).max(0.0)
}

/// A piecewise-constant design: 5 cm tiles of three greys and a red, scattered by a
/// hash of the tile.
fn albedo(s: f64, t: f64) -> [f64; 3] {
    let (i, j) = ((s / 0.05).floor() as i64 as u64, (t / 0.05).floor() as i64 as u64);
    let h = (i.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ j.wrapping_mul(0xc2b2_ae3d_27d4_eb4f))
        .wrapping_mul(0x1656_67b1_9e37_79f9);
    match h >> 62 {
        0 => [0.15; 3],
        1 => [0.45; 3],
        2 => [0.8; 3],
        _ => [0.6, 0.15, 0.12],
    }
}

/// A 1 m × 1 m sheet with folds along both axes (rest normals within ~20° of +z) and
/// views of it rendered as albedo × `truth`, in sRGB.
fn folded_scene(views: usize) -> (RestSheet, Vec<Frame>) {
    let sheet = SheetSpec {
        width_m: 1.0,
        height_m: 1.0,
        origin_m: [-0.5, -0.5, 0.0],
        s_axis: [1.0, 0.0, 0.0],
        t_axis: [0.0, 1.0, 0.0],
        band_m: 0.03,
        rest_offset: None,
    };
    // Fold wavelengths incommensurate with the 5 cm tiles (a design whose edges sat at
    // the same fold phase everywhere would bias any edge-avoiding sampling).
    let (kx, ky) = (std::f64::consts::TAU / 0.37, std::f64::consts::TAU / 0.29);
    let folds = DisplacementField::from_fn(121, 121, 1.0, 1.0, |s, t| {
        [0.0, 0.0, 0.009 * (kx * s).cos() + 0.006 * (ky * t + 1.0).cos()]
    })
    .expect("field");
    let rest = RestSheet::new(&sheet, Some(folds)).expect("rest");
    let zero = DisplacementField::zeros(3, 3, 1.0, 1.0).expect("zero");
    let map = rest.deform(&zero, "zero").expect("map");
    let frames = (0..views)
        .map(|v| {
            let a = v as f32 * 0.9;
            let eye = Vec3::new(0.6 * a.cos(), 0.5 * a.sin(), 1.6);
            let cam = Camera::look_at(eye, Vec3::ZERO, Vec3::Y, 0.8, RES, RES);
            let n = (RES * RES) as usize;
            let mut rgba = vec![0f32; n * 4];
            for p in 0..n {
                let ray = cam.pixel_ray(p as u32 % RES, p as u32 / RES);
                if let Some(hit) = map.intersect(&ray, 0.5, 4.0) {
                    let [s, t] = hit.material;
                    let e = truth(rest.normal_at(s, t));
                    let c = albedo(s, t).map(|v| super::super::linear_to_srgb((v * e) as f32));
                    rgba[4 * p..4 * p + 4].copy_from_slice(&[c[0], c[1], c[2], 1.0]);
                }
            }
            Frame {
                name: format!("v{v}"),
                image_path: format!("v{v}.png").into(),
                camera: cam,
                image: RgbaImage::from_rgba_f32(RES, RES, &rgba).expect("image"),
            }
        })
        .collect();
    (rest, frames)
}

/// d log E / d n at the sheet normal +z, per tangent axis (x, y): what reshading a
/// tilted normal depends on to first order.
fn slopes(l: &SheetLighting) -> [f64; 2] {
    let e0 = l.irradiance(DVec3::Z)[1];
    let h = 1e-4;
    let dx = (l.irradiance(DVec3::new(h, 0.0, 1.0).normalize())[1] - e0) / h / e0;
    let dy = (l.irradiance(DVec3::new(0.0, h, 1.0).normalize())[1] - e0) / h / e0;
    [dx, dy]
}

#[test]
fn the_fit_recovers_how_the_light_changes_across_the_sheet() {
    let (rest, frames) = folded_scene(6);
    let fit = fit_lighting(&frames, &rest, &LightingFitOptions::default()).expect("fit");
    assert!(fit.points[0] > 500 && fit.points[1] == 0, "{:?}", fit.points);
    assert!(fit.normal_spread_deg > 8.0 && fit.normal_spread_deg < 30.0, "{}", fit.normal_spread_deg);
    let l = DVec3::from_array(LIGHT).normalize();
    let want = [0.75 * l.x / truth(DVec3::Z), 0.75 * l.y / truth(DVec3::Z)];
    let got = slopes(&fit.lighting);
    for a in 0..2 {
        assert!((got[a] - want[a]).abs() < 0.1 * want[a].abs() + 0.02, "axis {a}: {got:?} vs {want:?}");
    }
    // The part along the sheet normal is the prior's: half of E₀ at n₀ falls with
    // cos θ; and the design's colours do not leak into the white light.
    let c = fit.lighting.coefficients;
    let e0 = fit.lighting.irradiance(DVec3::Z)[1];
    assert!((c[2][1] as f64 * 0.488_602_5 - 0.5 * e0).abs() < 1e-3 * e0, "{c:?}");
    for k in [1, 3] {
        assert!((c[k][0] / c[0][0] - c[k][1] / c[0][1]).abs() < 0.05, "{c:?}");
    }
}

#[test]
fn a_sheet_nobody_saw_is_an_error_that_says_so() {
    let (rest, mut frames) = folded_scene(1);
    for f in &mut frames {
        f.camera = Camera::look_at(Vec3::new(0.0, 0.0, -3.0), Vec3::new(0.0, 0.0, -6.0), Vec3::Y, 0.8, 96, 96);
    }
    let err = fit_lighting(&frames, &rest, &LightingFitOptions::default()).expect_err("unseen");
    assert!(err.to_string().contains("same frame"), "{err}");
    assert!(fit_lighting(&[], &rest, &LightingFitOptions::default()).is_err());
}
