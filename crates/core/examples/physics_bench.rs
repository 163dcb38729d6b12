//! Physics benchmark (run by `cargo xtask bench physics`; an example of selvedge-core
//! because it sets selvedge-physics' solver beside core's deformation network): static solve and modal
//! precompute at several mesh sizes with their error against a fine reference, the cost
//! of one 1 ms modal step for K = 64, and of evaluating the displacement the renderer
//! needs per frame. Prints Markdown for docs/benchmarks.md.

use selvedge_core::network::{relative_l2, LocalUpdate, NetworkConfig, NetworkTrainer, Tape};
use selvedge_physics::{mesh_for_load, LoadCase, ModalBasis, ModalDynamics, PointLoad, Sheet, SheetMesh, SheetSolver};
use selvedge_types::scene::{
    BoundarySpec, DisplacementField, EdgeCondition, MaterialSpec, PrestressSpec, SceneSpec, SheetSpec, SCENE_FORMAT,
};
use selvedge_types::{Clock, MonotonicClock};

fn tapestry() -> Sheet {
    let scene = SceneSpec {
        format: SCENE_FORMAT.into(),
        sheet: SheetSpec {
            width_m: 1.0,
            height_m: 1.4,
            origin_m: [-0.5, -0.7, 0.0],
            s_axis: [1.0, 0.0, 0.0],
            t_axis: [0.0, 1.0, 0.0],
            band_m: 0.02,
            rest_offset: None,
        },
        boundary: BoundarySpec { t_max: EdgeCondition::Pinned, ..Default::default() },
        material: MaterialSpec { preset: Some("wool".into()), ..Default::default() },
        prestress: Some(PrestressSpec { gravity_m_s2: [0.0, -9.81, 0.0], tension_n_m: [0.0, 0.0] }),
    };
    let lib = selvedge_physics::builtin_materials().unwrap_or_else(|e| panic!("{e}"));
    Sheet::from_scene(&scene, &lib, "tapestry").unwrap_or_else(|e| panic!("{e}"))
}

fn press() -> LoadCase {
    LoadCase { points: vec![PointLoad { at: [0.5, 0.7], force: [0.0, 0.0, -1.0], radius: 0.01 }], ..Default::default() }
}

/// Relative L2 difference of `a` from `b` over a 51 × 71 grid of the 1.0 × 1.4 m sheet.
fn relative_l2_on_grid(a: impl Fn(f64, f64) -> f64, b: impl Fn(f64, f64) -> f64) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for j in 0..=70 {
        for i in 0..=50 {
            let (x, y) = (i as f64 / 50.0, j as f64 / 50.0);
            let (a, b) = (a(x, y), b(x, y));
            num += (a - b) * (a - b);
            den += b * b;
        }
    }
    (num / den).sqrt()
}

fn main() {
    let clock = MonotonicClock::new();
    let sheet = tapestry();
    let load = press();
    solver_section(&sheet, &load, &clock);
    point_force_section(&sheet, &clock);
    if let Some((solver, basis)) = modal_section(&sheet, &clock) {
        realtime_section(&sheet, &load, &solver, &basis, &clock);
    }
    network_section(&sheet, &clock);
}

/// The static solve of the 1 N press on uniform meshes against a 192-element reference.
fn solver_section(sheet: &Sheet, load: &LoadCase, clock: &MonotonicClock) {
    println!(
        "### Sheet solver on uniform meshes (tapestry 1.0 × 1.4 m, wool, pinned top, hanging under gravity; 1 N press, 1 cm contact)\n"
    );
    let reference = {
        let s = SheetSolver::new(sheet.clone(), SheetMesh::with_long_side(192, sheet.size))
            .unwrap_or_else(|e| panic!("{e}"));
        let u = s.solve(load).unwrap_or_else(|e| panic!("{e}"));
        (u.max_abs_normal(&[[0.5, 0.7]]).0, u)
    };
    println!("| mesh (elements) | unknowns | assemble + factor + solve | max \\|u_n\\| | error vs 192 mesh (peak) | relative L2 error (field) |");
    println!("|---|---|---|---|---|---|");
    for n in [24, 48, 96] {
        let t0 = clock.now();
        let s =
            SheetSolver::new(sheet.clone(), SheetMesh::with_long_side(n, sheet.size)).unwrap_or_else(|e| panic!("{e}"));
        let u = s.solve(load).unwrap_or_else(|e| panic!("{e}"));
        let secs = clock.now().seconds_since(t0);
        let (w, _) = u.max_abs_normal(&[[0.5, 0.7]]);
        let l2 = relative_l2_on_grid(|x, y| u.sample(x, y)[2], |x, y| reference.1.sample(x, y)[2]);
        println!(
            "| {:?} | {} | {:.1} ms | {:.4e} m | {:.3} % | {:.3} % |",
            s.mesh().cells,
            s.equations(),
            secs * 1e3,
            w,
            100.0 * (w - reference.0).abs() / reference.0,
            100.0 * l2
        );
    }
}

