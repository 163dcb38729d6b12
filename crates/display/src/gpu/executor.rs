//! The GPU renderer as a ray cache's [`RayExecutor`]: the cache plans on the CPU, the
//! planned jobs (whole rays and repaired ranges) are marched on the GPU and their records
//! read back. The jobs' pixels of the target's image are rewritten in place, so the
//! window can blit the target while reused pixels keep the last frame's values.

use selvedge_core::model::NerfModel;
use selvedge_core::render::{RayJob, RayRecord, RenderOptions};
use selvedge_types::camera::Camera;

use super::context::{GpuContext, GpuError};
use super::deformation::GpuDeformation;
use super::model::GpuModel;
use super::renderer::{FrameTarget, GpuRenderer};
use crate::ray_cache::RayExecutor;

/// Marches a ray cache's jobs with a [`GpuRenderer`] into one [`FrameTarget`].
pub struct GpuExecutor<'a> {
    /// The device.
    pub ctx: &'a GpuContext,
    /// The compiled pipelines.
    pub renderer: &'a GpuRenderer,
    /// The model on the CPU (the cache reads its step, box and hash grid).
    pub model: &'a NerfModel,
    /// The same model on the GPU.
    pub gpu: &'a GpuModel,
    /// The deformation the jobs see; `None` for the canonical scene.
    pub deformation: Option<&'a GpuDeformation>,
    /// Where the jobs' pixels are written (the camera's size).
    pub target: &'a FrameTarget,
    /// Renderer settings.
    pub opts: RenderOptions,
    /// Jobs marched so far.
    pub jobs_run: u64,
}

impl<'a> GpuExecutor<'a> {
    /// An executor over `target`, with no deformation and default options.
    pub fn new(
        ctx: &'a GpuContext,
        renderer: &'a GpuRenderer,
        model: &'a NerfModel,
        gpu: &'a GpuModel,
        target: &'a FrameTarget,
    ) -> Self {
        GpuExecutor {
            ctx,
            renderer,
            model,
            gpu,
            deformation: None,
            target,
            opts: RenderOptions::default(),
            jobs_run: 0,
        }
    }
}

impl RayExecutor for GpuExecutor<'_> {
    type Error = GpuError;

    fn model(&self) -> &NerfModel {
        self.model
    }

    fn execute(&mut self, camera: &Camera, jobs: &[RayJob]) -> Result<Vec<RayRecord>, GpuError> {
        self.jobs_run += jobs.len() as u64;
        self.renderer.render_jobs(
            self.ctx,
            self.model,
            self.gpu,
            self.deformation,
            self.target,
            camera,
            jobs,
            &self.opts,
        )
    }
}
