//! The WitMotion standard protocol (WT901 and relatives, UART and SD-card logs): 11-byte
//! packets `0x55, type, 8 data bytes (four int16 LE), checksum`, the checksum being the
//! low byte of the sum of bytes 0..=9. Types: 0x50 time, 0x51 acceleration
//! (×16 g / 32768), 0x52 angular rate (×2000 °/s / 32768), 0x53 angle (×180° / 32768),
//! 0x54 magnetic field (raw counts), 0x59 quaternion (/32768); the fourth word of 0x51,
//! 0x52 and 0x54 is the temperature in 0.01 °C.
//!
//! Resynchronisation: a candidate (0x55, a type in 0x50..=0x5F, a matching checksum) is
//! rejected when another valid packet starts inside its 11 bytes — a chance match in
//! garbage must not swallow the start of a real packet, and a real packet almost never
//! contains a valid one (about 1 in 10⁷). This costs one packet of latency.

/// Bytes per packet.
pub const PACKET_LEN: usize = 11;
const HEADER: u8 = 0x55;

/// One decoded packet.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum WitmotionPacket {
    /// 0x50: on-chip time (year since 2000, month, day, hour, minute, second, ms).
    Time {
        /// [yy, mm, dd, hh, mm, ss]
        date: [u8; 6],
        /// Milliseconds.
        ms: u16,
    },
    /// 0x51: acceleration, g, and temperature, °C.
    Accel {
        /// (x, y, z) in g.
        g: [f64; 3],
        /// °C.
        temperature_c: f64,
    },
    /// 0x52: angular rate, °/s, and temperature, °C.
    Gyro {
        /// (x, y, z) in °/s.
        deg_s: [f64; 3],
        /// °C.
        temperature_c: f64,
    },
    /// 0x53: roll, pitch, yaw in degrees, and the fourth word (version in newer firmware).
    Angle {
        /// (roll, pitch, yaw) in degrees.
        deg: [f64; 3],
        /// The fourth word as sent.
        word: i16,
    },
    /// 0x54: magnetic field, raw counts, and temperature, °C.
    Mag {
        /// (x, y, z) raw.
        raw: [i16; 3],
        /// °C.
        temperature_c: f64,
    },
    /// 0x59: attitude quaternion (w, x, y, z).
    Quaternion {
        /// (w, x, y, z).
        q: [f64; 4],
    },
    /// Any other type, data words as sent.
    Other {
        /// The type byte.
        kind: u8,
        /// The four words.
        words: [i16; 4],
    },
}

/// What the decoder has seen.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct WitmotionStats {
    /// Packets decoded.
    pub packets: u64,
    /// Candidates (0x55 + plausible type) whose checksum failed.
    pub checksum_errors: u64,
    /// Bytes dropped between packets.
    pub bytes_skipped: u64,
}

/// A streaming decoder.
#[derive(Debug, Clone, Default)]
pub struct WitmotionDecoder {
    buf: Vec<u8>,
    stats: WitmotionStats,
}

fn checksum_ok(p: &[u8]) -> bool {
    p.len() >= PACKET_LEN
        && p[0] == HEADER
        && (0x50..=0x5f).contains(&p[1])
        && p[..10].iter().fold(0u8, |a, &b| a.wrapping_add(b)) == p[10]
}

fn word(p: &[u8], k: usize) -> i16 {
    i16::from_le_bytes([p[2 + 2 * k], p[3 + 2 * k]])
}

/// Decodes one checked packet.
pub fn decode_packet(p: &[u8; PACKET_LEN]) -> WitmotionPacket {
    let w: [i16; 4] = std::array::from_fn(|k| word(p, k));
    let s = |v: i16, full: f64| v as f64 * full / 32768.0;
    let t = w[3] as f64 / 100.0;
    match p[1] {
        0x50 => {
            WitmotionPacket::Time { date: [p[2], p[3], p[4], p[5], p[6], p[7]], ms: u16::from_le_bytes([p[8], p[9]]) }
        }
        0x51 => WitmotionPacket::Accel { g: [s(w[0], 16.0), s(w[1], 16.0), s(w[2], 16.0)], temperature_c: t },
        0x52 => WitmotionPacket::Gyro { deg_s: [s(w[0], 2000.0), s(w[1], 2000.0), s(w[2], 2000.0)], temperature_c: t },
        0x53 => WitmotionPacket::Angle { deg: [s(w[0], 180.0), s(w[1], 180.0), s(w[2], 180.0)], word: w[3] },
        0x54 => WitmotionPacket::Mag { raw: [w[0], w[1], w[2]], temperature_c: t },
        0x59 => WitmotionPacket::Quaternion { q: [s(w[0], 1.0), s(w[1], 1.0), s(w[2], 1.0), s(w[3], 1.0)] },
        kind => WitmotionPacket::Other { kind, words: w },
    }
}

