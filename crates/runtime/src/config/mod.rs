//! `station.toml`: everything a gallery installation sets once (devices, the artwork's
//! model and dataset, the physics, the force calibration, the adaptive-update
//! thresholds, the IMU's role, the render sizes, the outputs). Unknown keys are errors,
//! every value is range-checked, and every error names the file and the key. Relative
//! paths are relative to the config file's folder.

use std::path::{Path, PathBuf};

use serde::Deserialize;

mod render;
pub use render::{parse_background, RenderConfig, RendererChoice};

/// Why a config cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The config file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Not TOML, an unknown key or a value of the wrong type (toml's message shows the
    /// line and the key).
    #[error("{path}: {message}")]
    Parse {
        /// The config file.
        path: PathBuf,
        /// toml's message.
        message: String,
    },
    /// A value out of its range.
    #[error("{origin}: {key} = {value}: {message}")]
    Invalid {
        /// The config file (or `command line`).
        origin: String,
        /// The dotted key.
        key: &'static str,
        /// The value as written.
        value: String,
        /// What it must be.
        message: &'static str,
    },
}

/// The whole station configuration.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StationConfig {
    /// Input devices.
    pub devices: DevicesConfig,
    /// The trained model of the artwork at rest.
    pub model: ModelConfig,
    /// The dataset: cameras and `scene.toml` (the sheet).
    pub dataset: DatasetConfig,
    /// The fabric's mechanics.
    pub physics: PhysicsConfig,
    /// Touch → force.
    pub force: ForceConfig,
    /// The interaction intensity I_int (eq. 6) and the adaptive update's thresholds.
    pub intensity: IntensityConfig,
    /// What tilting the station does.
    pub imu: ImuConfig,
    /// How the visitor moves the view.
    pub camera: CameraConfig,
    /// Frames.
    pub render: RenderConfig,
    /// Where things are written.
    pub output: OutputConfig,
}

impl Default for StationConfig {
    fn default() -> Self {
        StationConfig {
            devices: DevicesConfig::default(),
            model: ModelConfig {
                path: PathBuf::from("../out/demo/model.safetensors"),
                appearance: None,
                surface: Some(PathBuf::from("../out/demo/sheet.safetensors")),
            },
            dataset: DatasetConfig { path: PathBuf::from("../out/demo/scene"), split: "test".into(), view: 0 },
            physics: PhysicsConfig::default(),
            force: ForceConfig::default(),
            intensity: IntensityConfig::default(),
            imu: ImuConfig::default(),
            camera: CameraConfig::default(),
            render: RenderConfig::default(),
            output: OutputConfig::default(),
        }
    }
}

/// Which devices to open.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum DeviceMode {
    /// Every multitouch digitizer and IMU serial port found.
    #[default]
    Auto,
    /// Only `hid` and `serial`.
    Paths,
    /// No devices (a recording, or a station shown without input).
    None,
}

/// `[devices]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct DevicesConfig {
    /// auto, paths or none.
    pub mode: DeviceMode,
    /// hidraw paths (with `mode = "paths"`).
    pub hid: Vec<PathBuf>,
    /// Serial ports of IMUs (with `mode = "paths"`).
    pub serial: Vec<PathBuf>,
    /// The IMUs' protocol: witmotion or selvedge.
    pub serial_protocol: Option<String>,
    /// The IMUs' baud rate.
    pub baud: Option<u32>,
}

/// `[model]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// The checkpoint (safetensors).
    pub path: PathBuf,
    /// `"radiance"` shows a lit model with its lighting ignored (the rest shading moves
    /// with the texture); `"lit"` insists on a lit model. Absent: as the model was trained.
    #[serde(default)]
    pub appearance: Option<selvedge_core::appearance::Appearance>,
    /// The baked sheet the surface renderers draw (`selvedge bake --out`); absent: baked
    /// from the model when the station starts.
    #[serde(default)]
    pub surface: Option<PathBuf>,
}

