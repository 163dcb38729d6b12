//! Descriptors built by hand for the corner cases, and garbage that must not panic.

use super::descriptor::extract_bits;
use super::*;

/// A touch-screen descriptor with `slots` finger collections in report `id`:
/// tip (1 bit) + 7 padding bits, contact id (8 bits), X and Y (12 bits each, so they span
/// bytes), optional pressure (signed 10 bits, −512..511), then contact count and
/// optional scan time.
fn touch_descriptor(id: u8, slots: usize, pressure: bool, scan_time: bool) -> Vec<u8> {
    let mut d = vec![0x05, 0x0d, 0x09, 0x04, 0xa1, 0x01, 0x85, id];
    for _ in 0..slots {
        d.extend([0x09, 0x22, 0xa1, 0x02]);
        d.extend([0x09, 0x42, 0x15, 0x00, 0x25, 0x01, 0x75, 0x01, 0x95, 0x01, 0x81, 0x02]);
        d.extend([0x75, 0x07, 0x81, 0x03]);
        d.extend([0x09, 0x51, 0x25, 0x7f, 0x75, 0x08, 0x81, 0x02]);
        d.extend([0xa4]); // push
        d.extend([0x05, 0x01, 0x09, 0x30, 0x09, 0x31, 0x26, 0xff, 0x0f, 0x75, 0x0c, 0x95, 0x02, 0x81, 0x02]);
        d.extend([0xb4]); // pop: back to the digitizer page, size 8, count 1
        if pressure {
            d.extend([0x09, 0x30, 0x16, 0x00, 0xfe, 0x26, 0xff, 0x01, 0x75, 0x0a, 0x81, 0x02]);
            d.extend([0x75, 0x06, 0x81, 0x03]);
        }
        d.push(0xc0);
    }
    d.extend([0x09, 0x54, 0x15, 0x00, 0x25, 0x0a, 0x75, 0x08, 0x95, 0x01, 0x81, 0x02]);
    if scan_time {
        d.extend([0x55, 0x0c, 0x66, 0x01, 0x10, 0x09, 0x56, 0x27, 0xff, 0xff, 0x00, 0x00, 0x75, 0x10, 0x81, 0x02]);
    }
    d.push(0xc0);
    d
}

#[test]
fn fields_spanning_bytes_signed_ranges_and_optional_fields() {
    let desc = ReportDescriptor::parse(&touch_descriptor(3, 2, true, true)).unwrap_or_else(|e| panic!("{e}"));
    assert!(desc.warnings.is_empty(), "{:?}", desc.warnings);
    let m = MultitouchLayout::from_descriptor(&desc);
    let r = m.report(3).unwrap_or_else(|| panic!("no report 3"));
    // Per slot 1 + 7 + 8 + 24 + 10 + 6 = 56 bits; + 8 + 16 = 136 bits = 17 bytes + ID.
    assert_eq!(r.len, 18);
    assert_eq!(r.slots.len(), 2);
    let scan = desc.fields.iter().find(|f| f.usages.contains(&multitouch::usage::SCAN_TIME));
    assert_eq!(scan.map(|f| (f.unit_exponent, f.unit, f.logical_max)), Some((-4, 0x1001, 65535)));
    // Slot 0: tip 1, id 7, X 0xabc, Y 0x123, pressure −3; slot 1: tip 0, id 9, X 5, Y 4095, pressure 511.
    let mut bits = BitWriter::default();
    for (tip, id, x, y, p) in [(1u64, 7u64, 0xabcu64, 0x123u64, -3i64), (0, 9, 5, 4095, 511)] {
        bits.put(tip, 1);
        bits.put(0, 7);
        bits.put(id, 8);
        bits.put(x, 12);
        bits.put(y, 12);
        bits.put((p as u64) & 0x3ff, 10);
        bits.put(0, 6);
    }
    bits.put(2, 8);
    bits.put(0xfffe, 16);
    let mut report = vec![3u8];
    report.extend(bits.bytes);
    let t = m.decode(&report).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((t.contact_count, t.scan_time), (Some(2), Some(0xfffe)));
    let c0 = t.contacts[0];
    assert_eq!((c0.tip, c0.id, c0.x, c0.y, c0.pressure), (Some(1), Some(7), Some(0xabc), Some(0x123), Some(-3)));
    let c1 = t.contacts[1];
    assert_eq!((c1.tip, c1.id, c1.x, c1.y, c1.pressure), (Some(0), Some(9), Some(5), Some(4095), Some(511)));
    assert_eq!(c0.width, None);
    // Too short and unknown IDs are errors, not panics.
    assert!(matches!(m.decode(&report[..10]), Err(DecodeError::Short { .. })));
    assert!(matches!(m.decode(&[9, 0, 0]), Err(DecodeError::UnknownReport(9))));
    assert!(matches!(m.decode(&[]), Err(DecodeError::Empty)));
}

