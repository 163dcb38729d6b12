//! `selvedge replay`: a generated gesture session (touch and IMU) through the binary's
//! perception pipeline, frames as JSON lines, identical on every run.

use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_selvedge")
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn run(args: &[&str]) -> std::process::Output {
    let out = Command::new(bin()).args(args).output().expect("run selvedge");
    assert!(out.status.success(), "selvedge {args:?} failed:\n{}", String::from_utf8_lossy(&out.stderr));
    out
}

fn fixture(rel: &str) -> String {
    let p = root().join("../shared/fixtures").join(rel);
    assert!(p.exists(), "{}: the shared fixtures must sit beside the checkout (../shared/fixtures)", p.display());
    p.to_str().unwrap().to_string()
}

#[test]
fn a_generated_session_replays_to_the_same_frames_every_time() {
    let dir = tempfile::tempdir().unwrap();
    let hid = dir.path().join("touch.hid");
    let imu = dir.path().join("imu.serial");
    let script = root().join("configs/gestures/tap-drag-pinch.toml");
    let tilt = root().join("configs/gestures/tilt.toml");
    run(&[
        "mock",
        "gesture",
        "--descriptor",
        &fixture("hid/hid-tools/3m_0596_0506.hid"),
        "--script",
        script.to_str().unwrap(),
        "--out",
        hid.to_str().unwrap(),
    ]);
    run(&["mock", "imu", "--script", tilt.to_str().unwrap(), "--protocol", "selvedge", "--out", imu.to_str().unwrap()]);
    let args = ["replay", hid.to_str().unwrap(), imu.to_str().unwrap(), "--json"];
    let a = run(&args);
    let b = run(&args);
    assert!(a.stdout == b.stdout, "replays differ");
    let text = String::from_utf8(a.stdout).unwrap();
    let frames: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert!(frames.len() > 1000);
    // One frame per tick, in order.
    for (k, f) in frames.iter().enumerate() {
        assert_eq!(f["tick"].as_u64(), Some(k as u64));
    }
    let kinds: std::collections::BTreeSet<String> = frames
        .iter()
        .flat_map(|f| f["gestures"].as_array().unwrap().iter().map(|g| g["kind"].as_str().unwrap().to_string()))
        .collect();
    for k in ["tap", "drag", "pinch"] {
        assert!(kinds.contains(k), "no {k} in {kinds:?}");
    }
    assert!(frames.iter().any(|f| f["attitude"].is_object()), "the IMU's attitude is in the frames");
    // The summary on stderr counts what was decoded.
    let summary: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&b.stderr).lines().last().unwrap()).unwrap();
    assert_eq!(summary["hid"][0][1]["decode_errors"], 0);
    assert!(summary["hid"][0][1]["reports"].as_u64().unwrap() > 10);
}

#[test]
fn an_events_only_recording_needs_a_descriptor_and_says_so() {
    let rec = fixture("hid/recordings/lenovo-legion5_synaptics-touchpad_06cb_7f28.events.hid");
    let out = Command::new(bin()).args(["replay", &rec]).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--descriptor") && err.contains("lenovo"), "{err}");
    let out = run(&["replay", &rec, "--descriptor", &fixture("hid/hid-tools/synaptics_06cb_ce08.hid"), "--changes"]);
    let text = String::from_utf8(out.stdout).unwrap();
    let moving = text
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|f| f["contacts"].as_array().is_some_and(|c| !c.is_empty()))
        .count();
    // Five reports 125 ms apart: one finger down for ~0.5 s plus the 0.5 s lost timeout.
    assert!(moving > 400, "{moving} frames with a contact");
}

#[test]
fn realtime_replay_paces_on_the_host_clock_and_sees_the_same_gestures() {
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("short.toml");
    std::fs::write(
        &script,
        "[options]\nseed = 2\njitter_ms = 0.5\n[[tap]]\nat = [0.4, 0.4]\nstart_s = 0.1\n\
         [[drag]]\nfrom = [0.2, 0.5]\nto = [0.7, 0.5]\nstart_s = 0.4\nduration_s = 0.4\n",
    )
    .unwrap();
    let hid = dir.path().join("short.hid");
    run(&[
        "mock",
        "gesture",
        "--descriptor",
        &fixture("hid/recordings/steam-deck_fts3528_2808_1015.hid"),
        "--script",
        script.to_str().unwrap(),
        "--out",
        hid.to_str().unwrap(),
    ]);
    let kinds = |out: &std::process::Output| -> Vec<String> {
        let mut k: Vec<String> = String::from_utf8_lossy(&out.stdout)
            .lines()
            .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
            .flat_map(|f| {
                f["gestures"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|g| g["kind"].as_str().unwrap().to_string())
                    .collect::<Vec<_>>()
            })
            .collect();
        k.dedup();
        k
    };
    let virt = run(&["replay", hid.to_str().unwrap(), "--json"]);
    use selvedge_types::Clock;
    let clock = selvedge_types::MonotonicClock::new();
    let real = run(&["replay", hid.to_str().unwrap(), "--realtime", "--json"]);
    let took = clock.now().as_secs_f64();
    assert!(took > 0.7, "a 0.8 s session replayed in real time took {took} s");
    assert_eq!(kinds(&virt), ["tap", "drag", "drag_end"]);
    assert_eq!(kinds(&real), kinds(&virt));
    let ticks: Vec<u64> = String::from_utf8_lossy(&real.stdout)
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["tick"].as_u64().unwrap())
        .collect();
    assert!(ticks.windows(2).all(|w| w[1] == w[0] + 1), "one frame per tick, none skipped");
}