/// A point force on uniform meshes and on meshes graded around it.
fn point_force_section(sheet: &Sheet, clock: &MonotonicClock) {
    println!("\nThe same with a point force (no contact area), uniform meshes against meshes graded around the force (`physics solve` default):\n");
    println!("| mesh | unknowns | time | max \\|u_n\\| | change vs previous row |");
    println!("|---|---|---|---|---|");
    let point = LoadCase {
        points: vec![PointLoad { at: [0.5, 0.7], force: [0.0, 0.0, -1.0], radius: 0.0 }],
        ..Default::default()
    };
    for graded in [false, true] {
        let mut prev = None;
        for n in [24, 48, 96] {
            let mesh = if graded { mesh_for_load(sheet, n, &point) } else { SheetMesh::with_long_side(n, sheet.size) };
            let t0 = clock.now();
            let s = SheetSolver::new(sheet.clone(), mesh).unwrap_or_else(|e| panic!("{e}"));
            let u = s.solve(&point).unwrap_or_else(|e| panic!("{e}"));
            let secs = clock.now().seconds_since(t0);
            let (w, _) = u.max_abs_normal(&[[0.5, 0.7]]);
            let change = prev.map_or("—".to_string(), |p: f64| format!("{:.3} %", 100.0 * (w - p).abs() / w));
            let kind = if graded { "graded" } else { "uniform" };
            println!(
                "| {kind} {n} → {:?} | {} | {:.1} ms | {:.5e} m | {change} |",
                s.mesh().cells,
                s.equations(),
                secs * 1e3,
                w
            );
            prev = Some(w);
        }
    }
}

/// The modal basis (K = 64) at two mesh sizes; the finer solver and basis.
fn modal_section(sheet: &Sheet, clock: &MonotonicClock) -> Option<(SheetSolver, ModalBasis)> {
    println!("\n### Modal precompute (K = 64 lowest modes, shift-invert Lanczos)\n");
    println!("| mesh | transverse unknowns | time | f₁ | f₆₄ |");
    println!("|---|---|---|---|---|");
    let mut kept = None;
    for n in [24, 48] {
        let s =
            SheetSolver::new(sheet.clone(), SheetMesh::with_long_side(n, sheet.size)).unwrap_or_else(|e| panic!("{e}"));
        let t0 = clock.now();
        let b = ModalBasis::compute(&s, 64).unwrap_or_else(|e| panic!("{e}"));
        let secs = clock.now().seconds_since(t0);
        let f = b.frequencies_hz();
        println!(
            "| {:?} | {} | {:.2} s | {:.4} Hz | {:.4} Hz |",
            s.mesh().cells,
            s.transverse_equations(),
            secs,
            f[0],
            f[63]
        );
        kept = Some((s, b));
    }
    kept
}

