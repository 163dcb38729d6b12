//! selvedge-surface: the trained radiance field baked onto the fabric's surface, and the
//! CPU reference renderer that draws it deformed.
//!
//! A textile is a thin sheet, so a station needs a volume only to learn it, not to show
//! it (DESIGN §6, "Baked surface"). [`bake_sheet`] turns a `NerfModel` into
//! textures over the sheet's material coordinates (s, t) — height along the normal,
//! optical depth, view-dependent colour in spherical harmonics — kept in a safetensors
//! file ([`file`]); [`render_baked`] draws them as a grid mesh displaced by the physics'
//! displacement field (forward and exact), the view direction turned into the canonical
//! frame by the polar rotation of F and a lit model reshaded at the deformed normal, as
//! the NeRF path does. `selvedge-display` runs the same maths in wgpu's raster pipeline.
//!
//! Depends on `selvedge-types` and `selvedge-core`; must not depend on display, runtime,
//! perception, mock, synth or `wgpu`.

pub mod bake;
pub mod file;
pub mod grid;
pub mod layout;
pub mod raster;
pub mod sheet;

pub use bake::{bake_sheet, BakeError, BakeOptions, BakeReport};
pub use grid::TexelGrid;
pub use layout::{MeshLayout, MAX_MESH_NODES};
pub use raster::{render_baked, render_mesh, SheetMesh, SurfaceOptions};
pub use sheet::BakedSheet;
