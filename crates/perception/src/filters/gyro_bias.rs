//! Gyroscope bias estimation at rest. A MEMS gyro reads a few °/s even when still, and
//! that offset drifts with temperature; integrated, it turns the attitude (yaw without
//! a magnetometer; tilt too while the accelerometer correction lags). While the station is
//! still, the gyro's mean *is* the bias, so we learn it then.
//!
//! Rest is decided from spread, not level: over the last `window_s`, every gyro axis's
//! standard deviation is below `gyro_std_rad_s` and the accelerometer magnitude's is below
//! `accel_std_g`. Judging the spread means a large bias cannot hide rest (a threshold on
//! the level would never fire for a gyro that reads 5 °/s still). The first rest sets the
//! bias to the window mean; later rests follow it with time constant `time_constant_s`.
//! Spread alone cannot tell rest from a perfectly steady turn, so once a bias is known a
//! window whose mean is more than `max_step_rad_s` away from it is motion, not rest (a
//! real bias drifts with temperature over minutes, not by degrees per second at once),
//! and before that a mean above `max_bias_rad_s` (beyond any MEMS gyro's offset) is.

use std::collections::VecDeque;

/// Tuning of a [`GyroBiasEstimator`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GyroBiasParams {
    /// Stillness must hold over this many seconds.
    pub window_s: f64,
    /// Largest per-axis gyro standard deviation at rest, rad/s.
    pub gyro_std_rad_s: f64,
    /// Largest standard deviation of |accel| at rest, g.
    pub accel_std_g: f64,
    /// Time constant of the bias update during later rests, seconds.
    pub time_constant_s: f64,
    /// Largest distance of a rest window's mean gyro from the known bias, rad/s.
    pub max_step_rad_s: f64,
    /// Largest bias believed before any is known, rad/s per axis.
    pub max_bias_rad_s: f64,
}

impl Default for GyroBiasParams {
    /// Half a second of stillness, 0.6 °/s and 0.01 g spread (a few times a consumer
    /// MEMS IMU's noise at 100 Hz, far below a hand's tremor), 2 s time constant, 1 °/s
    /// largest step, 10 °/s largest bias.
    fn default() -> Self {
        Self {
            window_s: 0.5,
            gyro_std_rad_s: 0.6f64.to_radians(),
            accel_std_g: 0.01,
            time_constant_s: 2.0,
            max_step_rad_s: 1f64.to_radians(),
            max_bias_rad_s: 10f64.to_radians(),
        }
    }
}

/// Online gyro-bias estimate, updated while the IMU is at rest.
#[derive(Debug, Clone)]
pub struct GyroBiasEstimator {
    p: GyroBiasParams,
    /// (time, gyro rad/s, |accel| g)
    window: VecDeque<(f64, [f64; 3], f64)>,
    bias: Option<[f64; 3]>,
    at_rest: bool,
    last_t: Option<f64>,
}

impl GyroBiasEstimator {
    /// No bias known yet (zero is subtracted until the first rest).
    pub fn new(p: GyroBiasParams) -> Self {
        Self { p, window: VecDeque::new(), bias: None, at_rest: false, last_t: None }
    }

    /// The bias currently subtracted, rad/s.
    pub fn bias(&self) -> [f64; 3] {
        self.bias.unwrap_or([0.0; 3])
    }

    /// Whether the last update found the IMU at rest.
    pub fn at_rest(&self) -> bool {
        self.at_rest
    }

    /// Feeds one sample (time s, gyro rad/s, accel in g) and returns the bias-corrected
    /// gyro. Non-finite samples are passed through corrected but do not enter the window.
    pub fn update(&mut self, t: f64, gyro: [f64; 3], accel: [f64; 3]) -> [f64; 3] {
        let a = (accel[0] * accel[0] + accel[1] * accel[1] + accel[2] * accel[2]).sqrt();
        if t.is_finite() && gyro.iter().all(|g| g.is_finite()) && a.is_finite() && self.last_t.is_none_or(|l| t > l) {
            let dt = self.last_t.map_or(0.0, |l| t - l);
            self.last_t = Some(t);
            self.window.push_back((t, gyro, a));
            while self.window.front().is_some_and(|f| t - f.0 > self.p.window_s) {
                self.window.pop_front();
            }
            let rest = self.rest_mean(t);
            self.at_rest = rest.is_some();
            if let Some(mean) = rest {
                self.bias = Some(match self.bias {
                    None => mean,
                    Some(b) => {
                        let w = (dt / self.p.time_constant_s).clamp(0.0, 1.0);
                        [0, 1, 2].map(|k| b[k] + w * (mean[k] - b[k]))
                    }
                });
            }
        }
        let b = self.bias();
        [gyro[0] - b[0], gyro[1] - b[1], gyro[2] - b[2]]
    }

