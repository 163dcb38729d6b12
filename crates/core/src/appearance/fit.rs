//! Fitting a [`SheetLighting`] to the posed rest images over the rest sheet.
//!
//! Each point of a grid over the sheet's material coordinates is projected into every
//! training view that sees it at a usable angle; its linear-light colours are averaged per
//! side. The model is colour = albedo · E(n), in logarithms
//! log c_p = α_side + log E(n_p) with E = Y_0 + Σ_k ρ_k Y_k (scale in α): the albedo's
//! texture is treated as noise independent of the normal (the prior that makes the split
//! identifiable from one pose), and the lighting as smooth, with a penalty
//! λ · N · Σ_k (l_k (l_k + 1))² ρ_k² on each band l (the Laplacian on the sphere) that
//! pulls the directions the rest normals do not span towards no change. Solved by
//! damped Gauss–Newton.

use glam::DVec3;

use super::lighting::{sh2_basis, solve_symmetric, SheetLighting, SH2_BAND, SH2_COEFFS};
use super::shading::srgb_to_linear;
use crate::dataset::Frame;
use crate::deform::RestSheet;

/// How the lighting is fitted.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LightingFitOptions {
    /// Grid points along the sheet's longer side at most (the other side in proportion);
    /// fewer when the training views' pixels are coarser than two grid steps.
    pub points_long_side: usize,
    /// Smallest |cos| between the normal and the direction to the camera for a view to
    /// count (grazing views smear the texture and may be occluded by folds).
    pub min_cos: f64,
    /// Smallest pixel alpha for a view to count (edges and holes are left out).
    pub min_alpha: f32,
    /// Points closer than this to the sheet's edges are left out, metres.
    pub edge_margin_m: f64,
    /// Which directions of the lighting are fitted.
    pub model: LightingModel,
    /// λ of the smoothness prior on the second band (per compared pair), for
    /// [`LightingModel::Quadratic`].
    pub smoothness: f64,
    /// For [`LightingModel::Tangent`]: the share f of the irradiance at the sheet normal n₀
    /// that does not fall as the normal turns away from n₀, E = E₀ (f + (1 − f) n·n₀) +
    /// g·n (1: all ambient, 0: all from a light along n₀). The rest pose cannot tell
    /// (docs/benchmarks.md "Lighting fit"); it decides how much brighter a relit sheet
    /// gets as the light swings towards its normal. 0.5, the middle, by default.
    pub ambient_fraction: f64,
    /// Only points whose four grid neighbours are within this log-colour ratio take part
    /// (away from the design's edges, which coarse views blur into shading-like ramps).
    pub flat_log_ratio: f64,
    /// Prior standard deviation of the relative change of irradiance per unit of normal
    /// tilt, d ln E / dn (0.5: a light about 30° off the sheet normal with as much
    /// ambient): a direction the data hardly see stays near no change instead of
    /// following noise.
    pub slope_prior: f64,
    /// Fit each colour channel's lighting shape on its own (a coloured light) instead of
    /// one shape for all three (white light, the default: three times the data, and the
    /// design's colours cannot leak into the lighting).
    pub coloured: bool,
    /// Log-colour difference between neighbours above which it counts as an edge of the
    /// design rather than shading (the Huber threshold).
    pub edge_log_ratio: f64,
}

impl Default for LightingFitOptions {
    fn default() -> Self {
        LightingFitOptions {
            points_long_side: 200,
            min_cos: 0.3,
            min_alpha: 0.99,
            edge_margin_m: 0.02,
            model: LightingModel::Tangent,
            smoothness: 1e-4,
            edge_log_ratio: 0.03,
            coloured: false,
            ambient_fraction: 0.5,
            flat_log_ratio: 0.15,
            slope_prior: 0.5,
        }
    }
}

