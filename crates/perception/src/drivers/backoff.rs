//! Exponential reconnect delay: a driver whose device is missing or just went away waits
//! `initial`, then twice that, and so on up to `max`, so an unplugged digitizer costs a
//! few wake-ups a second at first and one every few seconds later; a successful open
//! resets it, so the next unplug is noticed and retried quickly again.

use std::time::Duration;

/// Reconnect delays: `initial`, doubling on every failure, capped at `max`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Backoff {
    initial: Duration,
    max: Duration,
    next: Duration,
}

impl Backoff {
    /// The first delay before the first retry.
    pub const DEFAULT_INITIAL: Duration = Duration::from_millis(100);
    /// The longest delay.
    pub const DEFAULT_MAX: Duration = Duration::from_secs(5);

    /// Delays from `initial` doubling up to `max` (`max` below `initial` is raised to it;
    /// a zero `initial` is read as 1 ms so the delays still grow).
    pub fn new(initial: Duration, max: Duration) -> Self {
        let initial = initial.max(Duration::from_millis(1));
        let max = max.max(initial);
        Backoff { initial, max, next: initial }
    }

    /// The delay to wait now; the one after it is twice as long (up to the cap).
    pub fn next_delay(&mut self) -> Duration {
        let d = self.next;
        self.next = self.next.saturating_mul(2).min(self.max);
        d
    }

    /// The delay [`Backoff::next_delay`] would return, without advancing.
    pub fn peek(&self) -> Duration {
        self.next
    }

    /// Back to the first delay (after a successful open).
    pub fn reset(&mut self) {
        self.next = self.initial;
    }

    /// The first delay.
    pub fn initial(&self) -> Duration {
        self.initial
    }

    /// The cap.
    pub fn max(&self) -> Duration {
        self.max
    }
}

impl Default for Backoff {
    /// 100 ms doubling to 5 s.
    fn default() -> Self {
        Backoff::new(Self::DEFAULT_INITIAL, Self::DEFAULT_MAX)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn doubles_to_the_cap_and_resets() {
        let mut b = Backoff::default();
        let ms: Vec<u128> = (0..10).map(|_| b.next_delay().as_millis()).collect();
        assert_eq!(ms, vec![100, 200, 400, 800, 1600, 3200, 5000, 5000, 5000, 5000]);
        b.reset();
        assert_eq!(b.peek(), Duration::from_millis(100));
        assert_eq!(b.next_delay(), Duration::from_millis(100));
        assert_eq!(b.next_delay(), Duration::from_millis(200));
    }

    #[test]
    fn degenerate_settings_still_grow_and_never_overflow() {
        let mut b = Backoff::new(Duration::ZERO, Duration::ZERO);
        assert_eq!((b.initial(), b.max()), (Duration::from_millis(1), Duration::from_millis(1)));
        assert_eq!(b.next_delay(), Duration::from_millis(1));
        let mut b = Backoff::new(Duration::from_millis(3), Duration::MAX);
        assert_eq!(b.next_delay(), Duration::from_millis(3));
        assert_eq!(b.next_delay(), Duration::from_millis(6));
        for _ in 0..200 {
            b.next_delay();
        }
        assert_eq!(b.peek(), Duration::MAX, "saturates at the cap instead of overflowing");
        let mut b = Backoff::new(Duration::from_secs(2), Duration::from_secs(1));
        assert_eq!((b.next_delay(), b.next_delay()), (Duration::from_secs(2), Duration::from_secs(2)));
    }
}
