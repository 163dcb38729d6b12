//! The perception pipeline of DESIGN §2: device events in (from driver threads or a
//! replay), one [`InputFrame`] per 1 ms tick out —
//! decode → align → resample → filter → gestures.
//!
//! Tick `k` is at `k · tick_ns` on the station clock and goes out once the clock has passed
//! it by `delay_s`: the resampler interpolates between the reports around a tick, so it
//! has to wait for the report after it. The delay is the added latency, bounded and fixed;
//! a report that arrives later than that still counts from its own time on, and is counted
//! as late. If the caller falls behind by more than `max_catch_up_s` (a stalled thread),
//! the ticks in between are skipped and counted rather than produced in a burst.
//!
//! The pipeline holds no clock: it is driven with [`PerceptionPipeline::push`] and
//! [`PerceptionPipeline::advance`], so a replay on a virtual clock gives identical frames.

use selvedge_types::{InputFrame, Staleness, Timestamp};

use crate::device::{DeviceEvent, DeviceId, DeviceKind};
use crate::filters::GyroBiasParams;
use crate::gestures::{GestureParams, GestureRecogniser};
use crate::hid::{MultitouchLayout, ReportDescriptor};
use crate::imu::{AhrsChoice, ImuStats, ImuStream};
use crate::time::{AlignerParams, ClockAligner};
use crate::touch::{AssemblerStats, ContactScale, ContactTracker, TouchFrameAssembler, TrackerParams, TrackerStats};

/// Tuning of the whole pipeline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PipelineParams {
    /// Tick length, nanoseconds (1 ms).
    pub tick_ns: u64,
    /// How long after its time a tick goes out, seconds.
    pub delay_s: f64,
    /// A touch whose newest report is older than this at a tick is stale.
    pub touch_stale_s: f64,
    /// An IMU whose newest sample is older than this at a tick is stale.
    pub imu_stale_s: f64,
    /// Falling further behind than this skips ticks instead of bursting them.
    pub max_catch_up_s: f64,
    /// Contact tracking and filtering.
    pub tracker: TrackerParams,
    /// Gesture thresholds.
    pub gestures: GestureParams,
    /// Attitude filter.
    pub ahrs: AhrsChoice,
    /// Gyro-bias estimation at rest.
    pub gyro_bias: GyroBiasParams,
}

impl Default for PipelineParams {
    /// 1 kHz ticks, 12 ms delay (one 120 Hz report interval plus transport jitter), stale
    /// after 50 ms, catch up at most 1 s.
    fn default() -> Self {
        Self {
            tick_ns: 1_000_000,
            delay_s: 0.012,
            touch_stale_s: 0.05,
            imu_stale_s: 0.05,
            max_catch_up_s: 1.0,
            tracker: TrackerParams::default(),
            gestures: GestureParams::default(),
            ahrs: AhrsChoice::default(),
            gyro_bias: GyroBiasParams::default(),
        }
    }
}

/// Why the pipeline could not be made.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// A filter parameter is invalid.
    #[error("invalid contact filter parameters: {0}")]
    Filter(#[from] crate::filters::OneEuroError),
    /// The tick length is zero.
    #[error("tick_ns must be positive")]
    Tick,
}

/// Counters for one HID device.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct HidStats {
    /// Reports decoded.
    pub reports: u64,
    /// Reports that failed to decode (unknown ID, too short, empty).
    pub decode_errors: u64,
    /// Frame assembly counters.
    pub frames: AssemblerStats,
    /// Device clock jumps seen by the aligner.
    pub clock_resets: u64,
    /// Reports whose aligned time was after their arrival or more than
    /// `MAX_TRANSPORT_S` before it, stamped with the arrival time instead.
    pub clock_clamped: u64,
}

/// The longest plausible delay between a report's scan and its arrival, seconds.
pub const MAX_TRANSPORT_S: f64 = 0.1;

/// Counters of a pipeline run.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct PipelineStats {
    /// Frames produced.
    pub frames: u64,
    /// Ticks skipped because the caller fell behind.
    pub ticks_skipped: u64,
    /// Touch frames whose time was before the newest tick already out.
    pub late_frames: u64,
    /// Events for devices that never announced themselves.
    pub unknown_device_events: u64,
    /// HID devices whose descriptor has no multitouch report.
    pub unusable_devices: u64,
    /// Connections and disconnections seen.
    pub connects: u64,
    /// Disconnections seen.
    pub disconnects: u64,
    /// Contact tracking counters.
    pub tracker: TrackerStats,
    /// Per HID device.
    pub hid: Vec<(DeviceId, HidStats)>,
    /// Per IMU device.
    pub imu: Vec<(DeviceId, ImuStats)>,
}

