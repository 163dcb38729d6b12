//! The wgpu renderer (DESIGN §6): a compute pass per frame over the trained model,
//! uploaded once. [`GpuContext`] finds an adapter and opens a device (a real GPU or
//! Mesa's lavapipe software Vulkan); [`GpuModel`] holds the model's buffers on it;
//! [`GpuRenderer`] renders camera views with the render kernel (`shaders/render/`),
//! writing only the per-frame uniform; [`GpuDeformation`] holds a deformation of the fabric (rewritten in
//! place when physics sends a new one); [`GpuExecutor`] marches a ray cache's jobs;
//! [`GpuSurfaceRenderer`] draws a [`GpuBakedSheet`] (the baked surface, `shaders/surface/`)
//! with the render pipeline.

mod context;
mod deformation;
mod executor;
mod model;
mod renderer;
mod surface;

pub use context::{AdapterSummary, GpuContext, GpuError};
pub use deformation::GpuDeformation;
pub use executor::GpuExecutor;
pub use model::GpuModel;
pub(crate) use renderer::read_bytes;
pub use renderer::{FrameTarget, GpuRenderer};
pub use surface::{view_projection, GpuBakedSheet, GpuSurfaceRenderer, SurfaceOutput, SurfaceTarget, TexelPrecision};
