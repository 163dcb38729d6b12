//! The fabric's deformation at one instant: what the physics step hands the renderer
//! (DESIGN §2). Plain data, so it travels over a latest-value channel, can be recorded
//! and replayed.

use crate::clock::Timestamp;
use crate::scene::DisplacementField;

/// A rectangle of material coordinates (s, t) on the sheet, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MaterialRegion {
    /// Smallest s.
    pub s_min: f64,
    /// Largest s.
    pub s_max: f64,
    /// Smallest t.
    pub t_min: f64,
    /// Largest t.
    pub t_max: f64,
}

impl MaterialRegion {
    /// Whether (s, t) lies inside or on the rectangle.
    pub fn contains(&self, s: f64, t: f64) -> bool {
        (self.s_min..=self.s_max).contains(&s) && (self.t_min..=self.t_max).contains(&t)
    }

    /// The smallest rectangle containing both.
    pub fn union(&self, other: &MaterialRegion) -> MaterialRegion {
        MaterialRegion {
            s_min: self.s_min.min(other.s_min),
            s_max: self.s_max.max(other.s_max),
            t_min: self.t_min.min(other.t_min),
            t_max: self.t_max.max(other.t_max),
        }
    }
}

/// Where a deformation changed since the previous state, so a ray cache re-marches only
/// the rays that see it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SheetChange {
    /// Assume all of the sheet (the first state, or a producer that does not track changes).
    Everywhere,
    /// Only inside this material rectangle.
    Within(MaterialRegion),
    /// Nowhere: no displacement moved by more than the producer's threshold.
    Nowhere,
}

/// The sheet's displacement from its rest shape at `time`: the field the renderer maps
/// every sample through, with the part of the sheet that changed since the previous state.
#[derive(Debug, Clone, PartialEq)]
pub struct DeformationState {
    /// When the physics step that produced this state ran (station or replay clock).
    pub time: Timestamp,
    /// Displacement u(s, t) from the rest shape, sheet frame, over the whole sheet.
    pub displacement: DisplacementField,
    /// What changed since the previous state.
    pub dirty: SheetChange,
}

impl DeformationState {
    /// A state whose whole sheet counts as changed.
    pub fn new(time: Timestamp, displacement: DisplacementField) -> Self {
        DeformationState { time, displacement, dirty: SheetChange::Everywhere }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn regions_contain_and_unite() {
        let a = MaterialRegion { s_min: 0.1, s_max: 0.3, t_min: 0.0, t_max: 0.2 };
        let b = MaterialRegion { s_min: 0.2, s_max: 0.5, t_min: 0.4, t_max: 0.6 };
        assert!(a.contains(0.1, 0.2) && !a.contains(0.31, 0.1));
        let u = a.union(&b);
        assert_eq!(u, MaterialRegion { s_min: 0.1, s_max: 0.5, t_min: 0.0, t_max: 0.6 });
        let f = DisplacementField::zeros(2, 2, 1.0, 1.0).unwrap_or_else(|e| panic!("{e}"));
        let s = DeformationState::new(Timestamp(5), f);
        assert!(s.dirty == SheetChange::Everywhere && s.time == Timestamp(5));
    }
}
