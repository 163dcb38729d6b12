//! The render pipeline of the render kernel (`shaders/render/*.wgsl`): `march` passes
//! until every ray is done, then `resolve`; the result read back as a [`RenderedView`] (the same type the CPU
//! reference renderer returns, so both go through one PNG writer and one metric).

use selvedge_core::model::NerfModel;
use selvedge_core::render::{Query, RayJob, RayRecord, RenderOptions, RenderedView, MIN_TRANSMITTANCE};
use selvedge_types::camera::Camera;

use super::context::{GpuContext, GpuError};
use super::deformation::GpuDeformation;
use super::model::GpuModel;
use crate::shader_types::{
    validate_parts, RenderParams, RENDER_PARTS, RENDER_WGSL, RENDER_WGSL_PATH, STATE_WORDS, WORKGROUP_SIZE,
};
use bytemuck::Zeroable;

/// The compiled render pipelines (`march`, `resolve` and the hierarchical query's
/// `coarse`).
pub struct GpuRenderer {
    march: wgpu::ComputePipeline,
    coarse: wgpu::ComputePipeline,
    resolve: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
    uniform: wgpu::Buffer,
    software: bool,
    undeformed: GpuDeformation,
}

/// Bytes of ray state (and of a ray's record after `resolve`) per ray.
const STATE_BYTES: u64 = STATE_WORDS as u64 * 16;

/// llvmpipe stops a SIMD group's shader after 65535 loop iterations in all, the
/// lanes' divergent ones included; a pass's iterations stay well under that.
const SOFTWARE_LOOP_BUDGET: u64 = 60_000;
/// Lanes of one llvmpipe SIMD group (256-bit vectors of f32): divergent walks add up.
const SOFTWARE_SIMD_LANES: u64 = 8;
/// Walking work (lattice points and in-plane iterations) per lane and pass.
const SOFTWARE_WALK_BUDGET: u32 = 2_000;
/// The most one lattice point can add past the walking budget: two in-plane solves of
/// 60 iterations with 12 halvings each.
const WORST_POINT_WORK: u64 = 2 * 60 * 13 + 1;

