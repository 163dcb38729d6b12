//! Gesture recognition on the filtered contacts of each tick: tap, press, drag (with its
//! slip vector and velocity), and the multi-finger pinch (scale — the paper's dynamic
//! scaling) and rotate.
//!
//! One finger: it is a *tap* if it lifts within `tap_max_s` without leaving a `slop`
//! circle around where it landed; a *press* once it stays inside the circle for
//! `press_min_s` or pushes harder than `press_pressure`; a *drag* once it leaves the
//! circle, reported every tick with the movement since the last tick.
//!
//! Two or more fingers: the transform of the whole hand about its centroid. Spread is the
//! fingers' mean distance from the centroid and turn the mean change of their bearings, so
//! three or ten fingers work as well as two. Steps are taken between consecutive ticks
//! over the fingers present in both, so a finger landing or lifting never makes the scale
//! jump. Pinch (rotate) starts once the scale leaves 1 ± `pinch_slop` (the turn exceeds
//! `rotate_slop_rad`) and then reports every tick until fewer than two fingers remain.

use selvedge_types::{Contact, ContactPhase, GestureEvent};

/// Thresholds of a [`GestureRecogniser`] (positions in normalised screen units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GestureParams {
    /// Radius a finger may wander and still tap or press.
    pub slop: f64,
    /// Longest tap, seconds.
    pub tap_max_s: f64,
    /// Hold time that makes a press, seconds.
    pub press_min_s: f64,
    /// Pressure (0..1) that makes a press at once, on digitizers that measure it.
    pub press_pressure: f64,
    /// Scale change that starts a pinch.
    pub pinch_slop: f64,
    /// Turn that starts a rotation, radians.
    pub rotate_slop_rad: f64,
}

impl Default for GestureParams {
    /// 2 % of the screen, 0.3 s taps, 0.4 s or 60 % pressure presses, 5 % pinch, 8° turn.
    fn default() -> Self {
        Self {
            slop: 0.02,
            tap_max_s: 0.3,
            press_min_s: 0.4,
            press_pressure: 0.6,
            pinch_slop: 0.05,
            rotate_slop_rad: 8f64.to_radians(),
        }
    }
}

#[derive(Debug, Clone)]
struct Finger {
    id: u32,
    start: [f64; 2],
    last: [f64; 2],
    moved: bool,
    pressing: bool,
    dragging: bool,
    /// Took part in a multi-finger gesture: no tap, press or drag any more.
    multi: bool,
}

#[derive(Debug, Clone, Default)]
struct Multi {
    scale: f64,
    angle: f64,
    pinching: bool,
    rotating: bool,
    /// (id, position) of the fingers at the previous tick.
    prev: Vec<(u32, [f64; 2])>,
}

/// Turns each tick's contacts into gesture events.
#[derive(Debug, Clone)]
pub struct GestureRecogniser {
    p: GestureParams,
    fingers: Vec<Finger>,
    multi: Option<Multi>,
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    a - t * (a / t).round()
}

impl GestureRecogniser {
    /// No fingers down.
    pub fn new(p: GestureParams) -> Self {
        Self { p, fingers: Vec::new(), multi: None }
    }

