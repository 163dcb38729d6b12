//! A generic HID report-descriptor parser (HID 1.11 §6.2.2): short and long items,
//! main / global / local state, push and pop, report IDs, usage pages (including 32-bit
//! extended usages), logical and physical ranges, units and unit exponents, and the
//! collection tree. The result lists every field of every report with its bit position,
//! so any report can be decoded without knowing the device.
//!
//! Nothing a descriptor says can panic the parser: truncated items, pops of an empty
//! stack, unbalanced collections and absurd sizes are errors that name the byte offset,
//! or are clamped and counted where a real device is known to get them wrong.

use std::collections::BTreeMap;

/// Largest report the parser accepts, in bits (hidraw's limit is 16 KiB).
pub const MAX_REPORT_BITS: u32 = 16 * 1024 * 8;
/// Largest report size × count of one main item.
const MAX_FIELD_BITS: u32 = MAX_REPORT_BITS;

/// Why a descriptor was rejected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DescriptorError {
    /// An item's data runs past the end of the descriptor.
    #[error("byte {offset}: item 0x{prefix:02x} needs {needed} data bytes, only {left} left")]
    Truncated {
        /// Offset of the item's prefix byte.
        offset: usize,
        /// The prefix byte.
        prefix: u8,
        /// Data bytes the item declares.
        needed: usize,
        /// Bytes left.
        left: usize,
    },
    /// Pop without a matching push, End Collection without a collection, and the like.
    #[error("byte {offset}: {message}")]
    Structure {
        /// Offset of the offending item.
        offset: usize,
        /// What is wrong.
        message: String,
    },
}

/// Input, Output or Feature.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ReportKind {
    /// Device → host.
    Input,
    /// Host → device.
    Output,
    /// Both ways, on request.
    Feature,
}

/// A collection in the descriptor's tree.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Collection {
    /// Collection type (0 physical, 1 application, 2 logical, …).
    pub kind: u8,
    /// 32-bit usage (page << 16 | id).
    pub usage: u32,
    /// Enclosing collection, if any.
    pub parent: Option<usize>,
}

/// One field of a report: `count` elements of `size` bits starting at `bit_offset`
/// (counted from the first bit after the report ID byte, if the report has one).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Field {
    /// Input / Output / Feature.
    pub kind: ReportKind,
    /// Report ID (0 when the descriptor declares none).
    pub report_id: u8,
    /// First bit of the first element.
    pub bit_offset: u32,
    /// Bits per element.
    pub size: u32,
    /// Elements.
    pub count: u32,
    /// Main-item flags (bit 0 constant, bit 1 variable, bit 2 relative, …).
    pub flags: u32,
    /// Usage of each element (variable fields) or the usage list (array fields).
    pub usages: Vec<u32>,
    /// Logical range.
    pub logical_min: i64,
    /// Logical range.
    pub logical_max: i64,
    /// Physical range (equal to the logical one when the descriptor gives none).
    pub physical_min: i64,
    /// Physical range.
    pub physical_max: i64,
    /// Unit code (HID 1.11 §6.2.2.7).
    pub unit: u32,
    /// Unit exponent, base 10.
    pub unit_exponent: i32,
    /// Innermost collection.
    pub collection: Option<usize>,
}

impl Field {
    /// Constant (padding) field.
    pub fn is_constant(&self) -> bool {
        self.flags & 1 != 0
    }

    /// Variable (one value per usage) rather than array (indices into the usage list).
    pub fn is_variable(&self) -> bool {
        self.flags & 2 != 0
    }

    /// Whether values are signed (the logical minimum is negative).
    pub fn is_signed(&self) -> bool {
        self.logical_min < 0
    }

    /// Usage of element `i` of a variable field (the last usage repeats, HID 1.11 §6.2.2.8).
    pub fn usage(&self, i: usize) -> Option<u32> {
        self.usages.get(i).or(self.usages.last()).copied()
    }

    /// Element `i`'s logical value in `report` (the bytes after the report ID).
    pub fn value(&self, report: &[u8], i: u32) -> Option<i64> {
        let start = self.bit_offset.checked_add(i.checked_mul(self.size)?)?;
        let raw = extract_bits(report, start, self.size)?;
        Some(if self.is_signed() { sign_extend(raw, self.size) } else { raw as i64 })
    }
}

