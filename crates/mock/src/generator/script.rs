//! The gesture script: options and timed touch and IMU actions (TOML, format in the
//! module docs of `generator`), checked value by value, and the fingers it moves.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::GeneratorError;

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

    pub(super) fn origin(&self) -> &str {
        if self.origin.is_empty() {
            "<script>"
        } else {
            &self.origin
        }
    }

    /// Checks every value: positions on the screen, positive durations, sane rates,
    /// non-overlapping tilts. The error names the key.
    pub fn validate(&self) -> Result<(), GeneratorError> {
        let c = Checker { origin: self.origin() };
        self.check_options(&c)?;
        self.check_touches(&c)?;
        self.check_on_screen(&c)?;
        self.check_imu(&c)
    }

    fn check_options(&self, c: &Checker) -> Result<(), GeneratorError> {
        let o = &self.options;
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
            if !v.is_finite() {
                return Err(c.bad(format!("options.{k}"), format!("{v} is not a finite number")));
            }
            if !(lo..=hi).contains(&v) {
                return Err(c.bad(format!("options.{k}"), format!("{v} is outside [{lo}, {hi}]")));
            }
        }
        for (i, b) in o.gyro_bias_deg_s.iter().enumerate() {
            if !b.is_finite() || b.abs() > 2000.0 {
                return Err(c.bad(format!("options.gyro_bias_deg_s[{i}]"), format!("{b} is outside [-2000, 2000]")));
            }
        }
        Ok(())
    }

    fn check_touches(&self, c: &Checker) -> Result<(), GeneratorError> {
        for (i, a) in self.tap.iter().enumerate() {
            let k = c.timed(format!("tap[{i}]"), a.start_s, a.duration_s, a.pressure)?;
            c.point(format!("{k}.at"), a.at)?;
        }
        for (i, a) in self.press.iter().enumerate() {
            let k = c.timed(format!("press[{i}]"), a.start_s, a.duration_s, a.pressure)?;
            c.point(format!("{k}.at"), a.at)?;
        }
        for (i, a) in self.drag.iter().enumerate() {
            let k = c.timed(format!("drag[{i}]"), a.start_s, a.duration_s, a.pressure)?;
            c.point(format!("{k}.from"), a.from)?;
            c.point(format!("{k}.to"), a.to)?;
        }
        for (i, a) in self.pinch.iter().enumerate() {
            let k = c.timed(format!("pinch[{i}]"), a.start_s, a.duration_s, a.pressure)?;
            c.point(format!("{k}.centre"), a.centre)?;
            c.radius(format!("{k}.radius_from"), a.radius_from)?;
            c.radius(format!("{k}.radius_to"), a.radius_to)?;
            if !a.angle_deg.is_finite() {
                return Err(c.bad(format!("{k}.angle_deg"), format!("{} is not finite", a.angle_deg)));
            }
        }
        for (i, a) in self.rotate.iter().enumerate() {
            let k = c.timed(format!("rotate[{i}]"), a.start_s, a.duration_s, a.pressure)?;
            c.point(format!("{k}.centre"), a.centre)?;
            c.radius(format!("{k}.radius"), a.radius)?;
            for (n, v) in [("angle_from_deg", a.angle_from_deg), ("angle_to_deg", a.angle_to_deg)] {
                if !(v.is_finite() && v.abs() <= 1e5) {
                    return Err(c.bad(format!("{k}.{n}"), format!("{v} is outside [-1e5, 1e5]")));
                }
            }
        }
        for (i, a) in self.touches.iter().enumerate() {
            let k = c.timed(format!("touches[{i}]"), a.start_s, a.duration_s, a.pressure)?;
            if a.paths.is_empty() {
                return Err(c.bad(format!("{k}.paths"), "needs at least one path (one per finger)".into()));
            }
            for (f, path) in a.paths.iter().enumerate() {
                if path.is_empty() {
                    return Err(c.bad(format!("{k}.paths[{f}]"), "a path needs at least one point".into()));
                }
                for (j, p) in path.iter().enumerate() {
                    c.point(format!("{k}.paths[{f}][{j}]"), *p)?;
                }
            }
        }
        Ok(())
    }

    /// Two-finger gestures: both fingers must stay on the screen all the way.
    fn check_on_screen(&self, c: &Checker) -> Result<(), GeneratorError> {
        for f in self.fingers() {
            for j in 0..=256 {
                let p = f.motion.at(j as f64 / 256.0);
                if !p.iter().all(|v| (-1e-9..=1.0 + 1e-9).contains(v)) {
                    return Err(c.bad(
                        f.action.clone(),
                        format!(
                            "finger {} leaves the screen at ({:.4}, {:.4}) (positions are normalised to [0, 1])",
                            f.finger, p[0], p[1]
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Tilts (usable axes, bounded angles, no two at once) and rests.
    fn check_imu(&self, c: &Checker) -> Result<(), GeneratorError> {
        let mut tilts: Vec<(usize, &Tilt)> = self.tilt.iter().enumerate().collect();
        for (i, a) in &tilts {
            let k = c.timed(format!("tilt[{i}]"), a.start_s, a.duration_s, None)?;
            let n = glam::DVec3::from(a.axis).length();
            if !(n.is_finite() && n > 1e-9) {
                return Err(c.bad(format!("{k}.axis"), format!("{:?} is not a usable rotation axis", a.axis)));
            }
            if !(a.angle_deg.is_finite() && a.angle_deg.abs() <= 1e5) {
                return Err(c.bad(format!("{k}.angle_deg"), format!("{} is outside [-1e5, 1e5]", a.angle_deg)));
            }
        }
        for (i, a) in self.rest.iter().enumerate() {
            c.timed(format!("rest[{i}]"), a.start_s, a.duration_s, None)?;
        }
        tilts.sort_by(|a, b| a.1.start_s.total_cmp(&b.1.start_s));
        for w in tilts.windows(2) {
            let ((i, a), (j, b)) = (w[0], w[1]);
            if b.start_s < a.start_s + a.duration_s {
                return Err(c.bad(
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
    pub(super) fn fingers(&self) -> Vec<Finger> {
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

pub(super) struct Finger {
    pub(super) action: String,
    pub(super) finger: usize,
    pub(super) down_s: f64,
    pub(super) up_s: f64,
    pub(super) pressure: f64,
    pub(super) motion: Motion,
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

/// The script's file name without its folder, for generated device names.
pub(super) fn script_name(origin: &str) -> &str {
    Path::new(origin).file_name().and_then(|n| n.to_str()).unwrap_or(origin)
}

/// The checks every action's values go through; errors name the script and the key.
struct Checker<'a> {
    origin: &'a str,
}

impl Checker<'_> {
    fn bad(&self, key: String, message: String) -> GeneratorError {
        GeneratorError::Invalid { origin: self.origin.to_string(), key, message }
    }

    /// An action's start, duration and optional pressure; returns its key for the rest.
    fn timed(&self, key: String, start: f64, dur: f64, pressure: Option<f64>) -> Result<String, GeneratorError> {
        if !(start.is_finite() && (0.0..=1e6).contains(&start)) {
            return Err(self.bad(format!("{key}.start_s"), format!("{start} is outside [0, 1e6]")));
        }
        if !(dur.is_finite() && dur > 0.0 && dur <= 1e6) {
            return Err(self.bad(format!("{key}.duration_s"), format!("{dur} must be positive (and at most 1e6)")));
        }
        if let Some(p) = pressure.filter(|p| !(p.is_finite() && (0.0..=1.0).contains(p))) {
            return Err(self.bad(format!("{key}.pressure"), format!("{p} is outside [0, 1]")));
        }
        Ok(key)
    }

    /// A point in normalised screen coordinates.
    fn point(&self, key: String, p: [f64; 2]) -> Result<(), GeneratorError> {
        for (c, v) in ["x", "y"].iter().zip(p) {
            if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                return Err(self.bad(key, format!("{c} = {v} is outside [0, 1] (normalised screen coordinates)")));
            }
        }
        Ok(())
    }

    /// A radius as a fraction of the screen.
    fn radius(&self, key: String, r: f64) -> Result<(), GeneratorError> {
        if r.is_finite() && (0.0..=1.0).contains(&r) {
            Ok(())
        } else {
            Err(self.bad(key, format!("{r} is outside [0, 1]")))
        }
    }
}
