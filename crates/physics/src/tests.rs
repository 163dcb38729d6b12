//! Physics tests against analytic oracles (Navier, Lévy, Timoshenko's tables, membrane
//! and hanging-chain frequencies), convergence order, and hard cases.

use selvedge_types::materials::MaterialValues;
use selvedge_types::scene::{BoundarySpec, EdgeCondition};

use super::*;

use EdgeCondition::{Clamped, Free, Pinned, SimplySupported};

pub(crate) fn material(e: f64, nu: f64, rho: f64, h: f64, b: Option<f64>, zeta: f64) -> Material {
    Material::new(MaterialValues {
        young_modulus_pa: e,
        poisson_ratio: nu,
        areal_density_kg_m2: rho,
        thickness_m: h,
        bending_rigidity_n_m: b,
        damping_ratio: zeta,
    })
    .unwrap_or_else(|e| panic!("{e}"))
}

fn plate_material() -> Material {
    material(1e8, 0.3, 0.2, 2e-3, None, 0.0)
}

fn edges(s_min: EdgeCondition, s_max: EdgeCondition, t_min: EdgeCondition, t_max: EdgeCondition) -> BoundarySpec {
    BoundarySpec { s_min, s_max, t_min, t_max }
}

fn sheet(size: [f64; 2], boundary: BoundarySpec, material: Material, prestress: Prestress) -> Sheet {
    Sheet { size, boundary, material, prestress }
}

/// A sheet of `size` hanging from its pinned top edge under gravity, on `n` elements.
pub(crate) fn hanging(size: [f64; 2], material: Material, n: usize) -> SheetSolver {
    let boundary = BoundarySpec { t_max: Pinned, ..Default::default() };
    let mut sh = sheet(size, boundary, material, Prestress::NONE);
    sh.prestress = sh.gravity_prestress([0.0, 0.0], [0.0, -9.81]);
    solver(sh, n)
}

pub(crate) fn solver(sheet: Sheet, n: usize) -> SheetSolver {
    let mesh = SheetMesh::with_long_side(n, sheet.size);
    SheetSolver::new(sheet, mesh).unwrap_or_else(|e| panic!("{e}"))
}

fn point(at: [f64; 2], f_n: f64) -> LoadCase {
    LoadCase { points: vec![PointLoad { at, force: [0.0, 0.0, f_n], radius: 0.0 }], ..Default::default() }
}

