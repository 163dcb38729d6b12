//! The adaptive update (the paper's temporal strategy, docs/station.md): per frame, from
//! the interaction intensity of the ticks since the last frame,
//! - **burst** — I_int above the burst threshold, or |dI_int/dt| above the burst rate (a
//!   touch landing, lifting or jumping), held for `burst_hold_s`: the physics state is
//!   published every frame and every node that moved by more than `burst_epsilon_px`
//!   pixel footprints (at least 10 µm) since its pixels were marched is re-marched;
//! - **steady** — I_int below the steady threshold and no burst held (nobody touching,
//!   the sheet ringing down): the deformation is read every `steady_every`-th frame and
//!   the frames between show it interpolated from the previous reading, and the ray cache
//!   re-marches only nodes that moved by more than `steady_epsilon_px` pixel footprints
//!   since the pixels showing them were marched;
//! - **normal** — in between: published every frame, the burst threshold.
//!
//! Every decision is a tracing event and counted.

use selvedge_physics::simulate::DIRTY_EPSILON_M;
use selvedge_types::scene::DisplacementField;

use crate::config::IntensityConfig;
use crate::interaction::Intensity;

/// The update mode of one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum UpdateMode {
    /// Something is happening: every frame, fine threshold.
    Burst,
    /// A moderate, sustained interaction: every frame, fine threshold.
    Normal,
    /// Nearly still: every few frames, interpolated, sub-pixel threshold.
    Steady,
}

/// Frames per mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct ModeCounts {
    /// Burst frames.
    pub burst: u64,
    /// Normal frames.
    pub normal: u64,
    /// Steady frames.
    pub steady: u64,
    /// Frames whose deformation was read from the physics (the others interpolated).
    pub published: u64,
}

/// What one frame shows.
#[derive(Debug, Clone, PartialEq)]
pub struct FramePlanChoice {
    /// The mode.
    pub mode: UpdateMode,
    /// The displacement to render.
    pub field: DisplacementField,
    /// Nodes that moved less than this (metres) since last marched are not re-marched.
    pub epsilon_m: f64,
    /// Whether `field` is a fresh physics state (else an interpolation).
    pub published: bool,
}

/// The per-frame decision (see the module docs).
#[derive(Debug, Clone)]
pub struct AdaptiveUpdate {
    c: IntensityConfig,
    burst_until_s: f64,
    mode: Option<UpdateMode>,
    /// Frames since the last steady reading.
    phase: u32,
    /// The two last steady readings (older, newer).
    keys: Option<(DisplacementField, DisplacementField)>,
    counts: ModeCounts,
    peak: f64,
    peak_rate: f64,
}

impl AdaptiveUpdate {
    /// The policy with `c`'s thresholds.
    pub fn new(c: IntensityConfig) -> Self {
        AdaptiveUpdate {
            c,
            burst_until_s: f64::NEG_INFINITY,
            mode: None,
            phase: 0,
            keys: None,
            counts: ModeCounts::default(),
            peak: 0.0,
            peak_rate: 0.0,
        }
    }

    /// Frames per mode so far.
    pub fn counts(&self) -> ModeCounts {
        self.counts
    }

    /// Takes one tick's intensity (the frame's mode looks at all ticks since the last).
    pub fn observe(&mut self, i: Intensity, time_s: f64) {
        let (v, r) = (if i.value.is_finite() { i.value } else { f64::INFINITY }, i.rate_per_s.abs());
        self.peak = self.peak.max(v);
        self.peak_rate = self.peak_rate.max(if r.is_finite() { r } else { f64::INFINITY });
        if v > self.c.burst_threshold || self.peak_rate > self.c.burst_rate_per_s {
            self.burst_until_s = time_s + self.c.burst_hold_s;
        }
    }

    /// The mode of the frame at `time_s` from the ticks observed since the last frame.
    pub fn mode(&mut self, time_s: f64) -> UpdateMode {
        let mode = if time_s <= self.burst_until_s {
            UpdateMode::Burst
        } else if self.peak < self.c.steady_threshold {
            UpdateMode::Steady
        } else {
            UpdateMode::Normal
        };
        (self.peak, self.peak_rate) = (0.0, 0.0);
        mode
    }

    /// Whether the frame in `mode` reads a fresh physics state (every frame unless
    /// steady, then every `steady_every`-th).
    pub fn wants_state(&self, mode: UpdateMode) -> bool {
        mode != UpdateMode::Steady || self.mode != Some(UpdateMode::Steady) || self.phase + 1 >= self.c.steady_every
    }

