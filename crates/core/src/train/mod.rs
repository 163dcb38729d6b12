//! Training: Adam over rays drawn from all training images, with the occupancy grid
//! refreshed from the field as it learns.

pub mod adam;
pub mod trainer;

pub use adam::{Adam, AdamParams};
pub use trainer::{StepStats, Trainer};
