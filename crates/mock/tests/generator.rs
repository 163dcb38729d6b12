//! The gesture → recording generator on real descriptors: every generated report decodes
//! (with the perception decoder) to the ground truth, hybrid mode splits frames as
//! Microsoft's spec says, the device clock drifts and wraps, the transport never delivers
//! early, and the same seed gives the same bytes. The IMU captures decode to their truth
//! and their gyro integrates to their attitude.

use std::path::PathBuf;

use selvedge_mock::generator::{GestureScript, HidGenerator, HidSession, ImuGenerator};
use selvedge_mock::recording::Recording;
use selvedge_perception::device::SerialProtocol;
use selvedge_perception::serial::{SelvedgeDecoder, SelvedgeSample, WitmotionDecoder, WitmotionPacket};

fn descriptor(file: &str) -> Vec<u8> {
    let path = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/fixtures/hid")).join(file);
    let r = Recording::read(&path)
        .unwrap_or_else(|e| panic!("{e} (the shared fixtures must sit beside the checkout, as ../shared)"));
    r.descriptor.unwrap_or_else(|| panic!("{file} has no R: line"))
}

fn script(text: &str) -> GestureScript {
    GestureScript::from_toml(text, "test.toml").unwrap_or_else(|e| panic!("{e}"))
}

const DRAG_AND_PINCH: &str = r#"
[options]
rate_hz = 120
drift_ppm = 50
latency_ms = 0.5
jitter_ms = 1.0
seed = 11
[[drag]]
from = [0.1, 0.2]
to = [0.9, 0.7]
start_s = 0.05
duration_s = 0.6
[[pinch]]
centre = [0.5, 0.5]
radius_from = 0.05
radius_to = 0.35
angle_deg = 30
start_s = 1.0
duration_s = 0.7
"#;

const THREE_FINGERS: &str = r#"
[[touches]]
start_s = 2.0
duration_s = 0.4
paths = [[[0.1, 0.1], [0.2, 0.9]], [[0.5, 0.5]], [[0.9, 0.9], [0.8, 0.1], [0.6, 0.3]]]
"#;

