//! Reader and writer of device recordings in hid-recorder's text format (DESIGN §8).
//!
//! One line per item:
//!
//! | line | meaning |
//! |---|---|
//! | `# text` | comment (hid-recorder puts hid-decode output above each `E:` line) |
//! | `# serial <protocol> <baud>` | header of a serial capture, e.g. `# serial witmotion 9600` |
//! | `N: name` | device name |
//! | `P: phys` | physical path |
//! | `I: <bus> <vid> <pid>` | Linux bus type, vendor and product id, all hex (`I: 18 2808 1015`) |
//! | `R: <len> <hex bytes>` | report descriptor, `len` decimal |
//! | `E: <sec>.<usec> <len> <hex bytes>` | one event (HID report or serial chunk), `len` decimal |
//!
//! Parsing rules (what a hand-edited or third-party file may do):
//! - Declared lengths must match the number of bytes; bytes are 1–2 hex digits; `usec` has
//!   1–6 digits (fewer are read as a decimal fraction: `1.5` is 1 s 500000 µs).
//! - Comments directly above an `E:` line (after the previous non-comment or blank line)
//!   belong to that event ([`RecordedEvent::comments`]); all others are kept in
//!   [`Recording::comments`].
//! - A comment that is exactly three words starting with `serial` is the serial header and
//!   must have a decimal baud rate; other comments mentioning "serial" stay comments.
//! - Other single-letter tags (`D:` device index of multi-device recordings, anything newer)
//!   are kept in [`Recording::other_lines`] but not interpreted. A second `N:`, `P:`, `I:`,
//!   `R:` or serial header is an error: one recording holds one device.
//! - Event times are kept as published, even when they do not increase.
//! - Blank lines are skipped; `\r\n` line ends are accepted; bytes that are not UTF-8 are
//!   replaced (U+FFFD), which only matters inside names and comments.
//!
//! Every error names the file, the 1-based line and the field. Nothing in a file can panic
//! the reader.
//!
//! The writer emits the serial header, comments, `N:`, `P:`, `I:`, `R:`, other lines, then
//! each event's comments and `E:` line, so reading what it wrote gives the same
//! [`Recording`] back (up to the `line` fields).

use std::fmt::Write as _;
use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::Path;

use selvedge_types::Timestamp;

/// Linux bus type and USB-style ids of a recorded device (the `I:` line).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct DeviceInfo {
    /// Linux bus type (`BUS_USB` = 0x03, `BUS_I2C` = 0x18, ...).
    pub bus: u16,
    /// Vendor id.
    pub vid: u16,
    /// Product id.
    pub pid: u16,
}

/// Header of a serial capture (`# serial <protocol> <baud>`): which decoder replays it.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct SerialHeader {
    /// Protocol name, e.g. `witmotion` or `selvedge`.
    pub protocol: String,
    /// Baud rate of the port.
    pub baud: u32,
}

/// One `E:` line: bytes a device sent (a HID input report, or a chunk read from a serial
/// port) and when, relative to the start of the recording.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Default)]
pub struct RecordedEvent {
    /// Whole seconds.
    pub sec: u64,
    /// Microseconds within the second (0..1_000_000).
    pub usec: u32,
    /// The bytes (for HID: the report, starting with the report id when the device uses ids).
    pub bytes: Vec<u8>,
    /// Comment lines directly above the event (hid-recorder: the hid-decode output).
    pub comments: Vec<String>,
    /// 1-based line of the `E:` line in the file it was read from (0: not read from a file);
    /// lets decoders name the line in their errors.
    pub line: usize,
}

impl RecordedEvent {
    /// An event at `sec` s + `usec` µs (`usec` above 999 999 carries into `sec`).
    pub fn new(sec: u64, usec: u32, bytes: Vec<u8>) -> Self {
        RecordedEvent {
            sec: sec.saturating_add(u64::from(usec / 1_000_000)),
            usec: usec % 1_000_000,
            bytes,
            comments: Vec::new(),
            line: 0,
        }
    }

    /// An event at `micros` microseconds after the start of the recording.
    pub fn from_micros(micros: u64, bytes: Vec<u8>) -> Self {
        Self::new(micros / 1_000_000, (micros % 1_000_000) as u32, bytes)
    }

