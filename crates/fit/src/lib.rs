//! Recovering how the fabric moved from photographs of it (issue 15): the inverse of the
//! deformed renderer. Given a trained rest model and views of the sheet deformed, find
//! the displacement field that makes the model's deformed renders match them.
//!
//! - [`views`]: the observed pixels of the chosen views, drawn where they differ from
//!   the rest render (importance-weighted, so the loss stays the plain mean);
//! - [`basis`]: what is fitted, and how its parameters make a displacement field and
//!   take back its gradient: nodal u_n on a grid ([`GridBasis`], with the sheet's
//!   membrane-and-bending energy as the prior), the sheet's lowest modes
//!   ([`ModeBasis`]), or a contact load through the static solver ([`LoadBasis`], an
//!   equilibrium by construction, its gradient by one adjoint solve);
//! - [`network`]: the paper's deformation network as a basis, trained from the mechanics
//!   for a measured load and then fitted to the views and the physics together;
//! - [`fit`]: the descent (Adam on mini-batches of pixels, a time and step budget) and its
//!   report;
//! - [`material`]: bending rigidity and damping from a sheet ringing down, by variable
//!   projection over the modal free response (`fit-material`), each instant's field
//!   fitted by the descent first.
//!
//! The photometric gradient itself lives in core ([`selvedge_core::deform::photometric`]),
//! the load's in physics ([`selvedge_physics::SheetSolver::solve_transverse`]). This crate
//! must not depend on display, runtime or the station.

pub mod basis;
pub mod fit;
pub mod material;
pub mod network;
pub mod views;

pub use basis::{Basis, BasisKind, GridBasis, LoadBasis, ModeBasis};
pub use fit::{
    conditioning, fit_deformation, fit_deformation_from, fit_instants, Conditioning, FitOptions, FitOutcome,
    FitProgress,
};
pub use material::{identify_material, Estimate, MaterialFit, MaterialFitOptions, MotionObservation};
pub use network::{NetworkBasis, NetworkBasisOptions, DEFAULT_MECHANICS_WEIGHT};
pub use views::{FitViews, ViewSelection};

/// What can go wrong fitting a deformation.
#[derive(Debug, thiserror::Error)]
pub enum FitError {
    /// The views asked for are not in the split, or there are none.
    #[error("{0}")]
    Views(String),
    /// The deformation cannot be mapped (a field that folds the sheet, a bad extent).
    #[error(transparent)]
    Deform(#[from] selvedge_core::deform::DeformError),
    /// The sheet solver refused (a load basis on a sheet it cannot hold).
    #[error(transparent)]
    Physics(#[from] selvedge_physics::PhysicsError),
    /// A field could not be made (grid sizes).
    #[error(transparent)]
    Scene(#[from] selvedge_types::scene::SceneError),
}