fn storage_entry(binding: u32, read_only: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

impl GpuRenderer {
    /// Compiles the pipeline. A shader error names the kernel file in `shaders/render/` and the line.
    pub fn new(ctx: &GpuContext) -> Result<Self, GpuError> {
        // Validate with naga first: its message names the file and line, wgpu's would not.
        validate_parts(RENDER_WGSL_PATH, RENDER_PARTS).map_err(GpuError::Operation)?;
        let device = &ctx.device;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let desc = wgpu::ShaderModuleDescriptor {
            label: Some(RENDER_WGSL_PATH),
            source: wgpu::ShaderSource::Wgsl(RENDER_WGSL.into()),
        };
        let shader = device.create_shader_module(desc);
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("render"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
                storage_entry(1, true),
                storage_entry(2, true),
                storage_entry(3, true),
                storage_entry(4, true),
                storage_entry(5, false),
                storage_entry(6, false),
                storage_entry(7, false),
                wgpu::BindGroupLayoutEntry {
                    binding: 8,
                    visibility: wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
                storage_entry(9, true),
                storage_entry(10, true),
                storage_entry(11, false),
                storage_entry(12, true),
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("render"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = |entry: &str| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(&pipeline_layout),
                module: &shader,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        let (march, resolve, coarse) = (pipeline("march"), pipeline("resolve"), pipeline("coarse"));
        let uniform = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("render params"),
            size: std::mem::size_of::<RenderParams>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Operation(format!("creating the render pipeline: {e}")));
        }
        let undeformed = GpuDeformation::none(ctx);
        Ok(Self { march, coarse, resolve, layout, uniform, software: ctx.adapter().software, undeformed })
    }

    /// Walking work and samples per pass: unlimited on a hardware GPU (one pass); on
    /// lavapipe what keeps a SIMD group's loop iterations under its cap — every lane's
    /// walk, plus per sample the loop iterations of the encoding, both MLPs and the
    /// polar decomposition (one sample per outer iteration, evaluated by all lanes at
    /// once).
    fn pass_work(&self, gpu: &GpuModel) -> (u32, u32) {
        if !self.software {
            return (u32::MAX, u32::MAX);
        }
        let s = gpu.shape;
        let (l, f) = (s.levels as u64, s.features as u64);
        let (din, dh) = (s.density_in as u64, s.density_hidden as u64);
        let (ch, cl) = (s.colour_hidden as u64, s.colour_layers as u64);
        let colour_in = 31u64;
        let per_sample = l * (1 + f + 8 * (f + 1))
            + dh * (din + 1)
            + 16 * (dh + 1)
            + 16
            + if cl > 0 { ch * (colour_in + 1) + (cl - 1) * ch * (ch + 1) + cl * ch + ch } else { colour_in }
            + 16 // polar decomposition
            + 2; // the two loops' own back edges
        let walks = SOFTWARE_SIMD_LANES * (SOFTWARE_WALK_BUDGET as u64 + WORST_POINT_WORK);
        let samples = (SOFTWARE_LOOP_BUDGET.saturating_sub(walks) / per_sample).max(1);
        (SOFTWARE_WALK_BUDGET, samples.min(u32::MAX as u64) as u32)
    }

    /// Walking work and bins per pass of the hierarchical query's coarse pass: as
    /// [`Self::pass_work`], with a bin's decoder evaluation in place of a sample's two
    /// networks, and room for a bin's worth of lattice points past the walking budget (a
    /// pass ends only between bins).
    fn coarse_pass_work(&self, gpu: &GpuModel) -> (u32, u32) {
        if !self.software {
            return (u32::MAX, u32::MAX);
        }
        let s = gpu.shape;
        let (l, f) = (s.coarse_levels as u64, s.features as u64);
        let (d, h) = (l * f, s.coarse_hidden as u64);
        let per_bin = l * (1 + f + 8 * (f + 1)) + h * (d + 2) + 4;
        let bin_points = (s.coarse_factor as u64 + 1).min(16);
        let walks = SOFTWARE_SIMD_LANES * (SOFTWARE_WALK_BUDGET as u64 + bin_points * WORST_POINT_WORK);
        let bins = (SOFTWARE_LOOP_BUDGET.saturating_sub(walks) / per_bin.max(1)).max(1);
        (SOFTWARE_WALK_BUDGET, bins.min(u32::MAX as u64) as u32)
    }

    /// The uniform for one view of `model`.
    pub fn params(model: &NerfModel, gpu: &GpuModel, camera: &Camera, opts: &RenderOptions) -> RenderParams {
        let march = model.march_params();
        let s = gpu.shape;
        let [rx, ry, rz] = model.occupancy.resolution();
        let (lo, hi) = (model.aabb.min, model.aabb.max);
        RenderParams {
            c2w: camera.c2w,
            fx: camera.fx,
            fy: camera.fy,
            cx: camera.cx,
            cy: camera.cy,
            width: camera.width,
            height: camera.height,
            grid_levels: s.levels,
            grid_features: s.features,
            box_min: lo.to_array(),
            step: march.step,
            box_max: hi.to_array(),
            jitter: 0.5,
            cube_origin: model.cube.origin.to_array(),
            cube_size: model.cube.scale,
            occupancy_cells: [rx, ry, rz],
            max_samples: march.max_samples.min(u32::MAX as usize) as u32,
            cell_size: model.occupancy.cell_size(),
            min_weight: opts.min_weight,
            min_transmittance: MIN_TRANSMITTANCE,
            density_in: s.density_in,
            density_hidden: s.density_hidden,
            colour_hidden: s.colour_hidden,
            colour_layers: s.colour_layers,
            density_offset: s.density_offset,
            colour_offset: s.colour_offset,
            lighting_offset: s.lighting_offset,
            coarse_offset: s.coarse_offset,
            coarse_levels: s.coarse_levels,
            coarse_hidden: s.coarse_hidden,
            coarse_factor: s.coarse_factor,
            first_pass: 1,
            ..Zeroable::zeroed()
        }
    }

    /// Buffers for rendering `width`×`height` views (reuse them across frames).
    pub fn target(&self, ctx: &GpuContext, width: u32, height: u32) -> Result<FrameTarget, GpuError> {
        let device = &ctx.device;
        let n = width as u64 * height as u64;
        if n == 0 {
            return Err(GpuError::Operation("an empty image".into()));
        }
        // The ray state (four vec4 per pixel) is the largest buffer.
        if n * STATE_BYTES > ctx.limits.max_storage_buffer_binding_size {
            return Err(GpuError::Operation(format!(
                "{width}×{height}: the ray-state buffer exceeds the adapter's storage limit"
            )));
        }
        let buffer = |label, size, usage| {
            device.create_buffer(&wgpu::BufferDescriptor { label: Some(label), size, usage, mapped_at_creation: false })
        };
        let out_usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC;
        Ok(FrameTarget {
            rgba: buffer("rgba", n * 16, out_usage),
            depth: buffer("depth", n * 4, out_usage),
            state: buffer("ray state", n * STATE_BYTES, out_usage),
            jobs: buffer("ray jobs", n * 16, wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST),
            active: buffer("active rays", 4, out_usage | wgpu::BufferUsages::COPY_DST),
            active_read: buffer("active rays readback", 4, wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST),
            width,
            height,
        })
    }

    /// Submits the passes that render `camera`'s view into `target` (the camera's size
    /// must be the target's): the canonical scene, or deformed as `deformation` says
    /// (uploaded from a `DeformedSampler` of the same model); returns once the last pass
    /// is queued.
    #[allow(clippy::too_many_arguments)]
    pub fn draw(
        &self,
        ctx: &GpuContext,
        model: &NerfModel,
        gpu: &GpuModel,
        deformation: Option<&GpuDeformation>,
        target: &FrameTarget,
        camera: &Camera,
        opts: &RenderOptions,
    ) -> Result<(), GpuError> {
        self.dispatch(ctx, model, gpu, deformation.unwrap_or(&self.undeformed), target, camera, opts, 0)
    }

    /// Marches `jobs` (whole rays or distance ranges of pixels, as
    /// [`NerfModel::render_jobs`] defines them) and reads back one [`RayRecord`] per job;
    /// the jobs' pixels of `target`'s image are overwritten, the others keep the last
    /// frame's. `deformation`: `None` for the canonical scene.
    #[allow(clippy::too_many_arguments)]
    pub fn render_jobs(
        &self,
        ctx: &GpuContext,
        model: &NerfModel,
        gpu: &GpuModel,
        deformation: Option<&GpuDeformation>,
        target: &FrameTarget,
        camera: &Camera,
        jobs: &[RayJob],
        opts: &RenderOptions,
    ) -> Result<Vec<RayRecord>, GpuError> {
        if jobs.is_empty() {
            return Ok(Vec::new());
        }
        let n = target.width as usize * target.height as usize;
        if jobs.len() > n {
            return Err(GpuError::Operation(format!("{} ray jobs for a {n}-pixel target", jobs.len())));
        }
        // Open (NaN) and infinite range ends become ±3e38 here: WGSL guarantees neither
        // NaN comparisons nor infinities.
        let open = |v: f32, end: f32| if v.is_nan() { end } else { v.clamp(-3.0e38, 3.0e38) };
        let words: Vec<[u32; 4]> = jobs
            .iter()
            .map(|j| match j.t_range {
                Some((a, b)) => [j.pixel, open(a, -3.0e38).to_bits(), open(b, 3.0e38).to_bits(), 1],
                None => [j.pixel, 0, 0, 0],
            })
            .collect();
        ctx.queue.write_buffer(&target.jobs, 0, bytemuck::cast_slice(&words));
        let deformation = deformation.unwrap_or(&self.undeformed);
        self.dispatch(ctx, model, gpu, deformation, target, camera, opts, jobs.len() as u32)?;
        let bytes = jobs.len() as u64 * STATE_BYTES;
        let read = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("ray records readback"),
            size: bytes,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut enc = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("records") });
        enc.copy_buffer_to_buffer(&target.state, 0, &read, 0, Some(bytes));
        ctx.queue.submit([enc.finish()]);
        let words = read_back(ctx, &read)?;
        let w = camera.width.max(1);
        Ok(jobs
            .iter()
            .zip(words.chunks_exact(4 * STATE_WORDS as usize))
            .map(|(j, r)| {
                let depth = r[4];
                let key_world = if (j.pixel as usize) < n {
                    camera.pixel_ray(j.pixel % w, j.pixel / w).at(depth).to_array()
                } else {
                    [0.0; 3]
                };
                let samples = r[7].to_bits();
                // As on the CPU: the canonical point of the largest weight, if some sample
                // had weight; the world key point otherwise.
                let weighted = r[11] > 0.0;
                RayRecord {
                    rgba: [r[0], r[1], r[2], r[3]],
                    depth,
                    interval: [r[5], r[6]],
                    key_world,
                    key_canonical: if weighted { [r[8], r[9], r[10]] } else { key_world },
                    samples,
                }
            })
            .collect())
    }

    #[allow(clippy::too_many_arguments)]
    fn dispatch(
        &self,
        ctx: &GpuContext,
        model: &NerfModel,
        gpu: &GpuModel,
        deformation: &GpuDeformation,
        target: &FrameTarget,
        camera: &Camera,
        opts: &RenderOptions,
        jobs: u32,
    ) -> Result<(), GpuError> {
        if (camera.width, camera.height) != (target.width, target.height) {
            return Err(GpuError::Operation(format!(
                "a {}×{} camera on a {}×{} target",
                camera.width, camera.height, target.width, target.height
            )));
        }
        let device = &ctx.device;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("render"),
            layout: &self.layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: self.uniform.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: gpu.table.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 2, resource: gpu.levels.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 3, resource: gpu.weights.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 4, resource: gpu.occupancy.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 5, resource: target.rgba.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 6, resource: target.depth.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 7, resource: target.state.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 8, resource: deformation.params.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 9, resource: deformation.nodes.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 10, resource: deformation.marked.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 11, resource: target.active.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 12, resource: target.jobs.as_entire_binding() },
            ],
        });
        let mut params = Self::params(model, gpu, camera, opts);
        let pixels = camera.width as u64 * camera.height as u64;
        let hierarchical = match opts.query {
            Query::Hierarchical { refine } if jobs == 0 && gpu.shape.coarse_levels > 0 => {
                if refine != 1 {
                    return Err(GpuError::Operation(format!(
                        "the hierarchical query's refinement ({refine}× in the important bins) runs on the CPU; \
                         the GPU marches its fine jobs at the model's step (refine 1)"
                    )));
                }
                true
            }
            _ => false,
        };
        let mut jobs = jobs;
        if hierarchical {
            // The coarse pass plans one ranged job per pixel (in the image buffer, which
            // the fine passes overwrite), the fine passes march them.
            let (walk, bins) = self.coarse_pass_work(gpu);
            self.passes(ctx, model, &bind, target, &mut params, &self.coarse, (walk, bins), 0, pixels)?;
            let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("plan") });
            enc.copy_buffer_to_buffer(&target.rgba, 0, &target.jobs, 0, Some(pixels * 16));
            ctx.queue.submit([enc.finish()]);
            jobs = pixels as u32;
        }
        let n = if jobs > 0 { jobs as u64 } else { pixels };
        let groups = n.div_ceil(WORKGROUP_SIZE as u64) as u32;
        self.passes(ctx, model, &bind, target, &mut params, &self.march, self.pass_work(gpu), jobs, n)?;
        let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("resolve") });
        {
            let mut cp =
                enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("resolve"), timestamp_writes: None });
            cp.set_pipeline(&self.resolve);
            cp.set_bind_group(0, &bind, &[]);
            cp.dispatch_workgroups(groups, 1, 1);
        }
        ctx.queue.submit([enc.finish()]);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Operation(format!("render dispatch: {e}")));
        }
        Ok(())
    }

    /// Runs `pipeline` in passes of `work` (walking work, and samples or bins per ray)
    /// over `n` rays until none is left active.
    #[allow(clippy::too_many_arguments)]
    fn passes(
        &self,
        ctx: &GpuContext,
        model: &NerfModel,
        bind: &wgpu::BindGroup,
        target: &FrameTarget,
        params: &mut RenderParams,
        pipeline: &wgpu::ComputePipeline,
        (walk, samples): (u32, u32),
        jobs: u32,
        n: u64,
    ) -> Result<(), GpuError> {
        let device = &ctx.device;
        let groups = n.div_ceil(WORKGROUP_SIZE as u64) as u32;
        // Every pass moves every unfinished ray on by at least one lattice point.
        let march = model.march_params();
        let extent = model.aabb.size().length();
        let max_passes = (extent / march.step).ceil().min(1e7) as u32 + 2;
        let mut pass = 0u32;
        loop {
            params.first_pass = u32::from(pass == 0);
            params.walk_per_pass = walk;
            params.samples_per_pass = samples;
            params.job_count = jobs;
            ctx.queue.write_buffer(&self.uniform, 0, bytemuck::bytes_of(params));
            ctx.queue.write_buffer(&target.active, 0, bytemuck::bytes_of(&0u32));
            let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("march") });
            {
                let mut cp = enc
                    .begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("march"), timestamp_writes: None });
                cp.set_pipeline(pipeline);
                cp.set_bind_group(0, bind, &[]);
                cp.dispatch_workgroups(groups, 1, 1);
            }
            enc.copy_buffer_to_buffer(&target.active, 0, &target.active_read, 0, None);
            ctx.queue.submit([enc.finish()]);
            pass += 1;
            let active = u32::from_le_bytes(
                read_bytes(ctx, &target.active_read)?
                    .get(..4)
                    .and_then(|b| b.try_into().ok())
                    .ok_or_else(|| GpuError::Operation("short active-ray readback".into()))?,
            );
            if active == 0 {
                return Ok(());
            }
            if pass >= max_passes {
                return Err(GpuError::Operation(format!("{active} rays still marching after {pass} passes")));
            }
        }
    }

    /// Renders `camera`'s view of `model` (already uploaded as `gpu`), deformed when
    /// `deformation` is given, and reads it back.
    pub fn render(
        &self,
        ctx: &GpuContext,
        model: &NerfModel,
        gpu: &GpuModel,
        deformation: Option<&GpuDeformation>,
        camera: &Camera,
        opts: &RenderOptions,
    ) -> Result<RenderedView, GpuError> {
        let target = self.target(ctx, camera.width, camera.height)?;
        self.draw(ctx, model, gpu, deformation, &target, camera, opts)?;
        target.read(ctx)
    }
}

