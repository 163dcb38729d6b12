//! The IMU stream of one serial device: bytes → protocol packets → timestamped inertial
//! samples → bias-corrected AHRS attitude, kept as tracks the resampler reads at ticks.
//!
//! Timestamps: Selvedge boards stamp samples with their microsecond clock, which the
//! [`ClockAligner`] maps to station time. WitMotion packets carry no usable clock, so a
//! sample is stamped with its arrival time; a read that returns several samples at once (a
//! USB-serial adapter delivers in bursts) spreads them back over the stream's measured
//! sample period, so the AHRS sees the true rate instead of zero steps and a long one.

use std::collections::VecDeque;

use crate::device::SerialProtocol;
use crate::filters::ahrs::{Madgwick, Mahony};
use crate::filters::{GyroBiasEstimator, GyroBiasParams};
use crate::serial::selvedge::{SelvedgeDecoder, SelvedgeSample};
use crate::serial::witmotion::{WitmotionDecoder, WitmotionPacket};
use crate::time::{AlignerParams, ClockAligner, Orientation, SampleTrack};

/// Which attitude filter, with its gains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AhrsChoice {
    /// Madgwick with gain β (rad/s).
    Madgwick {
        /// β.
        beta: f64,
    },
    /// Mahony with proportional and integral gains.
    Mahony {
        /// k_P.
        kp: f64,
        /// k_I.
        ki: f64,
    },
}

impl Default for AhrsChoice {
    /// Madgwick, β = 0.1 (DESIGN §8's default).
    fn default() -> Self {
        AhrsChoice::Madgwick { beta: 0.1 }
    }
}

#[derive(Debug, Clone)]
enum Ahrs {
    Madgwick(Madgwick),
    Mahony(Mahony),
}

impl Ahrs {
    fn new(c: AhrsChoice) -> Self {
        match c {
            AhrsChoice::Madgwick { beta } => Ahrs::Madgwick(Madgwick::new(beta)),
            AhrsChoice::Mahony { kp, ki } => Ahrs::Mahony(Mahony::new(kp, ki)),
        }
    }
    fn update(&mut self, gyro: [f64; 3], accel: [f64; 3], mag: Option<[f64; 3]>, dt: f64) {
        match self {
            Ahrs::Madgwick(f) => f.update(gyro, accel, mag, dt),
            Ahrs::Mahony(f) => f.update(gyro, accel, mag, dt),
        }
    }
    fn quaternion(&self) -> [f64; 4] {
        match self {
            Ahrs::Madgwick(f) => f.quaternion(),
            Ahrs::Mahony(f) => f.quaternion(),
        }
    }
}

/// One inertial sample on the station clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSample {
    /// Station time, seconds.
    pub t: f64,
    /// Angular rate, rad/s.
    pub gyro: [f64; 3],
    /// Acceleration, g.
    pub accel: [f64; 3],
    /// Magnetic field (any unit), when the device sends it with the sample.
    pub mag: Option<[f64; 3]>,
}

/// Decoder and error counters of an IMU stream.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct ImuStats {
    /// Inertial samples produced.
    pub samples: u64,
    /// Packets or frames decoded.
    pub packets: u64,
    /// Checksum / CRC failures.
    pub checksum_errors: u64,
    /// Bad frames (Selvedge framing).
    pub frame_errors: u64,
    /// Bytes skipped while resynchronising.
    pub bytes_skipped: u64,
    /// Sequence numbers missing (Selvedge framing).
    pub lost: u64,
    /// Device clock jumps seen by the aligner.
    pub clock_resets: u64,
    /// Samples ignored: force frames, non-finite values.
    pub ignored: u64,
}

enum Decoder {
    Witmotion { dec: WitmotionDecoder, accel: Option<[f64; 3]>, mag: Option<[f64; 3]>, period: Option<f64> },
    Selvedge { dec: SelvedgeDecoder, aligner: ClockAligner },
}

/// The IMU of one serial device.
pub struct ImuStream {
    decoder: Decoder,
    ahrs: Ahrs,
    bias: GyroBiasEstimator,
    last_t: Option<f64>,
    attitude: SampleTrack<Orientation>,
    rate: SampleTrack<[f64; 3]>,
    at_rest: bool,
    stats: ImuStats,
    /// Last arrival times (for the WitMotion sample-period estimate).
    arrivals: VecDeque<(f64, u64)>,
}

