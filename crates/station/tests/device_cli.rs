//! `selvedge hid describe | decode` and `selvedge imu decode` through the binary on the shared fixtures.

use std::path::PathBuf;
use std::process::Command;

fn fixture(name: &str) -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/fixtures/hid").join(name);
    assert!(p.is_file(), "{} is missing: the shared fixtures must sit beside the checkout", p.display());
    p
}

fn run(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_selvedge")).args(args).output().expect("run selvedge");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn describe_and_decode_the_steam_deck() {
    let f = fixture("recordings/steam-deck_fts3528_2808_1015.hid");
    let f = f.to_str().expect("utf-8");
    let (ok, out, err) = run(&["hid", "describe", f, "--json"]);
    assert!(ok, "{err}");
    let d: serde_json::Value = serde_json::from_str(out.trim()).expect("JSON");
    assert_eq!(d["multitouch"][0]["contact_slots"], 4);
    assert_eq!(d["multitouch"][0]["bytes"], 60);
    let (ok, out, err) = run(&["hid", "decode", f, "--json"]);
    assert!(ok, "{err}");
    let lines: Vec<serde_json::Value> = out.lines().map(|l| serde_json::from_str(l).expect("JSON line")).collect();
    assert_eq!(lines.len(), 2);
    assert_eq!(lines[1]["scan_time"], 53800);
    assert_eq!(lines[1]["contacts"][0]["x"], 442);
    assert_eq!(lines[1]["contacts"][0]["y"], 381);
    assert!(lines[0]["contacts"][0]["pressure"].is_null());
    // An events-only file needs a descriptor: a clear error naming the file.
    let events = fixture("recordings/gpd-win-mini_touchpad_093a_0255.events.hid");
    let (ok, _, err) = run(&["hid", "decode", events.to_str().expect("utf-8")]);
    assert!(!ok && err.contains("gpd-win-mini") && err.contains("--descriptor"), "{err}");
}

#[test]
fn imu_decode_of_the_witmotion_log() {
    let p =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/fixtures/imu/witmotion_wt901sd_example.bin");
    assert!(p.is_file(), "{} is missing: the shared fixtures must sit beside the checkout", p.display());
    let (ok, out, err) = run(&["imu", "decode", "--protocol", "witmotion", p.to_str().expect("utf-8"), "--json"]);
    assert!(ok, "{err}");
    let last: serde_json::Value = serde_json::from_str(out.lines().last().expect("summary")).expect("JSON");
    assert_eq!(
        (last["packets"].as_u64(), last["checksum_errors"].as_u64(), last["bytes_skipped"].as_u64()),
        (Some(8068), Some(0), Some(0))
    );
    assert_eq!(out.lines().count(), 8069);
    let first: serde_json::Value = serde_json::from_str(out.lines().next().expect("packet")).expect("JSON");
    assert_eq!(first["type"], "accel");
    let (ok, _, err) = run(&["imu", "decode", "--protocol", "bno08x", p.to_str().expect("utf-8")]);
    assert!(!ok && err.contains("bno08x"), "{err}");
}

/// `imu ahrs` over `csv` with `extra` flags; the output rows (time_s, qw, qx, qy, qz).
fn ahrs_rows(csv: &std::path::Path, out: &std::path::Path, extra: &[&str]) -> Vec<[f64; 5]> {
    let mut args = vec!["imu", "ahrs", "--csv", csv.to_str().expect("utf-8"), "--out", out.to_str().expect("utf-8")];
    args.extend_from_slice(extra);
    let (ok, _, err) = run(&args);
    assert!(ok, "{err}");
    let text = std::fs::read_to_string(out).expect("output");
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("time_s,qw,qx,qy,qz"));
    lines
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().expect("number")).collect();
            std::array::from_fn(|k| v[k])
        })
        .collect()
}

/// The x-io log through the CLI gives exactly the library's attitude, row by row, for
/// both filters, with dt fixed by --rate and with dt from the time column.
#[test]
fn imu_ahrs_gives_the_library_attitude_on_the_real_log() {
    use selvedge_perception::filters::ahrs::{Madgwick, Mahony};
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/fixtures/imu/fusion_sensor_data.csv");
    assert!(p.is_file(), "{} is missing: the shared fixtures must sit beside the checkout", p.display());
    let text = std::fs::read_to_string(&p).expect("fixture");
    let data: Vec<Vec<f64>> =
        text.lines().skip(1).map(|l| l.split(',').map(|x| x.trim().parse().expect("number")).collect()).collect();
    let dir = tempfile::tempdir().expect("tempdir");
    for (alg, rate) in [("madgwick", Some(100.0)), ("mahony", Some(100.0)), ("madgwick", None)] {
        let out = dir.path().join(format!("{alg}.csv"));
        let rate_text = rate.map(|r: f64| r.to_string());
        let mut extra = vec!["--algorithm", alg];
        if let Some(r) = &rate_text {
            extra.extend(["--rate", r.as_str()]);
        }
        let rows = ahrs_rows(&p, &out, &extra);
        assert_eq!(rows.len(), data.len());
        let (mut mg, mut mh) = (Madgwick::new(0.1), Mahony::new(1.0, 0.0));
        for (i, (r, v)) in rows.iter().zip(&data).enumerate() {
            let dt = rate.map_or_else(|| if i == 0 { data[1][0] - v[0] } else { v[0] - data[i - 1][0] }, |r| 1.0 / r);
            let g = [v[1].to_radians(), v[2].to_radians(), v[3].to_radians()];
            let (a, m) = ([v[4], v[5], v[6]], Some([v[7], v[8], v[9]]));
            let q = if alg == "madgwick" {
                mg.update(g, a, m, dt);
                mg.quaternion()
            } else {
                mh.update(g, a, m, dt);
                mh.quaternion()
            };
            assert_eq!(r[0], v[0], "row {i}: time");
            assert_eq!(&r[1..], &q[..], "{alg} row {i}");
        }
    }
}

