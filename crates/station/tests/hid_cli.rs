//! `selvedge hid describe | decode` through the binary on the shared Steam Deck recording.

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
