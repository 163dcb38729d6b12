//! The render stage: one frame of the trained model deformed by the displacement the
//! adaptive update chose, through the ray cache (only rays whose view or fabric changed
//! are marched) with the CPU reference executor or the wgpu renderer ([`Backend`]),
//! composited on the background as an opaque RGBA8 frame. It remembers,
//! node by node, the displacement the cached pixels were marched with, so motion below
//! the frame's threshold is not lost but accumulates until it crosses it.

use std::sync::Arc;

use selvedge_core::deform::{DeformError, RestSheet};
use selvedge_core::model::NerfModel;
use selvedge_core::render::RenderOptions;
use selvedge_core::render::RenderedView;
use selvedge_core::rgba::RgbaImage;
use selvedge_display::gpu::{
    FrameTarget, GpuBakedSheet, GpuContext, GpuDeformation, GpuError, GpuExecutor, GpuModel, GpuRenderer,
    GpuSurfaceRenderer, SurfaceTarget,
};
use selvedge_display::ray_cache::{CpuExecutor, FrameCounts, FrameError, RayCache, SceneChange};
use selvedge_physics::simulate::changed_region;
use selvedge_surface::{render_mesh, BakedSheet, MeshLayout, SheetMesh, SurfaceOptions};
use selvedge_types::camera::Camera;
use selvedge_types::scene::DisplacementField;
use selvedge_types::{MaterialRegion, SheetChange};

use crate::interaction::PickFrame;

/// Why a frame could not be rendered.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// The displacement does not fit the sheet.
    #[error(transparent)]
    Deform(#[from] DeformError),
    /// The ray cache refused the executor's records (a bug, reported rather than hidden).
    #[error("ray cache: {0}")]
    Cache(String),
    /// The GPU failed (no adapter, a lost device, a buffer too large).
    #[error(transparent)]
    Gpu(#[from] GpuError),
}

/// Who marches the rays.
pub enum Backend {
    /// The CPU reference renderer (rayon): bit-reproducible on any machine.
    Cpu,
    /// The wgpu renderer on a real GPU or lavapipe.
    Gpu(Box<GpuBackend>),
    /// The baked surface (no ray cache: a frame is cheaper than planning one).
    Surface(Box<SurfaceBackend>),
}

/// The baked surface's share of the render stage: the sheet, and on the GPU its pipeline,
/// the sheet uploaded once and the deformation rewritten in place per frame.
pub struct SurfaceBackend {
    sheet: Arc<BakedSheet>,
    layout: MeshLayout,
    gpu: Option<SurfaceGpu>,
}

struct SurfaceGpu {
    ctx: GpuContext,
    renderer: GpuSurfaceRenderer,
    sheet: GpuBakedSheet,
    deformation: GpuDeformation,
    target: Option<SurfaceTarget>,
}

impl SurfaceBackend {
    /// Draws `sheet` on wgpu's render pipeline (`gpu`; an error that says what to install
    /// when there is no adapter) or on the CPU reference renderer; the mesh follows the
    /// relief and the physics' `[nx, ny]` field nodes.
    pub fn new(sheet: Arc<BakedSheet>, field_nodes: [usize; 2], gpu: bool) -> Result<Self, GpuError> {
        let layout = MeshLayout::for_sheet(&sheet, Some(field_nodes));
        let gpu = if gpu {
            let ctx = GpuContext::new()?;
            let renderer = GpuSurfaceRenderer::new(&ctx)?;
            let uploaded = GpuBakedSheet::upload(&ctx, &sheet, &layout)?;
            let deformation = GpuDeformation::of_sheet(&ctx, &sheet.rest, None)?;
            Some(SurfaceGpu { ctx, renderer, sheet: uploaded, deformation, target: None })
        } else {
            None
        };
        Ok(SurfaceBackend { sheet, layout, gpu })
    }

    /// One view of the sheet deformed by `field`: straight-alpha RGBA and hit distances.
    fn render(&mut self, camera: &Camera, field: &DisplacementField) -> Result<RenderedView, RenderError> {
        let map = self.sheet.rest.deform(field, "the displacement to show")?;
        match &mut self.gpu {
            Some(g) => {
                g.deformation.update_sheet(&g.ctx, &self.sheet.rest, Some(&map))?;
                if g.target.as_ref().map(SurfaceTarget::size) != Some((camera.width, camera.height)) {
                    g.target = Some(g.renderer.target(&g.ctx, camera.width, camera.height)?);
                }
                let target = g.target.as_ref().ok_or_else(|| RenderError::Cache("no surface target".into()))?;
                g.renderer.draw(&g.ctx, &g.sheet, &g.deformation, target, camera)?;
                Ok(target.read(&g.ctx)?)
            }
            None => {
                let mesh = SheetMesh::new(&self.sheet, &self.layout, Some(&map));
                Ok(render_mesh(&self.sheet, &mesh, camera, &SurfaceOptions::default()))
            }
        }
    }
}

/// The GPU's share of the render stage: the device, the pipelines, the model uploaded
/// once, the deformation rewritten in place per frame, the frame buffers per size.
pub struct GpuBackend {
    ctx: GpuContext,
    renderer: GpuRenderer,
    model: GpuModel,
    deformation: Option<GpuDeformation>,
    target: Option<FrameTarget>,
}

impl GpuBackend {
    /// Opens the adapter (an error that says what to install when there is none) and
    /// uploads `model`.
    pub fn new(model: &NerfModel) -> Result<Self, GpuError> {
        let ctx = GpuContext::new()?;
        let renderer = GpuRenderer::new(&ctx)?;
        let model = GpuModel::upload(&ctx, model)?;
        Ok(GpuBackend { ctx, renderer, model, deformation: None, target: None })
    }

    /// The adapter's name.
    pub fn adapter(&self) -> String {
        self.ctx.adapter().name.clone()
    }
}

/// One rendered frame.
#[derive(Debug, Clone)]
pub struct RenderedFrame {
    /// Opaque RGBA8 on the background.
    pub image: RgbaImage,
    /// The camera and depth, for picking.
    pub pick: PickFrame,
    /// What the ray cache did.
    pub counts: FrameCounts,
}

/// The render stage (see the module docs).
pub struct RenderStage {
    backend: Backend,
    model: Arc<NerfModel>,
    rest: RestSheet,
    opts: RenderOptions,
    background: [f32; 3],
    cache: Option<RayCache>,
    /// Per node, the displacement the cached pixels showing it were marched with.
    marched: Option<DisplacementField>,
}

impl std::fmt::Debug for RenderStage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RenderStage").field("background", &self.background).finish_non_exhaustive()
    }
}

