//! Synthetic gestures → device recordings with exact ground truth (DESIGN §1).
//!
//! A [`GestureScript`] (TOML) lists timed touch actions in normalised screen coordinates
//! (x, y in [0, 1], y down, as the digitizer's logical range runs) and IMU actions.
//! [`HidGenerator`] turns the touch actions into the input reports a chosen real
//! multitouch descriptor would send (a hid-recorder [`Recording`]); [`ImuGenerator`] turns
//! the tilts into a serial capture (WitMotion or Selvedge framing). Each also returns the
//! ground truth ([`HidTruth`], [`ImuTruth`]) so aligners, resamplers, filters and the
//! gesture recogniser can be scored against what really happened.
//!
//! Time model. True time `t` (seconds from the start of the recording) is the host's
//! timeline. The device clock runs at `1 + drift_ppm·10⁻⁶` times true rate from
//! `device_clock_start_s`; the device samples when its clock reaches a multiple of its
//! period, so sample `n` is at device time `device_clock_start_s + n / rate` and at true
//! time `n / (rate · (1 + drift))`. Each report or serial chunk arrives at
//! `t + latency + jitter` (jitter exponential with mean `jitter_ms`, seeded), never before
//! the previous one (a USB or UART link is first in, first out); that arrival time,
//! rounded to the microsecond, is its `E:` time.
//!
//! HID reports. A finger appears in the first frame at or after its touch-down and is
//! reported (tip 1) until the first frame at or after its lift-off, which reports it once
//! more with tip 0 (and pressure at the range minimum); its Contact ID is free from the
//! next frame. IDs are the smallest free value from the field's logical minimum, going
//! past a declared maximum as far as the field's bits allow when more fingers are down
//! (real firmware does: the Steam Deck declares 0..=1). X/Y are scaled into their logical
//! range; Confidence and In Range are 1; Scan Time is the device clock in 100 µs ticks,
//! wrapping past the field's range; unused slots are zero. A frame with more fingers than
//! the report has slots uses hybrid mode (Microsoft's multitouch spec): consecutive
//! reports with the same scan time, the first carrying the frame's Contact Count, the
//! others 0 (without a Contact Count field: one report per slot-full, as serial-mode
//! devices send them).
//!
//! Deterministic: the same script and seed give byte-identical recordings.
//!
//! Script format (every table and key optional unless marked; unknown keys are errors):
//! ```toml
//! [options]
//! seed = 7                  # jitter and noise
//! rate_hz = 120             # HID report rate
//! imu_rate_hz = 100         # IMU sample rate
//! drift_ppm = 50            # device clock runs fast by 50 ppm (negative: slow)
//! device_clock_start_s = 0  # device clock at true time 0 (scan time wraps from here)
//! latency_ms = 0.5          # constant transport delay
//! jitter_ms = 1.0           # mean of the exponential transport delay on top
//! pressure = 0.5            # fraction of the Tip Pressure range, where the report has one
//! contact_size = 0.02       # Width/Height as a fraction of their logical range
//! gyro_bias_deg_s = [0.5, -0.2, 0.1]
//! gyro_noise_deg_s = 0.05   # standard deviation per axis
//! accel_noise_g = 0.002
//! temperature_c = 25.0
//!
//! [[tap]]                   # at, start_s required; duration_s default 0.08
//! at = [0.5, 0.5]
//! start_s = 0.2
//! [[press]]                 # a finger held still
//! at = [0.3, 0.7]
//! start_s = 1.0
//! duration_s = 1.5
//! pressure = 0.9            # optional per touch action
//! [[drag]]                  # constant speed from → to
//! from = [0.2, 0.3]
//! to = [0.8, 0.3]
//! start_s = 3.0
//! duration_s = 0.8
//! [[pinch]]                 # two fingers at centre ± r·(cos a, sin a), r linear in time
//! centre = [0.5, 0.5]
//! radius_from = 0.1
//! radius_to = 0.3
//! angle_deg = 30            # default 0 (a from +x towards +y, i.e. clockwise on screen)
//! start_s = 4.0
//! duration_s = 1.0
//! [[rotate]]                # two fingers at centre ± r·(cos a, sin a), a linear in time
//! centre = [0.5, 0.5]
//! radius = 0.2
//! angle_from_deg = 0
//! angle_to_deg = 90
//! start_s = 5.5
//! duration_s = 1.0
//! [[touches]]               # N fingers, each along its polyline at constant speed
//! start_s = 7.0
//! duration_s = 2.0
//! paths = [[[0.1, 0.1], [0.1, 0.9]], [[0.2, 0.1], [0.2, 0.9], [0.3, 0.5]]]
//! [[tilt]]                  # IMU: rotate about a world axis (z up), raised-cosine profile
//! axis = [1, 0, 0]
//! angle_deg = 30
//! start_s = 0.5
//! duration_s = 1.0
//! [[rest]]                  # IMU: hold still (extends the capture)
//! start_s = 1.5
//! duration_s = 2.0
//! ```

