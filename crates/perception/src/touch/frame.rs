//! From decoded reports to contact frames. A digitizer reports a *frame* of contacts per
//! scan; a report has a fixed number of slots, so a frame with more contacts than slots
//! is sent in hybrid mode (Microsoft, "Windows Precision Touchpad / touch screen: hybrid
//! mode"): the first report carries the frame's total Contact Count, the following ones
//! Contact Count 0 and the same Scan Time, each filling its slots in order until the count
//! is reached. Slots past the count are unused and ignored, whatever they hold.
//!
//! Digitizers without a Contact Count field report the contacts they have in each report
//! (tip switch or in-range set, or a lift with tip 0); their frames are partial updates:
//! a contact absent from one is not thereby lifted.

use crate::hid::multitouch::{ContactValues, MultitouchLayout, TouchReport, TouchReportLayout};

/// The logical → normalised mapping of one report's contact fields.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactScale {
    x: (f64, f64),
    y: (f64, f64),
    pressure: Option<(f64, f64)>,
}

fn range(layout: &MultitouchLayout, r: Option<crate::hid::multitouch::ElementRef>) -> Option<(f64, f64)> {
    let f = layout.fields.get(r?.field)?;
    let (lo, hi) = (f.logical_min as f64, f.logical_max as f64);
    (hi > lo).then_some((lo, hi))
}

impl ContactScale {
    /// The ranges of the first slot of `report` (all slots of a report share them).
    pub fn of(layout: &MultitouchLayout, report: &TouchReportLayout) -> Self {
        let s = report.slots.first();
        Self {
            x: s.and_then(|s| range(layout, s.x)).unwrap_or((0.0, 1.0)),
            y: s.and_then(|s| range(layout, s.y)).unwrap_or((0.0, 1.0)),
            pressure: s.and_then(|s| range(layout, s.pressure)),
        }
    }

    /// X and Y over 0..1000, no pressure (hand-built frames in tests).
    #[cfg(test)]
    pub(crate) fn unit_for_tests() -> Self {
        Self { x: (0.0, 1000.0), y: (0.0, 1000.0), pressure: None }
    }

    fn norm(v: i64, (lo, hi): (f64, f64)) -> f64 {
        (v as f64 - lo) / (hi - lo)
    }

    /// Normalised position (0..1 over the logical range), pressure (0..1) and size (width
    /// over the X range, height over the Y range).
    pub fn apply(&self, c: &ContactValues) -> Option<ScaledContact> {
        let (x, y) = (c.x?, c.y?);
        Some(ScaledContact {
            device_id: c.id.unwrap_or(0),
            tip: c.tip.is_none_or(|t| t != 0),
            position: [Self::norm(x, self.x), Self::norm(y, self.y)],
            pressure: self.pressure.zip(c.pressure).map(|(r, p)| Self::norm(p, r).clamp(0.0, 1.0)),
            size: c.width.zip(c.height).map(|(w, h)| {
                [(w as f64 / (self.x.1 - self.x.0)).max(0.0), (h as f64 / (self.y.1 - self.y.0)).max(0.0)]
            }),
        })
    }
}

/// One contact of a frame in normalised units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScaledContact {
    /// Contact Identifier as sent (0 when the digitizer sends none).
    pub device_id: i64,
    /// Tip switch (true when the digitizer has none: a reported contact touches).
    pub tip: bool,
    /// Position, 0..1 over the logical X and Y ranges.
    pub position: [f64; 2],
    /// Tip pressure 0..1.
    pub pressure: Option<f64>,
    /// Width and height in the units of `position`.
    pub size: Option<[f64; 2]>,
}

/// A complete (or partial) frame of contacts.
#[derive(Debug, Clone, PartialEq)]
pub struct TouchFrame {
    /// Scan Time of the frame's first report.
    pub scan_time: Option<i64>,
    /// The frame's contacts, logical values as sent.
    pub contacts: Vec<ContactValues>,
    /// True when the frame lists every contact on the surface (it had a Contact Count),
    /// so contacts missing from it have lifted.
    pub complete: bool,
}

/// What the assembler has seen.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct AssemblerStats {
    /// Frames emitted.
    pub frames: u64,
    /// Hybrid frames cut short by the next frame's first report (a report was lost).
    pub incomplete_frames: u64,
    /// Continuation reports with no frame to continue (dropped).
    pub orphan_reports: u64,
}

/// Gathers reports into frames, hybrid mode included.
#[derive(Debug, Clone, Default)]
pub struct TouchFrameAssembler {
    pending: Option<(TouchFrame, usize)>,
    stats: AssemblerStats,
}

impl TouchFrameAssembler {
    /// No frame in progress.
    pub fn new() -> Self {
        Self::default()
    }

    /// Counters.
    pub fn stats(&self) -> AssemblerStats {
        self.stats
    }

    /// Whether a hybrid frame is waiting for more reports.
    pub fn is_pending(&self) -> bool {
        self.pending.is_some()
    }

