//! One module per subcommand.

pub mod bake;
pub mod demo;
pub mod devices;
pub mod eval;
pub mod filter;
pub mod fit;
pub mod fit_material;
pub mod flags;
pub mod hid;
pub mod imu;
pub mod mock;
pub mod physics;
pub mod record;
pub mod render;
pub mod replay;
pub mod scene;
pub mod station;
pub mod train;
pub mod view;