/// Which part of the lighting the rest images are asked for. The rest normals of a
/// hanging sheet stay within a few tens of degrees of the sheet normal n₀, so what they
/// constrain is how the irradiance changes as the normal tilts across the sheet (first
/// order); its change along n₀ is second order in the tilt and is confounded with the
/// design (measured on the built-in tapestry: docs/benchmarks.md "Lighting fit").
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LightingModel {
    /// E = E₀ + g · n with g perpendicular to n₀ fitted (2 numbers per channel), the part
    /// along n₀ set by [`LightingFitOptions::ambient_fraction`].
    Tangent,
    /// E = E₀ + g · n, any g (the l ≤ 1 bands): 3 numbers per channel.
    Linear,
    /// All of l ≤ 2 with the smoothness prior: 8 numbers per channel.
    Quadratic,
}

impl LightingModel {
    /// The fitted directions as combinations of the SH2 basis, with their prior weights.
    fn rows(self, n0: DVec3, smoothness: f64, slope_prior: f64) -> Vec<([f64; SH2_COEFFS], Prior)> {
        // k·(v·n) = ρ_1 Y_1 + ρ_2 Y_2 + ρ_3 Y_3 with Y_1 = −k y, Y_2 = k z, Y_3 = −k x.
        let linear = |v: DVec3| {
            let mut row = [0.0; SH2_COEFFS];
            row[1] = -v.y;
            row[2] = v.z;
            row[3] = -v.x;
            row
        };
        match self {
            LightingModel::Tangent => {
                let t1 = n0.any_orthonormal_vector();
                let g = Prior::Gaussian(slope_prior);
                vec![(linear(t1), g), (linear(n0.cross(t1)), g)]
            }
            LightingModel::Linear => {
                [DVec3::X, DVec3::Y, DVec3::Z].iter().map(|v| (linear(*v), Prior::Gaussian(slope_prior))).collect()
            }
            LightingModel::Quadratic => (1..SH2_COEFFS)
                .map(|k| {
                    let mut row = [0.0; SH2_COEFFS];
                    row[k] = 1.0;
                    let l = f64::from(SH2_BAND[k]);
                    let prior = if SH2_BAND[k] >= 2 {
                        Prior::Smooth(smoothness * (l * (l + 1.0)).powi(2))
                    } else {
                        Prior::Gaussian(slope_prior)
                    };
                    (row, prior)
                })
                .collect(),
        }
    }
}

/// A fitted lighting with what the fit saw.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LightingFit {
    /// The lighting (scaled so that E is the front albedo's mean times the irradiance).
    pub lighting: SheetLighting,
    /// Sheet points seen from the front and from the back.
    pub points: [usize; 2],
    /// View samples averaged into them.
    pub samples: usize,
    /// Largest angle between a rest normal and the sheet normal, degrees: how far the
    /// rest pose spans the sphere of normals the lighting is learned over.
    pub normal_spread_deg: f64,
    /// RMS of the log-colour residual per channel (texture contrast the lighting does
    /// not explain).
    pub rms_log_residual: [f64; 3],
    /// Back-side mean albedo over front-side mean albedo, per channel.
    pub back_to_front: [f64; 3],
    /// The options used.
    pub options: LightingFitOptions,
}

/// Why no lighting could be fitted.
#[derive(Debug, thiserror::Error)]
pub enum LightingFitError {
    /// Too few sheet points were seen.
    #[error("only {seen} points of the sheet were seen by the training views at |cos| ≥ {min_cos} and alpha ≥ {min_alpha} (at least {needed} are needed); are the cameras and scene.toml in the same frame?")]
    TooFewPoints {
        /// Points seen.
        seen: usize,
        /// Points needed.
        needed: usize,
        /// The angle threshold used.
        min_cos: f64,
        /// The alpha threshold used.
        min_alpha: f32,
    },
    /// The least-squares system could not be solved.
    #[error("the lighting fit did not converge (channel {channel}): the rest normals do not constrain it")]
    Singular {
        /// Colour channel.
        channel: usize,
    },
}

/// Fewest sheet points a fit accepts.
const MIN_POINTS: usize = 64;
/// Gauss–Newton iterations.
const ITERATIONS: usize = 40;

/// One averaged observation: the normal on the seen side, the side, the log linear
/// colour, and its grid node.
struct Observation {
    normal: DVec3,
    back: bool,
    log_rgb: [f64; 3],
    node: (usize, usize),
}

