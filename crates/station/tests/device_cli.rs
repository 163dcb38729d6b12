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

#[test]
fn imu_ahrs_writes_one_unit_quaternion_per_row() {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/fixtures/imu/fusion_sensor_data.csv");
    assert!(p.is_file(), "{} is missing: the shared fixtures must sit beside the checkout", p.display());
    let dir = tempfile::tempdir().expect("tempdir");
    for alg in ["madgwick", "mahony"] {
        let out = dir.path().join(format!("{alg}.csv"));
        let (ok, _, err) = run(&[
            "imu",
            "ahrs",
            "--csv",
            p.to_str().expect("utf-8"),
            "--algorithm",
            alg,
            "--rate",
            "100",
            "--out",
            out.to_str().expect("utf-8"),
        ]);
        assert!(ok, "{err}");
        let text = std::fs::read_to_string(&out).expect("output");
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some("time_s,qw,qx,qy,qz"));
        let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|x| x.parse().expect("number")).collect()).collect();
        assert_eq!(rows.len(), 13514);
        for r in &rows {
            let n: f64 = r[1..].iter().map(|x| x * x).sum();
            assert!((n - 1.0).abs() < 1e-9);
        }
    }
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