/// Reads `size` (≤ 64) bits little-endian from `bytes` starting at bit `start`.
pub fn extract_bits(bytes: &[u8], start: u32, size: u32) -> Option<u64> {
    if size == 0 || size > 64 {
        return None;
    }
    let end = start as u64 + size as u64;
    if end > bytes.len() as u64 * 8 {
        return None;
    }
    let mut v = 0u64;
    for k in 0..size {
        let bit = start + k;
        let b = (bytes[(bit / 8) as usize] >> (bit % 8)) & 1;
        v |= (b as u64) << k;
    }
    Some(v)
}

/// Writes the low `size` (≤ 64) bits of `value` little-endian into `bytes` from bit
/// `start`, the inverse of [`extract_bits`]; `None` (nothing written) when they do not fit.
pub fn insert_bits(bytes: &mut [u8], start: u32, size: u32, value: u64) -> Option<()> {
    if size == 0 || size > 64 {
        return None;
    }
    let end = start as u64 + size as u64;
    if end > bytes.len() as u64 * 8 {
        return None;
    }
    for k in 0..size {
        let bit = start + k;
        let (i, m) = ((bit / 8) as usize, 1u8 << (bit % 8));
        if (value >> k) & 1 == 1 {
            bytes[i] |= m;
        } else {
            bytes[i] &= !m;
        }
    }
    Some(())
}

fn sign_extend(v: u64, bits: u32) -> i64 {
    if bits >= 64 {
        return v as i64;
    }
    let shift = 64 - bits;
    ((v << shift) as i64) >> shift
}

/// Every report a descriptor declares.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct ReportDescriptor {
    /// The collection tree, in order of appearance.
    pub collections: Vec<Collection>,
    /// Fields in order of appearance.
    pub fields: Vec<Field>,
    /// Whether report IDs are used (then every report starts with its ID byte).
    pub uses_report_ids: bool,
    /// Length in bits (without the ID byte) of each (kind, id) report.
    pub report_bits: BTreeMap<(ReportKind, u8), u32>,
    /// Problems tolerated while parsing (e.g. a missing End Collection at the end).
    pub warnings: Vec<String>,
}

#[derive(Debug, Clone, Copy, Default)]
struct Globals {
    usage_page: u32,
    logical_min: i64,
    logical_max: i64,
    physical_min: Option<i64>,
    physical_max: Option<i64>,
    unit_exponent: i32,
    unit: u32,
    report_size: u32,
    report_id: u8,
    report_count: u32,
    /// Raw logical maximum and its byte size (for the unsigned reinterpretation).
    logical_max_raw: (u32, usize),
}

#[derive(Debug, Clone, Default)]
struct Locals {
    usages: Vec<u32>,
    usage_min: Option<u32>,
    usage_max: Option<u32>,
}

impl ReportDescriptor {
    /// Parses descriptor bytes.
    pub fn parse(bytes: &[u8]) -> Result<Self, DescriptorError> {
        let mut p = Parser::default();
        let mut pos = 0usize;
        while let Some(item) = Item::next(bytes, &mut pos)? {
            match item.kind {
                0 => p.main(&item)?,
                1 => p.global(&item)?,
                2 => p.local(&item),
                _ => p
                    .out
                    .warnings
                    .push(format!("byte {}: reserved item type in prefix 0x{:02x}", item.offset, item.prefix)),
            }
        }
        if !p.open.is_empty() {
            p.out.warnings.push(format!("{} collection(s) not closed at the end of the descriptor", p.open.len()));
        }
        Ok(p.out)
    }