fn pressure(p: f64) -> LoadCase {
    LoadCase { pressure: p, ..Default::default() }
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// Navier series: deflection at the centre of a simply supported a × b plate under
/// uniform load q.
fn navier_uniform_centre(a: f64, b: f64, q: f64, d: f64) -> f64 {
    let mut w = 0.0;
    for m in (1..400).step_by(2) {
        for n in (1..400).step_by(2) {
            let (mf, nf) = (m as f64, n as f64);
            let sign = if ((m + n) / 2 - 1) % 2 == 0 { 1.0 } else { -1.0 };
            w += sign / (mf * nf * ((mf / a).powi(2) + (nf / b).powi(2)).powi(2));
        }
    }
    16.0 * q / (std::f64::consts::PI.powi(6) * d) * w
}

/// Lévy series: a plate simply supported at x = 0, a and free at y = ±b/2 under
/// uniform load q; deflection at (x, y).
fn levy_ss_free(a: f64, b: f64, q: f64, d: f64, nu: f64, x: f64, y: f64) -> f64 {
    let pi = std::f64::consts::PI;
    let mut w = 0.0;
    for m in (1..200).step_by(2) {
        let al = m as f64 * pi / a;
        let p = 4.0 * q * a.powi(4) / (pi.powi(5) * d * (m as f64).powi(5));
        let yy = al * b / 2.0;
        let (c, s) = (yy.cosh(), yy.sinh());
        // Free edge: M_y = 0 and V_y = 0 at y = b/2 for W = P + A cosh(αy) + B αy sinh(αy).
        let (a11, a12, r1) = (c * (1.0 - nu), 2.0 * c + (1.0 - nu) * yy * s, nu * p);
        let (a21, a22) = (-s * (1.0 - nu), (1.0 + nu) * s - (1.0 - nu) * yy * c);
        let det = a11 * a22 - a12 * a21;
        let am = r1 * a22 / det;
        let bm = -r1 * a21 / det;
        let ay = al * y;
        w += (p + am * ay.cosh() + bm * ay * ay.sinh()) * (al * x).sin();
    }
    w
}

#[test]
fn simply_supported_plate_under_central_point_load() {
    let m = plate_material();
    let d = m.bending_rigidity();
    let all = edges(SimplySupported, SimplySupported, SimplySupported, SimplySupported);
    let s = solver(sheet([1.0, 1.0], all, m, Prestress::NONE), DEFAULT_MESH);
    let u = s.solve(&point([0.5, 0.5], 1.0)).unwrap_or_else(|e| panic!("{e}"));
    let (w, at) = u.max_abs_normal(&[[0.5, 0.5]]);
    let expect = 0.0116008 / d;
    assert!(rel(w, expect) < 0.01, "w_max {w} vs {expect} ({:.3}%)", 100.0 * rel(w, expect));
    assert!((at[0] - 0.5).abs() < 1e-9 && (at[1] - 0.5).abs() < 1e-9, "{at:?}");
}

#[test]
fn simply_supported_plate_under_uniform_load() {
    let m = plate_material();
    let d = m.bending_rigidity();
    let all = edges(SimplySupported, SimplySupported, SimplySupported, SimplySupported);
    let s = solver(sheet([1.0, 1.0], all, m, Prestress::NONE), DEFAULT_MESH);
    let u = s.solve(&pressure(1.0)).unwrap_or_else(|e| panic!("{e}"));
    let w = u.sample(0.5, 0.5)[2];
    assert!(rel(w, 0.00406 / d) < 0.01, "{w} vs {}", 0.00406 / d);
    let exact = navier_uniform_centre(1.0, 1.0, 1.0, d);
    assert!(rel(w, exact) < 1e-4, "{w} vs Navier {exact}");
}

#[test]
fn clamped_plate_under_uniform_load() {
    let m = plate_material();
    let d = m.bending_rigidity();
    let all = edges(Clamped, Clamped, Clamped, Clamped);
    let s = solver(sheet([1.0, 1.0], all, m, Prestress::NONE), DEFAULT_MESH);
    let u = s.solve(&pressure(1.0)).unwrap_or_else(|e| panic!("{e}"));
    let w = u.sample(0.5, 0.5)[2];
    // Timoshenko & Woinowsky-Krieger Table 35: 0.00126 q a^4 / D (0.0012653 to more digits).
    assert!(rel(w, 0.00126 / d) < 0.01, "{w} vs {}", 0.00126 / d);
    assert!(rel(w, 0.0012653 / d) < 1e-3, "{w} vs {}", 0.0012653 / d);
}

#[test]
fn plate_with_two_free_edges_matches_levy_series() {
    // Simply supported along s = 0 and s = a, free along t = 0 and t = b: exercises the
    // free-edge natural conditions, Poisson coupling and the twisting term.
    let nu = 0.3;
    let m = plate_material();
    let d = m.bending_rigidity();
    let b = edges(SimplySupported, SimplySupported, Free, Free);
    let s = solver(sheet([1.0, 1.0], b, m, Prestress::NONE), DEFAULT_MESH);
    let u = s.solve(&pressure(1.0)).unwrap_or_else(|e| panic!("{e}"));
    for (x, y) in [(0.5, 0.5), (0.5, 1.0), (0.25, 0.8), (0.5, 0.0)] {
        let w = u.sample(x, y)[2];
        let exact = levy_ss_free(1.0, 1.0, 1.0, d, nu, x, y - 0.5);
        assert!(rel(w, exact) < 2e-3, "at ({x}, {y}): {w} vs Lévy {exact}");
    }
}

#[test]
fn simply_supported_plate_frequencies() {
    let m = plate_material();
    let (d, rho) = (m.bending_rigidity(), m.areal_density());
    let (a, b) = (1.0, 1.4);
    let all = edges(SimplySupported, SimplySupported, SimplySupported, SimplySupported);
    let s = solver(sheet([a, b], all, m, Prestress::NONE), DEFAULT_MESH);
    let modes = ModalBasis::compute(&s, 6).unwrap_or_else(|e| panic!("{e}"));
    let mut exact: Vec<f64> = (1..6)
        .flat_map(|mm| (1..6).map(move |nn| (mm as f64, nn as f64)))
        .map(|(mm, nn)| std::f64::consts::PI.powi(2) * ((mm / a).powi(2) + (nn / b).powi(2)) * (d / rho).sqrt())
        .collect();
    exact.sort_by(f64::total_cmp);
    let got = modes.angular_frequencies();
    for i in 0..6 {
        assert!(rel(got[i], exact[i]) < 0.01, "mode {i}: {} vs {}", got[i], exact[i]);
        assert!(rel(got[i], exact[i]) < 1e-5, "mode {i}: {} vs {}", got[i], exact[i]);
    }
}

#[test]
fn tensioned_membrane_frequencies() {
    // Negligible bending: a square membrane pinned on its frame under uniform tension.
    let m = material(1e8, 0.3, 0.1, 2e-4, Some(1e-10), 0.0);
    let (tension, rho, a) = (50.0, 0.1, 0.8);
    let all = edges(Pinned, Pinned, Pinned, Pinned);
    let s = solver(sheet([a, a], all, m, Prestress::uniform([tension, tension])), DEFAULT_MESH);
    let modes = ModalBasis::compute(&s, 6).unwrap_or_else(|e| panic!("{e}"));
    let mut exact: Vec<f64> = (1..5)
        .flat_map(|mm| (1..5).map(move |nn| (mm as f64, nn as f64)))
        .map(|(mm, nn)| std::f64::consts::PI * (tension / rho).sqrt() * ((mm / a).powi(2) + (nn / a).powi(2)).sqrt())
        .collect();
    exact.sort_by(f64::total_cmp);
    let got = modes.angular_frequencies();
    for i in 0..6 {
        assert!(rel(got[i], exact[i]) < 0.01, "mode {i}: {} vs {}", got[i], exact[i]);
    }
}

#[test]
fn hanging_sheet_swings_like_a_hanging_chain() {
    // Pinned along the top, free elsewhere, tension from its own weight: modes uniform
    // across the width are a hanging chain's, ω_n = (j_{0,n} / 2) √(g / L). Without
    // bending, side-by-side strips are independent chains (a degenerate spectrum), so a
    // tension across the width lifts every mode that varies along s and leaves the
    // chain modes, which have ∂w/∂s = 0, untouched.
    let (w, l, g) = (0.6, 1.4, 9.81);
    let m = material(1e7, 0.3, 0.3, 5e-4, Some(1e-9), 0.0);
    let b = edges(Free, Free, Free, Pinned);
    let mut sh = sheet([w, l], b, m, Prestress::NONE);
    sh.prestress = sh.gravity_prestress([200.0, 0.0], [0.0, -g]);
    let n = sh.prestress.at(0.3, 1.4);
    assert!((n[1] - 0.3 * g * 1.4).abs() < 1e-9, "tension at the pinned edge {n:?}");
    assert_eq!(sh.prestress.at(0.3, 0.0)[1], 0.0);
    let s = solver(sh, DEFAULT_MESH);
    let modes = ModalBasis::compute(&s, 3).unwrap_or_else(|e| panic!("{e}"));
    // Keep the modes that do not vary across the width.
    let uniform: Vec<f64> = (0..modes.len())
        .filter(|&k| {
            let a = modes.shape_at(k, 0.05, 0.5);
            let c = modes.shape_at(k, 0.3, 0.5);
            let e = modes.shape_at(k, 0.55, 0.5);
            (a - c).abs() < 1e-3 * c.abs().max(1e-12) && (e - c).abs() < 1e-3 * c.abs().max(1e-12)
        })
        .map(|k| modes.angular_frequencies()[k])
        .collect();
    let j0 = [2.404825557695773, 5.520078110286311, 8.653727912911013];
    assert!(uniform.len() >= 3, "{uniform:?} of {:?}", modes.angular_frequencies());
    for i in 0..3 {
        let exact = 0.5 * j0[i] * (g / l).sqrt();
        assert!(rel(uniform[i], exact) < 0.01, "chain mode {i}: {} vs {exact}", uniform[i]);
    }
}

#[test]
fn in_plane_bar_under_its_own_weight() {
    // ν = 0, clamped at s = 0, body force along s: u_s = ρ g (W s − s²/2) / (E h).
    let m = material(1e6, 0.0, 0.25, 1e-3, None, 0.0);
    let b = edges(Clamped, Free, Free, Free);
    let s = solver(sheet([1.0, 0.3], b, m, Prestress::NONE), 32);
    let load = LoadCase { gravity_change: [9.81, 0.0, 0.0], ..Default::default() };
    let u = s.solve(&load).unwrap_or_else(|e| panic!("{e}"));
    for x in [0.25, 0.5, 1.0] {
        let exact = 0.25 * 9.81 * (x - x * x / 2.0) / (1e6 * 1e-3);
        let got = u.sample(x, 0.15)[0];
        assert!(rel(got, exact) < 1e-6, "u_s({x}) = {got} vs {exact}");
        assert!(u.sample(x, 0.15)[1].abs() < 1e-9 * exact);
    }
}

#[test]
fn convergence_order_matches_bicubic_hermite() {
    let m = plate_material();
    let d = m.bending_rigidity();
    let all = edges(SimplySupported, SimplySupported, Clamped, Clamped);
    // Reference: a much finer mesh (no closed form with mixed edges).
    let reference = solver(sheet([1.0, 1.0], all, m, Prestress::NONE), 128)
        .solve(&pressure(1.0))
        .map(|u| u.sample(0.5, 0.5)[2])
        .unwrap_or_else(|e| panic!("{e}"));
    let errs: Vec<f64> = [8, 16, 32]
        .iter()
        .map(|&n| {
            let u = solver(sheet([1.0, 1.0], all, m, Prestress::NONE), n).solve(&pressure(1.0));
            let w = u.map(|u| u.sample(0.5, 0.5)[2]).unwrap_or_else(|e| panic!("{e}"));
            (w - reference).abs() / reference.abs()
        })
        .collect();
    let orders = [(errs[0] / errs[1]).log2(), (errs[1] / errs[2]).log2()];
    // Bicubic Hermite elements converge as O(h^4) in displacement.
    assert!(orders.iter().all(|&p| p > 3.5), "errors {errs:?}, orders {orders:?} (D = {d})");
}

#[test]
fn a_free_sheet_cannot_be_solved_statically_but_has_rigid_modes() {
    let m = plate_material();
    let s = solver(sheet([1.0, 1.0], BoundarySpec::default(), m, Prestress::NONE), 16);
    let e = s.solve(&point([0.5, 0.5], 1.0)).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("move freely") && e.contains("s_min=free"), "{e}");
    let modes = ModalBasis::compute(&s, 5).unwrap_or_else(|e| panic!("{e}"));
    let w = modes.angular_frequencies();
    // Three rigid modes (translation, two tilts), then the first elastic ones.
    assert!(w[..3].iter().all(|&x| x < 1e-3 * w[3]), "{w:?}");
    assert!(w[3] > 0.0);
}

