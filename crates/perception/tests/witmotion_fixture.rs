//! The WitMotion decoder on the real WT901SD log of the shared fixtures: every packet,
//! no checksum errors; and with random garbage spliced in, every packet still found and
//! the garbage counted.

use selvedge_perception::serial::{WitmotionDecoder, WitmotionPacket};

fn log() -> Vec<u8> {
    let p = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/fixtures/imu/witmotion_wt901sd_example.bin");
    std::fs::read(&p)
        .unwrap_or_else(|e| panic!("{}: {e} (the shared fixtures must sit beside the checkout)", p.display()))
}

fn decode_all(bytes: &[u8], chunk: usize) -> (Vec<WitmotionPacket>, selvedge_perception::serial::WitmotionStats) {
    let mut d = WitmotionDecoder::new();
    let mut out = Vec::new();
    for c in bytes.chunks(chunk.max(1)) {
        out.extend(d.push(c));
    }
    out.extend(d.finish());
    (out, d.stats())
}

#[test]
fn the_real_log_decodes_without_errors() {
    let bytes = log();
    assert_eq!(bytes.len(), 88_748);
    let (packets, st) = decode_all(&bytes, 4096);
    assert_eq!(packets.len(), 8068);
    assert_eq!((st.packets, st.checksum_errors, st.bytes_skipped), (8068, 0, 0));
    // The type cycles accel, gyro, angle, mag; |a| near 1 g.
    for (k, p) in packets.iter().enumerate() {
        let ok = match (k % 4, p) {
            (0, WitmotionPacket::Accel { g, .. }) => {
                (0.85..1.2).contains(&(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt())
            }
            (1, WitmotionPacket::Gyro { .. })
            | (2, WitmotionPacket::Angle { .. })
            | (3, WitmotionPacket::Mag { .. }) => true,
            _ => false,
        };
        assert!(ok, "packet {k}: {p:?}");
    }
}

#[test]
fn spliced_garbage_is_counted_and_no_packet_is_lost() {
    let bytes = log();
    let (truth, _) = decode_all(&bytes, 4096);
    let mut s = 0x853c49e6748fea9bu64;
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    };
    let mut spliced = Vec::with_capacity(bytes.len() * 2);
    let mut garbage = 0u64;
    for p in bytes.chunks(11) {
        spliced.extend_from_slice(p);
        if next() % 3 == 0 {
            for _ in 0..1 + next() % 40 {
                spliced.push(if next() % 8 == 0 { 0x55 } else { next() as u8 });
                garbage += 1;
            }
        }
    }
    let (got, st) = decode_all(&spliced, 13);
    let mut it = got.iter();
    for (k, t) in truth.iter().enumerate() {
        assert!(it.any(|g| g == t), "packet {k} lost");
    }
    assert!(st.bytes_skipped <= garbage && st.bytes_skipped + 11 * (got.len() - truth.len()) as u64 >= garbage);
    // An 8-bit checksum lets garbage pass now and then (a 0x55, a plausible type and a
    // 1-in-256 sum); those show up as extra packets, never as lost ones. The Selvedge
    // framing (COBS + CRC-16) exists for boards where that matters.
    let spurious = (got.len() - truth.len()) as u64;
    assert!(spurious * 2000 <= garbage, "{spurious} spurious packets from {garbage} garbage bytes");
}