    fn add_field(
        &mut self,
        kind: ReportKind,
        g: &Globals,
        l: &Locals,
        flags: u32,
        collection: Option<usize>,
        offset: usize,
    ) -> Result<(), DescriptorError> {
        let (size, count) = (g.report_size, g.report_count);
        // The count is bounded too: zero-bit elements would otherwise let a field claim
        // billions of elements that every consumer then walks.
        let bits =
            size.checked_mul(count).filter(|&b| b <= MAX_FIELD_BITS && count <= MAX_FIELD_BITS).ok_or_else(|| {
                DescriptorError::Structure {
                    offset,
                    message: format!("field of {count} × {size} bits is larger than a report can be"),
                }
            })?;
        let key = (kind, g.report_id);
        let start = self.report_bits.get(&key).copied().unwrap_or(0);
        let end = start + bits;
        if end > MAX_REPORT_BITS {
            return Err(DescriptorError::Structure {
                offset,
                message: format!("report {} grows past {} bytes", g.report_id, MAX_REPORT_BITS / 8),
            });
        }
        self.report_bits.insert(key, end);
        let mut usages = l.usages.clone();
        if let (Some(a), Some(b)) = (l.usage_min, l.usage_max) {
            // Ranges are expanded (capped so an absurd range cannot eat memory).
            let (lo, hi) = (a.min(b), a.max(b));
            let n = (hi - lo).min(4096);
            usages.extend((0..=n).map(|k| lo + k));
        }
        // A logical maximum that only makes sense unsigned (e.g. 0xFFFF in 2 bytes with a
        // non-negative minimum) is read unsigned, as every real host does.
        let mut logical_max = g.logical_max;
        if logical_max < g.logical_min && g.logical_min >= 0 {
            logical_max = g.logical_max_raw.0 as i64;
        }
        self.fields.push(Field {
            kind,
            report_id: g.report_id,
            bit_offset: start,
            size,
            count,
            flags,
            usages,
            logical_min: g.logical_min,
            logical_max,
            physical_min: g.physical_min.unwrap_or(g.logical_min),
            physical_max: g.physical_max.unwrap_or(logical_max),
            unit: g.unit,
            unit_exponent: g.unit_exponent,
            collection,
        });
        Ok(())
    }

    /// Size in bytes of report (kind, id) as sent, including the ID byte when IDs are used.
    pub fn report_len(&self, kind: ReportKind, id: u8) -> Option<usize> {
        self.report_bits.get(&(kind, id)).map(|b| b.div_ceil(8) as usize + usize::from(self.uses_report_ids))
    }

    /// The application collection enclosing collection `c`.
    pub fn application(&self, mut c: Option<usize>) -> Option<usize> {
        let mut last = None;
        while let Some(i) = c {
            let col = self.collections.get(i)?;
            if col.kind == 1 {
                last = Some(i);
            }
            c = col.parent;
        }
        last
    }
}

/// One short item of a descriptor: where it starts, its prefix byte, type, tag and data.
struct Item {
    offset: usize,
    prefix: u8,
    /// 0 main, 1 global, 2 local, 3 reserved.
    kind: u8,
    tag: u8,
    size: usize,
    unsigned: u32,
    signed: i64,
}

impl Item {
    /// The next short item at `*pos` (long items, of which none are defined, are
    /// skipped), advancing `*pos`; `None` at the end; an error naming the byte offset when
    /// an item's data runs past the end.
    fn next(bytes: &[u8], pos: &mut usize) -> Result<Option<Item>, DescriptorError> {
        loop {
            let offset = *pos;
            let Some(&prefix) = bytes.get(offset) else { return Ok(None) };
            let mut at = offset + 1;
            let truncated = |needed: usize, at: usize| DescriptorError::Truncated {
                offset,
                prefix,
                needed,
                left: bytes.len() - at,
            };
            if prefix == 0xFE {
                // Long item: size, tag, data.
                let (Some(&size), Some(_tag)) = (bytes.get(at), bytes.get(at + 1)) else {
                    return Err(truncated(2, at));
                };
                at += 2;
                if at + size as usize > bytes.len() {
                    return Err(truncated(size as usize, at));
                }
                *pos = at + size as usize;
                continue;
            }
            let size = match prefix & 3 {
                3 => 4,
                s => s as usize,
            };
            if at + size > bytes.len() {
                return Err(truncated(size, at));
            }
            let data = &bytes[at..at + size];
            at += size;
            *pos = at;
            let unsigned = data.iter().rev().fold(0u32, |acc, &b| (acc << 8) | b as u32);
            let signed = match size {
                0 => 0i64,
                1 => data[0] as i8 as i64,
                2 => i16::from_le_bytes([data[0], data[1]]) as i64,
                _ => i32::from_le_bytes([data[0], data[1], data[2], data[3]]) as i64,
            };
            return Ok(Some(Item {
                offset,
                prefix,
                kind: (prefix >> 2) & 3,
                tag: prefix >> 4,
                size,
                unsigned,
                signed,
            }));
        }
    }
}

