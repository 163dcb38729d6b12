//! Interaction: each 1 kHz `InputFrame` → the disturbance field p(x, t) on the fabric (a
//! [`LoadCase`]), its intensity I_int (eq. 6, [`intensity`]) and the view (a
//! [`CameraRig`] moved by pinch, rotate and two-finger pan).
//!
//! One finger on the fabric presses it: its screen position is picked through the frame
//! the visitor saw ([`picker`]); the force is the calibrated tip pressure (or the
//! configured force where the digitizer measures none), spread over the contact's pad on
//! the fabric at the hit's depth, pushing along the sheet normal away from the viewer;
//! a moving finger adds friction along its slip on the sheet. Fingers that ever took part
//! in a multi-finger gesture move the camera and never press. A tilt of the station
//! turns gravity relative to the fabric (IMU mode `gravity`) or turns the view
//! (`parallax`).

pub mod intensity;
pub mod picker;

use std::collections::BTreeSet;

use glam::{DQuat, DVec3};
use selvedge_core::deform::RestSheet;
use selvedge_display::camera_rig::CameraRig;
use selvedge_physics::{LoadCase, PointLoad};
use selvedge_types::camera::Camera;
use selvedge_types::scene::DisplacementField;
use selvedge_types::{Contact, ContactPhase, GestureEvent, InputFrame};

use crate::config::{CameraConfig, ForceConfig, ImuConfig, ImuMode, IntensityConfig};
pub use intensity::{Intensity, IntensityMeter};
pub use picker::{pick, PickFrame, TouchHit};

/// A slip slower than this (m/s on the fabric) is a finger at rest, not a drag.
const MIN_SLIP_M_S: f64 = 1e-3;

/// What interaction needs to know of the artwork and the installation.
#[derive(Debug, Clone)]
pub struct InteractionParams {
    /// Touch → force.
    pub force: ForceConfig,
    /// Gestures → view.
    pub camera: CameraConfig,
    /// Tilt → gravity or view.
    pub imu: ImuConfig,
    /// Eq. 6.
    pub intensity: IntensityConfig,
    /// Gravity in the world at rest (the scene's prestress), m/s².
    pub gravity_world: [f64; 3],
    /// The fabric's areal density, kg/m² (a gravity change's body force).
    pub areal_density: f64,
    /// The frame size, for picking before the first frame.
    pub render_size: u32,
}

/// A touch as the summary reports it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TouchRecord {
    /// Contact id.
    pub id: u32,
    /// Where it landed, screen units (0..1, y down).
    pub screen: [f64; 2],
    /// The material point it landed on (`None`: off the fabric, or a camera gesture).
    pub hit_material_m: Option<[f64; 2]>,
    /// When it landed, seconds (tick time).
    pub start_s: f64,
}

/// One tick's result.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct InteractionOutput {
    /// Everything pushing on the fabric now.
    pub load: LoadCase,
    /// I_int and its rate.
    pub intensity: Intensity,
    /// Whether the view moved this tick.
    pub camera_moved: bool,
}

#[derive(Debug, Clone, Copy, Default)]
struct Pan {
    start: [f64; 2],
    last: [f64; 2],
    active: bool,
}

/// The interaction stage (see the module docs).
#[derive(Debug, Clone)]
pub struct Interaction {
    p: InteractionParams,
    rest: RestSheet,
    meter: IntensityMeter,
    rig: CameraRig,
    yaw: f64,
    pitch: f64,
    parallax: [f64; 2],
    pinch_applied: f64,
    pan: Option<Pan>,
    multi: BTreeSet<u32>,
    attitude0: Option<DQuat>,
    touches: Vec<TouchRecord>,
    open: BTreeSet<u32>,
}

impl Interaction {
    /// Interaction on `rest` (the artwork's sheet), starting at `camera` orbiting `centre`.
    pub fn new(p: InteractionParams, rest: RestSheet, camera: Camera, centre: glam::Vec3) -> Self {
        let s = rest.sheet();
        let meter = IntensityMeter::new(&p.intensity, p.areal_density, s.width_m * s.height_m);
        Interaction {
            p,
            rest,
            meter,
            rig: CameraRig::about(camera, centre),
            yaw: 0.0,
            pitch: 0.0,
            parallax: [0.0; 2],
            pinch_applied: 1.0,
            pan: None,
            multi: BTreeSet::new(),
            attitude0: None,
            touches: Vec::new(),
            open: BTreeSet::new(),
        }
    }

