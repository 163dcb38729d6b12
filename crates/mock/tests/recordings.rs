//! Recording reader/writer against real hid-recorder files (fixtures from public sources),
//! round trips, error line numbers and a deterministic mutation fuzz.

use std::path::{Path, PathBuf};

use selvedge_mock::recording::{DeviceInfo, Recording};

fn local_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures")
}

fn shared_hid_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/fixtures/hid")
}

fn hid_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for entry in entries.flatten() {
            let p = entry.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|e| e == "hid") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

fn local(name: &str) -> Recording {
    let path = local_dir().join(name);
    Recording::read(&path).unwrap_or_else(|e| panic!("{e}"))
}

/// The recording without source line numbers, which a rewrite legitimately changes.
fn without_lines(r: &Recording) -> Recording {
    let mut r = r.clone();
    r.events.iter_mut().for_each(|e| e.line = 0);
    r.other_lines.iter_mut().for_each(|o| o.line = 0);
    r
}

/// Write → read gives the same recording, and writing that again gives the same text.
fn assert_round_trip(r: &Recording, origin: &str) {
    let text = r.to_text();
    let back = Recording::parse(&text, origin)
        .unwrap_or_else(|e| panic!("{origin}: rewritten text does not parse: {e}\n{text}"));
    assert_eq!(without_lines(&back), without_lines(r), "{origin}: round trip");
    assert_eq!(back.to_text(), text, "{origin}: writer is not a fixed point");
}

#[test]
fn steam_deck_recording() {
    let r = local("steam-deck_fts3528_2808_1015.hid");
    assert_eq!(r.name.as_deref(), Some("FTS3528:00 2808:1015"));
    assert_eq!(r.info, Some(DeviceInfo { bus: 0x18, vid: 0x2808, pid: 0x1015 }));
    let d = r.descriptor.as_ref().unwrap();
    assert_eq!(d.len(), 543);
    assert_eq!(&d[..4], &[0x05, 0x0d, 0x09, 0x04]);
    assert_eq!(d.last(), Some(&0xc0));
    assert_eq!(r.events.len(), 2);
    for e in &r.events {
        assert_eq!(e.bytes.len(), 60);
        assert_eq!(e.bytes[0], 0x01, "report id 1");
        assert_eq!(e.comments.len(), 4, "hid-decode lines above each E:");
        assert!(e.comments[0].starts_with("ReportID: 1"));
    }
    assert_eq!((r.events[0].sec, r.events[0].usec), (0, 0));
    assert_eq!((r.events[1].sec, r.events[1].usec), (788, 304_103));
    assert_eq!((r.events[0].line, r.events[1].line), (14, 19));
    // X = 0x021c = 540 little-endian at bytes 3..5 of the first event.
    assert_eq!(u16::from_le_bytes([r.events[0].bytes[3], r.events[0].bytes[4]]), 540);
    assert!(r.comments.len() >= 5 && r.comments[0].starts_with("FocalTech"));
    assert_eq!(r.serial, None);
}

#[test]
fn events_only_recordings() {
    let gpd = local("gpd-win-mini_touchpad_093a_0255.events.hid");
    assert_eq!(gpd.descriptor, None);
    assert_eq!(gpd.events.len(), 4);
    assert!(gpd.events.iter().all(|e| e.bytes.len() == 30 && e.bytes[0] == 1));

    let opi = local("orangepi-neo_touchpad_0911_5288.events.hid");
    assert_eq!(opi.events.len(), 4);
    assert!(opi.events.iter().all(|e| e.bytes.len() == 10 && e.bytes[0] == 4));
    let times: Vec<u64> = opi.events.iter().map(|e| e.sec).collect();
    assert_eq!(times, vec![0, 22, 455, 54], "kept as published, not sorted");

    let lenovo = local("lenovo-legion5_synaptics-touchpad_06cb_7f28.events.hid");
    assert_eq!(lenovo.name, None);
    assert_eq!(lenovo.info, Some(DeviceInfo { bus: 0x18, vid: 0x06cb, pid: 0x7f28 }));
    assert_eq!(lenovo.events.len(), 5);
    assert!((lenovo.events[4].time_s() - 0.499704).abs() < 1e-12);
}

