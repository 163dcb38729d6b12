//! [`Reshading`]: the trained (rest) radiance of a sample shown under a new normal or a
//! new lighting, radiance · E_shown(n_now) / E_fitted(n_rest) in linear light.
//!
//! Colours in datasets and in the field are sRGB-encoded (DESIGN §8); light adds and
//! scales in linear light, so the factor is applied after decoding and the result encoded
//! again. A sample whose normal and lighting are unchanged keeps its colour bit for bit.

use glam::{DMat3, DVec3};

use super::lighting::SheetLighting;

/// Largest factor a reshaded sample may get (a fit evaluated far from the normals it saw
/// may dip towards zero at the rest normal; the floor and this cap keep the result sane).
pub const MAX_FACTOR: f64 = 8.0;

/// sRGB-encoded value (0..1) → linear light.
#[inline]
pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.040_45 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Linear light → sRGB-encoded value (clamped to 0..1).
#[inline]
pub fn linear_to_srgb(c: f32) -> f32 {
    let c = c.clamp(0.0, 1.0);
    if c <= 0.003_130_8 {
        c * 12.92
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

/// A rest normal carried by deformation gradient `f` (world axes): normalize(F⁻ᵀ n),
/// `n` itself where F = I (bit for bit) or where F is singular.
pub fn deformed_normal(f: DMat3, n: DVec3) -> DVec3 {
    if f == DMat3::IDENTITY {
        return n;
    }
    let m = f.inverse().transpose() * n;
    let l = m.length();
    if l > 0.0 && l.is_finite() {
        m / l
    } else {
        n
    }
}

/// d(linear)/d(encoded) of [`srgb_to_linear`] at `c`.
#[inline]
pub fn srgb_to_linear_derivative(c: f32) -> f32 {
    if c <= 0.040_45 {
        1.0 / 12.92
    } else {
        2.4 / 1.055 * ((c + 0.055) / 1.055).powf(1.4)
    }
}

/// d(encoded)/d(linear) of [`linear_to_srgb`] at `c` (0 where it clamps).
#[inline]
pub fn linear_to_srgb_derivative(c: f32) -> f32 {
    if !(0.0..=1.0).contains(&c) {
        0.0
    } else if c <= 0.003_130_8 {
        12.92
    } else {
        1.055 / 2.4 * c.powf(1.0 / 2.4 - 1.0)
    }
}

/// Backward of [`deformed_normal`]: given dL/d(n_now), dL/dF and dL/dn. With
/// m = F⁻ᵀ n and n_now = m / |m|: dL/dm = (I − n_now n_nowᵀ) dL/dn_now / |m|, and with
/// q = F⁻¹ dL/dm, dL/dF = −m qᵀ, dL/dn = q (from d(F⁻ᵀ) = −F⁻ᵀ dFᵀ F⁻ᵀ). Zero where F is
/// singular or the normal degenerate (the forward map falls back to n there).
pub fn deformed_normal_backward(f: DMat3, n: DVec3, d_now: DVec3) -> (DMat3, DVec3) {
    let det = f.determinant();
    if !(det.is_finite() && det.abs() > 1e-300) {
        return (DMat3::ZERO, DVec3::ZERO);
    }
    let f_inv = f.inverse();
    let m = f_inv.transpose() * n;
    let l = m.length();
    if !(l > 0.0 && l.is_finite()) {
        return (DMat3::ZERO, DVec3::ZERO);
    }
    let now = m / l;
    let d_m = (d_now - now * now.dot(d_now)) / l;
    let q = f_inv * d_m;
    (-DMat3::from_cols(m * q.x, m * q.y, m * q.z), q)
}

/// The lighting a model was fitted under and the lighting it is shown under.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reshading {
    /// The lighting of the training images (divides out the rest shading).
    pub fitted: SheetLighting,
    /// The lighting to show: the fitted one, or a relit room ([`SheetLighting::rotated`]).
    pub shown: SheetLighting,
    relit: bool,
}

impl Reshading {
    /// Shows the model under the lighting it was fitted under.
    pub fn new(fitted: SheetLighting) -> Self {
        Reshading { fitted, shown: fitted, relit: false }
    }

    /// Shows the model under `shown` instead.
    pub fn relit(fitted: SheetLighting, shown: SheetLighting) -> Self {
        Reshading { fitted, shown, relit: shown != fitted }
    }

    /// The per-channel factor for a sample seen along world direction `dir_world` whose
    /// canonical point has rest normal `n_rest` (world axes, seen along the canonical
    /// direction `dir_canonical`) and whose normal is now `n_now`. Each normal is turned
    /// to the side its ray sees. Exactly 1 when nothing changed; 1 for non-finite input.
    pub fn factor(&self, n_rest: DVec3, dir_canonical: DVec3, n_now: DVec3, dir_world: DVec3) -> [f64; 3] {
        if !self.relit && n_rest == n_now && dir_canonical == dir_world {
            return [1.0; 3];
        }
        let facing = |n: DVec3, d: DVec3| if n.dot(d) > 0.0 { -n } else { n };
        let (a, b) = (facing(n_rest, dir_canonical), facing(n_now, dir_world));
        if !(a.is_finite() && b.is_finite()) {
            return [1.0; 3];
        }
        let (e_rest, e_now, floor) = (self.fitted.irradiance(a), self.shown.irradiance(b), self.fitted.floor());
        let mut k = [1.0; 3];
        for c in 0..3 {
            let num = e_now[c].max(floor[c]);
            let den = e_rest[c].max(floor[c]);
            let f = num / den;
            k[c] = if f.is_finite() { f.clamp(0.0, MAX_FACTOR) } else { 1.0 };
        }
        k
    }

    /// Backward of [`factor`](Self::factor): given dL/dk per channel, dL/dn_rest and
    /// dL/dn_now (the facing sign is piecewise constant; channels whose ratio sits on the
    /// floor or the clamp pass nothing back).
    pub fn factor_backward(
        &self,
        n_rest: DVec3,
        dir_canonical: DVec3,
        n_now: DVec3,
        dir_world: DVec3,
        d_factor: [f64; 3],
    ) -> (DVec3, DVec3) {
        let sign = |n: DVec3, d: DVec3| if n.dot(d) > 0.0 { -1.0 } else { 1.0 };
        let (sa, sb) = (sign(n_rest, dir_canonical), sign(n_now, dir_world));
        let (a, b) = (sa * n_rest, sb * n_now);
        if !(a.is_finite() && b.is_finite()) {
            return (DVec3::ZERO, DVec3::ZERO);
        }
        let (e_rest, e_now, floor) = (self.fitted.irradiance(a), self.shown.irradiance(b), self.fitted.floor());
        let (g_rest, g_now) = (self.fitted.irradiance_gradient(a), self.shown.irradiance_gradient(b));
        let (mut d_rest, mut d_now) = (DVec3::ZERO, DVec3::ZERO);
        for c in 0..3 {
            let num = e_now[c].max(floor[c]);
            let den = e_rest[c].max(floor[c]);
            let k = num / den;
            if !(k.is_finite() && k > 0.0 && k < MAX_FACTOR) {
                continue;
            }
            if e_now[c] > floor[c] {
                d_now += sb * d_factor[c] / den * g_now[c];
            }
            if e_rest[c] > floor[c] {
                d_rest -= sa * d_factor[c] * k / den * g_rest[c];
            }
        }
        (d_rest, d_now)
    }

    /// Backward of [`apply`](Self::apply): given dL/d(out), dL/d(rgb) and dL/d(factor).
    pub fn apply_backward(rgb: [f32; 3], factor: [f64; 3], d_out: [f32; 3]) -> ([f32; 3], [f64; 3]) {
        let mut d_rgb = [0f32; 3];
        let mut d_factor = [0f64; 3];
        for c in 0..3 {
            let lin = srgb_to_linear(rgb[c]);
            let scaled = (f64::from(lin) * factor[c]) as f32;
            let g = d_out[c] * linear_to_srgb_derivative(scaled);
            d_rgb[c] = g * factor[c] as f32 * srgb_to_linear_derivative(rgb[c]);
            d_factor[c] = f64::from(g) * f64::from(lin);
        }
        (d_rgb, d_factor)
    }

    /// An sRGB-encoded colour with `factor` applied in linear light; unchanged (bit for
    /// bit) when every factor is 1.
    pub fn apply(rgb: [f32; 3], factor: [f64; 3]) -> [f32; 3] {
        if factor == [1.0; 3] {
            return rgb;
        }
        let mut out = rgb;
        for c in 0..3 {
            out[c] = linear_to_srgb((f64::from(srgb_to_linear(rgb[c])) * factor[c]) as f32);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn room() -> SheetLighting {
        // Ambient plus light from +x+z (the l ≤ 1 bands of a directional light).
        let mut l = SheetLighting::uniform([0.6; 3]);
        l.coefficients[3] = [-0.4; 3]; // −0.4886·x · (−0.4) → brighter towards +x
        l.coefficients[2] = [0.3; 3];
        l
    }

    #[test]
    fn srgb_round_trips() {
        for i in 0..=255 {
            let c = i as f32 / 255.0;
            assert!((linear_to_srgb(srgb_to_linear(c)) - c).abs() < 1e-5);
        }
    }

    #[test]
    fn unchanged_normals_keep_their_colour_bit_for_bit() {
        let r = Reshading::new(room());
        let n = DVec3::new(0.1, 0.2, 0.97).normalize();
        let d = DVec3::new(0.0, 0.0, -1.0);
        assert_eq!(r.factor(n, d, n, d), [1.0; 3]);
        assert_eq!(Reshading::apply([0.3, 0.5, 0.7], [1.0; 3]), [0.3, 0.5, 0.7]);
    }

    #[test]
    fn a_normal_turned_away_from_the_light_darkens_and_towards_it_brightens() {
        let r = Reshading::new(room());
        let d = DVec3::new(0.0, 0.0, -1.0);
        let away = r.factor(DVec3::Z, d, DVec3::new(-0.5, 0.0, 0.87).normalize(), d);
        let towards = r.factor(DVec3::Z, d, DVec3::new(0.5, 0.0, 0.87).normalize(), d);
        assert!(away[0] < 0.9 && towards[0] > 1.1, "{away:?} {towards:?}");
        let c = Reshading::apply([0.5; 3], away);
        assert!(c[0] < 0.5);
    }

    #[test]
    fn the_side_a_ray_sees_decides_the_normal() {
        // Seen from behind, a normal is flipped: a sheet lit from the front stays dark
        // on its back whichever way its normal was stored.
        let r = Reshading::new(room());
        let back = DVec3::new(0.0, 0.0, 1.0);
        let f1 = r.factor(DVec3::Z, back, DVec3::new(0.3, 0.0, 0.95).normalize(), back);
        let f2 = r.factor(-DVec3::Z, back, -DVec3::new(0.3, 0.0, 0.95).normalize(), back);
        assert_eq!(f1, f2);
    }

    #[test]
    fn hostile_inputs_give_finite_bounded_factors() {
        let mut dark = room();
        dark.coefficients[0] = [0.0; 3]; // mean 0: the floor takes over
        for r in [Reshading::new(room()), Reshading::new(dark), Reshading::relit(room(), dark)] {
            for (a, b) in [
                (DVec3::Z, DVec3::splat(f64::NAN)),
                (DVec3::splat(f64::INFINITY), DVec3::Z),
                (DVec3::Z, -DVec3::Z),
                (DVec3::ZERO, DVec3::X),
            ] {
                let k = r.factor(a, DVec3::NEG_Z, b, DVec3::NEG_Z);
                assert!(k.iter().all(|v| v.is_finite() && (0.0..=MAX_FACTOR).contains(v)), "{k:?}");
                assert!(Reshading::apply([0.5; 3], k).iter().all(|v| v.is_finite() && (0.0..=1.0).contains(v)));
            }
        }
    }

    /// The whole reshading chain, colour and F in, shaded colour out, against central
    /// differences (F far from I, a tilted rest normal, a brightening and a darkening
    /// turn).
    #[test]
    fn reshading_backward_matches_finite_differences() {
        let r = Reshading::new(room());
        let n_rest = DVec3::new(0.1, -0.2, 0.97).normalize();
        let (d_c, d_w) = (DVec3::new(0.1, 0.0, -1.0).normalize(), DVec3::new(0.0, 0.1, -1.0).normalize());
        let rgb = [0.3f32, 0.55, 0.8];
        let weights = [0.7f64, -0.4, 0.9];
        for f in [
            DMat3::from_cols(DVec3::new(1.0, 0.0, 0.3), DVec3::new(0.0, 1.0, -0.2), DVec3::Z),
            DMat3::from_cols(DVec3::new(1.05, 0.1, -0.4), DVec3::new(-0.05, 0.97, 0.25), DVec3::new(0.0, 0.1, 1.0)),
        ] {
            let loss = |f: DMat3, n: DVec3, rgb: [f32; 3]| -> f64 {
                let k = r.factor(n, d_c, deformed_normal(f, n), d_w);
                let out = Reshading::apply(rgb, k);
                (0..3).map(|c| weights[c] * f64::from(out[c])).sum()
            };
            let now = deformed_normal(f, n_rest);
            let k = r.factor(n_rest, d_c, now, d_w);
            let (d_rgb, d_k) = Reshading::apply_backward(rgb, k, weights.map(|w| w as f32));
            let (d_rest, d_now) = r.factor_backward(n_rest, d_c, now, d_w, d_k);
            let (d_f, d_n) = deformed_normal_backward(f, n_rest, d_now);
            let d_n = d_n + d_rest;
            // The shaded colour is f32: a step of 1e-3 keeps its rounding below the check.
            let h = 1e-3;
            for j in 0..3 {
                for i in 0..3 {
                    let (mut fp, mut fm) = (f, f);
                    fp.col_mut(j)[i] += h;
                    fm.col_mut(j)[i] -= h;
                    let fd = (loss(fp, n_rest, rgb) - loss(fm, n_rest, rgb)) / (2.0 * h);
                    assert!(
                        (fd - d_f.col(j)[i]).abs() < 2e-3 * (1.0 + fd.abs()),
                        "F[{i}][{j}]: fd {fd} vs {}",
                        d_f.col(j)[i]
                    );
                }
                let (mut np, mut nm) = (n_rest, n_rest);
                np[j] += h;
                nm[j] -= h;
                let fd = (loss(f, np, rgb) - loss(f, nm, rgb)) / (2.0 * h);
                assert!((fd - d_n[j]).abs() < 2e-3 * (1.0 + fd.abs()), "n[{j}]: fd {fd} vs {}", d_n[j]);
                let (mut cp, mut cm) = (rgb, rgb);
                cp[j] += 1e-3;
                cm[j] -= 1e-3;
                let fd = (loss(f, n_rest, cp) - loss(f, n_rest, cm)) / 2e-3;
                assert!(
                    (fd - f64::from(d_rgb[j])).abs() < 2e-3 * (1.0 + fd.abs()),
                    "rgb[{j}]: fd {fd} vs {}",
                    d_rgb[j]
                );
            }
        }
    }
}
