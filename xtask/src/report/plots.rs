//! The report's plots, drawn with plotters' SVG backend (no fonts needed).

use std::path::Path;

use anyhow::{bail, Result};
use plotters::prelude::*;

use super::{Fidelity, Scores};

/// Labelled points, log x against PSNR.
pub(super) fn plot_points(path: &Path, caption: &str, x_desc: &str, points: &[(String, f64, f64)]) -> Result<()> {
    let root = SVGBackend::new(path, (640, 400)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let xs = points.iter().map(|p| p.1).filter(|x| *x > 0.0);
    let (lo_x, hi_x) = xs.fold((f64::INFINITY, 0.0f64), |(lo, hi), x| (lo.min(x), hi.max(x)));
    let ys = points.iter().map(|p| p.2).filter(|y| y.is_finite());
    let (lo_y, hi_y) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), y| (lo.min(y), hi.max(y)));
    if !(lo_x.is_finite() && lo_y.is_finite()) {
        bail!("{}: nothing to plot", path.display());
    }
    let mut chart = ChartBuilder::on(&root)
        .caption(caption, ("sans-serif", 16))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d((lo_x * 0.5..hi_x * 2.0).log_scale(), (lo_y - 1.0)..(hi_y + 1.0))
        .map_err(plot_err)?;
    chart.configure_mesh().x_desc(x_desc).y_desc("PSNR (dB)").draw().map_err(plot_err)?;
    for (label, x, y) in points {
        chart
            .draw_series(std::iter::once(
                EmptyElement::at((*x, *y))
                    + Circle::new((0, 0), 4, BLUE.filled())
                    + Text::new(label.clone(), (6, -6), ("sans-serif", 11)),
            ))
            .map_err(plot_err)?;
    }
    root.present().map_err(plot_err)?;
    Ok(())
}

pub(super) fn plot_err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow::anyhow!("plotting: {e:?}")
}

/// PSNR and LPIPS per deformation condition, NeRF against baked surface.
pub(super) fn plot_fidelity(path: &Path, rows: &[Fidelity]) -> Result<()> {
    let root = SVGBackend::new(path, (720, 360)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let (left, right) = root.split_horizontally(360);
    let n = rows.len();
    let series = |area: &DrawingArea<SVGBackend, plotters::coord::Shift>,
                  title: &str,
                  pick: &dyn Fn(&Scores) -> f64|
     -> Result<()> {
        let values: Vec<f64> = rows.iter().flat_map(|r| [pick(&r.nerf), pick(&r.surface), pick(&r.naive)]).collect();
        let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let pad = ((hi - lo) * 0.15).max(1e-3);
        let mut chart = ChartBuilder::on(area)
            .caption(title, ("sans-serif", 16))
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(50)
            .build_cartesian_2d(-0.5f64..(n as f64 - 0.5), (lo - pad)..(hi + pad))
            .map_err(plot_err)?;
        let labels: Vec<String> = rows.iter().map(|r| r.label.clone()).collect();
        chart
            .configure_mesh()
            .x_labels(n)
            .x_label_formatter(&|x| labels.get(x.round() as usize).cloned().unwrap_or_default())
            .draw()
            .map_err(plot_err)?;
        for (k, (name, colour)) in
            [("NeRF", BLUE), ("baked surface", RED), ("naive warp", RGBColor(120, 120, 120))].into_iter().enumerate()
        {
            let which = |r: &Fidelity| match k {
                0 => pick(&r.nerf),
                1 => pick(&r.surface),
                _ => pick(&r.naive),
            };
            let pts: Vec<(f64, f64)> = rows.iter().enumerate().map(|(i, r)| (i as f64, which(r))).collect();
            chart
                .draw_series(LineSeries::new(pts.clone(), colour))
                .map_err(plot_err)?
                .label(name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], colour));
            chart.draw_series(pts.iter().map(|p| Circle::new(*p, 3, colour.filled()))).map_err(plot_err)?;
        }
        chart.configure_series_labels().border_style(BLACK).background_style(WHITE).draw().map_err(plot_err)?;
        Ok(())
    };
    series(&left, "PSNR (dB)", &|s| s.psnr)?;
    series(&right, "LPIPS (lower is better)", &|s| s.lpips)?;
    root.present().map_err(plot_err)?;
    Ok(())
}

