//! Signal filters for the perception layer. Today: the One Euro filter for contact
//! position and pressure; the Madgwick/Mahony AHRS filters for IMU attitude come later.

pub mod ahrs;
pub mod one_euro;

pub use one_euro::{
    filter_csv, smoothing_factor, CsvSummary, OneEuroError, OneEuroFilter, OneEuroParams, RateSource, CSV_OUTPUT_HEADER,
};
