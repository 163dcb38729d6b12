//! Touch sessions: the script's fingers, sampled on the device clock, encoded as input
//! reports of a real descriptor's layout, and their exact ground truth.

use selvedge_perception::hid::multitouch::{ElementRef, SlotLayout, TouchReportLayout};
use selvedge_perception::hid::{ContactValues, MultitouchLayout, RangeCheck, ReportDescriptor, TouchReport};
use serde::Serialize;

use super::script::{script_name, Finger, Motion};
use super::timing::{Timing, Transport, MAX_SAMPLES};
use super::{GeneratorError, GestureScript, ScriptOptions};
use crate::recording::{DeviceInfo, RecordedEvent, Recording};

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

/// A fraction in [0, 1] as a logical value of `range`.
fn scale(range: Option<(i64, i64)>, f: f64) -> Option<i64> {
    range.map(|(lo, hi)| {
        let v = (lo as f64 + f.clamp(0.0, 1.0) * (hi as f64 - lo as f64)).round();
        (v as i64).clamp(lo, hi)
    })
}

/// "Yes" (1, clamped into the field's range) for flags such as Confidence.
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
        let origin = script.origin();
        let layout = self.layout.report(self.report_id).ok_or(GeneratorError::NoTouchReport)?;
        let o = &script.options;
        let timing = Timing::new(o, o.rate_hz);
        let mut fingers = script.fingers();
        if fingers.is_empty() {
            return Err(GeneratorError::NoActions { origin: origin.to_string(), what: "touch" });
        }
        fingers.sort_by(|a, b| a.down_s.total_cmp(&b.down_s));
        let spans = frame_spans(&timing, &fingers);
        let frame_numbers = frames_with_contacts(&spans, o.rate_hz, origin)?;
        let mut writer = SessionWriter {
            generator: self,
            plan: self.report_plan(layout),
            timing: &timing,
            fingers: &fingers,
            spans,
            origin,
            options: o,
            transport: Transport::new(o.seed),
            assigned: vec![None; fingers.len()],
            contacts: fingers.iter().map(TruthContact::of).collect(),
            events: Vec::new(),
            frames: Vec::new(),
            truth_events: Vec::new(),
        };
        for &n in &frame_numbers {
            writer.frame(n)?;
        }
        Ok(writer.finish(layout))
    }

    /// The ranges and limits every frame of `layout` is encoded with.
    fn report_plan(&self, layout: &TouchReportLayout) -> ReportPlan {
        let slot_ranges: Vec<SlotRanges> = layout.slots.iter().map(|s| self.ranges(s)).collect();
        ReportPlan {
            id_range: self.shared_id_range(layout, &slot_ranges),
            count_range: layout.contact_count.and_then(|e| self.layout.element_range(e)),
            scan_range: layout.scan_time.and_then(|e| self.layout.element_range(e)),
            slots: slot_ranges,
        }
    }

    /// Contact IDs every slot can carry: from the logical minimum up, past a (often
    /// sloppy) logical maximum as far as the bits go, as real firmware does; `None` when a
    /// slot has no Contact ID field.
    fn shared_id_range(&self, layout: &TouchReportLayout, slot_ranges: &[SlotRanges]) -> Option<(i64, i64)> {
        let mut range: Option<(i64, i64)> = None;
        for (s, r) in layout.slots.iter().zip(slot_ranges) {
            let (e, (lo, _)) = (s.id?, r.id?);
            let (_, hi) = self.layout.element_bits_range(e)?;
            range = Some(match range {
                None => (lo, hi),
                Some((a, b)) => (a.max(lo), b.min(hi)),
            });
        }
        range.filter(|(lo, hi)| lo <= hi)
    }
}

/// What every frame of one report is encoded with.
struct ReportPlan {
    slots: Vec<SlotRanges>,
    count_range: Option<(i64, i64)>,
    scan_range: Option<(i64, i64)>,
    id_range: Option<(i64, i64)>,
}

impl TruthContact {
    /// A finger's truth before any frame reported it.
    fn of(f: &Finger) -> Self {
        TruthContact {
            action: f.action.clone(),
            finger: f.finger,
            contact_id: None,
            down_s: f.down_s,
            up_s: f.up_s,
            pressure: f.pressure,
            motion: f.motion.clone(),
            samples: Vec::new(),
        }
    }
}

