use super::*;
use selvedge_physics::{LoadCase, Material, PointLoad, Prestress, SheetMesh, SheetSolver};
use selvedge_types::materials::MaterialValues;
use selvedge_types::scene::BoundarySpec;

fn plate(boundary: BoundarySpec, prestress: Prestress) -> Sheet {
    let material = Material::new(MaterialValues {
        young_modulus_pa: 1e8,
        poisson_ratio: 0.3,
        areal_density_kg_m2: 0.2,
        thickness_m: 2e-3,
        bending_rigidity_n_m: None,
        damping_ratio: 0.0,
    })
    .unwrap_or_else(|e| panic!("{e}"));
    Sheet { size: [1.0, 1.2], boundary, material, prestress }
}

fn ss() -> BoundarySpec {
    use EdgeCondition::SimplySupported as S;
    BoundarySpec { s_min: S, s_max: S, t_min: S, t_max: S }
}

fn touch() -> LoadCase {
    LoadCase { points: vec![PointLoad { at: [0.45, 0.6], force: [0.0, 0.0, 1.0], radius: 0.05 }], ..Default::default() }
}

#[test]
fn jets_match_finite_differences() {
    let b = BoundarySpec { t_max: EdgeCondition::Clamped, s_min: EdgeCondition::Pinned, ..Default::default() };
    let net = DeformationNetwork::new(&plate(b, Prestress::NONE), NetworkConfig::default(), 1e-3, 0.1, 7);
    let mut tape = Tape::default();
    let (s, t, h) = (0.3712, 0.8123, 1e-5);
    let p = net.forward(s, t, &mut tape);
    let outs = |s: f64, t: f64, tape: &mut Tape| {
        let q = net.forward(s, t, tape);
        [q.w, q.m[0], q.m[1], q.m[2]]
    };
    let c = [p.w, p.m[0], p.m[1], p.m[2]];
    let (sp, sm) = (outs(s + h, t, &mut tape), outs(s - h, t, &mut tape));
    let (tp, tm) = (outs(s, t + h, &mut tape), outs(s, t - h, &mut tape));
    for k in 0..4 {
        let tol = |x: f64| 1e-6 * (x.abs() + c[k].v.abs() + c[k].s.abs() + c[k].t.abs() + 1e-3);
        let ds = (sp[k].v - sm[k].v) / (2.0 * h);
        let dt = (tp[k].v - tm[k].v) / (2.0 * h);
        assert!((ds - c[k].s).abs() < tol(ds), "output {k} d/ds {} vs {ds}", c[k].s);
        assert!((dt - c[k].t).abs() < tol(dt), "output {k} d/dt {} vs {dt}", c[k].t);
        let dss = (sp[k].s - sm[k].s) / (2.0 * h);
        let dtt = (tp[k].t - tm[k].t) / (2.0 * h);
        let dst = (tp[k].s - tm[k].s) / (2.0 * h);
        assert!((dss - c[k].ss).abs() < 1e-4 * (dss.abs() + 1.0), "output {k} d²/ds² {} vs {dss}", c[k].ss);
        assert!((dtt - c[k].tt).abs() < 1e-4 * (dtt.abs() + 1.0), "output {k} d²/dt² {} vs {dtt}", c[k].tt);
        assert!((dst - c[k].st).abs() < 1e-4 * (dst.abs() + 1.0), "output {k} d²/dsdt {} vs {dst}", c[k].st);
    }
}

#[test]
fn parameter_gradients_match_finite_differences() {
    let b = BoundarySpec { t_max: EdgeCondition::Pinned, ..Default::default() };
    let mut sheet = plate(b, Prestress::NONE);
    sheet.prestress = sheet.gravity_prestress([0.5, 0.0], [0.0, -9.81]);
    let mut tr = NetworkTrainer::new(sheet, touch(), NetworkConfig { hidden: 8, ..Default::default() }, 3)
        .unwrap_or_else(|e| panic!("{e}"));
    let pts: Vec<[f64; 2]> = (0..40).map(|i| [0.45 + 0.01 * (i % 7) as f64, 0.55 + 0.003 * i as f64]).collect();
    let (_, g) = tr.loss_and_gradient_at(&pts);
    let n = tr.network().parameter_count();
    let table = tr.network().encoding.table_len;
    // Probe table entries that the points touch, MLP weights and the output biases.
    let mut probes: Vec<usize> = (0..table).filter(|&k| g[k] != 0.0).step_by(97).take(6).collect();
    probes.extend([table + 3, table + 50, n - 9, n - 2, n - 1]);
    for k in probes {
        let x = tr.network().params()[k];
        let h = 1e-5 * x.abs().max(1e-2);
        tr.network_mut().params_mut()[k] = x + h;
        let lp = tr.loss_and_gradient_at(&pts).0;
        tr.network_mut().params_mut()[k] = x - h;
        let lm = tr.loss_and_gradient_at(&pts).0;
        tr.network_mut().params_mut()[k] = x;
        let fd = (lp - lm) / (2.0 * h);
        assert!((fd - g[k]).abs() <= 1e-4 * (fd.abs() + g[k].abs()) + 1e-10, "param {k}: adjoint {} vs FD {fd}", g[k]);
    }
}

