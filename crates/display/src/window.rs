//! The station window (winit 0.30): the GPU-rendered view of the model, shown by a
//! fullscreen-triangle blit (`shaders/blit.wgsl`) that reads the renderer's RGBA buffer,
//! stretched to the window. 512×512 by default as in the paper, resizable, optionally
//! borderless fullscreen; Escape or closing the window ends it. With `frames` it presents
//! that many frames and exits, saving the last presented surface as a PNG when
//! `screenshot` is set (the window test compares it with the headless render).
//!
//! The camera is live ([`CameraRig`]): a left-button drag or the arrow keys orbit the
//! view, the wheel, a touchpad pinch or +/− zoom it, R resets; [`Motion`] moves it by
//! itself each frame (a scripted visit, tests). A frame whose camera changed is rendered
//! through the [`RayCache`] with the [`GpuExecutor`]: only the jobs it plans are marched,
//! into the same image buffer the blit reads, so reused pixels keep their last values.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use selvedge_core::model::NerfModel;
use selvedge_core::render::RenderOptions;
use selvedge_core::rgba::RgbaImage;
use selvedge_types::camera::Camera;
use selvedge_types::{Clock, MonotonicClock};
use winit::application::ApplicationHandler;
use winit::event::{ElementState, KeyEvent, MouseButton, MouseScrollDelta, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::{Key, NamedKey};
use winit::window::{Fullscreen, Window, WindowId};

use crate::camera_rig::CameraRig;
use crate::gpu::{read_bytes, FrameTarget, GpuContext, GpuDeformation, GpuError, GpuExecutor, GpuModel, GpuRenderer};
use crate::ray_cache::{FrameCounts, RayCache, SceneChange};
use crate::shader_types::{validate_wgsl, BlitParams, BLIT_WGSL, BLIT_WGSL_PATH};
use selvedge_core::deform::DeformedSampler;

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
    /// How the camera moves by itself after each presented frame.
    pub motion: Motion,
}

/// A camera motion applied once per frame (a scripted visit; the window tests).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    /// Orbit about the vertical axis, degrees per frame.
    pub orbit_deg: f32,
    /// Zoom factor per frame (1: none).
    pub zoom: f32,
}

impl Motion {
    /// No motion.
    pub const NONE: Motion = Motion { orbit_deg: 0.0, zoom: 1.0 };

    fn moves(&self) -> bool {
        self.orbit_deg != 0.0 || self.zoom != 1.0
    }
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
            motion: Motion::NONE,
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
    /// Frames that were rendered (the camera had changed), and their render time (ray
    /// cache planning, marching and readback), mean and standard deviation in ms.
    pub rendered: u32,
    /// Mean and standard deviation of the render time, ms.
    pub render_ms: (f64, f64),
    /// Pixels reused, repaired and re-marched over all rendered frames.
    pub pixels: [u64; 3],
    /// The camera of the last presented frame (c2w rows, fx, fy, cx, cy).
    pub last_camera: Option<([[f32; 4]; 3], [f32; 4])>,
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

/// The live scene: the renderer, the cache and the camera.
struct Live<'a> {
    renderer: GpuRenderer,
    model: &'a NerfModel,
    gpu: GpuModel,
    /// The fabric's deformation, if one is shown.
    deformation: Option<GpuDeformation>,
    render: RenderOptions,
    cache: RayCache,
    rig: CameraRig,
    /// The camera changed since the last rendered frame.
    stale: bool,
    /// Cursor position while the left button is down.
    drag: Option<(f64, f64)>,
    cursor: (f64, f64),
    clock: MonotonicClock,
    render_ms: Vec<f64>,
    pixels: [u64; 3],
    last: Option<selvedge_types::camera::Camera>,
}

impl Live<'_> {
    /// Renders the rig's camera through the cache into `target` when it changed.
    fn render(&mut self, ctx: &GpuContext, target: &FrameTarget) -> Result<Option<FrameCounts>, GpuError> {
        if !self.stale {
            return Ok(None);
        }
        let (w, h) = target.size();
        let camera = self.rig.camera(w, h);
        let t0 = self.clock.now();
        let mut exec = GpuExecutor::new(ctx, &self.renderer, self.model, &self.gpu, target);
        exec.opts = self.render;
        exec.deformation = self.deformation.as_ref();
        let (_, counts) = self
            .cache
            .render_frame(&mut exec, &camera, &SceneChange::Unchanged)
            .map_err(|e| GpuError::Operation(format!("rendering a frame: {e}")))?;
        self.render_ms.push(self.clock.now().seconds_since(t0) * 1e3);
        self.pixels[0] += counts.reused as u64;
        self.pixels[1] += counts.repaired as u64;
        self.pixels[2] += (counts.remarched + counts.repair_fallbacks) as u64;
        // Pixels a repair made are refined on the next still frame: keep rendering until
        // the view has settled on the exact image.
        self.stale = self.cache.approximate_pixels() > 0;
        self.last = Some(camera);
        Ok(Some(counts))
    }

    fn orbit(&mut self, yaw: f32, pitch: f32) {
        self.rig.orbit(yaw, pitch);
        self.stale = true;
    }

    fn pinch(&mut self, factor: f32) {
        self.rig.pinch(factor);
        self.stale = true;
    }
}

