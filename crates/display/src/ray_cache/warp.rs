//! Camera motion, forward and back: the cached surface points splatted into the new
//! view with a z-test, the inverse warp's fixed point for the pixels no splat reached,
//! and the image rectangle a world box projects to.

use glam::Vec3;
use rayon::prelude::*;
use selvedge_core::render::RayRecord;
use selvedge_types::camera::{Aabb, Projection};

use super::NONE;

/// The image rectangle [x0, y0, x1, y1] (pixels, padded by one) holding the
/// projection of box `b`, or `None` when a corner is not in front of the camera.
pub(super) fn image_rect(proj: &Projection, b: &Aabb) -> Option<[f32; 4]> {
    let mut r = [f32::INFINITY, f32::INFINITY, f32::NEG_INFINITY, f32::NEG_INFINITY];
    for k in 0..8 {
        let c = Vec3::new(
            if k & 1 == 0 { b.min.x } else { b.max.x },
            if k & 2 == 0 { b.min.y } else { b.max.y },
            if k & 4 == 0 { b.min.z } else { b.max.z },
        );
        let ([x, y], _) = proj.project(c)?;
        r = [r[0].min(x), r[1].min(y), r[2].max(x), r[3].max(y)];
    }
    Some([r[0] - 1.0, r[1] - 1.0, r[2] + 1.0, r[3] + 1.0])
}

/// The cached surface points splatted into the new view: where each lands (continuous
/// pixel position and distance; NaN where it is not a hit, lies in a dirty box or is not
/// in front of the camera) and, per pixel, the nearest one landing there (z-test).
pub(super) struct Splat {
    pub(super) w: usize,
    pub(super) h: usize,
    pub(super) landed: Vec<([f32; 2], f32)>,
    zbuf: Vec<f32>,
    winner: Vec<u32>,
}

impl Splat {
    pub(super) fn new(entries: &[RayRecord], proj: &Projection, boxes: &[Aabb], w: usize, h: usize) -> Self {
        let landed: Vec<([f32; 2], f32)> = entries
            .par_iter()
            .map(|e| {
                let k = Vec3::from_array(e.key_world);
                if !e.is_hit() || boxes.iter().any(|b| b.contains(k)) {
                    return ([f32::NAN; 2], f32::INFINITY);
                }
                proj.project(k).unwrap_or(([f32::NAN; 2], f32::INFINITY))
            })
            .collect();
        let mut splat = Splat { w, h, landed, zbuf: vec![f32::INFINITY; w * h], winner: vec![NONE; w * h] };
        for q in 0..splat.landed.len() {
            let ([x, y], dist) = splat.landed[q];
            if let Some(p) = splat.pixel_at(x, y) {
                if dist < splat.zbuf[p] {
                    splat.zbuf[p] = dist;
                    splat.winner[p] = q as u32;
                }
            }
        }
        splat
    }

    /// The pixel holding continuous image point (x, y), if inside the image.
    fn pixel_at(&self, x: f32, y: f32) -> Option<usize> {
        (x >= 0.0 && y >= 0.0 && x < self.w as f32 && y < self.h as f32)
            .then(|| (y as usize).min(self.h - 1) * self.w + (x as usize).min(self.w - 1))
    }

    pub(super) fn centre(&self, q: usize) -> [f32; 2] {
        [(q % self.w) as f32 + 0.5, (q / self.w) as f32 + 0.5]
    }

    /// The entry pixel `p` sees now: the splat that won it, else the inverse warp's fixed
    /// point — step back from `p` by the motion of the entry currently reached, up to
    /// `iterations` times, while entries land somewhere.
    pub(super) fn source(&self, p: usize, iterations: usize) -> Option<usize> {
        if self.winner[p] != NONE {
            return Some(self.winner[p] as usize);
        }
        let c = self.centre(p);
        let (mut cur, mut found) = (p, None);
        for _ in 0..iterations {
            let [x, y] = self.landed[cur].0;
            if x.is_nan() {
                break;
            }
            let cc = self.centre(cur);
            let Some(next) = self.pixel_at(c[0] - (x - cc[0]), c[1] - (y - cc[1])) else { break };
            if self.landed[next].0[0].is_nan() {
                break;
            }
            cur = next;
            found = Some(next);
        }
        found
    }

    /// The nearest splatted surface distance in the 3×3 pixels around (i, j).
    pub(super) fn nearest_around(&self, i: usize, j: usize) -> f32 {
        let mut near = f32::INFINITY;
        for dj in -1i64..=1 {
            for di in -1i64..=1 {
                let (x, y) = (i as i64 + di, j as i64 + dj);
                if x >= 0 && y >= 0 && (x as usize) < self.w && (y as usize) < self.h {
                    near = near.min(self.zbuf[y as usize * self.w + x as usize]);
                }
            }
        }
        near
    }
}
