//! Time: mapping device clocks onto the host's monotonic time ([`ClockAligner`]) and
//! reading signals back at uniform ticks ([`SampleTrack`], the resampler's building block).

pub mod clock_aligner;
pub mod resample;

pub use clock_aligner::{AlignerParams, ClockAligner};
pub use resample::{slerp, Interpolate, Orientation, Resampled, SampleTrack};
