//! Polar decomposition of a 3×3 deformation gradient, F = R S, with R a proper rotation
//! (orthonormal, det +1) and S = Rᵀ F symmetric.
//!
//! Fast path (det F clearly positive): Higham's Newton iteration X ← ½(ζX + (ζX)⁻ᵀ) from
//! X = F, with the Frobenius-norm scaling ζ = (‖X⁻¹‖/‖X‖)^½ while X is far from
//! orthogonal; it converges quadratically to the polar factor, which is then a rotation.
//! When it does not converge within a few steps (F near singular), the robust method below
//! takes over.
//!
//! Robust method (any finite F, including singular and inverted ones): the right
//! singular vectors V come from a cyclic Jacobi eigen-solve of FᵀF; the left ones from a
//! Givens QR of B = F V (B = Q T with Q a product of plane rotations, so Q is orthonormal
//! even when B has zero columns); then R = Q D Vᵀ with D = diag(±1, ±1, ±1) the signs of
//! T's diagonal, the last sign chosen so that det R = +1. Where det F > 0 this is the
//! polar factor; where det F < 0 it is the nearest rotation (the smallest singular value
//! takes the sign, as in McAdams et al. 2011, "Computing the SVD of 3×3 matrices").
//!
//! Accuracy: R is orthonormal to rounding whatever F is. S's symmetry error is about
//! ε‖F‖²/(σ₂² − σ₃²) relative to ‖F‖ (the Jacobi solve works on FᵀF), so it degrades only
//! when F is within ~1e-8 of rank 1 — where the polar factor itself is ill-defined.

use glam::{DMat3, DVec3};

/// Most Jacobi sweeps (3×3 converges quadratically; 3–5 sweeps reach rounding).
const MAX_SWEEPS: usize = 32;

/// F = R S.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Polar {
    /// The rotation (orthonormal, det +1).
    pub rotation: DMat3,
    /// S = Rᵀ F, symmetrised (positive semi-definite when det F ≥ 0).
    pub stretch: DMat3,
}

/// Polar decomposition of `f`; `None` when an entry is NaN or infinite.
pub fn polar_decomposition(f: DMat3) -> Option<Polar> {
    if !f.is_finite() {
        return None;
    }
    if f == DMat3::IDENTITY {
        return Some(Polar { rotation: DMat3::IDENTITY, stretch: DMat3::IDENTITY });
    }
    let scale = max_abs(f);
    if scale == 0.0 {
        return Some(Polar { rotation: DMat3::IDENTITY, stretch: DMat3::ZERO });
    }
    // Scaling keeps FᵀF far from overflow and underflow; R does not depend on it.
    let fs = f * (1.0 / scale);
    let rotation = newton_polar(fs).unwrap_or_else(|| svd_rotation(fs));
    let s = rotation.transpose() * f;
    let stretch = (s + s.transpose()) * 0.5;
    Some(Polar { rotation, stretch })
}

/// Most Newton steps before the robust method takes over.
const MAX_NEWTON: usize = 12;

fn frobenius(m: DMat3) -> f64 {
    m.to_cols_array().iter().map(|v| v * v).sum::<f64>().sqrt()
}

/// Higham's scaled Newton iteration for the polar factor of `f` (scaled so max |f_ij| = 1);
/// `None` when det f is not clearly positive or the iteration does not converge.
fn newton_polar(f: DMat3) -> Option<DMat3> {
    if f.determinant() <= 1e-6 {
        return None;
    }
    let mut x = f;
    for _ in 0..MAX_NEWTON {
        let det = x.determinant();
        if !(det.is_finite() && det > 0.0) {
            return None;
        }
        let inv_t = x.inverse().transpose();
        let (nx, ni) = (frobenius(x), frobenius(inv_t));
        // Scale while far from orthogonal (‖X‖ = ‖X⁻¹‖ = √3 for a rotation).
        let zeta = if (nx - ni).abs() > 1e-2 * nx { (ni / nx).sqrt() } else { 1.0 };
        let next = (x * zeta + inv_t * (1.0 / zeta)) * 0.5;
        let change = frobenius(next - x);
        x = next;
        if change <= 1e-14 {
            // Quadratic convergence: the next step would change X by ~change².
            return Some(x);
        }
    }
    None
}

