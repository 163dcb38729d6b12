//! Baking a trained field onto its sheet ([`bake_sheet`]).
//!
//! 1. The texel lattice covers the sheet and its edge strip (the band beyond each edge,
//!    where fringes live), with [`TEXELS_PER_FOOTPRINT`] nodes per pixel footprint of the
//!    closest training camera unless given (as `ModelConfig::for_scene` sizes the hash
//!    grid from the footprint).
//! 2. Height and opacity: one ray per node along the sheet normal, from the side the
//!    cameras see, through the band; the height is its expected termination depth (the
//!    opacity-weighted depth) where it sees fabric, the mid-surface elsewhere.
//! 3. Colour and optical depth: per node, a short segment through the surface point
//!    along each training camera's direction to it (the directions the field was
//!    taught), rendered by the NeRF; the SH colour is the least-squares fit of the
//!    segments' colours weighted by their opacity (ridge on the bands above 0, so
//!    directions no camera saw fall back to the mean), and τ the mean of
//!    −ln(1 − α)·|d·n̂| (the slab law the renderer inverts).

use glam::{DVec3, Vec3};
use rayon::prelude::*;
use selvedge_core::deform::RestSheet;
use selvedge_core::field::sh::{sh_degree4, SH_COEFFS};
use selvedge_core::model::NerfModel;
use selvedge_core::render::RenderOptions;
use selvedge_types::camera::{Camera, Ray};

use crate::grid::TexelGrid;
use crate::sheet::{sh_coefficients, BakedSheet, MAX_SH_DEGREE, MIN_COS};

/// Texel nodes per pixel footprint of the closest training camera, by default: bilinear
/// texels at the footprint blur the texture (33.3 dB against the NeRF on the built-in
/// tapestry), three per footprint hold it (42.5 dB; docs/benchmarks.md, "Baked surface").
pub const TEXELS_PER_FOOTPRINT: f64 = 3.0;
/// Most texel nodes along either axis.
pub const MAX_NODES_PER_AXIS: usize = 2048;
/// Column opacity below which a node counts as empty (its height is the mid-surface).
const EMPTY_OPACITY: f32 = 0.02;
/// Segment opacity is clamped below 1 by this much before −ln(1 − α).
const OPACITY_CLAMP: f32 = 1e-4;
/// Ridge weight on SH bands above 0, as a fraction of a node's total weight.
const RIDGE: f64 = 1e-3;
/// Nodes fitted per batch of segment rays.
const BATCH_NODES: usize = 2048;

/// How to bake.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BakeOptions {
    /// Texel nodes per metre of material coordinate; `None`: [`TEXELS_PER_FOOTPRINT`] per
    /// pixel footprint of the closest training camera.
    pub texels_per_m: Option<f64>,
    /// SH degree of the colour (0..=3).
    pub sh_degree: u32,
    /// Most training cameras whose directions are fitted (evenly chosen).
    pub max_views: usize,
    /// The NeRF renderer's settings for the bake's rays.
    pub render: RenderOptions,
}

impl Default for BakeOptions {
    fn default() -> Self {
        // SH degree 1 and 16 directions: degree 2 or 24 directions add ≤ 0.15 dB against the
        // NeRF at twice the size or time, degree 0 loses 1.2 dB (docs/benchmarks.md).
        BakeOptions { texels_per_m: None, sh_degree: 1, max_views: 16, render: RenderOptions::default() }
    }
}

/// Why a bake could not be made.
#[derive(Debug, thiserror::Error)]
pub enum BakeError {
    /// An option is out of range.
    #[error("bake option {option}: {message}")]
    Option {
        /// The option (as the CLI names it).
        option: &'static str,
        /// What is wrong and what is allowed.
        message: String,
    },
    /// No camera sees the sheet's front.
    #[error("no training camera sees the sheet: bake needs the cameras the model was trained from")]
    NoCameras,
}