#[test]
fn in_plane_load_without_in_plane_support_is_a_clear_error() {
    let m = plate_material();
    let all = edges(SimplySupported, SimplySupported, SimplySupported, SimplySupported);
    let s = solver(sheet([1.0, 1.0], all, m, Prestress::NONE), 8);
    let load = LoadCase {
        points: vec![PointLoad { at: [0.5, 0.5], force: [1.0, 0.0, 0.0], radius: 0.0 }],
        ..Default::default()
    };
    let e = s.solve(&load).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("in-plane"), "{e}");
}

// ---- hard cases -------------------------------------------------------------------

fn all_finite(u: &SheetDisplacement) -> bool {
    (0..3).all(|c| u.component(c).iter().all(|x| x.is_finite()))
}

#[test]
fn nearly_incompressible_and_extreme_stiffness_stay_finite() {
    let b = edges(Pinned, Pinned, Free, Pinned);
    for (e, nu) in [(1e3, 0.3), (1e11, 0.3), (1e8, 0.4999), (1e3, 0.4999), (1e11, -0.99)] {
        let m = material(e, nu, 0.1, 2e-4, None, 0.02);
        let mut sh = sheet([1.0, 1.4], b, m, Prestress::NONE);
        sh.prestress = sh.gravity_prestress([1.0, 0.0], [0.0, -9.81]);
        let s = solver(sh, 16);
        let load = LoadCase {
            points: vec![PointLoad { at: [0.4, 0.6], force: [0.3, -0.2, -2.0], radius: 0.01 }],
            pressure: 0.5,
            ..Default::default()
        };
        let u = s.solve(&load).unwrap_or_else(|err| panic!("E {e} ν {nu}: {err}"));
        assert!(all_finite(&u), "E {e} ν {nu}");
        assert!(u.max_abs_normal(&[]).0 > 0.0);
        let modes = ModalBasis::compute(&s, 8).unwrap_or_else(|err| panic!("E {e} ν {nu}: {err}"));
        let w = modes.angular_frequencies();
        assert!(w.iter().all(|x| x.is_finite() && *x > 0.0), "{w:?}");
        let mut dynamics = ModalDynamics::new(&modes, 1e-3).unwrap_or_else(|e| panic!("{e}"));
        let mut f = vec![0.0; modes.len()];
        modes.modal_forces(&load, &mut f);
        for _ in 0..1000 {
            dynamics.step(&f);
        }
        assert!(dynamics.amplitudes().iter().chain(dynamics.velocities()).all(|x| x.is_finite()));
    }
}

