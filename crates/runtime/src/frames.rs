//! The frame stage: the render side of the loop. Per frame it takes the motion stage's
//! snapshot, lets the adaptive update choose what to show, renders it (at the
//! interactive size while the camera moves, refined to the full size once it is still),
//! hands the depth back for picking, and keeps the run's record: the hash of every
//! frame's bytes, the deepest displacement and where, the latency histograms.

use selvedge_core::rgba::RgbaImage;
use selvedge_types::scene::DisplacementField;
use selvedge_types::{Clock, MonotonicClock, Timestamp};
use sha2::{Digest, Sha256};

use crate::adaptive::{AdaptiveUpdate, ModeCounts, UpdateMode};
use crate::interaction::PickFrame;
use crate::latency::{LatencyBook, Stage};
use crate::motion::{seconds, MotionSnapshot};
use crate::render_stage::{RenderError, RenderStage};

/// The deepest normal displacement of the run.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct PeakDisplacement {
    /// Where, material coordinates (sub-node: a parabola through the deepest node and its
    /// neighbours, per axis).
    pub at_material_m: [f64; 2],
    /// u_n there, metres (signed).
    pub u_n_m: f64,
    /// When, seconds of simulated time.
    pub time_s: f64,
}

/// One frame out.
#[derive(Debug, Clone)]
pub struct StationFrame {
    /// Frame number from 0.
    pub index: u64,
    /// Clock time the frame is due.
    pub time: Timestamp,
    /// The newest input tick the frame shows (its aligned device time, same clock).
    pub input_time: Timestamp,
    /// The picture.
    pub image: RgbaImage,
    /// The update mode.
    pub mode: UpdateMode,
    /// Pixels the ray cache reused, repaired and re-marched.
    pub pixels: [usize; 3],
}

/// The render side (see the module docs).
#[derive(Debug)]
pub struct FrameStage {
    render: RenderStage,
    adaptive: AdaptiveUpdate,
    size: u32,
    interactive_size: u32,
    shown: Option<DisplacementField>,
    seen: Option<PickFrame>,
    hasher: Sha256,
    frames: u64,
    peak: Option<PeakDisplacement>,
    pixels: PixelTotals,
    stopwatch: MonotonicClock,
}

/// What the ray cache did over the run, in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct PixelTotals {
    /// Copied from the cache.
    pub reused: u64,
    /// Marched inside a predicted interval only.
    pub repaired: u64,
    /// Marched in full (failed repairs included).
    pub remarched: u64,
}

impl FrameStage {
    /// Frames of `size`² (`interactive_size`² while the view moves).
    pub fn new(render: RenderStage, adaptive: AdaptiveUpdate, size: u32, interactive_size: u32) -> Self {
        FrameStage {
            render,
            adaptive,
            size,
            interactive_size,
            shown: None,
            seen: None,
            hasher: Sha256::new(),
            frames: 0,
            peak: None,
            pixels: PixelTotals::default(),
            stopwatch: MonotonicClock::new(),
        }
    }

    /// The last frame's camera and depth (picking).
    pub fn seen(&self) -> Option<&PickFrame> {
        self.seen.as_ref()
    }

    /// The displacement the last frame showed (`None` before the first).
    pub fn shown(&self) -> Option<&DisplacementField> {
        self.shown.as_ref()
    }

    /// One frame due at `now` from `snap`. `upstream_s` is the wall time the input of this
    /// frame spent in perception and motion before it (lock-step runs them in turn; a live
    /// station's clock already includes it: 0).
    pub fn frame(
        &mut self,
        snap: &MotionSnapshot,
        now: Timestamp,
        upstream_s: f64,
        latency: &mut LatencyBook,
    ) -> Result<StationFrame, RenderError> {
        let t0 = self.stopwatch.now();
        self.track_peak(snap);
        self.adaptive.observe(snap.intensity, snap.tick_time.as_secs_f64());
        let mode = self.adaptive.mode(snap.tick_time.as_secs_f64());
        let state = self.adaptive.wants_state(mode).then(|| snap.state.displacement.clone());
        let size = if snap.camera_moving { self.interactive_size } else { self.size };
        let camera = snap.rig.camera(size, size);
        let footprint = footprint_m(&camera, self.render.model().aabb.center().as_dvec3());
        let choice = self.adaptive.choose(mode, state, footprint);
        let field = match (&choice, &self.shown) {
            (Some(c), _) => c.field.clone(),
            (None, Some(s)) => s.clone(),
            (None, None) => snap.state.displacement.clone(),
        };
        let epsilon = choice.as_ref().map_or(selvedge_physics::simulate::DIRTY_EPSILON_M, |c| c.epsilon_m);
        let out = tracing::info_span!("render", frame = self.frames, ?mode, size)
            .in_scope(|| self.render.render(&camera, &field, epsilon))?;
        self.hasher.update(&out.image.data);
        self.shown = Some(field);
        self.seen = Some(out.pick);
        let render_s = seconds(t0, self.stopwatch.now());
        latency.record(Stage::Render, render_s);
        latency.record_frame(render_s + upstream_s);
        let waited = now.0.saturating_sub(snap.tick_time.0) as f64 * 1e-9;
        latency.record(Stage::EndToEnd, waited + upstream_s + render_s);
        let index = self.frames;
        self.frames += 1;
        let c = out.counts;
        let pixels = [c.reused, c.repaired, c.remarched + c.repair_fallbacks];
        self.pixels.reused += pixels[0] as u64;
        self.pixels.repaired += pixels[1] as u64;
        self.pixels.remarched += pixels[2] as u64;
        Ok(StationFrame { index, time: now, input_time: snap.tick_time, image: out.image, mode, pixels })
    }