    /// The event time in seconds.
    pub fn time_s(&self) -> f64 {
        self.sec as f64 + f64::from(self.usec) * 1e-6
    }

    /// The event time in microseconds (saturating).
    pub fn micros(&self) -> u64 {
        self.sec.saturating_mul(1_000_000).saturating_add(u64::from(self.usec))
    }

    /// The event time as a station [`Timestamp`], for driving a `VirtualClock` in replays.
    pub fn timestamp(&self) -> Timestamp {
        Timestamp(self.micros().saturating_mul(1_000))
    }

    /// Writes the event's comments and its `E:` line.
    pub fn write_to<W: Write>(&self, mut w: W) -> std::io::Result<()> {
        for c in &self.comments {
            write_comment(&mut w, c)?;
        }
        writeln!(w, "E: {:06}.{:06} {}{}", self.sec, self.usec, self.bytes.len(), hex(&self.bytes))
    }
}

/// A line with a tag this reader does not interpret (e.g. `D: 0`), kept so it is not lost.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct OtherLine {
    /// The tag letter (`D` for `D: 0`).
    pub tag: char,
    /// Everything after `X:`, trimmed.
    pub text: String,
    /// 1-based line it was read from (0: not read from a file).
    pub line: usize,
}

/// A whole recording: one HID device (name, ids, descriptor) or one serial capture, and
/// its events in file order.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Recording {
    /// `N:` device name.
    pub name: Option<String>,
    /// `P:` physical path.
    pub phys: Option<String>,
    /// `I:` bus, vendor and product id.
    pub info: Option<DeviceInfo>,
    /// `R:` report descriptor (absent in events-only and serial captures).
    pub descriptor: Option<Vec<u8>>,
    /// `# serial <protocol> <baud>` header, for serial captures.
    pub serial: Option<SerialHeader>,
    /// Comments not attached to an event, in file order.
    pub comments: Vec<String>,
    /// Lines with other tags (`D:`, ...), in file order.
    pub other_lines: Vec<OtherLine>,
    /// The `E:` lines, in file order.
    pub events: Vec<RecordedEvent>,
}