/// The frames each finger appears in: down from the first frame at or after its true
/// touch-down, tip 0 once in the first frame at or after its lift-off.
fn frame_spans(timing: &Timing, fingers: &[Finger]) -> Vec<(u64, u64)> {
    fingers
        .iter()
        .map(|f| {
            let first = timing.first_at_or_after(f.down_s);
            let lift = timing.first_at_or_after(f.up_s).max(first + 1);
            (first, lift)
        })
        .collect()
}

/// Every frame with a contact in it, in order. Contacts are sparse in time, so these are
/// listed rather than every frame of the session scanned; more than [`MAX_SAMPLES`]
/// reports is an error.
fn frames_with_contacts(spans: &[(u64, u64)], rate_hz: f64, origin: &str) -> Result<Vec<u64>, GeneratorError> {
    let total: u64 = spans.iter().map(|&(a, b)| b - a + 1).sum();
    if total > MAX_SAMPLES {
        return Err(GeneratorError::Invalid {
            origin: origin.to_string(),
            key: "options.rate_hz".into(),
            message: format!("the touches span {total} reports at {rate_hz} Hz, more than {MAX_SAMPLES}"),
        });
    }
    let mut frames: Vec<u64> = spans.iter().flat_map(|&(a, b)| a..=b).collect();
    frames.sort_unstable();
    frames.dedup();
    Ok(frames)
}

/// A session being written frame by frame: the recording's events and the truth so far.
struct SessionWriter<'a> {
    generator: &'a HidGenerator,
    plan: ReportPlan,
    timing: &'a Timing,
    fingers: &'a [Finger],
    spans: Vec<(u64, u64)>,
    origin: &'a str,
    options: &'a ScriptOptions,
    transport: Transport,
    /// Contact ID held by each finger while it is down.
    assigned: Vec<Option<i64>>,
    contacts: Vec<TruthContact>,
    events: Vec<RecordedEvent>,
    frames: Vec<TruthFrame>,
    truth_events: Vec<TruthEvent>,
}

