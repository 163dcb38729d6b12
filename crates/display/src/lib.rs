//! selvedge-display: what the visitor sees (DESIGN §6).
//!
//! - [`gpu`]: the wgpu renderer — the trained model uploaded once, a compute pass per
//!   view over the render kernel in `shaders/render/` (Vulkan: a real GPU or Mesa's
//!   lavapipe);
//! - [`shader_types`]: the Rust mirrors of the shaders' structs and constants, checked
//!   against the WGSL by naga in tests;
//! - [`headless`]: rendered views written as PNG files;
//! - [`ray_cache`]: per-pixel records of the last frame, reused, repaired over a
//!   predicted interval or re-marched (CPU planning; the CPU or GPU marches the jobs);
//! - [`camera_rig`]: orbit and pinch zoom of the view;
//! - [`window`]: the station window (winit), which blits the GPU renderer's image.
//!
//! Depends on `selvedge-core`'s model types, read-only; never on `selvedge-perception`.
//! Only this crate owns `shaders/`.

pub mod camera_rig;
pub mod gpu;
pub mod headless;
pub mod ray_cache;
pub mod shader_types;
pub mod window;
