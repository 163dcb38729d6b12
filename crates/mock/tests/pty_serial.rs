//! The real serial driver on a pty: bytes written into a `VirtualSerialPort`'s master
//! come out of `spawn_serial` as `DeviceEvent::Data`, go through the WitMotion decoder
//! and give exactly the packets of decoding the file directly; closing the port is a
//! `Disconnected`, and a port that appears (or reappears) at the configured path is
//! reopened after backoff.
#![cfg(unix)]

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use crossbeam_channel::Receiver;
use selvedge_mock::pty::VirtualSerialPort;
use selvedge_perception::device::{DeviceEvent, DeviceId, DeviceKind, SerialProtocol};
use selvedge_perception::drivers::{spawn_serial, Backoff, SerialConfig};
use selvedge_perception::serial::{WitmotionDecoder, WitmotionPacket};
use selvedge_types::{Clock, MonotonicClock, Timestamp};

fn witmotion_log() -> Vec<u8> {
    let p =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/fixtures/imu/witmotion_wt901sd_example.bin");
    match std::fs::read(&p) {
        Ok(b) => b,
        Err(e) => panic!("{}: {e}: the shared fixtures must sit beside the checkout", p.display()),
    }
}

fn decode_all<'a>(chunks: impl IntoIterator<Item = &'a [u8]>) -> (Vec<WitmotionPacket>, WitmotionDecoder) {
    let mut d = WitmotionDecoder::new();
    let mut out = Vec::new();
    for c in chunks {
        out.extend(d.push(c));
    }
    out.extend(d.finish());
    (out, d)
}

fn next_event(rx: &Receiver<DeviceEvent>, within: Duration, waiting_for: &str) -> DeviceEvent {
    match rx.recv_timeout(within) {
        Ok(ev) => ev,
        Err(e) => panic!("no event within {within:?} while waiting for {waiting_for}: {e}"),
    }
}

/// Collects Data until `n` bytes have arrived; returns the chunks and their arrival times.
fn collect_bytes(rx: &Receiver<DeviceEvent>, n: usize) -> (Vec<Vec<u8>>, Vec<Timestamp>) {
    let (mut chunks, mut times) = (Vec::new(), Vec::new());
    let mut got = 0;
    while got < n {
        match next_event(rx, Duration::from_secs(3), &format!("data ({got} of {n} bytes so far)")) {
            DeviceEvent::Data { bytes, arrived, device } => {
                assert_eq!(device, DeviceId(2));
                got += bytes.len();
                chunks.push(bytes);
                times.push(arrived);
            }
            other => panic!("expected data after {got} of {n} bytes, got {other:?}"),
        }
    }
    assert_eq!(got, n, "no more bytes than were written");
    (chunks, times)
}

fn config(path: &str) -> SerialConfig {
    let mut c = SerialConfig::new(DeviceId(2), path, SerialProtocol::Witmotion, 115_200);
    c.backoff = Backoff::new(Duration::from_millis(20), Duration::from_millis(100));
    c
}