/// The rotation from an SVD (Jacobi on FᵀF, then a Givens QR of F V).
fn svd_rotation(fs: DMat3) -> DMat3 {
    let v = right_singular_vectors(fs);
    let (q, diag) = givens_qr(fs * v);
    let s0 = sign(diag[0]);
    let s1 = sign(diag[1]);
    let d = DVec3::new(s0, s1, s0 * s1);
    let qd = DMat3::from_cols(q.x_axis * d.x, q.y_axis * d.y, q.z_axis * d.z);
    qd * v.transpose()
}

fn sign(x: f64) -> f64 {
    if x < 0.0 {
        -1.0
    } else {
        1.0
    }
}

fn max_abs(m: DMat3) -> f64 {
    m.to_cols_array().iter().fold(0.0f64, |a, v| a.max(v.abs()))
}

fn get(m: &DMat3, r: usize, c: usize) -> f64 {
    m.col(c)[r]
}

fn set(m: &mut DMat3, r: usize, c: usize, v: f64) {
    m.col_mut(c)[r] = v;
}

/// Eigenvectors of FᵀF (columns), ordered by decreasing eigenvalue, as a rotation.
fn right_singular_vectors(f: DMat3) -> DMat3 {
    let mut a = f.transpose() * f;
    let mut v = DMat3::IDENTITY;
    let mut last_off = f64::INFINITY;
    for _ in 0..MAX_SWEEPS {
        let off = get(&a, 0, 1).powi(2) + get(&a, 0, 2).powi(2) + get(&a, 1, 2).powi(2);
        let diag = get(&a, 0, 0).powi(2) + get(&a, 1, 1).powi(2) + get(&a, 2, 2).powi(2);
        // Off-diagonal at rounding level (1e-15 relative), or no longer shrinking.
        if off <= 1e-30 * diag || off == 0.0 || off >= last_off {
            break;
        }
        last_off = off;
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            let apq = get(&a, p, q);
            if apq == 0.0 {
                continue;
            }
            let theta = (get(&a, q, q) - get(&a, p, p)) / (2.0 * apq);
            // t = tan of the rotation angle, the smaller root of t² + 2θt − 1 = 0.
            let t = if theta.abs() > 1e150 {
                0.5 / theta
            } else {
                sign(theta) / (theta.abs() + (theta * theta + 1.0).sqrt())
            };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            // A ← Jᵀ A J with J the rotation in the (p, q) plane.
            for k in 0..3 {
                let akp = get(&a, k, p);
                let akq = get(&a, k, q);
                set(&mut a, k, p, c * akp - s * akq);
                set(&mut a, k, q, s * akp + c * akq);
            }
            for k in 0..3 {
                let apk = get(&a, p, k);
                let aqk = get(&a, q, k);
                set(&mut a, p, k, c * apk - s * aqk);
                set(&mut a, q, k, s * apk + c * aqk);
            }
            for k in 0..3 {
                let vkp = get(&v, k, p);
                let vkq = get(&v, k, q);
                set(&mut v, k, p, c * vkp - s * vkq);
                set(&mut v, k, q, s * vkp + c * vkq);
            }
        }
    }
    // Sort by decreasing eigenvalue (stable, so equal ones keep their order).
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| get(&a, j, j).total_cmp(&get(&a, i, i)));
    let mut sorted = DMat3::from_cols(v.col(order[0]), v.col(order[1]), v.col(order[2]));
    if sorted.determinant() < 0.0 {
        sorted.z_axis = -sorted.z_axis;
    }
    sorted
}

