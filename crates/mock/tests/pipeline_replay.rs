//! Scripted gesture sessions, encoded as real descriptors' reports and real serial
//! framings, replayed through the perception pipeline on a virtual clock, and scored
//! against the generator's ground truth.

use selvedge_mock::generator::{GestureScript, HidGenerator, HidSession, ImuGenerator};
use selvedge_mock::recording::Recording;
use selvedge_mock::replay::{Replay, ReplaySource};
use selvedge_perception::device::DeviceId;
use selvedge_perception::device::SerialProtocol;
use selvedge_perception::filters::ahrs::tilt_deg;
use selvedge_perception::pipeline::{PerceptionPipeline, PipelineParams};
use selvedge_types::{ContactPhase, GestureEvent, InputFrame, VirtualClock};

const FIXTURES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/fixtures/hid");

fn descriptor(path: &str) -> Vec<u8> {
    let p = format!("{FIXTURES}/{path}");
    let rec = Recording::read(std::path::Path::new(&p))
        .unwrap_or_else(|e| panic!("{e}: the shared fixtures must sit beside the checkout (../shared/fixtures)"));
    rec.descriptor.expect("descriptor")
}

fn script(text: &str) -> GestureScript {
    GestureScript::from_toml(text, "test script").unwrap()
}

fn replay(recordings: &[&Recording]) -> (Vec<InputFrame>, selvedge_perception::pipeline::PipelineStats) {
    let sources: Vec<ReplaySource> = recordings
        .iter()
        .enumerate()
        .map(|(i, r)| ReplaySource::new(r, DeviceId(i as u16), "generated", None).unwrap())
        .collect();
    // The generator's times are true times: keep them so ticks line up with the truth.
    let replay = Replay::new(&sources, None);
    let mut pipeline = PerceptionPipeline::new(PipelineParams::default()).unwrap();
    let clock = VirtualClock::new();
    let mut frames = Vec::new();
    replay.run_virtual(&mut pipeline, &clock, 0.2, |f| frames.push(f.clone()));
    (frames, pipeline.stats())
}

const SESSION: &str = r#"
[options]
seed = 11
rate_hz = 120
drift_ppm = 50
device_clock_start_s = 3.0
latency_ms = 0.5
jitter_ms = 1.0
[[tap]]
at = [0.25, 0.25]
start_s = 0.2
[[press]]
at = [0.7, 0.3]
start_s = 0.6
duration_s = 0.8
[[drag]]
from = [0.2, 0.6]
to = [0.8, 0.6]
start_s = 1.8
duration_s = 0.6
[[pinch]]
centre = [0.5, 0.5]
radius_from = 0.1
radius_to = 0.25
start_s = 2.8
duration_s = 0.7
[[rotate]]
centre = [0.5, 0.5]
radius = 0.2
angle_from_deg = 0
angle_to_deg = 60
start_s = 4.0
duration_s = 0.8
"#;

fn generate(desc: &str, text: &str) -> HidSession {
    HidGenerator::new(&descriptor(desc)).unwrap().generate(&script(text)).unwrap()
}

#[test]
fn a_replayed_session_gives_identical_frames_every_run_and_through_the_file_format() {
    let s = generate("hid-tools/3m_0596_0506.hid", SESSION);
    let (a, _) = replay(&[&s.recording]);
    let (b, _) = replay(&[&s.recording]);
    // Through text: written as hid-recorder lines and read back.
    let text = s.recording.to_text();
    let reread = Recording::parse(&text, "reread").unwrap();
    let (c, _) = replay(&[&reread]);
    let json = |f: &[InputFrame]| f.iter().map(|f| serde_json::to_string(f).unwrap()).collect::<Vec<_>>();
    assert!(a.len() > 4500);
    assert_eq!(json(&a), json(&b));
    assert_eq!(json(&a), json(&c));
}

/// Touch-downs and lift-offs as ticks: (downs, ups), sorted.
fn down_up_ticks(frames: &[InputFrame]) -> (Vec<u64>, Vec<u64>) {
    let (mut downs, mut ups) = (Vec::new(), Vec::new());
    for f in frames {
        for c in &f.contacts {
            match c.phase {
                ContactPhase::Down => downs.push(f.tick),
                ContactPhase::Up => ups.push(f.tick),
                ContactPhase::Move => {}
            }
        }
    }
    downs.sort_unstable();
    ups.sort_unstable();
    (downs, ups)
}

