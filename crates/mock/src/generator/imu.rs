//! IMU sessions: the script's tilts as attitude and rates, sampled on the device clock and
//! framed in WitMotion or Selvedge packets, with the exact ground truth.

use glam::{DQuat, DVec3, EulerRot};
use selvedge_perception::device::SerialProtocol;
use selvedge_perception::serial::selvedge::encode_frame;
use selvedge_perception::serial::witmotion::{encode_packet, WitmotionPacket};
use serde::Serialize;

use super::script::{script_name, Tilt};
use super::timing::{Timing, Transport, MAX_SAMPLES};
use super::{GeneratorError, GestureScript};
use crate::recording::{RecordedEvent, Recording, SerialHeader};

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

/// Roll, pitch and yaw in degrees (the aerospace z-y-x convention WitMotion reports).
pub(super) fn euler_deg(q: DQuat) -> [f64; 3] {
    let (yaw, pitch, roll) = q.to_euler(EulerRot::ZYX);
    [roll.to_degrees(), pitch.to_degrees(), yaw.to_degrees()]
}

/// Attitude and world-frame angular velocity (rad/s) at true time `t`: the tilts
/// (non-overlapping, sorted by start) applied one after another, each premultiplying.
pub(super) fn attitude(tilts: &[&Tilt], t: f64) -> (DQuat, DVec3) {
    let mut q = DQuat::IDENTITY;
    let mut w = DVec3::ZERO;
    for tilt in tilts {
        let axis = DVec3::from(tilt.axis).normalize();
        let u = ((t - tilt.start_s) / tilt.duration_s).clamp(0.0, 1.0);
        let a = tilt.angle_deg.to_radians();
        let theta = a * 0.5 * (1.0 - (std::f64::consts::PI * u).cos());
        q = DQuat::from_axis_angle(axis, theta) * q;
        if t > tilt.start_s && t < tilt.start_s + tilt.duration_s {
            w = axis * a * std::f64::consts::PI / (2.0 * tilt.duration_s) * (std::f64::consts::PI * u).sin();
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
            // Sensor-frame vectors: the world ones turned back by the attitude.
            let rate = (q.conjugate() * w_world).to_array().map(f64::to_degrees);
            let accel = (q.conjugate() * DVec3::Z).to_array();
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
                q: [q.w, q.x, q.y, q.z],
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
