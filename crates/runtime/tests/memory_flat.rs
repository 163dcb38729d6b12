//! Ten million 1 kHz ticks (2.8 hours of station time) lock-step on a virtual clock with
//! a frame every 1000 s: the resident memory must not grow. Alone in its test binary, so
//! no other test's allocations show in the process's memory.

mod common;

use common::tiny_station;
use selvedge_types::Timestamp;

fn resident_bytes() -> u64 {
    let statm = std::fs::read_to_string("/proc/self/statm").expect("/proc/self/statm");
    let pages: u64 = statm.split_whitespace().nth(1).and_then(|v| v.parse().ok()).expect("resident pages");
    pages * 4096
}

#[test]
fn memory_stays_flat_over_ten_million_ticks() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut station = tiny_station(dir.path());
    let tick = 1_000_000u64;
    // Warm up: a few frames and 10⁵ ticks, so buffers and histograms exist.
    for k in 1..=100u64 {
        station.advance(Timestamp(k * 1000 * tick));
        if k % 25 == 0 {
            station.frame(Timestamp(k * 1000 * tick), 0.0).unwrap_or_else(|e| panic!("{e}"));
        }
    }
    let before = resident_bytes();
    // 10⁷ ticks in 1 s steps (plus the resampler's delay), a frame every 1000 s.
    let start = 100u64;
    for k in 1..=10_001u64 {
        let now = Timestamp((start + k) * 1000 * tick);
        station.advance(now);
        if k % 1000 == 0 {
            station.frame(now, 0.0).unwrap_or_else(|e| panic!("{e}"));
        }
    }
    let after = resident_bytes();
    let s = station.summary();
    assert!(s.ticks >= 10_000_000, "{} ticks", s.ticks);
    let grown = after.saturating_sub(before);
    assert!(grown < 4 << 20, "resident memory grew by {} KiB over 10⁷ ticks", grown >> 10);
}