    /// The view now.
    pub fn rig(&self) -> &CameraRig {
        &self.rig
    }

    /// The sheet at rest.
    pub fn rest(&self) -> &RestSheet {
        &self.rest
    }

    /// Every touch so far, in landing order.
    pub fn touches(&self) -> &[TouchRecord] {
        &self.touches
    }

    /// One tick: `frame` from perception, `seen` the last frame shown (its camera and
    /// depth; `None` before the first) and `shown` the deformation it showed.
    pub fn step(
        &mut self,
        frame: &InputFrame,
        seen: Option<&PickFrame>,
        shown: &DisplacementField,
    ) -> InteractionOutput {
        let down: Vec<&Contact> = frame
            .contacts
            .iter()
            .filter(|c| c.phase != ContactPhase::Up && c.position.iter().all(|v| v.is_finite()))
            .collect();
        if down.len() >= 2 {
            self.multi.extend(down.iter().map(|c| c.id));
        }
        let fallback;
        let seen = match seen {
            Some(s) => s,
            None => {
                let size = self.p.render_size;
                fallback = PickFrame { camera: self.rig.camera(size, size), depth: Vec::new() };
                &fallback
            }
        };
        // The shown deformation is only needed to pick, i.e. when a finger is down.
        let map = if frame.contacts.iter().any(|c| c.phase != ContactPhase::Up) {
            self.rest.deform(shown, "the shown deformation").ok()
        } else {
            None
        };
        let mut load = LoadCase::default();
        for c in &frame.contacts {
            let landed = c.phase == ContactPhase::Down && self.open.insert(c.id);
            if c.phase == ContactPhase::Up {
                self.open.remove(&c.id);
                continue;
            }
            let hit = match &map {
                Some(m) if !self.multi.contains(&c.id) => pick(seen, m, c.position),
                _ => None,
            };
            if landed {
                self.touches.push(TouchRecord {
                    id: c.id,
                    screen: c.position,
                    hit_material_m: hit.map(|h| h.material),
                    start_s: frame.time.as_secs_f64(),
                });
            }
            if let Some(h) = hit {
                load.points.push(self.contact_load(c, &h, &seen.camera));
            }
        }
        self.multi.retain(|id| self.open.contains(id) || down.iter().any(|c| c.id == *id));
        let mut camera_moved = self.camera_gestures(frame, &down);
        camera_moved |= self.tilt(frame, &mut load);
        let intensity = self.meter.read(&load, 1e-3);
        InteractionOutput { load, intensity, camera_moved }
    }

    /// The load of one finger on the fabric at `hit`.
    fn contact_load(&self, c: &Contact, hit: &TouchHit, camera: &Camera) -> PointLoad {
        let f = &self.p.force;
        let force = match c.pressure {
            Some(p) if p.is_finite() => (p.clamp(0.0, 1.0)) * f.newtons_per_pressure,
            _ => f.default_force_n,
        };
        let s = self.rest.sheet();
        let (s_axis, t_axis, n) =
            (DVec3::from_array(s.s_axis), DVec3::from_array(s.t_axis), DVec3::from_array(s.normal()));
        let dir = DVec3::from_array(hit.dir);
        let metres_per_px = picker::pixel_footprint(camera, hit.distance_m, dir, n);
        let radius = match c.size {
            Some([w, h]) if w.is_finite() && h.is_finite() => {
                let (w_m, h_m) = (
                    w.abs() * f64::from(camera.width) * metres_per_px,
                    h.abs() * f64::from(camera.height) * metres_per_px,
                );
                (0.5 * (w_m * h_m).sqrt()).max(f.min_contact_radius_m)
            }
            _ => f.min_contact_radius_m,
        };
        // Away from the viewer along the normal.
        let f_n = if dir.dot(n) >= 0.0 { force } else { -force };
        let (right, down) = picker::screen_axes(camera);
        let v = c.velocity;
        let slip = if v.iter().all(|x| x.is_finite()) {
            (right * v[0] * f64::from(camera.width) + down * v[1] * f64::from(camera.height)) * metres_per_px
        } else {
            DVec3::ZERO
        };
        let (v_s, v_t) = (slip.dot(s_axis), slip.dot(t_axis));
        let speed = (v_s * v_s + v_t * v_t).sqrt();
        let (f_s, f_t) = if speed > MIN_SLIP_M_S {
            (f.friction * force * v_s / speed, f.friction * force * v_t / speed)
        } else {
            (0.0, 0.0)
        };
        PointLoad { at: hit.material, force: [f_s, f_t, f_n], radius }
    }