impl RenderStage {
    /// A stage drawing `model` (trained on `rest`) on `background` with `backend`.
    pub fn new(model: Arc<NerfModel>, rest: RestSheet, background: [f32; 3], backend: Backend) -> Self {
        RenderStage { backend, model, rest, opts: RenderOptions::default(), background, cache: None, marched: None }
    }

    /// The GPU adapter's name, or `cpu`.
    pub fn device(&self) -> String {
        match &self.backend {
            Backend::Cpu => "cpu".into(),
            Backend::Gpu(g) => g.adapter(),
            Backend::Surface(s) => match &s.gpu {
                Some(g) => format!("surface: {}", g.ctx.adapter().name),
                None => "surface: cpu".into(),
            },
        }
    }

    /// The model drawn.
    pub fn model(&self) -> &NerfModel {
        &self.model
    }

    /// Renders `field` seen by `camera`, re-marching the nodes that moved by more than
    /// `epsilon_m` since their pixels were marched.
    pub fn render(
        &mut self,
        camera: &Camera,
        field: &DisplacementField,
        epsilon_m: f64,
    ) -> Result<RenderedFrame, RenderError> {
        if let Backend::Surface(surface) = &mut self.backend {
            let view = surface.render(camera, field)?;
            let pixels = (view.width * view.height) as usize;
            let counts = FrameCounts { remarched: pixels, ..FrameCounts::default() };
            let image = composite(&view.rgba, view.width, view.height, self.background);
            return Ok(RenderedFrame { image, pick: PickFrame { camera: *camera, depth: view.depth }, counts });
        }
        if self.cache.as_ref().map(RayCache::size) != Some((camera.width, camera.height)) {
            self.cache = Some(RayCache::new(camera.width, camera.height));
            self.marched = None;
        }
        let marched = match &self.marched {
            Some(m) if m.nx() == field.nx() && m.ny() == field.ny() => m.clone(),
            _ => DisplacementField::zeros(field.nx(), field.ny(), field.width(), field.height())
                .map_err(DeformError::from)?,
        };
        let first = self.marched.is_none();
        let dirty = if first { SheetChange::Everywhere } else { changed_region(&marched, field, epsilon_m) };
        let before = self.rest.deform(&marched, "the displacement last marched")?;
        let now = self.rest.deform(field, "the displacement to show")?;
        let change = if first { SceneChange::Everything } else { SceneChange::deformation(&before, &now, &dirty) };
        let sampler = self.model.deformed_sampler(&now);
        let cache = self.cache.get_or_insert_with(|| RayCache::new(camera.width, camera.height));
        let (view, counts) = match &mut self.backend {
            // Drawn above, without the ray cache.
            Backend::Surface(_) => {
                return Err(RenderError::Cache("the surface is not drawn through the ray cache".into()))
            }
            Backend::Cpu => {
                let mut exec = CpuExecutor::new(&self.model, Some(&sampler), self.opts);
                cache.render_frame(&mut exec, camera, &change).map_err(|e| RenderError::Cache(format!("{e:?}")))?
            }
            Backend::Gpu(g) => {
                let GpuBackend { ctx, renderer, model: gpu_model, deformation, target } = &mut **g;
                match deformation.as_mut() {
                    Some(d) => d.update(ctx, &sampler)?,
                    None => *deformation = Some(GpuDeformation::upload(ctx, &sampler)?),
                }
                if target.as_ref().map(FrameTarget::size) != Some((camera.width, camera.height)) {
                    *target = Some(renderer.target(ctx, camera.width, camera.height)?);
                }
                let target = target.as_ref().ok_or_else(|| RenderError::Cache("no frame buffers".into()))?;
                let mut exec = GpuExecutor::new(ctx, renderer, &self.model, gpu_model, target);
                exec.opts = self.opts;
                exec.deformation = deformation.as_ref();
                cache.render_frame(&mut exec, camera, &change).map_err(|e| match e {
                    FrameError::Executor(g) => RenderError::Gpu(g),
                    other => RenderError::Cache(format!("{other:?}")),
                })?
            }
        };
        self.marched = Some(update_marched(marched, field, &dirty));
        let image = composite(&view.rgba, view.width, view.height, self.background);
        Ok(RenderedFrame { image, pick: PickFrame { camera: *camera, depth: view.depth }, counts })
    }
}