/// Known orientations from synthetic samples: a sensor at rest tilted 30° about x (gravity
/// seen as (0, sin 30°, cos 30°) g) converges to that tilt; a turn at 90 °/s about the
/// vertical for 1 s (gyro in degrees per second) turns the heading by 90°, and with
/// --rate halving the step (timestamps 20 ms apart read at 100 Hz) by 45°.
#[test]
fn imu_ahrs_recovers_a_known_tilt_and_turn() {
    use glam::{DQuat, DVec3};
    let dir = tempfile::tempdir().expect("tempdir");
    let write = |name: &str, rows: &[[f64; 7]]| {
        let mut text = String::from("time_s,gx,gy,gz,ax,ay,az\n");
        for r in rows {
            let cells: Vec<String> = r.iter().map(|x| x.to_string()).collect();
            text.push_str(&cells.join(","));
            text.push('\n');
        }
        let p = dir.path().join(name);
        std::fs::write(&p, text).expect("write");
        p
    };
    let quat = |r: &[f64; 5]| DQuat::from_xyzw(r[2], r[3], r[4], r[1]);
    let tilt = 30f64.to_radians();
    let tilted: Vec<[f64; 7]> =
        (0..3000).map(|i| [i as f64 * 0.01, 0.0, 0.0, 0.0, 0.0, tilt.sin(), tilt.cos()]).collect();
    let csv = write("tilt.csv", &tilted);
    for (alg, gain) in [("madgwick", "0.5"), ("mahony", "2")] {
        let rows = ahrs_rows(&csv, &dir.path().join("t.csv"), &["--algorithm", alg, "--gain", gain]);
        let q = quat(&rows[rows.len() - 1]);
        // q rotates sensor vectors into the z-up world: the measured gravity maps to +z.
        let up = q * DVec3::new(0.0, tilt.sin(), tilt.cos());
        assert!(up.angle_between(DVec3::Z).to_degrees() < 0.1, "{alg}: up {up}");
        let sensor_z = q * DVec3::Z;
        let seen = sensor_z.angle_between(DVec3::Z).to_degrees();
        assert!((seen - 30.0).abs() < 0.1, "{alg}: tilt {seen}°");
    }
    let turning: Vec<[f64; 7]> = (0..=50).map(|i| [i as f64 * 0.02, 0.0, 0.0, 90.0, 0.0, 0.0, 1.0]).collect();
    let csv = write("turn.csv", &turning);
    for (extra, want) in [(&[][..], 90.0), (&["--rate", "100"][..], 45.0)] {
        let mut args = vec!["--algorithm", "madgwick"];
        args.extend_from_slice(extra);
        let rows = ahrs_rows(&csv, &dir.path().join("u.csv"), &args);
        // 50 steps after the first row (its dt is the next row's spacing, too).
        let turned = quat(&rows[rows.len() - 1]) * quat(&rows[0]).inverse();
        let (axis, angle) = turned.to_axis_angle();
        assert!(axis.z > 0.999, "turned about {axis}");
        assert!((angle.to_degrees() - want).abs() < 0.5, "{extra:?}: turned {}° not {want}°", angle.to_degrees());
    }
    let (ok, _, err) = run(&["imu", "ahrs", "--csv", "x.csv", "--algorithm", "kalman", "--out", "o.csv"]);
    assert!(!ok && err.contains("kalman"), "{err}");
}

#[test]
fn imu_ahrs_names_the_bad_cell() {
    let dir = tempfile::tempdir().expect("tempdir");
    let bad = dir.path().join("bad.csv");
    std::fs::write(&bad, "t,gx,gy,gz,ax,ay,az\n0,0,0,0,0,0,1\n0.01,0,zero,0,0,0,1\n").expect("write");
    let (ok, _, err) = run(&[
        "imu",
        "ahrs",
        "--csv",
        bad.to_str().expect("utf-8"),
        "--algorithm",
        "mahony",
        "--out",
        dir.path().join("o.csv").to_str().expect("utf-8"),
    ]);
    assert!(!ok && err.contains("bad.csv:3") && err.contains("column 3"), "{err}");
}

#[test]
fn imu_decode_of_a_selvedge_capture() {
    use selvedge_perception::serial::selvedge::encode_frame;
    let dir = tempfile::tempdir().expect("tempdir");
    let mut bytes = vec![0xff, 0x13];
    for s in 0..10u16 {
        let data: Vec<u8> = [0.0f32, 0.0, 1.0, 1.5, 0.0, -2.0].iter().flat_map(|v| v.to_le_bytes()).collect();
        bytes.extend(encode_frame(0x01, s, 1000 * u32::from(s), &data));
    }
    let f = dir.path().join("cap.bin");
    std::fs::write(&f, &bytes).expect("write");
    let (ok, out, err) = run(&["imu", "decode", "--protocol", "selvedge", f.to_str().expect("utf-8"), "--json"]);
    assert!(ok, "{err}");
    let lines: Vec<serde_json::Value> = out.lines().map(|l| serde_json::from_str(l).expect("JSON")).collect();
    assert_eq!(lines.len(), 11);
    assert_eq!(lines[3]["seq"], 3);
    assert_eq!(lines[3]["gyro_deg_s"][0], 1.5);
    assert_eq!(lines[10]["packets"], 10);
    assert_eq!(lines[10]["frame_errors"], 1);
}
