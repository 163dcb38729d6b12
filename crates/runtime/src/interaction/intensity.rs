//! The interaction intensity I_int of the paper's eq. 6, made precise (docs/station.md):
//!
//! I_int(t) = α ∫_Ω |p(x, t)| dA + β ∫_Ω ‖∇ₛp(x, t)‖ dA,
//!
//! p the disturbance field (force per area on the sheet). The paper's second term is a
//! divergence, which vanishes for a purely normal press; the surface gradient's norm
//! measures the same thing (how concentrated the push is) and does not. For a contact of
//! force F and radius r with the fingertip profile p(ρ) = 4F/(πr²)(1 − ρ²/r²)³ both
//! integrals are closed-form: ∫|p| dA = F and ∫‖∇ₛp‖ dA = (384/105) F / r. A change of
//! gravity Δg adds the body force ρ_A |Δg| over the sheet's area (its gradient is 0).
//! α and β are the configured weights divided by the reference press's two integrals, so
//! that the reference press has I_int = w_α + w_β normalised to 1.

use selvedge_physics::LoadCase;

use crate::config::IntensityConfig;

/// ∫‖∇ₛp‖ dA = CONCENTRATION · F / r for the fingertip profile.
pub const CONCENTRATION: f64 = 384.0 / 105.0;

/// Time constant of the smoothing of dI/dt, seconds: a touch landing within one 1 kHz
/// tick reads as a rate of about 1/τ, far above any threshold, without single-tick noise.
const RATE_TAU_S: f64 = 0.01;

/// What the meter reads at one tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Intensity {
    /// I_int (1 for the reference press).
    pub value: f64,
    /// Smoothed dI_int/dt, per second.
    pub rate_per_s: f64,
}

/// Eq. 6 on the loads of each tick, with the rate of change.
#[derive(Debug, Clone)]
pub struct IntensityMeter {
    alpha: f64,
    beta: f64,
    areal_density: f64,
    area_m2: f64,
    last: Option<f64>,
    rate: f64,
}

impl IntensityMeter {
    /// A meter for a sheet of `area_m2` and `areal_density` kg/m², weighted by `c`.
    pub fn new(c: &IntensityConfig, areal_density: f64, area_m2: f64) -> Self {
        let sum = c.weight_magnitude + c.weight_concentration;
        let alpha = c.weight_magnitude / sum / c.reference_force_n;
        let beta = c.weight_concentration / sum / (CONCENTRATION * c.reference_force_n / c.reference_radius_m);
        IntensityMeter { alpha, beta, areal_density, area_m2, last: None, rate: 0.0 }
    }

    /// The two integrals of eq. 6 for `load`: (∫|p| dA, ∫‖∇ₛp‖ dA). Non-finite parts
    /// count as nothing (the physics ignores them too).
    pub fn integrals(&self, load: &LoadCase) -> (f64, f64) {
        let (mut magnitude, mut concentration) = (0.0, 0.0);
        for p in &load.points {
            let f = (p.force[0] * p.force[0] + p.force[1] * p.force[1] + p.force[2] * p.force[2]).sqrt();
            if !(f.is_finite() && p.radius.is_finite() && p.radius > 0.0) {
                continue;
            }
            magnitude += f;
            concentration += CONCENTRATION * f / p.radius;
        }
        let g = load.gravity_change;
        let dg = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
        if dg.is_finite() {
            magnitude += self.areal_density * dg * self.area_m2;
        }
        (magnitude, concentration)
    }

    /// I_int of `load` at this tick and its smoothed rate; `dt_s` is the tick length.
    pub fn read(&mut self, load: &LoadCase, dt_s: f64) -> Intensity {
        let (m, c) = self.integrals(load);
        let value = self.alpha * m + self.beta * c;
        if let Some(last) = self.last {
            let k = (dt_s / RATE_TAU_S).min(1.0);
            self.rate += k * ((value - last) / dt_s - self.rate);
        }
        self.last = Some(value);
        Intensity { value, rate_per_s: self.rate }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use selvedge_physics::loads::contact_pressure;
    use selvedge_physics::PointLoad;

    fn press(force: f64, radius: f64) -> LoadCase {
        LoadCase { points: vec![PointLoad { at: [0.5, 0.5], force: [0.0, 0.0, -force], radius }], ..Default::default() }
    }

    #[test]
    fn the_reference_press_reads_one_and_a_sharper_press_more() {
        let c = IntensityConfig::default();
        let mut m = IntensityMeter::new(&c, 0.45, 1.4);
        let i = m.read(&press(c.reference_force_n, c.reference_radius_m), 1e-3);
        assert!((i.value - 1.0).abs() < 1e-12, "{}", i.value);
        // Same force, half the radius: the concentration term doubles.
        let sharp = m.read(&press(c.reference_force_n, 0.5 * c.reference_radius_m), 1e-3).value;
        assert!((sharp - 1.5).abs() < 1e-12, "{sharp}");
        assert_eq!(m.read(&LoadCase::default(), 1e-3).value, 0.0);
        // NaN loads count as nothing.
        assert_eq!(m.read(&press(f64::NAN, 0.01), 1e-3).value, 0.0);
    }

    #[test]
    fn the_closed_form_gradient_integral_matches_quadrature() {
        let (f, r) = (1.3, 0.02);
        let n = 200_000;
        let h = r / n as f64;
        let mut sum = 0.0;
        for k in 0..n {
            let rho = (k as f64 + 0.5) * h;
            let dp = (f * contact_pressure(rho + 1e-9, r) - f * contact_pressure(rho - 1e-9, r)) / 2e-9;
            sum += dp.abs() * 2.0 * std::f64::consts::PI * rho * h;
        }
        assert!((sum - CONCENTRATION * f / r).abs() < 1e-4 * sum, "{sum} vs {}", CONCENTRATION * f / r);
    }

    #[test]
    fn a_landing_touch_is_a_fast_rise() {
        let c = IntensityConfig::default();
        let mut m = IntensityMeter::new(&c, 0.45, 1.4);
        for _ in 0..20 {
            assert_eq!(m.read(&LoadCase::default(), 1e-3).rate_per_s, 0.0);
        }
        let first = m.read(&press(1.0, 0.015), 1e-3).rate_per_s;
        assert!(first > c.burst_rate_per_s, "{first}");
        let mut last = first;
        for _ in 0..100 {
            last = m.read(&press(1.0, 0.015), 1e-3).rate_per_s;
        }
        assert!(last.abs() < 1e-3 * first, "a held press settles: {last}");
    }
}
