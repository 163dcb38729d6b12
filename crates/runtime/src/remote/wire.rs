//! The station link's byte format (docs/station.md, "Render server and thin client"):
//! length-prefixed messages over one TCP stream. Every message starts with a 12-byte
//! header — magic `SVLK`, version, kind, two reserved zero bytes, payload length (u32,
//! little-endian) — so a reader that meets anything else stops with the stream offset
//! where it went wrong instead of misreading what follows.
//!
//! Client → server: the thin client's raw device events, each with a sequence number
//! (decoding happens at the server, in the one perception pipeline). Server → client:
//! frames as PNG, each naming the newest input it shows, and at the end the session's
//! summary as JSON.

use std::io::{Read, Write};

use selvedge_perception::device::{DeviceDescription, DeviceId};

/// The four bytes every message starts with.
pub const MAGIC: [u8; 4] = *b"SVLK";
/// The version this build speaks; a peer with another one is refused by name.
pub const VERSION: u8 = 1;
/// Header bytes before each payload.
pub const HEADER_LEN: usize = 12;
/// The largest payload accepted (a 4096² RGBA frame is 64 MiB raw; PNG is smaller).
pub const MAX_PAYLOAD: u32 = 64 << 20;
/// `Frame::input_seq` of a frame that shows no input yet.
pub const NO_INPUT: u64 = u64::MAX;

/// One message on the link.
#[derive(Debug, Clone, PartialEq)]
pub enum Message {
    /// A device came (back) on the thin client.
    Connected {
        /// The client's handle for it.
        device: DeviceId,
        /// Sequence number of this input.
        seq: u64,
        /// What it is (its HID descriptor, or serial protocol and baud).
        description: DeviceDescription,
    },
    /// Bytes a device on the thin client produced.
    Data {
        /// Which device.
        device: DeviceId,
        /// Sequence number of this input.
        seq: u64,
        /// The bytes as read.
        bytes: Vec<u8>,
    },
    /// A device on the thin client went away.
    Disconnected {
        /// Which device.
        device: DeviceId,
        /// Sequence number of this input.
        seq: u64,
        /// Why, for the server's log.
        reason: String,
    },
    /// One rendered frame.
    Frame {
        /// Frame number from 0 (gaps: frames the link had no time for).
        index: u64,
        /// The newest input the frame shows ([`NO_INPUT`]: none yet).
        input_seq: u64,
        /// The picture, PNG.
        png: Vec<u8>,
    },
    /// The session is over; the server's summary (the `station --json` document).
    End {
        /// JSON.
        summary: String,
    },
}

const KIND_CONNECTED: u8 = 1;
const KIND_DATA: u8 = 2;
const KIND_DISCONNECTED: u8 = 3;
const KIND_FRAME: u8 = 16;
const KIND_END: u8 = 17;

/// Why a stream could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum WireError {
    /// The socket failed.
    #[error("{what}: {source}")]
    Io {
        /// What was being done.
        what: String,
        /// The error.
        source: std::io::Error,
    },
    /// The bytes are not this format.
    #[error("the link's byte {offset}: {reason}")]
    Malformed {
        /// Stream offset of the offending byte (from the first byte received).
        offset: u64,
        /// What is wrong.
        reason: String,
    },
}

impl Message {
    /// The input sequence number of a client message.
    pub fn seq(&self) -> Option<u64> {
        match self {
            Message::Connected { seq, .. } | Message::Data { seq, .. } | Message::Disconnected { seq, .. } => {
                Some(*seq)
            }
            Message::Frame { .. } | Message::End { .. } => None,
        }
    }

    /// The message as bytes: header and payload.
    pub fn encode(&self) -> Vec<u8> {
        let (kind, mut payload) = match self {
            Message::Connected { device, seq, description } => {
                let mut p = ids(*device, *seq);
                // Plain data with only strings and bytes: serialising cannot fail.
                p.extend(serde_json::to_vec(description).unwrap_or_default());
                (KIND_CONNECTED, p)
            }
            Message::Data { device, seq, bytes } => {
                let mut p = ids(*device, *seq);
                p.extend_from_slice(bytes);
                (KIND_DATA, p)
            }
            Message::Disconnected { device, seq, reason } => {
                let mut p = ids(*device, *seq);
                p.extend_from_slice(reason.as_bytes());
                (KIND_DISCONNECTED, p)
            }
            Message::Frame { index, input_seq, png } => {
                let mut p = Vec::with_capacity(16 + png.len());
                p.extend_from_slice(&index.to_le_bytes());
                p.extend_from_slice(&input_seq.to_le_bytes());
                p.extend_from_slice(png);
                (KIND_FRAME, p)
            }
            Message::End { summary } => (KIND_END, summary.as_bytes().to_vec()),
        };
        let mut out = Vec::with_capacity(HEADER_LEN + payload.len());
        out.extend_from_slice(&MAGIC);
        out.extend_from_slice(&[VERSION, kind, 0, 0]);
        out.extend_from_slice(&(payload.len() as u32).to_le_bytes());
        out.append(&mut payload);
        out
    }

    /// Writes the message to `w`.
    pub fn write_to(&self, w: &mut impl Write) -> Result<(), WireError> {
        w.write_all(&self.encode()).map_err(|source| WireError::Io { what: "sending on the link".into(), source })
    }
}

