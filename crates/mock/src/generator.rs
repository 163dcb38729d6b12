//! Synthetic gestures → device recordings with exact ground truth (DESIGN §1, issue 4).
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

use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use selvedge_perception::device::SerialProtocol;
use selvedge_perception::hid::multitouch::{ElementRef, SlotLayout, TouchReportLayout};
use selvedge_perception::hid::{
    ContactValues, DescriptorError, EncodeError, MultitouchLayout, RangeCheck, ReportDescriptor, TouchReport,
};
use selvedge_perception::serial::selvedge::encode_frame;
use selvedge_perception::serial::witmotion::{encode_packet, WitmotionPacket};
use serde::{Deserialize, Serialize};

use crate::recording::{DeviceInfo, RecordedEvent, Recording, SerialHeader};

// ---------------------------------------------------------------------------------------
// The script.

/// A scripted session: options plus timed touch and IMU actions (format in the module
/// docs). Read with [`GestureScript::read`] or [`GestureScript::from_toml`], which check
/// every value.
#[derive(Debug, Clone, PartialEq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct GestureScript {
    /// Rates, clocks, transport, noise, seed.
    #[serde(default)]
    pub options: ScriptOptions,
    /// Short touches.
    #[serde(default)]
    pub tap: Vec<Tap>,
    /// Held touches.
    #[serde(default)]
    pub press: Vec<Press>,
    /// One finger moving along a line.
    #[serde(default)]
    pub drag: Vec<Drag>,
    /// Two fingers moving apart or together.
    #[serde(default)]
    pub pinch: Vec<Pinch>,
    /// Two fingers turning about a centre.
    #[serde(default)]
    pub rotate: Vec<Rotate>,
    /// N simultaneous fingers on polylines.
    #[serde(default)]
    pub touches: Vec<Touches>,
    /// IMU rotations.
    #[serde(default)]
    pub tilt: Vec<Tilt>,
    /// IMU still periods.
    #[serde(default)]
    pub rest: Vec<Rest>,
    /// Where the script came from (file name), for error messages; not part of the TOML.
    #[serde(skip)]
    pub origin: String,
}

/// `[options]`: how the simulated devices sample, drift, jitter and err.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScriptOptions {
    /// Seed of the jitter and noise generator (rand_pcg Pcg64).
    pub seed: u64,
    /// HID report rate, Hz (device clock).
    pub rate_hz: f64,
    /// IMU sample rate, Hz (device clock).
    pub imu_rate_hz: f64,
    /// Device clock rate error, parts per million (positive: the device clock runs fast).
    pub drift_ppm: f64,
    /// Device clock reading at true time 0, seconds.
    pub device_clock_start_s: f64,
    /// Constant transport delay, ms.
    pub latency_ms: f64,
    /// Mean of the exponential transport delay added to `latency_ms`, ms (0: none).
    pub jitter_ms: f64,
    /// Default tip pressure as a fraction of the Tip Pressure field's range.
    pub pressure: f64,
    /// Contact width and height as a fraction of the Width / Height fields' ranges.
    pub contact_size: f64,
    /// Constant gyro bias, °/s, sensor axes.
    pub gyro_bias_deg_s: [f64; 3],
    /// Gyro white noise, standard deviation per axis, °/s.
    pub gyro_noise_deg_s: f64,
    /// Accelerometer white noise, standard deviation per axis, g.
    pub accel_noise_g: f64,
    /// Temperature the IMU reports, °C.
    pub temperature_c: f64,
}

impl Default for ScriptOptions {
    fn default() -> Self {
        ScriptOptions {
            seed: 0,
            rate_hz: 120.0,
            imu_rate_hz: 100.0,
            drift_ppm: 0.0,
            device_clock_start_s: 0.0,
            latency_ms: 0.0,
            jitter_ms: 0.0,
            pressure: 0.5,
            contact_size: 0.02,
            gyro_bias_deg_s: [0.0; 3],
            gyro_noise_deg_s: 0.0,
            accel_noise_g: 0.0,
            temperature_c: 25.0,
        }
    }
}

fn default_tap_s() -> f64 {
    0.08
}

/// `[[tap]]`: a short touch at one point.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Tap {
    /// Where, normalised.
    pub at: [f64; 2],
    /// Finger down, s.
    pub start_s: f64,
    /// Time down, s (default 0.08).
    #[serde(default = "default_tap_s")]
    pub duration_s: f64,
    /// Tip pressure (fraction of the range); default `options.pressure`.
    pub pressure: Option<f64>,
}

/// `[[press]]`: a finger held still.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Press {
    /// Where, normalised.
    pub at: [f64; 2],
    /// Finger down, s.
    pub start_s: f64,
    /// Time down, s.
    pub duration_s: f64,
    /// Tip pressure (fraction of the range); default `options.pressure`.
    pub pressure: Option<f64>,
}

/// `[[drag]]`: one finger from → to at constant speed.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Drag {
    /// Start point, normalised.
    pub from: [f64; 2],
    /// End point, normalised.
    pub to: [f64; 2],
    /// Finger down, s.
    pub start_s: f64,
    /// Time down, s.
    pub duration_s: f64,
    /// Tip pressure (fraction of the range); default `options.pressure`.
    pub pressure: Option<f64>,
}

/// `[[pinch]]`: two fingers at `centre ± r·(cos a, sin a)`, r going linearly from
/// `radius_from` to `radius_to` (normalised units, per axis).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Pinch {
    /// Centre, normalised.
    pub centre: [f64; 2],
    /// Half the finger distance at the start.
    pub radius_from: f64,
    /// Half the finger distance at the end.
    pub radius_to: f64,
    /// Finger axis, degrees from +x towards +y (default 0).
    #[serde(default)]
    pub angle_deg: f64,
    /// Fingers down, s.
    pub start_s: f64,
    /// Time down, s.
    pub duration_s: f64,
    /// Tip pressure (fraction of the range); default `options.pressure`.
    pub pressure: Option<f64>,
}

/// `[[rotate]]`: two fingers at `centre ± radius·(cos a, sin a)`, a going linearly from
/// `angle_from_deg` to `angle_to_deg` (from +x towards +y).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Rotate {
    /// Centre, normalised.
    pub centre: [f64; 2],
    /// Half the finger distance.
    pub radius: f64,
    /// Finger axis at the start, degrees.
    pub angle_from_deg: f64,
    /// Finger axis at the end, degrees.
    pub angle_to_deg: f64,
    /// Fingers down, s.
    pub start_s: f64,
    /// Time down, s.
    pub duration_s: f64,
    /// Tip pressure (fraction of the range); default `options.pressure`.
    pub pressure: Option<f64>,
}

