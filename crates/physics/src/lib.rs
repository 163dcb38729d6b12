//! selvedge-physics: the fabric as a thin linear-elastic sheet with bending, membrane
//! stiffness and prestress, ρ_A ü + c u̇ + K u = f, on its mid-surface (DESIGN §4).
//!
//! It knows the sheet and its loads, not the radiance field: it depends on
//! `selvedge-types` only and must not depend on `selvedge-core`, `selvedge-display` or
//! `selvedge-perception`. What it hands on is plain data (`DisplacementField`,
//! `DeformationState`).
//!
//! - [`material`]: E, ν, ρ_A, h → Lamé constants, membrane stiffness, bending rigidity.
//! - [`sheet`]: the sheet from `scene.toml`: extent, edges, rest prestress.
//! - [`mesh`]: Bogner–Fox–Schmit (bicubic Hermite, C¹) fields on a regular grid.
//! - [`assembly`]: element matrices and the global stiffness and mass.
//! - [`sparse`]: sparse symmetric matrices and their Cholesky factor (faer).
//! - [`loads`]: touches, pressure and gravity as consistent load vectors.
//! - [`solver`]: static solves ([`SheetSolver`]).
//! - [`modes`]: the lowest natural modes ([`ModalBasis`]).
//! - [`dynamics`]: exact per-step modal integration ([`ModalDynamics`]).
//! - [`wind`]: the gallery-breeze gust model.
//! - [`simulate`]: the 1 kHz stepping loop ([`Simulation`]) yielding `DeformationState`s.

pub mod assembly;
pub mod dynamics;
pub mod loads;
pub mod material;
pub mod mesh;
pub mod modes;
pub mod sheet;
pub mod simulate;
pub mod solver;
pub mod sparse;
pub mod wind;

#[cfg(test)]
mod tests;

pub use dynamics::{ModalDynamics, OscillatorStep};
pub use loads::{LoadCase, PointLoad};
pub use material::{builtin_materials, Material};
pub use mesh::SheetMesh;
pub use modes::ModalBasis;
pub use sheet::{Prestress, Sheet};
pub use simulate::{Simulation, SimulationConfig};
pub use solver::{mesh_for_load, solve_static, SheetDisplacement, SheetSolver, StaticSolution, DEFAULT_MESH};
pub use wind::{Wind, WindLevel};

use selvedge_types::scene::SceneError;

/// Why a physics computation could not be done.
#[derive(Debug, thiserror::Error)]
pub enum PhysicsError {
    /// A scene, material or load file was rejected.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// A value is out of range for the physics (the scene format accepted it).
    #[error("{origin}: {key} {message}")]
    Invalid {
        /// The file the value came from.
        origin: String,
        /// Dotted key.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// The problem has no unique solution (e.g. nothing holds the sheet).
    #[error("{0}")]
    Unsupported(String),
    /// A numerical step failed.
    #[error("{0}")]
    Numerical(String),
}
