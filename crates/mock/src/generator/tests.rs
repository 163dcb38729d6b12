use super::imu::{attitude, euler_deg};
use super::timing::Timing;
use super::*;

#[test]
fn unknown_keys_and_bad_values_name_the_key_and_file() {
    let e = GestureScript::from_toml(
        "[[drag]]\nfrom = [0,0]\nto = [1,1]\nstart_s = 0\nduration_s = 1\nspeed = 3\n",
        "s.toml",
    )
    .err()
    .map(|e| e.to_string())
    .unwrap_or_default();
    assert!(e.starts_with("s.toml: ") && e.contains("speed"), "{e}");
    let e =
        GestureScript::from_toml("[options]\nrate = 3\n", "o.toml").err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.starts_with("o.toml: ") && e.contains("rate"), "{e}");
    let e = GestureScript::from_toml("[[tap]]\nat = [1.2, 0.5]\nstart_s = 0\n", "t.toml")
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert_eq!(e, "t.toml: tap[0].at: x = 1.2 is outside [0, 1] (normalised screen coordinates)");
    let e =
        GestureScript::from_toml("[options]\nrate_hz = 0\n", "r.toml").err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.starts_with("r.toml: options.rate_hz: "), "{e}");
    let e = GestureScript::from_toml(
        "[[pinch]]\ncentre=[0.5,0.5]\nradius_from=0.1\nradius_to=0.6\nstart_s=0\nduration_s=1\n",
        "p.toml",
    )
    .err()
    .map(|e| e.to_string())
    .unwrap_or_default();
    assert!(e.starts_with("p.toml: pinch[0]: finger 0 leaves the screen"), "{e}");
    let e = GestureScript::from_toml(
        "[[tilt]]\naxis=[1,0,0]\nangle_deg=10\nstart_s=0\nduration_s=1\n[[tilt]]\naxis=[0,1,0]\nangle_deg=10\nstart_s=0.5\nduration_s=1\n",
        "i.toml",
    )
    .err()
    .map(|e| e.to_string())
    .unwrap_or_default();
    assert!(e.starts_with("i.toml: tilt[1].start_s: ") && e.contains("overlap"), "{e}");
    let e = GestureScript::from_toml("[[drag]]\nfrom=[0,0]\nto=[1,1]\nstart_s=0\nduration_s=-1\n", "d.toml")
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(e.starts_with("d.toml: drag[0].duration_s: "), "{e}");
}

#[test]
fn motions_follow_their_definitions() {
    let p = Motion::Path { points: vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]] };
    assert_eq!(p.at(0.25), [0.5, 0.0]);
    assert_eq!(p.at(0.75), [1.0, 0.5]);
    assert_eq!(p.at(2.0), [1.0, 1.0]);
    let r = Motion::Polar {
        centre: [0.5, 0.5],
        radius_from: 0.1,
        radius_to: 0.3,
        angle_from_deg: 90.0,
        angle_to_deg: 90.0,
    };
    let q = r.at(0.5);
    assert!((q[0] - 0.5).abs() < 1e-12 && (q[1] - 0.7).abs() < 1e-12, "{q:?}");
}

#[test]
fn frame_times_follow_the_drifting_device_clock() {
    let o = ScriptOptions { rate_hz: 100.0, drift_ppm: 100.0, ..ScriptOptions::default() };
    let t = Timing::new(&o, o.rate_hz);
    // Device clock fast by 100 ppm: its 100th tick (1 s on the device) comes early.
    assert!((t.true_time(100) - 1.0 / 1.0001).abs() < 1e-12);
    assert_eq!(t.first_at_or_after(t.true_time(37)), 37);
    assert_eq!(t.first_at_or_after(t.true_time(37) + 1e-9), 38);
    assert_eq!(t.first_at_or_after(0.0), 0);
}

#[test]
fn a_quarter_turn_about_x_moves_gravity_onto_y() {
    let tilt = Tilt { axis: [2.0, 0.0, 0.0], angle_deg: 90.0, start_s: 0.0, duration_s: 1.0 };
    let (q, w) = attitude(&[&tilt], 1.0);
    let a = q.conjugate() * glam::DVec3::Z;
    assert!((a.x).abs() < 1e-12 && (a.y - 1.0).abs() < 1e-12 && a.z.abs() < 1e-12, "{a:?}");
    assert_eq!(w, glam::DVec3::ZERO);
    // Mid-tilt the rate peaks at A·π/(2T).
    let (_, w) = attitude(&[&tilt], 0.5);
    assert!((w.x - std::f64::consts::FRAC_PI_2 * std::f64::consts::FRAC_PI_2).abs() < 1e-12, "{w:?}");
    assert!((euler_deg(q)[0] - 90.0).abs() < 1e-9);
}