#[test]
fn a_point_force_without_area_is_refused() {
    let load = LoadCase {
        points: vec![PointLoad { at: [0.5, 0.5], force: [0.0, 0.0, 1.0], radius: 0.0 }],
        ..Default::default()
    };
    assert!(NetworkTrainer::new(plate(ss(), Prestress::NONE), load, NetworkConfig::default(), 0).is_err());
}

#[test]
fn trained_network_approaches_the_solver_on_a_plate_touch() {
    let sheet = plate(ss(), Prestress::NONE);
    let solver =
        SheetSolver::new(sheet.clone(), SheetMesh::with_long_side(32, sheet.size)).unwrap_or_else(|e| panic!("{e}"));
    let reference = solver.solve(&touch()).unwrap_or_else(|e| panic!("{e}"));
    let mut tr =
        NetworkTrainer::new(sheet.clone(), touch(), NetworkConfig::default(), 1).unwrap_or_else(|e| panic!("{e}"));
    tr.set_batch(512);
    let rep = tr.train(600, 1e-2);
    let err = relative_l2(tr.network(), |s, t| reference.sample(s, t)[2], sheet.size, 40);
    // The physics losses alone bring the network within 5 % of the solver.
    assert!(err < 0.05, "relative L2 error {err} ({rep:?})");
    assert!(rep.energy < 0.0 && rep.hooke.is_finite() && rep.mechanics.is_finite());
}

#[test]
fn the_learning_curve_scores_each_piece_on_its_own_clock() {
    let sheet = plate(ss(), Prestress::NONE);
    let solver =
        SheetSolver::new(sheet.clone(), SheetMesh::with_long_side(16, sheet.size)).unwrap_or_else(|e| panic!("{e}"));
    let reference = solver.solve(&touch()).unwrap_or_else(|e| panic!("{e}"));
    let mut tr =
        NetworkTrainer::new(sheet.clone(), touch(), NetworkConfig::default(), 1).unwrap_or_else(|e| panic!("{e}"));
    tr.set_batch(128);
    // A virtual clock that no one advances: the curve's time is the clock's, not the host's.
    let clock = selvedge_types::VirtualClock::new();
    let curve = learning_curve(&mut tr, 90, 3, 1e-2, |s, t| reference.sample(s, t)[2], 20, &clock);
    assert_eq!(curve.iter().map(|p| p.steps).collect::<Vec<_>>(), vec![30, 60, 90]);
    assert!(curve.iter().all(|p| p.seconds == 0.0 && p.relative_l2.is_finite() && p.loss.is_finite()), "{curve:?}");
    // Training from the initial guess brings u_n closer to the solver's.
    assert!(curve[2].relative_l2 < curve[0].relative_l2, "{curve:?}");
    // More checkpoints than steps: one per step.
    assert_eq!(learning_curve(&mut tr, 2, 5, 1e-3, |s, t| reference.sample(s, t)[2], 4, &clock).len(), 2);
}

