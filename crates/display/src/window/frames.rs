//! The station window for frames made elsewhere: a producer thread (the station's loop)
//! sends finished RGBA8 frames through a [`FrameSender`], which wakes the event loop; each
//! frame is uploaded into the blit's buffer and presented, stretched to the window
//! (`shaders/blit.wgsl`, the same blit as the model viewer). Closing the window or
//! Escape sets the caller's `closed` flag, so the producer stops; when the producer
//! returns, the window closes.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use selvedge_core::rgba::RgbaImage;
use winit::application::ApplicationHandler;
use winit::event::{ElementState, KeyEvent, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop, EventLoopProxy};
use winit::keyboard::{Key, NamedKey};
use winit::window::{Fullscreen, Window, WindowId};

use super::surface::Surface;
use crate::gpu::{GpuContext, GpuError};
use crate::shader_types::BlitParams;

/// How the frame window is shown.
#[derive(Debug, Clone)]
pub struct FrameWindowOptions {
    /// Initial inner size in pixels.
    pub size: [u32; 2],
    /// Borderless fullscreen on the current monitor.
    pub fullscreen: bool,
    /// Window title.
    pub title: String,
    /// Set when the visitor closes the window (the producer should stop).
    pub closed: Arc<AtomicBool>,
}

/// What a frame window did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct FrameWindowReport {
    /// Frames the producer sent.
    pub received: u64,
    /// Frames presented (a frame that arrives before the last was drawn replaces it).
    pub presented: u64,
    /// Whether the window was closed before the producer finished.
    pub closed_early: bool,
}

enum Shown {
    Frame(RgbaImage),
    Done,
}

/// Sends frames to the window from the producer's thread.
pub struct FrameSender {
    proxy: EventLoopProxy<Shown>,
}

impl FrameSender {
    /// Queues `frame` for presenting; `false` once the window is gone.
    pub fn send(&self, frame: RgbaImage) -> bool {
        self.proxy.send_event(Shown::Frame(frame)).is_ok()
    }
}

struct App<'a> {
    ctx: &'a GpuContext,
    opts: &'a FrameWindowOptions,
    surface: Option<Surface>,
    /// The blit's image buffer and its capacity in pixels.
    buffer: Option<(wgpu::Buffer, u64)>,
    pending: Option<RgbaImage>,
    shown: Option<(u32, u32)>,
    report: FrameWindowReport,
    error: Option<GpuError>,
}

impl App<'_> {
    fn open(&mut self, event_loop: &ActiveEventLoop) -> Result<(), GpuError> {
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
        let pixels = u64::from(self.opts.size[0].max(1)) * u64::from(self.opts.size[1].max(1));
        let buffer = image_buffer(self.ctx, pixels);
        self.surface = Some(Surface::new(self.ctx, window, &buffer)?);
        self.buffer = Some((buffer, pixels));
        Ok(())
    }

    /// Uploads the pending frame (a larger one gets a larger buffer and a new blit).
    fn upload(&mut self) -> Result<(), GpuError> {
        let Some(frame) = self.pending.take() else { return Ok(()) };
        let pixels = u64::from(frame.width) * u64::from(frame.height);
        if pixels == 0 || frame.data.len() as u64 != pixels * 4 {
            return Ok(());
        }
        if self.buffer.as_ref().is_none_or(|(_, cap)| *cap < pixels) {
            let Some(s) = self.surface.take() else { return Ok(()) };
            let buffer = image_buffer(self.ctx, pixels);
            self.surface = Some(Surface::new(self.ctx, s.window.clone(), &buffer)?);
            self.buffer = Some((buffer, pixels));
        }
        let Some((buffer, _)) = &self.buffer else { return Ok(()) };
        let texels: Vec<f32> = frame.data.iter().map(|&b| f32::from(b) / 255.0).collect();
        self.ctx.queue.write_buffer(buffer, 0, bytemuck::cast_slice(&texels));
        self.shown = Some((frame.width, frame.height));
        Ok(())
    }

    fn redraw(&mut self) -> Result<(), GpuError> {
        self.upload()?;
        let (Some(s), Some((iw, ih))) = (self.surface.as_mut(), self.shown) else { return Ok(()) };
        let frame = match s.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(f) | wgpu::CurrentSurfaceTexture::Suboptimal(f) => f,
            wgpu::CurrentSurfaceTexture::Timeout | wgpu::CurrentSurfaceTexture::Occluded => return Ok(()),
            wgpu::CurrentSurfaceTexture::Outdated | wgpu::CurrentSurfaceTexture::Lost => {
                s.surface.configure(&self.ctx.device, &s.config);
                s.window.request_redraw();
                return Ok(());
            }
            other => return Err(GpuError::Operation(format!("window surface: {other:?}"))),
        };
        let params = BlitParams { size: [iw, ih, s.config.width, s.config.height], background: [0.0; 4] };
        self.ctx.queue.write_buffer(&s.params, 0, bytemuck::bytes_of(&params));
        let view = frame.texture.create_view(&wgpu::TextureViewDescriptor::default());
        let mut enc = self.ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("blit") });
        s.encode_blit(&mut enc, &view);
        self.ctx.queue.submit([enc.finish()]);
        s.window.pre_present_notify();
        self.ctx.queue.present(frame);
        self.report.presented += 1;
        Ok(())
    }

    fn close(&mut self, event_loop: &ActiveEventLoop) {
        self.report.closed_early = true;
        self.opts.closed.store(true, Ordering::Release);
        event_loop.exit();
    }
}