#[test]
fn huge_presses_zero_area_edges_corners_and_garbage_inputs() {
    let m = material(1e8, 0.3, 0.06, 2e-4, Some(1e-5), 0.02);
    let b = edges(Free, Free, Free, Pinned);
    let mut sh = sheet([1.0, 1.4], b, m, Prestress::NONE);
    sh.prestress = sh.gravity_prestress([0.0, 0.0], [0.0, -9.81]);
    let s = solver(sh, 24);
    let big = s.solve(&point([0.5, 0.7], -1e4)).unwrap_or_else(|e| panic!("{e}"));
    let small = s.solve(&point([0.5, 0.7], -1.0)).unwrap_or_else(|e| panic!("{e}"));
    assert!(all_finite(&big));
    // Linear: 10⁴ times the force, 10⁴ times the displacement.
    assert!(rel(big.max_abs_normal(&[]).0, 1e4 * small.max_abs_normal(&[]).0) < 1e-9);
    for at in [[0.0, 0.7], [1.0, 0.0], [0.0, 1.4], [0.5, 1.4], [1.0, 1.4], [-3.0, 9.0]] {
        let u = s.solve(&point(at, -3.0)).unwrap_or_else(|e| panic!("{at:?}: {e}"));
        assert!(all_finite(&u), "{at:?}");
    }
    // On the pinned edge the press does nothing.
    let pinned = s.solve(&point([0.5, 1.4], -3.0)).unwrap_or_else(|e| panic!("{e}"));
    assert!(pinned.max_abs_normal(&[]).0 < 1e-12);
    // Garbage from a device is dropped, not propagated.
    let garbage = LoadCase {
        points: vec![
            PointLoad { at: [f64::NAN, 0.5], force: [0.0, 0.0, 1.0], radius: 0.0 },
            PointLoad { at: [0.5, 0.5], force: [0.0, 0.0, f64::INFINITY], radius: f64::NAN },
        ],
        pressure: f64::NAN,
        ..Default::default()
    };
    let u = s.solve(&garbage).unwrap_or_else(|e| panic!("{e}"));
    assert!(all_finite(&u) && u.max_abs_normal(&[]).0 == 0.0);
}

