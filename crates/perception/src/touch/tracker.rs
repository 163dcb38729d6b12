//! Multi-touch tracking and resampling: contact frames at device times in, one list of
//! [`Contact`]s per 1 kHz tick out.
//!
//! Each touch gets a station ID for its whole life (digitizers reuse their Contact
//! Identifiers as soon as a finger lifts). Its samples are kept in a [`SampleTrack`] and
//! read back at every tick by linear interpolation; a tick after the newest sample holds
//! it. A touch appears at the first tick at or after the time of the report that put it
//! down and lifts at the first tick at or after the report that lifted it (a lift in the
//! same tick as its touch-down goes out one tick later, so a tick never has both): neither
//! moves by more than one tick. Position and pressure then go through One Euro filters;
//! the position filter's derivative is the contact's velocity.

use selvedge_types::{Contact, ContactPhase};

use super::frame::{ContactScale, TouchFrame};
use crate::filters::{OneEuroError, OneEuroFilter, OneEuroParams};
use crate::time::SampleTrack;

/// Tuning of a [`ContactTracker`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerParams {
    /// One Euro parameters for x and y (normalised units; `freq_hz` is the tick rate).
    pub position_filter: OneEuroParams,
    /// One Euro parameters for pressure.
    pub pressure_filter: OneEuroParams,
    /// A touch with no report for this long has lifted (a device that went away, or one
    /// whose lift report was lost), seconds.
    pub lost_after_s: f64,
    /// Most touches tracked at once; further touch-downs are ignored and counted.
    pub max_touches: usize,
}

impl Default for TrackerParams {
    /// Position: 3 Hz at rest, β = 10 per (screen width per second), so a 1 screen/s drag
    /// is filtered at 13 Hz; derivative at 1 Hz — jitter-free when still, little lag when
    /// moving. Pressure: 5 Hz, β = 0. Lost after 0.5 s; 20 touches.
    fn default() -> Self {
        Self {
            position_filter: OneEuroParams { freq_hz: 1000.0, min_cutoff_hz: 3.0, beta: 10.0, d_cutoff_hz: 1.0 },
            pressure_filter: OneEuroParams { freq_hz: 1000.0, min_cutoff_hz: 5.0, beta: 0.0, d_cutoff_hz: 1.0 },
            lost_after_s: 0.5,
            max_touches: 20,
        }
    }
}

/// x, y, pressure, width, height.
type TouchSample = [f64; 5];

#[derive(Debug, Clone)]
struct Touch {
    id: u32,
    device_id: i64,
    down_s: f64,
    up_s: Option<f64>,
    last_seen_s: f64,
    track: SampleTrack<TouchSample>,
    has_pressure: bool,
    has_size: bool,
    /// Tick at which Down went out.
    down_tick: Option<u64>,
    filters: [OneEuroFilter; 3],
}

/// What the tracker has seen.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct TrackerStats {
    /// Touches begun.
    pub touches: u64,
    /// Touches ended because no report came for `lost_after_s`.
    pub lost: u64,
    /// Touch-downs ignored because `max_touches` were down.
    pub over_limit: u64,
    /// Contacts with non-finite or absent X/Y, or a second contact with the same ID in one frame.
    pub rejected: u64,
}

/// Tracks touches across frames and reads them back at ticks.
#[derive(Debug, Clone)]
pub struct ContactTracker {
    p: TrackerParams,
    touches: Vec<Touch>,
    next_id: u32,
    stats: TrackerStats,
    /// Fresh filters (x, y, pressure), cloned for every new touch.
    prototype: [OneEuroFilter; 3],
}

impl ContactTracker {
    /// No touches; an error names the first invalid filter parameter.
    pub fn new(p: TrackerParams) -> Result<Self, OneEuroError> {
        let prototype = [
            OneEuroFilter::new(p.position_filter)?,
            OneEuroFilter::new(p.position_filter)?,
            OneEuroFilter::new(p.pressure_filter)?,
        ];
        Ok(Self { p, touches: Vec::new(), next_id: 1, stats: TrackerStats::default(), prototype })
    }

    /// Counters.
    pub fn stats(&self) -> TrackerStats {
        self.stats
    }

    /// Touches down (or lifted but not yet reported as up).
    pub fn active(&self) -> usize {
        self.touches.len()
    }

