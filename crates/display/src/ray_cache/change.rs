//! What changed in the scene between two frames: world boxes whose rays must be
//! re-marched, from the physics' dirty material region under the old and new field.

use glam::{DVec3, Vec3};
use selvedge_core::deform::SheetDeformation;
use selvedge_types::camera::{Aabb, Ray};
use selvedge_types::{MaterialRegion, SheetChange};

/// Padding of the dirty boxes [`SceneChange::deformation`] makes (metres): far above the
/// f32 rounding of a sample point, far below a pixel footprint.
pub const DIRTY_PAD_M: f64 = 1e-3;

/// What changed in the scene since the cached frame.
#[derive(Debug, Clone, PartialEq)]
pub enum SceneChange {
    /// Nothing: only the camera may have moved.
    Unchanged,
    /// The scene changed only inside these world boxes (every ray through one is
    /// re-marched); an empty list is [`SceneChange::Unchanged`].
    Dirty(Vec<Aabb>),
    /// Anything may have changed (a new model, a scene reload): re-march every pixel.
    Everything,
}

impl SceneChange {
    /// The change of a deformation step from `previous` to `current` (two deformations
    /// of the same rest sheet; after a static frame, `previous` is the rest sheet deformed
    /// by a zero field), given `DeformationState::dirty`: the world boxes of the changed
    /// region's band under both, the fabric's old and new places
    /// ([`SheetDeformation::region_bounds`]), padded by [`DIRTY_PAD_M`].
    pub fn deformation(
        previous: &SheetDeformation<'_>,
        current: &SheetDeformation<'_>,
        dirty: &SheetChange,
    ) -> SceneChange {
        let region = match dirty {
            SheetChange::Nowhere => return SceneChange::Unchanged,
            SheetChange::Within(r) => *r,
            SheetChange::Everywhere => MaterialRegion {
                s_min: f64::NEG_INFINITY,
                s_max: f64::INFINITY,
                t_min: f64::NEG_INFINITY,
                t_max: f64::INFINITY,
            },
        };
        let boxes: Vec<Aabb> = [previous, current]
            .iter()
            .filter_map(|d| d.region_bounds(&region, DIRTY_PAD_M))
            .map(|(lo, hi)| to_box(lo, hi))
            .collect();
        if boxes.is_empty() {
            SceneChange::Unchanged
        } else {
            SceneChange::Dirty(boxes)
        }
    }
}

/// An f64 box as an f32 one, rounded outwards.
fn to_box(lo: DVec3, hi: DVec3) -> Aabb {
    let down = |v: f64| {
        let f = v as f32;
        if f64::from(f) > v {
            f.next_down()
        } else {
            f
        }
    };
    let up = |v: f64| {
        let f = v as f32;
        if f64::from(f) < v {
            f.next_up()
        } else {
            f
        }
    };
    Aabb::new(Vec3::new(down(lo.x), down(lo.y), down(lo.z)), Vec3::new(up(hi.x), up(hi.y), up(hi.z)))
}
pub(crate) fn hits_any(ray: &Ray, boxes: &[Aabb]) -> bool {
    boxes.iter().any(|b| b.intersect(ray).is_some())
}
