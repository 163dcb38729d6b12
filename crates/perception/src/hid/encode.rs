//! The inverse of [`MultitouchLayout::decode`]: logical values written into the bit fields
//! of a multitouch input report, as a device would send it. The mock devices use it to
//! turn scripted gestures into reports for any real descriptor, and tests use it to check
//! the decoder field by field.
//!
//! Rules: the report ID byte comes first when the descriptor uses IDs; elements are
//! written little-endian bit by bit as HID 1.11 §5.8 specifies; signed fields (negative
//! logical minimum) hold two's complement in their size; a value outside what the field
//! can carry (its logical range, intersected with what its bits hold) is an error naming
//! the report, slot and usage; absent values (`None`) and everything the layout does not
//! name (padding, buttons, a second copy of X) are written as zero bits.

use super::descriptor::insert_bits;
use super::multitouch::{ContactValues, ElementRef, MultitouchLayout, SlotLayout, TouchReport};

/// Why a report could not be encoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    /// No multitouch input report with this ID.
    #[error("report ID {0} is not a multitouch input report of this descriptor")]
    UnknownReport(u8),
    /// More contacts than the report has slots.
    #[error("report {id}: {given} contacts given, the report has {slots} slots")]
    TooManyContacts {
        /// Report ID.
        id: u8,
        /// Contacts given.
        given: usize,
        /// Slots in the report.
        slots: usize,
    },
    /// A value was given for a field the report does not have.
    #[error("report {id}: {}: the report has no such field", element_name(*.slot, .usage))]
    Absent {
        /// Report ID.
        id: u8,
        /// Contact slot (`None` for report-wide fields such as the contact count).
        slot: Option<usize>,
        /// Usage name (`x`, `contact_count`, ...).
        usage: &'static str,
    },
    /// A value outside what the field can carry.
    #[error("report {id}: {}: {value} is outside {min}..={max}", element_name(*.slot, .usage))]
    OutOfRange {
        /// Report ID.
        id: u8,
        /// Contact slot (`None` for report-wide fields).
        slot: Option<usize>,
        /// Usage name.
        usage: &'static str,
        /// The value given.
        value: i64,
        /// Smallest value the field carries.
        min: i64,
        /// Largest value the field carries.
        max: i64,
    },
    /// The field can carry no value at all (an empty logical range, or elements of 0 or
    /// more than 64 bits).
    #[error("report {id}: {}: the field can carry no value (logical {min}..={max}, {size} bits)", element_name(*.slot, .usage))]
    Unencodable {
        /// Report ID.
        id: u8,
        /// Contact slot (`None` for report-wide fields).
        slot: Option<usize>,
        /// Usage name.
        usage: &'static str,
        /// Logical minimum.
        min: i64,
        /// Logical maximum.
        max: i64,
        /// Bits per element.
        size: u32,
    },
}

/// Which values [`MultitouchLayout::encode_with`] accepts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RangeCheck {
    /// The field's logical range (intersected with what its bits hold): what a
    /// conforming device sends.
    #[default]
    Logical,
    /// Anything the field's bits hold, read as the decoder reads them (signed when the
    /// logical minimum is negative): what real firmware sometimes sends, e.g. Contact IDs
    /// past a sloppy Logical Maximum (the Steam Deck declares 0..=1 and sends 15).
    Bits,
}

fn element_name(slot: Option<usize>, usage: &str) -> String {
    match slot {
        Some(s) => format!("slot {s} {usage}"),
        None => usage.to_string(),
    }
}

/// The range of values that `size` bits hold, signed or not.
fn bits_range(size: u32, signed: bool) -> Option<(i64, i64)> {
    match (size, signed) {
        (0, _) | (65.., _) => None,
        (64, true) => Some((i64::MIN, i64::MAX)),
        (63.., false) => Some((0, i64::MAX)),
        (s, true) => Some((-(1i64 << (s - 1)), (1i64 << (s - 1)) - 1)),
        (s, false) => Some((0, (1i64 << s) - 1)),
    }
}

impl MultitouchLayout {
    /// The values element `e` can carry: its field's logical range intersected with what
    /// its bits hold (`None` when that is empty, or `e` is not an element of this layout).
    /// Generators scale positions into this range.
    pub fn element_range(&self, e: ElementRef) -> Option<(i64, i64)> {
        let f = self.fields.get(e.field)?;
        if e.element >= f.count {
            return None;
        }
        let (lo, hi) = bits_range(f.size, f.is_signed())?;
        let (min, max) = (f.logical_min.max(lo), f.logical_max.min(hi));
        (min <= max).then_some((min, max))
    }