/// Why a recording could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// The file could not be opened or created.
    #[error("{origin}: {source}")]
    Open {
        /// The file.
        origin: String,
        /// The operating-system error.
        #[source]
        source: std::io::Error,
    },
    /// Reading failed part-way.
    #[error("{origin}:{line}: cannot read: {source}")]
    Read {
        /// The file (or stream name).
        origin: String,
        /// 1-based line being read.
        line: usize,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A line is malformed.
    #[error("{origin}:{line}: {field}: {message}")]
    Parse {
        /// The file (or stream name).
        origin: String,
        /// 1-based line number.
        line: usize,
        /// What part of the line, e.g. `E: length`, `R: byte 3`, `I: vid`, `line`.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// Writing failed.
    #[error("{origin}: cannot write: {source}")]
    Write {
        /// The file (or stream name).
        origin: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
}

impl RecordingError {
    /// The 1-based line the error is about, when it is about one.
    pub fn line(&self) -> Option<usize> {
        match self {
            RecordingError::Read { line, .. } | RecordingError::Parse { line, .. } => Some(*line),
            RecordingError::Open { .. } | RecordingError::Write { .. } => None,
        }
    }
}

/// One parsed line of a recording, for streaming through long recordings without holding
/// them in memory (see [`RecordingLines`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RecordingLine {
    /// An empty (or all-whitespace) line.
    Blank,
    /// `# text` (text after `#` and one space).
    Comment(String),
    /// `# serial <protocol> <baud>`.
    Serial(SerialHeader),
    /// `N: name`.
    Name(String),
    /// `P: phys`.
    Phys(String),
    /// `I: bus vid pid`.
    Info(DeviceInfo),
    /// `R: len bytes`.
    Descriptor(Vec<u8>),
    /// `E: time len bytes` (with no comments; [`RecordedEvent::line`] set).
    Event(RecordedEvent),
    /// Another tag, kept uninterpreted.
    Other(OtherLine),
}

/// Parses one line (without its line end) of file `origin` at 1-based `line`.
pub fn parse_line(text: &str, origin: &str, line: usize) -> Result<RecordingLine, RecordingError> {
    let err = |field: &str, message: String| RecordingError::Parse {
        origin: origin.to_string(),
        line,
        field: field.to_string(),
        message,
    };
    let text = text.trim();
    if text.is_empty() {
        return Ok(RecordingLine::Blank);
    }
    if let Some(c) = text.strip_prefix('#') {
        let c = c.strip_prefix(' ').unwrap_or(c);
        let words: Vec<&str> = c.split_whitespace().collect();
        if words.len() == 3 && words[0] == "serial" {
            let baud =
                parse_decimal(words[2]).and_then(|b| u32::try_from(b).ok()).filter(|&b| b > 0).ok_or_else(|| {
                    err("# serial baud", format!("`{}` is not a baud rate (a positive integer)", words[2]))
                })?;
            return Ok(RecordingLine::Serial(SerialHeader { protocol: words[1].to_string(), baud }));
        }
        return Ok(RecordingLine::Comment(c.to_string()));
    }
    let mut chars = text.chars();
    let tag = match (chars.next(), chars.next()) {
        (Some(t), Some(':')) if t.is_ascii_uppercase() => t,
        _ => {
            return Err(err(
                "line",
                format!("`{}` is not a recording line (expected `# comment` or a tag such as `E:`)", excerpt(text)),
            ))
        }
    };
    let rest = chars.as_str().trim();
    match tag {
        'N' => Ok(RecordingLine::Name(rest.to_string())),
        'P' => Ok(RecordingLine::Phys(rest.to_string())),
        'I' => {
            let f: Vec<&str> = rest.split_ascii_whitespace().collect();
            if f.len() != 3 {
                return Err(err("I:", format!("expected `<bus> <vid> <pid>` in hex, found {} fields", f.len())));
            }
            let id = |name: &str, s: &str| {
                parse_hex_u16(s).ok_or_else(|| err(name, format!("`{}` is not a 1-4 digit hex number", excerpt(s))))
            };
            Ok(RecordingLine::Info(DeviceInfo {
                bus: id("I: bus", f[0])?,
                vid: id("I: vid", f[1])?,
                pid: id("I: pid", f[2])?,
            }))
        }
        'R' => {
            let mut f = rest.split_ascii_whitespace();
            let bytes = parse_sized_bytes("R:", &mut f, &err)?;
            Ok(RecordingLine::Descriptor(bytes))
        }
        'E' => {
            let mut f = rest.split_ascii_whitespace();
            let time = f.next().ok_or_else(|| err("E: time", "missing `<sec>.<usec>`".to_string()))?;
            let (sec, usec) = parse_time(time).ok_or_else(|| {
                err("E: time", format!("`{}` is not `<sec>.<usec>` (digits, at most 6 after the dot)", excerpt(time)))
            })?;
            let bytes = parse_sized_bytes("E:", &mut f, &err)?;
            Ok(RecordingLine::Event(RecordedEvent { sec, usec, bytes, comments: Vec::new(), line }))
        }
        _ => Ok(RecordingLine::Other(OtherLine { tag, text: rest.to_string(), line })),
    }
}

/// Parses `<len> <hex bytes...>` and checks the count.
fn parse_sized_bytes<'a>(
    tag: &str,
    fields: &mut impl Iterator<Item = &'a str>,
    err: &impl Fn(&str, String) -> RecordingError,
) -> Result<Vec<u8>, RecordingError> {
    let len_text = fields.next().ok_or_else(|| err(&format!("{tag} length"), "missing byte count".to_string()))?;
    let len = parse_decimal(len_text)
        .ok_or_else(|| err(&format!("{tag} length"), format!("`{}` is not a decimal byte count", excerpt(len_text))))?;
    let mut bytes = Vec::new();
    for (i, b) in fields.enumerate() {
        let v = parse_hex_u8(b)
            .ok_or_else(|| err(&format!("{tag} byte {i}"), format!("`{}` is not a hex byte", excerpt(b))))?;
        bytes.push(v);
    }
    if len != bytes.len() as u64 {
        return Err(err(&format!("{tag} length"), format!("declares {len} bytes but {} follow", bytes.len())));
    }
    Ok(bytes)
}

/// At most 40 characters of `s`, for error messages about arbitrary input.
fn excerpt(s: &str) -> String {
    let mut out: String = s.chars().take(40).collect();
    if s.chars().nth(40).is_some() {
        out.push('…');
    }
    out
}

fn parse_decimal(s: &str) -> Option<u64> {
    if s.is_empty() || !s.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    s.parse().ok()
}

