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
//! [`show_surface`] shows the baked surface instead: each changed frame drawn whole by
//! the surface pipeline and copied into that buffer.

use std::path::PathBuf;
use std::sync::Arc;

use selvedge_core::model::NerfModel;
use selvedge_core::render::RenderOptions;
use selvedge_types::camera::Camera;
use selvedge_types::{Clock, MonotonicClock};
use winit::application::ApplicationHandler;
use winit::event::{ElementState, KeyEvent, MouseButton, MouseScrollDelta, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::{Key, NamedKey};
use winit::window::{Fullscreen, Window, WindowId};

use crate::camera_rig::CameraRig;
use crate::gpu::{
    FrameTarget, GpuBakedSheet, GpuContext, GpuDeformation, GpuError, GpuExecutor, GpuModel, GpuRenderer,
    GpuSurfaceRenderer, SurfaceTarget,
};
use crate::ray_cache::{FrameCounts, RayCache, SceneChange};
use crate::shader_types::BlitParams;
use selvedge_core::deform::{DeformedSampler, SheetDeformation};
use selvedge_surface::BakedSheet;

pub mod frames;
mod surface;

use surface::{save_blitted, save_copy, Surface};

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

/// What the window draws: the NeRF through the ray cache, or the baked surface.
enum Drawn<'a> {
    Nerf {
        renderer: Box<GpuRenderer>,
        model: &'a NerfModel,
        gpu: GpuModel,
        /// The fabric's deformation, if one is shown.
        deformation: Option<GpuDeformation>,
        render: RenderOptions,
        cache: Box<RayCache>,
    },
    Surface {
        renderer: Box<GpuSurfaceRenderer>,
        sheet: Box<GpuBakedSheet>,
        deformation: GpuDeformation,
        target: SurfaceTarget,
    },
}

/// The live scene: what is drawn and the camera.
struct Live<'a> {
    drawn: Drawn<'a>,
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
    /// Renders the rig's camera into `target` when it changed (the NeRF through the
    /// cache; the surface whole, copied into the image the blit reads).
    fn render(&mut self, ctx: &GpuContext, target: &FrameTarget) -> Result<Option<FrameCounts>, GpuError> {
        if !self.stale {
            return Ok(None);
        }
        let (w, h) = target.size();
        let camera = self.rig.camera(w, h);
        let t0 = self.clock.now();
        let counts = match &mut self.drawn {
            Drawn::Nerf { renderer, model, gpu, deformation, render, cache } => {
                let mut exec = GpuExecutor::new(ctx, renderer, model, gpu, target);
                exec.opts = *render;
                exec.deformation = deformation.as_ref();
                let (_, counts) = cache
                    .render_frame(&mut exec, &camera, &SceneChange::Unchanged)
                    .map_err(|e| GpuError::Operation(format!("rendering a frame: {e}")))?;
                // Pixels a repair made are refined on the next still frame: keep
                // rendering until the view has settled on the exact image.
                self.stale = cache.approximate_pixels() > 0;
                counts
            }
            Drawn::Surface { renderer, sheet, deformation, target: drawn } => {
                renderer.draw(ctx, sheet, deformation, drawn, &camera)?;
                drawn.copy_colour(ctx, &target.rgba)?;
                self.stale = false;
                FrameCounts { remarched: (w * h) as usize, ..FrameCounts::default() }
            }
        };
        self.render_ms.push(self.clock.now().seconds_since(t0) * 1e3);
        self.pixels[0] += counts.reused as u64;
        self.pixels[1] += counts.repaired as u64;
        self.pixels[2] += (counts.remarched + counts.repair_fallbacks) as u64;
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
        Surface::new(self.ctx, window, &self.target.rgba)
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
    let cache = Box::new(RayCache::new(camera.width, camera.height));
    let drawn = Drawn::Nerf { renderer: Box::new(renderer), model, gpu, deformation, render: *render, cache };
    run_window(ctx, drawn, rig, &target, opts)
}

/// Shows `camera`'s view of the baked `sheet` (deformed by `map`, a deformation of its
/// rest sheet, when given), drawn by the surface pipeline, in a window as [`show`] does.
/// The image width must be a multiple of 16 (the texture → image copy's row alignment).
pub fn show_surface(
    ctx: &GpuContext,
    sheet: &BakedSheet,
    map: Option<&SheetDeformation<'_>>,
    camera: &Camera,
    opts: &WindowOptions,
) -> Result<WindowReport, GpuError> {
    if !camera.width.is_multiple_of(16) {
        return Err(GpuError::Operation(format!(
            "a {}-pixel-wide view: the surface window needs a width that is a multiple of 16",
            camera.width
        )));
    }
    let renderer = GpuSurfaceRenderer::new(ctx)?;
    let field = map.map(|m| [m.displacement().nx(), m.displacement().ny()]);
    let uploaded = GpuBakedSheet::upload(ctx, sheet, &selvedge_surface::MeshLayout::for_sheet(sheet, field))?;
    let deformation = GpuDeformation::of_sheet(ctx, &sheet.rest, map)?;
    let drawn_target = renderer.target(ctx, camera.width, camera.height)?;
    let target = FrameTarget::image(ctx, camera.width, camera.height)?;
    let s = sheet.rest.sheet();
    let centre = sheet.rest.world_from_material(0.5 * s.width_m, 0.5 * s.height_m, 0.0).as_vec3();
    let rig = CameraRig::about(*camera, centre);
    let drawn =
        Drawn::Surface { renderer: Box::new(renderer), sheet: Box::new(uploaded), deformation, target: drawn_target };
    run_window(ctx, drawn, rig, &target, opts)
}

/// The event loop over `drawn`, presenting `target`'s image.
fn run_window(
    ctx: &GpuContext,
    drawn: Drawn<'_>,
    rig: CameraRig,
    target: &FrameTarget,
    opts: &WindowOptions,
) -> Result<WindowReport, GpuError> {
    let live = Live {
        drawn,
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
    let mut app = App { ctx, target, opts, live, surface: None, presented: 0, report: None, error: None };
    event_loop.run_app(&mut app).map_err(|e| GpuError::Operation(format!("window event loop: {e}")))?;
    if let Some(e) = app.error {
        return Err(e);
    }
    match app.report.take() {
        Some(r) => Ok(r),
        None => Ok(app.summary(String::new(), None)),
    }
}
