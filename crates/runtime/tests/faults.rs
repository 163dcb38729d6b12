//! The station under abuse, lock-step: a touchscreen unplugged mid-press and plugged back,
//! bursts of garbage reports and a device clock that jumps. The model is a tiny untrained
//! field (what it shows does not matter here; that every frame keeps coming does). The
//! touches come from the bundled recording (FlatFrog report layout) through the real
//! decoders.

mod common;

use std::path::Path;

use common::tiny_station;
use rand::{Rng, SeedableRng};
use selvedge_mock::replay::{read_sources, Replay};
use selvedge_perception::device::DeviceEvent;
use selvedge_perception::hid::{MultitouchLayout, ReportDescriptor};
use selvedge_runtime::Station;
use selvedge_types::Timestamp;

fn fixture(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/station").join(name)
}

/// Lock-step over `events` at 30 frames per second until `end`; every frame due must come.
fn run(station: &mut Station, events: &[DeviceEvent], end: Timestamp) -> u64 {
    let period = 1_000_000_000 / 30;
    let (mut next, mut k) = (0usize, 0u64);
    loop {
        let due = Timestamp(period * (k + 1));
        if due > end {
            return k;
        }
        while next < events.len() && events[next].time() <= due {
            station.ingest(&events[next]);
            next += 1;
        }
        station.advance(due);
        let f = station.frame(due, 0.0).unwrap_or_else(|e| panic!("frame {k}: {e}"));
        assert_eq!(f.index, k);
        // Full size, or the interactive size while the pinch moves the view.
        assert!(
            [16, 8].contains(&f.image.width) && f.image.data.len() == (f.image.width * f.image.height * 4) as usize
        );
        k += 1;
    }
}

#[test]
fn an_unplug_garbage_and_a_clock_jump_are_survived_and_counted() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut station = tiny_station(dir.path());
    let sources = read_sources(&[fixture("press-drag-pinch.hid")], None).unwrap_or_else(|e| panic!("{e}"));
    let replay = Replay::new(&sources, Some(0.0));
    let all = replay.events().to_vec();
    let DeviceEvent::Connected { device, description, .. } = all[0].clone() else { panic!("no Connected first") };
    let desc = match &description.kind {
        selvedge_perception::device::DeviceKind::Hid { descriptor } => descriptor.clone(),
        other => panic!("not HID: {other:?}"),
    };
    let layout = MultitouchLayout::from_descriptor(&ReportDescriptor::parse(&desc).unwrap_or_else(|e| panic!("{e}")));
    let scan_wrap = {
        let r = &layout.reports[0];
        let e = r.scan_time.unwrap_or_else(|| panic!("FlatFrog reports carry a scan time"));
        layout.element_range(e).map_or(1 << 16, |(_, max)| max + 1)
    };
    let at = |s: f64| Timestamp::from_secs_f64(s);
    let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
    let mut events = Vec::new();
    for ev in all.into_iter().filter(|e| !matches!(e, DeviceEvent::Disconnected { .. })) {
        let t = ev.time();
        // Unplugged mid-press (0.5 s) and back 0.3 s later.
        if t >= at(0.5) && t < at(0.8) {
            continue;
        }
        let ev = match ev {
            // After 2 s the device's scan-time clock jumps by half its range.
            DeviceEvent::Data { device, arrived, bytes } if arrived >= at(2.0) => {
                let mut r = layout.decode(&bytes).unwrap_or_else(|e| panic!("{e}"));
                r.scan_time = r.scan_time.map(|s| (s + scan_wrap / 2) % scan_wrap);
                DeviceEvent::Data { device, arrived, bytes: layout.encode(&r).unwrap_or_else(|e| panic!("{e}")) }
            }
            other => other,
        };
        events.push(ev);
    }
    events.push(DeviceEvent::Disconnected { device, at: at(0.5), reason: "unplugged (test)".into() });
    events.push(DeviceEvent::Connected { device, description, at: at(0.8) });
    // 400 garbage reports between 1.0 and 1.1 s: any length, any bytes, any report ID.
    for k in 0..400 {
        let n = rng.gen_range(0..300);
        let bytes: Vec<u8> = (0..n).map(|_| rng.gen()).collect();
        events.push(DeviceEvent::Data { device, arrived: at(1.0 + k as f64 * 0.1 / 400.0), bytes });
    }
    events.sort_by_key(DeviceEvent::time);
    let frames = run(&mut station, &events, at(4.5));
    let s = station.summary();
    assert_eq!(frames, 135);
    assert_eq!(s.frames, frames);
    assert_eq!(s.perception.disconnects, 1, "{:?}", s.perception);
    assert_eq!(s.perception.connects, 2, "{:?}", s.perception);
    let hid = &s.perception.hid[0].1;
    assert!(hid.decode_errors >= 300, "garbage decoded as touches? {hid:?}");
    assert!(hid.clock_resets + hid.clock_clamped >= 1, "the clock jump went unseen: {hid:?}");
    // The press lifts at the unplug and lands again after it: two touches for it.
    let press: Vec<_> = s.touches.iter().filter(|t| t.start_s < 1.0).collect();
    assert!(press.len() >= 2, "{:?}", s.touches);
    assert!(s.touches.iter().filter_map(|t| t.hit_material_m).flatten().all(f64::is_finite));
    let peak = s.peak_displacement.unwrap_or_else(|| panic!("the press did not move the sheet"));
    assert!(peak.u_n_m.is_finite() && peak.u_n_m.abs() < 0.1, "{peak:?}");
}

#[test]
fn the_live_station_runs_a_recording_at_its_own_pace_on_threads() {
    use selvedge_runtime::live::{realtime_replay, run_live};
    use selvedge_types::{Clock, MonotonicClock};
    use std::sync::atomic::AtomicBool;
    use std::sync::Arc;
    let dir = tempfile::tempdir().expect("tempdir");
    let station = tiny_station(dir.path());
    let sources = read_sources(&[fixture("press-drag-pinch.hid")], None).unwrap_or_else(|e| panic!("{e}"));
    let replay = Replay::new(&sources, Some(0.0));
    let clock: Arc<dyn Clock> = Arc::new(MonotonicClock::new());
    let (source, events) = realtime_replay(&replay, Arc::clone(&clock), 0.2);
    let stop = Arc::new(AtomicBool::new(false));
    let mut seen = 0u64;
    let s = run_live(station, clock, source, events, stop, None, |f| {
        assert_eq!(f.index, seen);
        seen += 1;
        Ok(())
    })
    .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.frames, seen);
    // 4.2 s at up to 30 frames per second, on a busy 2-core machine.
    assert!(s.frames >= 20 && s.frames <= 130, "{} frames", s.frames);
    assert!(s.ticks >= 4000, "{} ticks", s.ticks);
    assert_eq!(s.touches.len(), 4, "{:?}", s.touches);
    assert_eq!(s.live.device_connects, 1, "{:?}", s.live);
    assert!((s.camera.zoom - 2.0).abs() < 0.06, "pinch zoom {}", s.camera.zoom);
    for p in [s.latency_ms.end_to_end, s.latency_ms.render, s.latency_ms.physics] {
        assert!(p.mean > 0.0 && p.p99 >= p.p50, "{p:?}");
    }
}
