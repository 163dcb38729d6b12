//! The band the deformation carries, measured from the trained density: the extent along
//! the normal, around the rest surface, that holds all but a sliver of the sheet's
//! opacity. A trained soft surface is often thicker than the scene's declared `band_m`;
//! density outside the band stays at rest while the fabric moves and shows as a torn
//! ghost of the rest texture at the bottom of a dent. [`measure_band`] finds the band
//! region by region; [`fit_band`] widens a rest sheet's band to it and warns when the
//! declared band cuts density off.
//!
//! Behind an opaque sheet a trained field is unconstrained (no ray reaches it) and
//! usually stays dense: a press pushes the fabric into that space, and whatever of it the
//! band leaves at rest ends up in front of the dent. So the band is measured on both
//! sides, up to `reach_m` (10 cm by default, beyond the station's deepest press of 8 cm).

use glam::{DVec3, Vec3};

use super::rest_sheet::RestSheet;

/// How to measure.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BandOptions {
    /// Regions along s and t (each reports its own band).
    pub regions: [usize; 2],
    /// Columns along the normal per region and side (columns² per region).
    pub columns: usize,
    /// Farthest from the rest surface to look, metres.
    pub reach_m: f64,
    /// Sample spacing along a column, metres.
    pub step_m: f64,
    /// The opacity a column may leave outside the band, seen along the normal.
    pub leak_opacity: f64,
    /// A run of empty space this long ends the sheet's density on that side (what lies
    /// beyond — a wall, a frame — is not the fabric), metres.
    pub gap_m: f64,
}

impl Default for BandOptions {
    /// 8 × 8 regions of 3 × 3 columns, 10 cm reach at 1 mm, 0.1 % opacity left, 1 cm gaps.
    fn default() -> Self {
        BandOptions { regions: [8, 8], columns: 3, reach_m: 0.10, step_m: 0.001, leak_opacity: 1e-3, gap_m: 0.01 }
    }
}

/// The measured band.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BandMeasurement {
    /// The scene's declared half-thickness, metres.
    pub declared_m: f64,
    /// The largest measured half-thickness over the regions, metres.
    pub measured_m: f64,
    /// Regions along s and t.
    pub regions: [usize; 2],
    /// Measured half-thickness per region, row-major (s fastest), metres.
    pub region_m: Vec<f64>,
    /// Regions whose density reaches the measurement's reach (the band may be wider).
    pub at_reach: usize,
}

impl BandMeasurement {
    /// The band to deform with: the declared one, or the measured one when wider.
    pub fn band_m(&self) -> f64 {
        self.declared_m.max(self.measured_m)
    }

    /// Regions where the declared band cuts off density.
    pub fn cut_regions(&self) -> usize {
        self.region_m.iter().filter(|b| **b > self.declared_m).count()
    }
}

/// Measures the band of `rest` in `density` (world points → σ, in batches): per column,
/// the smallest half-thickness b around the rest surface such that the optical depth
/// outside ±b (up to the first empty gap on each side) leaves at most
/// `leak_opacity`; per region, the widest of its columns.
pub fn measure_band(
    density: &(dyn Fn(&[Vec3]) -> Vec<f32> + Sync),
    rest: &RestSheet,
    opts: BandOptions,
) -> BandMeasurement {
    let sheet = rest.sheet();
    let [rs, rt] = opts.regions.map(|r| r.max(1));
    let cols = opts.columns.max(1);
    let step = opts.step_m.max(1e-5);
    let n = (opts.reach_m / step).ceil().max(1.0) as usize;
    let tau_max = -(1.0 - opts.leak_opacity.clamp(1e-9, 0.5)).ln();
    let gap = (opts.gap_m / step).ceil().max(1.0) as usize;
    let mut region_m = vec![0.0; rs * rt];
    let mut at_reach = 0;
    let mut points = Vec::with_capacity(2 * n + 1);
    for rj in 0..rt {
        for ri in 0..rs {
            let mut widest = 0.0f64;
            let mut reached = false;
            for cj in 0..cols {
                for ci in 0..cols {
                    let s = sheet.width_m * (ri as f64 + (ci as f64 + 0.5) / cols as f64) / rs as f64;
                    let t = sheet.height_m * (rj as f64 + (cj as f64 + 0.5) / cols as f64) / rt as f64;
                    points.clear();
                    for k in 0..=2 * n {
                        let c = (k as f64 - n as f64) * step;
                        let p: DVec3 = rest.world_from_material(s, t, c);
                        points.push(p.as_vec3());
                    }
                    let sigma = density(&points);
                    let (b, hit) = column_band(&sigma, n, step, tau_max, gap);
                    widest = widest.max(b);
                    reached |= hit;
                }
            }
            region_m[ri + rj * rs] = widest;
            at_reach += usize::from(reached);
        }
    }
    let measured_m = region_m.iter().copied().fold(0.0, f64::max);
    BandMeasurement { declared_m: sheet.band_m, measured_m, regions: [rs, rt], region_m, at_reach }
}