/// B = Q T with Q a rotation (product of Givens rotations) and T upper triangular;
/// returns Q and T's diagonal.
fn givens_qr(b: DMat3) -> (DMat3, [f64; 3]) {
    let mut t = b;
    let mut q = DMat3::IDENTITY;
    for (i, j, col) in [(0, 1, 0), (0, 2, 0), (1, 2, 1)] {
        let x = get(&t, i, col);
        let y = get(&t, j, col);
        let r = x.hypot(y);
        if r == 0.0 || y == 0.0 {
            continue;
        }
        let (c, s) = (x / r, y / r);
        // Rows i, j of T ← G (rows i, j); columns i, j of Q ← Q Gᵀ.
        for k in 0..3 {
            let ti = get(&t, i, k);
            let tj = get(&t, j, k);
            set(&mut t, i, k, c * ti + s * tj);
            set(&mut t, j, k, -s * ti + c * tj);
        }
        for k in 0..3 {
            let qi = get(&q, k, i);
            let qj = get(&q, k, j);
            set(&mut q, k, i, c * qi + s * qj);
            set(&mut q, k, j, -s * qi + c * qj);
        }
    }
    (q, [get(&t, 0, 0), get(&t, 1, 1), get(&t, 2, 2)])
}

/// Entry (row `i`, column `j`) of a column-major matrix.
#[inline]
fn at(m: DMat3, i: usize, j: usize) -> f64 {
    m.col(j)[i]
}

/// The skew matrix [v]× (so [v]× w = v × w).
#[inline]
fn skew(v: DVec3) -> DMat3 {
    DMat3::from_cols(DVec3::new(0.0, v.z, -v.y), DVec3::new(-v.z, 0.0, v.x), DVec3::new(v.y, -v.x, 0.0))
}

