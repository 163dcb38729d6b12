//! What every generated device shares: a drifting device clock sampled at a fixed rate,
//! and a jittery transport whose delay never reorders reports.

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

use super::ScriptOptions;

/// Most reports (HID) or samples (IMU) one session may hold: a bound on memory for
/// scripts with absurd durations or rates.
pub const MAX_SAMPLES: u64 = 20_000_000;

pub(super) struct Timing {
    period_s: f64,
    rate_factor: f64,
    device_start_s: f64,
    latency_s: f64,
    jitter_s: f64,
}

impl Timing {
    pub(super) fn new(o: &ScriptOptions, rate_hz: f64) -> Self {
        Timing {
            period_s: 1.0 / rate_hz,
            rate_factor: 1.0 + o.drift_ppm * 1e-6,
            device_start_s: o.device_clock_start_s,
            latency_s: o.latency_ms * 1e-3,
            jitter_s: o.jitter_ms * 1e-3,
        }
    }

    /// True time of sample `n`.
    pub(super) fn true_time(&self, n: u64) -> f64 {
        n as f64 * self.period_s / self.rate_factor
    }

    /// Device clock at sample `n`.
    pub(super) fn device_time(&self, n: u64) -> f64 {
        self.device_start_s + n as f64 * self.period_s
    }

    /// The first sample at or after true time `t`.
    pub(super) fn first_at_or_after(&self, t: f64) -> u64 {
        let mut n = (t * self.rate_factor / self.period_s).ceil().max(0.0) as u64;
        while n > 0 && self.true_time(n - 1) >= t {
            n -= 1;
        }
        while self.true_time(n) < t {
            n += 1;
        }
        n
    }
}

/// First-in-first-out transport with a constant latency and exponential jitter.
pub(super) struct Transport {
    rng: Pcg64,
    last_us: u64,
}

impl Transport {
    pub(super) fn new(seed: u64) -> Self {
        Transport { rng: Pcg64::seed_from_u64(seed), last_us: 0 }
    }

    /// Arrival time in µs of something sent at true time `t`, and its delay in s.
    pub(super) fn arrive(&mut self, t: &Timing, sent_s: f64) -> (u64, f64) {
        let jitter = if t.jitter_s > 0.0 {
            let u: f64 = self.rng.gen();
            -t.jitter_s * (1.0 - u).ln()
        } else {
            0.0
        };
        // Rounded up to the microsecond, so nothing arrives before it was sent plus latency.
        let at = ((sent_s + t.latency_s + jitter) * 1e6 - 1e-6).ceil().max(0.0) as u64;
        let at = at.max(self.last_us);
        self.last_us = at;
        (at, at as f64 * 1e-6 - sent_s)
    }

    /// A standard normal deviate (Box–Muller).
    pub(super) fn normal(&mut self) -> f64 {
        let u1: f64 = self.rng.gen();
        let u2: f64 = self.rng.gen();
        (-2.0 * (1.0 - u1).ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}