/// `marched` with the nodes inside `dirty` set to `field`'s values (their pixels were
/// just re-marched with them).
fn update_marched(mut marched: DisplacementField, field: &DisplacementField, dirty: &SheetChange) -> DisplacementField {
    let all = MaterialRegion {
        s_min: f64::NEG_INFINITY,
        s_max: f64::INFINITY,
        t_min: f64::NEG_INFINITY,
        t_max: f64::INFINITY,
    };
    let region = match dirty {
        SheetChange::Nowhere => return marched,
        SheetChange::Everywhere => all,
        SheetChange::Within(r) => *r,
    };
    for j in 0..field.ny() {
        for i in 0..field.nx() {
            if region.contains(field.node_s(i), field.node_t(j)) {
                marched.set_node(i, j, field.node(i, j));
            }
        }
    }
    marched
}

/// Straight-alpha RGBA floats over `bg`, as an opaque RGBA8 image (NaN reads as 0).
pub fn composite(rgba: &[f32], width: u32, height: u32, bg: [f32; 3]) -> RgbaImage {
    let q = |v: f32| if v.is_nan() { 0 } else { (v.clamp(0.0, 1.0) * 255.0).round() as u8 };
    let mut data = Vec::with_capacity(rgba.len());
    for px in rgba.chunks_exact(4) {
        let a = if px[3].is_nan() { 0.0 } else { px[3].clamp(0.0, 1.0) };
        for k in 0..3 {
            data.push(q(px[k] * a + bg[k] * (1.0 - a)));
        }
        data.push(255);
    }
    RgbaImage::from_raw(width, height, data).unwrap_or_else(|_| RgbaImage::new(width, height))
}