/// The per-step and per-frame costs of the modal dynamics, and its truncation error.
fn realtime_section(sheet: &Sheet, load: &LoadCase, solver: &SheetSolver, basis: &ModalBasis, clock: &MonotonicClock) {
    println!("\n### Real-time costs (mesh {:?}, K = {})\n", solver.mesh().cells, basis.len());
    let mut d = ModalDynamics::new(basis, 1e-3).unwrap_or_else(|e| panic!("{e}"));
    let mut f = vec![0.0; basis.len()];
    basis.modal_forces(load, &mut f);
    let steps = 2_000_000;
    let t0 = clock.now();
    for _ in 0..steps {
        d.step(std::hint::black_box(&f));
    }
    let step_us = clock.now().seconds_since(t0) / steps as f64 * 1e6;
    let [ni, nj] = basis.mesh().nodes();
    let mut field = DisplacementField::zeros(ni, nj, sheet.size[0], sheet.size[1]).unwrap_or_else(|e| panic!("{e}"));
    let reps = 2000;
    let t0 = clock.now();
    for _ in 0..reps {
        d.displacement_into(basis, &mut field).unwrap_or_else(|e| panic!("{e}"));
        std::hint::black_box(&field);
    }
    let eval_ms = clock.now().seconds_since(t0) / reps as f64 * 1e3;
    let reps_f = 2000;
    let t0 = clock.now();
    for _ in 0..reps_f {
        basis.modal_forces(std::hint::black_box(load), &mut f);
    }
    let force_ms = clock.now().seconds_since(t0) / reps_f as f64 * 1e3;
    // Modal truncation: static answer of the kept modes against the full static solve.
    let u = solver.solve(load).unwrap_or_else(|e| panic!("{e}"));
    let omega = basis.angular_frequencies();
    let modal_at = |s: f64, t: f64| -> f64 {
        (0..basis.len()).map(|k| f[k] / (omega[k] * omega[k]) * basis.shape_at(k, s, t)).sum()
    };
    let l2 = relative_l2_on_grid(modal_at, |x, y| u.sample(x, y)[2]);
    println!("| quantity | cost | target |");
    println!("|---|---|---|");
    println!("| modal step (K = {}, one 1 ms step) | {:.3} µs | ≤ 20 µs |", basis.len(), step_us);
    println!("| displacement field for the renderer ({ni}×{nj} nodes) | {:.3} ms | ≤ 0.5 ms |", eval_ms);
    println!("| modal forces of one touch (1 cm contact, K = {}) | {:.3} ms | — |", basis.len(), force_ms);
    println!(
        "\nModal truncation (K = {}): static response of the kept modes vs the full static solve under the press: \
         relative L2 error {:.2} %, at the press {:.2} %.",
        basis.len(),
        100.0 * l2,
        100.0 * (modal_at(0.5, 0.7) - u.sample(0.5, 0.7)[2]).abs() / u.sample(0.5, 0.7)[2].abs()
    );
}

/// The deformation network against the solver on the tapestry touch, with both costs.
fn network_section(sheet: &Sheet, clock: &MonotonicClock) {
    let steps: usize = std::env::var("NETWORK_STEPS").ok().and_then(|s| s.parse().ok()).unwrap_or(3000);
    let touch = LoadCase {
        points: vec![PointLoad { at: [0.5, 0.7], force: [0.0, 0.0, -1.0], radius: 0.03 }],
        ..Default::default()
    };
    let t0 = clock.now();
    let solver = SheetSolver::new(sheet.clone(), mesh_for_load(sheet, 48, &touch)).unwrap_or_else(|e| panic!("{e}"));
    let reference = solver.solve(&touch).unwrap_or_else(|e| panic!("{e}"));
    let solve_s = clock.now().seconds_since(t0);
    let mut tr =
        NetworkTrainer::new(sheet.clone(), touch, NetworkConfig::default(), 0).unwrap_or_else(|e| panic!("{e}"));
    println!("\n### Deformation network vs sheet solver (tapestry, 1 N touch, 3 cm fingertip contact)\n");
    println!("| training steps | training time | relative L2 error of u_n vs solver |");
    println!("|---|---|---|");
    let t0 = clock.now();
    let mut done = 0;
    let mut err = 1.0;
    let lr = |done: usize| 1e-2 * 0.01f64.powf(done as f64 / steps as f64);
    for chunk in [steps / 4, steps / 4, steps / 2] {
        tr.train_range(chunk, lr(done), lr(done + chunk));
        done += chunk;
        err = relative_l2(tr.network(), |s, t| reference.sample(s, t)[2], sheet.size, 60);
        println!("| {done} | {:.1} s | {:.2} % |", clock.now().seconds_since(t0), 100.0 * err);
    }
    let [ni, nj] = SheetMesh::with_long_side(48, sheet.size).nodes();
    let mut tape = Tape::default();
    let reps = 20;
    let t0 = clock.now();
    let mut acc = 0.0;
    for _ in 0..reps {
        for j in 0..nj {
            for i in 0..ni {
                let (s, t) = (sheet.size[0] * i as f64 / (ni - 1) as f64, sheet.size[1] * j as f64 / (nj - 1) as f64);
                acc += tr.network().displacement(s, t, &mut tape);
            }
        }
    }
    std::hint::black_box(acc);
    let net_ms = clock.now().seconds_since(t0) / reps as f64 * 1e3;
    println!(
        "\nError {:.2} % (target ≤ 5 %). Evaluating the {ni}×{nj} displacement grid: network {:.2} ms ({} parameters, \
         one thread); the static solve it replaces {:.1} ms (assembly + factor + solve, {} unknowns).",
        100.0 * err,
        net_ms,
        tr.network().parameter_count(),
        solve_s * 1e3,
        solver.equations()
    );
    local_update_section(sheet, &tr);
}