/// Decodes every E: line and checks it against the truth; returns how many frames needed
/// more than one report (hybrid mode).
fn check_against_truth(name: &str, gen: &HidGenerator, s: &HidSession, period_s: f64, latency_s: f64) -> usize {
    let m = gen.layout();
    let truth = &s.truth;
    let (xl, xh) = truth.x_range.unwrap_or_else(|| panic!("{name}: no X range"));
    let (yl, yh) = truth.y_range.unwrap_or_else(|| panic!("{name}: no Y range"));
    let layout = m.report(truth.report_id).unwrap_or_else(|| panic!("{name}: report {}", truth.report_id));
    assert_eq!(s.recording.events.len(), truth.events.len());
    let mut last_arrival = 0.0;
    for (i, e) in s.recording.events.iter().enumerate() {
        let te = &truth.events[i];
        assert!((e.time_s() - te.arrival_s).abs() < 1e-9, "{name}: event {i} time");
        assert!(te.arrival_s >= last_arrival, "{name}: event {i} arrives before the one before it");
        assert!(te.delay_s >= latency_s - 1e-12, "{name}: event {i} delay {} < latency", te.delay_s);
        assert!(te.arrival_s >= te.time_s + latency_s - 1e-12, "{name}: event {i} arrives early");
        last_arrival = te.arrival_s;
        let t = m.decode(&e.bytes).unwrap_or_else(|err| panic!("{name}: event {i}: {err}"));
        assert_eq!(t.report_id, truth.report_id);
        let fr = &truth.frames[te.frame];
        let k = i - fr.first_event;
        assert!(k < fr.reports, "{name}: event {i}");
        if layout.contact_count.is_some() {
            let want = if k == 0 { fr.contacts.len() as i64 } else { 0 };
            assert_eq!(t.contact_count, Some(want), "{name}: event {i} contact count");
        }
        assert_eq!(t.scan_time, fr.scan_time, "{name}: event {i} scan time");
        if let (Some(st), Some((lo, hi))) = (t.scan_time, truth.scan_time_range) {
            let ticks = (fr.device_time_s * 1e4).round() as i64;
            assert_eq!(st, lo + ticks.rem_euclid(hi - lo + 1), "{name}: event {i} scan time ticks");
        }
        let chunk: Vec<usize> = fr.contacts.iter().copied().skip(k * truth.slots).take(truth.slots).collect();
        for (slot, c) in t.contacts.iter().enumerate() {
            let Some(&ci) = chunk.get(slot) else {
                // Unused slots are all zero.
                assert!(c.tip.unwrap_or(0) == 0 && c.x.unwrap_or(0) == 0, "{name}: event {i} slot {slot} unused");
                continue;
            };
            let tc = &truth.contacts[ci];
            let sample = tc.samples.iter().find(|s| s.frame == te.frame).unwrap_or_else(|| panic!("{name}: sample"));
            let p = tc.position_at(fr.time_s);
            assert_eq!([sample.x, sample.y], p);
            let ex = xl as f64 + p[0] * (xh - xl) as f64;
            let ey = yl as f64 + p[1] * (yh - yl) as f64;
            let (x, y) = (c.x.unwrap_or(i64::MIN) as f64, c.y.unwrap_or(i64::MIN) as f64);
            assert!(
                (x - ex).abs() <= 1.0 && (y - ey).abs() <= 1.0,
                "{name}: event {i} slot {slot}: ({x}, {y}) vs ({ex}, {ey})"
            );
            if layout.slots[slot].id.is_some() {
                assert_eq!(c.id, tc.contact_id, "{name}: event {i} slot {slot} id");
            }
            let tip = fr.time_s < tc.up_s || tc.samples.first().map(|s| s.frame) == Some(te.frame);
            assert_eq!(c.tip, Some(i64::from(tip)), "{name}: event {i} slot {slot} tip at {} s", fr.time_s);
            assert_eq!(sample.tip, tip);
            if layout.slots[slot].confidence.is_some() {
                assert_eq!(c.confidence, Some(1));
            }
        }
    }
    // Each contact: first reported within one frame of its true touch-down, tip 1 until the
    // one lift-off report, which comes within one frame of the true lift-off.
    for (ci, tc) in truth.contacts.iter().enumerate() {
        let (first, last) = (&tc.samples[0], &tc.samples[tc.samples.len() - 1]);
        assert!(first.time_s >= tc.down_s && first.time_s < tc.down_s + period_s * 1.01, "{name}: contact {ci} down");
        assert!(last.time_s >= tc.up_s && last.time_s < tc.up_s + period_s * 1.01, "{name}: contact {ci} up");
        assert!(!last.tip && tc.samples[..tc.samples.len() - 1].iter().all(|s| s.tip), "{name}: contact {ci} tips");
        for w in tc.samples.windows(2) {
            assert_eq!(w[1].frame, w[0].frame + 1, "{name}: contact {ci} skips a frame");
        }
    }
    truth.frames.iter().filter(|f| f.reports > 1).count()
}

