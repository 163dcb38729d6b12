//! Latency accounting: one HDR histogram (microsecond resolution, 1 µs – 1 h, three
//! significant digits, fixed memory however long the station runs) per stage and for the
//! end-to-end latency, summarised as mean, p50 and p99 in milliseconds.
//!
//! What each measures (docs/station.md): `perception` one `advance` (the ticks due, from
//! the bytes pushed since the last), `interaction` and `physics` one 1 kHz tick each,
//! `render` one frame, and `end_to_end` the time from the newest input tick a frame shows
//! (its aligned device time) to the frame complete.

use hdrhistogram::Histogram;

/// The stages timed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// Input tick → frame complete.
    EndToEnd,
    /// Device bytes → `InputFrame`s.
    Perception,
    /// An `InputFrame` → loads, intensity, view.
    Interaction,
    /// One physics step.
    Physics,
    /// One frame.
    Render,
}

const STAGES: usize = 5;

impl Stage {
    fn index(self) -> usize {
        match self {
            Stage::EndToEnd => 0,
            Stage::Perception => 1,
            Stage::Interaction => 2,
            Stage::Physics => 3,
            Stage::Render => 4,
        }
    }
}

/// Mean, median and 99th percentile, milliseconds.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Percentiles {
    /// Mean.
    pub mean: f64,
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
}

/// The JSON `latency_ms` object.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct LatencySummary {
    /// Input tick → frame complete.
    pub end_to_end: Percentiles,
    /// Per `advance`.
    pub perception: Percentiles,
    /// Per tick.
    pub interaction: Percentiles,
    /// Per tick.
    pub physics: Percentiles,
    /// Per frame.
    pub render: Percentiles,
}

/// The histograms.
#[derive(Debug, Clone)]
pub struct LatencyBook {
    stages: Vec<Histogram<u64>>,
    frame: Histogram<u64>,
}

fn histogram() -> Histogram<u64> {
    // 1 µs to 1 h at 3 significant digits: a few tens of kB each, fixed.
    Histogram::new_with_bounds(1, 3_600_000_000, 3).expect("constant histogram bounds are valid")
}

fn micros(seconds: f64) -> u64 {
    if seconds.is_finite() {
        (seconds * 1e6).round().clamp(1.0, 3600e6) as u64
    } else {
        3_600_000_000
    }
}

fn summarise(h: &Histogram<u64>) -> Percentiles {
    if h.is_empty() {
        return Percentiles::default();
    }
    Percentiles {
        mean: h.mean() / 1e3,
        p50: h.value_at_quantile(0.5) as f64 / 1e3,
        p99: h.value_at_quantile(0.99) as f64 / 1e3,
    }
}

impl Default for LatencyBook {
    fn default() -> Self {
        LatencyBook { stages: (0..STAGES).map(|_| histogram()).collect(), frame: histogram() }
    }
}

impl LatencyBook {
    /// Records `seconds` for `stage` (clamped to 1 µs – 1 h; non-finite reads as 1 h).
    pub fn record(&mut self, stage: Stage, seconds: f64) {
        self.stages[stage.index()].saturating_record(micros(seconds));
    }

    /// Records one frame's wall time, seconds.
    pub fn record_frame(&mut self, seconds: f64) {
        self.frame.saturating_record(micros(seconds));
    }

    /// Per-stage summary.
    pub fn summary(&self) -> LatencySummary {
        let s = |k: Stage| summarise(&self.stages[k.index()]);
        LatencySummary {
            end_to_end: s(Stage::EndToEnd),
            perception: s(Stage::Perception),
            interaction: s(Stage::Interaction),
            physics: s(Stage::Physics),
            render: s(Stage::Render),
        }
    }

    /// Frame times.
    pub fn frames(&self) -> Percentiles {
        summarise(&self.frame)
    }

    /// Adds `other`'s samples (another thread's book) to this one.
    pub fn merge(&mut self, other: &LatencyBook) {
        for (a, b) in self.stages.iter_mut().zip(&other.stages) {
            // Same bounds on both sides: addition cannot fail; a failure would only
            // lose the other thread's samples, never corrupt these.
            let _ = a.add(b);
        }
        let _ = self.frame.add(&other.frame);
    }

    /// Samples recorded for `stage`.
    pub fn count(&self, stage: Stage) -> u64 {
        self.stages[stage.index()].len()
    }
}

/// One series of durations in its own histogram (same bounds and resolution as the
/// book's), for measurements outside the station's stages: a link's encode and decode
/// times, a thin client's end-to-end latency and frame spacing.
#[derive(Debug, Clone)]
pub struct Series(Histogram<u64>);

impl Default for Series {
    fn default() -> Self {
        Series(histogram())
    }
}

impl Series {
    /// Records `seconds` (clamped as [`LatencyBook::record`] does).
    pub fn record(&mut self, seconds: f64) {
        self.0.saturating_record(micros(seconds));
    }

    /// Mean, p50, p99 in milliseconds (zeros when empty).
    pub fn summary(&self) -> Percentiles {
        summarise(&self.0)
    }

    /// Standard deviation in milliseconds (0 when empty).
    pub fn std_ms(&self) -> f64 {
        if self.0.is_empty() {
            0.0
        } else {
            self.0.stdev() / 1e3
        }
    }

    /// Samples recorded.
    pub fn len(&self) -> u64 {
        self.0.len()
    }

    /// Whether nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_of_known_samples_and_hard_values() {
        let mut b = LatencyBook::default();
        for k in 1..=100 {
            b.record(Stage::Render, k as f64 * 1e-3);
        }
        let r = b.summary().render;
        assert!((r.mean - 50.5).abs() < 0.1, "{r:?}");
        assert!((r.p50 - 50.0).abs() < 0.1 && (r.p99 - 99.0).abs() < 0.1, "{r:?}");
        // NaN, infinities, negatives and huge values are recorded, clamped, never panic.
        for v in [f64::NAN, f64::INFINITY, -1.0, 1e9] {
            b.record(Stage::EndToEnd, v);
        }
        assert_eq!(b.count(Stage::EndToEnd), 4);
        assert!(b.summary().end_to_end.p99 <= 3_610_000.0);
        assert_eq!(b.summary().physics, Percentiles::default());
    }

    #[test]
    fn a_series_gives_mean_and_spread() {
        let mut s = Series::default();
        assert!(s.is_empty() && s.std_ms() == 0.0);
        for v in [0.010, 0.020, 0.030] {
            s.record(v);
        }
        assert_eq!(s.len(), 3);
        assert!((s.summary().mean - 20.0).abs() < 0.05, "{:?}", s.summary());
        // Population standard deviation of 10, 20, 30 ms.
        assert!((s.std_ms() - 8.165).abs() < 0.05, "{}", s.std_ms());
    }
}
