//! The Selvedge serial framing for custom IMU and force-sensor boards (specified in
//! docs/serial-framing.md): COBS-encoded frames (Cheshire & Baker 1999) delimited by
//! 0x00, each carrying version, type, a 16-bit sequence number, a 32-bit device
//! microsecond timestamp, the payload and a CRC-16/CCITT-FALSE over all of it.
//! A zero byte always ends a frame, so the decoder resynchronises at the next one after
//! any garbage; bad COBS, bad CRC, unknown versions and lost sequence numbers are counted.

/// Framing version this decoder reads.
pub const VERSION: u8 = 1;
/// Largest decoded frame accepted (a longer run without a delimiter is garbage).
pub const MAX_FRAME: usize = 256;

/// CRC-16/CCITT-FALSE: polynomial 0x1021, initial 0xFFFF, no reflection, no final XOR.
pub fn crc16_ccitt_false(bytes: &[u8]) -> u16 {
    let mut crc = 0xFFFFu16;
    for &b in bytes {
        crc ^= (b as u16) << 8;
        for _ in 0..8 {
            crc = if crc & 0x8000 != 0 { (crc << 1) ^ 0x1021 } else { crc << 1 };
        }
    }
    crc
}

/// COBS-encodes `data` (no trailing delimiter).
pub fn cobs_encode(data: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(data.len() + data.len() / 254 + 2);
    let mut code_at = 0;
    out.push(0);
    let mut code = 1u8;
    for &b in data {
        if b == 0 {
            out[code_at] = code;
            code_at = out.len();
            out.push(0);
            code = 1;
        } else {
            out.push(b);
            code += 1;
            if code == 0xFF {
                out[code_at] = code;
                code_at = out.len();
                out.push(0);
                code = 1;
            }
        }
    }
    out[code_at] = code;
    out
}

/// COBS-decodes one frame (without its delimiter); `None` if malformed.
pub fn cobs_decode(frame: &[u8]) -> Option<Vec<u8>> {
    let mut out = Vec::with_capacity(frame.len());
    let mut i = 0;
    while i < frame.len() {
        let code = frame[i] as usize;
        if code == 0 || i + code > frame.len() {
            return None;
        }
        out.extend_from_slice(&frame[i + 1..i + code]);
        i += code;
        if code < 0xFF && i < frame.len() {
            out.push(0);
        }
    }
    Some(out)
}

/// One sample from a board.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum SelvedgeSample {
    /// 0x01: accelerometer (g) and gyro (°/s).
    Imu {
        /// Sequence number.
        seq: u16,
        /// Device clock, µs (wraps at 2³²).
        device_us: u32,
        /// (x, y, z) g.
        accel_g: [f32; 3],
        /// (x, y, z) °/s.
        gyro_deg_s: [f32; 3],
    },
    /// 0x02: IMU plus magnetometer (µT).
    ImuMag {
        /// Sequence number.
        seq: u16,
        /// Device clock, µs.
        device_us: u32,
        /// g.
        accel_g: [f32; 3],
        /// °/s.
        gyro_deg_s: [f32; 3],
        /// µT.
        mag_ut: [f32; 3],
    },
    /// 0x03: force channels, newtons.
    Force {
        /// Sequence number.
        seq: u16,
        /// Device clock, µs.
        device_us: u32,
        /// One value per channel.
        newtons: Vec<f32>,
    },
}

/// What the decoder has seen.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct SelvedgeStats {
    /// Frames decoded.
    pub packets: u64,
    /// Frames whose CRC failed.
    pub checksum_errors: u64,
    /// Frames that were not valid COBS, too long, too short, of another version or type.
    pub frame_errors: u64,
    /// Bytes in rejected frames and before the first delimiter.
    pub bytes_skipped: u64,
    /// Sequence numbers missing between consecutive good frames.
    pub lost: u64,
}

/// A streaming decoder.
#[derive(Debug, Clone, Default)]
pub struct SelvedgeDecoder {
    buf: Vec<u8>,
    stats: SelvedgeStats,
    last_seq: Option<u16>,
    overlong: bool,
}

impl SelvedgeDecoder {
    /// Nothing buffered.
    pub fn new() -> Self {
        Self::default()
    }

    /// Counts so far.
    pub fn stats(&self) -> SelvedgeStats {
        self.stats
    }

    /// Feeds bytes; returns the samples completed by them.
    pub fn push(&mut self, bytes: &[u8]) -> Vec<SelvedgeSample> {
        let mut out = Vec::new();
        for &b in bytes {
            if b != 0 {
                if self.buf.len() < MAX_FRAME + MAX_FRAME / 254 + 2 {
                    self.buf.push(b);
                } else {
                    self.overlong = true;
                    self.stats.bytes_skipped += 1;
                }
                continue;
            }
            let frame = std::mem::take(&mut self.buf);
            if frame.is_empty() {
                continue;
            }
            if std::mem::take(&mut self.overlong) {
                self.stats.frame_errors += 1;
                self.stats.bytes_skipped += frame.len() as u64;
                continue;
            }
            match self.frame(&frame) {
                Some(s) => out.push(s),
                None => self.stats.bytes_skipped += frame.len() as u64,
            }
        }
        out
    }

    /// Ends the stream; an unterminated frame is dropped and counted.
    pub fn finish(&mut self) {
        if !self.buf.is_empty() {
            self.stats.frame_errors += 1;
            self.stats.bytes_skipped += self.buf.len() as u64;
            self.buf.clear();
        }
    }