fn generate(file: &str, text: &str) -> (HidGenerator, HidSession) {
    let g = HidGenerator::new(&descriptor(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
    let s = g.generate(&script(text)).unwrap_or_else(|e| panic!("{file}: {e}"));
    (g, s)
}

#[test]
fn steam_deck_drag_and_pinch_decode_to_the_truth() {
    let file = "recordings/steam-deck_fts3528_2808_1015.hid";
    let (g, s) = generate(file, DRAG_AND_PINCH);
    assert_eq!((g.report_id(), s.truth.slots), (1, 4));
    assert_eq!(s.truth.contacts.len(), 3);
    assert!(s.recording.events.iter().all(|e| e.bytes.len() == 60));
    assert_eq!(check_against_truth(file, &g, &s, 1.0 / 120.0, 0.5e-3), 0);
    // The pinch's fingers move apart along the 30° axis.
    let pinch: Vec<_> = s.truth.contacts.iter().filter(|c| c.action == "pinch[0]").collect();
    assert_eq!(pinch.len(), 2);
    let d = |t: f64| {
        let (a, b) = (pinch[0].position_at(t), pinch[1].position_at(t));
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
    };
    assert!((d(1.0) - 0.1).abs() < 1e-12 && (d(1.7) - 0.7).abs() < 1e-12);
    // The Deck declares Contact ID 0..=1 in 8 bits (and sends 15 for unused slots): a
    // third simultaneous finger gets ID 2, as the firmware would send it.
    let (g, s) = generate(file, THREE_FINGERS);
    let mut ids: Vec<_> = s.truth.contacts.iter().map(|c| c.contact_id).collect();
    ids.sort();
    assert_eq!(ids, vec![Some(0), Some(1), Some(2)]);
    check_against_truth(file, &g, &s, 1.0 / 120.0, 0.0);
}

#[test]
fn flatfrog_twenty_slots_with_ten_fingers() {
    let file = "hid-tools/flatfrog_25b5_0002.hid";
    let ten = r#"
[options]
rate_hz = 100
pressure = 0.7
contact_size = 0.05
[[touches]]
start_s = 0.1
duration_s = 0.5
paths = [[[0.05, 0.1], [0.05, 0.9]], [[0.15, 0.1], [0.15, 0.9]], [[0.25, 0.1], [0.25, 0.9]],
         [[0.35, 0.1], [0.35, 0.9]], [[0.45, 0.1], [0.45, 0.9]], [[0.55, 0.9], [0.55, 0.1]],
         [[0.65, 0.9], [0.65, 0.1]], [[0.75, 0.9], [0.75, 0.1]], [[0.85, 0.9], [0.85, 0.1]],
         [[0.95, 0.5]]]
"#;
    let (g, s) = generate(
        file,
        &format!("{DRAG_AND_PINCH}\n[[drag]]\nfrom = [0.9, 0.9]\nto = [0.1, 0.1]\nstart_s = 3\nduration_s = 0.3\n"),
    );
    assert_eq!(s.truth.slots, 20);
    assert_eq!(check_against_truth(file, &g, &s, 1.0 / 120.0, 0.5e-3), 0);
    let (g, s) = generate(file, ten);
    let hybrid = check_against_truth(file, &g, &s, 1.0 / 100.0, 0.0);
    assert_eq!(hybrid, 0);
    assert!(s.truth.frames.iter().any(|f| f.contacts.len() == 10));
    // Pressure and size are where the descriptor has them: 70 % and 5 % of their ranges.
    let m = g.layout();
    let r = m.report(s.truth.report_id).unwrap_or_else(|| panic!("report"));
    let (pl, ph) = r.slots[0].pressure.and_then(|e| m.element_range(e)).unwrap_or_else(|| panic!("pressure"));
    let (wl, wh) = r.slots[0].width.and_then(|e| m.element_range(e)).unwrap_or_else(|| panic!("width"));
    let t = m.decode(&s.recording.events[5].bytes).unwrap_or_else(|e| panic!("{e}"));
    let c = t.contacts[0];
    assert_eq!(c.pressure, Some((pl as f64 + 0.7 * (ph - pl) as f64).round() as i64));
    assert_eq!(c.width, Some((wl as f64 + 0.05 * (wh - wl) as f64).round() as i64));
    let (hl, hh) = r.slots[0].height.and_then(|e| m.element_range(e)).unwrap_or_else(|| panic!("height"));
    assert_eq!(c.height, Some((hl as f64 + 0.05 * (hh - hl) as f64).round() as i64));
    // Distinct contact IDs among the ten.
    let mut ids: Vec<_> = s.truth.contacts.iter().map(|c| c.contact_id).collect();
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), 10);
}

#[test]
fn few_slots_use_hybrid_mode() {
    // Two slots and a contact count: three fingers take two reports per frame.
    for (file, slots) in [("hid-tools/ActionStar_2101_1011.hid", 2), ("hid-tools/elan_04f3_300b.hid", 1)] {
        let (g, s) = generate(file, &format!("{DRAG_AND_PINCH}\n{THREE_FINGERS}"));
        assert_eq!(s.truth.slots, slots, "{file}");
        let hybrid = check_against_truth(file, &g, &s, 1.0 / 120.0, 0.5e-3);
        assert!(hybrid > 0, "{file}: no frame in hybrid mode");
        let three = s.truth.frames.iter().find(|f| f.contacts.len() == 3).unwrap_or_else(|| panic!("{file}: 3"));
        assert_eq!(three.reports, 3usize.div_ceil(slots));
        // Every report of the frame carries the same scan time; the first the count.
        let m = g.layout();
        let reports: Vec<_> = (0..three.reports)
            .map(|k| m.decode(&s.recording.events[three.first_event + k].bytes).unwrap_or_else(|e| panic!("{e}")))
            .collect();
        assert_eq!(reports[0].contact_count, Some(3));
        assert!(reports[1..].iter().all(|r| r.contact_count == Some(0) && r.scan_time == reports[0].scan_time));
    }
    // One slot and no contact count (an old serial-mode device): one report per contact.
    let file = "hid-tools/atmel_03eb_211c.hid";
    let (g, s) = generate(file, DRAG_AND_PINCH);
    check_against_truth(file, &g, &s, 1.0 / 120.0, 0.5e-3);
    assert!(s.truth.frames.iter().any(|f| f.reports == 2));
}