/// `[dataset]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetConfig {
    /// The dataset folder (transforms files and `scene.toml`).
    pub path: PathBuf,
    /// The split whose camera the station starts at.
    #[serde(default = "default_split")]
    pub split: String,
    /// The camera's index in the split.
    #[serde(default)]
    pub view: usize,
}

fn default_split() -> String {
    "test".into()
}

/// `[physics]`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PhysicsConfig {
    /// Elements along the sheet's longer side.
    pub mesh: usize,
    /// Modes kept in the modal dynamics.
    pub modes: usize,
    /// A contact that moved this far on the fabric (metres), or whose force changed by
    /// this fraction, refreshes the static correction.
    pub refresh_distance_m: f64,
    /// See `refresh_distance_m`.
    pub refresh_force_fraction: f64,
    /// A moving contact refreshes at most this often, seconds (a landing or lifting
    /// finger at once): a static solve costs milliseconds, a frame shows one anyway.
    pub refresh_min_interval_s: f64,
    /// Where a refreshed load's static response comes from.
    pub deformation: DeformationSource,
    /// `[physics.network]`: the deformation network, with `deformation = "network"`.
    pub network: NetworkDeformationConfig,
}

impl Default for PhysicsConfig {
    /// 32 elements, 32 modes, refresh after 2 mm or 5 %, at most every 20 ms, the solver.
    fn default() -> Self {
        PhysicsConfig {
            mesh: 32,
            modes: 32,
            refresh_distance_m: 0.002,
            refresh_force_fraction: 0.05,
            refresh_min_interval_s: 0.02,
            deformation: DeformationSource::Modal,
            network: NetworkDeformationConfig::default(),
        }
    }
}

/// The static response of a refreshed load: the sheet solver (default), or the paper's
/// deformation network adapted to each new load by its local incremental update. Either
/// way the modal dynamics carry the motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum DeformationSource {
    /// The sheet solver on the physics mesh (exact for the mesh).
    #[default]
    Modal,
    /// The deformation network for the contacts' normal forces (the rest of a load,
    /// friction and tilt, still by the solver).
    Network,
}

/// `[physics.network]`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NetworkDeformationConfig {
    /// Training steps at start-up, for a press at the sheet's centre.
    pub pretrain_steps: usize,
    /// Collocation points per start-up step.
    pub pretrain_batch: usize,
    /// The start-up press's force, newtons …
    pub pretrain_force_n: f64,
    /// … and contact radius, metres.
    pub pretrain_radius_m: f64,
    /// `[physics.network.update]`: the budget of one local incremental update.
    pub update: selvedge_core::network::LocalUpdate,
}

impl Default for NetworkDeformationConfig {
    /// 1500 steps of 1024 points for a 1 N, 3 cm press; the default update budget.
    fn default() -> Self {
        NetworkDeformationConfig {
            pretrain_steps: 1500,
            pretrain_batch: 1024,
            pretrain_force_n: 1.0,
            pretrain_radius_m: 0.03,
            update: selvedge_core::network::LocalUpdate::default(),
        }
    }
}

/// `[force]`: the calibration from a fingertip to a load on the fabric.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ForceConfig {
    /// Newtons per unit of HID tip pressure (pressure is normalised to 0..1).
    pub newtons_per_pressure: f64,
    /// The force of a contact on a digitizer that measures no pressure, newtons.
    pub default_force_n: f64,
    /// The smallest contact radius on the fabric, metres (a fingertip pad).
    pub min_contact_radius_m: f64,
    /// The deepest a press may push the fabric, metres: a harder press is scaled down to
    /// this static depth (no huge force tears the picture).
    pub max_depth_m: f64,
    /// A drag's tangential force as a fraction of its normal force (friction).
    pub friction: f64,
}