    /// Pinch zooms, rotate and two-finger pan orbit (within the configured limits).
    fn camera_gestures(&mut self, frame: &InputFrame, down: &[&Contact]) -> bool {
        let mut moved = false;
        for g in &frame.gestures {
            match g {
                GestureEvent::Pinch { scale, .. } if scale.is_finite() && *scale > 0.0 => {
                    let factor = scale / self.pinch_applied;
                    self.rig.pinch(factor as f32);
                    self.pinch_applied = *scale;
                    moved |= factor != 1.0;
                }
                GestureEvent::Rotate { step_rad, .. } if step_rad.is_finite() => {
                    moved |= self.orbit(*step_rad, 0.0);
                }
                GestureEvent::MultiEnd => self.pinch_applied = 1.0,
                _ => {}
            }
        }
        if down.len() >= 2 {
            let n = down.len() as f64;
            let centre = [
                down.iter().map(|c| c.position[0]).sum::<f64>() / n,
                down.iter().map(|c| c.position[1]).sum::<f64>() / n,
            ];
            let pan = self.pan.get_or_insert(Pan { start: centre, last: centre, active: false });
            let (dx, dy) = (centre[0] - pan.last[0], centre[1] - pan.last[1]);
            pan.last = centre;
            if !pan.active && (centre[0] - pan.start[0]).hypot(centre[1] - pan.start[1]) > self.p.camera.pan_slop {
                pan.active = true;
            }
            if pan.active {
                let k = self.p.camera.pan_deg_per_screen.to_radians();
                moved |= self.orbit(-dx * k, dy * k);
            }
        } else {
            self.pan = None;
            self.pinch_applied = 1.0;
        }
        moved
    }

    /// Orbits by (yaw, pitch) radians, clamped to the configured limits; whether it moved.
    fn orbit(&mut self, yaw: f64, pitch: f64) -> bool {
        let (ymax, pmax) = (self.p.camera.max_yaw_deg.to_radians(), self.p.camera.max_pitch_deg.to_radians());
        let ny = (self.yaw + yaw).clamp(-ymax, ymax);
        let np = (self.pitch + pitch).clamp(-pmax, pmax);
        let (dy, dp) = (ny - self.yaw, np - self.pitch);
        (self.yaw, self.pitch) = (ny, np);
        if dy != 0.0 || dp != 0.0 {
            self.rig.orbit(dy as f32, dp as f32);
            true
        } else {
            false
        }
    }