/// The buffers one view size renders into; the window's blit reads `rgba` directly.
pub struct FrameTarget {
    pub(crate) rgba: wgpu::Buffer,
    depth: wgpu::Buffer,
    state: wgpu::Buffer,
    jobs: wgpu::Buffer,
    active: wgpu::Buffer,
    active_read: wgpu::Buffer,
    width: u32,
    height: u32,
}

impl FrameTarget {
    /// An image buffer of `width`×`height` without the ray-state buffers, for a window
    /// that shows another renderer's frames (the baked surface's, copied in).
    pub fn image(ctx: &GpuContext, width: u32, height: u32) -> Result<FrameTarget, GpuError> {
        let n = width as u64 * height as u64;
        if n == 0 {
            return Err(GpuError::Operation("an empty image".into()));
        }
        let device = &ctx.device;
        let buffer = |label, size, usage| {
            device.create_buffer(&wgpu::BufferDescriptor { label: Some(label), size, usage, mapped_at_creation: false })
        };
        let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST;
        Ok(FrameTarget {
            rgba: buffer("rgba", n * 16, usage),
            depth: buffer("depth", n * 4, usage),
            state: buffer("ray state (unused)", 16, usage),
            jobs: buffer("ray jobs (unused)", 16, usage),
            active: buffer("active rays (unused)", 4, usage),
            active_read: buffer(
                "active rays readback (unused)",
                4,
                wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            ),
            width,
            height,
        })
    }