    /// The events of one tick, appended to `out`. `contacts` is the tick's list from the
    /// tracker (Down, Move and Up phases).
    pub fn update(&mut self, contacts: &[Contact], out: &mut Vec<GestureEvent>) {
        let p = self.p;
        // Fingers that landed.
        for c in contacts.iter().filter(|c| c.phase == ContactPhase::Down) {
            if !self.fingers.iter().any(|f| f.id == c.id) && c.position.iter().all(|v| v.is_finite()) {
                self.fingers.push(Finger {
                    id: c.id,
                    start: c.position,
                    last: c.position,
                    moved: false,
                    pressing: false,
                    dragging: false,
                    multi: false,
                });
            }
        }
        let down: Vec<&Contact> = contacts
            .iter()
            .filter(|c| c.phase != ContactPhase::Up && c.position.iter().all(|v| v.is_finite()))
            .collect();

        // Two or more fingers: every finger present joins the multi-finger gesture.
        if down.len() >= 2 {
            for f in self.fingers.iter_mut().filter(|f| down.iter().any(|c| c.id == f.id)) {
                if !f.multi {
                    f.multi = true;
                    if f.pressing {
                        f.pressing = false;
                        out.push(GestureEvent::PressEnd { id: f.id });
                    }
                    if f.dragging {
                        f.dragging = false;
                        out.push(GestureEvent::DragEnd { id: f.id, at: f.last });
                    }
                }
            }
            self.multi_step(&down, out);
        } else if let Some(m) = self.multi.take() {
            if m.pinching || m.rotating {
                out.push(GestureEvent::MultiEnd);
            }
        }

        // One finger at a time.
        for c in contacts {
            let Some(f) = self.fingers.iter_mut().find(|f| f.id == c.id) else { continue };
            if !c.position.iter().all(|v| v.is_finite()) {
                continue;
            }
            let delta = [c.position[0] - f.last[0], c.position[1] - f.last[1]];
            f.last = c.position;
            if !f.moved && dist(c.position, f.start) > p.slop {
                f.moved = true;
            }
            if f.multi {
                continue;
            }
            if c.phase == ContactPhase::Up {
                if f.pressing {
                    out.push(GestureEvent::PressEnd { id: f.id });
                } else if f.dragging {
                    out.push(GestureEvent::DragEnd { id: f.id, at: c.position });
                } else if !f.moved && c.age_s <= p.tap_max_s {
                    out.push(GestureEvent::Tap { id: f.id, at: f.start });
                }
                continue;
            }
            if f.moved {
                if f.pressing {
                    f.pressing = false;
                    out.push(GestureEvent::PressEnd { id: f.id });
                }
                f.dragging = true;
                out.push(GestureEvent::Drag { id: f.id, from: f.start, at: c.position, delta, velocity: c.velocity });
            } else if !f.pressing && (c.age_s >= p.press_min_s || c.pressure.is_some_and(|q| q >= p.press_pressure)) {
                f.pressing = true;
                out.push(GestureEvent::PressStart { id: f.id, at: f.start });
            }
        }
        let lifted: Vec<u32> = contacts.iter().filter(|c| c.phase == ContactPhase::Up).map(|c| c.id).collect();
        self.fingers.retain(|f| !lifted.contains(&f.id));
    }