    /// Applies one frame whose (aligned) time is `t` seconds.
    pub fn apply(&mut self, t: f64, frame: &TouchFrame, scale: &ContactScale) {
        if !t.is_finite() {
            return;
        }
        let mut seen: Vec<i64> = Vec::with_capacity(frame.contacts.len());
        for c in &frame.contacts {
            let Some(s) = scale.apply(c) else {
                self.stats.rejected += 1;
                continue;
            };
            if !s.position.iter().all(|v| v.is_finite()) || seen.contains(&s.device_id) {
                self.stats.rejected += 1;
                continue;
            }
            seen.push(s.device_id);
            let sample = [
                s.position[0],
                s.position[1],
                s.pressure.unwrap_or(0.0),
                s.size.map_or(0.0, |z| z[0]),
                s.size.map_or(0.0, |z| z[1]),
            ];
            let live = self.touches.iter_mut().find(|k| k.up_s.is_none() && k.device_id == s.device_id);
            match (live, s.tip) {
                (Some(k), tip) => {
                    if t >= k.last_seen_s {
                        k.track.push(t, sample);
                        k.last_seen_s = t;
                    }
                    if !tip {
                        k.up_s = Some(t.max(k.down_s));
                    }
                }
                (None, true) => {
                    if self.touches.iter().filter(|k| k.up_s.is_none()).count() >= self.p.max_touches {
                        self.stats.over_limit += 1;
                        continue;
                    }
                    let mut track = SampleTrack::new(0.25);
                    track.push(t, sample);
                    let filters = self.prototype.clone();
                    self.touches.push(Touch {
                        id: self.next_id,
                        device_id: s.device_id,
                        down_s: t,
                        up_s: None,
                        last_seen_s: t,
                        track,
                        has_pressure: s.pressure.is_some(),
                        has_size: s.size.is_some(),
                        down_tick: None,
                        filters,
                    });
                    self.next_id = self.next_id.wrapping_add(1).max(1);
                    self.stats.touches += 1;
                }
                (None, false) => {} // the lift of a touch we never saw down
            }
        }
        if frame.complete {
            for k in self.touches.iter_mut().filter(|k| k.up_s.is_none() && !seen.contains(&k.device_id)) {
                k.up_s = Some(t.max(k.down_s));
            }
        }
    }

    /// Lifts every touch (the device went away) at `t` seconds.
    pub fn lift_all(&mut self, t: f64) {
        for k in self.touches.iter_mut().filter(|k| k.up_s.is_none()) {
            k.up_s = Some(if t.is_finite() { t.max(k.down_s) } else { k.last_seen_s });
        }
    }

