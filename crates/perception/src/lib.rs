//! Selvedge's perception layer: everything between a visitor's finger (or a tilted
//! station) and the plain-data [`selvedge_types`] messages the rest of the station consumes.
//!
//! Bytes come in as [`device::DeviceEvent`]s — from the real driver threads in
//! [`drivers`] (hidraw via hidapi, serial via serialport, reconnect with backoff) or from a
//! replay — and [`pipeline::PerceptionPipeline`] turns them into one
//! [`selvedge_types::InputFrame`] per 1 ms tick (DESIGN §2, §5):
//! - [`hid`]: the report-descriptor parser, the multitouch layout, decoder and encoder;
//! - [`touch`]: frames from reports (hybrid mode), tracking, resampling and filtering;
//! - [`serial`]: the WitMotion and Selvedge (COBS + CRC-16) decoders; [`imu`]: samples →
//!   gyro bias at rest → AHRS attitude;
//! - [`time`]: device → station clock alignment and the resampler's [`time::SampleTrack`];
//! - [`filters`]: One Euro, Madgwick, Mahony, gyro-bias estimation; [`gestures`]: tap,
//!   press, drag, pinch, rotate.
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
