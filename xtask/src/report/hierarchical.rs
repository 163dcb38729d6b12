//! The report's hierarchical-query section (issue 16, item 2): every model the report
//! trained (the default on the full budget, the model-size variants on a shorter one, so
//! softer) rendered with the paper's coarse/fine query next to the occupancy marcher,
//! and the default chosen by what the table shows.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Result;

use super::{render_scored, Runner, Scores};

/// One model rendered both ways.
pub(super) struct QueryRow {
    /// Which model.
    pub label: String,
    /// The occupancy marcher (the renderer's default).
    pub occupancy: Scores,
    /// The hierarchical query at the model's step.
    pub hierarchical: Scores,
    /// The hierarchical query with the step halved in the bins of high weight.
    pub refined: Option<Scores>,
}

/// Renders `models` ((label, model, its occupancy scores, whether to add the refined
/// query)) with the hierarchical query into `work/hier_<k>[_refined]`.
pub(super) fn measure(
    r: &mut Runner,
    work: &Path,
    scene: &Path,
    models: &[(String, PathBuf, Scores, bool)],
) -> Result<Vec<QueryRow>> {
    let mut rows = Vec::new();
    for (k, (label, model, occupancy, refine)) in models.iter().enumerate() {
        let hier = ["--query", "hierarchical", "--refine", "1"];
        let hierarchical = render_scored(r, model, scene, "test", &work.join(format!("hier_{k}")), &hier)?;
        let refined = if *refine {
            let args = ["--query", "hierarchical", "--refine", "2"];
            Some(render_scored(r, model, scene, "test", &work.join(format!("hier_{k}_refined")), &args)?)
        } else {
            None
        };
        rows.push(QueryRow { label: label.clone(), occupancy: *occupancy, hierarchical, refined });
    }
    Ok(rows)
}

/// The section: the table, and the default it supports.
pub(super) fn write(md: &mut String, rows: &[QueryRow], res: u32, commands: &str) -> Result<()> {
    writeln!(md, "## Hierarchical query (paper §II.C)\n")?;
    writeln!(
        md,
        "Rest test views, {res}², CPU. The coarse pass walks each ray's lattice through the occupancy grid \
         once, groups its samples into bins of 4 steps and evaluates a light decoder (the hash grid's 6 \
         coarsest levels → 32 → log σ, distilled from the trained density in seconds) once per bin; the \
         full model then evaluates only the bins of coarse weight ≥ 10⁻³ (and the one after). Samples per \
         ray are the full model's, + the decoder's.\n"
    )?;
    writeln!(
        md,
        "| model | occupancy: ms | PSNR | samples | hierarchical: ms | PSNR | samples | refine 2: ms | PSNR |\n\
         |---|---|---|---|---|---|---|---|---|"
    )?;
    for row in rows {
        let (o, h) = (&row.occupancy, &row.hierarchical);
        let refined =
            row.refined.map_or("— | —".to_string(), |f| format!("{:.1} | {:.2}", f.seconds_per_view * 1e3, f.psnr));
        writeln!(
            md,
            "| {} | {:.1} | {:.2} | {:.2} | {:.1} | {:.2} | {:.2} + {:.2} | {refined} |",
            row.label,
            o.seconds_per_view * 1e3,
            o.psnr,
            o.samples_per_ray,
            h.seconds_per_view * 1e3,
            h.psnr,
            h.samples_per_ray,
            h.coarse_samples_per_ray
        )?;
    }
    writeln!(md, "\n{}\n\n{commands}", verdict(rows))?;
    Ok(())
}

/// What the rows say about the default: the query wins on a model when it is faster and
/// within 0.05 dB.
fn verdict(rows: &[QueryRow]) -> String {
    let wins: Vec<&QueryRow> = rows
        .iter()
        .filter(|r| {
            r.hierarchical.seconds_per_view < r.occupancy.seconds_per_view
                && r.hierarchical.psnr >= r.occupancy.psnr - 0.05
        })
        .collect();
    let ratio = |r: &QueryRow| r.hierarchical.seconds_per_view / r.occupancy.seconds_per_view.max(1e-9);
    let (lo, hi) = rows.iter().map(ratio).fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(x), b.max(x)));
    let saved = rows
        .iter()
        .map(|r| 1.0 - r.hierarchical.samples_per_ray / r.occupancy.samples_per_ray.max(1e-9))
        .fold(0.0f64, f64::max);
    let text = format!(
        "The query takes {lo:.2}–{hi:.2}× the marcher's time and saves at most {:.0} % of the full \
         model's samples here.",
        saved * 100.0
    );
    if wins.len() * 2 > rows.len() {
        format!(
            "{text} It wins (faster, within 0.05 dB) on {} of {} models: the data favour making it the \
             default (`render --query hierarchical`); the default in code is still the occupancy marcher.",
            wins.len(),
            rows.len()
        )
    } else {
        format!(
            "{text} It wins (faster, within 0.05 dB) on {} of {} models, so **the default stays the \
             occupancy marcher**: a trained occupancy grid already hugs the sheet, few lattice points \
             are left to skip, and the decoder's pass costs about what it saves. The query stays an option (`render --query hierarchical`) for looser \
             grids and sharper surfaces, where the test on the analytic slab \
             (crates/core/tests/hierarchical.rs) has it take 40–50 % fewer full-model samples for the \
             same image (≥ 70 dB apart), and `--refine` approaches a finer march at a third of its cost.",
            wins.len(),
            rows.len()
        )
    }
}
