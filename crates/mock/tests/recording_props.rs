//! Property tests of the recording reader: random bytes and mutated recordings never
//! panic and their errors name a line of the input; any recording the writer can express
//! reads back as itself.
//!
//! Fixed seed for reproducible CI; set `PROPTEST_RNG_SEED` (or `PROPTEST_CASES`) to
//! explore further.

use proptest::prelude::*;
use proptest::test_runner::RngSeed;
use selvedge_mock::recording::{DeviceInfo, OtherLine, RecordedEvent, Recording, SerialHeader};

fn config(cases: u32) -> ProptestConfig {
    let mut c = ProptestConfig::with_cases(cases);
    if std::env::var_os("PROPTEST_RNG_SEED").is_none() {
        c.rng_seed = RngSeed::Fixed(0x7ec0_7d1e);
    }
    if let Some(n) = std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()) {
        c.cases = n;
    }
    c
}

/// Free text as the writer keeps it: one line, no surrounding blanks.
fn text() -> impl Strategy<Value = String> {
    "[A-Za-z0-9:_./-]{1,12}( [A-Za-z0-9:_./-]{1,12}){0,4}"
}

/// A comment that does not read as a `# serial <protocol> <baud>` header.
fn comment() -> impl Strategy<Value = String> {
    text().prop_filter("looks like a serial header", |c| !c.starts_with("serial"))
}

fn event() -> impl Strategy<Value = RecordedEvent> {
    (
        0u64..10_000_000,
        0u32..1_000_000,
        prop::collection::vec(any::<u8>(), 0..80),
        prop::collection::vec(comment(), 0..3),
    )
        .prop_map(|(sec, usec, bytes, comments)| RecordedEvent { sec, usec, bytes, comments, line: 0 })
}

fn recording() -> impl Strategy<Value = Recording> {
    (
        proptest::option::of(text()),
        proptest::option::of(text()),
        proptest::option::of((any::<u16>(), any::<u16>(), any::<u16>()).prop_map(|(bus, vid, pid)| DeviceInfo {
            bus,
            vid,
            pid,
        })),
        proptest::option::of(prop::collection::vec(any::<u8>(), 0..300)),
        proptest::option::of(
            ("[a-z0-9_]{1,10}", 1u32..4_000_000).prop_map(|(protocol, baud)| SerialHeader { protocol, baud }),
        ),
        prop::collection::vec(comment(), 0..3),
        prop::collection::vec((prop::sample::select(vec!['D', 'Q', 'X', 'Z']), text()), 0..3),
        prop::collection::vec(event(), 0..20),
    )
        .prop_map(|(name, phys, info, descriptor, serial, comments, others, events)| Recording {
            name,
            phys,
            info,
            descriptor,
            serial,
            comments,
            other_lines: others.into_iter().map(|(tag, text)| OtherLine { tag, text, line: 0 }).collect(),
            events,
        })
}

fn without_lines(mut r: Recording) -> Recording {
    for e in &mut r.events {
        e.line = 0;
    }
    for o in &mut r.other_lines {
        o.line = 0;
    }
    r
}

proptest! {
    #![proptest_config(config(512))]

    #[test]
    fn written_recordings_read_back_as_themselves(r in recording()) {
        let text = r.to_text();
        let back = Recording::parse(&text, "prop.hid").unwrap_or_else(|e| panic!("{e}\n{text}"));
        prop_assert_eq!(without_lines(back), r);
    }

    #[test]
    fn random_bytes_never_panic_and_errors_name_a_line(bytes in prop::collection::vec(any::<u8>(), 0..2000)) {
        if let Err(e) = Recording::from_bytes(&bytes, "junk.hid") {
            let lines = bytes.split(|&b| b == b'\n').count();
            let line = e.line().unwrap_or(0);
            prop_assert!(line >= 1 && line <= lines, "line {line} of {lines}: {e}");
            prop_assert!(e.to_string().starts_with(&format!("junk.hid:{line}: ")), "{e}");
        }
    }

    #[test]
    fn mutated_recordings_never_panic_and_errors_name_a_line(
        r in recording(),
        edits in prop::collection::vec((any::<prop::sample::Index>(), prop::sample::select(b" \n#:.0123456789abcdefxyzENRIP\r\t\xff".to_vec()), 0u8..3), 1..10),
    ) {
        let mut b = r.to_text().into_bytes();
        for (at, v, op) in edits {
            let i = at.index(b.len().max(1));
            match op {
                0 if i < b.len() => b[i] = v,
                1 => b.insert(i.min(b.len()), v),
                _ if i < b.len() => { b.remove(i); }
                _ => {}
            }
        }
        match Recording::from_bytes(&b, "mut.hid") {
            Ok(back) => {
                // Whatever it read is writable and reads back the same.
                let again = Recording::parse(&back.to_text(), "again.hid").unwrap_or_else(|e| panic!("{e}"));
                prop_assert_eq!(without_lines(again), without_lines(back));
            }
            Err(e) => {
                let lines = b.split(|&c| c == b'\n').count();
                let line = e.line().unwrap_or(0);
                prop_assert!(line >= 1 && line <= lines, "line {line} of {lines}: {e}");
            }
        }
    }
}
