//! Linear elastic material of a thin sheet: Lamé constants (eq. 2), plane-stress
//! membrane stiffness and bending rigidity, derived from validated values.

use selvedge_types::materials::{MaterialLibrary, MaterialValues};
use selvedge_types::scene::SceneError;

use super::PhysicsError;

/// The presets Selvedge ships (silk, cotton, linen, wool), each value with its source.
pub const BUILTIN_MATERIALS_TOML: &str = include_str!("../materials.toml");

/// The shipped presets, parsed; a scene's `material.preset` resolves against these
/// unless the user gives a presets file of their own.
pub fn builtin_materials() -> Result<MaterialLibrary, SceneError> {
    MaterialLibrary::from_toml_str(BUILTIN_MATERIALS_TOML, "selvedge-physics/materials.toml")
}

/// A validated sheet material with its derived constants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    values: MaterialValues,
}

impl Material {
    /// Validates `values` (E > 0, ν ∈ (−1, 0.5), ρ_A > 0, h > 0, B > 0 when given,
    /// damping ≥ 0, everything finite).
    pub fn new(values: MaterialValues) -> Result<Self, PhysicsError> {
        values.validate("material", "material").map_err(PhysicsError::Scene)?;
        Ok(Self { values })
    }

    /// The values as given.
    pub fn values(&self) -> &MaterialValues {
        &self.values
    }

    /// Young's modulus E, Pa.
    pub fn young_modulus(&self) -> f64 {
        self.values.young_modulus_pa
    }

    /// Poisson ratio ν.
    pub fn poisson_ratio(&self) -> f64 {
        self.values.poisson_ratio
    }

    /// Areal density ρ_A, kg/m².
    pub fn areal_density(&self) -> f64 {
        self.values.areal_density_kg_m2
    }

    /// Thickness h, m.
    pub fn thickness(&self) -> f64 {
        self.values.thickness_m
    }

    /// Modal damping ratio ζ.
    pub fn damping_ratio(&self) -> f64 {
        self.values.damping_ratio
    }

    /// First Lamé constant λ = Eν / ((1 + ν)(1 − 2ν)) of the 3-D solid (eq. 2). It grows
    /// without bound as ν → 0.5; the sheet itself only uses the plane-stress constants,
    /// which stay finite.
    pub fn lame_lambda(&self) -> f64 {
        let (e, nu) = (self.young_modulus(), self.poisson_ratio());
        e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
    }

    /// Shear modulus μ = E / (2 (1 + ν)) (eq. 2).
    pub fn lame_mu(&self) -> f64 {
        self.young_modulus() / (2.0 * (1.0 + self.poisson_ratio()))
    }

    /// Plane-stress λ* = 2λμ / (λ + 2μ) = Eν / (1 − ν²): finite for every admissible ν.
    pub fn plane_stress_lambda(&self) -> f64 {
        let (e, nu) = (self.young_modulus(), self.poisson_ratio());
        e * nu / (1.0 - nu * nu)
    }

    /// Membrane stiffness A = E h / (1 − ν²), N/m: σ_ss = A (ε_ss + ν ε_tt) per unit width.
    pub fn membrane_stiffness(&self) -> f64 {
        let nu = self.poisson_ratio();
        self.young_modulus() * self.thickness() / (1.0 - nu * nu)
    }

    /// Bending rigidity D, N·m: the measured B when given, else E h³ / (12 (1 − ν²)).
    pub fn bending_rigidity(&self) -> f64 {
        self.values.bending_rigidity_n_m.unwrap_or_else(|| {
            let nu = self.poisson_ratio();
            self.young_modulus() * self.thickness().powi(3) / (12.0 * (1.0 - nu * nu))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn values(e: f64, nu: f64) -> MaterialValues {
        MaterialValues {
            young_modulus_pa: e,
            poisson_ratio: nu,
            areal_density_kg_m2: 0.1,
            thickness_m: 2e-4,
            bending_rigidity_n_m: None,
            damping_ratio: 0.02,
        }
    }

    #[test]
    fn derived_constants_match_their_formulas() {
        let m = Material::new(values(1e8, 0.3)).unwrap_or_else(|e| panic!("{e}"));
        assert!((m.lame_mu() - 1e8 / 2.6).abs() < 1e-6);
        assert!((m.lame_lambda() - 1e8 * 0.3 / (1.3 * 0.4)).abs() < 1e-6);
        let lam = m.lame_lambda();
        let mu = m.lame_mu();
        assert!((m.plane_stress_lambda() - 2.0 * lam * mu / (lam + 2.0 * mu)).abs() < 1e-3);
        let d = 1e8 * 8e-12 / (12.0 * 0.91);
        assert!((m.bending_rigidity() - d).abs() < 1e-15);
        let b = Material::new(MaterialValues { bending_rigidity_n_m: Some(3e-5), ..values(1e8, 0.3) });
        assert_eq!(b.map(|m| m.bending_rigidity()).ok(), Some(3e-5));
    }

    #[test]
    fn nearly_incompressible_stays_finite() {
        let m = Material::new(values(1e8, 0.4999)).unwrap_or_else(|e| panic!("{e}"));
        for v in [m.lame_lambda(), m.plane_stress_lambda(), m.membrane_stiffness(), m.bending_rigidity()] {
            assert!(v.is_finite() && v > 0.0, "{v}");
        }
    }

    #[test]
    fn invalid_values_are_errors_naming_the_key() {
        for (v, key) in [
            (values(0.0, 0.3), "young_modulus_pa"),
            (values(1e8, 0.5), "poisson_ratio"),
            (values(1e8, -1.0), "poisson_ratio"),
            (values(f64::NAN, 0.3), "young_modulus_pa"),
            (MaterialValues { areal_density_kg_m2: 0.0, ..values(1e8, 0.3) }, "areal_density_kg_m2"),
        ] {
            let e = Material::new(v).err().map(|e| e.to_string()).unwrap_or_default();
            assert!(e.contains(key), "{e}");
        }
    }
}
