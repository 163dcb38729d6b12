//! [`SheetLighting`]: the irradiance of the room at a surface normal, as second-order
//! real spherical harmonics per colour channel (9 × 3 numbers). Irradiance is the
//! clamped-cosine convolution of the incoming light, which keeps almost all of its
//! energy in bands l ≤ 2 (Ramamoorthi & Hanrahan 2001): a directional light plus ambient,
//! an area light or a sky are all represented to a few per cent.

use glam::{DMat3, DVec3};

/// Number of coefficients of bands l = 0, 1, 2.
pub const SH2_COEFFS: usize = 9;

/// The band l of each of the 9 coefficients.
pub const SH2_BAND: [u32; SH2_COEFFS] = [0, 1, 1, 1, 2, 2, 2, 2, 2];

/// The 9 real SH basis functions (the same convention as the view encoding,
/// [`crate::field::sh`]) at unit direction `n`.
#[inline]
pub fn sh2_basis(n: DVec3) -> [f64; SH2_COEFFS] {
    let (x, y, z) = (n.x, n.y, n.z);
    [
        0.282_094_791_773_878_1,
        -0.488_602_511_902_919_9 * y,
        0.488_602_511_902_919_9 * z,
        -0.488_602_511_902_919_9 * x,
        1.092_548_430_592_079_3 * x * y,
        -1.092_548_430_592_079_3 * y * z,
        0.315_391_565_252_520_05 * (3.0 * z * z - 1.0),
        -1.092_548_430_592_079_3 * x * z,
        0.546_274_215_296_039_6 * (x * x - y * y),
    ]
}

/// The gradients ∂Y_k/∂(x, y, z) of [`sh2_basis`]'s polynomials at `n`.
#[inline]
pub fn sh2_basis_gradient(n: DVec3) -> [DVec3; SH2_COEFFS] {
    let (x, y, z) = (n.x, n.y, n.z);
    let (c1, c4, c6, c8) =
        (0.488_602_511_902_919_9, 1.092_548_430_592_079_3, 0.315_391_565_252_520_05, 0.546_274_215_296_039_6);
    [
        DVec3::ZERO,
        DVec3::new(0.0, -c1, 0.0),
        DVec3::new(0.0, 0.0, c1),
        DVec3::new(-c1, 0.0, 0.0),
        DVec3::new(c4 * y, c4 * x, 0.0),
        DVec3::new(0.0, -c4 * z, -c4 * y),
        DVec3::new(0.0, 0.0, 6.0 * c6 * z),
        DVec3::new(-c4 * z, 0.0, -c4 * x),
        DVec3::new(2.0 * c8 * x, -2.0 * c8 * y, 0.0),
    ]
}

/// A world-space lighting model: irradiance E_c(n) = Σ_k L_{k,c} Y_k(n) for colour
/// channel c at unit normal n (the normal on the side the viewer sees).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SheetLighting {
    /// L_{k,c}: coefficient k (Y_0 … Y_8) of channel c (r, g, b).
    pub coefficients: [[f32; 3]; SH2_COEFFS],
}

impl SheetLighting {
    /// Irradiance that is the same from every direction (`level` per channel).
    pub fn uniform(level: [f32; 3]) -> Self {
        let mut coefficients = [[0.0; 3]; SH2_COEFFS];
        let y0 = sh2_basis(DVec3::Z)[0] as f32;
        coefficients[0] = level.map(|v| v / y0);
        SheetLighting { coefficients }
    }

    /// E(n) per channel at unit normal `n` (not clamped: see [`Self::floor`]).
    pub fn irradiance(&self, n: DVec3) -> [f64; 3] {
        let y = sh2_basis(n);
        let mut e = [0.0; 3];
        for (k, yk) in y.iter().enumerate() {
            for (c, ec) in e.iter_mut().enumerate() {
                *ec += f64::from(self.coefficients[k][c]) * yk;
            }
        }
        e
    }

    /// ∇E_c(n) per channel (the gradient of [`irradiance`](Self::irradiance)'s
    /// polynomial, not projected onto the sphere).
    pub fn irradiance_gradient(&self, n: DVec3) -> [DVec3; 3] {
        let y = sh2_basis_gradient(n);
        let mut g = [DVec3::ZERO; 3];
        for (k, yk) in y.iter().enumerate() {
            for (c, gc) in g.iter_mut().enumerate() {
                *gc += f64::from(self.coefficients[k][c]) * *yk;
            }
        }
        g
    }

    /// The mean irradiance over all normals per channel (L_0 · Y_0).
    pub fn mean(&self) -> [f64; 3] {
        let y0 = sh2_basis(DVec3::Z)[0];
        self.coefficients[0].map(|v| f64::from(v) * y0)
    }

    /// The smallest irradiance a shading ratio divides by, per channel: 1 % of the mean
    /// (a fit may dip below zero far from the normals it saw).
    pub fn floor(&self) -> [f64; 3] {
        self.mean().map(|m| 0.01 * m.abs().max(1e-6))
    }

