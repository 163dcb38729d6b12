//! Property tests: random bytes, truncated and overlong reports and absurd descriptors
//! at every decoder (DESIGN §5: nothing a device sends can panic the station). Each
//! property also checks what must hold of the output: field bounds of parsed
//! descriptors, exact decoding of valid reports whatever follows them, every valid serial
//! packet found after garbage, and the garbage counted.
//!
//! The runs use a fixed seed so CI is reproducible; set `PROPTEST_RNG_SEED` (or
//! `PROPTEST_CASES`) to explore further.

use std::sync::OnceLock;

use proptest::prelude::*;
use proptest::test_runner::RngSeed;
use selvedge_perception::hid::descriptor::MAX_REPORT_BITS;
use selvedge_perception::hid::multitouch::ElementRef;
use selvedge_perception::hid::{
    ContactValues, DecodeError, MultitouchLayout, ReportDescriptor, ReportKind, TouchReport,
};
use selvedge_perception::serial::selvedge::encode_frame;
use selvedge_perception::serial::witmotion::{decode_packet, encode_packet, PACKET_LEN};
use selvedge_perception::serial::{SelvedgeDecoder, SelvedgeSample, WitmotionDecoder, WitmotionPacket};

fn config(cases: u32) -> ProptestConfig {
    let mut c = ProptestConfig::with_cases(cases);
    if std::env::var_os("PROPTEST_RNG_SEED").is_none() {
        c.rng_seed = RngSeed::Fixed(0x5e1_7ed6e);
    }
    if let Some(n) = std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()) {
        c.cases = n;
    }
    c
}

// ---------------------------------------------------------------------------------------
// Fixtures: the 100 real descriptors and the Steam Deck's.

fn fixtures() -> &'static [(String, Vec<u8>)] {
    static ALL: OnceLock<Vec<(String, Vec<u8>)>> = OnceLock::new();
    ALL.get_or_init(|| {
        let root = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/fixtures/hid"));
        let dir = root.join("hid-tools");
        let rd = std::fs::read_dir(&dir)
            .unwrap_or_else(|e| panic!("{}: {e} (the shared fixtures must sit beside the checkout)", dir.display()));
        let mut paths: Vec<_> =
            rd.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.extension().is_some_and(|x| x == "hid")).collect();
        paths.push(root.join("recordings/steam-deck_fts3528_2808_1015.hid"));
        paths.sort();
        let out: Vec<(String, Vec<u8>)> = paths
            .iter()
            .map(|p| {
                let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
                let r =
                    text.lines().find_map(|l| l.strip_prefix("R:")).unwrap_or_else(|| panic!("{}: no R:", p.display()));
                let bytes = r
                    .split_whitespace()
                    .skip(1)
                    .map(|b| u8::from_str_radix(b, 16).unwrap_or_else(|e| panic!("{}: {b}: {e}", p.display())))
                    .collect();
                (p.display().to_string(), bytes)
            })
            .collect();
        assert_eq!(out.len(), 101, "the 100 hid-tools descriptors and the Steam Deck's");
        out
    })
}

/// What must hold of any descriptor the parser accepts: every field inside its report,
/// every report within the size limit, and the layout and decoder safe on any bytes.
fn check_parsed(d: &ReportDescriptor, reports: &[Vec<u8>]) {
    for f in &d.fields {
        let end = f.bit_offset as u64 + f.size as u64 * f.count as u64;
        let report = d.report_bits.get(&(f.kind, f.report_id)).copied().unwrap_or(0);
        assert!(end <= report as u64, "field ends at bit {end}, its report at {report}");
        if let Some(c) = f.collection {
            assert!(c < d.collections.len());
        }
    }
    assert!(d.report_bits.values().all(|&b| b <= MAX_REPORT_BITS));
    for c in &d.collections {
        if let Some(p) = c.parent {
            assert!(p < d.collections.len());
        }
    }
    let m = MultitouchLayout::from_descriptor(d);
    for r in &m.reports {
        assert_eq!(Some(r.len), d.report_len(ReportKind::Input, r.report_id));
    }
    for bytes in reports {
        match m.decode(bytes) {
            Ok(t) => {
                let layout = m.report(t.report_id).unwrap_or_else(|| panic!("decoded an unknown report"));
                assert!(bytes.len() >= layout.len);
                assert_eq!(t.contacts.len(), layout.slots.len());
            }
            Err(DecodeError::Empty) => assert!(bytes.is_empty()),
            Err(DecodeError::Short { got, need, .. }) => assert!(got < need && got == bytes.len()),
            Err(DecodeError::UnknownReport(id)) => assert!(m.report(id).is_none()),
        }
    }
}

