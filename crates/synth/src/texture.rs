//! The tapestry's colours: a procedural design evaluated analytically at material
//! coordinates (s, t) in metres, as sRGB-encoded albedo.
//!
//! Layout (for the 1.0 m × 1.4 m sheet; it scales to other sizes except for thread and
//! motif sizes, which are physical): an indigo field woven in 2/2 twill (threads 3.0 mm
//! along s, 2.6 mm along t, with abrash — the slight horizontal banding of hand-dyed weft
//! wool), a border of guard stripes and a madder-red band with gold lozenges and corner
//! rosettes, and embroidery in satin stitch (2.2 mm wide, 7 mm long stitches) on top: a
//! lobed central medallion with a rosette and a ring of leaves, two diamond pendants,
//! four corner spandrels and a lattice of small flowers. The back shows the same design
//! darker and duller, in the reversed twill.

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

/// An sRGB colour, components in [0, 1].
pub type Srgb = [f32; 3];

const WALNUT: Srgb = [0.28, 0.19, 0.12];
const WELD: Srgb = [0.83, 0.63, 0.24];
const MADDER: Srgb = [0.60, 0.15, 0.12];
const MADDER_DARK: Srgb = [0.38, 0.08, 0.08];
const IVORY: Srgb = [0.90, 0.85, 0.72];
const INDIGO: Srgb = [0.15, 0.21, 0.37];
const INDIGO_DEEP: Srgb = [0.08, 0.11, 0.22];
const LEAF: Srgb = [0.30, 0.43, 0.24];
const ROSE: Srgb = [0.84, 0.48, 0.44];

/// Warp thread pitch (threads run along t, repeat along s), metres.
pub const WARP_PITCH_M: f64 = 0.0030;
/// Weft thread pitch (threads run along s, repeat along t), metres.
pub const WEFT_PITCH_M: f64 = 0.0026;
/// Width of one satin stitch, metres.
pub const STITCH_WIDTH_M: f64 = 0.0022;
/// Length of one satin stitch, metres.
pub const STITCH_LENGTH_M: f64 = 0.0070;

/// Width of the whole border, from the sheet edge to the field, metres.
const BORDER_M: f64 = 0.092;
/// Spacing of the abrash noise knots along t, metres.
const ABRASH_STEP_M: f64 = 0.06;

/// How a region's threads lie.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Stitch {
    /// Part of the twill ground.
    Woven,
    /// Satin-stitch embroidery with stitches along `angle` (radians from +s towards +t).
    Satin(f64),
}

/// The procedural tapestry design for a sheet of a given size.
#[derive(Debug, Clone, PartialEq)]
pub struct TapestryTexture {
    width: f64,
    height: f64,
    seed: u64,
    abrash: Vec<f64>,
}

impl TapestryTexture {
    /// The design for a `width` × `height` metre sheet; `seed` varies only the abrash
    /// banding and the per-thread tone variation, never the layout.
    pub fn new(width: f64, height: f64, seed: u64) -> Self {
        let mut rng = Pcg64::seed_from_u64(seed ^ 0xab7a_5800_0000_0001);
        let knots = (height.max(0.0) / ABRASH_STEP_M).ceil() as usize + 3;
        let abrash = (0..knots).map(|_| rng.gen_range(-1.0..1.0)).collect();
        TapestryTexture { width, height, seed, abrash }
    }

    /// Front-side albedo at material point (s, t), sRGB.
    pub fn albedo(&self, s: f64, t: f64) -> Srgb {
        let (colour, stitch) = self.design(s, t);
        let shade = match stitch {
            Stitch::Woven => self.twill(s, t, 0),
            Stitch::Satin(angle) => self.satin(s, t, angle),
        };
        scale(colour, shade)
    }

    /// Back-side albedo at (s, t): the design's colours darkened and dulled, in the
    /// reversed twill (the back of a weave shows the other thread system).
    pub fn back_albedo(&self, s: f64, t: f64) -> Srgb {
        let (c, _) = self.design(s, t);
        let lum = 0.3 * c[0] + 0.59 * c[1] + 0.11 * c[2];
        let dull = [0.65 * c[0] + 0.35 * lum, 0.65 * c[1] + 0.35 * lum, 0.65 * c[2] + 0.35 * lum];
        scale(dull, 0.55 * self.twill(s, t, 2))
    }

