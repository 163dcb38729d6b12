//! selvedge-core: the radiance-field engine of Selvedge.
//!
//! A multiresolution hash-grid NeRF (instant-ngp) on the CPU: cameras and datasets,
//! the field (encoding + MLPs), the occupancy grid that skips empty space, volume
//! rendering, training and checkpoints. The CPU code here is the reference the GPU
//! renderer in `selvedge-display` must match.
//!
//! Must not depend on `selvedge-perception` (training runs offline, without devices).

pub mod camera;
pub mod dataset;
pub mod metrics;
pub mod rgba;

pub use camera::{Aabb, Camera, Ray};
pub mod checkpoint;
pub mod config;
pub mod deform;
pub mod field;
pub mod model;
pub mod occupancy;
pub mod physics;
pub mod render;
pub mod sampler;
pub mod train;

pub use config::{HashGridConfig, ModelConfig, TrainConfig};
pub use model::NerfModel;
