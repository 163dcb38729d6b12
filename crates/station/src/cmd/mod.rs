//! One module per subcommand.

pub mod demo;
pub mod eval;
pub mod filter;
pub mod hid;
pub mod imu;
pub mod physics;
pub mod render;
pub mod scene;
pub mod train;