fn parse_hex_u16(s: &str) -> Option<u16> {
    if s.is_empty() || s.len() > 4 || !s.bytes().all(|b| b.is_ascii_hexdigit()) {
        return None;
    }
    u16::from_str_radix(s, 16).ok()
}

fn parse_hex_u8(s: &str) -> Option<u8> {
    if s.is_empty() || s.len() > 2 || !s.bytes().all(|b| b.is_ascii_hexdigit()) {
        return None;
    }
    u8::from_str_radix(s, 16).ok()
}

/// `<sec>.<usec>` with 1–6 fraction digits (a decimal fraction, padded to microseconds).
fn parse_time(s: &str) -> Option<(u64, u32)> {
    let (sec, frac) = s.split_once('.')?;
    let sec = parse_decimal(sec)?;
    if frac.is_empty() || frac.len() > 6 || !frac.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let usec: u32 = frac.parse().ok()?;
    let usec = usec * 10u32.pow(6 - frac.len() as u32);
    Some((sec, usec))
}

fn hex(bytes: &[u8]) -> String {
    let mut s = String::with_capacity(bytes.len() * 3);
    for b in bytes {
        let _ = write!(s, " {b:02x}");
    }
    s
}

/// Writes `text` as `#` comment lines (one per line of `text`).
fn write_comment<W: Write>(w: &mut W, text: &str) -> std::io::Result<()> {
    for part in text.split('\n') {
        let part = part.trim_end();
        if part.is_empty() {
            writeln!(w, "#")?;
        } else {
            writeln!(w, "# {part}")?;
        }
    }
    Ok(())
}

/// A single-line form of free text (names, paths) for writing.
fn one_line(s: &str) -> String {
    s.replace('\n', " ")
}

/// Iterator over the parsed lines of a recording read from `R`, with their 1-based line
/// numbers; it stops after a read error.
pub struct RecordingLines<R> {
    reader: R,
    origin: String,
    line: usize,
    done: bool,
    buf: Vec<u8>,
}

impl<R: BufRead> RecordingLines<R> {
    /// Lines of `reader`; `origin` (a file name) is used in error messages.
    pub fn new(reader: R, origin: &str) -> Self {
        RecordingLines { reader, origin: origin.to_string(), line: 0, done: false, buf: Vec::new() }
    }
}

impl<R: BufRead> Iterator for RecordingLines<R> {
    type Item = Result<(usize, RecordingLine), RecordingError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        self.buf.clear();
        self.line += 1;
        match self.reader.read_until(b'\n', &mut self.buf) {
            Ok(0) => {
                self.done = true;
                None
            }
            Ok(_) => {
                let text = String::from_utf8_lossy(&self.buf);
                Some(parse_line(&text, &self.origin, self.line).map(|l| (self.line, l)))
            }
            Err(source) => {
                self.done = true;
                Some(Err(RecordingError::Read { origin: self.origin.clone(), line: self.line, source }))
            }
        }
    }
}

impl Recording {
    /// Reads and parses the recording at `path`.
    pub fn read(path: &Path) -> Result<Recording, RecordingError> {
        let origin = path.display().to_string();
        let file = File::open(path).map_err(|source| RecordingError::Open { origin: origin.clone(), source })?;
        Recording::from_reader(BufReader::new(file), &origin)
    }

