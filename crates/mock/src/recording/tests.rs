use super::*;

#[test]
fn parses_each_line_kind() {
    let text = "# hello\n# serial witmotion 9600\nN: Foo Bar\nP: usb-1/input0\nI: 18 2808 1015\n\
                R: 3 05 0d 09\nD: 0\n# decode\nE: 000001.000250 2 01 ff\n";
    let r = Recording::parse(text, "t.hid").unwrap();
    assert_eq!(r.comments, vec!["hello".to_string()]);
    assert_eq!(r.serial, Some(SerialHeader { protocol: "witmotion".into(), baud: 9600 }));
    assert_eq!(r.name.as_deref(), Some("Foo Bar"));
    assert_eq!(r.phys.as_deref(), Some("usb-1/input0"));
    assert_eq!(r.info, Some(DeviceInfo { bus: 0x18, vid: 0x2808, pid: 0x1015 }));
    assert_eq!(r.descriptor, Some(vec![0x05, 0x0d, 0x09]));
    assert_eq!(r.other_lines.len(), 1);
    assert_eq!((r.other_lines[0].tag, r.other_lines[0].text.as_str()), ('D', "0"));
    let e = &r.events[0];
    assert_eq!((e.sec, e.usec, e.line), (1, 250, 9));
    assert_eq!(e.bytes, vec![0x01, 0xff]);
    assert_eq!(e.comments, vec!["decode".to_string()]);
    assert_eq!(e.timestamp(), Timestamp(1_000_250_000));
    assert!((e.time_s() - 1.00025).abs() < 1e-12);
}

#[test]
fn short_fractions_are_decimal() {
    let r = Recording::parse("E: 3.5 0\nE: 0.000001 1 7\n", "t").unwrap();
    assert_eq!((r.events[0].sec, r.events[0].usec), (3, 500_000));
    assert!(r.events[0].bytes.is_empty());
    assert_eq!(r.events[1].usec, 1);
    assert!(r.to_text().contains("E: 000003.500000 0\n"));
}

#[test]
fn errors_name_line_and_field() {
    let cases: &[(&str, usize, &str)] = &[
        ("N: x\nE: 0.0 3 01 02\n", 2, "E: length"),
        ("E: 0.0 2 01 zz\n", 1, "E: byte 1"),
        ("E: 0.0 2 01 123\n", 1, "E: byte 1"),
        ("\n\nE: 0.1234567 0\n", 3, "E: time"),
        ("E: -1.0 0\n", 1, "E: time"),
        ("E: 1,0 0\n", 1, "E: time"),
        ("E:\n", 1, "E: time"),
        ("E: 1.0\n", 1, "E: length"),
        ("E: 1.0 +1 01\n", 1, "E: length"),
        ("R: 2 05\n", 1, "R: length"),
        ("R: x 05\n", 1, "R: length"),
        ("I: 3 046d\n", 1, "I:"),
        ("I: 3 1046d c52b\n", 1, "I: vid"),
        ("I: 3 046d +c5\n", 1, "I: pid"),
        ("# ok\nhello\n", 2, "line"),
        ("e: 0.0 0\n", 1, "line"),
        ("# serial witmotion fast\n", 1, "# serial baud"),
        ("N: a\nN: b\n", 2, "N:"),
        ("R: 0\nR: 0\n", 2, "R:"),
        ("# serial a 1\n# serial b 2\n", 2, "# serial"),
    ];
    for &(text, line, field) in cases {
        let err = Recording::parse(text, "bad.hid").unwrap_err();
        assert_eq!(err.line(), Some(line), "{text:?}: {err}");
        let msg = err.to_string();
        assert!(msg.starts_with(&format!("bad.hid:{line}: {field}: ")), "{text:?}: {msg}");
    }
}

#[test]
fn serial_like_comments_stay_comments() {
    let r = Recording::parse("# serial port at 9600 baud\n# serial\n", "t").unwrap();
    assert_eq!(r.serial, None);
    assert_eq!(r.comments.len(), 2);
}

#[test]
fn writes_hid_recorder_style() {
    let mut r = Recording {
        name: Some("Dev".into()),
        info: Some(DeviceInfo { bus: 3, vid: 0x46d, pid: 0xc52b }),
        descriptor: Some(vec![5, 1]),
        ..Recording::default()
    };
    let mut e = RecordedEvent::from_micros(12_000_345, vec![0xab, 0]);
    e.comments.push("ReportID: 1".into());
    r.events.push(e);
    assert_eq!(r.to_text(), "N: Dev\nI: 3 046d c52b\nR: 2 05 01\n# ReportID: 1\nE: 000012.000345 2 ab 00\n");
}

#[test]
fn new_carries_microseconds() {
    let e = RecordedEvent::new(1, 2_500_000, vec![]);
    assert_eq!((e.sec, e.usec), (3, 500_000));
    assert_eq!(RecordedEvent::new(u64::MAX, 0, vec![]).timestamp(), Timestamp(u64::MAX));
}

#[test]
fn lines_iterator_reports_line_numbers() {
    let lines: Vec<_> = RecordingLines::new(&b"# a\r\n\r\nE: 0.0 0\r\nbad\n"[..], "s").collect();
    assert_eq!(lines.len(), 4);
    assert!(matches!(lines[0], Ok((1, RecordingLine::Comment(ref c))) if c == "a"));
    assert!(matches!(lines[1], Ok((2, RecordingLine::Blank))));
    assert!(matches!(lines[2], Ok((3, RecordingLine::Event(_)))));
    assert!(matches!(lines[3], Err(ref e) if e.line() == Some(4)));
}

#[test]
fn non_utf8_names_are_replaced_not_fatal() {
    let r = Recording::from_bytes(b"N: caf\xe9\n", "t").unwrap();
    assert_eq!(r.name.as_deref(), Some("caf\u{fffd}"));
}