#[test]
fn the_witmotion_log_through_a_pty_decodes_like_the_file() {
    let log = witmotion_log();
    let (want, direct) = decode_all([log.as_slice()]);
    assert_eq!((want.len(), direct.stats().checksum_errors), (8068, 0), "the fixture itself");

    let port = VirtualSerialPort::new().expect("pty pair");
    let path = port.slave_path().to_string();
    let clock: Arc<dyn Clock> = Arc::new(MonotonicClock::new());
    let (tx, rx) = crossbeam_channel::bounded(256);
    let driver = spawn_serial(config(&path), Arc::clone(&clock), tx).expect("spawn");
    match next_event(&rx, Duration::from_secs(3), "Connected") {
        DeviceEvent::Connected { device, description, .. } => {
            assert_eq!(device, DeviceId(2));
            assert_eq!(description.path, path);
            assert_eq!(description.kind, DeviceKind::Serial { protocol: SerialProtocol::Witmotion, baud: 115_200 });
        }
        other => panic!("expected Connected, got {other:?}"),
    }

    // Write from another thread while this one drains the channel, as the station would.
    let writer = {
        let log = log.clone();
        let mut port = port;
        std::thread::spawn(move || {
            port.write_bytes(&log).expect("write the log into the pty");
            port
        })
    };
    let (chunks, times) = collect_bytes(&rx, log.len());
    let port = writer.join().expect("writer thread");
    assert!(times.windows(2).all(|w| w[0] <= w[1]), "arrival times never run backwards");
    assert_eq!(chunks.concat(), log, "every byte, in order");

    // Decoding the driver's chunks, as they came, gives the same packets.
    let (got, d) = decode_all(chunks.iter().map(Vec::as_slice));
    assert_eq!(d.stats().checksum_errors, 0);
    assert_eq!(d.stats().bytes_skipped, 0);
    assert_eq!(got.len(), 8068);
    assert!(got == want, "packets differ from decoding the file directly");

    // Unplug: the port hangs up, the driver says so and keeps trying.
    port.close();
    match next_event(&rx, Duration::from_secs(3), "Disconnected after close") {
        DeviceEvent::Disconnected { device, reason, .. } => {
            assert_eq!(device, DeviceId(2));
            assert!(reason.contains(&path), "the reason names the port: {reason}");
        }
        other => panic!("expected Disconnected, got {other:?}"),
    }
    let st = driver.stop();
    assert_eq!((st.connects, st.disconnects, st.dropped_reads), (1, 1, 0), "{st:?}");
    assert_eq!(st.bytes, log.len() as u64);
}

#[test]
fn a_port_that_appears_later_and_reappears_is_reopened_after_backoff() {
    let log = witmotion_log();
    let dir = tempfile::tempdir().expect("temp dir");
    let link = dir.path().join("ttyIMU");
    let link_str = link.to_str().expect("utf-8 temp path").to_string();
    let clock: Arc<dyn Clock> = Arc::new(MonotonicClock::new());
    let (tx, rx) = crossbeam_channel::bounded(256);
    let driver = spawn_serial(config(&link_str), Arc::clone(&clock), tx).expect("spawn");

    // Nothing there yet: announced once, retried.
    let first_absent = match next_event(&rx, Duration::from_secs(2), "Disconnected for a missing port") {
        DeviceEvent::Disconnected { reason, at, .. } => {
            assert!(reason.contains(&link_str), "{reason}");
            at
        }
        other => panic!("expected Disconnected, got {other:?}"),
    };
    std::thread::sleep(Duration::from_millis(150));
    assert!(driver.stats().open_failures >= 2, "retrying: {:?}", driver.stats());

    let mut seen = 0usize;
    for round in 0..2 {
        let mut port = VirtualSerialPort::new().expect("pty pair");
        let _ = std::fs::remove_file(&link);
        point(&link, Path::new(port.slave_path()));
        let appeared = clock.now();
        match next_event(&rx, Duration::from_secs(2), &format!("Connected in round {round}")) {
            DeviceEvent::Connected { description, at, .. } => {
                assert_eq!(description.path, link_str);
                assert!(at > first_absent);
                // Backoff is capped at 100 ms here: it is noticed within a cap or so.
                assert!(
                    at.seconds_since(appeared) < 1.0,
                    "reopened {} s after it appeared",
                    at.seconds_since(appeared)
                );
            }
            other => panic!("expected Connected in round {round}, got {other:?}"),
        }
        let part = &log[seen..seen + 1100];
        port.write_bytes(part).expect("write");
        let (chunks, _) = collect_bytes(&rx, part.len());
        assert_eq!(chunks.concat(), part);
        let (packets, d) = decode_all(chunks.iter().map(Vec::as_slice));
        assert_eq!((packets.len(), d.stats().checksum_errors), (100, 0));
        seen += part.len();
        port.close();
        match next_event(&rx, Duration::from_secs(2), &format!("Disconnected in round {round}")) {
            DeviceEvent::Disconnected { reason, .. } => assert!(reason.contains(&link_str), "{reason}"),
            other => panic!("expected Disconnected in round {round}, got {other:?}"),
        }
    }
    let st = driver.stop();
    assert_eq!((st.connects, st.disconnects), (2, 2), "{st:?}");
    assert!(!st.connected);
}

fn point(link: &Path, target: &Path) {
    if let Err(e) = std::os::unix::fs::symlink(target, link) {
        panic!("symlink {} -> {}: {e}", link.display(), target.display());
    }
}
