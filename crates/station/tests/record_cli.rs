//! `selvedge devices` and `selvedge record` through the binary: the device list is JSON,
//! and recording a pty (fed part of the real WitMotion log while the command runs) writes
//! a serial capture that reads back and decodes to exactly the packets written.
#![cfg(unix)]

use std::path::PathBuf;
use std::process::Command;

use selvedge_mock::pty::{capture_from_raw, Pace, VirtualSerialPort};
use selvedge_mock::recording::Recording;
use selvedge_perception::serial::{WitmotionDecoder, WitmotionPacket};
use selvedge_types::MonotonicClock;

fn run(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_selvedge")).args(args).output().expect("run selvedge");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn decode(bytes: &[u8]) -> (Vec<WitmotionPacket>, u64) {
    let mut d = WitmotionDecoder::new();
    let mut p = d.push(bytes);
    p.extend(d.finish());
    (p, d.stats().checksum_errors)
}

#[test]
fn devices_json_is_one_document_with_both_lists() {
    let (ok, out, err) = run(&["devices", "--json"]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(out.trim()).expect("devices --json is JSON");
    assert!(v["hid"].is_array() && v["serial"].is_array(), "{v}");
    for key in ["hid_error", "serial_error"] {
        assert!(v[key].is_null() || v[key].is_string(), "{key}: {v}");
    }
    let (ok, out, err) = run(&["devices"]);
    assert!(ok && out.contains("HID devices:") && out.contains("Serial ports:"), "{out}{err}");
}

#[test]
fn record_a_pty_into_a_serial_capture() {
    let log_path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/fixtures/imu/witmotion_wt901sd_example.bin");
    let log = std::fs::read(&log_path)
        .unwrap_or_else(|e| panic!("{}: {e}: the shared fixtures must sit beside the checkout", log_path.display()));
    // 2000 packets, paced as a 115200-baud port would send them, 4x faster (about 0.5 s).
    let part = log[..2000 * 11].to_vec();
    let mut port = VirtualSerialPort::new().expect("pty pair");
    let slave = port.slave_path().to_string();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("imu.serial");
    let writer = {
        let part = part.clone();
        std::thread::spawn(move || {
            std::thread::sleep(std::time::Duration::from_millis(100));
            let capture = capture_from_raw(&part, "witmotion", 115_200, 110);
            port.replay(&capture, Pace::Recorded { speed: 4.0 }, &MonotonicClock::new(), "witmotion log")
                .expect("replay into the pty");
            port
        })
    };
    let out_s = out.to_str().expect("utf-8 temp path");
    let (ok, stdout, err) =
        run(&["record", "--serial", &slave, "--protocol", "witmotion", "--seconds", "1.5", "--out", out_s, "--json"]);
    let port = writer.join().expect("writer thread");
    drop(port);
    assert!(ok, "{err}");
    let summary: serde_json::Value = serde_json::from_str(stdout.trim()).expect("summary JSON");
    assert_eq!(summary["kind"], "serial");
    assert_eq!(summary["path"], slave.as_str());
    assert_eq!(summary["bytes"].as_u64(), Some(part.len() as u64), "{summary}");
    assert_eq!((summary["disconnects"].as_u64(), summary["dropped_reads"].as_u64()), (Some(0), Some(0)));
    assert!(summary["seconds"].as_f64().is_some_and(|s| (1.4..3.0).contains(&s)), "{summary}");

    let rec = Recording::read(&out).expect("the capture reads back");
    let header = rec.serial.as_ref().expect("serial header");
    assert_eq!((header.protocol.as_str(), header.baud), ("witmotion", 115_200));
    assert_eq!(rec.events.len() as u64, summary["events"].as_u64().unwrap_or(0));
    assert_eq!(rec.events.first().map(|e| e.micros()), Some(0), "times are relative to the first event");
    assert!(rec.events.windows(2).all(|w| w[0].micros() <= w[1].micros()), "times never run backwards");
    // The paced replay spreads the reads over about half a second.
    let span = rec.events.last().map_or(0.0, |e| e.time_s());
    assert!(span > 0.2, "recorded span {span} s");
    let recorded: Vec<u8> = rec.events.iter().flat_map(|e| e.bytes.iter().copied()).collect();
    assert_eq!(recorded, part, "the capture holds exactly the bytes written");
    let (want, _) = decode(&part);
    let (got, errors) = decode(&recorded);
    assert_eq!((got.len(), errors), (2000, 0));
    assert!(got == want, "decoded packets differ");
    // The station's own decoder reads the capture too.
    let (ok, stdout, err) = run(&["imu", "decode", "--protocol", "witmotion", out_s, "--json"]);
    assert!(ok, "{err}");
    let last: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap_or("")).expect("summary");
    assert_eq!(last["packets"].as_u64(), Some(2000));
}

#[test]
fn record_errors_name_the_device_and_leave_no_file() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("none.serial");
    let out_s = out.to_str().expect("utf-8");
    let (ok, _, err) = run(&["record", "--serial", "/dev/ttySELVEDGE-none", "--seconds", "0.3", "--out", out_s]);
    assert!(!ok && err.contains("/dev/ttySELVEDGE-none") && err.contains("no device connected"), "{err}");
    assert!(!out.exists(), "no empty capture is left behind");
    // An existing file is not clobbered by a recording that found no device.
    std::fs::write(&out, "keep me").expect("write");
    let (ok, _, _) = run(&["record", "--serial", "/dev/ttySELVEDGE-none", "--seconds", "0.2", "--out", out_s]);
    assert!(!ok);
    assert_eq!(std::fs::read_to_string(&out).ok().as_deref(), Some("keep me"));
    let (ok, _, err) = run(&["record", "--hid", "/dev/hidraw-selvedge-none", "--seconds", "0.2", "--out", out_s]);
    assert!(!ok && err.contains("/dev/hidraw-selvedge-none"), "{err}");
    let (ok, _, err) = run(&["record", "--serial", "/dev/x", "--protocol", "nmea", "--seconds", "1", "--out", out_s]);
    assert!(!ok && err.contains("nmea"), "{err}");
    let (ok, _, err) = run(&["record", "--serial", "/dev/x", "--seconds", "0", "--out", out_s]);
    assert!(!ok && err.contains("--seconds"), "{err}");
    let (ok, _, err) = run(&["record", "--seconds", "1", "--out", out_s]);
    assert!(!ok && err.contains("--hid") && err.contains("--serial"), "{err}");
    let bad_out = dir.path().join("no/such/dir/x.hid");
    let (ok, _, err) =
        run(&["record", "--serial", "/dev/x", "--seconds", "1", "--out", bad_out.to_str().expect("utf-8")]);
    assert!(!ok && err.contains("no/such/dir"), "{err}");
}
