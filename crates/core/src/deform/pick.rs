//! Picking on the fabric: which material point (s, t) a screen ray touches. A station
//! turns a fingertip into a load there. Two ways, the first one preferred:
//! - [`SheetDeformation::material_at`]: a visible surface point the renderer already found
//!   (a ray record's key point), mapped back through the exact world → canonical map;
//! - [`SheetDeformation::intersect`]: the ray's first crossing of the deformed
//!   mid-surface, for pixels no frame has shown yet (the first touch, a pixel the cache
//!   never marched). It walks the ray in steps of half the band, so it cannot step over
//!   the band, and bisects the sign change of the normal offset c.

use glam::DVec3;
use selvedge_types::camera::Ray;

use super::canonical_map::{SampleMap, SheetDeformation};

/// Where a ray meets the fabric.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SheetHit {
    /// Distance along the ray, metres.
    pub t: f64,
    /// The world point.
    pub world: [f64; 3],
    /// Material coordinates (s, t) of the mid-surface point hit, metres.
    pub material: [f64; 2],
}

/// Bisections of a bracketed crossing: 2⁻⁴⁰ of a half-band step is far below a micron.
const BISECTIONS: u32 = 40;

impl SheetDeformation<'_> {
    /// The material coordinates of world point `x` when it lies in the fabric's band
    /// (`None` in empty or static space, or where the map did not resolve).
    pub fn material_at(&self, x: DVec3) -> Option<[f64; 2]> {
        match self.map_point(x) {
            SampleMap::Fabric(p) => Some(p.material),
            _ => None,
        }
    }

    /// The first crossing of the deformed mid-surface (c = 0) by `ray` within distances
    /// `[t_near, t_far]`; `None` when it misses the sheet (or the inputs are not finite).
    pub fn intersect(&self, ray: &Ray, t_near: f64, t_far: f64) -> Option<SheetHit> {
        let o = DVec3::new(f64::from(ray.origin.x), f64::from(ray.origin.y), f64::from(ray.origin.z));
        let d = DVec3::new(f64::from(ray.dir.x), f64::from(ray.dir.y), f64::from(ray.dir.z));
        if !(o.is_finite() && d.is_finite() && t_near.is_finite() && t_far.is_finite()) || d.length_squared() == 0.0 {
            return None;
        }
        let d = d.normalize();
        let step = 0.5 * self.rest().sheet().band_m;
        let span = (t_far - t_near).max(0.0);
        // A bound on the walk: a ray through a 10 m scene at a 1 mm band is 20 000 steps.
        let steps = ((span / step).ceil() as usize).min(1_000_000);
        let offset = |t: f64| match self.map_point(o + d * t) {
            SampleMap::Fabric(p) => Some(p.normal_offset),
            _ => None,
        };
        let mut prev: Option<(f64, f64)> = None;
        for k in 0..=steps {
            let t = (t_near + k as f64 * step).min(t_far);
            let here = offset(t).map(|c| (t, c));
            if let (Some((ta, ca)), Some((tb, cb))) = (prev, here) {
                if ca == 0.0 || ca.signum() != cb.signum() {
                    let t_hit = if ca == 0.0 { ta } else { self.bisect(&offset, ta, ca, tb) };
                    let x = o + d * t_hit;
                    let material = self.material_at(x)?;
                    return Some(SheetHit { t: t_hit, world: x.to_array(), material });
                }
            }
            prev = here;
        }
        None
    }

    fn bisect(&self, offset: &impl Fn(f64) -> Option<f64>, mut a: f64, ca: f64, mut b: f64) -> f64 {
        for _ in 0..BISECTIONS {
            let m = 0.5 * (a + b);
            match offset(m) {
                Some(c) if c.signum() == ca.signum() && c != 0.0 => a = m,
                Some(_) => b = m,
                // Left the band between two band samples: cannot happen for a crossing of
                // a continuous surface; keep the bracket's near end.
                None => b = m,
            }
        }
        0.5 * (a + b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;
    use selvedge_types::scene::{DisplacementField, SheetSpec};

    use crate::deform::RestSheet;

    fn sheet() -> SheetSpec {
        SheetSpec {
            width_m: 1.0,
            height_m: 1.4,
            origin_m: [-0.5, -0.7, 0.0],
            s_axis: [1.0, 0.0, 0.0],
            t_axis: [0.0, 1.0, 0.0],
            band_m: 0.02,
            rest_offset: None,
        }
    }

    fn ray(o: [f32; 3], d: [f32; 3]) -> Ray {
        Ray { origin: Vec3::from_array(o), dir: Vec3::from_array(d).normalize() }
    }

    #[test]
    fn hits_the_flat_sheet_where_a_plane_intersection_says() {
        let rest = RestSheet::new(&sheet(), None).unwrap_or_else(|e| panic!("{e}"));
        let zero = DisplacementField::zeros(5, 6, 1.0, 1.4).unwrap_or_else(|e| panic!("{e}"));
        let map = rest.deform(&zero, "zero").unwrap_or_else(|e| panic!("{e}"));
        // From (0.1, 0.2, 2) towards (0.3, −0.1, 0): plane z = 0 at t = |(0.2, −0.3, −2)|.
        let r = ray([0.1, 0.2, 2.0], [0.2, -0.3, -2.0]);
        let hit = map.intersect(&r, 0.0, 5.0).unwrap_or_else(|| panic!("missed"));
        let t_plane = (0.2f64 * 0.2 + 0.3 * 0.3 + 4.0).sqrt();
        assert!((hit.t - t_plane).abs() < 1e-6, "t {} vs {t_plane}", hit.t);
        assert!((hit.material[0] - 0.8).abs() < 1e-6 && (hit.material[1] - 0.6).abs() < 1e-6, "{:?}", hit.material);
        // A ray beside the sheet, or pointing away, misses; NaN is refused.
        assert!(map.intersect(&ray([2.0, 0.0, 2.0], [0.0, 0.0, -1.0]), 0.0, 5.0).is_none());
        assert!(map.intersect(&ray([0.0, 0.0, 2.0], [0.0, 0.0, 1.0]), 0.0, 5.0).is_none());
        assert!(map.intersect(&ray([f32::NAN, 0.0, 2.0], [0.0, 0.0, -1.0]), 0.0, 5.0).is_none());
    }

    #[test]
    fn hits_the_pressed_sheet_at_the_bottom_of_the_dent_and_maps_back() {
        let rest = RestSheet::new(&sheet(), None).unwrap_or_else(|e| panic!("{e}"));
        // A smooth dent 6 cm deep at material (0.5, 0.7) (world origin).
        let depth = |s: f64, t: f64| -0.06 * (-((s - 0.5).powi(2) + (t - 0.7).powi(2)) / (2.0 * 0.1f64.powi(2))).exp();
        let dent = DisplacementField::from_fn(201, 281, 1.0, 1.4, |s, t| [0.0, 0.0, depth(s, t)])
            .unwrap_or_else(|e| panic!("{e}"));
        let map = rest.deform(&dent, "dent").unwrap_or_else(|e| panic!("{e}"));
        let hit = map.intersect(&ray([0.0, 0.0, 2.0], [0.0, 0.0, -1.0]), 0.0, 5.0).unwrap_or_else(|| panic!("missed"));
        assert!((hit.world[2] + 0.06).abs() < 1e-3, "{:?}", hit.world);
        assert!((hit.material[0] - 0.5).abs() < 1e-6 && (hit.material[1] - 0.7).abs() < 1e-6);
        // A grazing ray (3° to the sheet) passes over the near slope of the dent and meets
        // its far slope, on the surface (the walk steps half a band).
        let graze = ray([-0.45, 0.0, 0.01], [1.0, 0.0, -0.05]);
        let g = map.intersect(&graze, 0.0, 3.0).unwrap_or_else(|| panic!("grazing ray missed"));
        assert!(g.world[0] > 0.05 && g.world[0] < 0.3, "{:?}", g.world);
        let on_surface = depth(g.material[0], g.material[1]);
        assert!((g.world[2] - on_surface).abs() < 2e-4, "{:?} vs surface {on_surface}", g.world);
        assert_eq!(map.material_at(DVec3::new(0.0, 0.0, 1.0)), None);
        let m = map.material_at(DVec3::new(0.0, 0.0, -0.06)).unwrap_or_else(|| panic!("not on the fabric"));
        assert!((m[0] - 0.5).abs() < 1e-9 && (m[1] - 0.7).abs() < 1e-9);
    }
}