#[test]
fn missing_pressure_and_scan_time_are_absent_and_several_ids_coexist() {
    let mut d = touch_descriptor(1, 1, false, false);
    d.extend(touch_descriptor(2, 3, true, true));
    let desc = ReportDescriptor::parse(&d).unwrap_or_else(|e| panic!("{e}"));
    let m = MultitouchLayout::from_descriptor(&desc);
    assert_eq!(m.reports.len(), 2);
    let r1 = m.report(1).unwrap_or_else(|| panic!("report 1"));
    assert!(r1.scan_time.is_none() && r1.slots[0].pressure.is_none());
    assert_eq!(m.report(2).map(|r| r.slots.len()), Some(3));
    let t = m.decode(&[1, 1, 4, 0x21, 0x43, 0x65, 1]).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((t.contacts[0].x, t.contacts[0].y, t.scan_time), (Some(0x321), Some(0x654), None));
}

#[test]
fn structural_errors_name_the_byte_offset() {
    let e = ReportDescriptor::parse(&[0x05, 0x0d, 0xb4]).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("byte 2") && e.contains("Pop"), "{e}");
    let e = ReportDescriptor::parse(&[0x05, 0x0d, 0x26, 0xff]).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("byte 2") && e.contains("needs 2"), "{e}");
    let e = ReportDescriptor::parse(&[0xc0]).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("End Collection"), "{e}");
    // 0xffff × 0xffff bits cannot fit a report.
    let e = ReportDescriptor::parse(&[0x76, 0xff, 0xff, 0x96, 0xff, 0xff, 0x81, 0x02]).err().map(|e| e.to_string());
    assert!(e.unwrap_or_default().contains("larger than a report"));
    assert!(extract_bits(&[0xff], 4, 8).is_none() && extract_bits(&[0xff], 0, 0).is_none());
}

#[test]
fn random_bytes_never_panic() {
    // Deterministic xorshift; descriptors of random bytes, mutated real descriptors and
    // random reports against a real layout.
    let mut s = 0x9e3779b97f4a7c15u64;
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    };
    let base = touch_descriptor(4, 2, true, true);
    let desc = ReportDescriptor::parse(&base).unwrap_or_else(|e| panic!("{e}"));
    let m = MultitouchLayout::from_descriptor(&desc);
    for round in 0..20_000 {
        let len = (next() % 96) as usize;
        let bytes: Vec<u8> = if round % 2 == 0 {
            (0..len).map(|_| next() as u8).collect()
        } else {
            let mut b = base.clone();
            for _ in 0..1 + next() % 4 {
                let i = (next() as usize) % b.len();
                b[i] = next() as u8;
            }
            b.truncate((next() as usize) % (b.len() + 1));
            b
        };
        if let Ok(d) = ReportDescriptor::parse(&bytes) {
            let mm = MultitouchLayout::from_descriptor(&d);
            let report: Vec<u8> = (0..(next() % 40) as usize).map(|_| next() as u8).collect();
            let _ = mm.decode(&report);
        }
        let report: Vec<u8> = (0..(next() % 40) as usize).map(|_| next() as u8).collect();
        let _ = m.decode(&report);
    }
}

#[derive(Default)]
struct BitWriter {
    bytes: Vec<u8>,
    bit: usize,
}

impl BitWriter {
    fn put(&mut self, v: u64, n: usize) {
        for k in 0..n {
            if self.bit / 8 >= self.bytes.len() {
                self.bytes.push(0);
            }
            if (v >> k) & 1 == 1 {
                let i = self.bit / 8;
                self.bytes[i] |= 1 << (self.bit % 8);
            }
            self.bit += 1;
        }
    }
}
