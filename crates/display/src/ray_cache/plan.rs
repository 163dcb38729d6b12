//! What the cache decides for one frame ([`FramePlan`]): the jobs to march, how each
//! pixel is made ([`PixelMode`]) and the tallies ([`PlanCounts`], [`FrameCounts`]).

use selvedge_core::render::RayJob;
use selvedge_types::camera::Camera;

#[cfg(doc)]
use super::{RayCache, SceneChange};

/// How a pixel of a frame is produced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PixelMode {
    /// Copied from the cache.
    Reused,
    /// Marched only inside the predicted interval.
    Repaired,
    /// Marched in full.
    Remarched,
}

/// Tally of a plan: the three modes, and why pixels were re-marched.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PlanCounts {
    /// Pixels copied from the cache.
    pub reused: usize,
    /// Pixels to march inside a predicted interval.
    pub repaired: usize,
    /// Pixels to march in full.
    pub remarched: usize,
    /// ... of which because their ray meets a dirty box (all of them for
    /// [`SceneChange::Everything`] or a box that is not finite).
    pub dirty: usize,
    /// ... of which because no cached surface was found for them (no entry, the cache
    /// invalid or resized, a background pixel no surface moved into).
    pub unsourced: usize,
    /// ... of which because the new ray missed the predicted key point.
    pub miss_rejects: usize,
    /// ... of which because the signatures disagreed.
    pub signature_rejects: usize,
    /// ... of which because they lie at the image border under motion.
    pub border: usize,
    /// ... of which because the camera stopped and their entry came from a repair.
    pub refined: usize,
    /// Repairs whose range was extended to a nearer cached surface beside them.
    pub occlusion_extended: usize,
}

/// A frame's counts: how its pixels were made, and the samples it cost.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FrameCounts {
    /// Pixels copied from the cache.
    pub reused: usize,
    /// Pixels repaired (marched inside their predicted interval only).
    pub repaired: usize,
    /// Pixels planned as full marches.
    pub remarched: usize,
    /// Repairs that failed the opacity check and were marched again in full
    /// (reused + repaired + remarched + repair_fallbacks = pixels).
    pub repair_fallbacks: usize,
    /// The plan's reasons.
    pub plan: PlanCounts,
    /// Density evaluations of the frame (both marches of a fallback included).
    pub density_samples: u64,
}

/// One frame's decisions: the jobs to march, and how every pixel is made. Made by
/// [`RayCache::plan`], consumed by [`RayCache::commit`] with the jobs' records.
#[derive(Debug, Clone)]
pub struct FramePlan {
    pub(super) camera: Camera,
    pub(super) generation: u64,
    pub(super) jobs: Vec<RayJob>,
    /// Per job: the entry a repair predicts from (`NONE` for a full march).
    pub(super) sources: Vec<u32>,
    /// Per job: a repair re-marched in full.
    pub(super) fallback: Vec<bool>,
    /// Per pixel: its job (`NONE`: reused).
    pub(super) job_of_pixel: Vec<u32>,
    pub(super) modes: Vec<PixelMode>,
    pub(super) counts: PlanCounts,
    /// Whether the frame may be cached (a usable camera).
    pub(super) store: bool,
}

impl FramePlan {
    /// The rays to march, in pixel order.
    pub fn jobs(&self) -> &[RayJob] {
        &self.jobs
    }

    /// How each pixel (row-major) is made.
    pub fn modes(&self) -> &[PixelMode] {
        &self.modes
    }

    /// The plan's tally.
    pub fn counts(&self) -> PlanCounts {
        self.counts
    }

    /// The camera the plan is for.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// Turns the repairs at job indices `failed` (from [`RayCache::failed_repairs`]) into
    /// full marches and returns those jobs, to be marched and their records put in place
    /// of the repaired ones before [`RayCache::commit`].
    pub fn mark_fallbacks(&mut self, failed: &[usize]) -> Vec<RayJob> {
        let mut out = Vec::with_capacity(failed.len());
        for &k in failed {
            if let Some(job) = self.jobs.get_mut(k) {
                self.fallback[k] = true;
                job.t_range = None;
                if let Some(m) = self.modes.get_mut(job.pixel as usize) {
                    *m = PixelMode::Remarched;
                }
                out.push(*job);
            }
        }
        out
    }
}
