//! Appearance that survives deformation: the fabric's radiance split into what moves with
//! the material and what belongs to the room.
//!
//! The trained field's colour at a canonical point is the rest pose's radiance, shading
//! included. With the `lit` appearance a model also carries a [`SheetLighting`]: the
//! irradiance E(n) of a world-space lighting model (second-order spherical harmonics per
//! colour channel, Ramamoorthi–Hanrahan) at the surface normal, fitted to the same posed
//! rest images ([`fit_lighting`]). The albedo is then the rest radiance over the rest
//! irradiance, in linear light, so a sample whose normal turns from n_rest to n_now is
//! shown with radiance · E(n_now)/E(n_rest) ([`Reshading`]): the dent turns away from
//! the light and darkens, the texture moves with the material, and the rest pose renders
//! exactly as trained. Normals come from the rest sheet (the fabric is a surface: its
//! fitted mid-surface, with the rest offset) and, deformed, by F⁻ᵀ.
//!
//! Must not depend on the renderers; the renderers depend on it.

pub mod fit;
pub mod lighting;
pub mod shading;

pub use fit::{
    fit_dataset_lighting, fit_lighting, DatasetLightingError, LightingFit, LightingFitError, LightingFitOptions,
    LightingModel,
};
pub use lighting::{SheetLighting, SH2_COEFFS};
pub use shading::{
    deformed_normal, deformed_normal_backward, linear_to_srgb, linear_to_srgb_derivative, srgb_to_linear,
    srgb_to_linear_derivative, Reshading,
};

/// Which appearance a model is trained and rendered with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Appearance {
    /// One view-dependent colour per point: the rest pose's shading moves with the texture.
    Radiance,
    /// Radiance = albedo × E(normal) with a fitted world-space lighting: deformed and
    /// relit views are shaded anew ([`Reshading`]).
    #[default]
    Lit,
}

impl Appearance {
    /// The name used in configs, checkpoints and reports.
    pub fn name(self) -> &'static str {
        match self {
            Appearance::Radiance => "radiance",
            Appearance::Lit => "lit",
        }
    }
}