/// The first tick at or after each contact's first and last report, plus `offset_s`.
fn true_ticks(s: &HidSession, offset_s: f64) -> (Vec<u64>, Vec<u64>) {
    let tick = |t: f64| ((t + offset_s) * 1000.0 - 1e-9).ceil() as u64;
    let mut downs: Vec<u64> = s.truth.contacts.iter().map(|c| tick(c.samples[0].time_s)).collect();
    let mut ups: Vec<u64> = s.truth.contacts.iter().filter_map(|c| c.samples.last()).map(|x| tick(x.time_s)).collect();
    downs.sort_unstable();
    ups.sort_unstable();
    (downs, ups)
}

fn assert_within_one_tick(desc: &str, got: &(Vec<u64>, Vec<u64>), want: &(Vec<u64>, Vec<u64>)) {
    assert_eq!(got.0.len(), want.0.len(), "{desc}: every touch appears once");
    assert_eq!(got.1.len(), want.1.len(), "{desc}: every touch lifts once");
    for (g, w) in got.0.iter().zip(&want.0).chain(got.1.iter().zip(&want.1)) {
        assert!(g.abs_diff(*w) <= 1, "{desc}: tick {g} vs true {w}");
    }
}

/// With an instant link, every touch-down and lift-off lands within one tick of the
/// first tick at or after the report that carried it, on descriptors with and without
/// Scan Time or Contact Count, and in hybrid mode.
#[test]
fn touch_downs_and_lifts_land_within_one_tick_of_their_reports() {
    let instant = SESSION.replace("latency_ms = 0.5", "latency_ms = 0.0").replace("jitter_ms = 1.0", "jitter_ms = 0.0");
    for desc in [
        "hid-tools/3m_0596_0506.hid",                  // 6 slots, width/height, no scan time
        "hid-tools/flatfrog_25b5_0002.hid",            // 20 slots, scan time, pressure
        "recordings/steam-deck_fts3528_2808_1015.hid", // 4 slots, scan time
        "hid-tools/atmel_03eb_211c.hid",               // 1 slot, no contact count
        "hid-tools/n_trig_1b96_0c03.hid",              // 2 slots, scan time: pinches go hybrid
    ] {
        let s = generate(desc, &instant);
        let (frames, stats) = replay(&[&s.recording]);
        assert_within_one_tick(desc, &down_up_ticks(&frames), &true_ticks(&s, 0.0));
        assert_eq!(stats.tracker.lost, 0, "{desc}: no touch timed out");
    }
}

/// Over a drifting, jittery link the Scan Time puts each touch at its scan: once the
/// aligner has 2 s of reports, downs and lifts land within one tick of the scan time
/// plus the link's minimum delay (the lower envelope the aligner fits), not wherever
/// the jitter put the report's arrival.
#[test]
fn scan_time_alignment_keeps_touches_on_their_ticks_despite_jitter() {
    let text = r#"
[options]
seed = 21
drift_ppm = 50
device_clock_start_s = 5.0
latency_ms = 0.5
jitter_ms = 1.0
[[drag]]
from = [0.1, 0.1]
to = [0.9, 0.1]
start_s = 0.05
duration_s = 2.2
[[tap]]
at = [0.3, 0.5]
start_s = 2.5
[[tap]]
at = [0.6, 0.5]
start_s = 3.0
[[press]]
at = [0.5, 0.8]
start_s = 3.5
duration_s = 0.6
[[pinch]]
centre = [0.5, 0.5]
radius_from = 0.1
radius_to = 0.2
start_s = 4.5
duration_s = 0.5
"#;
    for desc in ["hid-tools/flatfrog_25b5_0002.hid", "hid-tools/n_trig_1b96_0c03.hid"] {
        let s = generate(desc, text);
        let (frames, _) = replay(&[&s.recording]);
        let (mut got, mut want) = (down_up_ticks(&frames), true_ticks(&s, 0.0005));
        // Skip the warm-up drag (the first down and up).
        got.0.remove(0);
        got.1.remove(0);
        want.0.remove(0);
        want.1.remove(0);
        assert_within_one_tick(desc, &got, &want);
        // Arrival times alone would miss: the jitter moves some reports by 2+ ticks.
        let late = s.truth.events.iter().filter(|e| e.delay_s > 0.0025).count();
        assert!(late > 10, "{desc}: the link is jittery enough to matter ({late} reports > 2.5 ms late)");
    }
}

