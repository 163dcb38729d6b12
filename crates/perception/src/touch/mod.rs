//! Touch: decoded HID reports → contact frames (hybrid mode included, [`frame`]) →
//! tracked, resampled and filtered contacts at every tick ([`tracker`]).

pub mod frame;
pub mod tracker;

pub use frame::{AssemblerStats, ContactScale, ScaledContact, TouchFrame, TouchFrameAssembler};
pub use tracker::{ContactTracker, TrackerParams, TrackerStats};
