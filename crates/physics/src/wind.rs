//! The gallery-breeze wind model behind `physics simulate --wind low|medium|high`.
//!
//! Pressure on the sheet, along +n:
//!   p(s, t, τ) = ½ ρ_air C_d U(τ)² · (1 + a cos(k s − k U₀ τ)),
//! a dynamic pressure from the gusting speed U(τ) = U₀ (1 + I g(τ)) (clipped at 0), with
//! a travelling spatial modulation of one wavelength across the sheet (frozen turbulence
//! convected at the mean speed, Taylor's hypothesis) so the fabric flutters rather than
//! only swings. g(τ) is a unit-variance sum of 24 cosines, log-spaced from 0.03 to 3 Hz,
//! with amplitudes from the von Kármán longitudinal spectrum
//! S(f) ∝ 1 / (1 + 70.8 (f L / U₀)²)^{5/6} (length scale L = 1 m, indoors) and phases
//! from the seed, so a run is reproducible.
//!
//! Levels are indoor air movements (ρ_air = 1.2 kg/m³, C_d = 1.2 for a plate normal to
//! the flow, a = 0.5): galleries keep air speeds around 0.1–0.3 m/s, and a hanging
//! textile is a pendulum of period ~2 s that gusts drive near resonance, so even these
//! swing a 1.4 m wool tapestry by centimetres (about 2, 8 and 20 cm peak over 20 s for low,
//! medium, high at ζ = 0.03) — where linear theory still holds:
//! low U₀ = 0.15 m/s, I = 0.2; medium U₀ = 0.25 m/s, I = 0.3; high U₀ = 0.33 m/s, I = 0.4.

use rand::{Rng, SeedableRng};

use super::modes::ModalBasis;

/// Air density, kg/m³.
pub const AIR_DENSITY: f64 = 1.2;
/// Drag (pressure) coefficient of a flat plate normal to the flow.
pub const DRAG_COEFFICIENT: f64 = 1.2;
/// Relative amplitude of the travelling modulation.
pub const MODULATION: f64 = 0.5;
/// Turbulence length scale, metres.
pub const LENGTH_SCALE_M: f64 = 1.0;
/// Number of gust components.
const COMPONENTS: usize = 24;

/// How hard the wind blows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WindLevel {
    /// Still gallery air: 0.15 m/s, 20 % turbulence.
    Low,
    /// A noticeable draught: 0.25 m/s, 30 % turbulence.
    Medium,
    /// A strong draught (an open door): 0.33 m/s, 40 % turbulence.
    High,
}

impl WindLevel {
    /// Mean speed U₀ (m/s) and turbulence intensity I.
    pub fn speed_and_intensity(self) -> (f64, f64) {
        match self {
            WindLevel::Low => (0.15, 0.2),
            WindLevel::Medium => (0.25, 0.3),
            WindLevel::High => (0.33, 0.4),
        }
    }

    /// `low`, `medium` or `high`, as the command line and simulation indexes name it.
    pub fn name(self) -> &'static str {
        match self {
            WindLevel::Low => "low",
            WindLevel::Medium => "medium",
            WindLevel::High => "high",
        }
    }
}

/// A deterministic gust history for one sheet.
#[derive(Debug, Clone)]
pub struct Wind {
    mean: f64,
    intensity: f64,
    wavenumber: f64,
    /// (frequency Hz, amplitude, phase)
    components: Vec<(f64, f64, f64)>,
}

