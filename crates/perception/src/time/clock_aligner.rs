//! Device clock → host time. A device stamps each sample with its own clock (a free
//! running counter that drifts, wraps — HID scan time is 16 bits of 100 µs and wraps
//! every 6.5536 s — and restarts when the device resets); the host sees the sample
//! later by a transport delay that is never negative but jitters. Following Olson's
//! passive synchronisation (IROS 2010) the aligner fits the *lower envelope* of
//! (device time, arrival time) over a sliding window: the rate from a least-squares
//! line through the earliest arrival of each eighth of the window, then the intercept
//! that puts the line under every sample. The intercept is the minimum transport delay, not the mean,
//! so jitter cannot bias it, and the rate tracks the drift.
//!
//! Wraps are resolved with the host clock (the wrap count that puts the sample closest
//! to its predicted arrival), so gaps longer than a wrap period are handled. A sample
//! that arrives earlier than the envelope allows by more than `reset_threshold_s`
//! cannot be a delay — the device clock jumped (a reset) — and the window restarts; so
//! do three arrivals in a row later than `late_threshold_s` (a jump the other way).

use std::collections::VecDeque;

/// Tuning of a [`ClockAligner`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlignerParams {
    /// Seconds per device tick (100 µs for HID scan time).
    pub tick_s: f64,
    /// Counter period in ticks (65536 for a 16-bit counter; 0 = never wraps).
    pub wrap_ticks: u64,
    /// Window of samples the envelope is fitted to, seconds.
    pub window_s: f64,
    /// An arrival this much earlier than the envelope means the device clock jumped.
    pub reset_threshold_s: f64,
    /// Three arrivals in a row this much later than the envelope mean the same (no
    /// transport is that slow for long): the clock jumped back.
    pub late_threshold_s: f64,
}

impl AlignerParams {
    /// HID digitizer scan time: 16 bits of 100 µs.
    pub fn hid_scan_time() -> Self {
        Self { tick_s: 1e-4, wrap_ticks: 1 << 16, window_s: 4.0, reset_threshold_s: 0.02, late_threshold_s: 0.25 }
    }

    /// A 32-bit microsecond counter (the Selvedge serial framing).
    pub fn micros_u32() -> Self {
        Self { tick_s: 1e-6, wrap_ticks: 1 << 32, window_s: 4.0, reset_threshold_s: 0.02, late_threshold_s: 0.25 }
    }
}

/// Online device → host time mapping.
#[derive(Debug, Clone)]
pub struct ClockAligner {
    p: AlignerParams,
    /// (unwrapped device seconds, host arrival seconds), in order.
    window: VecDeque<(f64, f64)>,
    /// Unwrapped tick count of the last sample.
    last_ticks: Option<u64>,
    /// Fitted envelope: host = a + b · device.
    fit: Option<(f64, f64)>,
    resets: u64,
    late_run: u32,
}

impl ClockAligner {
    /// An aligner with no samples yet.
    pub fn new(p: AlignerParams) -> Self {
        Self { p, window: VecDeque::new(), last_ticks: None, fit: None, resets: 0, late_run: 0 }
    }

    /// Device clock jumps detected so far.
    pub fn resets(&self) -> u64 {
        self.resets
    }

    /// Feeds a sample stamped `raw_ticks` by the device that arrived at `host_s`, and
    /// returns the host time at which the device says it happened. Non-finite host times
    /// are ignored (`None`).
    pub fn observe(&mut self, raw_ticks: u64, host_s: f64) -> Option<f64> {
        if !host_s.is_finite() {
            return None;
        }
        let ticks = self.unwrap(raw_ticks, host_s);
        let d = ticks as f64 * self.p.tick_s;
        if let Some(pred) = self.predict_seconds(d) {
            self.late_run = if host_s > pred + self.p.late_threshold_s { self.late_run + 1 } else { 0 };
            if host_s < pred - self.p.reset_threshold_s || self.late_run >= 3 {
                self.late_run = 0;
                // Earlier than any delay allows: the device clock jumped. Start over.
                self.resets += 1;
                self.window.clear();
                self.fit = None;
                let ticks = raw_ticks;
                self.last_ticks = Some(ticks);
                let d = ticks as f64 * self.p.tick_s;
                self.window.push_back((d, host_s));
                self.refit();
                return self.event_time(d);
            }
        }
        self.last_ticks = Some(ticks);
        self.window.push_back((d, host_s));
        while let Some(&(d0, _)) = self.window.front() {
            if d - d0 > self.p.window_s && self.window.len() > 2 {
                self.window.pop_front();
            } else {
                break;
            }
        }
        self.refit();
        self.event_time(d)
    }

    /// The host time at which the device clock read `d` (the envelope passes through the
    /// earliest arrivals, i.e. the starts of ticks).
    fn event_time(&self, d: f64) -> Option<f64> {
        self.predict_seconds(d)
    }

    fn predict_seconds(&self, d: f64) -> Option<f64> {
        self.fit.map(|(a, b)| a + b * d)
    }

