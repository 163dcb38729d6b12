//! The motion stage: interaction and physics at 1 kHz, one `InputFrame` at a time, and
//! what it hands the render stage ([`MotionSnapshot`]): the sheet's state, the view, and
//! the intensity peaks since the last snapshot for the adaptive update. In a live station
//! it is the 1 kHz thread; in a replay the lock-step loop calls it in turn.

use selvedge_physics::PhysicsError;
use selvedge_types::scene::DisplacementField;
use selvedge_types::{Clock, DeformationState, InputFrame, MonotonicClock, Timestamp};

use crate::interaction::{Intensity, Interaction, PickFrame, TouchRecord};
use crate::latency::{LatencyBook, Stage};
use crate::network_deformer::NetworkCounts;
use crate::physics_stage::{PhysicsCounts, PhysicsStage};
use selvedge_display::camera_rig::CameraRig;

/// How long after the view last moved the camera counts as moving (interactive size).
pub const CAMERA_SETTLE_S: f64 = 0.15;

/// What the render stage takes from the motion stage.
#[derive(Debug, Clone)]
pub struct MotionSnapshot {
    /// The newest tick consumed (its aligned device time).
    pub tick_time: Timestamp,
    /// The sheet now.
    pub state: DeformationState,
    /// The view now.
    pub rig: CameraRig,
    /// Whether the view moved within [`CAMERA_SETTLE_S`].
    pub camera_moving: bool,
    /// Peak I_int and |dI/dt| over the ticks since the last snapshot.
    pub intensity: Intensity,
}

/// Interaction then physics, per tick (see the module docs).
#[derive(Debug)]
pub struct MotionStage {
    interaction: Interaction,
    physics: PhysicsStage,
    tick_time: Timestamp,
    camera_moved_s: f64,
    peak: Intensity,
    ticks: u64,
    /// Times the stages (wall time, whatever clock the ticks run on).
    stopwatch: MonotonicClock,
}

impl MotionStage {
    /// The two stages joined.
    pub fn new(interaction: Interaction, physics: PhysicsStage) -> Self {
        MotionStage {
            interaction,
            physics,
            tick_time: Timestamp(0),
            camera_moved_s: f64::NEG_INFINITY,
            peak: Intensity::default(),
            ticks: 0,
            stopwatch: MonotonicClock::new(),
        }
    }

    /// One tick: `seen` is the last frame shown and `shown` its displacement (picking).
    /// Times both stages into `latency`.
    pub fn step(
        &mut self,
        frame: &InputFrame,
        seen: Option<&PickFrame>,
        shown: &DisplacementField,
        latency: &mut LatencyBook,
    ) {
        let t0 = self.stopwatch.now();
        let out = tracing::trace_span!("interaction", tick = frame.tick)
            .in_scope(|| self.interaction.step(frame, seen, shown));
        let t1 = self.stopwatch.now();
        tracing::trace_span!("physics", tick = frame.tick).in_scope(|| self.physics.step(&out.load));
        let t2 = self.stopwatch.now();
        latency.record(Stage::Interaction, seconds(t0, t1));
        latency.record(Stage::Physics, seconds(t1, t2));
        self.tick_time = frame.time;
        self.ticks += 1;
        if out.camera_moved {
            self.camera_moved_s = frame.time.as_secs_f64();
        }
        let v = if out.intensity.value.is_finite() { out.intensity.value } else { f64::INFINITY };
        let r = if out.intensity.rate_per_s.is_finite() { out.intensity.rate_per_s.abs() } else { f64::INFINITY };
        self.peak.value = self.peak.value.max(v);
        self.peak.rate_per_s = self.peak.rate_per_s.max(r);
    }

    /// The state now, the view, and the peaks since the last snapshot (reset).
    pub fn snapshot(&mut self) -> Result<MotionSnapshot, PhysicsError> {
        let state = self.physics.state()?;
        let intensity = std::mem::take(&mut self.peak);
        Ok(MotionSnapshot {
            tick_time: self.tick_time,
            state,
            rig: self.interaction.rig().clone(),
            camera_moving: self.tick_time.as_secs_f64() - self.camera_moved_s <= CAMERA_SETTLE_S,
            intensity,
        })
    }

    /// The view's zoom relative to the start.
    pub fn zoom(&self) -> f32 {
        self.interaction.rig().zoom()
    }

    /// Ticks consumed.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// Every touch so far.
    pub fn touches(&self) -> &[TouchRecord] {
        self.interaction.touches()
    }

    /// What physics did.
    pub fn physics_counts(&self) -> PhysicsCounts {
        self.physics.counts()
    }

    /// What the deformation network did (`None`: the solver path).
    pub fn network_counts(&self) -> Option<NetworkCounts> {
        self.physics.network_counts()
    }
}

/// Seconds from `a` to `b` on one clock.
pub fn seconds(a: Timestamp, b: Timestamp) -> f64 {
    b.0.saturating_sub(a.0) as f64 * 1e-9
}
