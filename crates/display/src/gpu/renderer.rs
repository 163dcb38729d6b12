//! The render pipeline of `shaders/render.wgsl`: one compute dispatch per view, the
//! result read back as a [`RenderedView`] (the same type the CPU reference renderer
//! returns, so both go through one PNG writer and one metric).

use selvedge_core::camera::Camera;
use selvedge_core::model::NerfModel;
use selvedge_core::render::{RenderOptions, RenderedView, MIN_TRANSMITTANCE};

use super::context::{GpuContext, GpuError};
use super::model::GpuModel;
use crate::shader_types::{validate_wgsl, RenderParams, RENDER_WGSL, RENDER_WGSL_PATH, WORKGROUP_SIZE};

/// The compiled render pipelines (`march` and `resolve`).
pub struct GpuRenderer {
    march: wgpu::ComputePipeline,
    resolve: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
    uniform: wgpu::Buffer,
    software: bool,
}

/// llvmpipe stops an outermost shader loop, nested loops included, after 65535
/// iterations; a pass stays well under that.
const SOFTWARE_LOOP_BUDGET: u64 = 40_000;
/// Lattice points a ray may visit per pass on software adapters (passed-over points cost
/// one loop iteration each).
const SOFTWARE_LATTICE_POINTS: u32 = 16_384;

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
    /// Compiles the pipeline. A shader error names `shaders/render.wgsl` and the line.
    pub fn new(ctx: &GpuContext) -> Result<Self, GpuError> {
        // Validate with naga first: its message names the file and line, wgpu's would not.
        validate_wgsl(RENDER_WGSL, RENDER_WGSL_PATH).map_err(GpuError::Operation)?;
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
        let (march, resolve) = (pipeline("march"), pipeline("resolve"));
        let uniform = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("render params"),
            size: std::mem::size_of::<RenderParams>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Operation(format!("creating the render pipeline: {e}")));
        }
        Ok(Self { march, resolve, layout, uniform, software: ctx.adapter().software })
    }

    /// Samples per ray per pass, and lattice points per pass: all of a ray in one pass on
    /// a hardware GPU; on lavapipe as many as keep a pass's loop iterations under its cap.
    fn pass_sizes(&self, gpu: &GpuModel, max_samples: u32) -> (u32, u32) {
        if !self.software {
            return (max_samples.max(1), u32::MAX);
        }
        let s = gpu.shape;
        let (l, f) = (s.levels as u64, s.features as u64);
        let (din, dh) = (s.density_in as u64, s.density_hidden as u64);
        let (ch, cl) = (s.colour_hidden as u64, s.colour_layers as u64);
        let colour_in = 31u64;
        let per_sample = l * (f + 8 * (f + 1))
            + dh * (din + 1)
            + 16 * (dh + 1)
            + 16
            + if cl > 0 { ch * (colour_in + 1) + (cl - 1) * ch * (ch + 1) + cl * ch + ch } else { colour_in };
        let samples = (SOFTWARE_LOOP_BUDGET.saturating_sub(SOFTWARE_LATTICE_POINTS as u64) / per_sample.max(1)).max(1);
        (samples.min(max_samples.max(1) as u64) as u32, SOFTWARE_LATTICE_POINTS)
    }

    /// The uniform for one view of `model`.
    pub fn params(model: &NerfModel, gpu: &GpuModel, camera: &Camera, opts: &RenderOptions) -> RenderParams {
        let march = model.march_params();
        let s = gpu.shape;
        let [rx, ry, rz] = model.occupancy.resolution();
        let (lo, hi) = (model.aabb.min, model.aabb.max);
        RenderParams {
            c2w: camera.c2w,
            intrinsics: [camera.fx, camera.fy, camera.cx, camera.cy],
            image: [camera.width, camera.height, s.levels, s.features],
            box_min: [lo.x, lo.y, lo.z, march.step],
            box_max: [hi.x, hi.y, hi.z, 0.5],
            cube: [model.cube.origin.x, model.cube.origin.y, model.cube.origin.z, model.cube.scale],
            occupancy: [rx, ry, rz, march.max_samples.min(u32::MAX as usize) as u32],
            thresholds: [model.occupancy.cell_size(), opts.min_weight, MIN_TRANSMITTANCE, 0.0],
            mlp: [s.density_in, s.density_hidden, s.colour_hidden, s.colour_layers],
            weight_offsets: [s.density_offset, s.colour_offset, 0, 0],
            pass_info: [1, 0, 0, 0],
        }
    }

    /// Buffers for rendering `width`×`height` views of `gpu` (reuse them across frames).
    pub fn target(&self, ctx: &GpuContext, gpu: &GpuModel, width: u32, height: u32) -> Result<FrameTarget, GpuError> {
        let device = &ctx.device;
        let n = width as u64 * height as u64;
        if n == 0 {
            return Err(GpuError::Operation("an empty image".into()));
        }
        // The ray state (two vec4 per pixel) is the largest buffer.
        if n * 32 > ctx.limits.max_storage_buffer_binding_size {
            return Err(GpuError::Operation(format!(
                "{width}×{height}: the ray-state buffer exceeds the adapter's storage limit"
            )));
        }
        let buffer = |label, size, usage| {
            device.create_buffer(&wgpu::BufferDescriptor { label: Some(label), size, usage, mapped_at_creation: false })
        };
        let out_usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC;
        let rgba = buffer("rgba", n * 16, out_usage);
        let depth = buffer("depth", n * 4, out_usage);
        let state = buffer("ray state", n * 32, wgpu::BufferUsages::STORAGE);
        let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("render"),
            layout: &self.layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: self.uniform.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: gpu.table.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 2, resource: gpu.levels.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 3, resource: gpu.weights.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 4, resource: gpu.occupancy.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 5, resource: rgba.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 6, resource: depth.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 7, resource: state.as_entire_binding() },
            ],
        });
        Ok(FrameTarget { rgba, depth, _state: state, bind, width, height })
    }

    /// Submits the passes that render `camera`'s view of `model` into `target` (the
    /// camera's size must be the target's). Returns once the work is queued.
    pub fn draw(
        &self,
        ctx: &GpuContext,
        model: &NerfModel,
        gpu: &GpuModel,
        target: &FrameTarget,
        camera: &Camera,
        opts: &RenderOptions,
    ) -> Result<(), GpuError> {
        if (camera.width, camera.height) != (target.width, target.height) {
            return Err(GpuError::Operation(format!(
                "a {}×{} camera on a {}×{} target",
                camera.width, camera.height, target.width, target.height
            )));
        }
        let device = &ctx.device;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let mut params = Self::params(model, gpu, camera, opts);
        let (per_pass, points) = self.pass_sizes(gpu, params.occupancy[3]);
        let n = camera.width as u64 * camera.height as u64;
        let groups = n.div_ceil(WORKGROUP_SIZE as u64) as u32;
        // Every pass either takes `per_pass` samples of a ray or finishes it, except when a
        // ray passes over `points` lattice points without sampling; one pass per
        // `per_pass` samples plus a margin covers every ray.
        let passes = params.occupancy[3].div_ceil(per_pass) + 2;
        for pass in 0..passes {
            params.pass_info = [u32::from(pass == 0), per_pass, points, 0];
            ctx.queue.write_buffer(&self.uniform, 0, bytemuck::bytes_of(&params));
            let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("march") });
            {
                let mut cp = enc
                    .begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("march"), timestamp_writes: None });
                cp.set_pipeline(&self.march);
                cp.set_bind_group(0, &target.bind, &[]);
                cp.dispatch_workgroups(groups, 1, 1);
            }
            ctx.queue.submit([enc.finish()]);
        }
        let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("resolve") });
        {
            let mut cp =
                enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("resolve"), timestamp_writes: None });
            cp.set_pipeline(&self.resolve);
            cp.set_bind_group(0, &target.bind, &[]);
            cp.dispatch_workgroups(groups, 1, 1);
        }
        ctx.queue.submit([enc.finish()]);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Operation(format!("render dispatch: {e}")));
        }
        Ok(())
    }

    /// Renders `camera`'s view of `model` (already uploaded as `gpu`) and reads it back.
    pub fn render(
        &self,
        ctx: &GpuContext,
        model: &NerfModel,
        gpu: &GpuModel,
        camera: &Camera,
        opts: &RenderOptions,
    ) -> Result<RenderedView, GpuError> {
        let target = self.target(ctx, gpu, camera.width, camera.height)?;
        self.draw(ctx, model, gpu, &target, camera, opts)?;
        target.read(ctx)
    }
}

/// The buffers one view size renders into; the window's blit reads `rgba` directly.
pub struct FrameTarget {
    pub(crate) rgba: wgpu::Buffer,
    depth: wgpu::Buffer,
    _state: wgpu::Buffer,
    bind: wgpu::BindGroup,
    width: u32,
    height: u32,
}

impl FrameTarget {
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
