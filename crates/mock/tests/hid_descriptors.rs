//! The HID report-descriptor parser and multitouch decoder (selvedge-perception) on every
//! real descriptor in the shared fixtures, read through the recording reader.

use std::path::PathBuf;

use selvedge_mock::recording::Recording;
use selvedge_perception::hid::{MultitouchLayout, ReportDescriptor, ReportKind};

fn shared_hid_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/fixtures/hid")
}

fn layout_of(file: &str) -> (ReportDescriptor, MultitouchLayout) {
    let path = shared_hid_dir().join(file);
    let r = Recording::read(&path).unwrap_or_else(|e| panic!("{e} (the shared fixtures must sit beside the checkout)"));
    let bytes = r.descriptor.unwrap_or_else(|| panic!("{file} has no R: line"));
    let d = ReportDescriptor::parse(&bytes).unwrap_or_else(|e| panic!("{file}: {e}"));
    let m = MultitouchLayout::from_descriptor(&d);
    (d, m)
}

/// Every hid-tools descriptor: the multitouch report IDs, their sizes and contact slots
/// agree with the README's table (computed there by an independent parser).
#[test]
fn every_shared_descriptor_matches_the_readme_table() {
    let dir = shared_hid_dir();
    let readme = std::fs::read_to_string(dir.join("README.md"))
        .unwrap_or_else(|e| panic!("{}: {e} (the shared fixtures must sit beside the checkout)", dir.display()));
    let mut checked = 0;
    let mut mismatches = Vec::new();
    for row in readme.lines().filter(|l| l.starts_with("| `hid-tools/")) {
        let cols: Vec<&str> = row.split('|').map(str::trim).collect();
        let file = cols[1].trim_matches('`');
        let (d, m) = layout_of(file);
        // "16: 62" or "2: 6, 4: 6": input report ids with their byte sizes.
        for part in cols[5].split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let Some((id, bytes)) = part.split_once(':') else { continue };
            let (Ok(id), Ok(bytes)) = (id.trim().parse::<u8>(), bytes.trim().parse::<usize>()) else { continue };
            if d.report_len(ReportKind::Input, id) != Some(bytes) {
                mismatches.push(format!(
                    "{file}: report {id} is {:?} bytes, README {bytes}",
                    d.report_len(ReportKind::Input, id)
                ));
            }
        }
        // "16: 10": slots per report id.
        for part in cols[6].split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let Some((id, slots)) = part.split_once(':') else { continue };
            let (Ok(id), Ok(slots)) = (id.trim().parse::<u8>(), slots.trim().parse::<usize>()) else { continue };
            let got = m.report(id).map(|r| r.slots.len());
            if got != Some(slots) {
                mismatches.push(format!("{file}: report {id} has {got:?} contact slots, README {slots}"));
            }
        }
        checked += 1;
    }
    assert_eq!(checked, 100);
    assert!(mismatches.is_empty(), "{} mismatches:\n{}", mismatches.len(), mismatches.join("\n"));
}

#[test]
fn steam_deck_recording_decodes_to_its_published_values() {
    let path = shared_hid_dir().join("recordings/steam-deck_fts3528_2808_1015.hid");
    let r = Recording::read(&path).unwrap_or_else(|e| panic!("{e}"));
    let d = ReportDescriptor::parse(r.descriptor.as_deref().unwrap_or_default()).unwrap_or_else(|e| panic!("{e}"));
    let m = MultitouchLayout::from_descriptor(&d);
    let layout = m.report(1).unwrap_or_else(|| panic!("no report 1"));
    assert_eq!(layout.len, 60);
    assert_eq!(layout.slots.len(), 4);
    let expect = [(540, 505, 0), (442, 381, 53800)];
    assert_eq!(r.events.len(), 2);
    for (e, (x, y, scan)) in r.events.iter().zip(expect) {
        let t = m.decode(&e.bytes).unwrap_or_else(|err| panic!("{err}"));
        assert_eq!(t.contact_count, Some(1));
        assert_eq!(t.scan_time, Some(scan));
        let c = t.contacts[0];
        assert_eq!(
            (c.tip, c.id, c.x, c.y, c.width, c.height),
            (Some(1), Some(0), Some(x), Some(y), Some(48), Some(48))
        );
        for c in &t.contacts[1..] {
            assert_eq!((c.tip, c.id, c.x, c.y), (Some(0), Some(15), Some(4095), Some(4095)));
            assert_eq!(c.pressure, None);
        }
    }
}

/// The number after `key:` in a hid-decode comment line.
fn decoded(comments: &[String], key: &str) -> Option<i64> {
    comments.iter().find_map(|c| {
        let at = c.find(&format!("{key}:"))? + key.len() + 1;
        c[at..].split_whitespace().next()?.trim_end_matches(',').parse().ok()
    })
}