/// Encodes one packet the way the device does, the inverse of [`decode_packet`]: values
/// are quantised to the nearest count of their scale (saturating at the int16 range),
/// temperatures to 0.01 °C, and the checksum appended. Used by the mock devices.
pub fn encode_packet(p: &WitmotionPacket) -> [u8; PACKET_LEN] {
    let q = |v: f64, full: f64| -> i16 {
        let c = (v * 32768.0 / full).round();
        if c.is_nan() {
            0
        } else {
            c.clamp(i16::MIN as f64, i16::MAX as f64) as i16
        }
    };
    let (kind, data): (u8, [u8; 8]) = match *p {
        WitmotionPacket::Time { date, ms } => {
            let m = ms.to_le_bytes();
            (0x50, [date[0], date[1], date[2], date[3], date[4], date[5], m[0], m[1]])
        }
        WitmotionPacket::Accel { g, temperature_c } => {
            (0x51, words([q(g[0], 16.0), q(g[1], 16.0), q(g[2], 16.0), q(temperature_c, 327.68)]))
        }
        WitmotionPacket::Gyro { deg_s, temperature_c } => {
            (0x52, words([q(deg_s[0], 2000.0), q(deg_s[1], 2000.0), q(deg_s[2], 2000.0), q(temperature_c, 327.68)]))
        }
        WitmotionPacket::Angle { deg, word } => {
            (0x53, words([q(deg[0], 180.0), q(deg[1], 180.0), q(deg[2], 180.0), word]))
        }
        WitmotionPacket::Mag { raw, temperature_c } => {
            (0x54, words([raw[0], raw[1], raw[2], q(temperature_c, 327.68)]))
        }
        WitmotionPacket::Quaternion { q: v } => (0x59, words([q(v[0], 1.0), q(v[1], 1.0), q(v[2], 1.0), q(v[3], 1.0)])),
        WitmotionPacket::Other { kind, words: w } => (kind, words(w)),
    };
    let mut out = [0u8; PACKET_LEN];
    out[0] = HEADER;
    out[1] = kind;
    out[2..10].copy_from_slice(&data);
    out[10] = out[..10].iter().fold(0u8, |a, &b| a.wrapping_add(b));
    out
}

fn words(w: [i16; 4]) -> [u8; 8] {
    let mut out = [0u8; 8];
    for (k, v) in w.iter().enumerate() {
        out[2 * k..2 * k + 2].copy_from_slice(&v.to_le_bytes());
    }
    out
}

impl WitmotionDecoder {
    /// A decoder with nothing buffered.
    pub fn new() -> Self {
        Self::default()
    }

    /// Counts so far.
    pub fn stats(&self) -> WitmotionStats {
        self.stats
    }

    /// Feeds bytes; returns the packets completed by them.
    pub fn push(&mut self, bytes: &[u8]) -> Vec<WitmotionPacket> {
        self.buf.extend_from_slice(bytes);
        self.drain(false)
    }

    /// Ends the stream: decodes what the resync rule held back and drops the rest.
    pub fn finish(&mut self) -> Vec<WitmotionPacket> {
        let out = self.drain(true);
        self.stats.bytes_skipped += self.buf.len() as u64;
        self.buf.clear();
        out
    }

