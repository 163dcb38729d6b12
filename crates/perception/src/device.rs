//! What a device source — a real driver thread or a replayed recording — hands the
//! perception pipeline: raw bytes stamped with the station-clock time they arrived, and
//! the comings and goings of devices. Decoding happens downstream, in one place, so a
//! replay goes through exactly the code a live device does.

use selvedge_types::Timestamp;

/// A station-local handle for one attached device (stable across reconnects of the same
/// configured device).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize)]
pub struct DeviceId(pub u16);

/// The byte protocol a serial device speaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SerialProtocol {
    /// WitMotion's standard 11-byte packets.
    Witmotion,
    /// The Selvedge COBS + CRC-16 framing (docs/serial-framing.md).
    Selvedge,
}

impl SerialProtocol {
    /// The protocol's name as used on the command line and in capture headers.
    pub fn name(self) -> &'static str {
        match self {
            SerialProtocol::Witmotion => "witmotion",
            SerialProtocol::Selvedge => "selvedge",
        }
    }

    /// Parses a name written by [`SerialProtocol::name`].
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "witmotion" => Some(SerialProtocol::Witmotion),
            "selvedge" => Some(SerialProtocol::Selvedge),
            _ => None,
        }
    }
}

/// What kind of device it is, with what a decoder needs to read its bytes.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum DeviceKind {
    /// A HID device; its report descriptor says how to read its reports.
    Hid {
        /// The report descriptor bytes.
        descriptor: Vec<u8>,
    },
    /// A serial device.
    Serial {
        /// Its protocol.
        protocol: SerialProtocol,
        /// Baud rate.
        baud: u32,
    },
}

/// A device as a source announces it.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct DeviceDescription {
    /// Human-readable name (product string, or the recording's `N:` line).
    pub name: String,
    /// Where it is attached (hidraw path, tty path, or the recording's file name).
    pub path: String,
    /// What it is.
    pub kind: DeviceKind,
}

/// One message from a device source.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DeviceEvent {
    /// A device is (again) attached and readable.
    Connected {
        /// Which device.
        device: DeviceId,
        /// What it is.
        description: DeviceDescription,
        /// When it was opened.
        at: Timestamp,
    },
    /// Bytes as read: one input report for HID (report ID first when the device uses
    /// IDs), any run of bytes for serial.
    Data {
        /// Which device.
        device: DeviceId,
        /// When the read returned, on the station clock.
        arrived: Timestamp,
        /// The bytes.
        bytes: Vec<u8>,
    },
    /// The device went away (unplugged, read error); its source is retrying.
    Disconnected {
        /// Which device.
        device: DeviceId,
        /// When it was noticed.
        at: Timestamp,
        /// Why, for the log.
        reason: String,
    },
}

impl DeviceEvent {
    /// The device the event is about.
    pub fn device(&self) -> DeviceId {
        match self {
            DeviceEvent::Connected { device, .. }
            | DeviceEvent::Data { device, .. }
            | DeviceEvent::Disconnected { device, .. } => *device,
        }
    }

    /// When it happened on the station clock.
    pub fn time(&self) -> Timestamp {
        match self {
            DeviceEvent::Connected { at, .. } | DeviceEvent::Disconnected { at, .. } => *at,
            DeviceEvent::Data { arrived, .. } => *arrived,
        }
    }
}
