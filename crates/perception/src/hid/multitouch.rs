//! Multitouch digitizers (HID usage page 0x0D, Windows-8 precision touch): which fields of
//! an input report are the contact count, the scan time and each contact slot's tip
//! switch, ID, X, Y, pressure, width, height and confidence, found from the parsed
//! descriptor alone, and the decoding of a report into logical values as sent.

use super::descriptor::{Field, ReportDescriptor, ReportKind};

/// Digitizer page usages (HID Usage Tables, page 0x0D) and the generic-desktop axes.
pub mod usage {
    /// Touch Screen application.
    pub const TOUCH_SCREEN: u32 = 0x000D_0004;
    /// Touch Pad application.
    pub const TOUCH_PAD: u32 = 0x000D_0005;
    /// Finger logical collection.
    pub const FINGER: u32 = 0x000D_0022;
    /// Tip Pressure.
    pub const TIP_PRESSURE: u32 = 0x000D_0030;
    /// In Range.
    pub const IN_RANGE: u32 = 0x000D_0032;
    /// Tip Switch.
    pub const TIP_SWITCH: u32 = 0x000D_0042;
    /// Confidence.
    pub const CONFIDENCE: u32 = 0x000D_0047;
    /// Width.
    pub const WIDTH: u32 = 0x000D_0048;
    /// Height.
    pub const HEIGHT: u32 = 0x000D_0049;
    /// Contact Identifier.
    pub const CONTACT_ID: u32 = 0x000D_0051;
    /// Contact Count.
    pub const CONTACT_COUNT: u32 = 0x000D_0054;
    /// Scan Time.
    pub const SCAN_TIME: u32 = 0x000D_0056;
    /// Generic Desktop X.
    pub const X: u32 = 0x0001_0030;
    /// Generic Desktop Y.
    pub const Y: u32 = 0x0001_0031;
}

/// One element of one field.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct ElementRef {
    /// Index into [`ReportDescriptor::fields`].
    pub field: usize,
    /// Element within the field.
    pub element: u32,
}

/// Where one contact slot's values sit in the report.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct SlotLayout {
    /// Tip Switch.
    pub tip: Option<ElementRef>,
    /// In Range.
    pub in_range: Option<ElementRef>,
    /// Confidence.
    pub confidence: Option<ElementRef>,
    /// Contact Identifier.
    pub id: Option<ElementRef>,
    /// X.
    pub x: Option<ElementRef>,
    /// Y.
    pub y: Option<ElementRef>,
    /// Tip Pressure.
    pub pressure: Option<ElementRef>,
    /// Width.
    pub width: Option<ElementRef>,
    /// Height.
    pub height: Option<ElementRef>,
}

impl SlotLayout {
    fn slot_mut(&mut self, usage: u32) -> Option<&mut Option<ElementRef>> {
        Some(match usage {
            usage::TIP_SWITCH => &mut self.tip,
            usage::IN_RANGE => &mut self.in_range,
            usage::CONFIDENCE => &mut self.confidence,
            usage::CONTACT_ID => &mut self.id,
            usage::X => &mut self.x,
            usage::Y => &mut self.y,
            usage::TIP_PRESSURE => &mut self.pressure,
            usage::WIDTH => &mut self.width,
            usage::HEIGHT => &mut self.height,
            _ => return None,
        })
    }
}

/// The multitouch layout of one input report.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TouchReportLayout {
    /// Report ID (0 without IDs).
    pub report_id: u8,
    /// Bytes as sent, including the ID byte when IDs are used.
    pub len: usize,
    /// Application usage (touch screen or touch pad).
    pub application: u32,
    /// Contact Count.
    pub contact_count: Option<ElementRef>,
    /// Scan Time.
    pub scan_time: Option<ElementRef>,
    /// Contact slots in report order.
    pub slots: Vec<SlotLayout>,
}

/// Logical values of one contact slot as sent (`None`: the report has no such field).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct ContactValues {
    /// Contact Identifier.
    pub id: Option<i64>,
    /// Tip Switch.
    pub tip: Option<i64>,
    /// X.
    pub x: Option<i64>,
    /// Y.
    pub y: Option<i64>,
    /// Tip Pressure.
    pub pressure: Option<i64>,
    /// Width.
    pub width: Option<i64>,
    /// Height.
    pub height: Option<i64>,
    /// Confidence.
    pub confidence: Option<i64>,
    /// In Range.
    pub in_range: Option<i64>,
}

/// One decoded touch report.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct TouchReport {
    /// Report ID.
    pub report_id: u8,
    /// Contact Count (in hybrid mode, only the first report of a frame carries it).
    pub contact_count: Option<i64>,
    /// Scan Time (device ticks, 100 µs per HID spec, wraps at the field's maximum).
    pub scan_time: Option<i64>,
    /// Every slot of the report, as sent.
    pub contacts: Vec<ContactValues>,
}

/// Why a report could not be decoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The report is empty.
    #[error("empty report")]
    Empty,
    /// No multitouch layout for this report ID.
    #[error("report ID {0} is not a multitouch input report of this descriptor")]
    UnknownReport(u8),
    /// Shorter than the layout needs.
    #[error("report {id} is {got} bytes, its layout needs {need}")]
    Short {
        /// Report ID.
        id: u8,
        /// Bytes received.
        got: usize,
        /// Bytes needed.
        need: usize,
    },
}

/// All multitouch input reports of a descriptor.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct MultitouchLayout {
    /// Whether report IDs prefix reports.
    pub uses_report_ids: bool,
    /// One layout per multitouch input report.
    pub reports: Vec<TouchReportLayout>,
    /// The descriptor's fields, which the [`ElementRef`]s index.
    #[serde(skip)]
    pub(crate) fields: Vec<Field>,
}