// ---------------------------------------------------------------------------------------
// Absurd descriptors from a grammar of items.

fn item() -> impl Strategy<Value = Vec<u8>> {
    let word = any::<u32>().prop_map(|v| v.to_le_bytes().to_vec());
    prop_oneof![
        Just(vec![0xa4]),                                                        // push
        Just(vec![0xb4]),                                                        // pop
        (0u8..3).prop_map(|k| vec![0xa1, k]),                                    // collection
        Just(vec![0xc0]),                                                        // end collection
        (0u8..4).prop_map(|k| vec![0x81, [0x02, 0x03, 0x00, 0x06][k as usize]]), // input
        Just(vec![0x91, 0x02]),                                                  // output
        Just(vec![0xb1, 0x02]),                                                  // feature
        any::<u8>().prop_map(|id| vec![0x85, id]),                               // report id
        (1u8..=64).prop_map(|s| vec![0x75, s]),                                  // report size
        (1u8..=32).prop_map(|c| vec![0x95, c]),                                  // report count
        word.clone().prop_map(|w| [vec![0x77], w].concat()),                     // huge report size
        word.clone().prop_map(|w| [vec![0x97], w].concat()),                     // huge report count
        word.clone().prop_map(|w| [vec![0x17], w].concat()),                     // logical min, 4 bytes
        word.clone().prop_map(|w| [vec![0x27], w].concat()),                     // logical max, 4 bytes
        (any::<i8>(), any::<i8>()).prop_map(|(a, b)| vec![0x15, a as u8, 0x25, b as u8]),
        word.clone().prop_map(|w| [vec![0x1b], w].concat()), // usage min, extended
        word.clone().prop_map(|w| [vec![0x2b], w].concat()), // usage max, extended
        prop::sample::select(vec![0x30u8, 0x31, 0x42, 0x51, 0x54, 0x56, 0x22, 0x04, 0x47, 0x48])
            .prop_map(|u| vec![0x09, u]), // usage
        prop::sample::select(vec![0x01u8, 0x0d, 0x09]).prop_map(|p| vec![0x05, p]), // usage page
        any::<u8>().prop_map(|e| vec![0x55, e]),             // unit exponent
        (any::<u8>(), prop::collection::vec(any::<u8>(), 0..8)).prop_map(|(tag, d)| [
            vec![0xfe, d.len() as u8, tag],
            d
        ]
        .concat()), // long item
        any::<u8>().prop_map(|b| vec![b]),                   // any prefix
    ]
}

