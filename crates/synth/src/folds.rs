//! The rest shape of the hanging tapestry: a few gentle vertical folds, analytic in the
//! material coordinates, that fade to zero at the pinned top edge.
//!
//! The folds are the *exact* rest surface the renderer draws. `rest_offset.csv` is a
//! sampling of them on a grid chosen fine enough that its bilinear interpolant stays
//! within [`REST_GRID_TOLERANCE_M`] of the analytic surface (measured, not assumed).

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use selvedge_types::scene::{DisplacementField, FieldSample, SceneError};

/// Largest allowed distance between the bilinear rest-offset grid and the analytic folds.
pub const REST_GRID_TOLERANCE_M: f64 = 1e-4;

/// One cosine fold across the width, drifting slightly with height.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FoldComponent {
    /// Amplitude at the bottom edge, metres.
    pub amplitude_m: f64,
    /// Wavelength along s, metres.
    pub wavelength_m: f64,
    /// Phase at the top edge, radians.
    pub phase: f64,
    /// Phase drift per metre below the top edge (slanted folds), radians per metre.
    pub slant_rad_per_m: f64,
}

/// Out-of-plane rest offset u_n(s, t) = w(t) · Σ_k A_k g(t) cos(2π s/λ_k + φ_k + β_k (h − t)),
/// with the fade w(t) = 1 − exp(−((h − t)/L)²) (zero, with zero slope, at the pinned top
/// edge t = h) and the growth g(t) = 0.6 + 0.4 (h − t)/h (folds open towards the hem).
#[derive(Debug, Clone, PartialEq)]
pub struct Folds {
    /// Sheet extent along s, metres.
    pub width_m: f64,
    /// Sheet extent along t, metres (the pinned edge is t = height).
    pub height_m: f64,
    /// Fade length L below the pinned edge, metres.
    pub fade_m: f64,
    /// The superposed folds.
    pub components: Vec<FoldComponent>,
}

impl Folds {
    /// Three folds with seeded wavelengths (0.2–0.6 m), amplitudes (4–9 mm each, peak sum
    /// about 1–2 cm), phases and slants: the same seed always gives the same folds.
    pub fn from_seed(seed: u64, width_m: f64, height_m: f64) -> Folds {
        let mut rng = Pcg64::seed_from_u64(seed ^ 0x5eed_f01d_5eed_f01d);
        let bands = [(0.20, 0.30, 0.006, 0.008), (0.30, 0.45, 0.006, 0.009), (0.45, 0.60, 0.004, 0.006)];
        let components = bands
            .iter()
            .map(|&(l0, l1, a0, a1)| FoldComponent {
                wavelength_m: rng.gen_range(l0..l1),
                amplitude_m: rng.gen_range(a0..a1),
                phase: rng.gen_range(0.0..std::f64::consts::TAU),
                slant_rad_per_m: rng.gen_range(-0.6..0.6),
            })
            .collect();
        Folds { width_m, height_m, fade_m: 0.3, components }
    }

    /// u_n and its derivatives at (s, t).
    pub fn value_and_gradient(&self, s: f64, t: f64) -> (f64, f64, f64) {
        let h = self.height_m;
        let d = h - t;
        let e = (-(d / self.fade_m).powi(2)).exp();
        let w = 1.0 - e;
        let dw_dt = -2.0 * d / (self.fade_m * self.fade_m) * e;
        let g = 0.6 + 0.4 * d / h;
        let dg_dt = -0.4 / h;
        let (mut sum, mut sum_ds, mut sum_dt) = (0.0, 0.0, 0.0);
        for c in &self.components {
            let k = std::f64::consts::TAU / c.wavelength_m;
            let (sn, cs) = (k * s + c.phase + c.slant_rad_per_m * d).sin_cos();
            sum += c.amplitude_m * g * cs;
            sum_ds += -c.amplitude_m * g * sn * k;
            sum_dt += c.amplitude_m * (dg_dt * cs + g * c.slant_rad_per_m * sn);
        }
        (w * sum, w * sum_ds, dw_dt * sum + w * sum_dt)
    }

    /// The offset as a sheet-frame field sample (u_s = u_t = 0).
    pub fn sample(&self, s: f64, t: f64) -> FieldSample {
        let (u, ds, dt) = self.value_and_gradient(s, t);
        FieldSample { value: [0.0, 0.0, u], d_ds: [0.0, 0.0, ds], d_dt: [0.0, 0.0, dt] }
    }