impl SessionWriter<'_> {
    /// Device frame `n`: its contacts get IDs, are spread over as many reports as the
    /// slots need (hybrid mode) and sent; lifted fingers free their IDs afterwards.
    fn frame(&mut self, n: u64) -> Result<(), GeneratorError> {
        let t = self.timing.true_time(n);
        let dev = self.timing.device_time(n);
        let active: Vec<usize> =
            (0..self.fingers.len()).filter(|&i| self.spans[i].0 <= n && n <= self.spans[i].1).collect();
        if active.is_empty() {
            return Ok(());
        }
        if let Some((_, max)) = self.plan.count_range {
            if active.len() as i64 > max {
                return Err(self.too_many(t, active.len(), max, format!("Contact Count logical maximum {max}")));
            }
        }
        self.assign_ids(t, &active)?;
        let ticks = (dev * 1e4).round() as i64;
        let scan_time = self.plan.scan_range.map(|(lo, hi)| lo + ticks.rem_euclid(hi - lo + 1));
        let frame_index = self.frames.len();
        let chunks: Vec<&[usize]> = active.chunks(self.plan.slots.len().max(1)).collect();
        self.frames.push(TruthFrame {
            time_s: t,
            device_time_s: dev,
            scan_time,
            contacts: active.clone(),
            first_event: self.events.len(),
            reports: chunks.len(),
        });
        for (k, chunk) in chunks.iter().enumerate() {
            let contacts: Vec<ContactValues> =
                chunk.iter().enumerate().map(|(slot, &i)| self.contact(n, t, frame_index, slot, i)).collect();
            // Hybrid mode (Microsoft's multitouch spec): the first report of a frame
            // carries the frame's contact count, the others 0, all the same scan time.
            let count = self.plan.count_range.map(|_| if k == 0 { active.len() as i64 } else { 0 });
            self.send(
                TouchReport { report_id: self.generator.report_id, contact_count: count, scan_time, contacts },
                t,
                dev,
                frame_index,
            )?;
        }
        for &i in &active {
            if n >= self.spans[i].1 {
                self.assigned[i] = None;
            }
        }
        Ok(())
    }

    /// Contact IDs: the smallest free one when a finger first appears; a lifted finger's
    /// ID is free from the next frame on.
    fn assign_ids(&mut self, t: f64, active: &[usize]) -> Result<(), GeneratorError> {
        let Some((lo, hi)) = self.plan.id_range else { return Ok(()) };
        for &i in active {
            if self.assigned[i].is_none() {
                let used: Vec<i64> =
                    active.iter().filter_map(|&j| if j != i { self.assigned[j] } else { None }).collect();
                let id = (lo..=hi).find(|v| !used.contains(v)).ok_or_else(|| {
                    self.too_many(t, active.len(), hi - lo + 1, format!("Contact ID values {lo}..={hi}"))
                })?;
                self.assigned[i] = Some(id);
                self.contacts[i].contact_id = Some(id);
            }
        }
        Ok(())
    }

    /// Finger `i` in `slot` of a report of frame `n` (true time `t`), recorded in its truth.
    fn contact(&mut self, n: u64, t: f64, frame: usize, slot: usize, i: usize) -> ContactValues {
        let (f, r, o) = (&self.fingers[i], &self.plan.slots[slot], self.options);
        let tip = n < self.spans[i].1;
        let p = self.contacts[i].position_at(t);
        let (x, y) = (scale(r.x, p[0]), scale(r.y, p[1]));
        self.contacts[i].samples.push(TruthSample {
            frame,
            time_s: t,
            x: p[0],
            y: p[1],
            tip,
            logical_x: x,
            logical_y: y,
        });
        ContactValues {
            id: r.id.and(self.assigned[i]),
            tip: r.tip.map(|(lo, hi)| i64::from(tip).clamp(lo, hi)),
            x,
            y,
            pressure: scale(r.pressure, if tip { f.pressure } else { 0.0 }),
            width: scale(r.width, o.contact_size),
            height: scale(r.height, o.contact_size),
            confidence: one(r.confidence),
            in_range: one(r.in_range),
        }
    }

    /// Encodes `report` and sends it over the jittery transport.
    fn send(&mut self, report: TouchReport, t: f64, dev: f64, frame: usize) -> Result<(), GeneratorError> {
        let bytes = self
            .generator
            .layout
            .encode_with(&report, RangeCheck::Bits)
            .map_err(|source| GeneratorError::Encode { origin: self.origin.to_string(), time_s: t, source })?;
        let (at_us, delay) = self.transport.arrive(self.timing, t);
        self.truth_events.push(TruthEvent {
            frame,
            time_s: t,
            device_time_s: dev,
            arrival_s: at_us as f64 * 1e-6,
            delay_s: delay,
        });
        self.events.push(RecordedEvent::from_micros(at_us, bytes));
        Ok(())
    }

    fn too_many(&self, t: f64, active: usize, max: i64, why: String) -> GeneratorError {
        GeneratorError::TooManyContacts { origin: self.origin.to_string(), time_s: t, active, max, why }
    }

    /// The recording and its truth.
    fn finish(self, layout: &TouchReportLayout) -> HidSession {
        let (g, o) = (self.generator, self.options);
        let nslots = layout.slots.len();
        let recording = Recording {
            name: Some(g.name.clone().unwrap_or_else(|| "Selvedge synthetic touchscreen".to_string())),
            info: g.info,
            descriptor: Some(g.descriptor.clone()),
            comments: vec![format!(
                "synthetic: selvedge-mock generator from {}; report {}, {} slots, {} Hz, drift {} ppm, \
                 latency {} ms, jitter {} ms (exponential mean), seed {}",
                script_name(self.origin),
                g.report_id,
                nslots,
                o.rate_hz,
                o.drift_ppm,
                o.latency_ms,
                o.jitter_ms,
                o.seed
            )],
            events: self.events,
            ..Recording::default()
        };
        let first = layout.slots.first();
        let truth = HidTruth {
            report_id: g.report_id,
            slots: nslots,
            x_range: first.and_then(|s| s.x).and_then(|e| g.layout.element_range(e)),
            y_range: first.and_then(|s| s.y).and_then(|e| g.layout.element_range(e)),
            scan_time_range: self.plan.scan_range,
            contacts: self.contacts,
            frames: self.frames,
            events: self.truth_events,
        };
        HidSession { recording, truth }
    }
}
