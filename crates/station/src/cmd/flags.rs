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

/// `--rotate-light-deg YAW,PITCH`: a turn of the room's light, yaw about the world's up
/// axis (+y) after pitch about +x, in degrees; the same flag moves the generator's light
/// (`selvedge scene`) and a lit model's (`selvedge render`), so the two can be compared.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LightTurn {
    /// Degrees about +y.
    pub yaw_deg: f64,
    /// Degrees about +x.
    pub pitch_deg: f64,
}

impl LightTurn {
    /// The rotation R = R_y(yaw) · R_x(pitch) (world axes): a light from l now comes from R·l.
    pub fn rotation(&self) -> glam::DMat3 {
        glam::DMat3::from_rotation_y(self.yaw_deg.to_radians())
            * glam::DMat3::from_rotation_x(self.pitch_deg.to_radians())
    }
}

impl std::str::FromStr for LightTurn {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let parts: Vec<&str> = s.split(',').map(str::trim).collect();
        let [yaw, pitch] = parts[..] else {
            return Err(format!("{s:?}: expected YAW,PITCH in degrees, e.g. 30,-10"));
        };
        let num = |v: &str, what: &str| -> Result<f64, String> {
            let x: f64 = v.parse().map_err(|_| format!("{what} {v:?} is not a number"))?;
            if x.is_finite() && x.abs() <= 360.0 {
                Ok(x)
            } else {
                Err(format!("{what} {v} must be within ±360 degrees"))
            }
        };
        Ok(LightTurn { yaw_deg: num(yaw, "yaw")?, pitch_deg: num(pitch, "pitch")? })
    }
}
