//! The `scene.toml` schema and the displacement-field CSV format (DESIGN §8).
//!
//! A scene describes the fabric beside a dataset: a rectangular sheet with material
//! coordinates (s, t) in metres, its world frame (s, t, n) with n = s × t, the boundary
//! condition of each edge, the material and an optional prestress. Displacement fields
//! (`s_m,t_m,u_s_m,u_t_m,u_n_m`) hold a vector per node of a regular grid over the sheet,
//! in the sheet frame, interpolated bilinearly between nodes. Both formats are contracts
//! between tools, so parsing is strict: unknown keys, out-of-range values and irregular
//! grids are errors that name the file and the key (or line and column).

mod csv;
mod displacement;
mod error;
mod spec;
#[cfg(test)]
mod tests;

pub use csv::DISPLACEMENT_CSV_HEADER;
pub use displacement::{DisplacementField, FieldSample, Stencil};
pub use error::SceneError;
pub use spec::{BoundarySpec, EdgeCondition, MaterialSpec, PrestressSpec, SceneSpec, SheetSpec, SCENE_FORMAT};