    /// What renders: `cpu` or the GPU adapter's name.
    pub fn device(&self) -> String {
        self.render.device()
    }

    /// Frames so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Pixels per ray-cache decision so far.
    pub fn pixels(&self) -> PixelTotals {
        self.pixels
    }

    /// Frames per mode.
    pub fn modes(&self) -> ModeCounts {
        self.adaptive.counts()
    }

    /// The deepest displacement so far.
    pub fn peak(&self) -> Option<PeakDisplacement> {
        self.peak
    }

    /// Hex SHA-256 of every frame's RGBA bytes in order.
    pub fn frames_sha256(&self) -> String {
        self.hasher.clone().finalize().iter().map(|b| format!("{b:02x}")).collect()
    }

    fn track_peak(&mut self, snap: &MotionSnapshot) {
        let f = &snap.state.displacement;
        let Some((i, j, v)) = deepest_node(f) else { return };
        if self.peak.is_some_and(|p| p.u_n_m.abs() >= v.abs()) {
            return;
        }
        self.peak = Some(PeakDisplacement {
            at_material_m: refine_peak(f, i, j),
            u_n_m: v,
            time_s: snap.state.time.as_secs_f64(),
        });
    }
}

/// A pixel's footprint (metres) at `centre` seen by `camera`.
fn footprint_m(camera: &selvedge_types::camera::Camera, centre: glam::DVec3) -> f64 {
    let d = (centre - camera.position().as_dvec3()).length();
    d / f64::from(camera.fx.max(1e-6))
}

/// The node of largest finite |u_n|.
fn deepest_node(f: &DisplacementField) -> Option<(usize, usize, f64)> {
    let mut best: Option<(usize, usize, f64)> = None;
    for j in 0..f.ny() {
        for i in 0..f.nx() {
            let v = f.u_n()[i + j * f.nx()];
            if v.is_finite() && v != 0.0 && best.is_none_or(|b| v.abs() > b.2.abs()) {
                best = Some((i, j, v));
            }
        }
    }
    best
}

/// The extremum of the parabola through node (i, j) and its neighbours along each axis
/// (the node itself at an edge), in material coordinates.
fn refine_peak(f: &DisplacementField, i: usize, j: usize) -> [f64; 2] {
    let at = |i: usize, j: usize| f.u_n()[i + j * f.nx()].abs();
    let offset = |a: f64, b: f64, c: f64| {
        let den = a - 2.0 * b + c;
        if den < 0.0 {
            (0.5 * (a - c) / den).clamp(-0.5, 0.5)
        } else {
            0.0
        }
    };
    let hs = if f.nx() > 1 { f.node_s(1) - f.node_s(0) } else { 0.0 };
    let ht = if f.ny() > 1 { f.node_t(1) - f.node_t(0) } else { 0.0 };
    let ds = if i > 0 && i + 1 < f.nx() { offset(at(i - 1, j), at(i, j), at(i + 1, j)) } else { 0.0 };
    let dt = if j > 0 && j + 1 < f.ny() { offset(at(i, j - 1), at(i, j), at(i, j + 1)) } else { 0.0 };
    [f.node_s(i) + ds * hs, f.node_t(j) + dt * ht]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_peak_is_found_between_nodes() {
        // A dent centred at (0.37, 0.52) on a 5 cm grid.
        let f = DisplacementField::from_fn(21, 29, 1.0, 1.4, |s, t| {
            [0.0, 0.0, -0.05 * (-((s - 0.37).powi(2) + (t - 0.52).powi(2)) / 0.02).exp()]
        })
        .unwrap_or_else(|e| panic!("{e}"));
        let (i, j, v) = deepest_node(&f).unwrap_or_else(|| panic!("no peak"));
        assert!(v < 0.0);
        let p = refine_peak(&f, i, j);
        assert!((p[0] - 0.37).abs() < 0.005 && (p[1] - 0.52).abs() < 0.005, "{p:?}");
        let zero = DisplacementField::zeros(3, 3, 1.0, 1.0).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(deepest_node(&zero), None);
    }
}