    /// The window's mean gyro when the window is at rest, `None` otherwise.
    fn rest_mean(&self, t: f64) -> Option<[f64; 3]> {
        let first = self.window.front()?;
        // The window must really span `window_s` (at least 8 samples), so one still sample
        // after a gap is not "rest".
        if self.window.len() < 8 || t - first.0 < 0.9 * self.p.window_s {
            return None;
        }
        let n = self.window.len() as f64;
        let mut mean = [0.0f64; 4];
        for s in &self.window {
            for k in 0..3 {
                mean[k] += s.1[k] / n;
            }
            mean[3] += s.2 / n;
        }
        let mut var = [0.0f64; 4];
        for s in &self.window {
            for k in 0..3 {
                var[k] += (s.1[k] - mean[k]).powi(2) / n;
            }
            var[3] += (s.2 - mean[3]).powi(2) / n;
        }
        let g2 = self.p.gyro_std_rad_s * self.p.gyro_std_rad_s;
        let near_bias = match self.bias {
            Some(b) => (0..3).all(|k| (mean[k] - b[k]).abs() < self.p.max_step_rad_s),
            None => mean[..3].iter().all(|m| m.abs() < self.p.max_bias_rad_s),
        };
        let rest = near_bias && var[..3].iter().all(|&v| v < g2) && var[3] < self.p.accel_std_g * self.p.accel_std_g;
        rest.then_some([mean[0], mean[1], mean[2]])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filters::ahrs::{tilt_deg, Madgwick};

    /// A small deterministic noise source (xorshift), uniform in [-1, 1).
    struct Noise(u64);
    impl Noise {
        fn next(&mut self) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        }
    }

    #[test]
    fn learns_a_large_bias_at_rest_and_holds_it_while_moving() {
        let bias = [3.0f64.to_radians(), -5.0f64.to_radians(), 1.5f64.to_radians()];
        let mut est = GyroBiasEstimator::new(GyroBiasParams::default());
        let mut noise = Noise(0x9E37_79B9_7F4A_7C15);
        let dt = 0.01;
        // 2 s still, then 2 s of a 30 °/s turn about x, then 2 s still again.
        let mut rest_seen = false;
        for i in 0..600 {
            let t = i as f64 * dt;
            let moving = (2.0..4.0).contains(&t);
            let w = if moving { 30f64.to_radians() } else { 0.0 };
            let g = [0, 1, 2].map(|k| bias[k] + if k == 0 { w } else { 0.0 } + 0.002 * noise.next());
            let a = [0.001 * noise.next(), 0.001 * noise.next(), 1.0 + 0.001 * noise.next()];
            est.update(t, g, a);
            if (1.0..2.0).contains(&t) {
                assert!(est.at_rest(), "still at t = {t}");
                rest_seen = true;
            }
            if (2.0..4.4).contains(&t) {
                // Spread while the window holds a step of the turn, and a steady turn is
                // far from the known bias: never rest.
                assert!(!est.at_rest(), "moving at t = {t}");
            }
        }
        assert!(rest_seen);
        let b = est.bias();
        for k in 0..3 {
            assert!((b[k] - bias[k]).abs() < 0.05f64.to_radians(), "axis {k}: {} vs {}", b[k], bias[k]);
        }
    }

    /// Heading about the world z axis of the sensor's x axis, degrees.
    fn yaw_deg(q: [f64; 4]) -> f64 {
        let [w, x, y, z] = q;
        (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z)).to_degrees()
    }

    #[test]
    fn bias_correction_stops_madgwick_drifting_on_a_still_tilted_imu() {
        // Tilted 20° about x, gyro biased 0.8 °/s about every axis. The accelerometer holds
        // the tilt either way; the heading has nothing to hold it (no magnetometer), so
        // uncorrected it turns with the bias, corrected it stays.
        let tilt = 20f64.to_radians();
        let accel = [0.0, tilt.sin(), tilt.cos()];
        let bias = [0.8f64.to_radians(); 3];
        let mut plain = Madgwick::new(0.05);
        let mut corrected = Madgwick::new(0.05);
        let mut est = GyroBiasEstimator::new(GyroBiasParams::default());
        let dt = 0.01;
        let mut yaw_at_5 = (0.0, 0.0);
        for i in 0..3000 {
            let t = i as f64 * dt;
            plain.update(bias, accel, None, dt);
            let g = est.update(t, bias, accel);
            corrected.update(g, accel, None, dt);
            if i == 500 {
                yaw_at_5 = (yaw_deg(plain.quaternion()), yaw_deg(corrected.quaternion()));
            }
        }
        let drift_plain = (yaw_deg(plain.quaternion()) - yaw_at_5.0).abs();
        let drift_corr = (yaw_deg(corrected.quaternion()) - yaw_at_5.1).abs();
        assert!(drift_corr < 0.01, "corrected heading drift {drift_corr}° over 25 s");
        assert!(drift_plain > 10.0, "uncorrected heading drift {drift_plain}° over 25 s");
        assert!((tilt_deg(corrected.quaternion()) - 20.0).abs() < 0.05);
    }

    #[test]
    fn garbage_never_poisons_the_bias() {
        let mut est = GyroBiasEstimator::new(GyroBiasParams::default());
        for i in 0..200 {
            let t = i as f64 * 0.01;
            let g = if i % 7 == 0 { [f64::NAN, f64::INFINITY, 0.0] } else { [0.01, 0.0, 0.0] };
            let out = est.update(t, g, [0.0, 0.0, 1.0]);
            if i % 7 != 0 {
                assert!(out.iter().all(|x| x.is_finite()));
            }
        }
        assert!(est.bias().iter().all(|x| x.is_finite()));
        // Time going backwards is ignored too.
        est.update(0.5, [1.0, 1.0, 1.0], [0.0, 0.0, 1.0]);
        assert!((est.bias()[0] - 0.01).abs() < 1e-9);
    }
}