/// The largest AHRS step: a gap longer than this (a stall, a reconnect) integrates as
/// this, instead of spinning the attitude on a stale rate.
const MAX_DT_S: f64 = 0.1;

impl ImuStream {
    /// A stream for `protocol` with the given attitude filter and bias estimation.
    pub fn new(protocol: SerialProtocol, ahrs: AhrsChoice, bias: GyroBiasParams) -> Self {
        let decoder = match protocol {
            SerialProtocol::Witmotion => {
                Decoder::Witmotion { dec: WitmotionDecoder::new(), accel: None, mag: None, period: None }
            }
            SerialProtocol::Selvedge => Decoder::Selvedge {
                dec: SelvedgeDecoder::new(),
                aligner: ClockAligner::new(AlignerParams::micros_u32()),
            },
        };
        Self {
            decoder,
            ahrs: Ahrs::new(ahrs),
            bias: GyroBiasEstimator::new(bias),
            last_t: None,
            attitude: SampleTrack::new(0.5),
            rate: SampleTrack::new(0.5),
            at_rest: false,
            stats: ImuStats::default(),
            arrivals: VecDeque::new(),
        }
    }

    /// Counters.
    pub fn stats(&self) -> ImuStats {
        let mut s = self.stats;
        match &self.decoder {
            Decoder::Witmotion { dec, .. } => {
                let d = dec.stats();
                s.packets = d.packets;
                s.checksum_errors = d.checksum_errors;
                s.bytes_skipped = d.bytes_skipped;
            }
            Decoder::Selvedge { dec, aligner } => {
                let d = dec.stats();
                s.packets = d.packets;
                s.checksum_errors = d.checksum_errors;
                s.frame_errors = d.frame_errors;
                s.bytes_skipped = d.bytes_skipped;
                s.lost = d.lost;
                s.clock_resets = aligner.resets();
            }
        }
        s
    }

    /// Bytes that arrived at station time `arrived_s`.
    pub fn push(&mut self, arrived_s: f64, bytes: &[u8]) {
        let mut samples = Vec::new();
        match &mut self.decoder {
            Decoder::Witmotion { dec, accel, mag, period } => {
                let mut raw = Vec::new();
                for p in dec.push(bytes) {
                    match p {
                        WitmotionPacket::Accel { g, .. } => *accel = Some(g),
                        WitmotionPacket::Mag { raw: m, .. } => *mag = Some(m.map(f64::from)),
                        WitmotionPacket::Gyro { deg_s, .. } => {
                            if let Some(a) = accel.take() {
                                raw.push((deg_s.map(f64::to_radians), a, *mag));
                            }
                        }
                        _ => {}
                    }
                }
                if raw.is_empty() {
                    return;
                }
                // Sample period from arrivals over the last ~2 s.
                self.arrivals.push_back((arrived_s, raw.len() as u64));
                while self.arrivals.len() > 2 && self.arrivals.front().is_some_and(|f| arrived_s - f.0 > 2.0) {
                    self.arrivals.pop_front();
                }
                if let (Some(f), true) = (self.arrivals.front(), self.arrivals.len() >= 2) {
                    let n: u64 = self.arrivals.iter().skip(1).map(|a| a.1).sum();
                    if n > 0 && arrived_s > f.0 {
                        *period = Some((arrived_s - f.0) / n as f64);
                    }
                }
                let dt = period.unwrap_or(0.01);
                let k = raw.len();
                for (j, (g, a, m)) in raw.into_iter().enumerate() {
                    let t = arrived_s - (k - 1 - j) as f64 * dt;
                    samples.push(ImuSample { t, gyro: g, accel: a, mag: m });
                }
            }
            Decoder::Selvedge { dec, aligner } => {
                for s in dec.push(bytes) {
                    let (device_us, accel, gyro, mag) = match s {
                        SelvedgeSample::Imu { device_us, accel_g, gyro_deg_s, .. } => {
                            (device_us, accel_g, gyro_deg_s, None)
                        }
                        SelvedgeSample::ImuMag { device_us, accel_g, gyro_deg_s, mag_ut, .. } => {
                            (device_us, accel_g, gyro_deg_s, Some(mag_ut.map(f64::from)))
                        }
                        SelvedgeSample::Force { .. } => {
                            self.stats.ignored += 1;
                            continue;
                        }
                    };
                    let Some(t) = aligner.observe(u64::from(device_us), arrived_s) else { continue };
                    samples.push(ImuSample {
                        t,
                        gyro: gyro.map(|g| f64::from(g).to_radians()),
                        accel: accel.map(f64::from),
                        mag,
                    });
                }
            }
        }
        for s in samples {
            self.apply(s);
        }
    }