proptest! {
    #![proptest_config(config(1024))]

    #[test]
    fn random_bytes_parse_or_fail_cleanly(
        bytes in prop::collection::vec(any::<u8>(), 0..600),
        reports in prop::collection::vec(prop::collection::vec(any::<u8>(), 0..80), 0..4),
    ) {
        if let Ok(d) = ReportDescriptor::parse(&bytes) {
            check_parsed(&d, &reports);
        }
    }

    #[test]
    fn item_soup_parses_or_fails_cleanly(
        items in prop::collection::vec(item(), 0..200),
        reports in prop::collection::vec(prop::collection::vec(any::<u8>(), 0..300), 0..4),
    ) {
        let bytes = items.concat();
        match ReportDescriptor::parse(&bytes) {
            Ok(d) => check_parsed(&d, &reports),
            Err(e) => {
                // Errors name a byte offset inside the descriptor.
                let msg = e.to_string();
                prop_assert!(msg.starts_with("byte "), "{msg}");
                let off: usize = msg[5..].split(':').next().and_then(|s| s.parse().ok()).unwrap_or(usize::MAX);
                prop_assert!(off < bytes.len(), "{msg}");
            }
        }
    }

    #[test]
    fn mutated_real_descriptors_parse_or_fail_cleanly(
        which in 0usize..101,
        edits in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>(), 0u8..3), 1..8),
        cut in proptest::option::of(any::<prop::sample::Index>()),
        reports in prop::collection::vec(prop::collection::vec(any::<u8>(), 0..260), 0..4),
    ) {
        let mut b = fixtures()[which].1.clone();
        for (at, v, op) in edits {
            let i = at.index(b.len().max(1));
            match op {
                0 if i < b.len() => b[i] = v,
                1 => b.insert(i.min(b.len()), v),
                _ if i < b.len() => { b.remove(i); }
                _ => {}
            }
        }
        if let Some(c) = cut {
            b.truncate(c.index(b.len() + 1));
        }
        if let Ok(d) = ReportDescriptor::parse(&b) {
            check_parsed(&d, &reports);
        }
    }

    #[test]
    fn deep_nesting_and_unbalanced_stacks(
        depth in 0usize..4000,
        closes in 0usize..4000,
        pushes in 0usize..100,
        pops in 0usize..100,
    ) {
        // Collections nested `depth` deep inside a touch-screen application, a finger
        // field at the bottom, then `closes` End Collections; pushes and pops unbalanced.
        let mut d = vec![0x05, 0x0d, 0x09, 0x04, 0xa1, 0x01];
        d.extend(std::iter::repeat_n(0xa4, pushes));
        for _ in 0..depth {
            d.extend([0x09, 0x22, 0xa1, 0x02]);
        }
        d.extend([0x09, 0x42, 0x15, 0x00, 0x25, 0x01, 0x75, 0x01, 0x95, 0x08, 0x81, 0x02]);
        d.extend([0x05, 0x01, 0x09, 0x30, 0x26, 0xff, 0x0f, 0x75, 0x10, 0x95, 0x01, 0x81, 0x02]);
        d.extend(std::iter::repeat_n(0xb4, pops));
        d.extend(std::iter::repeat_n(0xc0, closes));
        match ReportDescriptor::parse(&d) {
            Ok(desc) => {
                prop_assert!(pops <= pushes && pushes <= 64 && closes <= depth + 1);
                prop_assert_eq!(desc.collections.len(), depth + 1);
                prop_assert_eq!(desc.warnings.is_empty(), closes == depth + 1, "{:?}", desc.warnings);
                check_parsed(&desc, &[vec![0u8; 4], vec![]]);
                let m = MultitouchLayout::from_descriptor(&desc);
                prop_assert_eq!(m.reports.len(), 1);
            }
            Err(e) => {
                let msg = e.to_string();
                prop_assert!(pops > pushes || pushes > 64 || closes > depth + 1, "{msg}");
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// Reports: valid ones decode exactly, whatever follows them; short ones are errors.

fn random_report(m: &MultitouchLayout, which: usize, seeds: &[u64]) -> Option<TouchReport> {
    let r = m.reports.get(which % m.reports.len().max(1))?;
    let mut k = 0usize;
    let mut pick = |e: Option<ElementRef>| {
        e.and_then(|e| m.element_range(e)).map(|(lo, hi)| {
            let s = seeds[k % seeds.len()];
            k += 1;
            let span = (hi as i128 - lo as i128 + 1) as u128;
            (lo as i128 + (s as u128 % span) as i128) as i64
        })
    };
    Some(TouchReport {
        report_id: r.report_id,
        contact_count: pick(r.contact_count),
        scan_time: pick(r.scan_time),
        contacts: r
            .slots
            .iter()
            .map(|s| ContactValues {
                id: pick(s.id),
                tip: pick(s.tip),
                x: pick(s.x),
                y: pick(s.y),
                pressure: pick(s.pressure),
                width: pick(s.width),
                height: pick(s.height),
                confidence: pick(s.confidence),
                in_range: pick(s.in_range),
            })
            .collect(),
    })
}

proptest! {
    #![proptest_config(config(1024))]

    #[test]
    fn reports_decode_exactly_truncated_fail_overlong_ignore_the_tail(
        which in 0usize..101,
        report in any::<usize>(),
        seeds in prop::collection::vec(any::<u64>(), 1..64),
        cut in any::<prop::sample::Index>(),
        tail in prop::collection::vec(any::<u8>(), 1..64),
        noise in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..6),
    ) {
        let (name, bytes) = &fixtures()[which];
        let d = ReportDescriptor::parse(bytes).unwrap_or_else(|e| panic!("{name}: {e}"));
        let m = MultitouchLayout::from_descriptor(&d);
        let t = random_report(&m, report, &seeds).unwrap_or_else(|| panic!("{name}: no report"));
        let sent = m.encode(&t).unwrap_or_else(|e| panic!("{name}: {e}"));
        prop_assert_eq!(m.decode(&sent), Ok(t.clone()));
        // Overlong: the extra bytes are ignored.
        let long = [sent.clone(), tail].concat();
        prop_assert_eq!(m.decode(&long), Ok(t.clone()));
        // Truncated: an error that says how short, never a panic.
        let k = cut.index(sent.len());
        match m.decode(&sent[..k]) {
            Err(DecodeError::Empty) => prop_assert_eq!(k, 0),
            Err(DecodeError::Short { got, need, .. }) => prop_assert!(got == k && need == sent.len()),
            other => prop_assert!(false, "{} bytes of {}: {:?}", k, sent.len(), other),
        }
        // Noise in the body: still decodes (to something) or names the report ID it saw.
        let mut noisy = sent.clone();
        for (at, v) in noise {
            let i = at.index(noisy.len());
            noisy[i] = v;
        }
        let same_id = !m.uses_report_ids || noisy[0] == sent[0];
        match m.decode(&noisy) {
            Ok(n) if same_id => prop_assert_eq!(n.contacts.len(), t.contacts.len()),
            Ok(n) => prop_assert_eq!(n.report_id, noisy[0]),
            Err(DecodeError::UnknownReport(id)) => prop_assert!(!same_id && id == noisy[0]),
            Err(DecodeError::Short { id, .. }) => prop_assert!(!same_id && id == noisy[0]),
            Err(e) => prop_assert!(false, "{e}"),
        }
    }
}

// ---------------------------------------------------------------------------------------
// WitMotion: every valid packet after garbage, garbage counted, chunking irrelevant.

fn witmotion_valid_at(stream: &[u8], i: usize) -> bool {
    stream.len() >= i + PACKET_LEN
        && stream[i] == 0x55
        && (0x50..=0x5f).contains(&stream[i + 1])
        && stream[i..i + 10].iter().fold(0u8, |a, &b| a.wrapping_add(b)) == stream[i + 10]
}

fn garbage_byte() -> impl Strategy<Value = u8> {
    // Biased towards headers and plausible types, to provoke false syncs.
    prop_oneof![Just(0x55u8), 0x50u8..=0x5f, any::<u8>()]
}

fn wit_packet() -> impl Strategy<Value = [u8; PACKET_LEN]> {
    (0x50u8..=0x5f, any::<[i16; 4]>()).prop_map(|(kind, words)| {
        let mut b = [0u8; PACKET_LEN];
        b[0] = 0x55;
        b[1] = kind;
        for (k, w) in words.iter().enumerate() {
            b[2 + 2 * k..4 + 2 * k].copy_from_slice(&w.to_le_bytes());
        }
        b[10] = b[..10].iter().fold(0u8, |a, &x| a.wrapping_add(x));
        b
    })
}

fn decode_wit(stream: &[u8], chunks: &[usize]) -> (Vec<WitmotionPacket>, selvedge_perception::serial::WitmotionStats) {
    let mut d = WitmotionDecoder::new();
    let mut out = Vec::new();
    let mut rest = stream;
    let mut k = 0;
    while !rest.is_empty() {
        let n = chunks.get(k).copied().unwrap_or(rest.len()).clamp(1, rest.len());
        out.extend(d.push(&rest[..n]));
        rest = &rest[n..];
        k += 1;
    }
    out.extend(d.finish());
    (out, d.stats())
}

proptest! {
    #![proptest_config(config(768))]

    #[test]
    fn witmotion_finds_every_packet_after_garbage_and_counts_it(
        packets in prop::collection::vec(wit_packet(), 1..60),
        garbage in prop::collection::vec(
            (any::<prop::sample::Index>(), prop::collection::vec(garbage_byte(), 1..40)), 0..12),
        chunks in prop::collection::vec(1usize..40, 0..40),
    ) {
        // Garbage goes in at packet boundaries (inside a packet it would destroy it).
        let mut gaps: Vec<Vec<u8>> = vec![Vec::new(); packets.len() + 1];
        for (at, g) in &garbage {
            let n = gaps.len();
            gaps[at.index(n)].extend(g);
        }
        let mut stream = Vec::new();
        let mut starts = Vec::new();
        for (p, gap) in packets.iter().zip(&gaps) {
            stream.extend(gap);
            starts.push(stream.len());
            stream.extend(p);
        }
        stream.extend(&gaps[packets.len()]);
        let g: usize = gaps.iter().map(Vec::len).sum();

        let (got, st) = decode_wit(&stream, &chunks);
        // Every byte is either in a decoded packet or skipped.
        prop_assert_eq!(st.packets as usize * PACKET_LEN + st.bytes_skipped as usize, stream.len());
        prop_assert_eq!(st.packets as usize, got.len());
        // Every true packet, in order — except one that a valid-looking packet overlaps
        // (the ambiguity the decoder documents and resolves against the earlier start).
        let mut it = got.iter();
        let mut found = 0;
        let mut any_ambiguous = false;
        for (p, &at) in packets.iter().zip(&starts) {
            let want = decode_packet(p);
            let ambiguous = (at + 1..at + PACKET_LEN).any(|j| witmotion_valid_at(&stream, j));
            any_ambiguous |= ambiguous;
            if it.clone().any(|x| *x == want) {
                // Advance past it.
                for x in it.by_ref() {
                    if *x == want { break; }
                }
                found += 1;
            } else {
                prop_assert!(ambiguous, "lost packet at byte {at}: {want:?}");
            }
        }
        // Garbage that is not itself made of valid packets is counted.
        if g > 0 && st.bytes_skipped == 0 {
            prop_assert!(got.len() > found, "garbage neither skipped nor decoded");
        }
        if g == 0 && !any_ambiguous {
            prop_assert_eq!((st.bytes_skipped, st.checksum_errors, found), (0, 0, packets.len()));
        }
        // Chunking does not matter.
        let (whole, st2) = decode_wit(&stream, &[]);
        prop_assert_eq!(&whole, &got);
        prop_assert_eq!(st2, st);
    }

    #[test]
    fn witmotion_random_bytes_never_panic(bytes in prop::collection::vec(garbage_byte(), 0..2000), chunks in prop::collection::vec(1usize..64, 0..64)) {
        let (got, st) = decode_wit(&bytes, &chunks);
        prop_assert_eq!(st.packets as usize * PACKET_LEN + st.bytes_skipped as usize, bytes.len());
        // What it decodes re-encodes to packets that are in the input.
        for p in &got {
            let b = encode_packet(p);
            prop_assert!(bytes.windows(PACKET_LEN).any(|w| w == b));
        }
    }
}

// ---------------------------------------------------------------------------------------
// Selvedge framing.

#[derive(Debug, Clone)]
enum Frame {
    Imu([f32; 6]),
    Force(Vec<f32>),
}

fn sel_frame() -> impl Strategy<Value = Frame> {
    prop_oneof![
        prop::array::uniform6(-1e4f32..1e4).prop_map(Frame::Imu),
        prop::collection::vec(-1e4f32..1e4, 1..16).prop_map(Frame::Force),
    ]
}

fn frame_bytes(f: &Frame, seq: u16, t: u32) -> (Vec<u8>, SelvedgeSample) {
    match f {
        Frame::Imu(v) => {
            let data: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
            (
                encode_frame(0x01, seq, t, &data),
                SelvedgeSample::Imu { seq, device_us: t, accel_g: [v[0], v[1], v[2]], gyro_deg_s: [v[3], v[4], v[5]] },
            )
        }
        Frame::Force(v) => {
            let data: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
            (encode_frame(0x03, seq, t, &data), SelvedgeSample::Force { seq, device_us: t, newtons: v.clone() })
        }
    }
}

proptest! {
    #![proptest_config(config(768))]

    #[test]
    fn selvedge_finds_every_frame_after_garbage_and_counts_lost_ones(
        frames in prop::collection::vec((sel_frame(), any::<bool>()), 1..50),
        first_seq in any::<u16>(),
        garbage in prop::collection::vec(
            (any::<prop::sample::Index>(), prop::collection::vec(any::<u8>(), 1..60)), 0..10),
        chunks in prop::collection::vec(1usize..50, 0..40),
    ) {
        // Frames with consecutive sequence numbers; those marked `false` are never sent
        // (lost on the line). Garbage between frames.
        let mut gaps: Vec<Vec<u8>> = vec![Vec::new(); frames.len() + 1];
        for (at, g) in &garbage {
            let n = gaps.len();
            gaps[at.index(n)].extend(g);
        }
        let mut stream = Vec::new();
        let mut want = Vec::new();
        let mut dropped = 0u64;
        let mut last_sent: Option<usize> = None;
        for (k, ((f, sent), gap)) in frames.iter().zip(&gaps).enumerate() {
            stream.extend(gap);
            let seq = first_seq.wrapping_add(k as u16);
            let (b, s) = frame_bytes(f, seq, 1000 * k as u32);
            if *sent {
                if let Some(l) = last_sent { dropped += (k - l - 1) as u64; }
                last_sent = Some(k);
                stream.extend(b);
                want.push(s);
            }
        }
        stream.extend(&gaps[frames.len()]);
        let nonzero_garbage = gaps.iter().flatten().any(|&b| b != 0);

        let mut d = SelvedgeDecoder::new();
        let mut got = Vec::new();
        let mut rest = &stream[..];
        let mut k = 0;
        while !rest.is_empty() {
            let n = chunks.get(k).copied().unwrap_or(rest.len()).clamp(1, rest.len());
            got.extend(d.push(&rest[..n]));
            rest = &rest[n..];
            k += 1;
        }
        d.finish();
        let st = d.stats();
        // Every frame sent, in order (garbage forming a valid frame by chance would add,
        // never remove).
        let mut it = got.iter();
        for w in &want {
            prop_assert!(it.any(|g| g == w), "lost {w:?}");
        }
        prop_assert_eq!(st.packets as usize, got.len());
        if got.len() == want.len() {
            prop_assert_eq!(st.lost, dropped);
            if nonzero_garbage {
                prop_assert!(st.bytes_skipped > 0 && st.checksum_errors + st.frame_errors > 0, "{st:?}");
            } else {
                prop_assert_eq!((st.bytes_skipped, st.checksum_errors, st.frame_errors), (0, 0, 0));
            }
        } else {
            prop_assert!(got.len() > want.len());
        }
    }

    #[test]
    fn selvedge_random_bytes_and_corrupted_frames_never_panic(
        junk in prop::collection::vec(any::<u8>(), 0..3000),
        frames in prop::collection::vec(sel_frame(), 2..10),
        hit in any::<prop::sample::Index>(),
        flip in 1u8..=255,
    ) {
        let mut d = SelvedgeDecoder::new();
        let _ = d.push(&junk);
        let before = d.stats();
        // One frame corrupted in one byte: every other frame still decodes.
        let encoded: Vec<(Vec<u8>, SelvedgeSample)> =
            frames.iter().enumerate().map(|(k, f)| frame_bytes(f, k as u16, k as u32)).collect();
        let victim = hit.index(encoded.len());
        let mut stream = Vec::new();
        for (k, (b, _)) in encoded.iter().enumerate() {
            let mut b = b.clone();
            if k == victim {
                // Change a byte strictly inside the frame (not one of its delimiters).
                let i = 1 + (flip as usize) % (b.len() - 2);
                b[i] ^= flip; // may become a delimiter: the frame then splits, both halves rejected
            }
            stream.extend(b);
        }
        let got = d.push(&stream);
        d.finish();
        for (k, (_, s)) in encoded.iter().enumerate() {
            if k != victim {
                prop_assert!(got.contains(s), "frame {k} lost");
            }
        }
        let st = d.stats();
        prop_assert!(st.packets >= before.packets + encoded.len() as u64 - 1);
    }
}