#[test]
fn several_report_ids_and_a_touchpad() {
    // smart_0b8c_0092 has touch reports 5 and 3 (4 slots each) and 6 (one slot).
    let file = "hid-tools/smart_0b8c_0092.hid";
    let desc = descriptor(file);
    let g = HidGenerator::new(&desc).unwrap_or_else(|e| panic!("{e}"));
    assert!(g.layout().reports.len() >= 2);
    let ids: Vec<u8> = g.layout().reports.iter().map(|r| r.report_id).collect();
    let mut generated = Vec::new();
    for &id in &ids {
        let Ok(g) = HidGenerator::new(&desc).and_then(|g| g.with_report_id(id)) else { continue };
        let r = g.layout().report(id).unwrap_or_else(|| panic!("report {id}"));
        if r.slots.first().is_none_or(|s| s.x.is_none() || s.y.is_none()) {
            continue;
        }
        let s = g.generate(&script(DRAG_AND_PINCH)).unwrap_or_else(|e| panic!("{file} report {id}: {e}"));
        assert!(s.recording.events.iter().all(|e| e.bytes[0] == id));
        check_against_truth(&format!("{file} report {id}"), &g, &s, 1.0 / 120.0, 0.5e-3);
        generated.push(id);
    }
    assert_eq!(generated, vec![5, 3, 6], "touch reports of {file}");
    assert_eq!(g.report_id(), 5, "the first report with the most slots");
    let e = HidGenerator::new(&desc).and_then(|g| g.with_report_id(77)).err().map(|e| e.to_string());
    assert!(e.unwrap_or_default().contains("report 77"));
    for file in
        ["hid-tools/synaptics_06cb_ce08.hid", "hid-tools/lg_043e_9aa1.hid", "hid-tools/egalax-capacitive_0eef_7224.hid"]
    {
        let (g, s) = generate(file, &format!("{DRAG_AND_PINCH}\n{THREE_FINGERS}"));
        check_against_truth(file, &g, &s, 1.0 / 120.0, 0.5e-3);
    }
}

#[test]
fn clock_drifts_wraps_and_transport_is_late_never_early() {
    let file = "recordings/steam-deck_fts3528_2808_1015.hid";
    let text = r#"
[options]
rate_hz = 200
drift_ppm = -80
device_clock_start_s = 6.0
latency_ms = 0.25
jitter_ms = 2.0
seed = 3
[[press]]
at = [0.5, 0.5]
start_s = 0.0
duration_s = 2.0
"#;
    let (g, s) = generate(file, text);
    let f = &s.truth.frames;
    // Device clock slow by 80 ppm: 200 frames of device time take 1/(1 − 80e-6) s.
    assert!((f[200].time_s - f[0].time_s - 1.0 / (1.0 - 80e-6)).abs() < 1e-9);
    assert!((f[200].device_time_s - f[0].device_time_s - 1.0).abs() < 1e-9);
    // The 16-bit scan time wraps once the device clock passes 6.5536 s.
    let wraps = f.windows(2).filter(|w| w[1].scan_time < w[0].scan_time).count();
    assert_eq!(wraps, 1);
    // Transport delay: never below the latency, mean latency + 2 ms (FIFO can only add).
    let delays: Vec<f64> = s.truth.events.iter().map(|e| e.delay_s).collect();
    assert!(delays.iter().all(|&d| d >= 0.25e-3 - 0.5e-6));
    let mean = delays.iter().sum::<f64>() / delays.len() as f64;
    assert!(mean > 0.25e-3 + 1.6e-3 && mean < 0.25e-3 + 3.0e-3, "mean delay {mean}");
    assert!(delays.iter().any(|&d| d < 0.25e-3 + 0.1e-3), "the lower envelope is reached");
    check_against_truth(file, &g, &s, 1.0 / 200.0, 0.25e-3);
}