mod hid;
mod imu;
mod script;
#[cfg(test)]
mod tests;
mod timing;

use selvedge_perception::hid::{DescriptorError, EncodeError};

pub use hid::{HidGenerator, HidSession, HidTruth, TruthContact, TruthEvent, TruthFrame, TruthSample};
pub use imu::{ImuGenerator, ImuSession, ImuTruth, ImuTruthSample};
pub use script::{Drag, GestureScript, Motion, Pinch, Press, Rest, Rotate, ScriptOptions, Tap, Tilt, Touches};
pub use timing::MAX_SAMPLES;

/// Why a script could not be read or a recording generated.
#[derive(Debug, thiserror::Error)]
pub enum GeneratorError {
    /// The script file could not be read.
    #[error("{origin}: {source}")]
    Io {
        /// The file.
        origin: String,
        /// The operating-system error.
        #[source]
        source: std::io::Error,
    },
    /// The script is not valid TOML for this schema (unknown key, wrong type, ...); the
    /// message names the key, line and column.
    #[error("{origin}: {message}")]
    Toml {
        /// The file.
        origin: String,
        /// The TOML parser's message.
        message: String,
    },
    /// A value is out of range.
    #[error("{origin}: {key}: {message}")]
    Invalid {
        /// The file.
        origin: String,
        /// The key, e.g. `drag[1].from` or `options.rate_hz`.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// The report descriptor does not parse.
    #[error("report descriptor: {0}")]
    Descriptor(#[from] DescriptorError),
    /// The descriptor has no multitouch input report with X, Y and a tip switch or
    /// contact ID.
    #[error("the report descriptor has no multitouch input report with X, Y and a tip switch or contact ID")]
    NoTouchReport,
    /// The requested report ID is not one of the descriptor's touch reports.
    #[error("report {0} is not a multitouch input report of this descriptor (it has {1})")]
    UnknownReport(u8, String),
    /// The script has nothing for this generator.
    #[error("{origin}: the script has no {what} actions")]
    NoActions {
        /// The file.
        origin: String,
        /// `touch` or `IMU`.
        what: &'static str,
    },
    /// More fingers down at once than the device can report.
    #[error("{origin}: at {time_s:.4} s {active} contacts are down, the device reports at most {max} ({why})")]
    TooManyContacts {
        /// The file.
        origin: String,
        /// True time of the frame.
        time_s: f64,
        /// Contacts down.
        active: usize,
        /// The device's limit.
        max: i64,
        /// Which field limits it, with its range.
        why: String,
    },
    /// A report could not be encoded (a field that cannot carry the value).
    #[error("{origin}: frame at {time_s:.4} s: {source}")]
    Encode {
        /// The file.
        origin: String,
        /// True time of the frame.
        time_s: f64,
        /// The encoder's error.
        #[source]
        source: EncodeError,
    },
}