impl Default for ForceConfig {
    /// 2 N at full pressure, 1 N without a pressure sensor, 1 cm pads, 8 cm deepest, μ 0.3.
    fn default() -> Self {
        ForceConfig {
            newtons_per_pressure: 2.0,
            default_force_n: 1.0,
            min_contact_radius_m: 0.01,
            max_depth_m: 0.08,
            friction: 0.3,
        }
    }
}

/// `[intensity]`: eq. 6 and the thresholds of the adaptive update (docs/station.md).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IntensityConfig {
    /// Share of I_int from the force magnitude ∫|p| dA (α after normalisation).
    pub weight_magnitude: f64,
    /// Share from the spatial concentration ∫‖∇ₛp‖ dA (β after normalisation).
    pub weight_concentration: f64,
    /// The reference press that gives I_int = 1: its force, newtons …
    pub reference_force_n: f64,
    /// … and its contact radius, metres.
    pub reference_radius_m: f64,
    /// I_int above this: burst mode.
    pub burst_threshold: f64,
    /// |dI_int/dt| above this (per second): burst mode too (a touch landing or lifting).
    pub burst_rate_per_s: f64,
    /// I_int below this (and no burst): steady mode.
    pub steady_threshold: f64,
    /// In steady mode the deformation is updated every this many frames.
    pub steady_every: u32,
    /// In steady mode, a node whose displacement moved less than this many pixel
    /// footprints since the pixels showing it were marched is not re-marched.
    pub steady_epsilon_px: f64,
    /// The same threshold in burst and normal mode (finer: motion is what the visitor
    /// is looking at).
    pub burst_epsilon_px: f64,
    /// How long burst mode lasts after its cause, seconds.
    pub burst_hold_s: f64,
}

impl Default for IntensityConfig {
    /// Equal weights, a 1 N press on a 1.5 cm pad as reference, burst above 0.5 or a rate
    /// of 20/s, steady below 0.05, every 3rd frame, ¼ pixel (1/20 in a burst), burst held 0.2 s.
    fn default() -> Self {
        IntensityConfig {
            weight_magnitude: 0.5,
            weight_concentration: 0.5,
            reference_force_n: 1.0,
            reference_radius_m: 0.015,
            burst_threshold: 0.5,
            burst_rate_per_s: 20.0,
            steady_threshold: 0.05,
            steady_every: 3,
            steady_epsilon_px: 0.25,
            burst_epsilon_px: 0.05,
            burst_hold_s: 0.2,
        }
    }
}

/// What a tilt of the station does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ImuMode {
    /// Gravity turns relative to the fabric: it sways (the IMU's axes are the sheet's).
    #[default]
    Gravity,
    /// The view turns with the tilt (a window onto the artwork).
    Parallax,
    /// The IMU is ignored.
    Off,
}

/// `[imu]`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImuConfig {
    /// gravity, parallax or off.
    pub mode: ImuMode,
    /// Parallax: degrees of view turn per degree of tilt.
    pub parallax_gain: f64,
}

impl Default for ImuConfig {
    fn default() -> Self {
        ImuConfig { mode: ImuMode::Gravity, parallax_gain: 1.0 }
    }
}

/// `[camera]`: gestures that move the view.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// The orbit stays within ± this many degrees of the start, left and right.
    pub max_yaw_deg: f64,
    /// … and up and down.
    pub max_pitch_deg: f64,
    /// Degrees of orbit per full screen width of a two-finger pan.
    pub pan_deg_per_screen: f64,
    /// A two-finger pan starts once the hand's centre moved this far (screen units).
    pub pan_slop: f64,
}

impl Default for CameraConfig {
    /// ± 40° yaw, ± 25° pitch, 60° per screen, 3 % slop.
    fn default() -> Self {
        CameraConfig { max_yaw_deg: 40.0, max_pitch_deg: 25.0, pan_deg_per_screen: 60.0, pan_slop: 0.03 }
    }
}

/// `[output]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct OutputConfig {
    /// Write every frame here as `frame_00000.png` … (none: no files).
    pub frames_dir: Option<PathBuf>,
    /// Write a Chrome trace (Perfetto) here.
    pub trace: Option<PathBuf>,
}