/// What a bake made, for the report.
#[derive(Debug, Clone, PartialEq)]
pub struct BakeReport {
    /// Texel nodes along s and t.
    pub nodes: [usize; 2],
    /// Camera directions fitted per node.
    pub views: usize,
    /// Rays the NeRF rendered (columns and segments).
    pub rays: u64,
    /// Fraction of nodes that hold fabric (column opacity above 2 %).
    pub fabric_fraction: f64,
    /// Opacity-weighted RMS of the SH fit's colour residual over all segments.
    pub fit_rms: f64,
}

/// The pixel footprint (metres per pixel) at the sheet's centre of the closest camera.
pub fn finest_footprint(rest: &RestSheet, cameras: &[Camera]) -> Option<f64> {
    let sheet = rest.sheet();
    let centre = rest.world_from_material(0.5 * sheet.width_m, 0.5 * sheet.height_m, 0.0);
    cameras
        .iter()
        .filter_map(|c| {
            let d = (c.position().as_dvec3() - centre).length() / f64::from(c.fx.max(c.fy));
            (d.is_finite() && d > 0.0).then_some(d)
        })
        .reduce(f64::min)
}

/// Bakes `model` onto `rest` (its band the one the model's density needs, e.g.
/// `NerfModel::fit_band`) from the directions of `cameras` (the training views).
pub fn bake_sheet(
    model: &NerfModel,
    rest: &RestSheet,
    cameras: &[Camera],
    opts: &BakeOptions,
) -> Result<(BakedSheet, BakeReport), BakeError> {
    if opts.sh_degree > MAX_SH_DEGREE {
        return Err(BakeError::Option {
            option: "--sh-degree",
            message: format!("{} is above {MAX_SH_DEGREE}", opts.sh_degree),
        });
    }
    let sheet = rest.sheet();
    let normal = DVec3::from(sheet.normal());
    let centre = rest.world_from_material(0.5 * sheet.width_m, 0.5 * sheet.height_m, 0.0);
    // The side the cameras look from.
    let side: f64 = cameras.iter().map(|c| (c.position().as_dvec3() - centre).dot(normal).signum()).sum();
    if cameras.is_empty() || side == 0.0 {
        return Err(BakeError::NoCameras);
    }
    let front = side.signum();
    let spacing = match opts.texels_per_m {
        Some(n) if n.is_finite() && n > 0.0 => 1.0 / n,
        Some(n) => {
            return Err(BakeError::Option { option: "--texels-per-m", message: format!("{n} must be positive") })
        }
        None => finest_footprint(rest, cameras).ok_or(BakeError::NoCameras)? / TEXELS_PER_FOOTPRINT,
    };
    let m = rest.edge_margin();
    let grid = TexelGrid::covering([-m, sheet.width_m + m], [-m, sheet.height_m + m], spacing, MAX_NODES_PER_AXIS);
    let band = sheet.band_m;
    let nodes: Vec<[f64; 2]> = (0..grid.nv).flat_map(|j| (0..grid.nu).map(move |i| grid.node(i, j))).collect();

    // Heights from one column per node.
    let columns: Vec<(Ray, Option<(f32, f32)>)> = nodes
        .iter()
        .map(|&[s, t]| {
            let p = rest.world_from_material(s, t, front * band);
            let ray = Ray { origin: p.as_vec3(), dir: (-front * normal).as_vec3() };
            (ray, Some((0.0, (2.0 * band) as f32)))
        })
        .collect();
    let column = model.render_rays(&columns, &opts.render);
    let mut height = vec![0f32; nodes.len()];
    let mut fabric = 0usize;
    for (k, (rgba, depth)) in column.iter().enumerate() {
        if rgba[3] > EMPTY_OPACITY && depth.is_finite() {
            fabric += 1;
            height[k] = (front * (band - f64::from(*depth))).clamp(-band, band) as f32;
        }
    }

    // Colour and optical depth from the training directions.
    let views = choose_views(cameras, opts.max_views);
    let eyes: Vec<DVec3> = views.iter().map(|c| c.position().as_dvec3()).collect();
    let coeffs = sh_coefficients(opts.sh_degree);
    let mut tau = vec![0f32; nodes.len()];
    let mut colour = vec![0f32; nodes.len() * 3 * coeffs];
    let (mut sq, mut wsum) = (0.0, 0.0);
    let mut rays_total = columns.len() as u64;
    for start in (0..nodes.len()).step_by(BATCH_NODES) {
        let end = (start + BATCH_NODES).min(nodes.len());
        let points: Vec<DVec3> =
            (start..end).map(|k| rest.world_from_material(nodes[k][0], nodes[k][1], f64::from(height[k]))).collect();
        let segments: Vec<(Ray, Option<(f32, f32)>)> =
            points.iter().flat_map(|&p| eyes.iter().map(move |&e| segment(p, e, normal, band))).collect();
        rays_total += segments.len() as u64;
        let seen = model.render_rays(&segments, &opts.render);
        let fits: Vec<(f32, Vec<f32>, f64, f64)> = (0..end - start)
            .into_par_iter()
            .map(|i| {
                fit_node(
                    &segments[i * eyes.len()..(i + 1) * eyes.len()],
                    &seen[i * eyes.len()..(i + 1) * eyes.len()],
                    normal,
                    coeffs,
                )
            })
            .collect();
        for (i, (t, c, e2, w)) in fits.into_iter().enumerate() {
            tau[start + i] = t;
            colour[(start + i) * 3 * coeffs..(start + i + 1) * 3 * coeffs].copy_from_slice(&c);
            sq += e2;
            wsum += w;
        }
    }
    let baked = BakedSheet {
        rest: rest.clone(),
        grid,
        sh_degree: opts.sh_degree,
        height,
        tau,
        colour,
        lighting: model.lighting,
    };
    let report = BakeReport {
        nodes: [grid.nu, grid.nv],
        views: eyes.len(),
        rays: rays_total,
        fabric_fraction: fabric as f64 / nodes.len().max(1) as f64,
        fit_rms: if wsum > 0.0 { (sq / wsum).sqrt() } else { 0.0 },
    };
    Ok((baked, report))
}

