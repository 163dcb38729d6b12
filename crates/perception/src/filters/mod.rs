//! Signal filters for the perception layer: the One Euro filter for contact position and
//! pressure, the Madgwick/Mahony AHRS filters for IMU attitude, and gyro-bias estimation
//! at rest ([`GyroBiasEstimator`]); an IMU log run through an AHRS filter ([`ahrs_csv`]).

pub mod ahrs;
pub mod ahrs_csv;
pub mod gyro_bias;
pub mod one_euro;

pub use ahrs_csv::{ahrs_csv, AhrsCsvError, AhrsFilter};
pub use gyro_bias::{GyroBiasEstimator, GyroBiasParams};
pub use one_euro::{
    filter_csv, smoothing_factor, CsvSummary, OneEuroError, OneEuroFilter, OneEuroParams, RateSource, CSV_OUTPUT_HEADER,
};