#[test]
fn same_seed_same_bytes_other_seed_other_jitter() {
    let file = "hid-tools/flatfrog_25b5_0002.hid";
    let (_, a) = generate(file, DRAG_AND_PINCH);
    let (_, b) = generate(file, DRAG_AND_PINCH);
    assert_eq!(a.recording.to_text(), b.recording.to_text());
    assert_eq!(a.truth, b.truth);
    let (_, c) = generate(file, &DRAG_AND_PINCH.replace("seed = 11", "seed = 12"));
    assert_ne!(a.recording.to_text(), c.recording.to_text());
    // Only the arrival times differ: the reports are the same.
    let bytes = |s: &HidSession| s.recording.events.iter().map(|e| e.bytes.clone()).collect::<Vec<_>>();
    assert_eq!(bytes(&a), bytes(&c));
    // And the text reads back as the same recording.
    let back = Recording::parse(&a.recording.to_text(), "gen.hid").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(back.events.len(), a.recording.events.len());
    assert_eq!(back.descriptor, a.recording.descriptor);
}

#[test]
fn a_script_without_touches_is_an_error_for_the_hid_generator() {
    let g = HidGenerator::new(&descriptor("hid-tools/lg_043e_9aa1.hid")).unwrap_or_else(|e| panic!("{e}"));
    let e = g.generate(&script("[[rest]]\nstart_s = 0\nduration_s = 1\n")).err().map(|e| e.to_string());
    assert_eq!(e.as_deref(), Some("test.toml: the script has no touch actions"));
    let e = ImuGenerator::new(SerialProtocol::Witmotion).generate(&script(THREE_FINGERS)).err().map(|e| e.to_string());
    assert_eq!(e.as_deref(), Some("test.toml: the script has no IMU actions"));
    assert!(HidGenerator::new(&[0x05, 0x01, 0x09, 0x02, 0xa1, 0x01, 0xc0]).is_err());
}

const TILT: &str = r#"
[options]
imu_rate_hz = 100
[[rest]]
start_s = 0
duration_s = 0.5
[[tilt]]
axis = [1, 0, 0]
angle_deg = 40
start_s = 0.5
duration_s = 1.0
[[tilt]]
axis = [0, 1, 1]
angle_deg = -25
start_s = 1.6
duration_s = 0.8
[[rest]]
start_s = 2.4
duration_s = 0.5
"#;

fn stream(s: &Recording) -> Vec<u8> {
    s.events.iter().flat_map(|e| e.bytes.iter().copied()).collect()
}

fn qmul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

/// Angle between two attitudes, degrees.
fn angle_between(a: [f64; 4], b: [f64; 4]) -> f64 {
    let d = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]).abs().min(1.0);
    2.0 * d.acos().to_degrees()
}

