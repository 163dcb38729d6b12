//! selvedge-core: the radiance-field engine of Selvedge.
//!
//! A multiresolution hash-grid NeRF (instant-ngp) on the CPU: datasets, the field
//! (encoding + MLPs), the occupancy grid that skips empty space, volume rendering,
//! training and checkpoints; the fabric's deformation applied to the field (`deform`),
//! the paper's deformation network (`network`) and the rest sheet fitted to a trained
//! density (`sheet_fit`). The CPU code here is the reference the GPU renderer in
//! `selvedge-display` must match.
//!
//! Depends on `selvedge-types` and `selvedge-physics`; must not depend on
//! `selvedge-perception`, `selvedge-mock`, `selvedge-display` or `selvedge-synth`
//! (training runs offline, without devices or a window).

pub mod analytic;
pub mod appearance;
pub mod checkpoint;
pub mod config;
pub mod dataset;
pub mod deform;
pub mod field;
pub mod hierarchical;
pub mod metrics;
pub mod model;
pub mod network;
pub mod occupancy;
pub mod render;
pub mod rgba;
pub mod sampler;
pub mod sheet_fit;
pub mod train;

pub use config::{HashGridConfig, ModelConfig, TrainConfig};
pub use model::NerfModel;