fn ids(device: DeviceId, seq: u64) -> Vec<u8> {
    let mut p = Vec::with_capacity(64);
    p.extend_from_slice(&device.0.to_le_bytes());
    p.extend_from_slice(&seq.to_le_bytes());
    p
}

/// Reads messages from a stream, keeping the offset for errors.
#[derive(Debug)]
pub struct MessageReader<R> {
    inner: R,
    offset: u64,
}

impl<R: Read> MessageReader<R> {
    /// Reads from `inner` (its first byte is offset 0).
    pub fn new(inner: R) -> Self {
        MessageReader { inner, offset: 0 }
    }

    /// Bytes consumed so far.
    pub fn offset(&self) -> u64 {
        self.offset
    }

    /// The next message; `None` when the stream ends cleanly between messages. A stream
    /// that ends inside one, or bytes that are not this format, are an error naming the
    /// offset.
    pub fn next_message(&mut self) -> Result<Option<Message>, WireError> {
        let start = self.offset;
        let mut header = [0u8; HEADER_LEN];
        let got = self.fill(&mut header)?;
        if got == 0 {
            return Ok(None);
        }
        if got < HEADER_LEN {
            return Err(malformed(
                start + got as u64,
                format!("the stream ends inside a header ({got} of {HEADER_LEN} bytes)"),
            ));
        }
        if header[..4] != MAGIC {
            return Err(malformed(
                start,
                format!("not a Selvedge link message (starts {:02x?}, expected \"SVLK\")", &header[..4]),
            ));
        }
        if header[4] != VERSION {
            return Err(malformed(
                start + 4,
                format!("link version {} (this build speaks {VERSION}): run the same Selvedge on both ends", header[4]),
            ));
        }
        let kind = header[5];
        if header[6] != 0 || header[7] != 0 {
            return Err(malformed(start + 6, "reserved header bytes are not zero".into()));
        }
        let len = u32::from_le_bytes([header[8], header[9], header[10], header[11]]);
        if len > MAX_PAYLOAD {
            return Err(malformed(start + 8, format!("payload of {len} bytes (at most {MAX_PAYLOAD})")));
        }
        let body_at = self.offset;
        let mut payload = vec![0u8; len as usize];
        let got = self.fill(&mut payload)?;
        if got < payload.len() {
            return Err(malformed(
                body_at + got as u64,
                format!("the stream ends inside a payload ({got} of {len} bytes)"),
            ));
        }
        parse(kind, payload, start, body_at).map(Some)
    }

    /// Reads until `buf` is full or the stream ends; returns the bytes read.
    fn fill(&mut self, buf: &mut [u8]) -> Result<usize, WireError> {
        let mut n = 0;
        while n < buf.len() {
            match self.inner.read(&mut buf[n..]) {
                Ok(0) => break,
                Ok(k) => {
                    n += k;
                    self.offset += k as u64;
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(source) => {
                    return Err(WireError::Io { what: format!("reading the link at byte {}", self.offset), source })
                }
            }
        }
        Ok(n)
    }
}

fn malformed(offset: u64, reason: String) -> WireError {
    WireError::Malformed { offset, reason }
}

fn parse(kind: u8, payload: Vec<u8>, start: u64, body_at: u64) -> Result<Message, WireError> {
    let need = |n: usize, what: &str| {
        if payload.len() < n {
            Err(malformed(
                body_at + payload.len() as u64,
                format!("a {what} message needs at least {n} payload bytes, has {}", payload.len()),
            ))
        } else {
            Ok(())
        }
    };
    let u16_at = |i: usize| u16::from_le_bytes([payload[i], payload[i + 1]]);
    let u64_at = |i: usize| {
        let mut b = [0u8; 8];
        b.copy_from_slice(&payload[i..i + 8]);
        u64::from_le_bytes(b)
    };
    let text = |bytes: &[u8], at: u64, what: &str| {
        String::from_utf8(bytes.to_vec())
            .map_err(|e| malformed(at + e.utf8_error().valid_up_to() as u64, format!("{what} is not UTF-8")))
    };
    match kind {
        KIND_CONNECTED | KIND_DATA | KIND_DISCONNECTED => {
            need(10, "device")?;
            let device = DeviceId(u16_at(0));
            let seq = u64_at(2);
            let rest = &payload[10..];
            Ok(match kind {
                KIND_CONNECTED => {
                    let description = serde_json::from_slice(rest)
                        .map_err(|e| malformed(body_at + 10, format!("the device description is not valid: {e}")))?;
                    Message::Connected { device, seq, description }
                }
                KIND_DATA => Message::Data { device, seq, bytes: rest.to_vec() },
                _ => Message::Disconnected { device, seq, reason: text(rest, body_at + 10, "the reason")? },
            })
        }
        KIND_FRAME => {
            need(16, "frame")?;
            Ok(Message::Frame { index: u64_at(0), input_seq: u64_at(8), png: payload[16..].to_vec() })
        }
        KIND_END => Ok(Message::End { summary: text(&payload, body_at, "the summary")? }),
        other => Err(malformed(start + 5, format!("unknown message kind {other}"))),
    }
}