/// Frame time (log scale) against PSNR for every renderer of the speed table.
pub(super) fn plot_speed(path: &Path, rows: &[(String, Scores, Option<f64>)]) -> Result<()> {
    let root = SVGBackend::new(path, (640, 400)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let ms: Vec<f64> = rows.iter().map(|r| r.1.seconds_per_view * 1e3).collect();
    let (lo_t, hi_t) = (ms.iter().copied().fold(f64::INFINITY, f64::min), ms.iter().copied().fold(0.0, f64::max));
    let psnr: Vec<f64> = rows.iter().map(|r| r.1.psnr).collect();
    let (lo_p, hi_p) = (psnr.iter().copied().fold(f64::INFINITY, f64::min), psnr.iter().copied().fold(0.0, f64::max));
    let mut chart = ChartBuilder::on(&root)
        .caption("Speed against error: ms per view vs PSNR", ("sans-serif", 16))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(((lo_t * 0.5).max(1e-3)..hi_t * 2.0).log_scale(), (lo_p - 1.0)..(hi_p + 1.0))
        .map_err(plot_err)?;
    chart.configure_mesh().x_desc("ms per view (log)").y_desc("PSNR (dB)").draw().map_err(plot_err)?;
    for (k, (label, sc, _)) in rows.iter().enumerate() {
        let colour = if k == 0 { BLUE } else { RED };
        let p = (sc.seconds_per_view * 1e3, sc.psnr);
        chart
            .draw_series(std::iter::once(
                EmptyElement::at(p)
                    + Circle::new((0, 0), 4, colour.filled())
                    + Text::new(label.clone(), (6, -6), ("sans-serif", 11)),
            ))
            .map_err(plot_err)?;
    }
    root.present().map_err(plot_err)?;
    Ok(())
}

/// Seconds (log) against relative error (log) of the physics' mesh and mode curves; the
/// reference points (error 0) are left off.
pub(super) fn plot_physics(
    path: &Path,
    mesh: &[(String, f64, f64)],
    modes: &[(String, f64, f64)],
    network: &[(String, f64, f64)],
) -> Result<()> {
    let root = SVGBackend::new(path, (640, 400)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let pts: Vec<(f64, f64)> =
        mesh.iter().chain(modes).chain(network).filter(|p| p.2 > 0.0).map(|p| (p.1.max(1e-5), p.2)).collect();
    let (lo_t, hi_t) = pts.iter().fold((f64::INFINITY, 0.0f64), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let (lo_e, hi_e) = pts.iter().fold((f64::INFINITY, 0.0f64), |(a, b), p| (a.min(p.1), b.max(p.1)));
    if pts.is_empty() {
        bail!("no physics points to plot");
    }
    let mut chart = ChartBuilder::on(&root)
        .caption("Physics: seconds against relative error", ("sans-serif", 16))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d((lo_t * 0.5..hi_t * 2.0).log_scale(), (lo_e * 0.5..hi_e * 2.0).log_scale())
        .map_err(plot_err)?;
    chart.configure_mesh().x_desc("seconds (log)").y_desc("relative error (log)").draw().map_err(plot_err)?;
    for (name, rows, colour) in [("mesh", mesh, BLUE), ("modes", modes, RED), ("network", network, GREEN)] {
        let line: Vec<(f64, f64)> = rows.iter().filter(|p| p.2 > 0.0).map(|p| (p.1.max(1e-5), p.2)).collect();
        chart
            .draw_series(LineSeries::new(line.clone(), colour))
            .map_err(plot_err)?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], colour));
        for (p, (label, ..)) in line.iter().zip(rows.iter().filter(|p| p.2 > 0.0)) {
            chart
                .draw_series(std::iter::once(
                    EmptyElement::at(*p)
                        + Circle::new((0, 0), 3, colour.filled())
                        + Text::new(label.clone(), (5, -5), ("sans-serif", 11)),
                ))
                .map_err(plot_err)?;
        }
    }
    chart.configure_series_labels().border_style(BLACK).background_style(WHITE).draw().map_err(plot_err)?;
    root.present().map_err(plot_err)?;
    Ok(())
}
