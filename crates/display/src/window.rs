//! The station window (winit 0.30): the GPU-rendered view of the model, shown by a
//! fullscreen-triangle blit (`shaders/blit.wgsl`) that reads the renderer's RGBA buffer,
//! stretched to the window. 512×512 by default as in the paper, resizable, optionally
//! borderless fullscreen; Escape or closing the window ends it. With `frames` it presents
//! that many frames and exits, saving the last presented surface as a PNG when
//! `screenshot` is set (the window test compares it with the headless render).

use std::path::PathBuf;
use std::sync::Arc;

use selvedge_core::camera::Camera;
use selvedge_core::model::NerfModel;
use selvedge_core::render::RenderOptions;
use selvedge_core::rgba::RgbaImage;
use winit::application::ApplicationHandler;
use winit::event::{ElementState, KeyEvent, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::{Key, NamedKey};
use winit::window::{Fullscreen, Window, WindowId};

use crate::gpu::{read_bytes, FrameTarget, GpuContext, GpuError, GpuModel, GpuRenderer};
use crate::shader_types::{validate_wgsl, BlitParams, BLIT_WGSL, BLIT_WGSL_PATH};

/// How the window is shown.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowOptions {
    /// Initial inner size in pixels.
    pub size: [u32; 2],
    /// Borderless fullscreen on the current monitor.
    pub fullscreen: bool,
    /// Present this many frames, then close (tests, screenshots); `None` runs until closed.
    pub frames: Option<u32>,
    /// Save the last presented frame here (PNG).
    pub screenshot: Option<PathBuf>,
    /// Background behind the fabric.
    pub background: [f32; 3],
    /// Window title.
    pub title: String,
}

impl Default for WindowOptions {
    /// 512×512 (the paper's), windowed, white background.
    fn default() -> Self {
        Self {
            size: [512, 512],
            fullscreen: false,
            frames: None,
            screenshot: None,
            background: [1.0; 3],
            title: "Selvedge".into(),
        }
    }
}

/// What a window run did.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct WindowReport {
    /// Frames presented.
    pub frames: u32,
    /// The surface's pixel format.
    pub format: String,
    /// Where the screenshot went, and whether it was read from the presented surface
    /// (`true`) or, where the surface cannot be copied, from the image that was blitted.
    pub screenshot: Option<(PathBuf, bool)>,
}

struct Surface {
    window: Arc<Window>,
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    pipeline: wgpu::RenderPipeline,
    bind: wgpu::BindGroup,
    params: wgpu::Buffer,
    copyable: bool,
}

struct App<'a> {
    ctx: &'a GpuContext,
    target: &'a FrameTarget,
    opts: &'a WindowOptions,
    surface: Option<Surface>,
    presented: u32,
    report: Option<WindowReport>,
    error: Option<GpuError>,
}