    /// Takes one report; returns the frames it completes (at most two: a frame cut short
    /// by this report, and this report's own).
    pub fn push(&mut self, report: &TouchReport) -> Vec<TouchFrame> {
        let mut out = Vec::new();
        match report.contact_count {
            Some(n) if n > 0 => {
                if let Some((frame, _)) = self.pending.take() {
                    self.stats.incomplete_frames += 1;
                    out.push(frame);
                }
                // Absurd counts are capped at a sane frame size (no allocation storms).
                let total = (n as usize).min(256);
                let take = total.min(report.contacts.len());
                let frame = TouchFrame {
                    scan_time: report.scan_time,
                    contacts: report.contacts[..take].to_vec(),
                    complete: true,
                };
                if take < total {
                    self.pending = Some((frame, total));
                } else {
                    out.push(frame);
                }
            }
            Some(_) => {
                // Contact Count 0: the next report of a hybrid frame, or a frame with no
                // contacts (every finger has lifted).
                match self.pending.take() {
                    Some((mut frame, total)) if frame.scan_time == report.scan_time || report.scan_time.is_none() => {
                        let take = (total - frame.contacts.len()).min(report.contacts.len());
                        frame.contacts.extend_from_slice(&report.contacts[..take]);
                        if frame.contacts.len() < total {
                            self.pending = Some((frame, total));
                        } else {
                            out.push(frame);
                        }
                    }
                    Some((frame, _)) => {
                        // A new scan with count 0: the old frame lost reports, this one is empty.
                        self.stats.incomplete_frames += 1;
                        out.push(frame);
                        out.push(TouchFrame { scan_time: report.scan_time, contacts: Vec::new(), complete: true });
                    }
                    None => {
                        if report.contacts.iter().any(|c| c.tip.unwrap_or(0) != 0) {
                            // Touching slots in a count-0 report with no frame open.
                            self.stats.orphan_reports += 1;
                        } else {
                            out.push(TouchFrame { scan_time: report.scan_time, contacts: Vec::new(), complete: true });
                        }
                    }
                }
            }
            None => {
                // No Contact Count: every slot that touches or is in range, plus lifts
                // (tip 0 with an ID) — the tracker ignores lifts of contacts it never saw.
                let contacts = report
                    .contacts
                    .iter()
                    .filter(|c| {
                        c.tip.unwrap_or(0) != 0 || c.in_range.unwrap_or(0) != 0 || (c.tip.is_some() && c.id.is_some())
                    })
                    .copied()
                    .collect();
                out.push(TouchFrame { scan_time: report.scan_time, contacts, complete: false });
            }
        }
        self.stats.frames += out.len() as u64;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn contact(id: i64, x: i64) -> ContactValues {
        ContactValues { id: Some(id), tip: Some(1), x: Some(x), y: Some(0), ..Default::default() }
    }

    fn report(count: Option<i64>, scan: i64, ids: &[i64], slots: usize) -> TouchReport {
        let mut contacts: Vec<ContactValues> = ids.iter().map(|&i| contact(i, 10 * i)).collect();
        // Unused slots hold whatever the device leaves there (Steam Deck: ID 15, X 4095).
        contacts.resize(slots, ContactValues { id: Some(15), tip: Some(0), x: Some(4095), ..Default::default() });
        TouchReport { report_id: 1, contact_count: count, scan_time: Some(scan), contacts }
    }

    #[test]
    fn hybrid_frames_span_reports_and_ignore_unused_slots() {
        let mut a = TouchFrameAssembler::new();
        // 5 contacts over 2-slot reports: 2 + 2 + 1.
        assert!(a.push(&report(Some(5), 100, &[1, 2], 2)).is_empty());
        assert!(a.push(&report(Some(0), 100, &[3, 4], 2)).is_empty());
        let f = a.push(&report(Some(0), 100, &[5], 2));
        assert_eq!(f.len(), 1);
        assert_eq!(f[0].contacts.iter().map(|c| c.id.unwrap()).collect::<Vec<_>>(), [1, 2, 3, 4, 5]);
        assert!(f[0].complete);
        // A parallel-mode frame with one contact in a 4-slot report.
        let f = a.push(&report(Some(1), 200, &[7], 4));
        assert_eq!(f[0].contacts.len(), 1, "slots past the count are unused");
        // Everything lifted: count 0, no frame open.
        let f = a.push(&report(Some(0), 300, &[], 4));
        assert_eq!(f.len(), 1);
        assert!(f[0].contacts.is_empty() && f[0].complete);
        assert_eq!(a.stats().incomplete_frames, 0);
    }

    #[test]
    fn a_lost_continuation_report_closes_the_frame_early_and_is_counted() {
        let mut a = TouchFrameAssembler::new();
        assert!(a.push(&report(Some(3), 100, &[1, 2], 2)).is_empty());
        // The report with contact 3 was lost; the next scan starts.
        let f = a.push(&report(Some(1), 200, &[1], 2));
        assert_eq!(f.len(), 2);
        assert_eq!(f[0].contacts.len(), 2);
        assert_eq!(f[1].contacts.len(), 1);
        assert_eq!(a.stats().incomplete_frames, 1);
        // A continuation with nothing open is dropped and counted.
        assert!(a.push(&report(Some(0), 300, &[4], 2)).is_empty());
        assert_eq!(a.stats().orphan_reports, 1);
    }

    #[test]
    fn without_contact_count_each_report_is_a_partial_frame() {
        let mut a = TouchFrameAssembler::new();
        let mut r = report(None, 0, &[3], 1);
        r.scan_time = None;
        let f = a.push(&r);
        assert_eq!(f.len(), 1);
        assert!(!f[0].complete);
        assert_eq!(f[0].contacts[0].id, Some(3));
    }

    #[test]
    fn absurd_counts_do_not_allocate_or_panic() {
        let mut a = TouchFrameAssembler::new();
        assert!(a.push(&report(Some(i64::MAX), 1, &[1], 1)).is_empty());
        for _ in 0..300 {
            a.push(&report(Some(0), 1, &[2], 1));
        }
        assert!(!a.is_pending(), "capped at 256 contacts");
    }
}