impl Wind {
    /// The wind of `level` over a sheet `width` metres wide, gusts drawn from `seed`.
    pub fn new(level: WindLevel, width: f64, seed: u64) -> Self {
        let (mean, intensity) = level.speed_and_intensity();
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed ^ 0x77696e64);
        let (f_lo, f_hi) = (0.03f64, 3.0f64);
        let ratio = (f_hi / f_lo).powf(1.0 / (COMPONENTS as f64 - 1.0));
        let mut comps = Vec::with_capacity(COMPONENTS);
        let mut var = 0.0;
        for i in 0..COMPONENTS {
            let f = f_lo * ratio.powi(i as i32);
            let df = f * (ratio.sqrt() - 1.0 / ratio.sqrt());
            let x = f * LENGTH_SCALE_M / mean;
            let s = 1.0 / (1.0 + 70.8 * x * x).powf(5.0 / 6.0);
            let amp = (2.0 * s * df).sqrt();
            var += 0.5 * amp * amp;
            comps.push((f, amp, rng.gen_range(0.0..std::f64::consts::TAU)));
        }
        let norm = var.sqrt().max(f64::MIN_POSITIVE);
        for c in &mut comps {
            c.1 /= norm;
        }
        let width = if width.is_finite() && width > 0.0 { width } else { 1.0 };
        Self { mean, intensity, wavenumber: std::f64::consts::TAU / width, components: comps }
    }

    /// Gusting speed U(τ), m/s (≥ 0).
    pub fn speed(&self, time_s: f64) -> f64 {
        let g: f64 = self.components.iter().map(|(f, a, ph)| a * (std::f64::consts::TAU * f * time_s + ph).cos()).sum();
        (self.mean * (1.0 + self.intensity * g)).max(0.0)
    }

    /// Coefficients (c₀, c_cos, c_sin) of the pressure p = c₀ + c_cos cos(ks) + c_sin sin(ks) at τ, Pa.
    pub fn pressure_coefficients(&self, time_s: f64) -> [f64; 3] {
        let u = self.speed(time_s);
        let q = 0.5 * AIR_DENSITY * DRAG_COEFFICIENT * u * u;
        let ph = self.wavenumber * self.mean * time_s;
        [q, q * MODULATION * ph.cos(), q * MODULATION * ph.sin()]
    }

    /// Per mode, the projections ∫ φ_k ψ_j of the three spatial patterns ψ = (1, cos ks, sin ks).
    pub fn modal_patterns(&self, basis: &ModalBasis) -> Vec<[f64; 3]> {
        let mesh = basis.mesh();
        let mut out = vec![[0.0; 3]; basis.len()];
        for ([s, t], wa) in mesh.quadrature() {
            let ks = self.wavenumber * s;
            let psi = [1.0, ks.cos(), ks.sin()];
            for (k, o) in out.iter_mut().enumerate() {
                let phi = basis.shape_at(k, s, t);
                for j in 0..3 {
                    o[j] += wa * phi * psi[j];
                }
            }
        }
        out
    }
}