    /// Parses recording text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Recording, RecordingError> {
        Recording::from_reader(text.as_bytes(), origin)
    }

    /// Parses a recording from raw bytes (not necessarily UTF-8); `origin` names it in errors.
    pub fn from_bytes(bytes: &[u8], origin: &str) -> Result<Recording, RecordingError> {
        Recording::from_reader(bytes, origin)
    }

    /// Parses a recording from a reader, stopping at the first error.
    pub fn from_reader<R: BufRead>(reader: R, origin: &str) -> Result<Recording, RecordingError> {
        let mut rec = Recording::default();
        let mut pending: Vec<String> = Vec::new();
        // First line of each once-only field, for duplicate errors.
        let mut first = [0usize; 5];
        let dup = |line: usize, field: &str, first_line: usize| RecordingError::Parse {
            origin: origin.to_string(),
            line,
            field: field.to_string(),
            message: format!("second {field} line (first at line {first_line}); one recording holds one device"),
        };
        for item in RecordingLines::new(reader, origin) {
            let (line, parsed) = item?;
            let slot = match &parsed {
                RecordingLine::Name(_) => Some((0, "N:")),
                RecordingLine::Phys(_) => Some((1, "P:")),
                RecordingLine::Info(_) => Some((2, "I:")),
                RecordingLine::Descriptor(_) => Some((3, "R:")),
                RecordingLine::Serial(_) => Some((4, "# serial")),
                _ => None,
            };
            if let Some((i, field)) = slot {
                if first[i] != 0 {
                    return Err(dup(line, field, first[i]));
                }
                first[i] = line;
            }
            match parsed {
                // A blank line ends a comment block: it no longer belongs to the next event.
                RecordingLine::Blank => rec.comments.append(&mut pending),
                RecordingLine::Comment(c) => pending.push(c),
                RecordingLine::Event(mut e) => {
                    e.comments = std::mem::take(&mut pending);
                    rec.events.push(e);
                }
                other => {
                    rec.comments.append(&mut pending);
                    match other {
                        RecordingLine::Serial(s) => rec.serial = Some(s),
                        RecordingLine::Name(n) => rec.name = Some(n),
                        RecordingLine::Phys(p) => rec.phys = Some(p),
                        RecordingLine::Info(i) => rec.info = Some(i),
                        RecordingLine::Descriptor(d) => rec.descriptor = Some(d),
                        RecordingLine::Other(o) => rec.other_lines.push(o),
                        RecordingLine::Blank | RecordingLine::Comment(_) | RecordingLine::Event(_) => {}
                    }
                }
            }
        }
        rec.comments.append(&mut pending);
        Ok(rec)
    }

    /// Writes everything but the events: serial header, comments, `N:`, `P:`, `I:`, `R:`
    /// and other lines. With [`RecordedEvent::write_to`] this records a stream as it comes.
    pub fn write_header<W: Write>(&self, mut w: W) -> std::io::Result<()> {
        if let Some(s) = &self.serial {
            writeln!(w, "# serial {} {}", one_line(&s.protocol).replace(' ', "_"), s.baud)?;
        }
        for c in &self.comments {
            write_comment(&mut w, c)?;
        }
        if let Some(n) = &self.name {
            writeln!(w, "N: {}", one_line(n))?;
        }
        if let Some(p) = &self.phys {
            writeln!(w, "P: {}", one_line(p))?;
        }
        if let Some(i) = &self.info {
            writeln!(w, "I: {:x} {:04x} {:04x}", i.bus, i.vid, i.pid)?;
        }
        if let Some(d) = &self.descriptor {
            writeln!(w, "R: {}{}", d.len(), hex(d))?;
        }
        for o in &self.other_lines {
            writeln!(w, "{}: {}", o.tag, one_line(&o.text))?;
        }
        let tagged = self.name.is_some()
            || self.phys.is_some()
            || self.info.is_some()
            || self.descriptor.is_some()
            || !self.other_lines.is_empty();
        if !self.comments.is_empty() && !tagged {
            // Keeps the header comments from being read back as the first event's.
            writeln!(w)?;
        }
        Ok(())
    }

    /// Writes the whole recording in hid-recorder text format.
    pub fn write_to<W: Write>(&self, mut w: W) -> std::io::Result<()> {
        self.write_header(&mut w)?;
        for e in &self.events {
            e.write_to(&mut w)?;
        }
        Ok(())
    }

    /// The recording as hid-recorder text.
    pub fn to_text(&self) -> String {
        let mut out = Vec::new();
        // Writing to a Vec cannot fail.
        let _ = self.write_to(&mut out);
        String::from_utf8_lossy(&out).into_owned()
    }

    /// Writes the recording to the file at `path` (created or truncated).
    pub fn write(&self, path: &Path) -> Result<(), RecordingError> {
        let origin = path.display().to_string();
        let file = File::create(path).map_err(|source| RecordingError::Open { origin: origin.clone(), source })?;
        let mut w = BufWriter::new(file);
        self.write_to(&mut w).and_then(|()| w.flush()).map_err(|source| RecordingError::Write { origin, source })
    }

    /// Whether this is a serial capture (it has a `# serial` header).
    pub fn is_serial(&self) -> bool {
        self.serial.is_some()
    }
}

#[cfg(test)]
mod tests;