struct App<'a> {
    ctx: &'a GpuContext,
    target: &'a FrameTarget,
    opts: &'a WindowOptions,
    live: Live<'a>,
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
        if self.surface.is_none() {
            return Ok(());
        }
        if let Some(c) = self.live.render(ctx, self.target)? {
            if let (Some(s), Some(ms)) = (self.surface.as_ref(), self.live.render_ms.last()) {
                s.window.set_title(&format!(
                    "{} — {ms:.0} ms ({} reused, {} repaired, {} re-marched)",
                    self.opts.title,
                    c.reused,
                    c.repaired,
                    c.remarched + c.repair_fallbacks
                ));
            }
        }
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
        s.encode_blit(&mut enc, &view);
        let last = self.opts.frames.is_some_and(|n| self.presented + 1 >= n);
        let shot = if last { self.opts.screenshot.clone() } else { None };
        let readback = match (&shot, s.copyable) {
            (Some(path), true) => Some((path.clone(), s.encode_copy(ctx, &mut enc, &frame.texture))),
            _ => None,
        };
        ctx.queue.submit([enc.finish()]);
        s.window.pre_present_notify();
        ctx.queue.present(frame);
        self.presented += 1;
        let format = format!("{:?}", s.config.format);
        let bgra = matches!(s.config.format, wgpu::TextureFormat::Bgra8Unorm | wgpu::TextureFormat::Bgra8UnormSrgb);
        let saved = match (readback, shot) {
            (Some((path, copy)), _) => {
                save_copy(ctx, &copy, bgra, &path)?;
                Some((path, true))
            }
            (None, Some(path)) => {
                // The surface cannot be copied: save the image that was blitted instead.
                save_blitted(ctx, self.target, bg, &path)?;
                Some((path, false))
            }
            (None, None) => None,
        };
        if last {
            self.report = Some(self.summary(format, saved));
            event_loop.exit();
            return Ok(());
        }
        let motion = self.opts.motion;
        if motion.moves() {
            self.live.orbit(motion.orbit_deg.to_radians(), 0.0);
            self.live.pinch(motion.zoom);
        }
        // Keep presenting while the view moves or a frame count is to be reached;
        // otherwise wait for input.
        if self.live.stale || self.opts.frames.is_some() {
            s.window.request_redraw();
        }
        Ok(())
    }

    fn summary(&self, format: String, screenshot: Option<(PathBuf, bool)>) -> WindowReport {
        let ms = &self.live.render_ms;
        let n = ms.len().max(1) as f64;
        let mean = ms.iter().sum::<f64>() / n;
        let std = (ms.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
        WindowReport {
            frames: self.presented,
            format,
            screenshot,
            rendered: ms.len() as u32,
            render_ms: (mean, std),
            pixels: self.live.pixels,
            last_camera: self.live.last.map(|c| (c.c2w, [c.fx, c.fy, c.cx, c.cy])),
        }
    }

    /// Camera input: drag to orbit, wheel / pinch / +− to zoom, arrows, R to reset.
    fn input(&mut self, event: &WindowEvent) {
        let live = &mut self.live;
        match event {
            WindowEvent::MouseInput { state, button: MouseButton::Left, .. } => {
                live.drag = (*state == ElementState::Pressed).then_some(live.cursor);
            }
            // A release the window never sees must not leave a drag going.
            WindowEvent::Focused(false) | WindowEvent::CursorLeft { .. } => live.drag = None,
            WindowEvent::CursorMoved { position, .. } => {
                live.cursor = (position.x, position.y);
                if let Some((x0, y0)) = live.drag {
                    let (dx, dy) = (position.x - x0, position.y - y0);
                    live.drag = Some(live.cursor);
                    live.orbit(-(dx as f32) * DRAG_RADIANS_PER_PX, -(dy as f32) * DRAG_RADIANS_PER_PX);
                }
            }
            WindowEvent::MouseWheel { delta, .. } => {
                let lines = match delta {
                    MouseScrollDelta::LineDelta(_, y) => *y,
                    MouseScrollDelta::PixelDelta(p) => p.y as f32 / 40.0,
                };
                live.pinch(ZOOM_PER_STEP.powf(lines));
            }
            WindowEvent::PinchGesture { delta, .. } => live.pinch(1.0 + *delta as f32),
            WindowEvent::KeyboardInput {
                event: KeyEvent { logical_key, state: ElementState::Pressed, .. }, ..
            } => {
                let step = KEY_ORBIT_DEG.to_radians();
                match logical_key {
                    Key::Named(NamedKey::ArrowLeft) => live.orbit(step, 0.0),
                    Key::Named(NamedKey::ArrowRight) => live.orbit(-step, 0.0),
                    Key::Named(NamedKey::ArrowUp) => live.orbit(0.0, step),
                    Key::Named(NamedKey::ArrowDown) => live.orbit(0.0, -step),
                    Key::Character(c) if c == "+" || c == "=" => live.pinch(ZOOM_PER_STEP),
                    Key::Character(c) if c == "-" => live.pinch(1.0 / ZOOM_PER_STEP),
                    Key::Character(c) if c.eq_ignore_ascii_case("r") => {
                        live.rig.reset();
                        live.stale = true;
                    }
                    _ => {}
                }
            }
            _ => {}
        }
        if live.stale {
            if let Some(s) = &self.surface {
                s.window.request_redraw();
            }
        }
    }
}