    /// Runs one sample through bias estimation and the AHRS.
    pub fn apply(&mut self, s: ImuSample) {
        if !s.t.is_finite() || self.last_t.is_some_and(|l| s.t <= l) {
            self.stats.ignored += 1;
            return;
        }
        let gyro = self.bias.update(s.t, s.gyro, s.accel);
        self.at_rest = self.bias.at_rest();
        let dt = self.last_t.map_or(0.0, |l| (s.t - l).min(MAX_DT_S));
        self.last_t = Some(s.t);
        if dt > 0.0 {
            self.ahrs.update(gyro, s.accel, s.mag, dt);
        }
        self.attitude.push(s.t, Orientation(self.ahrs.quaternion()));
        if gyro.iter().all(|g| g.is_finite()) {
            self.rate.push(s.t, gyro);
        }
        self.stats.samples += 1;
    }

    /// The attitude at station time `t` (slerped between samples, held after the newest)
    /// and the age of the newest sample, or `None` before the first sample.
    pub fn attitude_at(&mut self, t: f64) -> Option<(selvedge_types::Attitude, f64)> {
        let q = self.attitude.at(t)?;
        let rate = self.rate.at(t).map_or([0.0; 3], |r| r.value);
        self.attitude.forget_before(t);
        self.rate.forget_before(t);
        Some((
            selvedge_types::Attitude {
                quaternion: q.value.0,
                rate_rad_s: rate,
                gyro_bias_rad_s: self.bias.bias(),
                at_rest: self.at_rest,
            },
            q.age_s,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::serial::selvedge::encode_frame;

    fn imu_frame(seq: u16, us: u32, accel: [f32; 3], gyro: [f32; 3]) -> Vec<u8> {
        let mut data = Vec::new();
        for v in accel.iter().chain(&gyro) {
            data.extend_from_slice(&v.to_le_bytes());
        }
        encode_frame(0x01, seq, us, &data)
    }

    #[test]
    fn selvedge_samples_are_aligned_and_a_constant_turn_is_integrated() {
        // 100 Hz, a 90 °/s turn about z for 1 s with gravity on z, delivered with a 2 ms delay.
        let mut s = ImuStream::new(SerialProtocol::Selvedge, AhrsChoice::default(), GyroBiasParams::default());
        for i in 0..=100u32 {
            let us = 5_000_000 + i * 10_000;
            let frame = imu_frame(i as u16, us, [0.0, 0.0, 1.0], [0.0, 0.0, 90.0]);
            s.push(0.3 + i as f64 * 0.01 + 0.002, &frame);
        }
        let (att, age) = s.attitude_at(1.302).unwrap();
        assert!(age.abs() < 1e-6, "the last sample is at 1.302 s ({age})");
        let [w, _, _, z] = att.quaternion;
        let yaw = 2.0 * z.atan2(w);
        assert!((yaw.to_degrees() - 90.0).abs() < 0.5, "yaw {}", yaw.to_degrees());
        assert!((att.rate_rad_s[2] - 90f64.to_radians()).abs() < 1e-4);
        assert_eq!(s.stats().samples, 101);
    }

    #[test]
    fn witmotion_bursts_are_spread_over_the_sample_period() {
        let wit = std::fs::read(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../../shared/fixtures/imu/witmotion_wt901sd_example.bin"
        ))
        .expect("shared fixtures must sit beside the checkout (../shared/fixtures)");
        let mut s = ImuStream::new(SerialProtocol::Witmotion, AhrsChoice::default(), GyroBiasParams::default());
        // 44 bytes = one group of four packets per 20 ms, delivered in reads of 8 groups.
        for (i, chunk) in wit.chunks(44 * 8).enumerate() {
            s.push(i as f64 * 0.16, chunk);
        }
        let st = s.stats();
        assert_eq!(st.checksum_errors, 0);
        assert_eq!(st.samples, 2017);
        assert_eq!(st.ignored, 0, "spreading keeps sample times increasing");
        let (att, _) = s.attitude_at(2017.0 * 0.02).unwrap();
        assert!(att.quaternion.iter().all(|x| x.is_finite()));
    }
}
