//! Selvedge's perception layer: everything between a visitor's finger (or a tilted
//! station) and the plain-data [`selvedge_types`] messages the rest of the station consumes.
//!
//! It will hold the device drivers (USB HID multitouch digitizer via hidapi, serial IMU and
//! force sensors), the protocol decoders (HID report descriptors and input reports,
//! WitMotion and the Selvedge COBS framing), clock alignment of device time to host time,
//! the 1 kHz resampler, filters and gesture recognition (DESIGN §5). Most of that arrives in
//! a later issue; today the crate provides the [`filters`] module with the One Euro filter
//! and its streaming CSV driver, [`hid`]: the report-descriptor parser and the
//! multitouch decoder, and [`serial`]: the WitMotion decoder.
//! [`drivers`] holds the real device threads (hidraw via hidapi, serial via serialport)
//! with reconnect backoff, and `list_devices` for what is attached.
//!
//! Layering: this crate must NOT depend on `selvedge-core` (perception records and replays
//! without a model; the core trains offline without devices). Both may use
//! `selvedge-types`. Time comes from a `selvedge_types::Clock` or from sample timestamps,
//! never from `Instant::now`, so replays are deterministic. Nothing a device sends may panic.

pub mod device;
pub mod drivers;
pub mod filters;
pub mod gestures;
pub mod hid;
pub mod imu;
pub mod pipeline;
pub mod serial;
pub mod time;
pub mod touch;

pub use filters::{OneEuroError, OneEuroFilter, OneEuroParams};

#[cfg(test)]
mod tests {
    /// DESIGN §1: perception and core do not depend on each other.
    #[test]
    fn does_not_depend_on_core() {
        let manifest = include_str!("../Cargo.toml");
        assert!(!manifest.contains("selvedge-core"), "selvedge-perception must not depend on selvedge-core");
    }
}