/// Backward of the polar rotation: given dL/dR (`d_rotation`, entry-wise) at F = R S,
/// dL/dF. From F = R S, Rᵀ dF = Ω S + dS with Ω = Rᵀ dR = [ω]× skew, so
/// Rᵀ dF − dFᵀ R = Ω S + S Ω = [(tr S · I − S) ω]×; hence ⟨G_R, dR⟩ = ⟨dF, R [v]×⟩ with
/// v = (tr S · I − S)⁻¹ axial(Rᵀ G_R − G_Rᵀ R). Zero where tr S · I − S is singular (F of
/// rank ≤ 1 or inverted past a fold: there the rotation is not differentiable).
pub fn rotation_backward(polar: &Polar, d_rotation: DMat3) -> DMat3 {
    let r = polar.rotation;
    let s = polar.stretch;
    let m = r.transpose() * d_rotation;
    let axial = DVec3::new(at(m, 2, 1) - at(m, 1, 2), at(m, 0, 2) - at(m, 2, 0), at(m, 1, 0) - at(m, 0, 1));
    let b = DMat3::from_diagonal(DVec3::splat(s.x_axis.x + s.y_axis.y + s.z_axis.z)) - s;
    let det = b.determinant();
    let scale = at(b, 0, 0).abs().max(at(b, 1, 1).abs()).max(at(b, 2, 2).abs());
    if !(det.is_finite() && det.abs() > 1e-12 * scale.powi(3).max(f64::MIN_POSITIVE)) {
        return DMat3::ZERO;
    }
    r * skew(b.inverse() * axial)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_pcg::Pcg64;

    fn rotation_about(axis: DVec3, angle: f64) -> DMat3 {
        DMat3::from_axis_angle(axis.normalize(), angle)
    }

    fn frob(m: DMat3) -> f64 {
        m.to_cols_array().iter().map(|v| v * v).sum::<f64>().sqrt()
    }

    fn random_rotation(rng: &mut impl Rng) -> DMat3 {
        let axis = DVec3::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0));
        rotation_about(axis + DVec3::splat(1e-3), rng.gen_range(-3.1..3.1))
    }

    /// R orthonormal with det +1, R S = F, S symmetric (to `sym_tol` ‖F‖).
    fn check(f: DMat3, sym_tol: f64) -> Polar {
        let p = polar_decomposition(f).unwrap_or_else(|| panic!("finite F must decompose: {f:?}"));
        let r = p.rotation;
        let ortho = frob(r.transpose() * r - DMat3::IDENTITY);
        assert!(ortho < 1e-12, "RᵀR − I = {ortho:e} for {f:?}");
        assert!((r.determinant() - 1.0).abs() < 1e-12, "det R = {} for {f:?}", r.determinant());
        let s = r.transpose() * f;
        let scale = frob(f).max(1e-300);
        assert!(
            frob(s - s.transpose()) <= sym_tol * scale,
            "S not symmetric ({:e}) for {f:?}",
            frob(s - s.transpose())
        );
        assert!(frob(r * p.stretch - f) <= (sym_tol + 1e-12) * scale, "R S ≠ F for {f:?}");
        p
    }

    fn trace(m: DMat3) -> f64 {
        m.x_axis.x + m.y_axis.y + m.z_axis.z
    }

    /// Smallest xᵀ S x over a dense set of unit vectors x (≈ S's smallest eigenvalue).
    fn eigen_min(a: DMat3) -> f64 {
        let mut m = f64::INFINITY;
        for i in 0..40 {
            for j in 0..40 {
                let (th, ph) = (std::f64::consts::PI * i as f64 / 39.0, std::f64::consts::TAU * j as f64 / 40.0);
                let x = DVec3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos());
                m = m.min(x.dot(a * x));
            }
        }
        m
    }

    #[test]
    fn identity_and_pure_rotations_are_exact() {
        let p = check(DMat3::IDENTITY, 1e-14);
        assert_eq!(p.rotation, DMat3::IDENTITY);
        let mut rng = Pcg64::seed_from_u64(1);
        for _ in 0..50 {
            let r0 = random_rotation(&mut rng);
            let p = check(r0, 1e-12);
            assert!(frob(p.rotation - r0) < 1e-12);
            assert!(frob(p.stretch - DMat3::IDENTITY) < 1e-12);
        }
    }

    #[test]
    fn recovers_rotation_times_stretch() {
        let mut rng = Pcg64::seed_from_u64(2);
        for _ in 0..200 {
            let r0 = random_rotation(&mut rng);
            let q = random_rotation(&mut rng);
            let sv = DVec3::new(rng.gen_range(0.05..4.0), rng.gen_range(0.05..4.0), rng.gen_range(0.05..4.0));
            let s0 = q * DMat3::from_diagonal(sv) * q.transpose();
            let p = check(r0 * s0, 1e-11);
            assert!(frob(p.rotation - r0) < 1e-9, "{:e}", frob(p.rotation - r0));
            assert!(frob(p.stretch - s0) < 1e-9);
            assert!(eigen_min(p.stretch) > 0.0);
        }
    }

    #[test]
    fn sheet_shear_at_sixty_degrees() {
        // u_n rising at tan 60° along s: F = I + tan60 · e_n e_sᵀ. The polar rotation of a
        // simple shear γ turns by atan(γ/2) about the third axis of the shear plane.
        let g = 60f64.to_radians().tan();
        let f = DMat3::from_cols(DVec3::new(1.0, 0.0, g), DVec3::Y, DVec3::Z);
        let p = check(f, 1e-12);
        let want = rotation_about(DVec3::Y, -(g / 2.0).atan());
        assert!(frob(p.rotation - want) < 1e-12, "{:?}", p.rotation);
        assert!(eigen_min(p.stretch) > 0.0);
        // And with strong in-plane shear and stretch on top.
        let f = DMat3::from_cols(DVec3::new(1.6, 0.7, g), DVec3::new(-0.5, 0.4, -g), DVec3::Z);
        check(f, 1e-12);
    }

    #[test]
    fn near_singular_and_singular_gradients_stay_rotations() {
        let mut rng = Pcg64::seed_from_u64(3);
        for k in 0..100 {
            let r0 = random_rotation(&mut rng);
            let q = random_rotation(&mut rng);
            let small = [1e-3, 1e-6, 1e-9, 1e-13, 0.0][k % 5];
            let s0 = q * DMat3::from_diagonal(DVec3::new(1.0, 0.5, small)) * q.transpose();
            let p = check(r0 * s0, 1e-9);
            if small >= 1e-6 {
                // Still well defined: the rotation is recovered.
                assert!(frob(p.rotation - r0) < 1e-6, "σ₃ = {small}: {:e}", frob(p.rotation - r0));
            }
        }
        // Rank 1, rank 0, and a sheet gradient with a collapsed in-plane direction.
        check(DMat3::from_cols(DVec3::new(1.0, 2.0, 3.0), DVec3::ZERO, DVec3::ZERO), 1e-12);
        let p = check(DMat3::ZERO, 0.0);
        assert_eq!(p.rotation, DMat3::IDENTITY);
        check(DMat3::from_cols(DVec3::new(1e-14, 0.0, 0.5), DVec3::new(0.0, 1.0, 0.2), DVec3::Z), 1e-9);
        // Tiny and huge scales.
        check(r_times(&mut rng, 1e-150), 1e-11);
        check(r_times(&mut rng, 1e150), 1e-11);
    }

    fn r_times(rng: &mut impl Rng, scale: f64) -> DMat3 {
        let r = random_rotation(rng);
        r * DMat3::from_diagonal(DVec3::new(2.0, 1.0, 0.5) * scale)
    }

    #[test]
    fn inverted_gradient_gives_the_nearest_rotation() {
        let f = DMat3::from_diagonal(DVec3::new(1.0, 2.0, -3.0));
        let p = check(f, 1e-12);
        assert!(frob(p.rotation - DMat3::from_diagonal(DVec3::new(-1.0, 1.0, -1.0))) < 1e-12, "{:?}", p.rotation);
        // Among rotations, R maximises tr(Rᵀ F).
        let mut rng = Pcg64::seed_from_u64(4);
        let best = trace(p.rotation.transpose() * f);
        for _ in 0..500 {
            let q = random_rotation(&mut rng);
            assert!(trace(q.transpose() * f) <= best + 1e-12);
        }
    }

    #[test]
    fn newton_and_svd_paths_agree() {
        let mut rng = Pcg64::seed_from_u64(5);
        let mut newton = 0;
        for _ in 0..300 {
            let r0 = random_rotation(&mut rng);
            let q = random_rotation(&mut rng);
            let sv = DVec3::new(rng.gen_range(0.2..3.0), rng.gen_range(0.2..3.0), rng.gen_range(0.2..3.0));
            let f = r0 * q * DMat3::from_diagonal(sv) * q.transpose();
            let fs = f * (1.0 / max_abs(f));
            if let Some(r) = newton_polar(fs) {
                newton += 1;
                assert!(frob(r - svd_rotation(fs)) < 1e-10, "{:e}", frob(r - svd_rotation(fs)));
                assert!(frob(r - r0) < 1e-10);
            }
        }
        assert!(newton > 250, "the fast path should take well-conditioned gradients ({newton} of 300)");
        // Near-singular and inverted gradients go the robust way.
        assert!(newton_polar(DMat3::from_diagonal(DVec3::new(1.0, 0.5, 1e-9))).is_none());
        assert!(newton_polar(DMat3::from_diagonal(DVec3::new(1.0, 0.5, -0.5))).is_none());
    }

    #[test]
    fn non_finite_is_rejected() {
        let mut f = DMat3::IDENTITY;
        f.y_axis.z = f64::NAN;
        assert!(polar_decomposition(f).is_none());
        f.y_axis.z = f64::INFINITY;
        assert!(polar_decomposition(f).is_none());
    }

    #[test]
    fn rotation_backward_matches_finite_differences() {
        let mut rng = Pcg64::seed_from_u64(21);
        for case in 0..20 {
            let scale = if case < 10 { 0.05 } else { 0.6 };
            let f = DMat3::from_cols_array(&std::array::from_fn(|k| {
                (if k % 4 == 0 { 1.0 } else { 0.0 }) + rng.gen_range(-scale..scale)
            }));
            let a = DMat3::from_cols_array(&std::array::from_fn(|_| rng.gen_range(-1.0..1.0)));
            let loss = |f: DMat3| -> f64 {
                let r = polar_decomposition(f).expect("finite").rotation;
                (0..3).map(|j| a.col(j).dot(r.col(j))).sum()
            };
            let p = polar_decomposition(f).expect("finite");
            let g = rotation_backward(&p, a);
            let h = 1e-6;
            for j in 0..3 {
                for i in 0..3 {
                    let (mut fp, mut fm) = (f, f);
                    fp.col_mut(j)[i] += h;
                    fm.col_mut(j)[i] -= h;
                    let fd = (loss(fp) - loss(fm)) / (2.0 * h);
                    assert!(
                        (fd - g.col(j)[i]).abs() < 1e-6 * (1.0 + fd.abs()),
                        "case {case} F[{i}][{j}]: fd {fd} vs {}",
                        g.col(j)[i]
                    );
                }
            }
        }
    }
}
