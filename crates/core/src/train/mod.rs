//! Training: Adam over rays drawn from all training images, with the occupancy grid
//! refreshed from the field as it learns (`trainer`), run within a step or time budget
//! with a held-out score along the way (`session`), from a dataset and a fresh model
//! (`setup`).

pub mod adam;
pub mod session;
pub mod setup;
pub mod trainer;

pub use adam::{Adam, AdamParams};
pub use session::{train_within, Budget, CurvePoint, Holdout, TrainEvent, TrainOutcome};
pub use setup::{SetupError, TrainingSetup};
pub use trainer::{StepStats, Trainer};