/// At most `max` cameras, evenly spread over the list.
fn choose_views(cameras: &[Camera], max: usize) -> Vec<Camera> {
    let n = cameras.len();
    let take = max.clamp(1, n.max(1));
    (0..take.min(n)).map(|k| cameras[k * n / take]).collect()
}

/// The segment through surface point `p` along the direction from `eye`, covering the
/// band on both sides (longer for oblique directions, capped at grazing).
fn segment(p: DVec3, eye: DVec3, normal: DVec3, band: f64) -> (Ray, Option<(f32, f32)>) {
    let d = (p - eye).normalize_or_zero();
    let half = 2.0 * band / d.dot(normal).abs().max(MIN_COS * 4.0);
    let ray = Ray { origin: (p - d * half).as_vec3(), dir: d.as_vec3() };
    (ray, Some((0.0, (2.0 * half) as f32)))
}

/// τ, the SH coefficients (coefficient-major, rgb inner), the weighted squared residual
/// and the total weight of one node from its segments.
fn fit_node(
    segments: &[(Ray, Option<(f32, f32)>)],
    seen: &[([f32; 4], f32)],
    normal: DVec3,
    coeffs: usize,
) -> (f32, Vec<f32>, f64, f64) {
    let mut ata = [[0f64; SH_COEFFS]; SH_COEFFS];
    let mut atb = [[0f64; 3]; SH_COEFFS];
    let (mut tau_sum, mut w_sum) = (0.0, 0.0);
    let mut rows = Vec::with_capacity(segments.len());
    for ((ray, _), (rgba, _)) in segments.iter().zip(seen) {
        let d: Vec3 = ray.dir;
        if !d.is_finite() || d == Vec3::ZERO {
            continue;
        }
        let a = rgba[3].clamp(0.0, 1.0 - OPACITY_CLAMP);
        let cos = d.as_dvec3().dot(normal).abs().max(MIN_COS);
        tau_sum += -f64::from(1.0 - a).ln() * cos;
        let mut y = [0f32; SH_COEFFS];
        sh_degree4(d.to_array(), &mut y);
        let w = f64::from(a);
        w_sum += w;
        for i in 0..coeffs {
            for j in 0..coeffs {
                ata[i][j] += w * f64::from(y[i]) * f64::from(y[j]);
            }
            for c in 0..3 {
                atb[i][c] += w * f64::from(y[i]) * f64::from(rgba[c]);
            }
        }
        rows.push((y, w, [rgba[0], rgba[1], rgba[2]]));
    }
    let tau = if rows.is_empty() { 0.0 } else { (tau_sum / rows.len() as f64) as f32 };
    let mut out = vec![0f32; 3 * coeffs];
    if w_sum <= 1e-9 {
        return (tau, out, 0.0, 0.0);
    }
    for (i, row) in ata.iter_mut().enumerate().take(coeffs).skip(1) {
        row[i] += RIDGE * w_sum;
    }
    // A tiny ridge on the constant too, so a node seen from one direction still solves.
    ata[0][0] += 1e-9 * w_sum;
    let Some(x) = solve_spd(&ata, &atb, coeffs) else {
        return (tau, out, 0.0, 0.0);
    };
    for i in 0..coeffs {
        for c in 0..3 {
            out[3 * i + c] = x[i][c] as f32;
        }
    }
    let mut sq = 0.0;
    for (y, w, rgb) in &rows {
        for c in 0..3 {
            let v: f64 = (0..coeffs).map(|i| f64::from(y[i]) * x[i][c]).sum::<f64>().clamp(0.0, 1.0);
            sq += w * (v - f64::from(rgb[c])).powi(2) / 3.0;
        }
    }
    (tau, out, sq, w_sum)
}

