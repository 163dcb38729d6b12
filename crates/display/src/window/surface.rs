//! The window's surface: its configuration, and the blit pipeline (`shaders/blit.wgsl`)
//! that draws the renderer's RGBA buffer onto it, next to its one use; the presented
//! frame copied back for a screenshot.

use std::path::Path;
use std::sync::Arc;

use selvedge_core::rgba::RgbaImage;
use winit::window::Window;

use crate::gpu::{read_bytes, FrameTarget, GpuContext, GpuError};
use crate::shader_types::{validate_wgsl, BlitParams, BLIT_WGSL, BLIT_WGSL_PATH};

/// The window and what draws onto it.
pub(super) struct Surface {
    pub(super) window: Arc<Window>,
    pub(super) surface: wgpu::Surface<'static>,
    pub(super) config: wgpu::SurfaceConfiguration,
    pipeline: wgpu::RenderPipeline,
    bind: wgpu::BindGroup,
    pub(super) params: wgpu::Buffer,
    /// The surface can be copied from (a screenshot of what was presented).
    pub(super) copyable: bool,
}

/// The blit's pipeline, its bind group and its uniform.
struct Blit {
    pipeline: wgpu::RenderPipeline,
    bind: wgpu::BindGroup,
    params: wgpu::Buffer,
}

impl Surface {
    /// A surface on `window`, configured for the adapter, blitting `rgba` (the renderer's
    /// image buffer).
    pub(super) fn new(ctx: &GpuContext, window: Arc<Window>, rgba: &wgpu::Buffer) -> Result<Self, GpuError> {
        let (surface, config, copyable) = configure(ctx, &window)?;
        let Blit { pipeline, bind, params } = blit(ctx, config.format, rgba)?;
        Ok(Surface { window, surface, config, pipeline, bind, params, copyable })
    }

    /// The blit of the renderer's buffer onto the surface texture `view`.
    pub(super) fn encode_blit(&self, enc: &mut wgpu::CommandEncoder, view: &wgpu::TextureView) {
        let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("blit"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations { load: wgpu::LoadOp::Clear(wgpu::Color::BLACK), store: wgpu::StoreOp::Store },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &self.bind, &[]);
        pass.draw(0..3, 0..1);
    }

    /// A copy of the presented `texture` into a mappable buffer (rows padded to 256 bytes).
    pub(super) fn encode_copy(
        &self,
        ctx: &GpuContext,
        enc: &mut wgpu::CommandEncoder,
        texture: &wgpu::Texture,
    ) -> SurfaceCopy {
        let (width, height) = (self.config.width, self.config.height);
        let row = (width * 4).div_ceil(256) * 256;
        let buf = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("screenshot"),
            size: row as u64 * height as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        enc.copy_texture_to_buffer(
            texture.as_image_copy(),
            wgpu::TexelCopyBufferInfo {
                buffer: &buf,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(row),
                    rows_per_image: Some(height),
                },
            },
            wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
        );
        SurfaceCopy { buf, row, width, height }
    }
}

/// A copy of the presented surface on its way to the host: the buffer, its padded row
/// length and the image size.
pub(super) struct SurfaceCopy {
    buf: wgpu::Buffer,
    row: u32,
    width: u32,
    height: u32,
}

/// Saves the surface copy as an opaque PNG (BGRA surfaces swizzled to RGBA).
pub(super) fn save_copy(ctx: &GpuContext, copy: &SurfaceCopy, bgra: bool, path: &Path) -> Result<(), GpuError> {
    let data = read_bytes(ctx, &copy.buf)?;
    let (w, h, row) = (copy.width, copy.height, copy.row as usize);
    let mut px = Vec::with_capacity((w * h * 4) as usize);
    for y in 0..h as usize {
        for p in data[y * row..y * row + w as usize * 4].chunks_exact(4) {
            if bgra {
                px.extend_from_slice(&[p[2], p[1], p[0], 255]);
            } else {
                px.extend_from_slice(&[p[0], p[1], p[2], 255]);
            }
        }
    }
    RgbaImage { width: w, height: h, data: px }
        .save_png(path)
        .map_err(|e| GpuError::Operation(format!("{}: {e}", path.display())))
}