    /// The station's tilt since the first attitude: gravity turns on the fabric, or the
    /// view turns (parallax). Whether the view moved.
    fn tilt(&mut self, frame: &InputFrame, load: &mut LoadCase) -> bool {
        let Some(att) = frame.attitude else { return false };
        let [w, x, y, z] = att.quaternion;
        let q = DQuat::from_xyzw(x, y, z, w);
        if !q.is_finite() || q.length_squared() < 0.5 {
            return false;
        }
        let q = q.normalize();
        let q0 = *self.attitude0.get_or_insert(q);
        let rel = q0.inverse() * q;
        match self.p.imu.mode {
            ImuMode::Off => false,
            ImuMode::Gravity => {
                let g = DVec3::from_array(self.p.gravity_world);
                let dg = rel.inverse() * g - g;
                let s = self.rest.sheet();
                let axes = [s.s_axis, s.t_axis, s.normal()].map(DVec3::from_array);
                load.gravity_change = axes.map(|a| dg.dot(a));
                false
            }
            ImuMode::Parallax => {
                let v = rel.to_scaled_axis() * self.p.imu.parallax_gain;
                let want = [v.y, v.x];
                let (dy, dp) = (want[0] - self.parallax[0], want[1] - self.parallax[1]);
                self.parallax = want;
                self.orbit(dy, dp)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;
    use selvedge_types::Timestamp;

    fn interaction() -> Interaction {
        let rest = picker::tests::rest();
        let p = InteractionParams {
            force: ForceConfig::default(),
            camera: CameraConfig::default(),
            imu: ImuConfig::default(),
            intensity: IntensityConfig::default(),
            gravity_world: [0.0, -9.81, 0.0],
            areal_density: 0.1,
            render_size: 64,
        };
        let cam = Camera::look_at(Vec3::new(0.0, 0.0, 2.5), Vec3::ZERO, Vec3::Y, 0.8, 64, 64);
        Interaction::new(p, rest, cam, Vec3::ZERO)
    }

    fn contact(id: u32, phase: ContactPhase, at: [f64; 2], velocity: [f64; 2]) -> Contact {
        Contact {
            id,
            device_id: 0,
            phase,
            position: at,
            raw_position: at,
            velocity,
            pressure: Some(0.5),
            size: Some([0.01, 0.01]),
            age_s: 0.0,
        }
    }

    fn frame(tick: u64, contacts: Vec<Contact>, gestures: Vec<GestureEvent>) -> InputFrame {
        InputFrame { tick, time: Timestamp(tick * 1_000_000), contacts, gestures, ..Default::default() }
    }

    #[test]
    fn a_finger_presses_away_from_the_viewer_and_a_drag_adds_friction_along_its_slip() {
        let mut it = interaction();
        let zero = DisplacementField::zeros(3, 3, 1.0, 1.4).unwrap_or_else(|e| panic!("{e}"));
        let out = it.step(&frame(0, vec![contact(1, ContactPhase::Down, [0.5, 0.5], [0.0; 2])], vec![]), None, &zero);
        assert_eq!(out.load.points.len(), 1);
        let p = out.load.points[0];
        assert!((p.at[0] - 0.5).abs() < 1e-3 && (p.at[1] - 0.7).abs() < 1e-3, "{:?}", p.at);
        // 50 % pressure × 2 N, along −n (the camera looks down −z at a sheet facing +z).
        assert!((p.force[2] + 1.0).abs() < 1e-12 && p.force[0] == 0.0 && p.force[1] == 0.0, "{:?}", p.force);
        assert!(p.radius >= ForceConfig::default().min_contact_radius_m);
        assert!(out.intensity.value > 0.5, "{:?}", out.intensity);
        // Moving right on the screen: friction 0.3 × 1 N along +s.
        let out = it.step(&frame(1, vec![contact(1, ContactPhase::Move, [0.5, 0.5], [0.5, 0.0])], vec![]), None, &zero);
        let f = out.load.points[0].force;
        assert!((f[0] - 0.3).abs() < 1e-9 && f[1].abs() < 1e-9, "{f:?}");
        // NaN positions and velocities are ignored, never a load.
        let out = it.step(
            &frame(2, vec![contact(1, ContactPhase::Move, [f64::NAN, 0.5], [f64::NAN, 0.0])], vec![]),
            None,
            &zero,
        );
        assert!(out.load.points.iter().all(|p| p.force.iter().all(|v| v.is_finite())));
        assert_eq!(it.touches().len(), 1);
    }

    #[test]
    fn two_fingers_move_the_camera_and_press_nothing() {
        let mut it = interaction();
        let zero = DisplacementField::zeros(3, 3, 1.0, 1.4).unwrap_or_else(|e| panic!("{e}"));
        let two = |k: u64, r: f64| {
            vec![
                contact(1, if k == 0 { ContactPhase::Down } else { ContactPhase::Move }, [0.5 - r, 0.5], [0.0; 2]),
                contact(2, if k == 0 { ContactPhase::Down } else { ContactPhase::Move }, [0.5 + r, 0.5], [0.0; 2]),
            ]
        };
        let out = it.step(&frame(0, two(0, 0.1), vec![]), None, &zero);
        assert!(out.load.points.is_empty());
        let pinch = GestureEvent::Pinch { centre: [0.5, 0.5], scale: 1.5, step: 1.5 };
        let out = it.step(&frame(1, two(1, 0.15), vec![pinch]), None, &zero);
        assert!(out.load.points.is_empty() && out.camera_moved);
        assert!((it.rig().zoom() - 1.5).abs() < 1e-6);
        // The scale is cumulative within a gesture: 2.0 after 1.5 zooms by 2.0 in all.
        let pinch = GestureEvent::Pinch { centre: [0.5, 0.5], scale: 2.0, step: 2.0 / 1.5 };
        it.step(&frame(2, two(2, 0.2), vec![pinch]), None, &zero);
        assert!((it.rig().zoom() - 2.0).abs() < 1e-6);
        // One of them lifts: the other still never presses.
        let rest = vec![
            contact(1, ContactPhase::Up, [0.3, 0.5], [0.0; 2]),
            contact(2, ContactPhase::Move, [0.7, 0.5], [0.0; 2]),
        ];
        let out = it.step(&frame(3, rest, vec![GestureEvent::MultiEnd]), None, &zero);
        assert!(out.load.points.is_empty());
        assert!(it.touches().iter().all(|t| t.hit_material_m.is_none()));
    }
}
