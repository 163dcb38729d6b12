//! Typed values of the enum-like flags several commands share, parsed by clap (so a bad
//! value is rejected with the list of good ones) and mapped onto the libraries' types.

use clap::ValueEnum;
use selvedge_perception::device::SerialProtocol;

/// `--protocol`: the byte protocol of a serial IMU.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProtocolFlag {
    /// WitMotion's standard 11-byte packets.
    Witmotion,
    /// The Selvedge COBS + CRC-16 framing (docs/serial-framing.md).
    Selvedge,
}

impl ProtocolFlag {
    /// The library's protocol.
    pub fn protocol(self) -> SerialProtocol {
        match self {
            ProtocolFlag::Witmotion => SerialProtocol::Witmotion,
            ProtocolFlag::Selvedge => SerialProtocol::Selvedge,
        }
    }
}

/// `--algorithm`: the attitude filter.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum AlgorithmFlag {
    /// Madgwick's gradient-descent filter.
    Madgwick,
    /// Mahony's explicit complementary filter.
    Mahony,
}
