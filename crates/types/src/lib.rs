//! Plain-data types that cross Selvedge's layers: timestamps, the [`Clock`] trait, the
//! file formats every layer shares (`scene.toml`, displacement fields) and the
//! [`DeformationState`] the physics step hands the renderer, and the [`InputFrame`] the
//! perception layer hands the physics step once per 1 ms tick.
//!
//! This crate depends on nothing else in the workspace and holds no handles or locks, so
//! everything here can travel over channels, be recorded and be replayed.

pub mod camera;
pub mod clock;
pub mod deformation;
pub mod input;
pub mod load;
pub mod materials;
pub mod scene;
pub mod sequence;

pub use camera::{Aabb, Camera, Projection, Ray};
pub use clock::{Clock, MonotonicClock, Timestamp, VirtualClock};
pub use deformation::{DeformationState, MaterialRegion, SheetChange};
pub use input::{Attitude, Contact, ContactPhase, GestureEvent, InputFrame, Staleness};