#[test]
fn contact_disc_of_vanishing_radius_tends_to_the_point_load() {
    let m = plate_material();
    let all = edges(SimplySupported, SimplySupported, SimplySupported, SimplySupported);
    let s = solver(sheet([1.0, 1.0], all, m, Prestress::NONE), 24);
    let p = s.solve(&point([0.4, 0.55], 1.0)).unwrap_or_else(|e| panic!("{e}"));
    let disc = |r: f64| {
        let l = LoadCase {
            points: vec![PointLoad { at: [0.4, 0.55], force: [0.0, 0.0, 1.0], radius: r }],
            ..Default::default()
        };
        s.solve(&l).map(|u| u.sample(0.4, 0.55)[2]).unwrap_or_else(|e| panic!("{e}"))
    };
    let w0 = p.sample(0.4, 0.55)[2];
    let (w1, w2) = (disc(0.05), disc(1e-6));
    assert!(w1 < w0 && rel(w2, w0) < 1e-9, "point {w0}, r=5cm {w1}, r=1µm {w2}");
}

#[test]
fn undamped_modes_conserve_energy_over_a_million_steps() {
    let omega = [0.0, 0.7, 3.0, 25.0, 400.0, 6283.0, 1e5];
    let mut d = ModalDynamics::from_frequencies(&omega, 0.0, 1e-3);
    let q: Vec<f64> = omega.iter().map(|&w| if w > 0.0 { 1.0 / w } else { 0.0 }).collect();
    let qd: Vec<f64> = omega.iter().map(|&w| if w > 0.0 { 0.5 } else { 0.0 }).collect();
    d.set_state(&q, &qd);
    let e0 = d.energy();
    let f = vec![0.0; omega.len()];
    for _ in 0..1_000_000 {
        d.step(&f);
    }
    let e1 = d.energy();
    assert!(((e1 - e0) / e0).abs() < 1e-9, "energy {e0} → {e1}");
}

