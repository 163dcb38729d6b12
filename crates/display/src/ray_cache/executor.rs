//! Who marches the cache's jobs: [`RayExecutor`], and the CPU reference renderer as one.

use std::convert::Infallible;

use selvedge_core::deform::DeformedSampler;
use selvedge_core::model::NerfModel;
use selvedge_core::render::{RayJob, RayRecord, RenderOptions};
use selvedge_types::camera::Camera;

/// Marches ray jobs for the cache: the CPU reference ([`CpuExecutor`]) or a GPU renderer.
pub trait RayExecutor {
    /// Why a batch of jobs could not be marched.
    type Error;
    /// The model the jobs are marched through (the cache reads its step, scene box and
    /// hash grid for the margins and signatures).
    fn model(&self) -> &NerfModel;
    /// One [`RayRecord`] per job, in order, exactly as
    /// [`NerfModel::render_jobs`] defines them.
    fn execute(&mut self, camera: &Camera, jobs: &[RayJob]) -> Result<Vec<RayRecord>, Self::Error>;
}

/// The CPU reference renderer as a [`RayExecutor`]: the static scene, or the scene
/// deformed as `sampler` says.
#[derive(Debug, Clone)]
pub struct CpuExecutor<'a> {
    /// The model.
    pub model: &'a NerfModel,
    /// The deformation (made by [`NerfModel::deformed_sampler`] from `model`), if any.
    pub sampler: Option<&'a DeformedSampler<'a>>,
    /// Renderer settings.
    pub opts: RenderOptions,
    /// Density evaluations so far.
    pub density_samples: u64,
    /// Colour evaluations so far (a [`RayRecord`] does not carry them).
    pub colour_samples: u64,
}

impl<'a> CpuExecutor<'a> {
    /// An executor of `model`, deformed by `sampler` when given.
    pub fn new(model: &'a NerfModel, sampler: Option<&'a DeformedSampler<'a>>, opts: RenderOptions) -> Self {
        CpuExecutor { model, sampler, opts, density_samples: 0, colour_samples: 0 }
    }
}

impl RayExecutor for CpuExecutor<'_> {
    type Error = Infallible;

    fn model(&self) -> &NerfModel {
        self.model
    }

    fn execute(&mut self, camera: &Camera, jobs: &[RayJob]) -> Result<Vec<RayRecord>, Infallible> {
        let (records, ds, cs) = self.model.render_jobs(camera, jobs, self.sampler, &self.opts);
        self.density_samples += ds;
        self.colour_samples += cs;
        Ok(records)
    }
}