    fn multi_step(&mut self, down: &[&Contact], out: &mut Vec<GestureEvent>) {
        let p = self.p;
        let m = self.multi.get_or_insert_with(|| Multi { scale: 1.0, ..Multi::default() });
        let now: Vec<(u32, [f64; 2])> = down.iter().map(|c| (c.id, c.position)).collect();
        let n = now.len() as f64;
        let centre = [now.iter().map(|c| c.1[0]).sum::<f64>() / n, now.iter().map(|c| c.1[1]).sum::<f64>() / n];
        // Step over the fingers present at both ticks.
        let common: Vec<([f64; 2], [f64; 2])> =
            now.iter().filter_map(|(id, a)| m.prev.iter().find(|(j, _)| j == id).map(|(_, b)| (*b, *a))).collect();
        let (mut step, mut step_rad) = (1.0, 0.0);
        if common.len() >= 2 {
            let k = common.len() as f64;
            let c0 = [common.iter().map(|c| c.0[0]).sum::<f64>() / k, common.iter().map(|c| c.0[1]).sum::<f64>() / k];
            let c1 = [common.iter().map(|c| c.1[0]).sum::<f64>() / k, common.iter().map(|c| c.1[1]).sum::<f64>() / k];
            let s0 = common.iter().map(|c| dist(c.0, c0)).sum::<f64>() / k;
            let s1 = common.iter().map(|c| dist(c.1, c1)).sum::<f64>() / k;
            if s0 > 1e-9 && s1 > 1e-9 && (s1 / s0).is_finite() {
                step = s1 / s0;
                // Screen y points down: counter-clockwise on screen is atan2(−dy, dx).
                step_rad = common
                    .iter()
                    .map(|c| {
                        let a0 = (-(c.0[1] - c0[1])).atan2(c.0[0] - c0[0]);
                        let a1 = (-(c.1[1] - c1[1])).atan2(c.1[0] - c1[0]);
                        wrap(a1 - a0)
                    })
                    .sum::<f64>()
                    / k;
            }
        }
        m.prev = now;
        m.scale *= step;
        m.angle += step_rad;
        if !m.pinching && (m.scale - 1.0).abs() > p.pinch_slop {
            m.pinching = true;
        }
        if !m.rotating && m.angle.abs() > p.rotate_slop_rad {
            m.rotating = true;
        }
        if m.pinching {
            out.push(GestureEvent::Pinch { centre, scale: m.scale, step });
        }
        if m.rotating {
            out.push(GestureEvent::Rotate { centre, angle_rad: m.angle, step_rad });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn contact(id: u32, phase: ContactPhase, pos: [f64; 2], age_s: f64) -> Contact {
        Contact {
            id,
            device_id: id as i64,
            phase,
            position: pos,
            raw_position: pos,
            velocity: [0.0; 2],
            pressure: None,
            size: None,
            age_s,
        }
    }

    /// A finger: (id, down tick, up tick, path over seconds since down).
    type Script<'a> = (u32, u64, u64, &'a dyn Fn(f64) -> [f64; 2]);

    /// Runs scripted fingers at 1 kHz.
    fn run(fingers: &[Script], ticks: u64) -> Vec<(u64, GestureEvent)> {
        let mut g = GestureRecogniser::new(GestureParams::default());
        let mut events = Vec::new();
        for k in 0..ticks {
            let mut cs = Vec::new();
            for &(id, d, u, path) in fingers {
                if k < d || k > u {
                    continue;
                }
                let phase = if k == d {
                    ContactPhase::Down
                } else if k == u {
                    ContactPhase::Up
                } else {
                    ContactPhase::Move
                };
                cs.push(contact(id, phase, path((k - d) as f64 * 1e-3), (k - d) as f64 * 1e-3));
            }
            let mut out = Vec::new();
            g.update(&cs, &mut out);
            events.extend(out.into_iter().map(|e| (k, e)));
        }
        events
    }

    #[test]
    fn a_short_still_touch_is_a_tap_and_a_long_one_a_press() {
        let still = |_: f64| [0.4, 0.6];
        let ev = run(&[(1, 10, 150, &still)], 200);
        assert_eq!(ev, [(150, GestureEvent::Tap { id: 1, at: [0.4, 0.6] })]);
        let ev = run(&[(1, 10, 800, &still)], 900);
        assert_eq!(
            ev,
            [(410, GestureEvent::PressStart { id: 1, at: [0.4, 0.6] }), (800, GestureEvent::PressEnd { id: 1 })]
        );
    }

    #[test]
    fn a_sliding_finger_drags_with_its_slip_vector() {
        let slide = |t: f64| [0.2 + 0.5 * t, 0.5];
        let ev = run(&[(1, 0, 400, &slide)], 401);
        let drags: Vec<&GestureEvent> =
            ev.iter().map(|e| &e.1).filter(|e| matches!(e, GestureEvent::Drag { .. })).collect();
        // Leaves the 0.02 slop circle after 40 ms.
        assert_eq!(ev.iter().find(|e| matches!(e.1, GestureEvent::Drag { .. })).unwrap().0, 41);
        let total: f64 =
            drags.iter().map(|e| if let GestureEvent::Drag { delta, .. } = e { delta[0] } else { 0.0 }).sum();
        // Slip vectors add up to the movement from the first drag tick's previous position.
        assert!((total - 0.5 * 0.359).abs() < 1e-9, "{total}");
        assert!(matches!(ev.last().unwrap().1, GestureEvent::DragEnd { id: 1, .. }));
        assert!(!ev.iter().any(|e| matches!(e.1, GestureEvent::Tap { .. })));
    }

    #[test]
    fn two_fingers_spreading_pinch_and_turning_rotate() {
        // Two fingers 0.2 apart, spreading to 0.4 over 0.5 s while turning 90° CCW.
        let f = |sign: f64| {
            move |t: f64| {
                let u = (t / 0.5).min(1.0);
                let r = 0.1 * (1.0 + u);
                let a = u * std::f64::consts::FRAC_PI_2;
                [0.5 + sign * r * a.cos(), 0.5 - sign * r * a.sin()]
            }
        };
        let (a, b) = (f(1.0), f(-1.0));
        let ev = run(&[(1, 0, 600, &a), (2, 0, 600, &b)], 601);
        let last_pinch =
            ev.iter().rev().find_map(|e| if let GestureEvent::Pinch { scale, .. } = e.1 { Some(scale) } else { None });
        let last_rot = ev.iter().rev().find_map(|e| {
            if let GestureEvent::Rotate { angle_rad, .. } = e.1 {
                Some(angle_rad)
            } else {
                None
            }
        });
        assert!((last_pinch.unwrap() - 2.0).abs() < 1e-9);
        assert!((last_rot.unwrap() - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        assert!(ev.iter().any(|e| e.1 == GestureEvent::MultiEnd));
        assert!(!ev.iter().any(|e| matches!(e.1, GestureEvent::Tap { .. } | GestureEvent::Drag { .. })));
    }

    #[test]
    fn a_third_finger_landing_does_not_make_the_scale_jump() {
        let a = |_: f64| [0.3, 0.5];
        let b = |t: f64| [0.7 + 0.1 * t, 0.5];
        let c = |_: f64| [0.5, 0.1];
        let ev = run(&[(1, 0, 1000, &a), (2, 0, 1000, &b), (3, 500, 1000, &c)], 1001);
        let steps: Vec<f64> = ev
            .iter()
            .filter_map(|e| if let GestureEvent::Pinch { step, .. } = e.1 { Some(step) } else { None })
            .collect();
        assert!(steps.iter().all(|s| (s - 1.0).abs() < 1e-3), "no step is a jump");
    }
}