#[test]
fn local_fixtures_round_trip() {
    let files = hid_files(&local_dir());
    assert_eq!(files.len(), 4);
    for p in files {
        let r = Recording::read(&p).unwrap_or_else(|e| panic!("{e}"));
        assert_round_trip(&r, &p.display().to_string());
    }
}

#[test]
fn every_shared_fixture_parses_and_round_trips() {
    let dir = shared_hid_dir();
    assert!(dir.is_dir(), "{} is missing: the shared fixtures must sit beside the checkout (../shared)", dir.display());
    let files = hid_files(&dir);
    assert_eq!(files.len(), 104, "100 hid-tools descriptors + 4 recordings");
    for p in &files {
        let origin = p.display().to_string();
        let r = Recording::read(p).unwrap_or_else(|e| panic!("{e}"));
        assert!(r.info.is_some(), "{origin}: I: line");
        if p.parent().is_some_and(|d| d.ends_with("hid-tools")) {
            assert!(r.descriptor.as_ref().is_some_and(|d| !d.is_empty()), "{origin}");
            assert!(r.events.is_empty(), "{origin}: descriptors only");
            assert!(r.name.is_some(), "{origin}: N: line");
        } else {
            assert!(!r.events.is_empty(), "{origin}: recordings have events");
        }
        assert_round_trip(&r, &origin);
    }
}

/// The hid-tools table in the fixtures README lists each file's `I:` and `R:` length.
#[test]
fn shared_descriptors_match_the_readme_table() {
    let dir = shared_hid_dir();
    let readme = std::fs::read_to_string(dir.join("README.md"))
        .unwrap_or_else(|e| panic!("{}: {e} (the shared fixtures must sit beside the checkout)", dir.display()));
    let mut checked = 0;
    for row in readme.lines().filter(|l| l.starts_with("| `hid-tools/")) {
        let cols: Vec<&str> = row.split('|').map(str::trim).collect();
        let file = cols[1].trim_matches('`');
        let ids: Vec<u16> = cols[3].split_whitespace().take(3).map(|s| u16::from_str_radix(s, 16).unwrap()).collect();
        let len: usize = cols[4].parse().unwrap();
        let r = Recording::read(&dir.join(file)).unwrap_or_else(|e| panic!("{e}"));
        let info = r.info.unwrap();
        assert_eq!(vec![info.bus, info.vid, info.pid], ids, "{file}");
        assert_eq!(r.descriptor.map(|d| d.len()), Some(len), "{file}");
        checked += 1;
    }
    assert_eq!(checked, 100);
}

#[test]
fn local_copies_match_shared() {
    let dir = shared_hid_dir().join("recordings");
    assert!(dir.is_dir(), "{} is missing: the shared fixtures must sit beside the checkout", dir.display());
    let local = hid_files(&local_dir());
    assert!(local.len() >= 4, "tests/fixtures holds {} recordings", local.len());
    for p in local {
        let name = p.file_name().unwrap();
        let shared = std::fs::read(dir.join(name)).unwrap();
        assert!(std::fs::read(&p).unwrap() == shared, "{} differs", p.display());
    }
}

#[test]
fn write_and_read_a_file() {
    let r = local("steam-deck_fts3528_2808_1015.hid");
    let path = std::env::temp_dir().join(format!("selvedge-mock-rt-{}.hid", std::process::id()));
    r.write(&path).unwrap();
    let back = Recording::read(&path);
    let _ = std::fs::remove_file(&path);
    assert_eq!(without_lines(&back.unwrap()), without_lines(&r));
    let missing = Recording::read(Path::new("/nonexistent/x.hid")).unwrap_err();
    assert!(missing.to_string().starts_with("/nonexistent/x.hid: "), "{missing}");
}