    /// The values element `e`'s bits hold, read as the decoder reads them, whatever its
    /// logical range says (`None` for elements of 0 or more than 64 bits).
    pub fn element_bits_range(&self, e: ElementRef) -> Option<(i64, i64)> {
        let f = self.fields.get(e.field)?;
        if e.element >= f.count {
            return None;
        }
        bits_range(f.size, f.is_signed())
    }

    /// Encodes `report` as sent (ID byte first when the descriptor uses IDs): the inverse
    /// of [`MultitouchLayout::decode`] for every value the layout names. Contacts fill
    /// the slots in order; slots without a contact are zero. Values must lie in their
    /// field's logical range ([`RangeCheck::Logical`]).
    pub fn encode(&self, report: &TouchReport) -> Result<Vec<u8>, EncodeError> {
        self.encode_with(report, RangeCheck::Logical)
    }

    /// [`MultitouchLayout::encode`] with a choice of range check.
    pub fn encode_with(&self, report: &TouchReport, check: RangeCheck) -> Result<Vec<u8>, EncodeError> {
        let id = report.report_id;
        let layout = self.report(id).ok_or(EncodeError::UnknownReport(id))?;
        if report.contacts.len() > layout.slots.len() {
            return Err(EncodeError::TooManyContacts { id, given: report.contacts.len(), slots: layout.slots.len() });
        }
        let skip = usize::from(self.uses_report_ids);
        let mut out = vec![0u8; layout.len.max(skip)];
        if self.uses_report_ids {
            out[0] = id;
        }
        let body = &mut out[skip..];
        self.put(body, (id, None, check), "contact_count", layout.contact_count, report.contact_count)?;
        self.put(body, (id, None, check), "scan_time", layout.scan_time, report.scan_time)?;
        for (i, (slot, c)) in layout.slots.iter().zip(&report.contacts).enumerate() {
            for (usage, er, v) in slot_values(slot, c) {
                self.put(body, (id, Some(i), check), usage, er, v)?;
            }
        }
        Ok(out)
    }

    fn put(
        &self,
        body: &mut [u8],
        (id, slot, check): (u8, Option<usize>, RangeCheck),
        usage: &'static str,
        er: Option<ElementRef>,
        value: Option<i64>,
    ) -> Result<(), EncodeError> {
        let Some(value) = value else { return Ok(()) };
        let er = er.ok_or(EncodeError::Absent { id, slot, usage })?;
        let f = self.fields.get(er.field).ok_or(EncodeError::Absent { id, slot, usage })?;
        let unencodable =
            || EncodeError::Unencodable { id, slot, usage, min: f.logical_min, max: f.logical_max, size: f.size };
        let range = match check {
            RangeCheck::Logical => self.element_range(er),
            RangeCheck::Bits => self.element_bits_range(er),
        };
        let (min, max) = range.ok_or_else(unencodable)?;
        if !(min..=max).contains(&value) {
            return Err(EncodeError::OutOfRange { id, slot, usage, value, min, max });
        }
        let mask = if f.size >= 64 { u64::MAX } else { (1u64 << f.size) - 1 };
        let start = er.element.checked_mul(f.size).and_then(|o| o.checked_add(f.bit_offset)).ok_or_else(unencodable)?;
        insert_bits(body, start, f.size, value as u64 & mask).ok_or_else(unencodable)
    }
}