    /// The same room turned by rotation `r` (world axes): E'(n) = E(rᵀ n), so a light
    /// that came from direction l now comes from r·l. Rotations keep each band, so the
    /// rotated lighting is again exactly second order; its coefficients are found by least
    /// squares on a spread of normals (exact up to rounding).
    pub fn rotated(&self, r: DMat3) -> SheetLighting {
        let rt = r.transpose();
        let dirs = fibonacci_sphere(256);
        let mut ata = [[0.0f64; SH2_COEFFS]; SH2_COEFFS];
        let mut atb = [[0.0f64; 3]; SH2_COEFFS];
        for d in &dirs {
            let y = sh2_basis(*d);
            let e = self.irradiance(rt * *d);
            for a in 0..SH2_COEFFS {
                for b in 0..SH2_COEFFS {
                    ata[a][b] += y[a] * y[b];
                }
                for c in 0..3 {
                    atb[a][c] += y[a] * e[c];
                }
            }
        }
        let mut coefficients = [[0.0f32; 3]; SH2_COEFFS];
        for c in 0..3 {
            let rhs: Vec<f64> = (0..SH2_COEFFS).map(|a| atb[a][c]).collect();
            let x = solve_symmetric(&ata, &rhs)
                .unwrap_or_else(|| (0..SH2_COEFFS).map(|k| f64::from(self.coefficients[k][c])).collect());
            for k in 0..SH2_COEFFS {
                coefficients[k][c] = x[k] as f32;
            }
        }
        SheetLighting { coefficients }
    }
}

/// `n` roughly evenly spread unit vectors (a Fibonacci lattice on the sphere).
pub(crate) fn fibonacci_sphere(n: usize) -> Vec<DVec3> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let phi = golden * i as f64;
            DVec3::new(r * phi.cos(), r * phi.sin(), z)
        })
        .collect()
}

/// Solves the small symmetric positive definite system `a x = b` by Cholesky; `None`
/// when `a` is not positive definite (or not finite).
pub(crate) fn solve_symmetric<const N: usize>(a: &[[f64; N]; N], b: &[f64]) -> Option<Vec<f64>> {
    let mut l = [[0.0f64; N]; N];
    for i in 0..N {
        for j in 0..=i {
            let mut s = a[i][j];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            if i == j {
                if !(s > 0.0 && s.is_finite()) {
                    return None;
                }
                l[i][i] = s.sqrt();
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    let mut y = vec![0.0; N];
    for i in 0..N {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i][k] * y[k];
        }
        y[i] = s / l[i][i];
    }
    let mut x = vec![0.0; N];
    for i in (0..N).rev() {
        let mut s = y[i];
        for k in i + 1..N {
            s -= l[k][i] * x[k];
        }
        x[i] = s / l[i][i];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Irradiance of ambient `a` plus a directional light of strength `d` from `l`: the
    /// generator's lighting model, which SH2 approximates (to ~5 % at the terminator).
    fn directional(n: DVec3, l: DVec3, a: f64, d: f64) -> f64 {
        a + d * n.dot(l).max(0.0)
    }

    #[test]
    fn basis_matches_the_view_encoding() {
        let mut out = [0f32; 16];
        for d in fibonacci_sphere(20) {
            crate::field::sh::sh_degree4(d.as_vec3().to_array(), &mut out);
            for (k, y) in sh2_basis(d).iter().enumerate() {
                assert!((*y as f32 - out[k]).abs() < 1e-6, "coefficient {k}");
            }
        }
    }

    #[test]
    fn uniform_lighting_is_the_same_everywhere_and_survives_rotation() {
        let l = SheetLighting::uniform([0.5, 0.6, 0.7]);
        let r = DMat3::from_rotation_y(0.7) * DMat3::from_rotation_x(-0.3);
        for n in fibonacci_sphere(30) {
            let e = l.rotated(r).irradiance(n);
            for (c, v) in [0.5, 0.6, 0.7].iter().enumerate() {
                assert!((e[c] - v).abs() < 1e-5);
            }
        }
    }

    #[test]
    fn rotating_the_room_moves_the_light() {
        // Project a directional light onto SH2, rotate the projection, and compare with
        // the projection of the rotated light.
        let project = |l: DVec3| {
            let dirs = fibonacci_sphere(4000);
            let mut coefficients = [[0.0f32; 3]; SH2_COEFFS];
            let w = 4.0 * std::f64::consts::PI / dirs.len() as f64;
            for d in &dirs {
                let e = directional(*d, l, 0.3, 0.75);
                for (k, y) in sh2_basis(*d).iter().enumerate() {
                    for c in 0..3 {
                        coefficients[k][c] += (w * e * y) as f32;
                    }
                }
            }
            SheetLighting { coefficients }
        };
        let l = DVec3::new(-0.55, 0.45, 0.70).normalize();
        let r = DMat3::from_rotation_z(0.9) * DMat3::from_rotation_x(0.4);
        let (a, b) = (project(l).rotated(r), project(r * l));
        for n in fibonacci_sphere(50) {
            assert!((a.irradiance(n)[0] - b.irradiance(n)[0]).abs() < 2e-3);
        }
        // And the projection itself is close to the light it came from.
        let p = project(l);
        let worst = fibonacci_sphere(200)
            .iter()
            .map(|n| (p.irradiance(*n)[1] - directional(*n, l, 0.3, 0.75)).abs())
            .fold(0.0, f64::max);
        assert!(worst < 0.1, "SH2 of a directional light is off by {worst}");
    }
}