struct HidDevice {
    layout: MultitouchLayout,
    scales: Vec<(u8, ContactScale)>,
    assembler: TouchFrameAssembler,
    aligner: ClockAligner,
    /// Aligned time of the report that opened the frame being assembled.
    frame_t: f64,
    stats: HidStats,
}

enum Device {
    Hid(Box<HidDevice>),
    Imu(Box<ImuStream>),
}

/// Device events in, InputFrames out.
pub struct PerceptionPipeline {
    p: PipelineParams,
    devices: Vec<(DeviceId, Device)>,
    tracker: ContactTracker,
    gestures: GestureRecogniser,
    next_tick: u64,
    /// Time of the newest tick out, seconds.
    last_tick_s: f64,
    stats: PipelineStats,
}

impl PerceptionPipeline {
    /// A pipeline with no devices; its first tick is tick 0.
    pub fn new(p: PipelineParams) -> Result<Self, PipelineError> {
        if p.tick_ns == 0 {
            return Err(PipelineError::Tick);
        }
        Ok(Self {
            tracker: ContactTracker::new(p.tracker)?,
            gestures: GestureRecogniser::new(p.gestures),
            p,
            devices: Vec::new(),
            next_tick: 0,
            last_tick_s: f64::NEG_INFINITY,
            stats: PipelineStats::default(),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &PipelineParams {
        &self.p
    }

    /// Counters so far.
    pub fn stats(&self) -> PipelineStats {
        let mut s = self.stats.clone();
        s.tracker = self.tracker.stats();
        for (id, d) in &self.devices {
            match d {
                Device::Hid(h) => s.hid.push((*id, h.stats)),
                Device::Imu(m) => s.imu.push((*id, m.stats())),
            }
        }
        s
    }

    /// Takes one device event.
    pub fn push(&mut self, ev: &DeviceEvent) {
        match ev {
            DeviceEvent::Connected { device, description, .. } => {
                self.stats.connects += 1;
                self.devices.retain(|(id, _)| id != device);
                let dev = match &description.kind {
                    DeviceKind::Hid { descriptor } => {
                        let layout = match ReportDescriptor::parse(descriptor) {
                            Ok(d) => MultitouchLayout::from_descriptor(&d),
                            Err(_) => {
                                self.stats.unusable_devices += 1;
                                return;
                            }
                        };
                        if layout.reports.is_empty() {
                            self.stats.unusable_devices += 1;
                            return;
                        }
                        let scales =
                            layout.reports.iter().map(|r| (r.report_id, ContactScale::of(&layout, r))).collect();
                        // The scan-time counter wraps after its logical maximum.
                        let wrap = layout
                            .reports
                            .iter()
                            .find_map(|r| r.scan_time)
                            .and_then(|e| layout.fields.get(e.field))
                            .map_or(1 << 16, |f| (f.logical_max.max(0) as u64).saturating_add(1).max(2));
                        let aligner =
                            ClockAligner::new(AlignerParams { wrap_ticks: wrap, ..AlignerParams::hid_scan_time() });
                        Device::Hid(Box::new(HidDevice {
                            layout,
                            scales,
                            assembler: TouchFrameAssembler::new(),
                            aligner,
                            frame_t: 0.0,
                            stats: HidStats::default(),
                        }))
                    }
                    DeviceKind::Serial { protocol, .. } => {
                        Device::Imu(Box::new(ImuStream::new(*protocol, self.p.ahrs, self.p.gyro_bias)))
                    }
                };
                self.devices.push((*device, dev));
            }
            DeviceEvent::Disconnected { device, at, .. } => {
                self.stats.disconnects += 1;
                if let Some(pos) = self.devices.iter().position(|(id, _)| id == device) {
                    if let (_, Device::Hid(_)) = self.devices.remove(pos) {
                        self.tracker.lift_all(at.as_secs_f64());
                    }
                }
            }
            DeviceEvent::Data { device, arrived, bytes } => {
                let Some((_, dev)) = self.devices.iter_mut().find(|(id, _)| id == device) else {
                    self.stats.unknown_device_events += 1;
                    return;
                };
                let arrived_s = arrived.as_secs_f64();
                match dev {
                    Device::Imu(m) => m.push(arrived_s, bytes),
                    Device::Hid(h) => {
                        let report = match h.layout.decode(bytes) {
                            Ok(r) => r,
                            Err(_) => {
                                h.stats.decode_errors += 1;
                                return;
                            }
                        };
                        h.stats.reports += 1;
                        // A hybrid frame's later reports repeat its scan time: they
                        // carry no new clock information, and share the frame's time.
                        let continues = report.contact_count == Some(0) && h.assembler.is_pending();
                        let t = match report.scan_time {
                            _ if continues => h.frame_t,
                            Some(st) if st >= 0 => {
                                let t = h.aligner.observe(st as u64, arrived_s).unwrap_or(arrived_s);
                                // No report arrives before it happened, and none takes
                                // longer than MAX_TRANSPORT_S: a device time outside that
                                // (the first report after a long silence, a clock that
                                // jumped) is not believed; the arrival time is.
                                if t > arrived_s || t < arrived_s - MAX_TRANSPORT_S {
                                    h.stats.clock_clamped += 1;
                                    arrived_s
                                } else {
                                    t
                                }
                            }
                            _ => arrived_s,
                        };
                        h.stats.clock_resets = h.aligner.resets();
                        let opens = report.contact_count.is_some_and(|n| n > 0) || report.contact_count.is_none();
                        let frames = h.assembler.push(&report);
                        h.stats.frames = h.assembler.stats();
                        let Some(scale) = h.scales.iter().find(|s| s.0 == report.report_id).map(|s| s.1) else {
                            return;
                        };
                        let n = frames.len();
                        for (i, f) in frames.iter().enumerate() {
                            // A frame cut short belongs to the earlier report's time; the
                            // frame this report opened (or completed) to this one's.
                            let ft = if i + 1 == n && opens { t } else { h.frame_t };
                            if ft < self.last_tick_s {
                                self.stats.late_frames += 1;
                            }
                            self.tracker.apply(ft, f, &scale);
                        }
                        if opens {
                            h.frame_t = t;
                        }
                    }
                }
            }
        }
    }

    /// Produces every tick due by `now` (tick time ≤ now − delay), appended to `out`.
    pub fn advance(&mut self, now: Timestamp, out: &mut Vec<InputFrame>) {
        let now_s = now.as_secs_f64() - self.p.delay_s;
        let tick_s = self.p.tick_ns as f64 * 1e-9;
        if !now_s.is_finite() || now_s < 0.0 {
            return;
        }
        let due = (now_s / tick_s).floor() as u64;
        if due < self.next_tick {
            return;
        }
        let behind = (due - self.next_tick) as f64 * tick_s;
        if behind > self.p.max_catch_up_s {
            let skip = due - self.next_tick - (self.p.max_catch_up_s / tick_s) as u64;
            self.stats.ticks_skipped += skip;
            self.next_tick += skip;
        }
        while self.next_tick <= due {
            let k = self.next_tick;
            out.push(self.tick(k));
            self.next_tick += 1;
        }
    }

    /// [`PerceptionPipeline::advance`] returning the frames.
    pub fn advance_to(&mut self, now: Timestamp) -> Vec<InputFrame> {
        let mut out = Vec::new();
        self.advance(now, &mut out);
        out
    }

    fn tick(&mut self, k: u64) -> InputFrame {
        let time = Timestamp(k.saturating_mul(self.p.tick_ns));
        let t = time.as_secs_f64();
        self.last_tick_s = t;
        let mut contacts = Vec::new();
        let touch_stale = self.tracker.contacts_at(k, t, self.p.touch_stale_s, &mut contacts);
        let mut gestures = Vec::new();
        self.gestures.update(&contacts, &mut gestures);
        let has_hid = self.devices.iter().any(|d| matches!(d.1, Device::Hid(_)));
        let mut attitude = None;
        let mut imu_stale = true;
        if let Some(m) =
            self.devices.iter_mut().find_map(|d| if let Device::Imu(m) = &mut d.1 { Some(m) } else { None })
        {
            if let Some((a, age)) = m.attitude_at(t) {
                attitude = Some(a);
                imu_stale = age > self.p.imu_stale_s;
            }
        }
        self.stats.frames += 1;
        InputFrame {
            tick: k,
            time,
            contacts,
            gestures,
            attitude,
            stale: Staleness { touch: touch_stale || !has_hid, imu: imu_stale },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::device::{DeviceDescription, SerialProtocol};
    use crate::serial::selvedge::encode_frame;

    fn imu_connected(at: Timestamp) -> DeviceEvent {
        DeviceEvent::Connected {
            device: DeviceId(7),
            description: DeviceDescription {
                name: "board".into(),
                path: "/dev/null".into(),
                kind: DeviceKind::Serial { protocol: SerialProtocol::Selvedge, baud: 115_200 },
            },
            at,
        }
    }

    fn imu_data(i: u32, arrived: Timestamp) -> DeviceEvent {
        let mut data = Vec::new();
        for v in [0.0f32, 0.0, 1.0, 0.0, 0.0, 0.0] {
            data.extend_from_slice(&v.to_le_bytes());
        }
        DeviceEvent::Data { device: DeviceId(7), arrived, bytes: encode_frame(0x01, i as u16, i * 10_000, &data) }
    }

    #[test]
    fn ticks_go_out_once_the_delay_has_passed_and_a_stall_skips_instead_of_bursting() {
        let mut p = PerceptionPipeline::new(PipelineParams::default()).unwrap();
        // 12 ms delay: at 12.5 ms only tick 0 is due.
        let f = p.advance_to(Timestamp(12_500_000));
        assert_eq!(f.iter().map(|f| f.tick).collect::<Vec<_>>(), [0]);
        assert!(f[0].stale.touch && f[0].stale.imu, "no devices: stale");
        let f = p.advance_to(Timestamp(20_000_000));
        assert_eq!(f.first().map(|f| f.tick), Some(1));
        assert_eq!(f.last().map(|f| f.tick), Some(8));
        // A 10 s stall: at most 1 s of ticks comes out.
        let f = p.advance_to(Timestamp(10_020_000_000));
        assert_eq!(f.len(), 1001);
        assert_eq!(f.last().map(|f| f.tick), Some(10_008));
        assert_eq!(p.stats().ticks_skipped, 10_008 - 8 - 1001);
    }

    #[test]
    fn imu_attitude_is_fresh_while_samples_flow_and_stale_after_they_stop() {
        let mut p = PerceptionPipeline::new(PipelineParams::default()).unwrap();
        p.push(&imu_connected(Timestamp(0)));
        let mut frames = Vec::new();
        for i in 0..100u32 {
            let t = Timestamp(u64::from(i) * 10_000_000 + 1_500_000);
            p.advance(t, &mut frames);
            p.push(&imu_data(i, t));
        }
        p.advance(Timestamp(1_200_000_000), &mut frames);
        let at = |tick: u64| frames.iter().find(|f| f.tick == tick).unwrap();
        assert!(at(500).attitude.is_some() && !at(500).stale.imu);
        assert!(at(1_100).stale.imu, "100 ms after the last sample");
        assert!(at(1_100).attitude.is_some(), "the last attitude is held");
        // Still and level: at rest, bias learned as zero, attitude level.
        let a = at(900).attitude.unwrap();
        assert!(a.at_rest);
        assert!(crate::filters::ahrs::tilt_deg(a.quaternion) < 1e-6);
        // Ticks are consecutive, none skipped or repeated.
        assert!(frames.windows(2).all(|w| w[1].tick == w[0].tick + 1));
    }

    #[test]
    fn garbage_and_unknown_devices_are_counted_not_fatal() {
        let mut p = PerceptionPipeline::new(PipelineParams::default()).unwrap();
        p.push(&DeviceEvent::Data { device: DeviceId(3), arrived: Timestamp(5), bytes: vec![1, 2, 3] });
        p.push(&DeviceEvent::Connected {
            device: DeviceId(4),
            description: DeviceDescription {
                name: "not a digitizer".into(),
                path: "x".into(),
                kind: DeviceKind::Hid { descriptor: vec![0xFF; 17] },
            },
            at: Timestamp(6),
        });
        p.push(&imu_connected(Timestamp(7)));
        p.push(&DeviceEvent::Data { device: DeviceId(7), arrived: Timestamp(8), bytes: vec![0; 4096] });
        p.push(&DeviceEvent::Data {
            device: DeviceId(7),
            arrived: Timestamp(9),
            bytes: (0..=255).chain([0]).collect(),
        });
        let s = p.stats();
        assert_eq!(s.unknown_device_events, 1);
        assert_eq!(s.unusable_devices, 1);
        assert!(s.imu[0].1.frame_errors + s.imu[0].1.bytes_skipped > 0);
        assert!(PerceptionPipeline::new(PipelineParams { tick_ns: 0, ..PipelineParams::default() }).is_err());
    }
}
