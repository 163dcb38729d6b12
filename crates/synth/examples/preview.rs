//! Renders one preview PNG of the synthetic tapestry from a chosen position on the cap.
//!
//! `cargo run --release -p selvedge-synth --example preview -- OUT.png [RES] [POLAR_DEG] [AZIMUTH_DEG] [DISTANCE_SCALE] [SEED]`

use std::process::ExitCode;

use selvedge_synth::{tapestry_renderer, tapestry_scene, Folds, ViewRig};

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(out) = args.first() else {
        eprintln!("usage: preview OUT.png [RES] [POLAR_DEG] [AZIMUTH_DEG] [DISTANCE_SCALE] [SEED]");
        return ExitCode::from(2);
    };
    let num = |k: usize, default: f64| -> Result<f64, String> {
        args.get(k).map_or(Ok(default), |a| {
            a.parse::<f64>().map_err(|_| format!("argument {k} must be a number, found `{a}`"))
        })
    };
    let parsed = (|| -> Result<(u32, f64, f64, f64, u64), String> {
        Ok((num(1, 512.0)? as u32, num(2, 0.0)?, num(3, 0.0)?, num(4, 1.0)?, num(5, 0.0)? as u64))
    })();
    let (res, polar, azimuth, scale, seed) = match parsed {
        Ok(v) => v,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::from(2);
        }
    };
    let scene = tapestry_scene();
    let folds = Folds::from_seed(seed, scene.sheet.width_m, scene.sheet.height_m);
    let rig = ViewRig::for_sheet(&scene.sheet, res);
    let cam = rig.camera(polar.to_radians(), azimuth.to_radians(), scale);
    // Tessellate for the closest view, not the rig's nominal one.
    let close = ViewRig { distance_m: rig.distance_m * scale.min(1.0), ..rig };
    let renderer = match tapestry_renderer(&scene, &folds, &close, seed, 4, None) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    };
    let img = renderer.render_view(&cam);
    if let Err(e) = img.save_with_format(out, image::ImageFormat::Png) {
        eprintln!("{out}: {e}");
        return ExitCode::FAILURE;
    }
    ExitCode::SUCCESS
}