    /// The folds sampled on an `nx` × `ny` node grid.
    pub fn to_field(&self, nx: usize, ny: usize) -> Result<DisplacementField, SceneError> {
        DisplacementField::from_fn(nx, ny, self.width_m, self.height_m, |s, t| {
            [0.0, 0.0, self.value_and_gradient(s, t).0]
        })
    }

    /// Largest |bilinear(field) − u_n| over every cell's centre and edge midpoints (where
    /// the interpolation error of a smooth function peaks).
    pub fn grid_error(&self, field: &DisplacementField) -> f64 {
        let (nx, ny) = (field.nx(), field.ny());
        let mut worst = 0.0f64;
        for j in 0..ny - 1 {
            let (t0, t1) = (field.node_t(j), field.node_t(j + 1));
            for i in 0..nx - 1 {
                let (s0, s1) = (field.node_s(i), field.node_s(i + 1));
                let (sm, tm) = (0.5 * (s0 + s1), 0.5 * (t0 + t1));
                for (s, t) in [(sm, tm), (sm, t0), (s0, tm)] {
                    let err = (field.sample(s, t)[2] - self.value_and_gradient(s, t).0).abs();
                    worst = worst.max(err);
                }
            }
        }
        worst
    }

    /// The coarsest grid (s spacing ≈ t spacing, 64·k + 1 nodes along s) whose bilinear
    /// interpolant is within `tolerance_m` of the folds, with its measured error.
    pub fn fitted_field(&self, tolerance_m: f64) -> Result<(DisplacementField, f64), SceneError> {
        let mut k = 1usize;
        loop {
            let nx = 64 * k + 1;
            let ny = 1 + ((nx - 1) as f64 * self.height_m / self.width_m).round().max(1.0) as usize;
            let field = self.to_field(nx, ny)?;
            let err = self.grid_error(&field);
            // Give up refining at 1025 nodes along s and return the finest grid.
            if err <= tolerance_m || k == 16 {
                return Ok((field, err));
            }
            k += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn folds_fade_at_the_pinned_edge_and_are_seeded() {
        let f = Folds::from_seed(3, 1.0, 1.4);
        for s in [0.0, 0.3, 0.77, 1.0] {
            let (u, ds, dt) = f.value_and_gradient(s, 1.4);
            assert_eq!((u, ds), (0.0, 0.0));
            assert!(dt.abs() < 1e-12);
        }
        let peak = (0..=100).map(|i| f.value_and_gradient(i as f64 / 100.0, 0.0).0.abs()).fold(0.0, f64::max);
        assert!(peak > 0.005 && peak < 0.025, "peak {peak}");
        assert_eq!(f, Folds::from_seed(3, 1.0, 1.4));
        assert_ne!(f, Folds::from_seed(4, 1.0, 1.4));
    }

    #[test]
    fn gradient_matches_finite_differences() {
        let f = Folds::from_seed(11, 1.0, 1.4);
        let h = 1e-6;
        for &(s, t) in &[(0.1, 0.2), (0.5, 0.7), (0.9, 1.3), (0.33, 1.1)] {
            let (_, ds, dt) = f.value_and_gradient(s, t);
            let fs = (f.value_and_gradient(s + h, t).0 - f.value_and_gradient(s - h, t).0) / (2.0 * h);
            let ft = (f.value_and_gradient(s, t + h).0 - f.value_and_gradient(s, t - h).0) / (2.0 * h);
            assert!((ds - fs).abs() < 1e-7 && (dt - ft).abs() < 1e-7, "({s},{t})");
        }
    }

    #[test]
    fn fitted_grid_meets_the_tolerance() {
        let f = Folds::from_seed(0, 1.0, 1.4);
        let (field, err) = f.fitted_field(REST_GRID_TOLERANCE_M).unwrap_or_else(|e| panic!("{e}"));
        assert!(err <= REST_GRID_TOLERANCE_M, "{err}");
        assert_eq!((field.nx() - 1) % 64, 0);
        // Spot checks away from the probe points.
        for &(s, t) in &[(0.123, 0.456), (0.871, 0.0312), (0.5, 1.399)] {
            assert!((field.sample(s, t)[2] - f.value_and_gradient(s, t).0).abs() <= REST_GRID_TOLERANCE_M);
        }
    }
}