    /// The contacts at tick `tick`, time `t` seconds, appended to `out`. Ticks must be
    /// asked for in increasing order. Returns whether any live touch's newest sample is
    /// older than `stale_s` (its values are held, not fresh).
    pub fn contacts_at(&mut self, tick: u64, t: f64, stale_s: f64, out: &mut Vec<Contact>) -> bool {
        let mut stale = false;
        for k in self.touches.iter_mut() {
            if k.up_s.is_none() && t - k.last_seen_s > self.p.lost_after_s {
                k.up_s = Some(k.last_seen_s);
                self.stats.lost += 1;
            }
        }
        let mut finished = Vec::new();
        for (i, k) in self.touches.iter_mut().enumerate() {
            if t < k.down_s {
                continue;
            }
            let phase = match (k.down_tick, k.up_s) {
                (None, _) => ContactPhase::Down,
                (Some(d), Some(u)) if t >= u && tick > d => ContactPhase::Up,
                _ => ContactPhase::Move,
            };
            let Some(r) = k.track.at(t) else { continue };
            if k.up_s.is_none() && r.age_s > stale_s {
                stale = true;
            }
            let v = r.value;
            let pos = [k.filters[0].filter_at(v[0], t), k.filters[1].filter_at(v[1], t)];
            let pressure = k.has_pressure.then(|| k.filters[2].filter_at(v[2], t).clamp(0.0, 1.0));
            out.push(Contact {
                id: k.id,
                device_id: k.device_id,
                phase,
                position: pos,
                raw_position: [v[0], v[1]],
                velocity: [k.filters[0].last_derivative(), k.filters[1].last_derivative()],
                pressure,
                size: k.has_size.then_some([v[3], v[4]]),
                age_s: t - k.down_s,
            });
            match phase {
                ContactPhase::Down => k.down_tick = Some(tick),
                ContactPhase::Up => finished.push(i),
                ContactPhase::Move => {}
            }
            k.track.forget_before(t);
        }
        for i in finished.into_iter().rev() {
            self.touches.remove(i);
        }
        stale
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hid::multitouch::ContactValues;

    fn scale() -> ContactScale {
        ContactScale::unit_for_tests()
    }

    fn frame(contacts: &[(i64, bool, f64)]) -> TouchFrame {
        TouchFrame {
            scan_time: None,
            contacts: contacts
                .iter()
                .map(|&(id, tip, x)| ContactValues {
                    id: Some(id),
                    tip: Some(tip as i64),
                    x: Some((x * 1000.0) as i64),
                    y: Some(500),
                    ..Default::default()
                })
                .collect(),
            complete: true,
        }
    }

    fn run(tracker: &mut ContactTracker, ticks: std::ops::Range<u64>) -> Vec<(u64, Vec<Contact>)> {
        ticks
            .map(|k| {
                let mut out = Vec::new();
                tracker.contacts_at(k, k as f64 * 1e-3, 0.05, &mut out);
                (k, out)
            })
            .collect()
    }

    #[test]
    fn down_and_up_land_on_the_first_tick_at_or_after_their_reports() {
        let mut tr = ContactTracker::new(TrackerParams::default()).unwrap();
        // Down at 10.3 ms, moves, lifts at 40.2 ms (tip 0 report).
        tr.apply(0.0103, &frame(&[(0, true, 0.1)]), &scale());
        tr.apply(0.0186, &frame(&[(0, true, 0.2)]), &scale());
        tr.apply(0.0402, &frame(&[(0, false, 0.3)]), &scale());
        let frames = run(&mut tr, 0..60);
        let down: Vec<u64> =
            frames.iter().filter(|(_, c)| c.iter().any(|c| c.phase == ContactPhase::Down)).map(|f| f.0).collect();
        let up: Vec<u64> =
            frames.iter().filter(|(_, c)| c.iter().any(|c| c.phase == ContactPhase::Up)).map(|f| f.0).collect();
        assert_eq!(down, [11]);
        assert_eq!(up, [41]);
        assert!(frames.iter().all(|(k, c)| c.is_empty() != (11..=41).contains(k)));
        // Raw positions are the linear interpolation of the reports.
        let at15 = &frames[15].1[0];
        assert!((at15.raw_position[0] - (0.1 + 0.1 * (0.015 - 0.0103) / (0.0186 - 0.0103))).abs() < 1e-3);
        assert_eq!(tr.active(), 0);
    }

    #[test]
    fn contact_ids_are_reused_by_the_device_but_not_by_the_station() {
        let mut tr = ContactTracker::new(TrackerParams::default()).unwrap();
        tr.apply(0.001, &frame(&[(0, true, 0.1)]), &scale());
        tr.apply(0.010, &frame(&[]), &scale()); // complete, empty: lifted
        tr.apply(0.020, &frame(&[(0, true, 0.9)]), &scale());
        let frames = run(&mut tr, 0..30);
        let ids: std::collections::BTreeSet<u32> = frames.iter().flat_map(|f| f.1.iter().map(|c| c.id)).collect();
        assert_eq!(ids.len(), 2);
    }

    #[test]
    fn a_touch_without_reports_lifts_after_lost_after_and_stale_is_flagged() {
        let mut tr = ContactTracker::new(TrackerParams::default()).unwrap();
        tr.apply(0.0, &frame(&[(3, true, 0.5)]), &scale());
        let mut out = Vec::new();
        assert!(!tr.contacts_at(0, 0.0, 0.05, &mut out));
        assert!(tr.contacts_at(100, 0.1, 0.05, &mut out), "100 ms without a report is stale");
        out.clear();
        tr.contacts_at(600, 0.6, 0.05, &mut out);
        assert_eq!(out[0].phase, ContactPhase::Up);
        assert_eq!(tr.stats().lost, 1);
        assert_eq!(tr.active(), 0);
    }

    #[test]
    fn garbage_contacts_are_rejected_and_the_touch_limit_holds() {
        let mut tr = ContactTracker::new(TrackerParams { max_touches: 2, ..TrackerParams::default() }).unwrap();
        tr.apply(0.0, &frame(&[(1, true, 0.1), (1, true, 0.2), (2, true, 0.3), (3, true, 0.4)]), &scale());
        assert_eq!(tr.active(), 2);
        assert_eq!(tr.stats().rejected, 1);
        assert_eq!(tr.stats().over_limit, 1);
        tr.apply(f64::NAN, &frame(&[(4, true, 0.5)]), &scale());
        assert_eq!(tr.active(), 2);
    }
}