/// The local incremental update: a visit's sequence of loads from the trained network,
/// each adapted with the default budget (only the entries around the change) and, for
/// comparison, the same steps on every parameter; error against the solver and cost.
fn local_update_section(sheet: &Sheet, trained: &NetworkTrainer) {
    let at = |points: &[([f64; 2], f64)]| LoadCase {
        points: points.iter().map(|&(at, f)| PointLoad { at, force: [0.0, 0.0, -f], radius: 0.03 }).collect(),
        ..Default::default()
    };
    let events: [(&str, LoadCase); 4] = [
        ("press moves to (0.3, 0.5)", at(&[([0.3, 0.5], 1.0)])),
        ("press moves to (0.7, 1.1)", at(&[([0.7, 1.1], 1.0)])),
        ("a second finger at (0.3, 0.4)", at(&[([0.7, 1.1], 1.0), ([0.3, 0.4], 1.0)])),
        ("both press twice as hard", at(&[([0.7, 1.1], 2.0), ([0.3, 0.4], 2.0)])),
    ];
    let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<f64>().ok());
    let update = LocalUpdate {
        steps: env("LOCAL_STEPS").map_or(LocalUpdate::default().steps, |v| v as usize),
        rate: env("LOCAL_RATE").unwrap_or(LocalUpdate::default().rate),
        ..LocalUpdate::default()
    };
    let everything = LocalUpdate { support_margin_m: 10.0, ..update };
    let copy = |from: &NetworkTrainer| {
        let mut t = NetworkTrainer::new(sheet.clone(), from.load().clone(), NetworkConfig::default(), 0)
            .unwrap_or_else(|e| panic!("{e}"));
        *t.network_mut() = from.network().clone();
        t
    };
    let mut local = copy(trained);
    let mut full = copy(trained);
    println!(
        "\n#### Local incremental update (default budget: {} steps of {} points, Ω_p = contacts + {} cm, MLP at {}×)\n",
        update.steps,
        update.batch,
        update.support_margin_m * 100.0,
        update.mlp_rate_fraction
    );
    println!("| event | error before | after local update | grid entries updated | cost | same steps, every parameter | cost |");
    println!("|---|---|---|---|---|---|---|");
    let (mut cost_local, mut cost_full) = (0.0, 0.0);
    for (name, load) in events {
        let solver = SheetSolver::new(sheet.clone(), mesh_for_load(sheet, 48, &load)).unwrap_or_else(|e| panic!("{e}"));
        let reference = solver.solve(&load).unwrap_or_else(|e| panic!("{e}"));
        let error = |t: &NetworkTrainer| relative_l2(t.network(), |s, t| reference.sample(s, t)[2], sheet.size, 60);
        let before = error(&local);
        let rl = local.local_update(load.clone(), &update).unwrap_or_else(|e| panic!("{e}"));
        let rf = full.local_update(load, &everything).unwrap_or_else(|e| panic!("{e}"));
        cost_local += rl.seconds;
        cost_full += rf.seconds;
        println!(
            "| {name} | {:.1} % | {:.1} % | {} of {} ({:.0} %) | {:.0} ms | {:.1} % | {:.0} ms |",
            100.0 * before,
            100.0 * error(&local),
            rl.entries_updated,
            rl.table_entries,
            100.0 * rl.entries_updated as f64 / rl.table_entries as f64,
            rl.seconds * 1e3,
            100.0 * error(&full),
            rf.seconds * 1e3
        );
    }
    println!(
        "\nMean cost per update: local {:.0} ms, every parameter {:.0} ms ({} worker threads).",
        cost_local / 4.0 * 1e3,
        cost_full / 4.0 * 1e3,
        rayon::current_num_threads()
    );
}