#[test]
fn the_scripted_gestures_are_recognised() {
    let s = generate("hid-tools/3m_0596_0506.hid", SESSION);
    let (frames, _) = replay(&[&s.recording]);
    let events: Vec<(u64, &GestureEvent)> =
        frames.iter().flat_map(|f| f.gestures.iter().map(move |g| (f.tick, g))).collect();
    let taps: Vec<[f64; 2]> =
        events.iter().filter_map(|e| if let GestureEvent::Tap { at, .. } = e.1 { Some(*at) } else { None }).collect();
    assert_eq!(taps.len(), 1);
    assert!((taps[0][0] - 0.25).abs() < 0.005 && (taps[0][1] - 0.25).abs() < 0.005, "{taps:?}");
    let press: Vec<u64> =
        events.iter().filter(|e| matches!(e.1, GestureEvent::PressStart { .. })).map(|e| e.0).collect();
    assert_eq!(press.len(), 1);
    assert!((1000..1020).contains(&press[0]), "press after 0.4 s held: tick {}", press[0]);
    let drag_end =
        events.iter().find_map(|e| if let GestureEvent::DragEnd { at, .. } = e.1 { Some(*at) } else { None });
    let end = drag_end.expect("a drag");
    assert!((end[0] - 0.8).abs() < 0.01, "drag ends near x = 0.8: {end:?}");
    let scale = events
        .iter()
        .rev()
        .filter(|e| e.0 < 3600)
        .find_map(|e| if let GestureEvent::Pinch { scale, .. } = e.1 { Some(*scale) } else { None })
        .expect("a pinch");
    // The One Euro filter lags a moving finger by a few ms; the last scale before the
    // lift is a few percent short of the true 2.5.
    assert!((scale - 2.5).abs() < 0.1, "pinch 0.1 → 0.25: scale {scale}");
    let angle = events
        .iter()
        .rev()
        .find_map(|e| if let GestureEvent::Rotate { angle_rad, .. } = e.1 { Some(*angle_rad) } else { None })
        .expect("a rotation");
    // The script turns +60° from +x towards +y, i.e. clockwise on a y-down screen.
    assert!((angle.to_degrees() + 60.0).abs() < 2.0, "rotation {}°", angle.to_degrees());
}

#[test]
fn ten_fingers_over_two_slot_reports_are_all_tracked() {
    let paths: Vec<String> = (0..10).map(|i| format!("[[{x}, 0.2], [{x}, 0.8]]", x = 0.05 + 0.09 * i as f64)).collect();
    let text = format!(
        "[options]\nseed = 3\njitter_ms = 0.5\n[[touches]]\nstart_s = 0.1\nduration_s = 1.0\npaths = [{}]\n",
        paths.join(", ")
    );
    let s = generate("hid-tools/ActionStar_2101_1011.hid", &text);
    assert_eq!(s.truth.slots, 2);
    assert!(s.truth.frames.iter().any(|f| f.reports == 5), "10 contacts in 2-slot reports: 5 reports per frame");
    let (frames, stats) = replay(&[&s.recording]);
    let mid = frames.iter().find(|f| f.tick == 600).unwrap();
    assert_eq!(mid.contacts.len(), 10, "{stats:?}");
    for c in &mid.contacts {
        let truth = s.truth.contacts.iter().find(|t| t.contact_id == Some(c.device_id)).unwrap();
        let want = truth.position_at(0.6);
        // Raw (interpolated) positions within a report's worth of motion and the logical
        // quantisation; the aligned time is up to a transport delay late.
        assert!((c.raw_position[1] - want[1]).abs() < 0.01, "{:?} vs {want:?}", c.raw_position);
    }
    assert_eq!(stats.hid[0].1.frames.incomplete_frames, 0);
}

#[test]
fn imu_tilt_and_gyro_bias_come_through_both_framings() {
    let text = r#"
[options]
seed = 5
imu_rate_hz = 100
drift_ppm = -40
latency_ms = 0.5
jitter_ms = 1.0
gyro_bias_deg_s = [1.5, -1.0, 0.5]
gyro_noise_deg_s = 0.05
accel_noise_g = 0.002
[[rest]]
start_s = 0.0
duration_s = 2.0
[[tilt]]
axis = [1, 0, 0]
angle_deg = 25
start_s = 2.0
duration_s = 1.0
[[rest]]
start_s = 3.0
duration_s = 3.0
"#;
    for protocol in [SerialProtocol::Selvedge, SerialProtocol::Witmotion] {
        let s = ImuGenerator::new(protocol).generate(&script(text)).unwrap();
        let (frames, stats) = replay(&[&s.recording]);
        let last = frames.iter().rev().find(|f| f.attitude.is_some() && !f.stale.imu).unwrap();
        let a = last.attitude.unwrap();
        let tilt = tilt_deg(a.quaternion);
        assert!((tilt - 25.0).abs() < 0.5, "{protocol:?}: tilt {tilt}° ({stats:?})");
        assert!(a.at_rest);
        let bias = a.gyro_bias_rad_s.map(f64::to_degrees);
        for (k, want) in [1.5, -1.0, 0.5].iter().enumerate() {
            assert!((bias[k] - want).abs() < 0.1, "{protocol:?}: bias {bias:?}");
        }
        assert_eq!(stats.imu[0].1.checksum_errors, 0);
    }
}