    fn drain(&mut self, at_end: bool) -> Vec<WitmotionPacket> {
        let mut out = Vec::new();
        let mut i = 0;
        let b = &self.buf;
        while i + PACKET_LEN <= b.len() {
            if b[i] != HEADER || !(0x50..=0x5f).contains(&b[i + 1]) {
                i += 1;
                self.stats.bytes_skipped += 1;
                continue;
            }
            if !checksum_ok(&b[i..]) {
                self.stats.checksum_errors += 1;
                self.stats.bytes_skipped += 1;
                i += 1;
                continue;
            }
            // A valid packet starting inside this candidate means the candidate is a
            // chance match (in garbage, or garbage's tail running into a real packet):
            // real packets almost never contain another valid packet. Deciding needs the
            // bytes up to the end of the last overlapping candidate.
            let horizon = i + 2 * PACKET_LEN - 1;
            if horizon > b.len() && !at_end {
                break; // wait for more bytes
            }
            if (i + 1..i + PACKET_LEN).any(|j| checksum_ok(&b[j.min(b.len())..])) {
                self.stats.bytes_skipped += 1;
                i += 1;
                continue;
            }
            let mut p = [0u8; PACKET_LEN];
            p.copy_from_slice(&b[i..i + PACKET_LEN]);
            out.push(decode_packet(&p));
            self.stats.packets += 1;
            i += PACKET_LEN;
        }
        self.buf.drain(..i);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn packet(kind: u8, words: [i16; 4]) -> Vec<u8> {
        let mut p = vec![HEADER, kind];
        for w in words {
            p.extend(w.to_le_bytes());
        }
        let sum = p.iter().fold(0u8, |a, &b| a.wrapping_add(b));
        p.push(sum);
        p
    }

    #[test]
    fn encode_is_the_inverse_of_decode() {
        let mut s = 0x6a09e667f3bcc909u64;
        let mut next = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s
        };
        for k in 0..4000 {
            let kind = [0x50, 0x51, 0x52, 0x53, 0x54, 0x59, 0x5f, 0x42][k % 8];
            let w = [next() as i16, next() as i16, next() as i16, next() as i16];
            let bytes: [u8; PACKET_LEN] = packet(kind, w).try_into().unwrap_or([0; PACKET_LEN]);
            let p = decode_packet(&bytes);
            assert_eq!(encode_packet(&p), bytes, "{p:?}");
        }
        // Quantised like the device: nearest count, saturating.
        let p = encode_packet(&WitmotionPacket::Accel { g: [1.0, -0.00025, 99.0], temperature_c: 25.26 });
        assert_eq!(
            decode_packet(&p),
            WitmotionPacket::Accel { g: [1.0, -0.00048828125, 32767.0 / 2048.0], temperature_c: 25.26 }
        );
        let p = encode_packet(&WitmotionPacket::Gyro { deg_s: [f64::NAN, -1e9, 0.0], temperature_c: 0.0 });
        assert_eq!(decode_packet(&p), WitmotionPacket::Gyro { deg_s: [0.0, -2000.0, 0.0], temperature_c: 0.0 });
    }

    #[test]
    fn decodes_the_published_first_group() {
        let bytes = [
            0x55, 0x51, 0x03, 0x00, 0x0b, 0x00, 0x4d, 0x08, 0xde, 0x09, 0xf0, 0x55, 0x52, 0xf5, 0xff, 0xea, 0xff, 0x15,
            0x00, 0xde, 0x09, 0x80,
        ];
        let mut d = WitmotionDecoder::new();
        let mut p = d.push(&bytes);
        p.extend(d.finish());
        assert_eq!(p.len(), 2);
        match p[0] {
            WitmotionPacket::Accel { g, temperature_c } => {
                assert!((g[2] - 1.0376).abs() < 1e-4 && (temperature_c - 25.26).abs() < 1e-9, "{g:?}");
            }
            other => panic!("{other:?}"),
        }
        match p[1] {
            WitmotionPacket::Gyro { deg_s, .. } => assert!((deg_s[0] + 0.671).abs() < 1e-3, "{deg_s:?}"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn garbage_is_skipped_counted_and_every_packet_survives() {
        let mut s = 0x2545f4914f6cdd1du64;
        let mut next = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s
        };
        let mut stream = Vec::new();
        let mut truth = Vec::new();
        let mut garbage = 0u64;
        for k in 0..2000 {
            let kind = [0x51, 0x52, 0x53, 0x54][k % 4];
            let w = [next() as i16, next() as i16, next() as i16, next() as i16];
            truth.push(decode_packet(&packet(kind, w).try_into().unwrap_or([0; PACKET_LEN])));
            stream.extend(packet(kind, w));
            if next() % 5 == 0 {
                // Garbage, biased towards headers and plausible types to provoke false syncs.
                for _ in 0..next() % 30 {
                    let r = next();
                    stream.push(match r % 4 {
                        0 => 0x55,
                        1 => 0x50 + (r >> 8) as u8 % 16,
                        _ => (r >> 16) as u8,
                    });
                    garbage += 1;
                }
            }
        }
        let mut d = WitmotionDecoder::new();
        let mut got = Vec::new();
        for chunk in stream.chunks(7) {
            got.extend(d.push(chunk));
        }
        got.extend(d.finish());
        // Every true packet is found, in order (spurious extras may appear from garbage).
        let mut it = got.iter();
        for t in &truth {
            assert!(it.any(|g| g == t), "lost packet {t:?}");
        }
        let st = d.stats();
        assert!(st.bytes_skipped > 0 && st.bytes_skipped <= garbage, "{st:?}, garbage {garbage}");
        assert!(st.packets >= truth.len() as u64);
    }
}
