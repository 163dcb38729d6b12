//! Mock devices for Selvedge: replay recorded device streams through the same decoders the
//! real drivers use, so CI and bench tests exercise the real perception code without
//! hardware (DESIGN §1, §8).
//!
//! - [`recording`]: the reader and writer of hid-recorder text recordings (`N:`, `I:`,
//!   `R:`, `E:` lines) and of serial captures in the same style;
//! - [`replay`]: recordings as devices, merged in time and run through the perception
//!   pipeline on a virtual clock (deterministic) or paced on a real one;
//! - [`pty`]: the virtual serial port — a pty pair whose slave path the real serial
//!   driver opens, fed with a capture's bytes at their recorded pace or all at once;
//! - [`capture`]: a live driver's events turned into a recording (`selvedge record`);
//! - [`generator`]: scripted gestures (TOML) → recordings for a chosen real HID
//!   descriptor or serial IMU protocol, with exact ground truth.
//!
//! Layering: depends on `selvedge-types` and `selvedge-perception` only; it must NOT depend
//! on `selvedge-core`. Replay time comes from the recording's timestamps (driving a
//! `selvedge_types::VirtualClock`), never `Instant::now`.

pub mod capture;
pub mod generator;
#[cfg(unix)]
pub mod pty;
pub mod recording;
pub mod replay;

pub use capture::Capture;
pub use generator::{GestureScript, HidGenerator, HidSession, HidTruth, ImuGenerator, ImuSession, ImuTruth};
pub use recording::{
    DeviceInfo, OtherLine, RecordedEvent, Recording, RecordingError, RecordingLine, RecordingLines, SerialHeader,
};