#[test]
fn every_entry_that_weights_a_point_of_the_support_is_updatable() {
    let enc = encoding::SplineGridEncoding::new([1.0, 1.2], 4, 5, 2);
    let support = LoadSupport { discs: vec![([0.93, 0.1], 0.04)] };
    let entries: std::collections::HashSet<usize> = enc.entries_meeting(&support, 0).into_iter().collect();
    let mut taps = Vec::new();
    for k in 0..400 {
        let (r, th) = (0.04 * ((k % 20) as f64 / 19.0), std::f64::consts::TAU * (k / 20) as f64 / 20.0);
        let (s, t) = ((0.93 + r * th.cos()).clamp(0.0, 1.0), (0.1 + r * th.sin()).clamp(0.0, 1.2));
        enc.taps(s, t, &mut taps);
        for tap in &taps {
            for (c, &i) in tap.index.iter().enumerate() {
                if tap.weight[c].v.abs() > 0.0 {
                    assert!(entries.contains(&i) && entries.contains(&(i + 1)), "entry {i} weights ({s}, {t})");
                }
            }
        }
    }
    // Local: a 4 cm disc near a corner leaves most of the table alone.
    assert!(entries.len() * 4 < enc.table_len, "{} of {}", entries.len(), enc.table_len);
    // Neighbours widen it.
    assert!(enc.entries_meeting(&support, 1).len() > entries.len());
}

#[test]
fn a_local_update_follows_a_moved_touch_and_leaves_the_rest_of_the_grid_alone() {
    let sheet = plate(ss(), Prestress::NONE);
    let solver =
        SheetSolver::new(sheet.clone(), SheetMesh::with_long_side(32, sheet.size)).unwrap_or_else(|e| panic!("{e}"));
    let mut tr =
        NetworkTrainer::new(sheet.clone(), touch(), NetworkConfig::default(), 1).unwrap_or_else(|e| panic!("{e}"));
    tr.set_batch(512);
    tr.train(600, 1e-2);
    let moved_by = |f: f64| LoadCase {
        points: vec![PointLoad { at: [0.6, 0.75], force: [0.0, 0.0, f], radius: 0.05 }],
        ..Default::default()
    };
    let moved = moved_by(1.0);
    let reference = solver.solve(&moved).unwrap_or_else(|e| panic!("{e}"));
    let error = |tr: &NetworkTrainer| relative_l2(tr.network(), |s, t| reference.sample(s, t)[2], sheet.size, 40);
    let before = error(&tr);
    let params = tr.network().params().to_vec();
    let update = LocalUpdate { steps: 60, ..LocalUpdate::default() };
    let rep = tr.local_update(moved.clone(), &update).unwrap_or_else(|e| panic!("{e}"));
    let after = error(&tr);
    assert!(after < 0.5 * before, "error vs solver {before} → {after} ({rep:?})");
    assert!(rep.loss_after < rep.loss_before, "{rep:?}");
    assert!(rep.entries_updated < rep.table_entries && rep.steps == 60, "{rep:?}");
    // Entries outside Ω_p (and its neighbours) keep their bits.
    let support = LoadSupport::of_change(&touch(), &moved, update.support_margin_m, sheet.size);
    let inside: std::collections::HashSet<usize> =
        tr.network().encoding.entries_meeting(&support, update.neighbours).into_iter().collect();
    let table = tr.network().encoding.table_len;
    let changed = (0..table).filter(|k| tr.network().params()[*k].to_bits() != params[*k].to_bits()).count();
    assert!(changed > 0);
    for k in (0..table).filter(|k| !inside.contains(k)) {
        assert_eq!(tr.network().params()[k].to_bits(), params[k].to_bits(), "entry {k} outside Ω_p changed");
    }
    // The same load again changes nothing.
    let now = tr.network().params().to_vec();
    let again = tr.local_update(moved, &update).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((again.steps, tr.network().params() == now.as_slice()), (0, true));
    // Twice the force: the outputs scaled, exactly twice the field, no step.
    let mut doubled = moved_by(2.0);
    let w = |tr: &NetworkTrainer| tr.network().clone().displacement(0.5, 0.5, &mut Tape::default());
    let w1 = w(&tr);
    let twice = tr.local_update(doubled.clone(), &update).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((twice.steps, twice.scaled), (0, 2.0), "{twice:?}");
    assert!((w(&tr) - 2.0 * w1).abs() <= 1e-12 * w1.abs(), "{} vs {}", w(&tr), 2.0 * w1);
    // Twice at one place only is not proportional: it trains.
    doubled.points.push(PointLoad { at: [0.2, 0.2], force: [0.0, 0.0, 1.0], radius: 0.05 });
    assert_eq!(tr.local_update(doubled, &update).map(|r| r.scaled).unwrap_or(-1.0), 0.0);
    eprintln!("local update: error {before:.3} → {after:.3}, {rep:?}");
}