/// Saves the renderer's buffer, composited on `bg`, as the blit showed it.
pub(super) fn save_blitted(ctx: &GpuContext, target: &FrameTarget, bg: [f32; 3], path: &Path) -> Result<(), GpuError> {
    let v = target.read(ctx)?;
    let img: Vec<f32> = v
        .rgba
        .chunks_exact(4)
        .flat_map(|p| [0, 1, 2].map(|c| p[c] * p[3] + bg[c] * (1.0 - p[3])).into_iter().chain([1.0]))
        .collect();
    RgbaImage::from_rgba_f32(v.width, v.height, &img)
        .and_then(|i| i.save_png(path))
        .map_err(|e| GpuError::Operation(format!("{}: {e}", path.display())))
}

/// Creates and configures the surface of `window`: a non-sRGB format, copyable where the
/// adapter allows (for screenshots), no vsync where offered.
fn configure(
    ctx: &GpuContext,
    window: &Arc<Window>,
) -> Result<(wgpu::Surface<'static>, wgpu::SurfaceConfiguration, bool), GpuError> {
    let surface = ctx
        .instance
        .create_surface(window.clone())
        .map_err(|e| GpuError::Operation(format!("creating the window surface: {e}")))?;
    let caps = surface.get_capabilities(&ctx.adapter);
    // A non-sRGB format, so the stored (sRGB-encoded) values reach the screen as they are.
    let format = caps
        .formats
        .iter()
        .copied()
        .find(|f| !f.is_srgb())
        .or_else(|| caps.formats.first().copied())
        .ok_or_else(|| GpuError::Operation("the window surface offers no format".into()))?;
    let copyable = caps.usages.contains(wgpu::TextureUsages::COPY_SRC);
    let size = window.inner_size();
    let config = wgpu::SurfaceConfiguration {
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT
            | if copyable { wgpu::TextureUsages::COPY_SRC } else { wgpu::TextureUsages::empty() },
        format,
        width: size.width.max(1),
        height: size.height.max(1),
        present_mode: if caps.present_modes.contains(&wgpu::PresentMode::AutoNoVsync) {
            wgpu::PresentMode::AutoNoVsync
        } else {
            wgpu::PresentMode::Fifo
        },
        desired_maximum_frame_latency: 2,
        alpha_mode: caps.alpha_modes.first().copied().unwrap_or(wgpu::CompositeAlphaMode::Auto),
        view_formats: vec![],
        ..surface
            .get_default_config(&ctx.adapter, size.width.max(1), size.height.max(1))
            .ok_or_else(|| GpuError::Operation("the window surface is not supported by the adapter".into()))?
    };
    surface.configure(&ctx.device, &config);
    Ok((surface, config, copyable))
}

/// The fullscreen-triangle blit of `rgba` onto a surface of `format`.
fn blit(ctx: &GpuContext, format: wgpu::TextureFormat, rgba: &wgpu::Buffer) -> Result<Blit, GpuError> {
    let device = &ctx.device;
    validate_wgsl(BLIT_WGSL, BLIT_WGSL_PATH).map_err(GpuError::Operation)?;
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(BLIT_WGSL_PATH),
        source: wgpu::ShaderSource::Wgsl(BLIT_WGSL.into()),
    });
    let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("blit"),
        entries: &[
            wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            },
            wgpu::BindGroupLayoutEntry {
                binding: 1,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Storage { read_only: true },
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            },
        ],
    });
    let params = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("blit params"),
        size: std::mem::size_of::<BlitParams>() as u64,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("blit"),
        layout: &layout,
        entries: &[
            wgpu::BindGroupEntry { binding: 0, resource: params.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 1, resource: rgba.as_entire_binding() },
        ],
    });
    let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("blit"),
        bind_group_layouts: &[Some(&layout)],
        immediate_size: 0,
    });
    let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("blit"),
        layout: Some(&pipeline_layout),
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("vs"),
            compilation_options: Default::default(),
            buffers: &[],
        },
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some("fs"),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState { format, blend: None, write_mask: wgpu::ColorWrites::ALL })],
        }),
        primitive: wgpu::PrimitiveState::default(),
        depth_stencil: None,
        multisample: wgpu::MultisampleState::default(),
        multiview_mask: None,
        cache: None,
    });
    Ok(Blit { pipeline, bind, params })
}