    /// Region colour and stitch type at (s, t).
    fn design(&self, s: f64, t: f64) -> (Srgb, Stitch) {
        let (w, h) = (self.width, self.height);
        let es = s.min(w - s);
        let et = t.min(h - t);
        let e = es.min(et);
        let woven = |c: Srgb| (c, Stitch::Woven);
        if e < 0.010 {
            woven(WALNUT)
        } else if e < 0.016 {
            woven(WELD)
        } else if e < 0.074 {
            self.border_band(s, t, es, et)
        } else if e < 0.080 {
            woven(WELD)
        } else if e < 0.085 {
            woven(MADDER_DARK)
        } else if e < BORDER_M {
            woven(IVORY)
        } else {
            self.field(s - 0.5 * w, t - 0.5 * h)
        }
    }

    /// The madder band of the border: gold lozenges along each side, rosettes in the
    /// corner squares. `es`, `et` are the distances to the nearest s and t edges.
    fn border_band(&self, s: f64, t: f64, es: f64, et: f64) -> (Srgb, Stitch) {
        let (w, h) = (self.width, self.height);
        const MID: f64 = 0.045; // centre line of the band, from the sheet edge
        if es < BORDER_M && et < BORDER_M {
            let cs = if s < 0.5 * w { MID } else { w - MID };
            let ct = if t < 0.5 * h { MID } else { h - MID };
            let (dx, dy) = (s - cs, t - ct);
            let r = dx.hypot(dy);
            if r < 0.029 {
                let th = dy.atan2(dx);
                if r < 0.007 {
                    return (MADDER_DARK, Stitch::Satin(0.0));
                }
                if r < 0.021 * (0.55 + 0.45 * (4.0 * th).cos().abs()) {
                    return (WELD, Stitch::Satin(th));
                }
                if (r - 0.026).abs() < 0.0025 {
                    return (IVORY, Stitch::Satin(th + std::f64::consts::FRAC_PI_2));
                }
            }
            return (MADDER, Stitch::Woven);
        }
        // Along-band coordinate u and across-band distance v from the sheet edge.
        let (u, len, v) = if et <= es { (s, w, et) } else { (t, h, es) };
        let run = (len - 2.0 * BORDER_M).max(1e-3);
        let n = (run / 0.085).round().max(1.0);
        let period = run / n;
        let uu = (u - BORDER_M) / period;
        let du = (uu - uu.floor() - 0.5) * period;
        let dv = v - MID;
        let m = du.abs() / 0.034 + dv.abs() / 0.024;
        if m < 1.0 {
            let inner = du.abs() / 0.021 + dv.abs() / 0.0145;
            let core = du.abs() / 0.008 + dv.abs() / 0.0055;
            let c = if core < 1.0 {
                MADDER_DARK
            } else if inner < 1.0 {
                IVORY
            } else {
                WELD
            };
            return (c, Stitch::Woven);
        }
        if (du.abs() - 0.5 * period).hypot(dv) < 0.0065 {
            return (INDIGO, Stitch::Woven);
        }
        if dv.abs() < 0.0018 {
            return (WELD, Stitch::Woven);
        }
        (MADDER, Stitch::Woven)
    }

    /// The field inside the border; (x, y) relative to the sheet centre.
    fn field(&self, x: f64, y: f64) -> (Srgb, Stitch) {
        if let Some(r) = medallion(x, y) {
            return r;
        }
        let fx = 0.5 * self.width - BORDER_M;
        let fy = 0.5 * self.height - BORDER_M;
        if let Some(r) = spandrel(x - fx.copysign(x), y - fy.copysign(y)) {
            return r;
        }
        if let Some(r) = self.flower(x, y, fx, fy) {
            return r;
        }
        (INDIGO, Stitch::Woven)
    }

    /// Small four-petal flowers on a staggered lattice over the open field.
    fn flower(&self, x: f64, y: f64, fx: f64, fy: f64) -> Option<(Srgb, Stitch)> {
        const A: f64 = 0.105;
        let j = (y / A).round();
        let offset = if (j as i64).rem_euclid(2) == 1 { 0.5 * A } else { 0.0 };
        let i = ((x - offset) / A).round();
        let (px, py) = (i * A + offset, j * A);
        let (dx, dy) = (x - px, y - py);
        let r = dx.hypot(dy);
        if r >= 0.017 {
            return None;
        }
        // Keep the lattice clear of the medallion, pendants, spandrels and border.
        let rho = px.hypot(py / 1.3);
        let near_corner = (px.abs() - fx).hypot(py.abs() - fy) < 0.23;
        if rho < 0.28 || (px.abs() < 0.09 && py.abs() < 0.48) || near_corner {
            return None;
        }
        if px.abs() > fx - 0.03 || py.abs() > fy - 0.03 {
            return None;
        }
        let th = dy.atan2(dx);
        if r < 0.0055 {
            return Some((ROSE, Stitch::Satin(0.0)));
        }
        if r < 0.017 * (0.35 + 0.65 * (2.0 * th).cos().abs()) {
            let c = if (i as i64 + j as i64).rem_euclid(2) == 0 { IVORY } else { WELD };
            return Some((c, Stitch::Satin(th)));
        }
        None
    }