    fn frame(&mut self, encoded: &[u8]) -> Option<SelvedgeSample> {
        let Some(d) = cobs_decode(encoded) else {
            self.stats.frame_errors += 1;
            return None;
        };
        if d.len() < 10 {
            self.stats.frame_errors += 1;
            return None;
        }
        let (body, crc) = d.split_at(d.len() - 2);
        if crc16_ccitt_false(body) != u16::from_le_bytes([crc[0], crc[1]]) {
            self.stats.checksum_errors += 1;
            return None;
        }
        if body[0] != VERSION {
            self.stats.frame_errors += 1;
            return None;
        }
        let seq = u16::from_le_bytes([body[2], body[3]]);
        let device_us = u32::from_le_bytes([body[4], body[5], body[6], body[7]]);
        let data = &body[8..];
        let f = |k: usize| f32::from_le_bytes([data[4 * k], data[4 * k + 1], data[4 * k + 2], data[4 * k + 3]]);
        let sample = match (body[1], data.len()) {
            (0x01, 24) => {
                SelvedgeSample::Imu { seq, device_us, accel_g: [f(0), f(1), f(2)], gyro_deg_s: [f(3), f(4), f(5)] }
            }
            (0x02, 36) => SelvedgeSample::ImuMag {
                seq,
                device_us,
                accel_g: [f(0), f(1), f(2)],
                gyro_deg_s: [f(3), f(4), f(5)],
                mag_ut: [f(6), f(7), f(8)],
            },
            (0x03, n) if n % 4 == 0 && n > 0 => {
                SelvedgeSample::Force { seq, device_us, newtons: (0..n / 4).map(f).collect() }
            }
            _ => {
                self.stats.frame_errors += 1;
                return None;
            }
        };
        if let Some(last) = self.last_seq {
            self.stats.lost += u64::from(seq.wrapping_sub(last).wrapping_sub(1));
        }
        self.last_seq = Some(seq);
        self.stats.packets += 1;
        Some(sample)
    }
}

/// Encodes one frame with a delimiter before and after it (so garbage on the line before
/// a frame becomes its own rejected frame instead of corrupting this one): the board
/// side of the protocol, used by the mock devices and tests.
pub fn encode_frame(kind: u8, seq: u16, device_us: u32, data: &[u8]) -> Vec<u8> {
    let mut body = vec![VERSION, kind];
    body.extend(seq.to_le_bytes());
    body.extend(device_us.to_le_bytes());
    body.extend_from_slice(data);
    let crc = crc16_ccitt_false(&body);
    body.extend(crc.to_le_bytes());
    let mut out = vec![0];
    out.extend(cobs_encode(&body));
    out.push(0);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_check_value_and_cobs_round_trips() {
        assert_eq!(crc16_ccitt_false(b"123456789"), 0x29B1);
        for data in [
            vec![],
            vec![0],
            vec![0, 0],
            vec![1, 2, 0, 3],
            (1..=254).collect::<Vec<u8>>(),
            (0..=255).cycle().take(600).collect(),
        ] {
            let e = cobs_encode(&data);
            assert!(!e.contains(&0), "{data:?}");
            assert_eq!(cobs_decode(&e).as_deref(), Some(&data[..]), "{data:?}");
        }
        assert_eq!(cobs_encode(&[0x11, 0x22, 0x00, 0x33]), vec![0x03, 0x11, 0x22, 0x02, 0x33]);
        assert_eq!(cobs_decode(&[0x05, 0x11]), None);
    }

    fn imu(seq: u16, t: u32) -> Vec<u8> {
        let vals = [0.0f32, 0.0, 1.0, 0.5, -0.25, 0.0];
        let data: Vec<u8> = vals.iter().flat_map(|v| v.to_le_bytes()).collect();
        encode_frame(0x01, seq, t, &data)
    }

    #[test]
    fn garbage_resyncs_and_is_counted() {
        let mut stream = vec![0x13, 0x37, 0x00];
        for s in 0..100u16 {
            if s == 50 {
                continue; // a lost frame
            }
            let mut f = imu(s, 1000 * s as u32);
            if s == 20 {
                f[5] ^= 0x40; // corrupt one
            }
            stream.extend(f);
            if s % 10 == 3 {
                stream.extend([0xde, 0xad, 0xbe, 0xef]);
            }
        }
        stream.extend([0x42; 5]); // unterminated tail
        let mut d = SelvedgeDecoder::new();
        let mut got = Vec::new();
        for c in stream.chunks(5) {
            got.extend(d.push(c));
        }
        d.finish();
        let st = d.stats();
        // 99 frames sent (50 never was), 20 corrupted: 98 survive; the leading garbage, ten
        // bursts, the corrupted frame and the unterminated tail are counted; 20 and 50 lost.
        assert_eq!(got.len(), 98, "{st:?}");
        assert_eq!(st.packets, 98);
        assert_eq!(st.checksum_errors + st.frame_errors, 13, "{st:?}");
        assert_eq!(st.lost, 2, "{st:?}");
        assert!(st.bytes_skipped >= 2 + 40 + 5);
        match &got[0] {
            SelvedgeSample::Imu { seq, accel_g, .. } => assert_eq!((*seq, accel_g[2]), (0, 1.0)),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn random_bytes_never_panic_and_valid_frames_after_garbage_survive() {
        let mut x = 0x1234_5678_9abc_def1u64;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        let mut d = SelvedgeDecoder::new();
        for _ in 0..2000 {
            let junk: Vec<u8> = (0..next() % 300).map(|_| next() as u8).collect();
            let _ = d.push(&junk);
        }
        let before = d.stats().packets;
        let got = d.push(&imu(7, 42));
        assert_eq!(got.len(), 1);
        assert_eq!(d.stats().packets, before + 1);
    }
}