/// A slot's (usage name, element, value) triples, in the order the decoder reads them.
fn slot_values(s: &SlotLayout, c: &ContactValues) -> [(&'static str, Option<ElementRef>, Option<i64>); 9] {
    [
        ("tip", s.tip, c.tip),
        ("in_range", s.in_range, c.in_range),
        ("confidence", s.confidence, c.confidence),
        ("id", s.id, c.id),
        ("x", s.x, c.x),
        ("y", s.y, c.y),
        ("pressure", s.pressure, c.pressure),
        ("width", s.width, c.width),
        ("height", s.height, c.height),
    ]
}

#[cfg(test)]
mod tests {
    use super::super::ReportDescriptor;
    use super::*;

    const FIXTURES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/fixtures/hid");

    /// The bytes of a hid-recorder file's `R:` line (and of each `E:` line).
    fn read_hid(path: &std::path::Path) -> (Vec<u8>, Vec<Vec<u8>>) {
        let text = std::fs::read_to_string(path)
            .unwrap_or_else(|e| panic!("{}: {e} (the shared fixtures must sit beside the checkout)", path.display()));
        let hex = |rest: &str, skip: usize| -> Vec<u8> {
            rest.split_whitespace()
                .skip(skip)
                .map(|b| u8::from_str_radix(b, 16).unwrap_or_else(|e| panic!("{}: {b}: {e}", path.display())))
                .collect()
        };
        let mut desc = Vec::new();
        let mut events = Vec::new();
        for line in text.lines() {
            if let Some(r) = line.strip_prefix("R:") {
                desc = hex(r, 1);
            } else if let Some(e) = line.strip_prefix("E:") {
                events.push(hex(e, 2));
            }
        }
        (desc, events)
    }

    fn fixture_descriptors() -> Vec<(String, Vec<u8>)> {
        let dir = std::path::Path::new(FIXTURES).join("hid-tools");
        let rd = std::fs::read_dir(&dir)
            .unwrap_or_else(|e| panic!("{}: {e} (the shared fixtures must sit beside the checkout)", dir.display()));
        let mut out: Vec<(String, Vec<u8>)> = rd
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "hid"))
            .map(|p| (p.display().to_string(), read_hid(&p).0))
            .collect();
        out.sort();
        out
    }

    struct XorShift(u64);
    impl XorShift {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            self.0
        }
        /// Uniform in min..=max, with the ends drawn often (they are where bugs live).
        fn in_range(&mut self, (min, max): (i64, i64)) -> i64 {
            match self.next() % 8 {
                0 => min,
                1 => max,
                _ => {
                    let span = (max as i128 - min as i128 + 1) as u128;
                    (min as i128 + (self.next() as u128 % span) as i128) as i64
                }
            }
        }
    }

    #[test]
    fn every_fixture_descriptor_round_trips_random_in_range_values() {
        let all = fixture_descriptors();
        assert_eq!(all.len(), 100, "expected the 100 hid-tools descriptors");
        let mut rng = XorShift(0x853c_49e6_748f_ea9b);
        let mut reports_checked = 0;
        for (name, bytes) in &all {
            let d = ReportDescriptor::parse(bytes).unwrap_or_else(|e| panic!("{name}: {e}"));
            let m = MultitouchLayout::from_descriptor(&d);
            assert!(!m.reports.is_empty(), "{name}: no multitouch report");
            for r in &m.reports {
                for _ in 0..25 {
                    let mut pick = |e: Option<ElementRef>| {
                        e.map(|e| {
                            let range = m.element_range(e).unwrap_or_else(|| panic!("{name}: {e:?} has no range"));
                            rng.in_range(range)
                        })
                    };
                    let report = TouchReport {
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
                    };
                    let bytes = m.encode(&report).unwrap_or_else(|e| panic!("{name}: {e}"));
                    assert_eq!(bytes.len(), r.len, "{name}: report {}", r.report_id);
                    let back = m.decode(&bytes).unwrap_or_else(|e| panic!("{name}: {e}"));
                    assert_eq!(back, report, "{name}: report {}", r.report_id);
                    reports_checked += 1;
                }
            }
        }
        assert!(reports_checked >= 2500);
    }

    #[test]
    fn real_reports_re_encode_to_the_same_bytes() {
        // The Synaptics events decode with the ce08 descriptor (fixtures README); their
        // non-layout bits (buttons, padding) are zero, so encoding the decoded values must
        // give back exactly the bytes the device sent.
        let (desc, _) = read_hid(&std::path::Path::new(FIXTURES).join("hid-tools/synaptics_06cb_ce08.hid"));
        let (_, events) = read_hid(
            &std::path::Path::new(FIXTURES).join("recordings/lenovo-legion5_synaptics-touchpad_06cb_7f28.events.hid"),
        );
        let m = MultitouchLayout::from_descriptor(&ReportDescriptor::parse(&desc).unwrap_or_else(|e| panic!("{e}")));
        assert_eq!(events.len(), 5);
        for e in &events {
            let t = m.decode(e).unwrap_or_else(|err| panic!("{err}"));
            assert_eq!(&m.encode(&t).unwrap_or_else(|err| panic!("{err}")), e);
        }
    }

    #[test]
    fn signed_values_are_twos_complement_and_errors_name_slot_and_usage() {
        // One slot: tip (1 bit) + 7 pad, id 8 bits, X signed 12 bits −2048..2047 spanning
        // bytes, Y 4 bits 0..15; then contact count (8 bits, 0..5).
        let desc = [
            0x05, 0x0d, 0x09, 0x04, 0xa1, 0x01, 0x85, 0x02, 0x09, 0x22, 0xa1, 0x02, // app, id 2, finger
            0x09, 0x42, 0x15, 0x00, 0x25, 0x01, 0x75, 0x01, 0x95, 0x01, 0x81, 0x02, // tip
            0x75, 0x07, 0x81, 0x03, // padding
            0x09, 0x51, 0x25, 0x7f, 0x75, 0x08, 0x81, 0x02, // contact id 0..127
            0x05, 0x01, 0x09, 0x30, 0x16, 0x00, 0xf8, 0x26, 0xff, 0x07, 0x75, 0x0c, 0x81, 0x02, // X
            0x09, 0x31, 0x15, 0x00, 0x25, 0x0f, 0x75, 0x04, 0x81, 0x02, // Y
            0xc0, 0x05, 0x0d, 0x09, 0x54, 0x25, 0x05, 0x75, 0x08, 0x81, 0x02, 0xc0,
        ];
        let m = MultitouchLayout::from_descriptor(&ReportDescriptor::parse(&desc).unwrap_or_else(|e| panic!("{e}")));
        let contact = ContactValues { tip: Some(1), id: Some(9), x: Some(-3), y: Some(15), ..Default::default() };
        let mut t = TouchReport { report_id: 2, contact_count: Some(1), scan_time: None, contacts: vec![contact] };
        // X = −3 = 0xffd in 12 bits: low byte 0xfd, then 0xf in the next low nibble; Y 0xf above it.
        assert_eq!(m.encode(&t), Ok(vec![2, 0x01, 9, 0xfd, 0xff, 1]));
        assert_eq!(m.decode(&[2, 0x01, 9, 0xfd, 0xff, 1]).map(|d| d == t), Ok(true));
        t.contacts[0].x = Some(2048);
        let e = m.encode(&t).err().map(|e| e.to_string()).unwrap_or_default();
        assert_eq!(e, "report 2: slot 0 x: 2048 is outside -2048..=2047");
        t.contacts[0].x = Some(0);
        t.contact_count = Some(6);
        let e = m.encode(&t).err().map(|e| e.to_string()).unwrap_or_default();
        assert_eq!(e, "report 2: contact_count: 6 is outside 0..=5");
        t.contact_count = None;
        t.scan_time = Some(1);
        assert!(matches!(m.encode(&t), Err(EncodeError::Absent { usage: "scan_time", slot: None, .. })));
        t.scan_time = None;
        t.contacts[0].pressure = Some(1);
        let e = m.encode(&t).err().map(|e| e.to_string()).unwrap_or_default();
        assert_eq!(e, "report 2: slot 0 pressure: the report has no such field");
        t.contacts[0].pressure = None;
        t.contacts.push(ContactValues::default());
        assert!(matches!(m.encode(&t), Err(EncodeError::TooManyContacts { given: 2, slots: 1, .. })));
        t.report_id = 3;
        assert_eq!(m.encode(&t), Err(EncodeError::UnknownReport(3)));
        // Contact ID 200 is past the logical maximum (127) but fits its 8 bits: only the
        // bits check takes it, and it decodes back.
        t.report_id = 2;
        t.contacts.pop();
        t.contacts[0].id = Some(200);
        assert!(matches!(m.encode(&t), Err(EncodeError::OutOfRange { usage: "id", max: 127, .. })));
        let b = m.encode_with(&t, RangeCheck::Bits).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(m.decode(&b).map(|d| d.contacts[0].id), Ok(Some(200)));
        t.contacts[0].id = Some(256);
        assert!(matches!(m.encode_with(&t, RangeCheck::Bits), Err(EncodeError::OutOfRange { max: 255, .. })));
        // Absent values are zero bits: an all-None report is the ID and zeros.
        let empty = TouchReport { report_id: 2, contact_count: None, scan_time: None, contacts: vec![] };
        assert_eq!(m.encode(&empty), Ok(vec![2, 0, 0, 0, 0, 0]));
    }

    #[test]
    fn bits_ranges() {
        assert_eq!(bits_range(1, false), Some((0, 1)));
        assert_eq!(bits_range(12, true), Some((-2048, 2047)));
        assert_eq!(bits_range(64, false), Some((0, i64::MAX)));
        assert_eq!(bits_range(64, true), Some((i64::MIN, i64::MAX)));
        assert_eq!(bits_range(0, false), None);
        assert_eq!(bits_range(65, true), None);
    }
}
