//! The station at run time (DESIGN §2, §5–§7; docs/station.md): the closed loop from a
//! visitor's touch to a frame. Stages are plain structs with a `step`, so one code path
//! runs lock-step on a virtual clock (a replay: bit-identical frames) and threaded live:
//!
//! - perception (`selvedge_perception::pipeline`): device bytes → 1 kHz `InputFrame`s;
//! - [`motion`]: per tick, [`interaction`] (contact → ray → fabric point → load; the
//!   interaction intensity of eq. 6; gestures → view) then [`physics_stage`] (modal
//!   dynamics with the static correction held with the load);
//! - [`frames`]: per frame, the [`adaptive`] update's choice rendered by
//!   [`render_stage`] through the ray cache, the depth handed back for picking;
//! - [`latency`]: histograms per stage and end to end;
//! - [`station`]: set-up from a [`config::StationConfig`] and the lock-step replay;
//! - [`live`]: the same stages on threads of their own on the host clock (devices, or a
//!   recording at its own pace);
//! - [`remote`]: the station split over a network: a render server (`--serve`) and a
//!   thin client (`--connect`) that sends device bytes and shows frames;
//! - [`slot`]: the latest-value slot the threads exchange state through;
//! - [`run`]: one run as the command line starts it (lock-step or live, headless or in
//!   the station window, frames to PNG and APNG).
//!
//! It may depend on every library layer; only the `selvedge` binary depends on it.

pub mod adaptive;
pub mod config;
pub mod frames;
pub mod interaction;
pub mod latency;
pub mod live;
pub mod motion;
pub mod network_deformer;
pub mod physics_stage;
pub mod remote;
pub mod render_stage;
pub mod run;
pub mod slot;
pub mod station;

pub use config::StationConfig;
pub use station::{Station, StationError, StationSetup, StationSummary};