    fn unwrap(&self, raw: u64, host_s: f64) -> u64 {
        let w = self.p.wrap_ticks;
        let Some(last) = self.last_ticks else { return raw };
        if w == 0 {
            return raw;
        }
        let raw = raw % w;
        // Expected tick count from the host clock (or just "after the last one").
        let expected = match (self.fit, self.window.back()) {
            (Some((a, b)), _) if b > 0.0 => ((host_s - a) / b / self.p.tick_s).max(0.0),
            (_, Some(&(_, h_last))) => last as f64 + ((host_s - h_last).max(0.0) / self.p.tick_s),
            _ => last as f64,
        };
        let base = (expected / w as f64).floor() as i64;
        let mut best = raw;
        let mut best_err = f64::INFINITY;
        for k in [base - 1, base, base + 1] {
            if k < 0 {
                continue;
            }
            let cand = k as u64 * w + raw;
            let err = (cand as f64 - expected).abs();
            if err < best_err {
                best_err = err;
                best = cand;
            }
        }
        best
    }

    /// The lower envelope of the window: its rate from the earliest arrivals of eight bins
    /// (a long baseline, so the delay noise of the minima barely tilts it), then the
    /// intercept that puts the line under every sample.
    fn refit(&mut self) {
        let n = self.window.len();
        let (Some(&(d_first, _)), Some(&(d_last, _))) = (self.window.front(), self.window.back()) else {
            self.fit = None;
            return;
        };
        let span = d_last - d_first;
        let mut b = 1.0;
        if n >= 16 && span > 0.5 {
            // Earliest arrival of each of 8 bins, then a least-squares line through them.
            const BINS: usize = 8;
            let mut low = [(f64::INFINITY, 0.0f64); BINS];
            for p in &self.window {
                let k = (((p.0 - d_first) / span) * BINS as f64).floor().clamp(0.0, BINS as f64 - 1.0) as usize;
                let r = p.1 - p.0;
                if r < low[k].0 {
                    low[k] = (r, p.0);
                }
            }
            let pts: Vec<(f64, f64)> = low.iter().filter(|x| x.0.is_finite()).map(|x| (x.1, x.0)).collect();
            if pts.len() >= 4 {
                let m = pts.len() as f64;
                let (mx, my) = (pts.iter().map(|p| p.0).sum::<f64>() / m, pts.iter().map(|p| p.1).sum::<f64>() / m);
                let sxx: f64 = pts.iter().map(|p| (p.0 - mx) * (p.0 - mx)).sum();
                let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
                if sxx > 0.0 {
                    let slope = 1.0 + sxy / sxx;
                    // A rate far from 1 is not a clock (e.g. right after a jump): keep 1.
                    if (slope - 1.0).abs() < 1e-3 {
                        b = slope;
                    }
                }
            }
        }
        let a = self.window.iter().map(|p| p.1 - b * p.0).fold(f64::INFINITY, f64::min);
        self.fit = Some((a, b));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Simulated HID stream: a 16-bit 100 µs scan-time counter running 50 ppm fast from a
    /// random start, a report every ~8 ms, transport delay exponential (mean 1 ms) capped
    /// at 4 ms, and a device reset at 10 s. Errors against the true host time at which the
    /// device clock read each sample's timestamp.
    fn simulate(seed: u64) -> (Vec<f64>, u64) {
        let mut s = seed | 1;
        let mut rnd = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut a = ClockAligner::new(AlignerParams::hid_scan_time());
        let rate = 1.0 + 50e-6;
        let mut dev0 = rnd() * 6.5;
        let mut t_reset = 0.0;
        let mut errs = Vec::new();
        let mut t = 0.0;
        while t < 20.0 {
            t += 0.008 + 0.0005 * rnd();
            if t > 10.0 && t_reset == 0.0 {
                t_reset = t;
                dev0 = rnd() * 6.5 - t * rate; // the counter restarts somewhere else
            }
            let device_s = dev0 + t * rate;
            let tick = (device_s / 1e-4).floor().max(0.0);
            let ticks = (tick as u64) % 65536;
            // Truth: the host time at which the device clock read this tick.
            let truth = (tick * 1e-4 - dev0) / rate;
            let delay = (-(1.0 - rnd()).ln() * 1e-3).min(4e-3);
            let host = t + delay;
            let est = a.observe(ticks, host);
            let since = if t_reset > 0.0 { t - t_reset } else { t };
            if since > 2.0 {
                if let Some(e) = est {
                    errs.push(e - truth);
                }
            }
        }
        (errs, a.resets())
    }

    #[test]
    fn p99_error_is_within_a_tenth_of_a_millisecond_after_two_seconds() {
        for seed in [1u64, 7, 42, 1234] {
            let (errs, resets) = simulate(seed);
            assert_eq!(resets, 1, "seed {seed}: the reset is detected once");
            let mut errs: Vec<f64> = errs.iter().map(|e| e.abs()).collect();
            errs.sort_by(f64::total_cmp);
            let p99 = errs[(errs.len() as f64 * 0.99) as usize];
            eprintln!("seed {seed}: p99 error {:.1} µs over {} samples", p99 * 1e6, errs.len());
            assert!(p99 <= 1e-4, "seed {seed}: p99 error {:.1} µs", p99 * 1e6);
        }
    }

    #[test]
    fn non_finite_host_times_are_ignored() {
        let mut a = ClockAligner::new(AlignerParams::hid_scan_time());
        assert_eq!(a.observe(10, f64::NAN), None);
        assert!(a.observe(10, 1.0).is_some_and(|x| x.is_finite()));
    }
}
