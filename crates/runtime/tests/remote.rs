//! The station split over a network, on loopback: a render server on a tiny station and
//! a thin client replaying the bundled recording (FlatFrog reports through the real
//! decoders, at the server) at its own pace; a client that speaks something else; a
//! server that is not there.

mod common;

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use common::tiny_station;
use selvedge_mock::replay::{read_sources, Replay};
use selvedge_runtime::remote::client::{connect, ClientInput, ClientOutput};
use selvedge_runtime::remote::server::{serve, ServedSession};

fn fixture(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/station").join(name)
}

/// A server for `sessions` sessions on a thread; its address and its sessions' reports.
fn server(sessions: u64) -> (String, std::thread::JoinHandle<Vec<ServedSession>>) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap_or_else(|e| panic!("{e}"));
    let addr = listener.local_addr().unwrap_or_else(|e| panic!("{e}")).to_string();
    let handle = std::thread::spawn(move || {
        let dir = tempfile::tempdir().expect("tempdir");
        let stop = Arc::new(AtomicBool::new(false));
        let mut out = Vec::new();
        serve(&listener, || Ok(tiny_station(dir.path())), &stop, Some(sessions), |s| out.push(s.clone()))
            .unwrap_or_else(|e| panic!("{e}"));
        out
    });
    (addr, handle)
}

#[test]
fn a_thin_client_drives_the_server_and_measures_input_to_frame() {
    let (addr, handle) = server(1);
    let sources = read_sources(&[fixture("press-drag-pinch.hid")], None).unwrap_or_else(|e| panic!("{e}"));
    let input = ClientInput::Replay { replay: Replay::new(&sources, Some(0.0)), tail_s: 0.3 };
    let frames = tempfile::tempdir().expect("tempdir");
    let output = ClientOutput { frames_dir: Some(frames.path().to_path_buf()), ..ClientOutput::default() };
    let stop = Arc::new(AtomicBool::new(false));
    let r = connect(&addr, input, &output, &stop).unwrap_or_else(|e| panic!("{e}"));
    let sessions = handle.join().unwrap_or_else(|_| panic!("the server panicked"));
    let s = &sessions[0];

    // Every input reached the station; every frame sent arrived and was written.
    assert_eq!(s.link.inputs, r.inputs_sent, "{:?}", s.link);
    assert!(r.inputs_sent > 100, "{} inputs", r.inputs_sent);
    assert_eq!(s.link.frames_sent, r.frames_received, "{:?}", s.link);
    assert!(r.frames_received >= 20, "{} frames", r.frames_received);
    assert_eq!(std::fs::read_dir(frames.path()).map(Iterator::count).unwrap_or(0) as u64, r.frames_received);
    assert_eq!(s.link.ended, "the client closed the link");
    // The station saw the recording's gestures as a local one does: four touches, the
    // pinch's zoom.
    assert_eq!(s.station.touches.len(), 4, "{:?}", s.station.touches);
    assert!((s.station.camera.zoom - 2.0).abs() < 0.1, "zoom {}", s.station.camera.zoom);
    // Latency from inputs to the first frame showing them, on the client's clock.
    let l = r.end_to_end_ms;
    assert!(r.end_to_end_samples >= 10, "{} samples", r.end_to_end_samples);
    assert!(l.mean > 0.0 && l.p99 >= l.p50 && l.mean < 2000.0, "{l:?}");
    assert!(r.frame_interval_ms.mean > 0.0 && r.frame_interval_std_ms >= 0.0);
    // The server's summary came back to the client.
    let summary = r.server_summary.unwrap_or_else(|| panic!("no summary from the server"));
    assert_eq!(summary["frames"].as_u64(), Some(s.station.frames));
}

#[test]
fn a_client_speaking_another_protocol_ends_only_its_session() {
    let (addr, handle) = server(2);
    let mut c = TcpStream::connect(&addr).unwrap_or_else(|e| panic!("{e}"));
    c.write_all(b"GET / HTTP/1.1\r\nHost: x\r\n\r\n").unwrap_or_else(|e| panic!("{e}"));
    let mut back = Vec::new();
    // The server answers with its summary and closes.
    c.read_to_end(&mut back).unwrap_or_else(|e| panic!("{e}"));
    assert!(back.starts_with(b"SVLK"), "{:?}", &back[..back.len().min(16)]);
    // The next client is served as usual.
    let output = ClientOutput { frames: Some(3), ..ClientOutput::default() };
    let sources = read_sources(&[fixture("press-drag-pinch.hid")], None).unwrap_or_else(|e| panic!("{e}"));
    let input = ClientInput::Replay { replay: Replay::new(&sources, Some(0.0)), tail_s: 0.0 };
    let r = connect(&addr, input, &output, &Arc::new(AtomicBool::new(false))).unwrap_or_else(|e| panic!("{e}"));
    assert!(r.frames_received >= 3, "{r:?}");
    let sessions = handle.join().unwrap_or_else(|_| panic!("the server panicked"));
    assert!(
        sessions[0].link.ended.contains("byte 0") && sessions[0].link.ended.contains("SVLK"),
        "{}",
        sessions[0].link.ended
    );
    assert_eq!(sessions[0].link.inputs, 0);
}

#[test]
fn an_absent_server_is_named_with_what_to_do() {
    // A port just freed: nobody listens there.
    let addr = TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).unwrap_or_else(|e| panic!("{e}"));
    let input = ClientInput::Devices(selvedge_runtime::config::DevicesConfig::default());
    let e = connect(&addr.to_string(), input, &ClientOutput::default(), &Arc::new(AtomicBool::new(false)))
        .expect_err("nobody listens");
    let msg = e.to_string();
    assert!(msg.contains(&addr.to_string()) && msg.contains("--serve"), "{msg}");
    let e = connect(
        "no-port",
        ClientInput::Devices(Default::default()),
        &ClientOutput::default(),
        &Arc::new(AtomicBool::new(false)),
    )
    .expect_err("not an address");
    assert!(e.to_string().contains("HOST:PORT"), "{e}");
}