/// Fits the lighting of `frames` (posed rest images) over `rest`.
pub fn fit_lighting(
    frames: &[Frame],
    rest: &RestSheet,
    options: &LightingFitOptions,
) -> Result<LightingFit, LightingFitError> {
    let (obs, samples) = observe(frames, rest, options);
    let points = [obs.iter().filter(|o| !o.back).count(), obs.iter().filter(|o| o.back).count()];
    if obs.len() < MIN_POINTS {
        return Err(LightingFitError::TooFewPoints {
            seen: obs.len(),
            needed: MIN_POINTS,
            min_cos: options.min_cos,
            min_alpha: options.min_alpha,
        });
    }
    let sheet_n = DVec3::from_array(rest.sheet().normal());
    let normal_spread_deg = obs
        .iter()
        .map(|o| o.normal.dot(if o.back { -sheet_n } else { sheet_n }).clamp(-1.0, 1.0).acos().to_degrees())
        .fold(0.0, f64::max);
    let rows = options.model.rows(sheet_n, options.smoothness, options.slope_prior);
    let pairs = pairs(&obs, options.flat_log_ratio);
    let mut coefficients = [[0.0f32; 3]; SH2_COEFFS];
    let mut rms = [0.0; 3];
    let mut back_to_front = [1.0; 3];
    let channel_sets: Vec<Vec<usize>> =
        if options.coloured { (0..3).map(|c| vec![c]).collect() } else { vec![vec![0, 1, 2]] };
    let shapes = channel_sets
        .iter()
        .map(|set| {
            fit_channel(&obs, &pairs, set, &rows, options.edge_log_ratio)
                .ok_or(LightingFitError::Singular { channel: set[0] })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let ambient = options.ambient_fraction.clamp(0.0, 1.0);
    for c in 0..3 {
        let mut rho = shapes[if options.coloured { c } else { 0 }];
        if options.model == LightingModel::Tangent {
            // E/scale = Y_0 (f + (1 − f) n·n₀) + the fitted tangent part: the same at n₀.
            let y0 = sh2_basis(sheet_n)[0];
            let v = (1.0 - ambient) * y0 / 0.488_602_511_902_919_9 * sheet_n;
            rho[0] = ambient;
            rho[1] -= v.y;
            rho[2] += v.z;
            rho[3] -= v.x;
        }
        let (alpha, r) = side_scales(&obs, c, &rho);
        let scale = alpha[0].exp();
        for k in 0..SH2_COEFFS {
            coefficients[k][c] = (scale * rho[k]) as f32;
        }
        rms[c] = r;
        back_to_front[c] = (alpha[1] - alpha[0]).exp();
    }
    Ok(LightingFit {
        lighting: SheetLighting { coefficients },
        points,
        samples,
        normal_spread_deg,
        rms_log_residual: rms,
        back_to_front,
        options: *options,
    })
}

/// Projects the sheet grid into every frame and averages what each side shows.
fn observe(frames: &[Frame], rest: &RestSheet, o: &LightingFitOptions) -> (Vec<Observation>, usize) {
    let (w, h) = (rest.sheet().width_m, rest.sheet().height_m);
    let long = w.max(h);
    // Neighbours closer than two pixels share pixels in some views and would show less
    // than the shading difference between them.
    let centre = rest.world_from_material(0.5 * w, 0.5 * h, 0.0);
    let footprint = frames
        .iter()
        .map(|f| (f.camera.position().as_dvec3() - centre).length() / f64::from(f.camera.fx.max(f.camera.fy)))
        .filter(|v| v.is_finite() && *v > 0.0)
        .fold(f64::INFINITY, f64::min);
    let step = (long / o.points_long_side.max(2) as f64).max(if footprint.is_finite() { 2.0 * footprint } else { 0.0 });
    let (ns, nt) = (
        ((w - 2.0 * o.edge_margin_m) / step).floor().max(0.0) as usize,
        ((h - 2.0 * o.edge_margin_m) / step).floor().max(0.0) as usize,
    );
    let projections: Vec<_> = frames.iter().map(|f| (f.camera.projection(), f)).collect();
    let mut out = Vec::new();
    let mut samples = 0;
    for j in 0..=nt {
        for i in 0..=ns {
            let (s, t) = (o.edge_margin_m + i as f64 * step, o.edge_margin_m + j as f64 * step);
            let p = rest.world_from_material(s, t, 0.0);
            let n = rest.normal_at(s, t);
            let mut acc = [[0.0f64; 3]; 2];
            let mut count = [0usize; 2];
            for (proj, frame) in &projections {
                let Some(proj) = proj else { continue };
                let Some(([px, py], _)) = proj.project(p.as_vec3()) else { continue };
                let (iw, ih) = (frame.image.width, frame.image.height);
                if !(px >= 0.0 && py >= 0.0 && px < iw as f32 && py < ih as f32) {
                    continue;
                }
                let v = (frame.camera.position().as_dvec3() - p).normalize();
                let cos = n.dot(v);
                if cos.abs() < o.min_cos || cos.is_nan() {
                    continue;
                }
                let rgba = frame.image.pixel_f32(px as u32, py as u32);
                if rgba[3] < o.min_alpha {
                    continue;
                }
                let side = usize::from(cos < 0.0);
                for c in 0..3 {
                    acc[side][c] += f64::from(srgb_to_linear(rgba[c]));
                }
                count[side] += 1;
            }
            for side in 0..2 {
                if count[side] == 0 {
                    continue;
                }
                samples += count[side];
                let mean = acc[side].map(|v| v / count[side] as f64);
                if mean.iter().any(|v| v.is_nan() || *v <= 1e-4) {
                    continue; // black: its logarithm says nothing
                }
                out.push(Observation {
                    normal: if side == 1 { -n } else { n },
                    back: side == 1,
                    log_rgb: mean.map(f64::ln),
                    node: (i, j),
                });
            }
        }
    }
    (out, samples)
}

/// Neighbour offsets (grid steps along s and along t) whose colour ratios are compared.
const PAIR_STEPS: [usize; 3] = [1, 2, 4];

/// k of the l = 1 basis functions (Y_1 = −k y, Y_2 = k z, Y_3 = −k x).
const SH1_SCALE: f64 = 0.488_602_511_902_919_9;

/// The prior on one fitted direction of the lighting.
#[derive(Debug, Clone, Copy)]
enum Prior {
    /// A fixed weight per compared pair (the smoothness prior of band 2).
    Smooth(f64),
    /// A Gaussian prior on d ln E / dn with this standard deviation, weighed against the
    /// noise of the pair differences.
    Gaussian(f64),
}

/// Pairs of observations on the same side `PAIR_STEPS` apart along s or t.
fn pairs(obs: &[Observation], flat_log_ratio: f64) -> Vec<(u32, u32)> {
    let index: std::collections::HashMap<(usize, usize, bool), u32> =
        obs.iter().enumerate().map(|(k, o)| ((o.node.0, o.node.1, o.back), k as u32)).collect();
    // A point is flat when its four grid neighbours differ from it by at most
    // `flat_log_ratio` in every channel: away from the design's edges, which a coarse view
    // blurs into ramps that would pass for shading.
    let flat: Vec<bool> = obs
        .iter()
        .map(|o| {
            let (i, j) = o.node;
            let near = [(i.wrapping_sub(1), j), (i + 1, j), (i, j.wrapping_sub(1)), (i, j + 1)];
            near.iter().all(|q| match index.get(&(q.0, q.1, o.back)) {
                Some(&m) => (0..3).all(|c| (obs[m as usize].log_rgb[c] - o.log_rgb[c]).abs() <= flat_log_ratio),
                None => false,
            })
        })
        .collect();
    let mut out = Vec::new();
    for (k, o) in obs.iter().enumerate() {
        if !flat[k] {
            continue;
        }
        let (i, j) = o.node;
        for d in PAIR_STEPS {
            for q in [(i + d, j), (i, j + d)] {
                if let Some(&m) = index.get(&(q.0, q.1, o.back)).filter(|m| flat[**m as usize]) {
                    out.push((k as u32, m));
                }
            }
        }
    }
    out
}

/// Damped, Huber-reweighted Gauss–Newton on channel `c` over the log-colour differences
/// of neighbouring points (Retinex: the albedo is piecewise constant, so a small
/// difference between neighbours is shading and a large one an edge of the design, which
/// the Huber weight discounts). E = Y_0 + Σ_m θ_m f_m with f_m = Σ_k rows[m][k] Y_k.
/// The shape is shared by `channels` (white light: the design's colours cannot leak into
/// it); returns ρ (ρ_0 = 1).
fn fit_channel(
    obs: &[Observation],
    pairs: &[(u32, u32)],
    channels: &[usize],
    rows: &[([f64; SH2_COEFFS], Prior)],
    huber: f64,
) -> Option<[f64; SH2_COEFFS]> {
    const P: usize = SH2_COEFFS - 1;
    let m = rows.len().min(P);
    let y0 = sh2_basis(DVec3::Z)[0];
    let features: Vec<[f64; P]> = obs
        .iter()
        .map(|o| {
            let y = sh2_basis(o.normal);
            let mut f = [0.0; P];
            for (a, (row, _)) in rows.iter().take(m).enumerate() {
                f[a] = (0..SH2_COEFFS).map(|k| row[k] * y[k]).sum();
            }
            f
        })
        .collect();
    let energy = |th: &[f64; P], k: usize| y0 + (0..m).map(|a| th[a] * features[k][a]).sum::<f64>();
    let residual = |th: &[f64; P], &(p, q): &(u32, u32), c: usize| -> Option<f64> {
        let (ep, eq) = (energy(th, p as usize), energy(th, q as usize));
        if !(ep > 1e-6 * y0 && eq > 1e-6 * y0) {
            return None;
        }
        Some((obs[p as usize].log_rgb[c] - obs[q as usize].log_rgb[c]) - (ep.ln() - eq.ln()))
    };
    // The noise the Gaussian prior on a direction is weighed against: the robust spread
    // of the pair residuals (first from no shading at all, then from the first fit's).
    let spread = |th: &[f64; P]| -> Option<f64> {
        let mut r = Vec::with_capacity(pairs.len() * channels.len());
        for pr in pairs {
            for &c in channels {
                r.push(residual(th, pr, c)?.abs());
            }
        }
        if r.is_empty() {
            return Some(1.0);
        }
        let mid = r.len() / 2;
        let (_, median, _) = r.select_nth_unstable_by(mid, f64::total_cmp);
        Some((1.4826 * *median).max(1e-6))
    };
    let huber_cost = |r: f64| if r.abs() <= huber { 0.5 * r * r } else { huber * (r.abs() - 0.5 * huber) };
    let mut theta = [0.0f64; P];
    for _pass in 0..2 {
        let noise = spread(&theta)?;
        let prior: Vec<f64> = rows
            .iter()
            .take(m)
            .map(|(_, p)| match *p {
                Prior::Smooth(w) => w * (pairs.len() * channels.len()) as f64,
                Prior::Gaussian(tau) => {
                    let theta_tau = tau * y0 / SH1_SCALE;
                    (noise * noise / (theta_tau * theta_tau)).max(1e-12)
                }
            })
            .collect();
        let cost = |th: &[f64; P]| -> Option<f64> {
            let mut s = 0.0;
            for pr in pairs {
                for &c in channels {
                    s += huber_cost(residual(th, pr, c)?);
                }
            }
            for a in 0..m {
                s += 0.5 * prior[a] * th[a] * th[a];
            }
            Some(s)
        };
        let mut current = cost(&theta)?;
        let mut mu = 1e-3;
        for _ in 0..ITERATIONS {
            let mut jtj = [[0.0f64; P]; P];
            let mut jtr = [0.0f64; P];
            for pr in pairs {
                let (p, q) = (pr.0 as usize, pr.1 as usize);
                let (ep, eq) = (energy(&theta, p), energy(&theta, q));
                let mut j = [0.0f64; P];
                for a in 0..m {
                    j[a] = -(features[p][a] / ep - features[q][a] / eq);
                }
                for &c in channels {
                    let r = residual(&theta, pr, c)?;
                    let w = if r.abs() <= huber { 1.0 } else { huber / r.abs() };
                    for a in 0..m {
                        jtr[a] += w * j[a] * r;
                        for b in 0..m {
                            jtj[a][b] += w * j[a] * j[b];
                        }
                    }
                }
            }
            for a in 0..P {
                if a < m {
                    jtj[a][a] += prior[a];
                    jtr[a] += prior[a] * theta[a];
                } else {
                    jtj[a][a] = 1.0;
                }
            }
            let mut accepted = false;
            for _ in 0..12 {
                let mut damped = jtj;
                for a in 0..P {
                    damped[a][a] += mu * jtj[a][a].max(1e-12);
                }
                let rhs: Vec<f64> = jtr.iter().map(|v| -v).collect();
                let delta = solve_symmetric(&damped, &rhs)?;
                let mut trial = theta;
                for a in 0..m {
                    trial[a] += delta[a];
                }
                if let Some(tc) = cost(&trial).filter(|tc| *tc <= current) {
                    let gain = current - tc;
                    theta = trial;
                    current = tc;
                    mu = (mu * 0.3).max(1e-9);
                    accepted = gain > 1e-10 * current.max(1e-12);
                    break;
                }
                mu *= 10.0;
            }
            if !accepted {
                break;
            }
        }
    }
    let mut rho = [0.0; SH2_COEFFS];
    rho[0] = 1.0;
    for (a, (row, _)) in rows.iter().take(m).enumerate() {
        for k in 0..SH2_COEFFS {
            rho[k] += theta[a] * row[k];
        }
    }
    Some(rho)
}

/// The albedo scale of each side for channel `c` under `rho` (the mean of log c − log E
/// over its points) and the RMS residual of the point model.
fn side_scales(obs: &[Observation], c: usize, rho: &[f64; SH2_COEFFS]) -> ([f64; 2], f64) {
    let energy = |o: &Observation| -> f64 {
        let y = sh2_basis(o.normal);
        (0..SH2_COEFFS).map(|k| rho[k] * y[k]).sum::<f64>().max(1e-12)
    };
    let mut sums = [0.0f64; 2];
    let mut counts = [0usize; 2];
    for o in obs {
        sums[usize::from(o.back)] += o.log_rgb[c] - energy(o).ln();
        counts[usize::from(o.back)] += 1;
    }
    let alpha_f = if counts[0] > 0 { sums[0] / counts[0] as f64 } else { sums[1] / counts[1].max(1) as f64 };
    let alpha_b = if counts[1] > 0 { sums[1] / counts[1] as f64 } else { alpha_f };
    let mut s = 0.0;
    for o in obs {
        let r = o.log_rgb[c] - if o.back { alpha_b } else { alpha_f } - energy(o).ln();
        s += r * r;
    }
    ([alpha_f, alpha_b], (s / obs.len().max(1) as f64).sqrt())
}

/// Why a dataset's lighting could not be fitted.
#[derive(Debug, thiserror::Error)]
pub enum DatasetLightingError {
    /// The dataset has no scene.toml, so there is no sheet to take normals from.
    #[error("{}: not found; the lit appearance needs the sheet (scene.toml, and its rest offset for a sheet that is not flat) beside the dataset; train with --appearance radiance instead", .0.display())]
    MissingScene(std::path::PathBuf),
    /// The scene or its rest offset could not be read.
    #[error(transparent)]
    Scene(#[from] crate::deform::DeformError),
    /// The fit itself failed.
    #[error("{}: {source}", dir.display())]
    Fit {
        /// The dataset folder.
        dir: std::path::PathBuf,
        /// Why.
        source: LightingFitError,
    },
}

/// Fits the lighting of a dataset's (training) split over the rest sheet its scene.toml
/// describes.
pub fn fit_dataset_lighting(
    data: &crate::dataset::Dataset,
    options: &LightingFitOptions,
) -> Result<LightingFit, DatasetLightingError> {
    let scene = data.dir.join("scene.toml");
    if !scene.is_file() {
        return Err(DatasetLightingError::MissingScene(scene));
    }
    let (_, rest) = RestSheet::from_scene_file(&scene)?;
    fit_lighting(&data.frames, &rest, options)
        .map_err(|source| DatasetLightingError::Fit { dir: data.dir.clone(), source })
}

#[cfg(test)]
mod tests;