    /// Twill micro-structure: the brightness of the visible thread at (s, t). `phase`
    /// shifts the twill (2 gives the reverse side).
    fn twill(&self, s: f64, t: f64, phase: i64) -> f32 {
        let gs = s / WARP_PITCH_M;
        let gt = t / WEFT_PITCH_M;
        let (fi, fj) = (gs.floor(), gt.floor());
        let (i, j) = (fi as i64, fj as i64);
        let warp_up = (i + j + phase).rem_euclid(4) < 2;
        let (x, tone) = if warp_up {
            (gs - fi, 0.86 * (1.0 + 0.03 * hash_unit(self.seed, i, -1)))
        } else {
            (gt - fj, (1.0 + 0.03 * hash_unit(self.seed, -1, j)) * self.abrash_at(t))
        };
        let p = (std::f64::consts::PI * x).sin();
        let profile = p * (2.0 - p);
        ((0.68 + 0.32 * profile) * tone) as f32
    }

    /// Satin-stitch micro-structure: raised stitches along `angle`, staggered like
    /// brickwork, darker at the needle holes.
    fn satin(&self, s: f64, t: f64, angle: f64) -> f32 {
        let (sn, cs) = angle.sin_cos();
        let along = s * cs + t * sn;
        let across = -s * sn + t * cs;
        let b = across / STITCH_WIDTH_M;
        let row = b.floor();
        let a = along / STITCH_LENGTH_M + 0.37 * row;
        let seg = a.floor();
        let (x, y) = (b - row, a - seg);
        let p = (std::f64::consts::PI * x).sin();
        let profile = p * (2.0 - p);
        let end = y.min(1.0 - y);
        let hole = if end < 0.06 { 0.75 + 0.25 * end / 0.06 } else { 1.0 };
        let tone = 1.0 + 0.03 * hash_unit(self.seed, row as i64, seg as i64);
        ((0.80 + 0.32 * profile) * hole * tone) as f32
    }

    /// Weft brightness factor from the smooth abrash noise along t.
    fn abrash_at(&self, t: f64) -> f64 {
        let g = (t / ABRASH_STEP_M).max(0.0);
        let k = (g.floor() as usize).min(self.abrash.len() - 2);
        let f = (g - k as f64).clamp(0.0, 1.0);
        let f = f * f * (3.0 - 2.0 * f);
        1.0 + 0.05 * (self.abrash[k] + f * (self.abrash[k + 1] - self.abrash[k]))
    }
}

/// The central medallion and its pendants; (x, y) from the sheet centre.
fn medallion(x: f64, y: f64) -> Option<(Srgb, Stitch)> {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, FRAC_PI_8};
    const R0: f64 = 0.205;
    let (ex, ey) = (x, y / 1.3);
    let rho = ex.hypot(ey);
    if rho < R0 * 1.06 {
        let th = ey.atan2(ex);
        let r_edge = R0 * (1.0 + 0.06 * (12.0 * th).cos());
        if rho < r_edge {
            let tangent = y.atan2(x) + FRAC_PI_2;
            if rho > r_edge - 0.010 {
                return Some((WELD, Stitch::Satin(tangent)));
            }
            if rho > r_edge - 0.016 {
                return Some((IVORY, Stitch::Satin(tangent)));
            }
            // Ring of eight leaves between the petals.
            let k = ((th - FRAC_PI_8) / FRAC_PI_4).round();
            let alpha = k * FRAC_PI_4 + FRAC_PI_8;
            let (sa, ca) = alpha.sin_cos();
            let (qx, qy) = (ex - 0.14 * ca, ey - 0.14 * sa);
            let (la, lb) = (qx * ca + qy * sa, -qx * sa + qy * ca);
            if la.abs() < 0.042 && lb.abs() < 0.016 * (1.0 - (la / 0.042).powi(2)) {
                if lb.abs() < 0.002 {
                    return Some((WELD, Stitch::Satin(alpha)));
                }
                return Some((LEAF, Stitch::Satin(alpha + 0.9f64.copysign(lb))));
            }
            // Eight-petal rosette.
            let k2 = (th / FRAC_PI_4).round();
            let beta = k2 * FRAC_PI_4;
            let (sb, cb) = beta.sin_cos();
            let (la, lb) = (ex * cb + ey * sb, -ex * sb + ey * cb);
            if la > 0.024 && la < 0.1 {
                let half = 0.026 * (std::f64::consts::PI * (la - 0.024) / 0.076).sin();
                if lb.abs() < half {
                    let c = if lb.abs() < 0.5 * half && la < 0.075 { ROSE } else { IVORY };
                    return Some((c, Stitch::Satin(beta)));
                }
            }
            if rho < 0.011 {
                return Some((INDIGO_DEEP, Stitch::Satin(1.2)));
            }
            if rho < 0.027 {
                return Some((WELD, Stitch::Satin(0.3)));
            }
            return Some((MADDER, Stitch::Woven));
        }
    }
    // Diamond pendants above and below, hung from the medallion by a gold stem.
    let top = R0 * 1.06 * 1.3;
    let y0 = 0.36f64.copysign(y);
    let m = x.abs() / 0.048 + (y - y0).abs() / 0.068;
    if m < 1.0 {
        if m > 0.78 {
            return Some((WELD, Stitch::Satin(FRAC_PI_4.copysign(x * y))));
        }
        if m < 0.3 {
            return Some((IVORY, Stitch::Satin(FRAC_PI_2)));
        }
        return Some((MADDER, Stitch::Woven));
    }
    if x.abs() < 0.0035 && y.abs() > top - 0.02 && y.abs() < 0.36 - 0.068 {
        return Some((WELD, Stitch::Satin(FRAC_PI_2)));
    }
    None
}