    /// Width and height in pixels.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Reads the last drawn view back (waits for the GPU).
    pub fn read(&self, ctx: &GpuContext) -> Result<RenderedView, GpuError> {
        let device = &ctx.device;
        let read_usage = wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST;
        let buffer = |label, size| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage: read_usage,
                mapped_at_creation: false,
            })
        };
        let rgba_read = buffer("rgba readback", self.rgba.size());
        let depth_read = buffer("depth readback", self.depth.size());
        let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("readback") });
        enc.copy_buffer_to_buffer(&self.rgba, 0, &rgba_read, 0, None);
        enc.copy_buffer_to_buffer(&self.depth, 0, &depth_read, 0, None);
        ctx.queue.submit([enc.finish()]);
        Ok(RenderedView {
            width: self.width,
            height: self.height,
            rgba: read_back(ctx, &rgba_read)?,
            depth: read_back(ctx, &depth_read)?,
            density_samples: 0,
            colour_samples: 0,
            coarse_samples: 0,
        })
    }
}

/// Maps a `MAP_READ` buffer once the GPU is done, copies its bytes out and unmaps it.
pub(crate) fn read_bytes(ctx: &GpuContext, buf: &wgpu::Buffer) -> Result<Vec<u8>, GpuError> {
    let (tx, rx) = std::sync::mpsc::channel();
    buf.slice(..).map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    ctx.wait()?;
    rx.recv()
        .map_err(|_| GpuError::Operation("the readback callback never ran".into()))?
        .map_err(|e| GpuError::Operation(format!("mapping the readback buffer: {e}")))?;
    let view = buf.slice(..).get_mapped_range().map_err(|e| GpuError::Operation(format!("readback: {e}")))?;
    let out = view.to_vec();
    drop(view);
    buf.unmap();
    Ok(out)
}

/// [`read_bytes`] as floats.
fn read_back(ctx: &GpuContext, buf: &wgpu::Buffer) -> Result<Vec<f32>, GpuError> {
    Ok(bytemuck::pod_collect_to_vec::<u8, f32>(&read_bytes(ctx, buf)?))
}