/// The parser's state between items: the global table and its push stack, the local
/// usages since the last main item, and the open collections.
#[derive(Default)]
struct Parser {
    out: ReportDescriptor,
    globals: Globals,
    stack: Vec<Globals>,
    locals: Locals,
    open: Vec<usize>,
}

impl Parser {
    fn structure(offset: usize, message: impl Into<String>) -> DescriptorError {
        DescriptorError::Structure { offset, message: message.into() }
    }

    /// Input, Output, Feature, Collection, End Collection; the locals end with each.
    fn main(&mut self, item: &Item) -> Result<(), DescriptorError> {
        let offset = item.offset;
        match item.tag {
            0x8 | 0x9 | 0xB => {
                let kind = match item.tag {
                    0x8 => ReportKind::Input,
                    0x9 => ReportKind::Output,
                    _ => ReportKind::Feature,
                };
                let parent = self.open.last().copied();
                self.out.add_field(kind, &self.globals, &self.locals, item.unsigned, parent, offset)?;
            }
            0xA => {
                let l = &self.locals;
                let usage = l.usages.first().copied().or(l.usage_min).unwrap_or(0);
                let parent = self.open.last().copied();
                self.out.collections.push(Collection { kind: item.unsigned as u8, usage, parent });
                self.open.push(self.out.collections.len() - 1);
            }
            0xC => {
                if self.open.pop().is_none() {
                    return Err(Self::structure(offset, "End Collection without an open collection"));
                }
            }
            tag => self.out.warnings.push(format!("byte {offset}: unknown main item tag 0x{tag:x}")),
        }
        self.locals = Locals::default();
        Ok(())
    }

    /// The global table: usage page, ranges, units, report size, ID and count, push/pop.
    fn global(&mut self, item: &Item) -> Result<(), DescriptorError> {
        let (g, offset, unsigned, signed) = (&mut self.globals, item.offset, item.unsigned, item.signed);
        match item.tag {
            0x0 => g.usage_page = unsigned & 0xFFFF,
            0x1 => g.logical_min = signed,
            0x2 => {
                g.logical_max = signed;
                g.logical_max_raw = (unsigned, item.size);
            }
            0x3 => g.physical_min = Some(signed),
            0x4 => g.physical_max = Some(signed),
            0x5 => {
                // A 4-bit two's-complement nibble per HID 1.11; some firmware writes a
                // full signed byte instead.
                g.unit_exponent = if (0..=15).contains(&unsigned) {
                    if unsigned > 7 {
                        unsigned as i32 - 16
                    } else {
                        unsigned as i32
                    }
                } else {
                    signed as i32
                };
            }
            0x6 => g.unit = unsigned,
            0x7 => g.report_size = unsigned,
            0x8 => {
                if unsigned == 0 || unsigned > 255 {
                    return Err(Self::structure(offset, format!("report ID {unsigned} is out of range 1..=255")));
                }
                g.report_id = unsigned as u8;
                self.out.uses_report_ids = true;
            }
            0x9 => g.report_count = unsigned,
            0xA => {
                if self.stack.len() >= 64 {
                    return Err(Self::structure(offset, "push stack deeper than 64"));
                }
                self.stack.push(*g);
            }
            0xB => {
                self.globals =
                    self.stack.pop().ok_or_else(|| Self::structure(offset, "Pop without a matching Push"))?;
            }
            tag => self.out.warnings.push(format!("byte {offset}: unknown global item tag 0x{tag:x}")),
        }
        Ok(())
    }

    /// Usages and usage ranges (designators, strings and delimiters are not needed).
    fn local(&mut self, item: &Item) {
        let usage =
            if item.size == 4 { item.unsigned } else { (self.globals.usage_page << 16) | (item.unsigned & 0xFFFF) };
        match item.tag {
            0x0 => self.locals.usages.push(usage),
            0x1 => self.locals.usage_min = Some(usage),
            0x2 => self.locals.usage_max = Some(usage),
            _ => {}
        }
    }
}
