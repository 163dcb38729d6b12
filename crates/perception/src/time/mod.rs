//! Time: mapping device clocks onto the host's monotonic time ([`ClockAligner`]).

pub mod clock_aligner;

pub use clock_aligner::{AlignerParams, ClockAligner};