#[test]
fn oscillator_step_is_the_exact_solution() {
    // Against the closed-form response at a time reached in many steps, for under-,
    // critically and over-damped oscillators, with a constant force.
    for (w, z) in [(5.0, 0.05), (5.0, 1.0), (5.0, 3.0), (0.0, 0.0), (1e-4, 0.5), (2e4, 0.02), (1e7, 0.0)] {
        let dt = 1e-3;
        let steps = 1234;
        let t = dt * steps as f64;
        let f = 2.0;
        let mut d = ModalDynamics::from_frequencies(&[w], z, dt);
        d.set_state(&[0.1], &[-0.3]);
        for _ in 0..steps {
            d.step(&[f]);
        }
        let one = OscillatorStep::new(w, z, t);
        let (mut q, mut qd) = (0.1, -0.3);
        one.apply(&mut q, &mut qd, f);
        let scale = 0.1f64.abs() + 0.3 * t + f * t * t;
        assert!((d.amplitudes()[0] - q).abs() < 1e-9 * scale, "ω {w} ζ {z}: {} vs {q}", d.amplitudes()[0]);
        let vscale = 0.3 + f * t + w * 0.1;
        assert!((d.velocities()[0] - qd).abs() < 1e-8 * vscale, "ω {w} ζ {z}");
        // And the one-step map solves the ODE: check q̈ + 2ζωq̇ + ω²q = f by differences.
        let h = 1e-4;
        let at = |tt: f64| {
            let s = OscillatorStep::new(w, z, tt);
            let (mut a, mut b) = (0.1, -0.3);
            s.apply(&mut a, &mut b, f);
            (a, b)
        };
        if w < 1e3 {
            let (qm, _) = at(0.5 - h);
            let (q0, v0) = at(0.5);
            let (qp, _) = at(0.5 + h);
            let acc = (qp - 2.0 * q0 + qm) / (h * h);
            let res = acc + 2.0 * z * w * v0 + w * w * q0 - f;
            assert!(res.abs() < 1e-4 * (f + w * w * q0.abs() + 1.0), "ω {w} ζ {z}: residual {res}");
        }
    }
}