impl App<'_> {
    fn fail(&mut self, event_loop: &ActiveEventLoop, e: GpuError) {
        self.error = Some(e);
        event_loop.exit();
    }

    fn open(&mut self, event_loop: &ActiveEventLoop) -> Result<Surface, GpuError> {
        let mut attrs = Window::default_attributes()
            .with_title(self.opts.title.clone())
            .with_inner_size(winit::dpi::PhysicalSize::new(self.opts.size[0], self.opts.size[1]))
            .with_resizable(true);
        if self.opts.fullscreen {
            attrs = attrs.with_fullscreen(Some(Fullscreen::Borderless(None)));
        }
        let window = Arc::new(
            event_loop.create_window(attrs).map_err(|e| GpuError::Operation(format!("creating the window: {e}")))?,
        );
        let ctx = self.ctx;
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
        validate_wgsl(BLIT_WGSL, BLIT_WGSL_PATH).map_err(GpuError::Operation)?;
        let device = &ctx.device;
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
                wgpu::BindGroupEntry { binding: 1, resource: self.target.rgba.as_entire_binding() },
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
        Ok(Surface { window, surface, config, pipeline, bind, params, copyable })
    }

    fn redraw(&mut self, event_loop: &ActiveEventLoop) -> Result<(), GpuError> {
        let ctx = self.ctx;
        let Some(s) = self.surface.as_mut() else { return Ok(()) };
        let frame = match s.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(f) | wgpu::CurrentSurfaceTexture::Suboptimal(f) => f,
            wgpu::CurrentSurfaceTexture::Timeout | wgpu::CurrentSurfaceTexture::Occluded => {
                s.window.request_redraw();
                return Ok(());
            }
            wgpu::CurrentSurfaceTexture::Outdated | wgpu::CurrentSurfaceTexture::Lost => {
                s.surface.configure(&ctx.device, &s.config);
                s.window.request_redraw();
                return Ok(());
            }
            other => return Err(GpuError::Operation(format!("window surface: {other:?}"))),
        };
        let (iw, ih) = self.target.size();
        let bg = self.opts.background;
        let params =
            BlitParams { size: [iw, ih, s.config.width, s.config.height], background: [bg[0], bg[1], bg[2], 0.0] };
        ctx.queue.write_buffer(&s.params, 0, bytemuck::bytes_of(&params));
        let view = frame.texture.create_view(&wgpu::TextureViewDescriptor::default());
        let mut enc = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("blit") });
        {
            let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("blit"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&s.pipeline);
            pass.set_bind_group(0, &s.bind, &[]);
            pass.draw(0..3, 0..1);
        }
        let last = self.opts.frames.is_some_and(|n| self.presented + 1 >= n);
        let shot = if last { self.opts.screenshot.clone() } else { None };
        let mut readback = None;
        if let (Some(path), true) = (&shot, s.copyable) {
            let (w, h) = (s.config.width, s.config.height);
            let row = (w * 4).div_ceil(256) * 256;
            let buf = ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("screenshot"),
                size: row as u64 * h as u64,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            enc.copy_texture_to_buffer(
                frame.texture.as_image_copy(),
                wgpu::TexelCopyBufferInfo {
                    buffer: &buf,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(row),
                        rows_per_image: Some(h),
                    },
                },
                wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
            );
            readback = Some((path.clone(), buf, row, w, h));
        }
        ctx.queue.submit([enc.finish()]);
        s.window.pre_present_notify();
        ctx.queue.present(frame);
        self.presented += 1;
        let format = format!("{:?}", s.config.format);
        let bgra = matches!(s.config.format, wgpu::TextureFormat::Bgra8Unorm | wgpu::TextureFormat::Bgra8UnormSrgb);
        let mut saved = None;
        if let Some((path, buf, row, w, h)) = readback {
            let data = read_bytes(ctx, &buf)?;
            let mut px = Vec::with_capacity((w * h * 4) as usize);
            for y in 0..h as usize {
                let line = &data[y * row as usize..y * row as usize + w as usize * 4];
                for p in line.chunks_exact(4) {
                    if bgra {
                        px.extend_from_slice(&[p[2], p[1], p[0], 255]);
                    } else {
                        px.extend_from_slice(&[p[0], p[1], p[2], 255]);
                    }
                }
            }
            RgbaImage { width: w, height: h, data: px }
                .save_png(&path)
                .map_err(|e| GpuError::Operation(format!("{}: {e}", path.display())))?;
            saved = Some((path, true));
        } else if let Some(path) = shot {
            // The surface cannot be copied: save the image that was blitted instead.
            let v = self.target.read(ctx)?;
            let img: Vec<f32> = v
                .rgba
                .chunks_exact(4)
                .flat_map(|p| [0, 1, 2].map(|c| p[c] * p[3] + bg[c] * (1.0 - p[3])).into_iter().chain([1.0]))
                .collect();
            RgbaImage::from_rgba_f32(v.width, v.height, &img)
                .and_then(|i| i.save_png(&path))
                .map_err(|e| GpuError::Operation(format!("{}: {e}", path.display())))?;
            saved = Some((path, false));
        }
        if last {
            self.report = Some(WindowReport { frames: self.presented, format, screenshot: saved });
            event_loop.exit();
        } else {
            s.window.request_redraw();
        }
        Ok(())
    }
}

impl ApplicationHandler for App<'_> {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.surface.is_none() {
            match self.open(event_loop) {
                Ok(s) => {
                    s.window.request_redraw();
                    self.surface = Some(s);
                }
                Err(e) => self.fail(event_loop, e),
            }
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        match event {
            WindowEvent::CloseRequested => event_loop.exit(),
            WindowEvent::KeyboardInput {
                event: KeyEvent { logical_key: Key::Named(NamedKey::Escape), state: ElementState::Pressed, .. },
                ..
            } => event_loop.exit(),
            WindowEvent::Resized(size) => {
                if let Some(s) = self.surface.as_mut() {
                    s.config.width = size.width.max(1);
                    s.config.height = size.height.max(1);
                    s.surface.configure(&self.ctx.device, &s.config);
                    s.window.request_redraw();
                }
            }
            WindowEvent::RedrawRequested => {
                if let Err(e) = self.redraw(event_loop) {
                    self.fail(event_loop, e);
                }
            }
            _ => {}
        }
    }
}

/// Renders `camera`'s view of `model` on the GPU and shows it in a window until it is
/// closed (or for `opts.frames` frames). Needs a display (X11: `DISPLAY`).
pub fn show(
    ctx: &GpuContext,
    model: &NerfModel,
    camera: &Camera,
    render: &RenderOptions,
    opts: &WindowOptions,
) -> Result<WindowReport, GpuError> {
    let renderer = GpuRenderer::new(ctx)?;
    let gpu = GpuModel::upload(ctx, model)?;
    let target = renderer.target(ctx, camera.width, camera.height)?;
    renderer.draw(ctx, model, &gpu, &target, camera, render)?;
    ctx.wait()?;
    let event_loop = EventLoop::new().map_err(|e| {
        GpuError::Operation(format!("no display for the window ({e}); run under X11 (DISPLAY set), e.g. xvfb-run"))
    })?;
    event_loop.set_control_flow(ControlFlow::Wait);
    let mut app = App { ctx, target: &target, opts, surface: None, presented: 0, report: None, error: None };
    event_loop.run_app(&mut app).map_err(|e| GpuError::Operation(format!("window event loop: {e}")))?;
    if let Some(e) = app.error {
        return Err(e);
    }
    Ok(app.report.unwrap_or(WindowReport { frames: app.presented, format: String::new(), screenshot: None }))
}