/// An events-only recording decoded with a descriptor of the same report layout matches
/// the hid-decode output published with it, event by event.
#[test]
fn lenovo_events_match_their_published_decode() {
    let (_, m) = layout_of("hid-tools/synaptics_06cb_ce08.hid");
    let path = shared_hid_dir().join("recordings/lenovo-legion5_synaptics-touchpad_06cb_7f28.events.hid");
    let r = Recording::read(&path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(r.events.len(), 5);
    for e in &r.events {
        let t = m.decode(&e.bytes).unwrap_or_else(|err| panic!("line {}: {err}", e.line));
        let c = &t.contacts[0];
        for (key, got) in [
            ("X", c.x),
            ("Y", c.y),
            ("Tip Switch", c.tip),
            ("Contact Id", c.id),
            ("Scan Time", t.scan_time),
            ("Contact Count", t.contact_count),
        ] {
            assert_eq!(got, decoded(&e.comments, key), "line {}: {key}", e.line);
        }
    }
}

/// Little-endian bit packing, as HID lays out report fields.
#[derive(Default)]
struct Bits {
    bytes: Vec<u8>,
    bit: usize,
}

impl Bits {
    fn put(&mut self, v: u64, n: usize) {
        for k in 0..n {
            if self.bit / 8 == self.bytes.len() {
                self.bytes.push(0);
            }
            if v >> k & 1 == 1 {
                self.bytes[self.bit / 8] |= 1 << (self.bit % 8);
            }
            self.bit += 1;
        }
    }
}

/// Elan 04f3:0732 declares X and Y inside each finger collection with Report Count 2 and
/// one usage, so each usage covers two fields, and names only the first finger
/// collection's usage. A report laid out by hand from the descriptor (per finger: tip 1
/// bit, in range 1, contact id 6, width 8, height 8, X 16, X 16, Y 16, Y 16; then scan
/// time 32 and contact count 8) decodes to one contact per finger with the first X and
/// the first Y, and the encoder writes exactly those fields.
#[test]
fn elan_repeated_x_and_y_give_one_contact_per_finger() {
    use selvedge_perception::hid::{ContactValues, TouchReport};
    let (_, m) = layout_of("hid-tools/elan_04f3_0732.hid");
    let layout = m.report(1).unwrap_or_else(|| panic!("no report 1"));
    assert_eq!((layout.len, layout.slots.len()), (116, 10));
    // (id, width, height, first X, second X, first Y, second Y)
    let fingers = [(5u64, 12u64, 34u64, 1000u64, 2999u64, 900u64, 1799u64), (9, 20, 21, 3000, 7, 1800, 3)];
    // The report as laid out by hand; `second` chooses what the second X and Y hold.
    let lay = |second: bool| {
        let mut b = Bits::default();
        b.put(1, 8); // report ID
        for k in 0..10 {
            let (id, w, h, x0, x1, y0, y1) = fingers.get(k).copied().unwrap_or_default();
            let down = u64::from(k < fingers.len());
            b.put(down, 1);
            b.put(down, 1);
            b.put(id, 6);
            b.put(w, 8);
            b.put(h, 8);
            let (x1, y1) = if second { (x1, y1) } else { (0, 0) };
            for v in [x0, x1, y0, y1] {
                b.put(v, 16);
            }
        }
        b.put(1234, 32);
        b.put(2, 8);
        b.bytes
    };
    let bytes = lay(true);
    assert_eq!(bytes.len(), 116);
    let t = m.decode(&bytes).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((t.contact_count, t.scan_time), (Some(2), Some(1234)));
    assert_eq!(t.contacts.len(), 10);
    for (c, &(id, w, h, x0, _, y0, _)) in t.contacts.iter().zip(&fingers) {
        let want = |v: u64| Some(v as i64);
        assert_eq!((c.id, c.tip, c.in_range), (want(id), Some(1), Some(1)), "{c:?}");
        assert_eq!((c.x, c.y, c.width, c.height), (want(x0), want(y0), want(w), want(h)), "{c:?}");
    }
    assert!(t.contacts[2..].iter().all(|c| c.tip == Some(0) && c.x == Some(0)));
    // The encoder shares the layout: the same contacts give the same bytes with the
    // second X and Y left zero.
    let contacts: Vec<ContactValues> = t.contacts[..2].to_vec();
    let encoded = m
        .encode(&TouchReport { report_id: 1, contact_count: Some(2), scan_time: Some(1234), contacts })
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(encoded, lay(false));
}