#[test]
fn modal_superposition_reproduces_the_static_solution() {
    // A heavily damped modal simulation under a constant press settles at the static
    // answer of the modes it keeps, Σ φ_k (φ_kᵀ f) / ω_k², exactly; with 64 modes that
    // is within 15 % of the full static solution under the press (modal truncation).
    let m = material(1e8, 0.3, 0.06, 2e-4, Some(1e-5), 0.9);
    let b = edges(Free, Free, Free, Pinned);
    let mut sh = sheet([1.0, 1.4], b, m, Prestress::NONE);
    sh.prestress = sh.gravity_prestress([0.0, 0.0], [0.0, -9.81]);
    let s = solver(sh, 24);
    let load = LoadCase {
        points: vec![PointLoad { at: [0.5, 0.5], force: [0.0, 0.0, -0.5], radius: 0.04 }],
        ..Default::default()
    };
    let stat = s.solve(&load).unwrap_or_else(|e| panic!("{e}"));
    let modes = ModalBasis::compute(&s, 64).unwrap_or_else(|e| panic!("{e}"));
    let mut f = vec![0.0; modes.len()];
    modes.modal_forces(&load, &mut f);
    let mut d = ModalDynamics::new(&modes, 1e-3).unwrap_or_else(|e| panic!("{e}"));
    for _ in 0..60_000 {
        d.step(&f);
    }
    let w: f64 = (0..modes.len()).map(|k| d.amplitudes()[k] * modes.shape_at(k, 0.5, 0.5)).sum();
    let omega = modes.angular_frequencies();
    let projected: f64 = (0..modes.len()).map(|k| f[k] / (omega[k] * omega[k]) * modes.shape_at(k, 0.5, 0.5)).sum();
    assert!(rel(w, projected) < 1e-9, "modal {w} vs modal static {projected}");
    let exact = stat.sample(0.5, 0.5)[2];
    assert!(rel(w, exact) < 0.15, "modal {w} vs static {exact}");
    // With the quasi-static correction the settled response is the full static one.
    let corr = super::dynamics::static_correction(&s, &modes, &load).unwrap_or_else(|e| panic!("{e}"));
    let [ni, _] = modes.mesh().nodes();
    let node = |s: f64, t: f64| {
        let h = modes.mesh().spacing();
        ((s / h[0]).round() as usize) + ((t / h[1]).round() as usize) * ni
    };
    let n = node(0.5, 0.5);
    let (ns, nt) = (modes.mesh().lines(0), modes.mesh().lines(1));
    let (xs, xt) = (ns[n % ni], nt[n / ni]);
    let modal_node: f64 = (0..modes.len()).map(|k| d.amplitudes()[k] * modes.shape_at(k, xs, xt)).sum();
    let corrected = modal_node + corr[n];
    let exact_node = stat.sample(xs, xt)[2];
    assert!(rel(corrected, exact_node) < 1e-6, "corrected {corrected} vs static {exact_node}");
    // Away from the press the truncation matters less.
    let far: f64 = (0..modes.len()).map(|k| d.amplitudes()[k] * modes.shape_at(k, 0.5, 0.2)).sum();
    assert!(rel(far, stat.sample(0.5, 0.2)[2]) < 0.05, "{far} vs {}", stat.sample(0.5, 0.2)[2]);
}

#[test]
fn fast_modal_forces_equal_the_full_projection() {
    let m = material(1e8, 0.3, 0.06, 2e-4, Some(1e-5), 0.02);
    let b = edges(Free, Free, Free, Pinned);
    let mut sh = sheet([1.0, 1.4], b, m, Prestress::NONE);
    sh.prestress = sh.gravity_prestress([0.0, 0.0], [0.0, -9.81]);
    let s = solver(sh, 16);
    let modes = ModalBasis::compute(&s, 10).unwrap_or_else(|e| panic!("{e}"));
    let load = LoadCase {
        points: vec![
            PointLoad { at: [0.3, 0.4], force: [0.2, 0.0, -1.0], radius: 0.0 },
            PointLoad { at: [0.7, 1.0], force: [0.0, 0.0, 0.5], radius: 0.08 },
        ],
        pressure: 0.3,
        gravity_change: [0.0, 0.0, 0.7],
    };
    let mut fast = vec![0.0; modes.len()];
    modes.modal_forces(&load, &mut fast);
    let full = load.vectors(modes.mesh(), 0.06);
    for k in 0..modes.len() {
        let slow: f64 = modes.shape(k).iter().zip(&full.components[2]).map(|(a, b)| a * b).sum();
        assert!((fast[k] - slow).abs() < 1e-9 * (slow.abs() + 1e-6), "mode {k}: {} vs {slow}", fast[k]);
    }
}