#[test]
fn serial_capture_round_trips() {
    let text =
        "# serial witmotion 9600\n# WT901 on /dev/ttyUSB0\nE: 000000.000000 11 55 51 00 00 00 00 00 08 00 00 ae\n\
                E: 000000.010000 3 55 52 00\n";
    let r = Recording::parse(text, "imu.cap").unwrap();
    let s = r.serial.as_ref().unwrap();
    assert_eq!((s.protocol.as_str(), s.baud), ("witmotion", 9600));
    assert!(r.is_serial());
    assert_eq!(r.events.len(), 2);
    assert_eq!(r.events[0].bytes.len(), 11);
    assert_eq!(r.events[0].comments, vec!["WT901 on /dev/ttyUSB0".to_string()]);
    assert_round_trip(&r, "imu.cap");
}

#[test]
fn corrupted_fixture_lines_are_reported_by_number() {
    let path = local_dir().join("steam-deck_fts3528_2808_1015.hid");
    let text = std::fs::read_to_string(&path).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    for (i, line) in lines.iter().enumerate() {
        let broken = if line.starts_with("E: ") || line.starts_with("R: ") {
            format!("{line} 00") // one byte more than declared
        } else if line.starts_with("I: ") {
            "I: 18 2808".to_string()
        } else {
            continue;
        };
        let mut copy: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
        copy[i] = broken;
        let err = Recording::parse(&copy.join("\n"), "deck.hid").unwrap_err();
        assert_eq!(err.line(), Some(i + 1), "{err}");
        assert!(err.to_string().starts_with(&format!("deck.hid:{}: ", i + 1)), "{err}");
    }
}

/// xorshift64*: a tiny deterministic generator, so the fuzz is reproducible.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

fn mutate(rng: &mut Rng, src: &[u8]) -> Vec<u8> {
    const INTERESTING: &[u8] = b"0123456789abcdefABCDEF:#. \n\rEIRNPD-+x\t\xff\xc3";
    let mut v = src.to_vec();
    for _ in 0..1 + rng.below(4) {
        let at = rng.below(v.len() + 1);
        match rng.below(7) {
            0 if at < v.len() => v[at] = rng.next() as u8,
            1 if at < v.len() => v[at] = INTERESTING[rng.below(INTERESTING.len())],
            2 => v.insert(at, INTERESTING[rng.below(INTERESTING.len())]),
            3 => {
                let end = (at + rng.below(40)).min(v.len());
                v.drain(at..end);
            }
            4 => v.truncate(at),
            5 => {
                // Duplicate a chunk (often a whole line).
                let end = (at + rng.below(200)).min(v.len());
                let chunk = v[at..end].to_vec();
                let to = rng.below(v.len() + 1);
                v.splice(to..to, chunk);
            }
            _ if at < v.len() => v[at] ^= 1 << rng.below(8),
            _ => {}
        }
    }
    v
}

#[test]
fn mutated_and_random_input_never_panics() {
    let mut seeds: Vec<Vec<u8>> = hid_files(&local_dir()).iter().map(|p| std::fs::read(p).unwrap()).collect();
    seeds.push(b"# serial witmotion 9600\nE: 000000.000000 3 55 51 00\n".to_vec());
    let mut rng = Rng(0x5e1_7ed6e);
    let (mut ok, mut err) = (0, 0);
    for round in 0..4000 {
        let input = if round % 10 == 9 {
            (0..rng.below(300)).map(|_| rng.next() as u8).collect()
        } else {
            let seed = &seeds[rng.below(seeds.len())];
            mutate(&mut rng, seed)
        };
        match Recording::from_bytes(&input, "fuzz") {
            Ok(r) => {
                ok += 1;
                assert_round_trip(&r, &format!("fuzz round {round}"));
            }
            Err(e) => {
                err += 1;
                assert!(e.line().is_some(), "round {round}: {e}");
                assert!(e.to_string().starts_with("fuzz:"), "{e}");
            }
        }
    }
    assert!(ok > 100 && err > 100, "ok {ok}, err {err}: the fuzz should hit both paths");
}
