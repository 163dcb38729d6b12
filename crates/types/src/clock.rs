//! Time for the whole station. Every timestamp comes from a [`Clock`], so a replay on a
//! [`VirtualClock`] is deterministic; `Instant::now` is banned elsewhere by clippy.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// Nanoseconds on a station clock (host monotonic time or virtual replay time).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, serde::Serialize, serde::Deserialize)]
pub struct Timestamp(pub u64);

impl Timestamp {
    /// A timestamp from seconds (negative or non-finite values saturate to 0).
    pub fn from_secs_f64(s: f64) -> Self {
        if s.is_finite() && s > 0.0 {
            Timestamp((s * 1e9).round().min(u64::MAX as f64) as u64)
        } else {
            Timestamp(0)
        }
    }
    /// This timestamp in seconds.
    pub fn as_secs_f64(self) -> f64 {
        self.0 as f64 * 1e-9
    }
    /// Seconds from `earlier` to `self` (negative when `earlier` is later).
    pub fn seconds_since(self, earlier: Timestamp) -> f64 {
        (self.0 as f64 - earlier.0 as f64) * 1e-9
    }
}

/// A source of time. Implementations must be monotonic.
pub trait Clock: Send + Sync {
    /// The current time.
    fn now(&self) -> Timestamp;
}

/// Host monotonic time, counted from the moment the clock was made.
#[derive(Debug, Clone)]
pub struct MonotonicClock {
    start: Instant,
}

impl MonotonicClock {
    /// A clock whose zero is now.
    #[allow(clippy::disallowed_methods)] // the one place that reads the host clock
    pub fn new() -> Self {
        MonotonicClock { start: Instant::now() }
    }
}

impl Default for MonotonicClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for MonotonicClock {
    fn now(&self) -> Timestamp {
        Timestamp(self.start.elapsed().as_nanos().min(u64::MAX as u128) as u64)
    }
}

/// Replay time: moves only when told to, so runs on it are bit-for-bit repeatable.
/// Clones share the same time.
#[derive(Debug, Clone, Default)]
pub struct VirtualClock {
    nanos: Arc<AtomicU64>,
}

impl VirtualClock {
    /// A virtual clock at time zero.
    pub fn new() -> Self {
        Self::default()
    }
    /// Moves the clock forward by `nanos` (saturating).
    pub fn advance(&self, nanos: u64) {
        let _ = self.nanos.fetch_update(Ordering::SeqCst, Ordering::SeqCst, |v| Some(v.saturating_add(nanos)));
    }
    /// Moves the clock to `t` if that is later than now; time never runs backwards.
    pub fn advance_to(&self, t: Timestamp) {
        self.nanos.fetch_max(t.0, Ordering::SeqCst);
    }
}

impl Clock for VirtualClock {
    fn now(&self) -> Timestamp {
        Timestamp(self.nanos.load(Ordering::SeqCst))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn virtual_clock_is_shared_and_monotonic() {
        let c = VirtualClock::new();
        let d = c.clone();
        c.advance(1_000);
        assert_eq!(d.now(), Timestamp(1_000));
        c.advance_to(Timestamp(500));
        assert_eq!(c.now(), Timestamp(1_000), "advance_to must not go backwards");
        c.advance(u64::MAX);
        assert_eq!(c.now(), Timestamp(u64::MAX), "advance saturates");
    }

    #[test]
    fn seconds_round_trip_and_bad_input_saturates() {
        assert_eq!(Timestamp::from_secs_f64(1.5).0, 1_500_000_000);
        assert_eq!(Timestamp::from_secs_f64(f64::NAN).0, 0);
        assert_eq!(Timestamp::from_secs_f64(-3.0).0, 0);
        assert!((Timestamp(2_500_000_000).as_secs_f64() - 2.5).abs() < 1e-12);
        assert!(Timestamp(1).seconds_since(Timestamp(3)) < 0.0);
    }

    #[test]
    fn monotonic_clock_never_runs_backwards() {
        let c = MonotonicClock::new();
        let a = c.now();
        let b = c.now();
        assert!(b >= a);
    }
}