/// The adjoint gradient of J(u) = Σ g_i u_n(x_i) (u the static solution under a fingertip
/// contact) w.r.t. the contact's position and force, against central differences of full
/// solves: what fitting a load to observations descends along.
#[test]
fn contact_load_adjoint_gradient_matches_finite_differences() {
    let s = hanging([1.0, 1.4], material(5e6, 0.3, 0.3, 1e-3, None, 0.01), 32);
    let probes: Vec<([f64; 2], f64)> =
        (0..40).map(|k| ([0.1 + 0.02 * k as f64, 0.2 + 0.025 * k as f64], ((k % 7) as f64 - 3.0) * 0.1)).collect();
    let j = |load: &PointLoad| -> f64 {
        let u = s.solve(&LoadCase { points: vec![*load], ..Default::default() }).unwrap_or_else(|e| panic!("{e}"));
        probes.iter().map(|(p, g)| g * u.sample(p[0], p[1])[2]).sum()
    };
    let load = PointLoad { at: [0.43, 0.61], force: [0.0, 0.0, -0.8], radius: 0.012 };
    // dJ/du over the dofs, one adjoint solve, then contract with df/dθ.
    let mesh = s.mesh();
    let mut dj_du = vec![0.0; mesh.node_count() * mesh::DOFS_PER_NODE];
    for (p, g) in &probes {
        let sh = mesh.shape(p[0], p[1]);
        for k in 0..16 {
            dj_du[sh.dofs[k]] += g * sh.n[k];
        }
    }
    let lambda = s.solve_transverse(&dj_du).unwrap_or_else(|e| panic!("{e}"));
    let df = load.normal_load_gradients(mesh);
    let grad: Vec<f64> = df.iter().map(|d| d.iter().zip(&lambda).map(|(a, b)| a * b).sum()).collect();
    for (k, h) in [(0usize, 1e-5), (1, 1e-5), (2, 1e-4)] {
        let (mut up, mut dn) = (load, load);
        if k < 2 {
            up.at[k] += h;
            dn.at[k] -= h;
        } else {
            up.force[2] += h;
            dn.force[2] -= h;
        }
        let fd = (j(&up) - j(&dn)) / (2.0 * h);
        assert!(
            (fd - grad[k]).abs() < 1e-5 * (fd.abs() + 1e-9) + 1e-12,
            "parameter {k}: fd {fd} vs adjoint {}",
            grad[k]
        );
    }
}

#[test]
fn bending_sensitivities_match_the_frequencies_change_with_rigidity() {
    // A hanging sheet stiff enough that bending holds a fair share of its low modes.
    let d = 2e-3;
    let make = |b: f64| hanging([0.5, 0.7], material(1e8, 0.3, 0.3, 5e-4, Some(b), 0.05), 8);
    let base = make(d);
    let modes = ModalBasis::compute(&base, 6).unwrap_or_else(|e| panic!("{e}"));
    let sens = modes.bending_sensitivities(&base).unwrap_or_else(|e| panic!("{e}"));
    let lambda = |m: &ModalBasis| m.angular_frequencies().iter().map(|w| w * w).collect::<Vec<_>>();
    let h = 1e-4 * d;
    let up = ModalBasis::compute(&make(d + h), 6).unwrap_or_else(|e| panic!("{e}"));
    let down = ModalBasis::compute(&make(d - h), 6).unwrap_or_else(|e| panic!("{e}"));
    let (l0, lu, ld) = (lambda(&modes), lambda(&up), lambda(&down));
    let mut shares = Vec::new();
    for k in 0..6 {
        let fd = (lu[k] - ld[k]) / (2.0 * h);
        assert!((sens[k] - fd).abs() <= 1e-5 * fd.abs(), "mode {k}: {} vs {fd}", sens[k]);
        // Bending's share of ω² is between 0 and 1.
        let share = d * sens[k] / l0[k];
        assert!(share > 0.0 && share < 1.0, "mode {k}: bending share {share}");
        shares.push(share);
    }
    // The swing about the pin is the weight's; modes with more waves are bending's too.
    assert!(shares[0] < 0.01 && shares[5] > 0.05, "{shares:?}");
    // Another mesh's solver is refused.
    assert!(modes.bending_sensitivities(&make(d)).is_ok());
    assert!(modes
        .bending_sensitivities(&hanging([0.5, 0.7], material(1e8, 0.3, 0.3, 5e-4, Some(d), 0.05), 6))
        .is_err());
}
