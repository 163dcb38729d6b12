//! What the visitor did, once per 1 ms tick: the [`InputFrame`] the perception layer hands
//! the physics step (DESIGN §2, §5). Plain data, serialisable, so a replay can write
//! frames as JSON lines and a test can compare them bit for bit.
//!
//! Screen positions are normalised digitizer coordinates: x from 0 (left edge of the
//! logical range) to 1 (right), y from 0 (top) to 1 (bottom), as the digitizer reports
//! them. Mapping them onto the display (and so to rays) is the station's job.

use crate::clock::Timestamp;

/// The frame of one 1 ms tick.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct InputFrame {
    /// Tick number; tick `k` is at `time = k · tick_ns` on the station clock.
    pub tick: u64,
    /// The tick's time on the station clock.
    pub time: Timestamp,
    /// Every contact on the surface at this tick, plus those that lifted since the last one
    /// (phase [`ContactPhase::Up`], reported once).
    pub contacts: Vec<Contact>,
    /// Gesture events recognised at this tick.
    pub gestures: Vec<GestureEvent>,
    /// The station's attitude from the IMU, when one is attached and has reported.
    pub attitude: Option<Attitude>,
    /// Which streams had no fresh data at this tick.
    pub stale: Staleness,
}

/// Where a contact is in its life.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ContactPhase {
    /// First tick the finger is down.
    Down,
    /// Still down.
    Move,
    /// The finger lifted at this tick (the position is the last one known).
    Up,
}

/// One finger on the surface.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Contact {
    /// Station-assigned identity, unique for the life of a touch (device IDs are reused).
    pub id: u32,
    /// The device's Contact Identifier, as sent.
    pub device_id: i64,
    /// Down, move or up.
    pub phase: ContactPhase,
    /// One Euro filtered position, normalised to the digitizer's logical range.
    pub position: [f64; 2],
    /// Position before filtering, interpolated to the tick.
    pub raw_position: [f64; 2],
    /// Filtered velocity, normalised units per second.
    pub velocity: [f64; 2],
    /// Tip pressure normalised to `[0, 1]`, when the digitizer measures it.
    pub pressure: Option<f64>,
    /// Contact width and height normalised like `position`, when the digitizer reports them.
    pub size: Option<[f64; 2]>,
    /// Seconds since the finger went down.
    pub age_s: f64,
}

impl Contact {
    /// Contact area as an ellipse of the reported width and height, in normalised units²
    /// (`None` when the digitizer gives no size).
    pub fn area(&self) -> Option<f64> {
        self.size.map(|[w, h]| std::f64::consts::FRAC_PI_4 * w * h)
    }
}

/// A recognised gesture. Positions are normalised like [`Contact::position`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum GestureEvent {
    /// A short touch that barely moved; reported when the finger lifts.
    Tap {
        /// The contact.
        id: u32,
        /// Where it touched.
        at: [f64; 2],
    },
    /// A touch held in place long enough (or pressed hard enough) to be a press.
    PressStart {
        /// The contact.
        id: u32,
        /// Where it presses.
        at: [f64; 2],
    },
    /// The pressing finger lifted or moved away.
    PressEnd {
        /// The contact.
        id: u32,
    },
    /// A single finger sliding: reported every tick while it moves.
    Drag {
        /// The contact.
        id: u32,
        /// Where the drag began.
        from: [f64; 2],
        /// Where the finger is now.
        at: [f64; 2],
        /// Movement since the previous tick (the slip vector).
        delta: [f64; 2],
        /// Filtered velocity, per second.
        velocity: [f64; 2],
    },
    /// The dragging finger lifted.
    DragEnd {
        /// The contact.
        id: u32,
        /// Where it lifted.
        at: [f64; 2],
    },
    /// Two or more fingers spreading or closing: the paper's dynamic scaling.
    Pinch {
        /// Centroid of the fingers.
        centre: [f64; 2],
        /// Spread now over spread when the fingers settled (1 = unchanged).
        scale: f64,
        /// Scale now over scale at the previous tick.
        step: f64,
    },
    /// Two or more fingers turning about their centroid.
    Rotate {
        /// Centroid of the fingers.
        centre: [f64; 2],
        /// Turn since the fingers settled, radians, counter-clockwise on screen positive.
        angle_rad: f64,
        /// Turn since the previous tick, radians.
        step_rad: f64,
    },
    /// The multi-finger gesture ended (fewer than two fingers remain).
    MultiEnd,
}

/// The IMU's view of the station.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Attitude {
    /// Unit quaternion `[w, x, y, z]` rotating sensor vectors into a z-up world frame.
    pub quaternion: [f64; 4],
    /// Bias-corrected angular rate in the sensor frame, rad/s.
    pub rate_rad_s: [f64; 3],
    /// Gyroscope bias currently subtracted, rad/s.
    pub gyro_bias_rad_s: [f64; 3],
    /// Whether the IMU is at rest (bias estimation is running).
    pub at_rest: bool,
}

/// Staleness of each input stream at a tick: `true` where the stream's newest sample is
/// older than its allowed age (or no device is attached), so the values are held, not new.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct Staleness {
    /// No touch report within the allowed age.
    pub touch: bool,
    /// No IMU sample within the allowed age.
    pub imu: bool,
}
