//! Real spherical harmonics up to degree 4 (16 coefficients, bands l = 0..3) of a unit
//! view direction: the colour network's view encoding.

/// Number of SH coefficients for degree 4 (bands 0..=3).
pub const SH_COEFFS: usize = 16;

/// Evaluates the 16 real SH basis functions at unit direction `d` into `out`.
#[inline]
pub fn sh_degree4(d: [f32; 3], out: &mut [f32]) {
    let [x, y, z] = d;
    let (xx, yy, zz) = (x * x, y * y, z * z);
    out[0] = 0.282_094_79;
    out[1] = -0.488_602_5 * y;
    out[2] = 0.488_602_5 * z;
    out[3] = -0.488_602_5 * x;
    out[4] = 1.092_548_4 * x * y;
    out[5] = -1.092_548_4 * y * z;
    out[6] = 0.315_391_57 * (3.0 * zz - 1.0);
    out[7] = -1.092_548_4 * x * z;
    out[8] = 0.546_274_2 * (xx - yy);
    out[9] = -0.590_043_6 * y * (3.0 * xx - yy);
    out[10] = 2.890_611_4 * x * y * z;
    out[11] = -0.457_045_8 * y * (5.0 * zz - 1.0);
    out[12] = 0.373_176_33 * z * (5.0 * zz - 3.0);
    out[13] = -0.457_045_8 * x * (5.0 * zz - 1.0);
    out[14] = 1.445_305_7 * z * (xx - yy);
    out[15] = -0.590_043_6 * x * (xx - 3.0 * yy);
}

/// The Jacobian of [`sh_degree4`] at `d`: row k is ∂Y_k/∂(x, y, z) of the polynomials
/// as written (not projected onto the sphere's tangent plane), what the colour network's
/// gradient w.r.t. a turned view direction goes through.
pub fn sh_degree4_jacobian(d: [f32; 3]) -> [[f32; 3]; SH_COEFFS] {
    let [x, y, z] = d;
    let (xx, yy, zz) = (x * x, y * y, z * z);
    let (c1, c4, c6, c8) = (0.488_602_5f32, 1.092_548_4f32, 0.315_391_57f32, 0.546_274_2f32);
    let (c9, c10, c11, c12, c14) = (0.590_043_6f32, 2.890_611_4f32, 0.457_045_8f32, 0.373_176_33f32, 1.445_305_7f32);
    [
        [0.0, 0.0, 0.0],
        [0.0, -c1, 0.0],
        [0.0, 0.0, c1],
        [-c1, 0.0, 0.0],
        [c4 * y, c4 * x, 0.0],
        [0.0, -c4 * z, -c4 * y],
        [0.0, 0.0, c6 * 6.0 * z],
        [-c4 * z, 0.0, -c4 * x],
        [c8 * 2.0 * x, -c8 * 2.0 * y, 0.0],
        [-c9 * 6.0 * x * y, -c9 * (3.0 * xx - 3.0 * yy), 0.0],
        [c10 * y * z, c10 * x * z, c10 * x * y],
        [0.0, -c11 * (5.0 * zz - 1.0), -c11 * 10.0 * y * z],
        [0.0, 0.0, c12 * (15.0 * zz - 3.0)],
        [-c11 * (5.0 * zz - 1.0), 0.0, -c11 * 10.0 * x * z],
        [c14 * 2.0 * x * z, -c14 * 2.0 * y * z, c14 * (xx - yy)],
        [-c9 * (3.0 * xx - 3.0 * yy), c9 * 6.0 * x * y, 0.0],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jacobian_matches_finite_differences() {
        let d = [0.31f32, -0.52, 0.79];
        let jac = sh_degree4_jacobian(d);
        let h = 1e-3f32;
        let (mut p, mut m) = ([0f32; SH_COEFFS], [0f32; SH_COEFFS]);
        for a in 0..3 {
            let (mut dp, mut dm) = (d, d);
            dp[a] += h;
            dm[a] -= h;
            sh_degree4(dp, &mut p);
            sh_degree4(dm, &mut m);
            for k in 0..SH_COEFFS {
                let fd = (p[k] - m[k]) / (2.0 * h);
                assert!((fd - jac[k][a]).abs() < 2e-3, "Y_{k} along axis {a}: fd {fd} vs {}", jac[k][a]);
            }
        }
    }

    /// The basis is orthonormal over the sphere: a quadrature check catches a wrong constant.
    #[test]
    fn basis_is_orthonormal() {
        let n = 200;
        let mut gram = [[0f64; SH_COEFFS]; SH_COEFFS];
        let mut b = [0f32; SH_COEFFS];
        for i in 0..n {
            let theta = std::f64::consts::PI * (i as f64 + 0.5) / n as f64;
            for j in 0..2 * n {
                let phi = std::f64::consts::PI * (j as f64 + 0.5) / n as f64;
                let d = [(theta.sin() * phi.cos()) as f32, (theta.sin() * phi.sin()) as f32, theta.cos() as f32];
                sh_degree4(d, &mut b);
                let w = theta.sin() * (std::f64::consts::PI / n as f64).powi(2);
                for r in 0..SH_COEFFS {
                    for c in 0..SH_COEFFS {
                        gram[r][c] += w * b[r] as f64 * b[c] as f64;
                    }
                }
            }
        }
        for r in 0..SH_COEFFS {
            for c in 0..SH_COEFFS {
                let want = if r == c { 1.0 } else { 0.0 };
                assert!((gram[r][c] - want).abs() < 2e-3, "gram[{r}][{c}] = {}", gram[r][c]);
            }
        }
    }
}
