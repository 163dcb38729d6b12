//! `selvedge mock gesture | imu` through the binary with the example scripts in
//! configs/gestures/, read back with `selvedge hid decode` and `selvedge imu decode`.

use std::path::PathBuf;
use std::process::Command;

fn shared(rel: &str) -> PathBuf {
    let p = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/fixtures")).join(rel);
    assert!(p.is_file(), "{} is missing: the shared fixtures must sit beside the checkout", p.display());
    p
}

fn config(name: &str) -> String {
    let p = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/gestures")).join(name);
    assert!(p.is_file(), "{} is missing", p.display());
    p.display().to_string()
}

fn run(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_selvedge")).args(args).output().expect("run selvedge");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn json_lines(out: &str) -> Vec<serde_json::Value> {
    out.lines().map(|l| serde_json::from_str(l).expect("JSON line")).collect()
}

#[test]
fn gesture_script_to_steam_deck_reports_and_back() {
    let dir = tempfile::tempdir().expect("tempdir");
    let deck = shared("hid/recordings/steam-deck_fts3528_2808_1015.hid");
    let out = dir.path().join("session.hid");
    let truth = dir.path().join("truth.json");
    let script = config("tap-drag-pinch.toml");
    let (o, d, t) = (out.to_str().expect("utf-8"), deck.to_str().expect("utf-8"), truth.to_str().expect("utf-8"));
    let args =
        ["mock", "gesture", "--descriptor", d, "--script", &script, "--out", o, "--seed", "4", "--truth", t, "--json"];
    let (ok, stdout, err) = run(&args);
    assert!(ok, "{err}");
    let summary: serde_json::Value = serde_json::from_str(stdout.trim()).expect("summary JSON");
    assert_eq!(
        (summary["report_id"].as_u64(), summary["slots"].as_u64(), summary["seed"].as_u64()),
        (Some(1), Some(4), Some(4))
    );
    // tap, press, drag, two pinch and two rotate fingers.
    assert_eq!(summary["contacts"], 7);
    let events = summary["events"].as_u64().expect("events") as usize;
    // 3.68 s of touching at 120 Hz, plus one lift-off report per action.
    assert!((440..460).contains(&events), "{summary}");
    // The recording keeps the device's N: and I: lines and its descriptor.
    let text = std::fs::read_to_string(&out).expect("read output");
    assert!(text.contains("N: FTS3528:00 2808:1015") && text.contains("I: 18 2808 1015") && text.contains("R: 543 "));

    let (ok, stdout, err) = run(&["hid", "decode", o, "--json"]);
    assert!(ok, "{err}");
    let lines = json_lines(&stdout);
    assert_eq!(lines.len(), events);
    assert!(lines.iter().all(|l| l.get("error").is_none()), "undecodable reports");
    // The truth file agrees with the decoded reports, line by line.
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&truth).expect("truth")).expect("JSON");
    let (xl, xh) = (truth["x_range"][0].as_f64().expect("x"), truth["x_range"][1].as_f64().expect("x"));
    for (i, l) in lines.iter().enumerate() {
        let ev = &truth["events"][i];
        assert!((l["time_s"].as_f64().expect("time") - ev["arrival_s"].as_f64().expect("arrival")).abs() < 1e-9);
        let frame = &truth["frames"][ev["frame"].as_u64().expect("frame") as usize];
        assert_eq!(l["scan_time"], frame["scan_time"]);
        assert_eq!(l["contact_count"].as_u64(), Some(frame["contacts"].as_array().expect("contacts").len() as u64));
        let c0 = &truth["contacts"][frame["contacts"][0].as_u64().expect("index") as usize];
        let sample =
            c0["samples"].as_array().expect("samples").iter().find(|s| s["frame"] == ev["frame"]).expect("sample");
        let want = xl + sample["x"].as_f64().expect("x") * (xh - xl);
        assert!((l["contacts"][0]["x"].as_f64().expect("x") - want).abs() <= 1.0, "line {i}");
        assert_eq!(l["contacts"][0]["id"], c0["contact_id"]);
    }
    // Same seed, same bytes.
    let again = dir.path().join("again.hid");
    let (ok, _, err) = run(&[
        "mock",
        "gesture",
        "--descriptor",
        d,
        "--script",
        &script,
        "--out",
        again.to_str().expect("utf-8"),
        "--seed",
        "4",
    ]);
    assert!(ok, "{err}");
    assert_eq!(std::fs::read(&again).expect("again"), std::fs::read(&out).expect("out"));
}

#[test]
fn ten_fingers_on_flatfrog_and_errors_name_the_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    let ff = shared("hid/hid-tools/flatfrog_25b5_0002.hid");
    let out = dir.path().join("ten.hid");
    let o = out.to_str().expect("utf-8");
    let script = config("ten-fingers.toml");
    let (ok, stdout, err) = run(&[
        "mock",
        "gesture",
        "--descriptor",
        ff.to_str().expect("utf-8"),
        "--script",
        &script,
        "--out",
        o,
        "--json",
    ]);
    assert!(ok, "{err}");
    let summary: serde_json::Value = serde_json::from_str(stdout.trim()).expect("summary JSON");
    assert_eq!(summary["contacts"], 10);
    let (ok, stdout, err) = run(&["hid", "decode", o, "--json"]);
    assert!(ok, "{err}");
    let lines = json_lines(&stdout);
    assert!(lines.iter().any(|l| l["contact_count"] == 10));
    // A bad script: the error names the file and the key.
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[[tap]]\nat = [0.5, 0.5]\nstart_s = 0\nwhen = 3\n").expect("write");
    let (ok, _, err) = run(&[
        "mock",
        "gesture",
        "--descriptor",
        ff.to_str().expect("utf-8"),
        "--script",
        bad.to_str().expect("utf-8"),
        "--out",
        o,
    ]);
    assert!(!ok && err.contains("bad.toml") && err.contains("when"), "{err}");
}

#[test]
fn tilt_script_to_serial_captures_that_decode_cleanly() {
    let dir = tempfile::tempdir().expect("tempdir");
    let script = config("tilt.toml");
    for protocol in ["witmotion", "selvedge"] {
        let out = dir.path().join(format!("{protocol}.serial"));
        let o = out.to_str().expect("utf-8");
        let (ok, stdout, err) =
            run(&["mock", "imu", "--script", &script, "--protocol", protocol, "--out", o, "--json"]);
        assert!(ok, "{err}");
        let summary: serde_json::Value = serde_json::from_str(stdout.trim()).expect("summary JSON");
        let samples = summary["samples"].as_u64().expect("samples");
        assert_eq!(samples, 731, "7.3 s at 100 Hz, both ends");
        let text = std::fs::read_to_string(&out).expect("read");
        assert!(text.starts_with(&format!("# serial {protocol} 115200\n")), "{}", &text[..40]);
        let (ok, stdout, err) = run(&["imu", "decode", "--protocol", protocol, o, "--json"]);
        assert!(ok, "{err}");
        let lines = json_lines(&stdout);
        let last = lines.last().expect("summary");
        let per_sample = if protocol == "witmotion" { 3 } else { 1 };
        assert_eq!(last["packets"].as_u64(), Some(per_sample * samples), "{last}");
        assert_eq!((last["checksum_errors"].as_u64(), last["bytes_skipped"].as_u64()), (Some(0), Some(0)));
    }
    let (ok, _, err) = run(&["mock", "imu", "--script", &script, "--protocol", "bno08x", "--out", "/dev/null"]);
    assert!(!ok && err.contains("bno08x"), "{err}");
}