    /// Decides the frame: `state` is the physics state when [`Self::wants_state`] said so
    /// (else `None`), `footprint_m` a pixel's footprint on the fabric.
    pub fn choose(
        &mut self,
        mode: UpdateMode,
        state: Option<DisplacementField>,
        footprint_m: f64,
    ) -> Option<FramePlanChoice> {
        if self.mode != Some(mode) {
            tracing::debug!(from = ?self.mode, to = ?mode, "adaptive update: mode change");
        }
        match mode {
            UpdateMode::Burst => self.counts.burst += 1,
            UpdateMode::Normal => self.counts.normal += 1,
            UpdateMode::Steady => self.counts.steady += 1,
        }
        let entering = self.mode != Some(mode);
        self.mode = Some(mode);
        let published = state.is_some();
        if published {
            self.counts.published += 1;
        }
        if mode != UpdateMode::Steady {
            self.keys = state.clone().map(|s| (s.clone(), s));
            self.phase = 0;
            let epsilon_m = (self.c.burst_epsilon_px * footprint_m).max(DIRTY_EPSILON_M);
            return state.map(|field| FramePlanChoice { mode, field, epsilon_m, published });
        }
        let epsilon_m = (self.c.steady_epsilon_px * footprint_m).max(DIRTY_EPSILON_M);
        if let Some(s) = state {
            self.keys = Some(match self.keys.take() {
                Some((_, newer)) if !entering => (newer, s),
                _ => (s.clone(), s),
            });
            self.phase = 0;
        } else {
            self.phase += 1;
        }
        let (a, b) = self.keys.as_ref()?;
        let w = (f64::from(self.phase + 1) / f64::from(self.c.steady_every)).min(1.0);
        Some(FramePlanChoice { mode, field: lerp(a, b, w), epsilon_m, published })
    }
}

/// (1 − w) a + w b, node by node (same grid; `b` when the grids differ).
pub fn lerp(a: &DisplacementField, b: &DisplacementField, w: f64) -> DisplacementField {
    if a.nx() != b.nx() || a.ny() != b.ny() || w >= 1.0 {
        return b.clone();
    }
    let mut out = b.clone();
    for j in 0..b.ny() {
        for i in 0..b.nx() {
            let (x, y) = (a.node(i, j), b.node(i, j));
            out.set_node(i, j, std::array::from_fn(|k| x[k] + w * (y[k] - x[k])));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field(v: f64) -> DisplacementField {
        DisplacementField::from_fn(3, 3, 1.0, 1.0, |_, _| [0.0, 0.0, v]).unwrap_or_else(|e| panic!("{e}"))
    }

    fn quiet() -> Intensity {
        Intensity { value: 0.0, rate_per_s: 0.0 }
    }

    #[test]
    fn a_landing_touch_bursts_and_the_quiet_sheet_goes_steady_with_interpolation() {
        let c = IntensityConfig::default();
        let mut a = AdaptiveUpdate::new(c);
        let dt = 1.0 / 30.0;
        // A touch lands: the rate spikes.
        a.observe(Intensity { value: 1.0, rate_per_s: 100.0 }, 0.0);
        let m = a.mode(0.0);
        assert_eq!(m, UpdateMode::Burst);
        assert!(a.wants_state(m));
        let f = a.choose(m, Some(field(-0.01)), 0.002).unwrap_or_else(|| panic!("no frame"));
        assert!((f.epsilon_m - 0.05 * 0.002).abs() < 1e-15);
        // Never below 10 µm, however fine the pixels.
        assert_eq!(a.choose(m, Some(field(-0.01)), 1e-6).map(|f| f.epsilon_m), Some(DIRTY_EPSILON_M));
        // Held gently: normal after the burst hold.
        a.observe(Intensity { value: 0.2, rate_per_s: 0.0 }, 0.3);
        assert_eq!(a.mode(0.3), UpdateMode::Normal);
        // Released and quiet: steady; readings every 3rd frame, interpolated between.
        let mut shown = Vec::new();
        for k in 0..7 {
            let t = 0.5 + k as f64 * dt;
            a.observe(quiet(), t);
            let m = a.mode(t);
            assert_eq!(m, UpdateMode::Steady);
            let state = a.wants_state(m).then(|| field(-0.03 * k as f64));
            let published = state.is_some();
            let f = a.choose(m, state, 0.002).unwrap_or_else(|| panic!("no frame"));
            assert_eq!(f.published, published);
            assert!((f.epsilon_m - 0.25 * 0.002).abs() < 1e-15);
            shown.push((published, f.field.u_n()[0]));
        }
        let published: Vec<bool> = shown.iter().map(|s| s.0).collect();
        assert_eq!(published, [true, false, false, true, false, false, true]);
        // Frames 3, 4, 5 go from the reading of frame 0 (0) to that of frame 3 (−0.09).
        for (k, want) in [(3, -0.03), (4, -0.06), (5, -0.09)] {
            assert!((shown[k].1 - want).abs() < 1e-12, "frame {k}: {} vs {want}", shown[k].1);
        }
        let n = a.counts();
        assert_eq!((n.burst, n.normal, n.steady, n.published), (2, 0, 7, 5));
    }

    #[test]
    fn non_finite_intensity_bursts_rather_than_hiding_motion() {
        let mut a = AdaptiveUpdate::new(IntensityConfig::default());
        a.observe(Intensity { value: f64::NAN, rate_per_s: f64::NAN }, 1.0);
        assert_eq!(a.mode(1.0), UpdateMode::Burst);
    }
}
