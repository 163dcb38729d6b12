//! A descriptor summarised for people ([`DescriptorSummary`]): every report with its
//! fields and usages by name, and the multitouch layout the decoder found — what
//! `selvedge hid describe` prints.

use serde::Serialize;

use super::descriptor::{Field, ReportDescriptor, ReportKind};
use super::multitouch::{usage, MultitouchLayout, SlotLayout, TouchReportLayout};

/// Usages a field summary lists at most (array fields may name hundreds).
const MAX_USAGES: usize = 16;

/// The name of a usage the multitouch decoder knows (`tip_switch`, `x`, …), or its page
/// and id in hex (`0x000d:0x0030`).
pub fn usage_name(u: u32) -> String {
    let name = match u {
        usage::TIP_SWITCH => "tip_switch",
        usage::IN_RANGE => "in_range",
        usage::CONFIDENCE => "confidence",
        usage::CONTACT_ID => "contact_id",
        usage::CONTACT_COUNT => "contact_count",
        usage::SCAN_TIME => "scan_time",
        usage::TIP_PRESSURE => "tip_pressure",
        usage::WIDTH => "width",
        usage::HEIGHT => "height",
        usage::X => "x",
        usage::Y => "y",
        _ => return format!("0x{:04x}:0x{:04x}", u >> 16, u & 0xffff),
    };
    name.to_string()
}

/// Everything a descriptor declares, and the touch reports found in it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DescriptorSummary {
    /// Whether every report starts with its ID byte.
    pub report_ids: bool,
    /// Every (kind, id) report with its fields.
    pub reports: Vec<ReportSummary>,
    /// The multitouch input reports.
    pub multitouch: Vec<TouchSummary>,
    /// Problems tolerated while parsing.
    pub warnings: Vec<String>,
}

/// One report of a descriptor.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReportSummary {
    /// Input, output or feature.
    pub kind: ReportKind,
    /// Report ID (0 without IDs).
    pub id: u8,
    /// Bytes as sent, the ID byte included.
    pub bytes: Option<usize>,
    /// Its fields in order.
    pub fields: Vec<FieldSummary>,
}

/// One field of a report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FieldSummary {
    /// First bit (after the ID byte).
    pub bit_offset: u32,
    /// Bits per element.
    pub size: u32,
    /// Elements.
    pub count: u32,
    /// Padding.
    pub constant: bool,
    /// One value per usage (not an array of indices).
    pub variable: bool,
    /// Usage names, the first [`MAX_USAGES`].
    pub usages: Vec<String>,
    /// Logical range.
    pub logical: [i64; 2],
    /// Physical range.
    pub physical: [i64; 2],
    /// Unit code.
    pub unit: u32,
    /// Unit exponent, base 10.
    pub unit_exponent: i32,
}

/// One multitouch input report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TouchSummary {
    /// Report ID.
    pub report_id: u8,
    /// Bytes as sent.
    pub bytes: usize,
    /// `touch_screen` or `touch_pad`.
    pub application: &'static str,
    /// Contact slots per report.
    pub contact_slots: usize,
    /// Whether it carries a Contact Count.
    pub contact_count: bool,
    /// Whether it carries a Scan Time.
    pub scan_time: bool,
    /// The fields of the first slot, by name.
    pub slot_fields: Vec<&'static str>,
}

impl DescriptorSummary {
    /// The summary of `d`.
    pub fn of(d: &ReportDescriptor) -> Self {
        let reports = d
            .report_bits
            .keys()
            .map(|&(kind, id)| ReportSummary {
                kind,
                id,
                bytes: d.report_len(kind, id),
                fields: d.fields.iter().filter(|f| f.kind == kind && f.report_id == id).map(FieldSummary::of).collect(),
            })
            .collect();
        let layout = MultitouchLayout::from_descriptor(d);
        DescriptorSummary {
            report_ids: d.uses_report_ids,
            reports,
            multitouch: layout.reports.iter().map(TouchSummary::of).collect(),
            warnings: d.warnings.clone(),
        }
    }
}

impl FieldSummary {
    fn of(f: &Field) -> Self {
        FieldSummary {
            bit_offset: f.bit_offset,
            size: f.size,
            count: f.count,
            constant: f.is_constant(),
            variable: f.is_variable(),
            usages: f.usages.iter().take(MAX_USAGES).map(|&u| usage_name(u)).collect(),
            logical: [f.logical_min, f.logical_max],
            physical: [f.physical_min, f.physical_max],
            unit: f.unit,
            unit_exponent: f.unit_exponent,
        }
    }
}

impl TouchSummary {
    fn of(r: &TouchReportLayout) -> Self {
        TouchSummary {
            report_id: r.report_id,
            bytes: r.len,
            application: if r.application == usage::TOUCH_PAD { "touch_pad" } else { "touch_screen" },
            contact_slots: r.slots.len(),
            contact_count: r.contact_count.is_some(),
            scan_time: r.scan_time.is_some(),
            slot_fields: r.slots.first().map(SlotLayout::present).unwrap_or_default(),
        }
    }
}

impl SlotLayout {
    /// The names of the fields this slot carries, in a fixed order.
    pub fn present(&self) -> Vec<&'static str> {
        [
            ("tip", self.tip),
            ("in_range", self.in_range),
            ("confidence", self.confidence),
            ("id", self.id),
            ("x", self.x),
            ("y", self.y),
            ("pressure", self.pressure),
            ("width", self.width),
            ("height", self.height),
        ]
        .into_iter()
        .filter_map(|(name, f)| f.map(|_| name))
        .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Elan 04f3:0732 fixture: ten finger slots of tip, in range, id, x, y, width
    /// and height in one input report, usages named.
    #[test]
    fn summarises_a_real_touchscreen_descriptor() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/fixtures/hid/hid-tools/elan_04f3_0732.hid");
        let text = std::fs::read_to_string(path).expect("fixture");
        let line = text.lines().find(|l| l.starts_with("R: ")).expect("R: line");
        let bytes: Vec<u8> =
            line[3..].split_whitespace().skip(1).map(|h| u8::from_str_radix(h, 16).expect("hex")).collect();
        let d = ReportDescriptor::parse(&bytes).expect("descriptor");
        let s = DescriptorSummary::of(&d);
        assert_eq!(s.multitouch.len(), 1, "{:?}", s.multitouch);
        let t = &s.multitouch[0];
        assert_eq!((t.contact_slots, t.application, t.contact_count), (10, "touch_screen", true));
        assert_eq!(t.slot_fields, ["tip", "in_range", "id", "x", "y", "width", "height"]);
        let input = s.reports.iter().find(|r| r.kind == ReportKind::Input && r.id == t.report_id).expect("input");
        assert_eq!(input.bytes, Some(t.bytes));
        assert!(input.fields.iter().any(|f| f.usages.first().is_some_and(|u| u == "contact_id")));
        assert_eq!(usage_name(0x0009_0001), "0x0009:0x0001");
    }
}