#[test]
fn witmotion_capture_decodes_to_the_truth_and_its_gyro_integrates_to_the_attitude() {
    let s = ImuGenerator::new(SerialProtocol::Witmotion).generate(&script(TILT)).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.recording.serial.as_ref().map(|h| (h.protocol.as_str(), h.baud)), Some(("witmotion", 115_200)));
    let n = s.truth.samples.len();
    assert_eq!(n, 291); // 0 ..= 2.9 s at 100 Hz
    let mut d = WitmotionDecoder::new();
    let mut packets = d.push(&stream(&s.recording));
    packets.extend(d.finish());
    let st = d.stats();
    assert_eq!((st.packets, st.checksum_errors, st.bytes_skipped), (3 * n as u64, 0, 0));
    let mut q = [1.0, 0.0, 0.0, 0.0];
    for (k, (group, truth)) in packets.chunks(3).zip(&s.truth.samples).enumerate() {
        let (WitmotionPacket::Accel { g, .. }, WitmotionPacket::Gyro { deg_s, .. }, WitmotionPacket::Angle { deg, .. }) =
            (group[0], group[1], group[2])
        else {
            panic!("sample {k}: {group:?}")
        };
        for i in 0..3 {
            assert!((g[i] - truth.accel_g[i]).abs() <= 16.0 / 32768.0, "sample {k} accel {g:?} vs {:?}", truth.accel_g);
            assert!((deg_s[i] - truth.rate_deg_s[i]).abs() <= 2000.0 / 32768.0, "sample {k} gyro");
            assert!((deg[i] - truth.euler_deg[i]).abs() <= 180.0 / 32768.0, "sample {k} angle");
        }
        // Gravity is a unit vector in the sensor frame.
        assert!((truth.accel_g.iter().map(|v| v * v).sum::<f64>() - 1.0).abs() < 1e-12);
        // Integrate the decoded (quantised) sensor-frame gyro: q ← q ⊗ exp(ω dt / 2).
        if k > 0 {
            let w = deg_s.map(f64::to_radians);
            let dt = 0.01;
            let a = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt() * dt;
            if a > 0.0 {
                let (sn, c) = (0.5 * a).sin_cos();
                let dq = [c, sn * w[0] * dt / a, sn * w[1] * dt / a, sn * w[2] * dt / a];
                q = qmul(q, dq);
            }
        }
    }
    let last = s.truth.samples[n - 1].q;
    assert!(angle_between(last, [1.0, 0.0, 0.0, 0.0]) > 30.0);
    let err = angle_between(q, last);
    assert!(err < 0.5, "gyro integrates to within {err}° of the true attitude");
    // At rest after the first tilt (40° about x), gravity sits at (0, sin 40°, cos 40°).
    let mid = &s.truth.samples[155];
    let want = [0.0, 40f64.to_radians().sin(), 40f64.to_radians().cos()];
    assert!(mid.accel_g.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-12), "{:?}", mid.accel_g);
}

#[test]
fn selvedge_capture_has_device_microseconds_sequence_numbers_and_bias() {
    let text = TILT.replace("imu_rate_hz = 100", "imu_rate_hz = 200\ndrift_ppm = 30\ngyro_bias_deg_s = [0.5, -0.25, 0.125]\ngyro_noise_deg_s = 0.05\naccel_noise_g = 0.001\njitter_ms = 0.5\nseed = 5");
    let sc = script(&text);
    let s = ImuGenerator::new(SerialProtocol::Selvedge).generate(&sc).unwrap_or_else(|e| panic!("{e}"));
    let again = ImuGenerator::new(SerialProtocol::Selvedge).generate(&sc).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.recording.to_text(), again.recording.to_text());
    let mut d = SelvedgeDecoder::new();
    let got = d.push(&stream(&s.recording));
    d.finish();
    assert_eq!(got.len(), s.truth.samples.len());
    assert_eq!((d.stats().checksum_errors, d.stats().frame_errors, d.stats().lost), (0, 0, 0));
    let mut bias = [0.0; 3];
    let mut rest = 0;
    for (k, (g, t)) in got.iter().zip(&s.truth.samples).enumerate() {
        let SelvedgeSample::Imu { seq, device_us, accel_g, gyro_deg_s } = g else { panic!("{g:?}") };
        assert_eq!(*seq as usize, k);
        assert_eq!(*device_us as f64, (t.device_time_s * 1e6).round());
        for i in 0..3 {
            assert_eq!(accel_g[i], t.accel_measured_g[i] as f32);
            assert_eq!(gyro_deg_s[i], t.gyro_measured_deg_s[i] as f32);
        }
        if t.rate_deg_s == [0.0; 3] {
            for i in 0..3 {
                bias[i] += gyro_deg_s[i] as f64;
            }
            rest += 1;
        }
    }
    // At rest the gyro reads its bias (plus zero-mean noise).
    for (i, want) in [0.5, -0.25, 0.125].into_iter().enumerate() {
        let b = bias[i] / rest as f64;
        assert!((b - want).abs() < 0.01, "axis {i}: mean at rest {b}, bias {want}");
    }
    // Device clock fast by 30 ppm.
    let last = &s.truth.samples[s.truth.samples.len() - 1];
    assert!((last.device_time_s / last.time_s - 1.000_03).abs() < 1e-9);
}