/// One column's band: `sigma[n]` is on the rest surface, `sigma[n ± k]` k steps off it.
/// Returns the half-thickness and whether the density ran to the column's end.
fn column_band(sigma: &[f32], n: usize, step: f64, tau_max: f64, gap: usize) -> (f64, bool) {
    // Optical depth of sample k: σ · step (non-finite or negative density counts as none).
    let tau = |k: usize| {
        let v = f64::from(sigma[k]);
        if v.is_finite() && v > 0.0 {
            v * step
        } else {
            0.0
        }
    };
    let empty = 1e-3 * tau_max;
    // Per side, the optical depth beyond k steps, up to the first gap of empty samples.
    let mut side_tail = [vec![0.0; n + 1], vec![0.0; n + 1]];
    let mut ran_out = false;
    for (side, tail) in side_tail.iter_mut().enumerate() {
        let at = |k: usize| if side == 0 { n + k } else { n - k };
        let mut end = n;
        let mut run = 0;
        for k in 1..=n {
            if tau(at(k)) <= empty {
                run += 1;
                if run >= gap {
                    end = k - run;
                    break;
                }
            } else {
                run = 0;
            }
            end = k;
        }
        ran_out |= end == n && tau(at(n)) > empty;
        for k in (0..end).rev() {
            tail[k] = tail[k + 1] + tau(at(k + 1));
        }
    }
    let b = (0..=n).find(|&k| side_tail[0][k] + side_tail[1][k] <= tau_max).unwrap_or(n);
    (b as f64 * step, ran_out)
}

impl crate::NerfModel {
    /// `rest` with its band widened to what this model shows ([`fit_band`] with the
    /// default options), and the measurement. Only density in occupied cells counts: the
    /// renderers never evaluate the rest (under deformation too, the occupancy grid is
    /// looked up at the canonical point), so faint haze the grid culls leaves no ghost.
    pub fn fit_band(&self, rest: &RestSheet) -> (RestSheet, BandMeasurement) {
        fit_band(&|points: &[Vec3]| self.shown_density(points), rest, BandOptions::default())
    }

    /// The band this model shows around `rest` ([`measure_band`], default options),
    /// without widening anything or warning: for a render that keeps the declared band.
    pub fn measure_band(&self, rest: &RestSheet) -> BandMeasurement {
        measure_band(&|points: &[Vec3]| self.shown_density(points), rest, BandOptions::default())
    }

    /// Density at `points` where the occupancy grid lets the renderers see it, else 0.
    fn shown_density(&self, points: &[Vec3]) -> Vec<f32> {
        let sigma = self.density_at(points);
        points.iter().zip(sigma).map(|(p, s)| if self.occupancy.is_occupied(*p) { s } else { 0.0 }).collect()
    }
}

/// `rest` with its band widened to what `density` holds (the declared band when that is
/// wide enough), and the measurement; logs a warning naming the declared and measured
/// bands when the declared one cuts density off.
pub fn fit_band(
    density: &(dyn Fn(&[Vec3]) -> Vec<f32> + Sync),
    rest: &RestSheet,
    opts: BandOptions,
) -> (RestSheet, BandMeasurement) {
    let m = measure_band(density, rest, opts);
    if m.cut_regions() > 0 {
        tracing::warn!(
            declared_m = m.declared_m,
            measured_m = m.measured_m,
            regions = m.cut_regions(),
            of = m.region_m.len(),
            "sheet.band_m = {:.3} m cuts off trained density in {} of {} regions (it reaches {:.3} m); \
             deforming with the measured band",
            m.declared_m,
            m.cut_regions(),
            m.region_m.len(),
            m.measured_m
        );
    }
    if m.at_reach > 0 {
        tracing::warn!(
            regions = m.at_reach,
            reach_m = opts.reach_m,
            "trained density continues {:.2} m from the rest surface in {} of {} regions (usually the unobserved \
             space behind an opaque sheet, which a NeRF leaves filled): the band stops there, so a press deeper \
             than that can show it",
            opts.reach_m,
            m.at_reach,
            m.region_m.len()
        );
    }
    (rest.with_band(m.band_m()), m)
}
