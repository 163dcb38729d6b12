//! Deformed rendering (DESIGN §4): a trained model of the fabric at rest shown deformed
//! by a displacement field u(s, t) on the sheet.
//!
//! - [`canonical_map`]: the band |c| ≤ `band_m` around the rest sheet moves with its
//!   mid-surface point, canonical X = P(s, t) + c·n̂ ↦ world x = X + u(s, t). The exact
//!   inverse solves the in-plane equation (s, t) + w(s, t) = (a, b) by safeguarded Newton
//!   with the fixed-point fallback (a contraction whenever ‖∇w‖ < 1, which is checked and
//!   reported), then reads c off the normal coordinate; the residual is ≤ 1e-6 of the
//!   sheet size. The rest band the fabric left is empty; everything else maps by the
//!   identity. F = I + ∇u gives view directions (Rᵀ d, R from F = R S) and normals (F⁻ᵀ).
//! - [`band`]: the band measured from the trained density (all of the sheet's opacity
//!   moves with it), widening a declared band that cuts density off.
//! - [`rest_sheet`]: the sheet at rest, its frame, and the slope bounds that say whether
//!   the in-plane solve is a contraction.
//! - [`polar`]: a robust 3×3 polar decomposition (R orthonormal with det +1 for every
//!   finite F, singular and inverted ones included).
//! - [`photometric`]: a deformed view's photometric error and its gradient w.r.t. the
//!   displacement's node values (through the map, the turned view direction and the
//!   reshading), what fitting a deformation to photographs descends along.
//! - [`pick`]: which material point a screen ray touches (a station's fingertip).
//! - [`sampler`]: world-space ray marching with the canonical occupancy grid, exact under
//!   deformation (cells that may meet either band are mapped sample by sample).
//!
//! Rendering itself is [`crate::NerfModel::render_deformed`] (and
//! [`crate::NerfModel::render_state`] for a [`selvedge_types::DeformationState`]), next to
//! the static renderer in [`crate::render`]. Volume rendering keeps the world step δ: the
//! band's thickness along n̂ is preserved by the map, so an opaque sheet stays opaque.

pub mod band;
pub mod canonical_map;
pub mod photometric;
pub mod pick;
pub mod polar;
pub mod rest_sheet;
pub mod sampler;

pub use band::{fit_band, measure_band, BandMeasurement, BandOptions};
pub use canonical_map::{FabricPoint, NodalGradient, SampleMap, SheetDeformation, RESIDUAL_TOLERANCE};
pub use photometric::{PhotometricGradient, PixelTarget};
pub use pick::SheetHit;
pub use polar::{polar_decomposition, Polar};
pub use rest_sheet::{check_finite, DeformError, InPlaneConvergence, RestSheet, SlopeBounds};
pub use sampler::{canonical_dir, DeformedSampler, MapStats};

#[cfg(test)]
pub(crate) mod tests;
