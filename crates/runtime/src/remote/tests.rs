use rand::{Rng, SeedableRng};
use selvedge_perception::device::{DeviceDescription, DeviceId, DeviceKind, SerialProtocol};

use super::wire::{Message, MessageReader, WireError, HEADER_LEN, MAX_PAYLOAD, NO_INPUT};

fn messages() -> Vec<Message> {
    vec![
        Message::Connected {
            device: DeviceId(3),
            seq: 0,
            description: DeviceDescription {
                name: "eGalax".into(),
                path: "/dev/hidraw0".into(),
                kind: DeviceKind::Hid { descriptor: vec![0x05, 0x0d, 0x09, 0x04] },
            },
        },
        Message::Connected {
            device: DeviceId(4),
            seq: 1,
            description: DeviceDescription {
                name: "imu".into(),
                path: "/dev/ttyUSB0".into(),
                kind: DeviceKind::Serial { protocol: SerialProtocol::Witmotion, baud: 115_200 },
            },
        },
        Message::Data { device: DeviceId(3), seq: 2, bytes: vec![1, 2, 3, 255] },
        Message::Data { device: DeviceId(3), seq: 3, bytes: Vec::new() },
        Message::Disconnected { device: DeviceId(4), seq: u64::MAX - 1, reason: "unplugged — é".into() },
        Message::Frame { index: 7, input_seq: NO_INPUT, png: vec![0x89, b'P', b'N', b'G'] },
        Message::End { summary: "{\"frames\":3}".into() },
    ]
}

fn read_all(bytes: &[u8]) -> Result<Vec<Message>, WireError> {
    let mut r = MessageReader::new(bytes);
    let mut out = Vec::new();
    while let Some(m) = r.next_message()? {
        out.push(m);
    }
    Ok(out)
}

fn malformed_at(bytes: &[u8]) -> (u64, String) {
    match read_all(bytes) {
        Err(WireError::Malformed { offset, reason }) => (offset, reason),
        other => panic!("expected a malformed stream, got {other:?}"),
    }
}

#[test]
fn every_message_kind_round_trips_in_one_stream() {
    let ms = messages();
    let bytes: Vec<u8> = ms.iter().flat_map(Message::encode).collect();
    assert_eq!(read_all(&bytes).unwrap_or_else(|e| panic!("{e}")), ms);
    assert_eq!(read_all(&[]).unwrap_or_else(|e| panic!("{e}")), Vec::new());
}

#[test]
fn bad_streams_are_refused_with_the_offset_of_the_fault() {
    let first = messages()[2].encode();
    let second = messages()[3].encode();
    let good: Vec<u8> = [first.clone(), second.clone()].concat();
    let at = first.len() as u64;

    // Cut inside the second header, then inside its payload.
    let (off, why) = malformed_at(&good[..first.len() + 5]);
    assert_eq!(off, at + 5, "{why}");
    assert!(why.contains("inside a header"), "{why}");
    assert_eq!(second.len(), HEADER_LEN + 10);
    let (off, why) = malformed_at(&good[..good.len() - 1]);
    assert_eq!(off, at + HEADER_LEN as u64 + 9, "{why}");
    assert!(why.contains("inside a payload"), "{why}");

    // Wrong magic, version, reserved bytes, kind, length.
    let mut b = good.clone();
    b[first.len()] = b'X';
    assert_eq!(malformed_at(&b).0, at);
    let mut b = good.clone();
    b[first.len() + 4] = 9;
    let (off, why) = malformed_at(&b);
    assert!(off == at + 4 && why.contains("version 9"), "{off} {why}");
    let mut b = good.clone();
    b[first.len() + 6] = 1;
    assert_eq!(malformed_at(&b).0, at + 6);
    let mut b = good.clone();
    b[first.len() + 5] = 99;
    let (off, why) = malformed_at(&b);
    assert!(off == at + 5 && why.contains("kind 99"), "{off} {why}");
    let mut b = good.clone();
    b[first.len() + 8..first.len() + 12].copy_from_slice(&(MAX_PAYLOAD + 1).to_le_bytes());
    assert_eq!(malformed_at(&b).0, at + 8);

    // A device message too short for its ids; a description that is not JSON.
    let mut short = messages()[2].encode();
    short.truncate(HEADER_LEN + 4);
    short[8..12].copy_from_slice(&4u32.to_le_bytes());
    assert!(malformed_at(&short).1.contains("at least 10"));
    let mut bad = messages()[0].encode();
    let n = bad.len();
    bad[n - 1] = b'!';
    let (off, why) = malformed_at(&bad);
    assert!(off == (HEADER_LEN + 10) as u64 && why.contains("description"), "{off} {why}");
}

#[test]
fn random_bytes_never_panic_the_reader() {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
    let good: Vec<u8> = messages().iter().flat_map(Message::encode).collect();
    for round in 0..2000 {
        let mut b = if round % 2 == 0 {
            (0..rng.gen_range(0..200)).map(|_| rng.gen::<u8>()).collect::<Vec<u8>>()
        } else {
            good.clone()
        };
        // Flip a few bytes of a good stream, or keep the random one.
        for _ in 0..rng.gen_range(1..4) {
            if !b.is_empty() {
                let i = rng.gen_range(0..b.len());
                b[i] = rng.gen();
            }
        }
        let _ = read_all(&b);
    }
}