impl MultitouchLayout {
    /// The multitouch input reports of `desc`: input fields inside a touch screen or touch
    /// pad application that carry contact usages. Slots are the finger collections, in
    /// which the first element of each usage counts (or, in descriptors without them,
    /// runs in which no contact usage repeats).
    pub fn from_descriptor(desc: &ReportDescriptor) -> Self {
        let mut reports: Vec<TouchReportLayout> = Vec::new();
        for (fi, f) in desc.fields.iter().enumerate() {
            if f.kind != ReportKind::Input || f.is_constant() || !f.is_variable() {
                continue;
            }
            let Some(app) = desc.application(f.collection).map(|a| desc.collections[a].usage) else { continue };
            if app != usage::TOUCH_SCREEN && app != usage::TOUCH_PAD {
                continue;
            }
            let idx = match reports.iter().position(|r| r.report_id == f.report_id) {
                Some(i) => i,
                None => {
                    reports.push(TouchReportLayout {
                        report_id: f.report_id,
                        len: desc.report_len(ReportKind::Input, f.report_id).unwrap_or(0),
                        application: app,
                        contact_count: None,
                        scan_time: None,
                        slots: Vec::new(),
                    });
                    reports.len() - 1
                }
            };
            let r = &mut reports[idx];
            for e in 0..f.count {
                let Some(u) = f.usage(e as usize) else { continue };
                let er = ElementRef { field: fi, element: e };
                match u {
                    usage::CONTACT_COUNT => {
                        r.contact_count.get_or_insert(er);
                    }
                    usage::SCAN_TIME => {
                        r.scan_time.get_or_insert(er);
                    }
                    _ => {
                        let finger = contact_collection(desc, f.collection);
                        // A new slot when the contact collection changes; without contact
                        // collections, when the current slot already has this usage.
                        // Within one collection the first element of a usage wins: the
                        // HID spec repeats a main item's last usage over its remaining
                        // elements (Elan's X and Y with Report Count 2), and Linux's
                        // hid-multitouch keeps the first.
                        let new_slot = match r.slots.last_mut() {
                            None => true,
                            Some(last) => match (finger, slot_collection(desc, last)) {
                                (Some(a), Some(b)) => a != b,
                                _ => last.slot_mut(u).is_some_and(|s| s.is_some()),
                            },
                        };
                        let mut fresh = SlotLayout::default();
                        if fresh.slot_mut(u).is_none() {
                            continue;
                        }
                        if new_slot {
                            r.slots.push(std::mem::take(&mut fresh));
                        }
                        if let Some(slot) = r.slots.last_mut().and_then(|s| s.slot_mut(u)) {
                            slot.get_or_insert(er);
                        }
                    }
                }
            }
        }
        reports.retain(|r| r.slots.iter().any(|s| s.id.is_some() || s.tip.is_some() || s.x.is_some()));
        Self { uses_report_ids: desc.uses_report_ids, reports, fields: desc.fields.clone() }
    }

    /// The layout of report `id`.
    pub fn report(&self, id: u8) -> Option<&TouchReportLayout> {
        self.reports.iter().find(|r| r.report_id == id)
    }

    /// Decodes one report as sent (ID byte first when IDs are used); logical values.
    pub fn decode(&self, bytes: &[u8]) -> Result<TouchReport, DecodeError> {
        if bytes.is_empty() {
            return Err(DecodeError::Empty);
        }
        let (id, body) = if self.uses_report_ids { (bytes[0], &bytes[1..]) } else { (0, bytes) };
        let layout = self.report(id).ok_or(DecodeError::UnknownReport(id))?;
        if bytes.len() < layout.len {
            return Err(DecodeError::Short { id, got: bytes.len(), need: layout.len });
        }
        let get =
            |r: Option<ElementRef>| r.and_then(|r| self.fields.get(r.field).and_then(|f| f.value(body, r.element)));
        Ok(TouchReport {
            report_id: id,
            contact_count: get(layout.contact_count),
            scan_time: get(layout.scan_time),
            contacts: layout
                .slots
                .iter()
                .map(|s| ContactValues {
                    id: get(s.id),
                    tip: get(s.tip),
                    x: get(s.x),
                    y: get(s.y),
                    pressure: get(s.pressure),
                    width: get(s.width),
                    height: get(s.height),
                    confidence: get(s.confidence),
                    in_range: get(s.in_range),
                })
                .collect(),
        })
    }
}

/// The collection that holds one contact's fields: the nearest Finger collection around
/// collection `c`, else the outermost collection below the touch application (devices
/// such as Elan's 04f3:0732 name only the first finger collection's usage), else `None`
/// for fields directly in the application.
fn contact_collection(desc: &ReportDescriptor, mut c: Option<usize>) -> Option<usize> {
    let mut outermost = None;
    while let Some(i) = c {
        let col = desc.collections.get(i)?;
        if col.usage == usage::FINGER {
            return Some(i);
        }
        if col.kind == 1 {
            break;
        }
        outermost = Some(i);
        c = col.parent;
    }
    outermost
}

fn slot_collection(desc: &ReportDescriptor, s: &SlotLayout) -> Option<usize> {
    let any = [s.tip, s.id, s.x, s.y, s.in_range, s.confidence, s.pressure, s.width, s.height]
        .into_iter()
        .flatten()
        .next()?;
    contact_collection(desc, desc.fields.get(any.field)?.collection)
}