/// Modal forces of the wind at `time_s` from precomputed `patterns` (see
/// [`Wind::modal_patterns`]), added to `out`.
pub fn add_wind_forces(wind: &Wind, patterns: &[[f64; 3]], time_s: f64, out: &mut [f64]) {
    let c = wind.pressure_coefficients(time_s);
    for (o, p) in out.iter_mut().zip(patterns) {
        *o += c[0] * p[0] + c[1] * p[1] + c[2] * p[2];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tests::{hanging, material};
    use crate::{SheetSolver, Simulation, SimulationConfig};

    const LEVELS: [WindLevel; 3] = [WindLevel::Low, WindLevel::Medium, WindLevel::High];

    /// U(τ) sampled every `dt` seconds for `seconds`.
    fn speeds(w: &Wind, seconds: f64, dt: f64) -> Vec<f64> {
        (0..(seconds / dt) as usize).map(|i| w.speed(i as f64 * dt)).collect()
    }

    #[test]
    fn gust_speed_has_the_level_mean_and_turbulence_intensity() {
        for level in LEVELS {
            let (u0, intensity) = level.speed_and_intensity();
            for seed in 0..4 {
                let u = speeds(&Wind::new(level, 1.0, seed), 2000.0, 0.05);
                let n = u.len() as f64;
                let mean = u.iter().sum::<f64>() / n;
                let std = (u.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
                assert!((mean / u0 - 1.0).abs() < 0.02, "{level:?} seed {seed}: mean {mean} vs {u0}");
                assert!((std / (u0 * intensity) - 1.0).abs() < 0.1, "{level:?} seed {seed}: std {std}");
            }
        }
    }

    /// Energy of `u` between `lo` and `hi` Hz from its discrete Fourier transform at the
    /// record's bin frequencies.
    fn band_energy(u: &[f64], dt: f64, lo: f64, hi: f64) -> f64 {
        let n = u.len();
        let mean = u.iter().sum::<f64>() / n as f64;
        let t = n as f64 * dt;
        let (k0, k1) = ((lo * t).ceil() as usize, (hi * t).floor() as usize);
        (k0..=k1)
            .map(|k| {
                let w = std::f64::consts::TAU * k as f64 / n as f64;
                let (mut re, mut im) = (0.0, 0.0);
                for (i, x) in u.iter().enumerate() {
                    let (s, c) = (w * i as f64).sin_cos();
                    re += (x - mean) * c;
                    im += (x - mean) * s;
                }
                2.0 * (re * re + im * im) / (n as f64 * n as f64)
            })
            .sum()
    }

    #[test]
    fn gust_spectrum_follows_von_karman() {
        // Band energies of the sampled speed against the integral of the von Kármán
        // spectrum S(f) ∝ (1 + 70.8 (f L / U₀)²)^(−5/6) over the same bands. The gust is
        // 24 log-spaced cosines, each standing for its log cell, so the bands are made of
        // whole cells: eight each, from 0.1 to 0.5 Hz and from 0.5 to 2.5 Hz.
        let level = WindLevel::Medium;
        let (u0, _) = level.speed_and_intensity();
        let s = |f: f64| (1.0 + 70.8 * (f * LENGTH_SCALE_M / u0).powi(2)).powf(-5.0 / 6.0);
        let integral = |lo: f64, hi: f64| {
            let m = 4000;
            (0..m).map(|i| s(lo + (i as f64 + 0.5) * (hi - lo) / m as f64) * (hi - lo) / m as f64).sum::<f64>()
        };
        let ratio = 100f64.powf(1.0 / (COMPONENTS as f64 - 1.0));
        let edge = |cell: i32| 0.03 * ratio.powf(cell as f64 - 0.5);
        let (dt, seconds) = (0.1, 400.0);
        let u = speeds(&Wind::new(level, 1.0, 7), seconds, dt);
        let low = band_energy(&u, dt, edge(6), edge(14));
        let high = band_energy(&u, dt, edge(14), edge(22));
        let want = integral(edge(6), edge(14)) / integral(edge(14), edge(22));
        let got = low / high;
        eprintln!("low/high band energy {got}, von Kármán {want}");
        assert!((got / want - 1.0).abs() < 0.1, "low/high band energy {got}, von Kármán {want}");
        // The inertial range falls off: 5× up in frequency, far less energy.
        assert!(got > 2.0, "{got}");
    }

    #[test]
    fn gusts_are_reproducible_for_a_seed_and_differ_between_seeds() {
        let a = speeds(&Wind::new(WindLevel::High, 1.0, 3), 30.0, 0.01);
        assert_eq!(a, speeds(&Wind::new(WindLevel::High, 1.0, 3), 30.0, 0.01));
        let b = speeds(&Wind::new(WindLevel::High, 1.0, 4), 30.0, 0.01);
        assert!(a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max) > 0.05);
    }

    /// The generator's hanging wool tapestry (1.0 × 1.4 m, pinned top edge, gravity
    /// prestress, ζ = 0.03), the sheet the documented swings refer to.
    fn tapestry() -> SheetSolver {
        hanging([1.0, 1.4], material(2.0e7, 0.3, 0.45, 1.5e-3, Some(5.0e-5), 0.03), 24)
    }

    #[test]
    fn documented_peak_swings_per_level() {
        let solver = tapestry();
        let config = SimulationConfig { modes: 32, ..Default::default() };
        for (level, documented) in LEVELS.into_iter().zip([0.02, 0.08, 0.20]) {
            let mut peaks = Vec::new();
            for seed in 0..4 {
                let mut sim = Simulation::new(&solver, &config).unwrap_or_else(|e| panic!("{e}"));
                sim.set_wind(Some(Wind::new(level, 1.0, seed)));
                let mut peak = 0.0f64;
                for step in 0..20_000 {
                    sim.step();
                    if step % 50 == 49 {
                        peak = peak.max(sim.displacement().unwrap_or_else(|e| panic!("{e}")).max_abs());
                    }
                }
                peaks.push(peak);
            }
            // docs/physics.md: peaks of about 2, 8 and 20 cm over 20 s. The peak of a
            // random gust history varies by seed (±15 % over these four), so each seed
            // must land within a factor 1.5 and their mean within 20 %.
            let mean = peaks.iter().sum::<f64>() / peaks.len() as f64;
            assert!((mean / documented - 1.0).abs() < 0.2, "{level:?}: mean peak {mean} m vs {documented} m");
            for p in &peaks {
                assert!(p / documented > 1.0 / 1.5 && p / documented < 1.5, "{level:?}: peaks {peaks:?}");
            }
        }
    }
}
