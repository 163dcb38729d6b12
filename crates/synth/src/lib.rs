//! selvedge-synth: exact synthetic ground truth for Selvedge.
//!
//! Generates a textile scene the NeRF engine is trained and checked on: a hanging wool
//! tapestry (1.0 m × 1.4 m, pinned along its top edge, with gentle seeded folds), woven in
//! twill with an embroidered medallion and a border, rendered with its own exact ray
//! tracer from views on a cap in front of it, and written as a Blender/instant-ngp dataset
//! (`transforms_<split>.json`, RGBA PNGs) beside the `scene.toml` and `rest_offset.csv` that
//! describe the fabric (DESIGN §8).
//!
//! This crate must never use the NeRF model: it is the independent truth the model's
//! renders, and its deformed renders, are measured against. It only borrows the camera
//! convention ([`selvedge_types::camera`]) so that pixels mean the same thing on both sides.
//!
//! What is rendered, exactly:
//! - **Surface**: the analytic rest surface X(s, t) = origin + s·s_axis + t·t_axis +
//!   u_n(s, t)·n with the folds of [`Folds`], plus an optional [`DisplacementField`] u
//!   (bilinear, sheet frame). It is tessellated into a regular grid of quads (≤ 4 mm and
//!   at least two per pixel footprint; the measured distance to the smooth surface is
//!   reported, ~0.02 mm for the default scene) and traced with Möller–Trumbore through an
//!   implicit quadtree ([`SheetSurface::trace`]).
//! - **rest_offset.csv** samples the analytic folds on a grid fine enough that its
//!   bilinear interpolant is within 0.1 mm of the rendered surface (measured and
//!   reported as `rest_offset_max_error_m`).
//! - **Colour**: [`TapestryTexture`] evaluated at the hit's material coordinates (sRGB
//!   albedo), lit by a fixed directional light plus ambient (Lambertian, two-sided,
//!   view-independent, no shadows), computed in linear light.
//! - **Pixels**: n × n stratified jittered samples (seeded per camera and pixel); alpha is
//!   the fraction that hit the sheet, rgb the sRGB encoding of their mean linear colour
//!   (straight alpha, 0 where nothing was hit).
//!
//! [`shapes`] holds the standard displacement fields (a 6 cm press, a 4 cm wind billow)
//! that tests and benchmarks of deformed rendering use.

#![warn(missing_docs)]

mod dataset;
mod error;
pub mod folds;
pub mod render;
pub mod shapes;
pub mod surface;
pub mod texture;
pub mod views;

pub use dataset::{
    generate_tapestry, scene_aabb, tapestry_renderer, tapestry_scene, transform_matrix, write_split, GenerateSummary,
    MotionSequence, SplitSummary, TapestryOptions, TransformsFile, TransformsFrame, REST_OFFSET_FILE,
    SEQUENCE_INDEX_FILE, SEQUENCE_SPLIT,
};
pub use error::SynthError;
pub use folds::Folds;
pub use render::{Lighting, Renderer};
pub use selvedge_types::scene::DisplacementField;
pub use shapes::{DisplacementShape, PressShape, WindShape};
pub use surface::{Hit, RestShape, SheetSurface};
pub use texture::TapestryTexture;
pub use views::ViewRig;

#[cfg(test)]
mod tests;