/// `[[touches]]`: N fingers down together, each moving along its polyline at constant
/// speed (a one-point path holds still).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Touches {
    /// One polyline per finger, normalised points.
    pub paths: Vec<Vec<[f64; 2]>>,
    /// Fingers down, s.
    pub start_s: f64,
    /// Time down, s.
    pub duration_s: f64,
    /// Tip pressure (fraction of the range); default `options.pressure`.
    pub pressure: Option<f64>,
}

/// `[[tilt]]`: the IMU turns by `angle_deg` about the world axis `axis` (z up) over
/// `duration_s`, with a raised-cosine angle profile (zero rate at both ends).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Tilt {
    /// Rotation axis, world frame (need not be unit length).
    pub axis: [f64; 3],
    /// Rotation angle, degrees (right-handed about `axis`).
    pub angle_deg: f64,
    /// Start, s.
    pub start_s: f64,
    /// Duration, s.
    pub duration_s: f64,
}

/// `[[rest]]`: the IMU holds still (no motion; extends the capture).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Rest {
    /// Start, s.
    pub start_s: f64,
    /// Duration, s.
    pub duration_s: f64,
}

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

impl GestureScript {
    /// Reads and checks the script at `path`.
    pub fn read(path: &Path) -> Result<Self, GeneratorError> {
        let origin = path.display().to_string();
        let text =
            std::fs::read_to_string(path).map_err(|source| GeneratorError::Io { origin: origin.clone(), source })?;
        Self::from_toml(&text, &origin)
    }

    /// Parses and checks script text; `origin` names it in errors.
    pub fn from_toml(text: &str, origin: &str) -> Result<Self, GeneratorError> {
        let mut s: GestureScript = toml::from_str(text)
            .map_err(|e| GeneratorError::Toml { origin: origin.to_string(), message: e.to_string() })?;
        s.origin = origin.to_string();
        s.validate()?;
        Ok(s)
    }

    fn origin(&self) -> &str {
        if self.origin.is_empty() {
            "<script>"
        } else {
            &self.origin
        }
    }