impl StationConfig {
    /// Reads and checks `path`; relative paths in it become relative to its folder.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io { path: path.into(), source })?;
        let mut c = Self::from_toml_str(&text, path)?;
        let base = path.parent().unwrap_or(Path::new("."));
        let fix = |p: &mut PathBuf| {
            if p.is_relative() {
                *p = base.join(&*p);
            }
        };
        fix(&mut c.model.path);
        if let Some(p) = c.model.surface.as_mut() {
            fix(p);
        }
        fix(&mut c.dataset.path);
        c.devices.hid.iter_mut().for_each(fix);
        c.devices.serial.iter_mut().for_each(fix);
        if let Some(p) = c.output.frames_dir.as_mut() {
            fix(p);
        }
        if let Some(p) = c.output.trace.as_mut() {
            fix(p);
        }
        Ok(c)
    }

    /// Parses and checks TOML text (`path` names it in errors; paths are kept as written).
    pub fn from_toml_str(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let c: StationConfig =
            toml::from_str(text).map_err(|e| ConfigError::Parse { path: path.into(), message: e.to_string() })?;
        c.validate(&path.display().to_string())?;
        Ok(c)
    }

    /// Checks every value's range; errors name `origin` and the key.
    pub fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        let bad = |key: &'static str, value: String, message: &'static str| ConfigError::Invalid {
            origin: origin.to_string(),
            key,
            value,
            message,
        };
        let positive = |key: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(bad(key, v.to_string(), "must be a positive finite number"))
            }
        };
        let fraction = |key: &'static str, v: f64| {
            if v.is_finite() && (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err(bad(key, v.to_string(), "must be within 0..=1"))
            }
        };
        let p = &self.physics;
        if !(2..=256).contains(&p.mesh) {
            return Err(bad("physics.mesh", p.mesh.to_string(), "must be 2..=256 elements"));
        }
        if !(1..=512).contains(&p.modes) {
            return Err(bad("physics.modes", p.modes.to_string(), "must be 1..=512 modes"));
        }
        positive("physics.refresh_distance_m", p.refresh_distance_m)?;
        fraction("physics.refresh_force_fraction", p.refresh_force_fraction)?;
        if !(p.refresh_min_interval_s.is_finite() && (0.0..=1.0).contains(&p.refresh_min_interval_s)) {
            return Err(bad(
                "physics.refresh_min_interval_s",
                p.refresh_min_interval_s.to_string(),
                "must be within 0..=1 s",
            ));
        }
        let n = &p.network;
        if !(1..=100_000).contains(&n.pretrain_steps) {
            return Err(bad("physics.network.pretrain_steps", n.pretrain_steps.to_string(), "must be 1..=100000"));
        }
        if !(16..=1 << 16).contains(&n.pretrain_batch) {
            return Err(bad("physics.network.pretrain_batch", n.pretrain_batch.to_string(), "must be 16..=65536"));
        }
        positive("physics.network.pretrain_force_n", n.pretrain_force_n)?;
        positive("physics.network.pretrain_radius_m", n.pretrain_radius_m)?;
        let u = &n.update;
        if u.steps > 10_000 {
            return Err(bad("physics.network.update.steps", u.steps.to_string(), "must be 0..=10000"));
        }
        if !(16..=1 << 16).contains(&u.batch) {
            return Err(bad("physics.network.update.batch", u.batch.to_string(), "must be 16..=65536"));
        }
        positive("physics.network.update.rate", u.rate)?;
        fraction("physics.network.update.mlp_rate_fraction", u.mlp_rate_fraction)?;
        if !(u.support_margin_m.is_finite() && u.support_margin_m >= 0.0) {
            return Err(bad(
                "physics.network.update.support_margin_m",
                u.support_margin_m.to_string(),
                "must be a finite number ≥ 0",
            ));
        }
        if u.neighbours > 8 {
            return Err(bad("physics.network.update.neighbours", u.neighbours.to_string(), "must be 0..=8"));
        }
        let f = &self.force;
        positive("force.newtons_per_pressure", f.newtons_per_pressure)?;
        positive("force.default_force_n", f.default_force_n)?;
        positive("force.min_contact_radius_m", f.min_contact_radius_m)?;
        positive("force.max_depth_m", f.max_depth_m)?;
        fraction("force.friction", f.friction)?;
        let i = &self.intensity;
        fraction("intensity.weight_magnitude", i.weight_magnitude)?;
        fraction("intensity.weight_concentration", i.weight_concentration)?;
        if i.weight_magnitude + i.weight_concentration <= 0.0 {
            return Err(bad(
                "intensity.weight_magnitude",
                i.weight_magnitude.to_string(),
                "and weight_concentration cannot both be 0",
            ));
        }
        positive("intensity.reference_force_n", i.reference_force_n)?;
        positive("intensity.reference_radius_m", i.reference_radius_m)?;
        positive("intensity.burst_threshold", i.burst_threshold)?;
        positive("intensity.burst_rate_per_s", i.burst_rate_per_s)?;
        positive("intensity.steady_threshold", i.steady_threshold)?;
        if i.steady_threshold >= i.burst_threshold {
            return Err(bad(
                "intensity.steady_threshold",
                i.steady_threshold.to_string(),
                "must be below burst_threshold",
            ));
        }
        if !(1..=30).contains(&i.steady_every) {
            return Err(bad("intensity.steady_every", i.steady_every.to_string(), "must be 1..=30 frames"));
        }
        positive("intensity.steady_epsilon_px", i.steady_epsilon_px)?;
        positive("intensity.burst_epsilon_px", i.burst_epsilon_px)?;
        if !(i.burst_hold_s.is_finite() && i.burst_hold_s >= 0.0) {
            return Err(bad("intensity.burst_hold_s", i.burst_hold_s.to_string(), "must be a finite number ≥ 0"));
        }
        positive("imu.parallax_gain", self.imu.parallax_gain)?;
        let c = &self.camera;
        for (key, v) in [("camera.max_yaw_deg", c.max_yaw_deg), ("camera.max_pitch_deg", c.max_pitch_deg)] {
            if !(v.is_finite() && (0.0..=85.0).contains(&v)) {
                return Err(bad(key, v.to_string(), "must be within 0..=85 degrees"));
            }
        }
        positive("camera.pan_deg_per_screen", c.pan_deg_per_screen)?;
        fraction("camera.pan_slop", c.pan_slop)?;
        let r = &self.render;
        for (key, v) in [("render.size", r.size), ("render.interactive_size", r.interactive_size)] {
            if !(8..=4096).contains(&v) {
                return Err(bad(key, v.to_string(), "must be 8..=4096 pixels"));
            }
        }
        if !(r.frame_rate_hz.is_finite() && (1.0..=240.0).contains(&r.frame_rate_hz)) {
            return Err(bad("render.frame_rate_hz", r.frame_rate_hz.to_string(), "must be within 1..=240"));
        }
        parse_background(&r.background).ok_or_else(|| {
            bad("render.background", r.background.clone(), "must be white, black or r,g,b within 0..1")
        })?;
        if r.threads > 256 {
            return Err(bad("render.threads", r.threads.to_string(), "must be 0..=256"));
        }
        if self.devices.mode == DeviceMode::Paths && self.devices.hid.is_empty() && self.devices.serial.is_empty() {
            return Err(bad("devices.mode", "\"paths\"".into(), "needs devices.hid or devices.serial paths"));
        }
        Ok(())
    }

    /// The background colour (checked by [`StationConfig::validate`]).
    pub fn background(&self) -> [f32; 3] {
        parse_background(&self.render.background).unwrap_or([1.0; 3])
    }
}

#[cfg(test)]
mod tests;