/// A quarter medallion in a field corner; (dx, dy) from the field's corner point.
fn spandrel(dx: f64, dy: f64) -> Option<(Srgb, Stitch)> {
    use std::f64::consts::FRAC_PI_2;
    let r = dx.hypot(dy);
    if r >= 0.18 {
        return None;
    }
    let th = dy.abs().atan2(dx.abs());
    let r_edge = 0.17 + 0.010 * (10.0 * th).cos();
    if r >= r_edge {
        return None;
    }
    let radial = dy.atan2(dx);
    if r > r_edge - 0.009 {
        return Some((WELD, Stitch::Satin(radial + FRAC_PI_2)));
    }
    if (r - 0.12).abs() < 0.004 {
        return Some((ROSE, Stitch::Satin(radial + FRAC_PI_2)));
    }
    if r < 0.016 {
        return Some((MADDER_DARK, Stitch::Satin(0.0)));
    }
    if r < 0.032 {
        return Some((WELD, Stitch::Satin(radial)));
    }
    if r < 0.085 * (0.55 + 0.45 * (6.0 * th).cos().abs()) {
        return Some((IVORY, Stitch::Satin(radial)));
    }
    Some((MADDER, Stitch::Woven))
}

fn scale(c: Srgb, k: f32) -> Srgb {
    [(c[0] * k).min(1.0), (c[1] * k).min(1.0), (c[2] * k).min(1.0)]
}

/// A deterministic value in [−1, 1) for integer coordinates (per-thread tone variation).
fn hash_unit(seed: u64, a: i64, b: i64) -> f64 {
    let mut z = seed ^ (a as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ (b as u64).wrapping_mul(0xc2b2_ae3d_27d4_eb4f);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn design_regions_have_the_expected_colours() {
        let tex = TapestryTexture::new(1.0, 1.4, 0);
        // Hue checks on the region colour (ignoring the thread micro-structure).
        assert_eq!(tex.design(0.005, 0.7).0, WALNUT);
        assert_eq!(tex.design(0.3, 0.5).0, INDIGO);
        assert_eq!(tex.design(0.5, 0.7).0, INDIGO_DEEP);
        assert!(matches!(tex.design(0.5, 0.7).1, Stitch::Satin(_)));
        let border = tex.design(0.5, 0.045 + 0.01);
        assert!(border.0 == MADDER || border.0 == WELD || border.0 == IVORY, "{border:?}");
        // Albedo stays a valid colour everywhere and is deterministic.
        for k in 0..2000 {
            let (s, t) = ((k as f64 * 0.6180339) % 1.0, (k as f64 * 0.7548776) % 1.4);
            let a = tex.albedo(s, t);
            let b = tex.back_albedo(s, t);
            assert!(a.iter().chain(&b).all(|v| (0.0..=1.0).contains(v)), "{a:?} {b:?}");
            assert!(b.iter().sum::<f32>() < a.iter().sum::<f32>() + 1e-6);
            assert_eq!(a, tex.albedo(s, t));
        }
    }

    #[test]
    fn hash_is_in_range() {
        for a in -50..50 {
            let h = hash_unit(7, a, 3 * a);
            assert!((-1.0..1.0).contains(&h));
        }
    }
}