/// Orbit per pixel of drag, radians.
const DRAG_RADIANS_PER_PX: f32 = 0.005;
/// Orbit per arrow-key press, degrees.
const KEY_ORBIT_DEG: f32 = 2.0;
/// Zoom per wheel line or +/− press.
const ZOOM_PER_STEP: f32 = 1.1;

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
            other => self.input(&other),
        }
    }
}

/// Shows `camera`'s view of `model`, rendered on the GPU, in a window until it is closed
/// (or for `opts.frames` frames), the camera live (see the module docs); deformed as
/// `deformed` says (a `DeformedSampler` of the same model) when given. Needs a display
/// (X11: `DISPLAY`).
pub fn show(
    ctx: &GpuContext,
    model: &NerfModel,
    camera: &Camera,
    render: &RenderOptions,
    opts: &WindowOptions,
    deformed: Option<&DeformedSampler<'_>>,
) -> Result<WindowReport, GpuError> {
    let renderer = GpuRenderer::new(ctx)?;
    let gpu = GpuModel::upload(ctx, model)?;
    let deformation = deformed.map(|s| GpuDeformation::upload(ctx, s)).transpose()?;
    let target = renderer.target(ctx, camera.width, camera.height)?;
    let rig = CameraRig::about(*camera, model.aabb.center());
    let live = Live {
        renderer,
        model,
        gpu,
        deformation,
        render: *render,
        cache: RayCache::new(camera.width, camera.height),
        rig,
        stale: true,
        drag: None,
        cursor: (0.0, 0.0),
        clock: MonotonicClock::new(),
        render_ms: Vec::new(),
        pixels: [0; 3],
        last: None,
    };
    let event_loop = EventLoop::new().map_err(|e| {
        GpuError::Operation(format!("no display for the window ({e}); run under X11 (DISPLAY set), e.g. xvfb-run"))
    })?;
    event_loop.set_control_flow(ControlFlow::Wait);
    let mut app = App { ctx, target: &target, opts, live, surface: None, presented: 0, report: None, error: None };
    event_loop.run_app(&mut app).map_err(|e| GpuError::Operation(format!("window event loop: {e}")))?;
    if let Some(e) = app.error {
        return Err(e);
    }
    match app.report.take() {
        Some(r) => Ok(r),
        None => Ok(app.summary(String::new(), None)),
    }
}

/// A copy of the presented surface on its way to the host: the buffer, its padded row
/// length and the image size.
struct SurfaceCopy {
    buf: wgpu::Buffer,
    row: u32,
    width: u32,
    height: u32,
}

impl Surface {
    /// The blit of the renderer's buffer onto the surface texture `view`.
    fn encode_blit(&self, enc: &mut wgpu::CommandEncoder, view: &wgpu::TextureView) {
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
    fn encode_copy(&self, ctx: &GpuContext, enc: &mut wgpu::CommandEncoder, texture: &wgpu::Texture) -> SurfaceCopy {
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

/// Saves the surface copy as an opaque PNG (BGRA surfaces swizzled to RGBA).
fn save_copy(ctx: &GpuContext, copy: &SurfaceCopy, bgra: bool, path: &Path) -> Result<(), GpuError> {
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
fn save_blitted(ctx: &GpuContext, target: &FrameTarget, bg: [f32; 3], path: &Path) -> Result<(), GpuError> {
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