/// A storage buffer of `pixels` straight-alpha RGBA floats (what the blit reads).
fn image_buffer(ctx: &GpuContext, pixels: u64) -> wgpu::Buffer {
    ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("station frame"),
        size: pixels * 16,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

impl ApplicationHandler<Shown> for App<'_> {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.surface.is_none() {
            if let Err(e) = self.open(event_loop) {
                self.error = Some(e);
                event_loop.exit();
            }
        }
    }

    fn user_event(&mut self, event_loop: &ActiveEventLoop, event: Shown) {
        match event {
            Shown::Frame(f) => {
                self.report.received += 1;
                self.pending = Some(f);
                if let Some(s) = &self.surface {
                    s.window.request_redraw();
                }
            }
            Shown::Done => event_loop.exit(),
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        match event {
            WindowEvent::CloseRequested => self.close(event_loop),
            WindowEvent::KeyboardInput {
                event: KeyEvent { logical_key: Key::Named(NamedKey::Escape), state: ElementState::Pressed, .. },
                ..
            } => self.close(event_loop),
            WindowEvent::Resized(size) => {
                if let Some(s) = self.surface.as_mut() {
                    s.config.width = size.width.max(1);
                    s.config.height = size.height.max(1);
                    s.surface.configure(&self.ctx.device, &s.config);
                    s.window.request_redraw();
                }
            }
            WindowEvent::RedrawRequested => {
                if let Err(e) = self.redraw() {
                    self.error = Some(e);
                    event_loop.exit();
                }
            }
            _ => {}
        }
    }
}

/// Opens the window and runs `produce` on a thread of its own with a [`FrameSender`];
/// presents every frame it sends until it returns (then the window closes) or the window
/// is closed (then `opts.closed` is set and the producer is waited for). Returns the
/// report and what `produce` returned. Needs a display (X11: `DISPLAY`).
pub fn show_frames<T: Send + 'static>(
    ctx: &GpuContext,
    opts: &FrameWindowOptions,
    produce: impl FnOnce(&FrameSender) -> T + Send + 'static,
) -> Result<(FrameWindowReport, T), GpuError> {
    let event_loop = EventLoop::<Shown>::with_user_event().build().map_err(|e| {
        GpuError::Operation(format!("no display for the window ({e}); run under X11 (DISPLAY set), e.g. xvfb-run"))
    })?;
    event_loop.set_control_flow(ControlFlow::Wait);
    let proxy = event_loop.create_proxy();
    let producer = std::thread::Builder::new()
        .name("selvedge-station".into())
        .spawn(move || {
            let sender = FrameSender { proxy };
            let out = produce(&sender);
            let _ = sender.proxy.send_event(Shown::Done);
            out
        })
        .map_err(|e| GpuError::Operation(format!("starting the station thread: {e}")))?;
    let mut app = App {
        ctx,
        opts,
        surface: None,
        buffer: None,
        pending: None,
        shown: None,
        report: FrameWindowReport::default(),
        error: None,
    };
    let run = event_loop.run_app(&mut app).map_err(|e| GpuError::Operation(format!("window event loop: {e}")));
    // However the loop ended, the producer must stop and be joined.
    if app.report.closed_early || run.is_err() || app.error.is_some() {
        opts.closed.store(true, Ordering::Release);
    }
    let out = producer.join().map_err(|_| GpuError::Operation("the station thread panicked".into()))?;
    run?;
    if let Some(e) = app.error {
        return Err(e);
    }
    Ok((app.report, out))
}