    /// Checks every value: positions on the screen, positive durations, sane rates,
    /// non-overlapping tilts. The error names the key.
    pub fn validate(&self) -> Result<(), GeneratorError> {
        let bad =
            |key: String, message: String| GeneratorError::Invalid { origin: self.origin().to_string(), key, message };
        let o = &self.options;
        let finite = |key: &str, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(bad(format!("options.{key}"), format!("{v} is not a finite number")))
            }
        };
        for (k, v, lo, hi) in [
            ("rate_hz", o.rate_hz, 1e-3, 1e5),
            ("imu_rate_hz", o.imu_rate_hz, 1e-3, 1e5),
            ("drift_ppm", o.drift_ppm, -1e4, 1e4),
            ("device_clock_start_s", o.device_clock_start_s, 0.0, 1e6),
            ("latency_ms", o.latency_ms, 0.0, 1e4),
            ("jitter_ms", o.jitter_ms, 0.0, 1e4),
            ("pressure", o.pressure, 0.0, 1.0),
            ("contact_size", o.contact_size, 0.0, 1.0),
            ("gyro_noise_deg_s", o.gyro_noise_deg_s, 0.0, 1e4),
            ("accel_noise_g", o.accel_noise_g, 0.0, 100.0),
            ("temperature_c", o.temperature_c, -300.0, 300.0),
        ] {
            finite(k, v)?;
            if !(lo..=hi).contains(&v) {
                return Err(bad(format!("options.{k}"), format!("{v} is outside [{lo}, {hi}]")));
            }
        }
        for (i, b) in o.gyro_bias_deg_s.iter().enumerate() {
            if !b.is_finite() || b.abs() > 2000.0 {
                return Err(bad(format!("options.gyro_bias_deg_s[{i}]"), format!("{b} is outside [-2000, 2000]")));
            }
        }
        let time = |key: String, start: f64, dur: f64| {
            if !(start.is_finite() && (0.0..=1e6).contains(&start)) {
                return Err(bad(format!("{key}.start_s"), format!("{start} is outside [0, 1e6]")));
            }
            if !(dur.is_finite() && dur > 0.0 && dur <= 1e6) {
                return Err(bad(format!("{key}.duration_s"), format!("{dur} must be positive (and at most 1e6)")));
            }
            Ok(())
        };
        let pressure = |key: String, p: Option<f64>| match p {
            Some(p) if !(p.is_finite() && (0.0..=1.0).contains(&p)) => {
                Err(bad(format!("{key}.pressure"), format!("{p} is outside [0, 1]")))
            }
            _ => Ok(()),
        };
        let point = |key: String, p: [f64; 2]| {
            for (c, v) in ["x", "y"].iter().zip(p) {
                if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                    return Err(bad(key, format!("{c} = {v} is outside [0, 1] (normalised screen coordinates)")));
                }
            }
            Ok(())
        };
        let radius = |key: String, r: f64| {
            if r.is_finite() && (0.0..=1.0).contains(&r) {
                Ok(())
            } else {
                Err(bad(key, format!("{r} is outside [0, 1]")))
            }
        };
        for (i, a) in self.tap.iter().enumerate() {
            let k = format!("tap[{i}]");
            time(k.clone(), a.start_s, a.duration_s)?;
            pressure(k.clone(), a.pressure)?;
            point(format!("{k}.at"), a.at)?;
        }
        for (i, a) in self.press.iter().enumerate() {
            let k = format!("press[{i}]");
            time(k.clone(), a.start_s, a.duration_s)?;
            pressure(k.clone(), a.pressure)?;
            point(format!("{k}.at"), a.at)?;
        }
        for (i, a) in self.drag.iter().enumerate() {
            let k = format!("drag[{i}]");
            time(k.clone(), a.start_s, a.duration_s)?;
            pressure(k.clone(), a.pressure)?;
            point(format!("{k}.from"), a.from)?;
            point(format!("{k}.to"), a.to)?;
        }
        for (i, a) in self.pinch.iter().enumerate() {
            let k = format!("pinch[{i}]");
            time(k.clone(), a.start_s, a.duration_s)?;
            pressure(k.clone(), a.pressure)?;
            point(format!("{k}.centre"), a.centre)?;
            radius(format!("{k}.radius_from"), a.radius_from)?;
            radius(format!("{k}.radius_to"), a.radius_to)?;
            if !a.angle_deg.is_finite() {
                return Err(bad(format!("{k}.angle_deg"), format!("{} is not finite", a.angle_deg)));
            }
        }
        for (i, a) in self.rotate.iter().enumerate() {
            let k = format!("rotate[{i}]");
            time(k.clone(), a.start_s, a.duration_s)?;
            pressure(k.clone(), a.pressure)?;
            point(format!("{k}.centre"), a.centre)?;
            radius(format!("{k}.radius"), a.radius)?;
            for (n, v) in [("angle_from_deg", a.angle_from_deg), ("angle_to_deg", a.angle_to_deg)] {
                if !(v.is_finite() && v.abs() <= 1e5) {
                    return Err(bad(format!("{k}.{n}"), format!("{v} is outside [-1e5, 1e5]")));
                }
            }
        }
        for (i, a) in self.touches.iter().enumerate() {
            let k = format!("touches[{i}]");
            time(k.clone(), a.start_s, a.duration_s)?;
            pressure(k.clone(), a.pressure)?;
            if a.paths.is_empty() {
                return Err(bad(format!("{k}.paths"), "needs at least one path (one per finger)".into()));
            }
            for (f, path) in a.paths.iter().enumerate() {
                if path.is_empty() {
                    return Err(bad(format!("{k}.paths[{f}]"), "a path needs at least one point".into()));
                }
                for (j, p) in path.iter().enumerate() {
                    point(format!("{k}.paths[{f}][{j}]"), *p)?;
                }
            }
        }
        // Two-finger gestures: both fingers must stay on the screen all the way.
        for f in self.fingers() {
            for j in 0..=256 {
                let p = f.motion.at(j as f64 / 256.0);
                if !p.iter().all(|v| (-1e-9..=1.0 + 1e-9).contains(v)) {
                    return Err(bad(
                        f.action.clone(),
                        format!(
                            "finger {} leaves the screen at ({:.4}, {:.4}) (positions are normalised to [0, 1])",
                            f.finger, p[0], p[1]
                        ),
                    ));
                }
            }
        }
        let mut tilts: Vec<(usize, &Tilt)> = self.tilt.iter().enumerate().collect();
        for (i, a) in &tilts {
            let k = format!("tilt[{i}]");
            time(k.clone(), a.start_s, a.duration_s)?;
            let n = norm3(a.axis);
            if !(n.is_finite() && n > 1e-9) {
                return Err(bad(format!("{k}.axis"), format!("{:?} is not a usable rotation axis", a.axis)));
            }
            if !(a.angle_deg.is_finite() && a.angle_deg.abs() <= 1e5) {
                return Err(bad(format!("{k}.angle_deg"), format!("{} is outside [-1e5, 1e5]", a.angle_deg)));
            }
        }
        for (i, a) in self.rest.iter().enumerate() {
            time(format!("rest[{i}]"), a.start_s, a.duration_s)?;
        }
        tilts.sort_by(|a, b| a.1.start_s.total_cmp(&b.1.start_s));
        for w in tilts.windows(2) {
            let ((i, a), (j, b)) = (w[0], w[1]);
            if b.start_s < a.start_s + a.duration_s {
                return Err(bad(
                    format!("tilt[{j}].start_s"),
                    format!(
                        "tilt[{j}] starts at {} s, before tilt[{i}] ends at {} s (tilts must not overlap)",
                        b.start_s,
                        a.start_s + a.duration_s
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Every finger of every touch action, in script order (tap, press, drag, pinch,
    /// rotate, touches; fingers in order within an action).
    fn fingers(&self) -> Vec<Finger> {
        let o = &self.options;
        let mut out = Vec::new();
        let mut push = |action: String, finger: usize, start: f64, dur: f64, p: Option<f64>, motion: Motion| {
            out.push(Finger {
                action,
                finger,
                down_s: start,
                up_s: start + dur,
                pressure: p.unwrap_or(o.pressure),
                motion,
            });
        };
        for (i, a) in self.tap.iter().enumerate() {
            push(format!("tap[{i}]"), 0, a.start_s, a.duration_s, a.pressure, Motion::Line { from: a.at, to: a.at });
        }
        for (i, a) in self.press.iter().enumerate() {
            push(format!("press[{i}]"), 0, a.start_s, a.duration_s, a.pressure, Motion::Line { from: a.at, to: a.at });
        }
        for (i, a) in self.drag.iter().enumerate() {
            push(format!("drag[{i}]"), 0, a.start_s, a.duration_s, a.pressure, Motion::Line { from: a.from, to: a.to });
        }
        for (i, a) in self.pinch.iter().enumerate() {
            for f in 0..2 {
                let ang = a.angle_deg + 180.0 * f as f64;
                push(
                    format!("pinch[{i}]"),
                    f,
                    a.start_s,
                    a.duration_s,
                    a.pressure,
                    Motion::Polar {
                        centre: a.centre,
                        radius_from: a.radius_from,
                        radius_to: a.radius_to,
                        angle_from_deg: ang,
                        angle_to_deg: ang,
                    },
                );
            }
        }
        for (i, a) in self.rotate.iter().enumerate() {
            for f in 0..2 {
                let off = 180.0 * f as f64;
                push(
                    format!("rotate[{i}]"),
                    f,
                    a.start_s,
                    a.duration_s,
                    a.pressure,
                    Motion::Polar {
                        centre: a.centre,
                        radius_from: a.radius,
                        radius_to: a.radius,
                        angle_from_deg: a.angle_from_deg + off,
                        angle_to_deg: a.angle_to_deg + off,
                    },
                );
            }
        }
        for (i, a) in self.touches.iter().enumerate() {
            for (f, path) in a.paths.iter().enumerate() {
                push(
                    format!("touches[{i}]"),
                    f,
                    a.start_s,
                    a.duration_s,
                    a.pressure,
                    Motion::Path { points: path.clone() },
                );
            }
        }
        out
    }
}

struct Finger {
    action: String,
    finger: usize,
    down_s: f64,
    up_s: f64,
    pressure: f64,
    motion: Motion,
}

/// How a finger moves, as a function of the fraction `u` ∈ [0, 1] of its time down.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Motion {
    /// Straight from → to at constant speed (still when they are equal).
    Line {
        /// Start, normalised.
        from: [f64; 2],
        /// End, normalised.
        to: [f64; 2],
    },
    /// Along a polyline at constant speed.
    Path {
        /// The points, normalised.
        points: Vec<[f64; 2]>,
    },
    /// `centre + r·(cos a, sin a)` with r and a linear in u.
    Polar {
        /// Centre, normalised.
        centre: [f64; 2],
        /// Radius at u = 0.
        radius_from: f64,
        /// Radius at u = 1.
        radius_to: f64,
        /// Angle at u = 0, degrees from +x towards +y.
        angle_from_deg: f64,
        /// Angle at u = 1.
        angle_to_deg: f64,
    },
}

impl Motion {
    /// The normalised position at fraction `u` of the time down (clamped to [0, 1]).
    pub fn at(&self, u: f64) -> [f64; 2] {
        let u = if u.is_nan() { 0.0 } else { u.clamp(0.0, 1.0) };
        let lerp = |a: f64, b: f64| a + u * (b - a);
        match self {
            Motion::Line { from, to } => [lerp(from[0], to[0]), lerp(from[1], to[1])],
            Motion::Path { points } => {
                let seg = |w: &[[f64; 2]]| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt();
                let total: f64 = points.windows(2).map(seg).sum();
                let Some(&first) = points.first() else { return [0.0, 0.0] };
                if total <= 0.0 {
                    return first;
                }
                let mut s = u * total;
                for w in points.windows(2) {
                    let l = seg(w);
                    if s <= l && l > 0.0 {
                        let f = s / l;
                        return [w[0][0] + f * (w[1][0] - w[0][0]), w[0][1] + f * (w[1][1] - w[0][1])];
                    }
                    s -= l;
                }
                points.last().copied().unwrap_or(first)
            }
            Motion::Polar { centre, radius_from, radius_to, angle_from_deg, angle_to_deg } => {
                let r = lerp(*radius_from, *radius_to);
                let a = lerp(*angle_from_deg, *angle_to_deg).to_radians();
                [centre[0] + r * a.cos(), centre[1] + r * a.sin()]
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// Shared timing: device clock, transport.

/// Most reports (HID) or samples (IMU) one session may hold: a bound on memory for
/// scripts with absurd durations or rates.
pub const MAX_SAMPLES: u64 = 20_000_000;

struct Timing {
    period_s: f64,
    rate_factor: f64,
    device_start_s: f64,
    latency_s: f64,
    jitter_s: f64,
}

impl Timing {
    fn new(o: &ScriptOptions, rate_hz: f64) -> Self {
        Timing {
            period_s: 1.0 / rate_hz,
            rate_factor: 1.0 + o.drift_ppm * 1e-6,
            device_start_s: o.device_clock_start_s,
            latency_s: o.latency_ms * 1e-3,
            jitter_s: o.jitter_ms * 1e-3,
        }
    }

    /// True time of sample `n`.
    fn true_time(&self, n: u64) -> f64 {
        n as f64 * self.period_s / self.rate_factor
    }

    /// Device clock at sample `n`.
    fn device_time(&self, n: u64) -> f64 {
        self.device_start_s + n as f64 * self.period_s
    }

    /// The first sample at or after true time `t`.
    fn first_at_or_after(&self, t: f64) -> u64 {
        let mut n = (t * self.rate_factor / self.period_s).ceil().max(0.0) as u64;
        while n > 0 && self.true_time(n - 1) >= t {
            n -= 1;
        }
        while self.true_time(n) < t {
            n += 1;
        }
        n
    }
}

/// First-in-first-out transport with a constant latency and exponential jitter.
struct Transport {
    rng: Pcg64,
    last_us: u64,
}

impl Transport {
    fn new(seed: u64) -> Self {
        Transport { rng: Pcg64::seed_from_u64(seed), last_us: 0 }
    }

    /// Arrival time in µs of something sent at true time `t`, and its delay in s.
    fn arrive(&mut self, t: &Timing, sent_s: f64) -> (u64, f64) {
        let jitter = if t.jitter_s > 0.0 {
            let u: f64 = self.rng.gen();
            -t.jitter_s * (1.0 - u).ln()
        } else {
            0.0
        };
        // Rounded up to the microsecond, so nothing arrives before it was sent plus latency.
        let at = ((sent_s + t.latency_s + jitter) * 1e6 - 1e-6).ceil().max(0.0) as u64;
        let at = at.max(self.last_us);
        self.last_us = at;
        (at, at as f64 * 1e-6 - sent_s)
    }

    /// A standard normal deviate (Box–Muller).
    fn normal(&mut self) -> f64 {
        let u1: f64 = self.rng.gen();
        let u2: f64 = self.rng.gen();
        (-2.0 * (1.0 - u1).ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

// ---------------------------------------------------------------------------------------
// HID.

/// Turns the touch actions of a script into the input reports of one multitouch report
/// of a real descriptor.
#[derive(Debug, Clone)]
pub struct HidGenerator {
    descriptor: Vec<u8>,
    layout: MultitouchLayout,
    report_id: u8,
    name: Option<String>,
    info: Option<DeviceInfo>,
}

/// What the device sent and when, per contact (ground truth of a HID session).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HidTruth {
    /// The report ID used.
    pub report_id: u8,
    /// Contact slots per report (fewer than the contacts of a frame: hybrid mode).
    pub slots: usize,
    /// X logical range the normalised x was scaled into.
    pub x_range: Option<(i64, i64)>,
    /// Y logical range.
    pub y_range: Option<(i64, i64)>,
    /// Scan Time logical range (ticks of 100 µs wrap past its maximum).
    pub scan_time_range: Option<(i64, i64)>,
    /// Every contact, in the order the fingers went down.
    pub contacts: Vec<TruthContact>,
    /// Every device frame that sent reports.
    pub frames: Vec<TruthFrame>,
    /// One per `E:` line, in order.
    pub events: Vec<TruthEvent>,
}

/// One finger's life: when it really went down and up, how it moved, and what the
/// device reported of it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TruthContact {
    /// The script action, e.g. `pinch[0]`.
    pub action: String,
    /// Finger within the action.
    pub finger: usize,
    /// Contact Identifier sent (`None` when the report has no Contact ID field).
    pub contact_id: Option<i64>,
    /// True touch-down time, s.
    pub down_s: f64,
    /// True lift-off time, s.
    pub up_s: f64,
    /// Tip pressure as a fraction of the range.
    pub pressure: f64,
    /// The path, as a function of time (see [`TruthContact::position_at`]).
    pub motion: Motion,
    /// One per frame that reported this contact (the last one is the lift-off, tip 0).
    pub samples: Vec<TruthSample>,
}

impl TruthContact {
    /// The true normalised position at true time `t` (held before down and after up).
    pub fn position_at(&self, t: f64) -> [f64; 2] {
        self.motion.at((t - self.down_s) / (self.up_s - self.down_s))
    }
}

/// A contact as one frame measured and reported it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TruthSample {
    /// Index into [`HidTruth::frames`].
    pub frame: usize,
    /// True time of the frame, s.
    pub time_s: f64,
    /// True normalised position at that time.
    pub x: f64,
    /// True normalised position at that time.
    pub y: f64,
    /// Tip Switch sent.
    pub tip: bool,
    /// Logical X sent.
    pub logical_x: Option<i64>,
    /// Logical Y sent.
    pub logical_y: Option<i64>,
}

/// One device frame (one scan of the digitizer).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TruthFrame {
    /// True time of the scan, s.
    pub time_s: f64,
    /// Device clock at the scan, s.
    pub device_time_s: f64,
    /// Scan Time sent (`None` without a Scan Time field).
    pub scan_time: Option<i64>,
    /// Indices into [`HidTruth::contacts`], in report order.
    pub contacts: Vec<usize>,
    /// Index of its first `E:` line.
    pub first_event: usize,
    /// How many reports it took (more than one: hybrid mode).
    pub reports: usize,
}

/// One `E:` line.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TruthEvent {
    /// Index into [`HidTruth::frames`].
    pub frame: usize,
    /// True time the device sampled it, s.
    pub time_s: f64,
    /// Device clock then, s.
    pub device_time_s: f64,
    /// Arrival time written on the `E:` line, s.
    pub arrival_s: f64,
    /// Transport delay (arrival − sampling), s; never negative.
    pub delay_s: f64,
}

/// A generated HID session: the recording and its ground truth.
#[derive(Debug, Clone)]
pub struct HidSession {
    /// hid-recorder recording (N:, I:, R:, E: lines).
    pub recording: Recording,
    /// What really happened.
    pub truth: HidTruth,
}

/// Per-slot element ranges, found once.
struct SlotRanges {
    id: Option<(i64, i64)>,
    tip: Option<(i64, i64)>,
    x: Option<(i64, i64)>,
    y: Option<(i64, i64)>,
    pressure: Option<(i64, i64)>,
    width: Option<(i64, i64)>,
    height: Option<(i64, i64)>,
    confidence: Option<(i64, i64)>,
    in_range: Option<(i64, i64)>,
}

/// The script's file name without its folder, so the same script gives the same bytes
/// wherever it lies.
fn script_name(origin: &str) -> &str {
    Path::new(origin).file_name().and_then(|n| n.to_str()).unwrap_or(origin)
}

fn scale(range: Option<(i64, i64)>, f: f64) -> Option<i64> {
    range.map(|(lo, hi)| {
        let v = (lo as f64 + f.clamp(0.0, 1.0) * (hi as f64 - lo as f64)).round();
        (v as i64).clamp(lo, hi)
    })
}

fn one(range: Option<(i64, i64)>) -> Option<i64> {
    range.map(|(lo, hi)| 1i64.clamp(lo, hi))
}

impl HidGenerator {
    /// A generator for the descriptor `descriptor`: it uses the multitouch input report
    /// with the most contact slots (the first of equals); see [`HidGenerator::with_report_id`].
    pub fn new(descriptor: &[u8]) -> Result<Self, GeneratorError> {
        let d = ReportDescriptor::parse(descriptor)?;
        let layout = MultitouchLayout::from_descriptor(&d);
        let usable = |r: &TouchReportLayout| {
            r.slots.first().is_some_and(|s| s.x.is_some() && s.y.is_some() && (s.tip.is_some() || s.id.is_some()))
        };
        let mut best: Option<&TouchReportLayout> = None;
        for r in layout.reports.iter().filter(|r| usable(r)) {
            if best.is_none_or(|b| r.slots.len() > b.slots.len()) {
                best = Some(r);
            }
        }
        let report_id = best.ok_or(GeneratorError::NoTouchReport)?.report_id;
        Ok(HidGenerator { descriptor: descriptor.to_vec(), layout, report_id, name: None, info: None })
    }

    /// Uses report `id` instead.
    pub fn with_report_id(mut self, id: u8) -> Result<Self, GeneratorError> {
        if self.layout.report(id).is_none() {
            let ids: Vec<String> = self.layout.reports.iter().map(|r| r.report_id.to_string()).collect();
            return Err(GeneratorError::UnknownReport(id, ids.join(", ")));
        }
        self.report_id = id;
        Ok(self)
    }

    /// Names the device in the recording (`N:` and `I:` lines).
    pub fn with_device(mut self, name: Option<String>, info: Option<DeviceInfo>) -> Self {
        self.name = name;
        self.info = info;
        self
    }

    /// The report ID reports are generated for.
    pub fn report_id(&self) -> u8 {
        self.report_id
    }

    /// The descriptor's multitouch layout.
    pub fn layout(&self) -> &MultitouchLayout {
        &self.layout
    }

    fn ranges(&self, s: &SlotLayout) -> SlotRanges {
        let r = |e: Option<ElementRef>| e.and_then(|e| self.layout.element_range(e));
        SlotRanges {
            id: r(s.id),
            tip: r(s.tip),
            x: r(s.x),
            y: r(s.y),
            pressure: r(s.pressure),
            width: r(s.width),
            height: r(s.height),
            confidence: r(s.confidence),
            in_range: r(s.in_range),
        }
    }

    /// Generates the reports for the script's touch actions, with the ground truth.
    pub fn generate(&self, script: &GestureScript) -> Result<HidSession, GeneratorError> {
        script.validate()?;
        let origin = script.origin().to_string();
        let layout = self.layout.report(self.report_id).ok_or(GeneratorError::NoTouchReport)?;
        let o = &script.options;
        let timing = Timing::new(o, o.rate_hz);
        let mut fingers = script.fingers();
        if fingers.is_empty() {
            return Err(GeneratorError::NoActions { origin, what: "touch" });
        }
        fingers.sort_by(|a, b| a.down_s.total_cmp(&b.down_s));
        let slot_ranges: Vec<SlotRanges> = layout.slots.iter().map(|s| self.ranges(s)).collect();
        let nslots = layout.slots.len();
        let count_range = layout.contact_count.and_then(|e| self.layout.element_range(e));
        let scan_range = layout.scan_time.and_then(|e| self.layout.element_range(e));
        // Contact IDs every slot can carry: from the logical minimum up, past a (often
        // sloppy) logical maximum as far as the bits go, as real firmware does.
        let mut id_range: Option<(i64, i64)> = None;
        for (s, r) in layout.slots.iter().zip(&slot_ranges) {
            let (Some(e), Some((lo, _))) = (s.id, r.id) else {
                id_range = None;
                break;
            };
            let Some((_, hi)) = self.layout.element_bits_range(e) else {
                id_range = None;
                break;
            };
            id_range = Some(match id_range {
                None => (lo, hi),
                Some((a, b)) => (a.max(lo), b.min(hi)),
            });
        }
        let id_range = id_range.filter(|(lo, hi)| lo <= hi);

        // Frames each finger appears in: down from the first frame at or after its true
        // touch-down, tip 0 once in the first frame at or after its lift-off.
        let spans: Vec<(u64, u64)> = fingers
            .iter()
            .map(|f| {
                let first = timing.first_at_or_after(f.down_s);
                let lift = timing.first_at_or_after(f.up_s).max(first + 1);
                (first, lift)
            })
            .collect();
        let mut truth_contacts: Vec<TruthContact> = fingers
            .iter()
            .map(|f| TruthContact {
                action: f.action.clone(),
                finger: f.finger,
                contact_id: None,
                down_s: f.down_s,
                up_s: f.up_s,
                pressure: f.pressure,
                motion: f.motion.clone(),
                samples: Vec::new(),
            })
            .collect();
        // Contacts are sparse in time: list the frames they appear in rather than
        // scanning every frame of the session.
        let total: u64 = spans.iter().map(|&(a, b)| b - a + 1).sum();
        if total > MAX_SAMPLES {
            return Err(GeneratorError::Invalid {
                origin,
                key: "options.rate_hz".into(),
                message: format!("the touches span {total} reports at {} Hz, more than {MAX_SAMPLES}", o.rate_hz),
            });
        }
        let mut frame_numbers: Vec<u64> = spans.iter().flat_map(|&(a, b)| a..=b).collect();
        frame_numbers.sort_unstable();
        frame_numbers.dedup();

        let mut transport = Transport::new(o.seed);
        let mut events = Vec::new();
        let mut frames = Vec::new();
        let mut truth_events = Vec::new();
        let mut assigned: Vec<Option<i64>> = vec![None; fingers.len()];
        for &n in &frame_numbers {
            let t = timing.true_time(n);
            let dev = timing.device_time(n);
            let active: Vec<usize> = (0..fingers.len()).filter(|&i| spans[i].0 <= n && n <= spans[i].1).collect();
            if active.is_empty() {
                continue;
            }
            let too_many = |max: i64, why: String| GeneratorError::TooManyContacts {
                origin: origin.clone(),
                time_s: t,
                active: active.len(),
                max,
                why,
            };
            if let Some((_, max)) = count_range {
                if active.len() as i64 > max {
                    return Err(too_many(max, format!("Contact Count logical maximum {max}")));
                }
            }
            // Contact IDs: the smallest free one when a finger first appears; a lifted
            // finger's ID is free from the next frame on.
            if let Some((lo, hi)) = id_range {
                for &i in &active {
                    if assigned[i].is_none() {
                        let used: Vec<i64> =
                            active.iter().filter_map(|&j| if j != i { assigned[j] } else { None }).collect();
                        let free = (lo..=hi).find(|v| !used.contains(v));
                        let id = free.ok_or_else(|| too_many(hi - lo + 1, format!("Contact ID values {lo}..={hi}")))?;
                        assigned[i] = Some(id);
                        truth_contacts[i].contact_id = Some(id);
                    }
                }
            }
            let ticks = (dev * 1e4).round() as i64;
            let scan_time = scan_range.map(|(lo, hi)| lo + ticks.rem_euclid(hi - lo + 1));
            let frame_index = frames.len();
            let chunks: Vec<&[usize]> = active.chunks(nslots.max(1)).collect();
            frames.push(TruthFrame {
                time_s: t,
                device_time_s: dev,
                scan_time,
                contacts: active.clone(),
                first_event: events.len(),
                reports: chunks.len(),
            });
            for (k, chunk) in chunks.iter().enumerate() {
                let mut contacts = Vec::with_capacity(chunk.len());
                for (slot, &i) in chunk.iter().enumerate() {
                    let f = &fingers[i];
                    let r = &slot_ranges[slot];
                    let tip = n < spans[i].1;
                    let p = truth_contacts[i].position_at(t);
                    let (x, y) = (scale(r.x, p[0]), scale(r.y, p[1]));
                    contacts.push(ContactValues {
                        id: r.id.and(assigned[i]),
                        tip: r.tip.map(|(lo, hi)| i64::from(tip).clamp(lo, hi)),
                        x,
                        y,
                        pressure: scale(r.pressure, if tip { f.pressure } else { 0.0 }),
                        width: scale(r.width, o.contact_size),
                        height: scale(r.height, o.contact_size),
                        confidence: one(r.confidence),
                        in_range: one(r.in_range),
                    });
                    truth_contacts[i].samples.push(TruthSample {
                        frame: frame_index,
                        time_s: t,
                        x: p[0],
                        y: p[1],
                        tip,
                        logical_x: x,
                        logical_y: y,
                    });
                }
                // Hybrid mode (Microsoft's multitouch spec): the first report of a frame
                // carries the frame's contact count, the others 0, all the same scan time.
                let count = count_range.map(|_| if k == 0 { active.len() as i64 } else { 0 });
                let report = TouchReport { report_id: self.report_id, contact_count: count, scan_time, contacts };
                let bytes = self
                    .layout
                    .encode_with(&report, RangeCheck::Bits)
                    .map_err(|source| GeneratorError::Encode { origin: origin.clone(), time_s: t, source })?;
                let (at_us, delay) = transport.arrive(&timing, t);
                truth_events.push(TruthEvent {
                    frame: frame_index,
                    time_s: t,
                    device_time_s: dev,
                    arrival_s: at_us as f64 * 1e-6,
                    delay_s: delay,
                });
                events.push(RecordedEvent::from_micros(at_us, bytes));
            }
            // Lifted fingers free their IDs.
            for &i in &active {
                if n >= spans[i].1 {
                    assigned[i] = None;
                }
            }
        }
        let first = layout.slots.first();
        let recording = Recording {
            name: Some(self.name.clone().unwrap_or_else(|| "Selvedge synthetic touchscreen".to_string())),
            info: self.info,
            descriptor: Some(self.descriptor.clone()),
            comments: vec![format!(
                "synthetic: selvedge-mock generator from {}; report {}, {} slots, {} Hz, drift {} ppm, \
                 latency {} ms, jitter {} ms (exponential mean), seed {}",
                script_name(&origin),
                self.report_id,
                nslots,
                o.rate_hz,
                o.drift_ppm,
                o.latency_ms,
                o.jitter_ms,
                o.seed
            )],
            events,
            ..Recording::default()
        };
        let truth = HidTruth {
            report_id: self.report_id,
            slots: nslots,
            x_range: first.and_then(|s| s.x).and_then(|e| self.layout.element_range(e)),
            y_range: first.and_then(|s| s.y).and_then(|e| self.layout.element_range(e)),
            scan_time_range: scan_range,
            contacts: truth_contacts,
            frames,
            events: truth_events,
        };
        Ok(HidSession { recording, truth })
    }
}

// ---------------------------------------------------------------------------------------
// IMU.

/// Turns the tilt and rest actions of a script into a serial IMU capture.
#[derive(Debug, Clone)]
pub struct ImuGenerator {
    protocol: SerialProtocol,
    baud: u32,
}

/// One IMU sample: the true attitude and motion, and what was sent.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ImuTruthSample {
    /// True time of the sample, s.
    pub time_s: f64,
    /// Device clock, s.
    pub device_time_s: f64,
    /// Arrival time written on the `E:` line, s.
    pub arrival_s: f64,
    /// Attitude (w, x, y, z), rotating sensor vectors into the z-up world frame.
    pub q: [f64; 4],
    /// True angular rate, sensor frame, °/s (no bias, no noise).
    pub rate_deg_s: [f64; 3],
    /// True specific force, sensor frame, g (+1 g on z when level).
    pub accel_g: [f64; 3],
    /// Gyro as measured, before quantisation (rate + bias + noise).
    pub gyro_measured_deg_s: [f64; 3],
    /// Accelerometer as measured, before quantisation (+ noise).
    pub accel_measured_g: [f64; 3],
    /// Roll, pitch, yaw (ZYX Tait–Bryan) of `q`, degrees, as the WitMotion angle packet sends.
    pub euler_deg: [f64; 3],
}

/// Ground truth of an IMU session.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ImuTruth {
    /// The framing.
    pub protocol: SerialProtocol,
    /// The constant gyro bias added, °/s.
    pub gyro_bias_deg_s: [f64; 3],
    /// One per sample (and per `E:` line), in order.
    pub samples: Vec<ImuTruthSample>,
}

/// A generated IMU session: the serial capture and its ground truth.
#[derive(Debug, Clone)]
pub struct ImuSession {
    /// Serial capture (`# serial <protocol> <baud>`, one `E:` line per sample).
    pub recording: Recording,
    /// What really happened.
    pub truth: ImuTruth,
}

type Quat = [f64; 4];

fn qmul(a: Quat, b: Quat) -> Quat {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

fn qconj(q: Quat) -> Quat {
    [q[0], -q[1], -q[2], -q[3]]
}

/// `v` in the frame `q` rotates into, expressed in the frame it rotates from: q* v q.
fn rotate_inverse(q: Quat, v: [f64; 3]) -> [f64; 3] {
    let r = qmul(qmul(qconj(q), [0.0, v[0], v[1], v[2]]), q);
    [r[1], r[2], r[3]]
}

fn norm3(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn axis_angle(axis: [f64; 3], angle_rad: f64) -> Quat {
    let n = norm3(axis);
    let (s, c) = (0.5 * angle_rad).sin_cos();
    [c, s * axis[0] / n, s * axis[1] / n, s * axis[2] / n]
}

fn euler_deg(q: Quat) -> [f64; 3] {
    let [w, x, y, z] = q;
    let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
    let pitch = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
    let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
    [roll.to_degrees(), pitch.to_degrees(), yaw.to_degrees()]
}

/// Attitude and world-frame angular velocity (rad/s) at true time `t`: the tilts
/// (non-overlapping, sorted by start) applied one after another, each premultiplying.
fn attitude(tilts: &[&Tilt], t: f64) -> (Quat, [f64; 3]) {
    let mut q = [1.0, 0.0, 0.0, 0.0];
    let mut w = [0.0; 3];
    for tilt in tilts {
        let u = ((t - tilt.start_s) / tilt.duration_s).clamp(0.0, 1.0);
        let a = tilt.angle_deg.to_radians();
        let theta = a * 0.5 * (1.0 - (std::f64::consts::PI * u).cos());
        q = qmul(axis_angle(tilt.axis, theta), q);
        if t > tilt.start_s && t < tilt.start_s + tilt.duration_s {
            let rate = a * std::f64::consts::PI / (2.0 * tilt.duration_s) * (std::f64::consts::PI * u).sin();
            let n = norm3(tilt.axis);
            w = [tilt.axis[0] / n * rate, tilt.axis[1] / n * rate, tilt.axis[2] / n * rate];
        }
    }
    (q, w)
}

impl ImuGenerator {
    /// A generator for `protocol` at 115200 baud.
    pub fn new(protocol: SerialProtocol) -> Self {
        ImuGenerator { protocol, baud: 115_200 }
    }

    /// Sets the baud rate written in the `# serial` header.
    pub fn with_baud(mut self, baud: u32) -> Self {
        self.baud = baud.max(1);
        self
    }

    /// Generates one sample per IMU period from time 0 to the end of the last tilt or
    /// rest, with the ground truth.
    pub fn generate(&self, script: &GestureScript) -> Result<ImuSession, GeneratorError> {
        script.validate()?;
        let origin = script.origin().to_string();
        if script.tilt.is_empty() && script.rest.is_empty() {
            return Err(GeneratorError::NoActions { origin, what: "IMU" });
        }
        let o = &script.options;
        let timing = Timing::new(o, o.imu_rate_hz);
        let mut tilts: Vec<&Tilt> = script.tilt.iter().collect();
        tilts.sort_by(|a, b| a.start_s.total_cmp(&b.start_s));
        let end = script
            .tilt
            .iter()
            .map(|a| a.start_s + a.duration_s)
            .chain(script.rest.iter().map(|a| a.start_s + a.duration_s))
            .fold(0.0, f64::max);
        let count = end * o.imu_rate_hz;
        if count > MAX_SAMPLES as f64 {
            return Err(GeneratorError::Invalid {
                origin,
                key: "options.imu_rate_hz".into(),
                message: format!("{end} s at {} Hz is more than {MAX_SAMPLES} samples", o.imu_rate_hz),
            });
        }
        let mut transport = Transport::new(o.seed);
        let mut events = Vec::new();
        let mut samples = Vec::new();
        let mut n = 0u64;
        loop {
            let t = timing.true_time(n);
            if t > end {
                break;
            }
            let dev = timing.device_time(n);
            let (q, w_world) = attitude(&tilts, t);
            let rate = rotate_inverse(q, w_world).map(f64::to_degrees);
            let accel = rotate_inverse(q, [0.0, 0.0, 1.0]);
            let mut gyro = [0.0; 3];
            let mut acc = [0.0; 3];
            for k in 0..3 {
                let gn = if o.gyro_noise_deg_s > 0.0 { o.gyro_noise_deg_s * transport.normal() } else { 0.0 };
                gyro[k] = rate[k] + o.gyro_bias_deg_s[k] + gn;
                let an = if o.accel_noise_g > 0.0 { o.accel_noise_g * transport.normal() } else { 0.0 };
                acc[k] = accel[k] + an;
            }
            let euler = euler_deg(q);
            let bytes = match self.protocol {
                SerialProtocol::Witmotion => {
                    let mut b = Vec::with_capacity(33);
                    b.extend(encode_packet(&WitmotionPacket::Accel { g: acc, temperature_c: o.temperature_c }));
                    b.extend(encode_packet(&WitmotionPacket::Gyro { deg_s: gyro, temperature_c: o.temperature_c }));
                    b.extend(encode_packet(&WitmotionPacket::Angle { deg: euler, word: 0 }));
                    b
                }
                SerialProtocol::Selvedge => {
                    let data: Vec<u8> = acc.iter().chain(gyro.iter()).flat_map(|&v| (v as f32).to_le_bytes()).collect();
                    let device_us = ((dev * 1e6).round() as u64 % (1u64 << 32)) as u32;
                    encode_frame(0x01, (n % 65_536) as u16, device_us, &data)
                }
            };
            let (at_us, _) = transport.arrive(&timing, t);
            events.push(RecordedEvent::from_micros(at_us, bytes));
            samples.push(ImuTruthSample {
                time_s: t,
                device_time_s: dev,
                arrival_s: at_us as f64 * 1e-6,
                q,
                rate_deg_s: rate,
                accel_g: accel,
                gyro_measured_deg_s: gyro,
                accel_measured_g: acc,
                euler_deg: euler,
            });
            n += 1;
        }
        let recording = Recording {
            serial: Some(SerialHeader { protocol: self.protocol.name().to_string(), baud: self.baud }),
            comments: vec![format!(
                "synthetic: selvedge-mock IMU generator from {}; {} Hz, drift {} ppm, latency {} ms, \
                 jitter {} ms (exponential mean), gyro bias {:?} deg/s, seed {}",
                script_name(&origin),
                o.imu_rate_hz,
                o.drift_ppm,
                o.latency_ms,
                o.jitter_ms,
                o.gyro_bias_deg_s,
                o.seed
            )],
            events,
            ..Recording::default()
        };
        Ok(ImuSession {
            recording,
            truth: ImuTruth { protocol: self.protocol, gyro_bias_deg_s: o.gyro_bias_deg_s, samples },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_keys_and_bad_values_name_the_key_and_file() {
        let e = GestureScript::from_toml(
            "[[drag]]\nfrom = [0,0]\nto = [1,1]\nstart_s = 0\nduration_s = 1\nspeed = 3\n",
            "s.toml",
        )
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
        assert!(e.starts_with("s.toml: ") && e.contains("speed"), "{e}");
        let e = GestureScript::from_toml("[options]\nrate = 3\n", "o.toml")
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.starts_with("o.toml: ") && e.contains("rate"), "{e}");
        let e = GestureScript::from_toml("[[tap]]\nat = [1.2, 0.5]\nstart_s = 0\n", "t.toml")
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert_eq!(e, "t.toml: tap[0].at: x = 1.2 is outside [0, 1] (normalised screen coordinates)");
        let e = GestureScript::from_toml("[options]\nrate_hz = 0\n", "r.toml")
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.starts_with("r.toml: options.rate_hz: "), "{e}");
        let e = GestureScript::from_toml(
            "[[pinch]]\ncentre=[0.5,0.5]\nradius_from=0.1\nradius_to=0.6\nstart_s=0\nduration_s=1\n",
            "p.toml",
        )
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
        assert!(e.starts_with("p.toml: pinch[0]: finger 0 leaves the screen"), "{e}");
        let e = GestureScript::from_toml(
            "[[tilt]]\naxis=[1,0,0]\nangle_deg=10\nstart_s=0\nduration_s=1\n[[tilt]]\naxis=[0,1,0]\nangle_deg=10\nstart_s=0.5\nduration_s=1\n",
            "i.toml",
        )
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
        assert!(e.starts_with("i.toml: tilt[1].start_s: ") && e.contains("overlap"), "{e}");
        let e = GestureScript::from_toml("[[drag]]\nfrom=[0,0]\nto=[1,1]\nstart_s=0\nduration_s=-1\n", "d.toml")
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.starts_with("d.toml: drag[0].duration_s: "), "{e}");
    }

    #[test]
    fn motions_follow_their_definitions() {
        let p = Motion::Path { points: vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]] };
        assert_eq!(p.at(0.25), [0.5, 0.0]);
        assert_eq!(p.at(0.75), [1.0, 0.5]);
        assert_eq!(p.at(2.0), [1.0, 1.0]);
        let r = Motion::Polar {
            centre: [0.5, 0.5],
            radius_from: 0.1,
            radius_to: 0.3,
            angle_from_deg: 90.0,
            angle_to_deg: 90.0,
        };
        let q = r.at(0.5);
        assert!((q[0] - 0.5).abs() < 1e-12 && (q[1] - 0.7).abs() < 1e-12, "{q:?}");
    }

    #[test]
    fn frame_times_follow_the_drifting_device_clock() {
        let o = ScriptOptions { rate_hz: 100.0, drift_ppm: 100.0, ..ScriptOptions::default() };
        let t = Timing::new(&o, o.rate_hz);
        // Device clock fast by 100 ppm: its 100th tick (1 s on the device) comes early.
        assert!((t.true_time(100) - 1.0 / 1.0001).abs() < 1e-12);
        assert_eq!(t.first_at_or_after(t.true_time(37)), 37);
        assert_eq!(t.first_at_or_after(t.true_time(37) + 1e-9), 38);
        assert_eq!(t.first_at_or_after(0.0), 0);
    }

    #[test]
    fn a_quarter_turn_about_x_moves_gravity_onto_y() {
        let tilt = Tilt { axis: [2.0, 0.0, 0.0], angle_deg: 90.0, start_s: 0.0, duration_s: 1.0 };
        let (q, w) = attitude(&[&tilt], 1.0);
        let a = rotate_inverse(q, [0.0, 0.0, 1.0]);
        assert!((a[0]).abs() < 1e-12 && (a[1] - 1.0).abs() < 1e-12 && a[2].abs() < 1e-12, "{a:?}");
        assert_eq!(w, [0.0; 3]);
        // Mid-tilt the rate peaks at A·π/(2T).
        let (_, w) = attitude(&[&tilt], 0.5);
        assert!((w[0] - std::f64::consts::FRAC_PI_2 * std::f64::consts::FRAC_PI_2).abs() < 1e-12, "{w:?}");
        assert!((euler_deg(q)[0] - 90.0).abs() < 1e-9);
    }
}