/// Solves A x = B (A symmetric positive definite, n × n, three right-hand sides) by
/// Cholesky; `None` when A is not positive definite.
fn solve_spd(a: &[[f64; SH_COEFFS]; SH_COEFFS], b: &[[f64; 3]; SH_COEFFS], n: usize) -> Option<[[f64; 3]; SH_COEFFS]> {
    let mut l = [[0f64; SH_COEFFS]; SH_COEFFS];
    for i in 0..n {
        for j in 0..=i {
            let s: f64 = a[i][j] - (0..j).map(|k| l[i][k] * l[j][k]).sum::<f64>();
            if i == j {
                if s.is_nan() || s <= 0.0 {
                    return None;
                }
                l[i][i] = s.sqrt();
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    let mut x = *b;
    for c in 0..3 {
        for i in 0..n {
            let s: f64 = x[i][c] - (0..i).map(|k| l[i][k] * x[k][c]).sum::<f64>();
            x[i][c] = s / l[i][i];
        }
        for i in (0..n).rev() {
            let s: f64 = x[i][c] - (i + 1..n).map(|k| l[k][i] * x[k][c]).sum::<f64>();
            x[i][c] = s / l[i][i];
        }
    }
    Some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_solves_a_small_system() {
        let mut a = [[0f64; SH_COEFFS]; SH_COEFFS];
        let mut b = [[0f64; 3]; SH_COEFFS];
        a[0] = [4.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        a[1][0] = 1.0;
        a[1][1] = 3.0;
        b[0] = [1.0, 0.0, 5.0];
        b[1] = [2.0, 1.0, 6.0];
        let x = solve_spd(&a, &b, 2).expect("positive definite");
        for c in 0..3 {
            assert!((4.0 * x[0][c] + x[1][c] - b[0][c]).abs() < 1e-12);
            assert!((x[0][c] + 3.0 * x[1][c] - b[1][c]).abs() < 1e-12);
        }
        a[1][1] = 0.25; // det = 0
        assert!(solve_spd(&a, &b, 2).is_none());
    }
}
