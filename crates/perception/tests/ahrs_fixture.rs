//! Madgwick and Mahony on the x-io Fusion example IMU log (real data, 100 Hz): a stable
//! attitude, and a final tilt that agrees with the peer package `imufusion` (a different
//! AHRS — Madgwick's revised filter — so only to within half a degree after convergence).

use glam::{DQuat, DVec3};
use selvedge_perception::filters::ahrs::{tilt_deg, Madgwick, Mahony, Quaternion};

fn rows() -> Vec<[f64; 10]> {
    let p = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/fixtures/imu/fusion_sensor_data.csv");
    let text = std::fs::read_to_string(&p)
        .unwrap_or_else(|e| panic!("{}: {e} (the shared fixtures must sit beside the checkout)", p.display()));
    text.lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.trim().parse().unwrap_or(f64::NAN)).collect();
            std::array::from_fn(|k| v.get(k).copied().unwrap_or(f64::NAN))
        })
        .collect()
}

#[test]
fn both_filters_give_a_stable_attitude_that_agrees_with_imufusion() {
    let data = rows();
    assert!(data.len() > 13_000);
    let mut mg = Madgwick::new(0.1);
    let mut mh = Mahony::new(1.0, 0.0);
    for (i, r) in data.iter().enumerate() {
        let dt = 0.01; // imufusion's check used sample_rate = 100
        let g = [r[1].to_radians(), r[2].to_radians(), r[3].to_radians()];
        let a = [r[4], r[5], r[6]];
        mg.update(g, a, None, dt);
        mh.update(g, a, None, dt);
        for q in [mg.quaternion(), mh.quaternion()] {
            let n: f64 = q.iter().map(|x| x * x).sum();
            assert!((n - 1.0).abs() < 1e-9, "row {i}: |q|² = {n}");
        }
    }
    // imufusion's last row: roll −1.221586°, pitch 0.06446° → tilt 1.2233°.
    let expect = (1.221586f64.powi(2) + 0.06446f64.powi(2)).sqrt();
    for (name, q) in [("madgwick", mg.quaternion()), ("mahony", mh.quaternion())] {
        let t = tilt_deg(q);
        assert!((t - expect).abs() < 0.5, "{name}: final tilt {t}° vs imufusion {expect}°");
    }
    // While the sensor moves, the two disagree by up to ~11°: Mahony at k_P = 1 trusts the
    // accelerometer far more than Madgwick at β = 0.1 — a property of the gains, not an error.
}

fn dquat(q: Quaternion) -> DQuat {
    DQuat::from_xyzw(q[1], q[2], q[3], q[0])
}

/// Every row's attitude from both filters at 100 Hz, with the rows.
fn attitudes() -> (Vec<[f64; 10]>, Vec<DQuat>, Vec<DQuat>) {
    let data = rows();
    let (mut mg, mut mh) = (Madgwick::new(0.1), Mahony::new(1.0, 0.0));
    let (mut qg, mut qh) = (Vec::new(), Vec::new());
    for r in &data {
        let g = [r[1].to_radians(), r[2].to_radians(), r[3].to_radians()];
        let a = [r[4], r[5], r[6]];
        mg.update(g, a, None, 0.01);
        mh.update(g, a, None, 0.01);
        qg.push(dquat(mg.quaternion()));
        qh.push(dquat(mh.quaternion()));
    }
    (data, qg, qh)
}

#[test]
fn motion_phase_follows_the_gyro_and_quiet_phases_the_accelerometer() {
    let (data, qg, qh) = attitudes();
    let omega = |r: &[f64; 10]| DVec3::new(r[1], r[2], r[3]).length();
    // While the sensor turns (|ω| > 30 °/s), each filter's rotation over 0.1 s equals the
    // gyro's strapdown integral but for its correction, whose turn rate is bounded by the
    // gain: Madgwick subtracts β times a unit quaternion rate, i.e. at most 2β rad/s
    // (β = 0.1); Mahony adds k_P times the gravity error's cross product, |e| ≤ 1, so at
    // most k_P rad/s (k_P = 1). 0.05° covers the filters' first-order integration.
    let window = 10;
    let mut moving = 0;
    let (mut worst_g, mut worst_h) = (0.0f64, 0.0f64);
    for i in 1..data.len() - window {
        if omega(&data[i]) < 30.0 {
            continue;
        }
        moving += 1;
        let mut strapdown = DQuat::IDENTITY;
        for r in &data[i + 1..=i + window] {
            let w = DVec3::new(r[1], r[2], r[3]) * std::f64::consts::PI / 180.0;
            strapdown *= DQuat::from_scaled_axis(w * 0.01);
        }
        let angle = |q: &[DQuat]| (q[i].inverse() * q[i + window]).angle_between(strapdown).to_degrees();
        worst_g = worst_g.max(angle(&qg));
        worst_h = worst_h.max(angle(&qh));
    }
    eprintln!("moving rows {moving}: worst 0.1 s departure from the gyro: madgwick {worst_g}°, mahony {worst_h}°");
    assert!(moving > 500, "the log's motion phase: {moving} rows above 30 °/s");
    let bound = |rate: f64| (rate * 0.1).to_degrees() + 0.05;
    assert!(worst_g < bound(2.0 * 0.1), "madgwick departs from the gyro by {worst_g}° in 0.1 s");
    assert!(worst_h < bound(1.0), "mahony departs from the gyro by {worst_h}° in 0.1 s");
    // When the sensor has been still for 5 s after the first 10 s (|ω| < 2 °/s, |a|
    // within 2 % of 1 g, and the accelerometer's direction steady to 1°, so it measures
    // gravity alone), the estimated world up agrees with the measured gravity.
    const QUIET: usize = 500;
    let unit = |r: &[f64; 10]| DVec3::new(r[4], r[5], r[6]).normalize_or_zero();
    let (mut errs_g, mut errs_h, mut bias) = (Vec::new(), Vec::new(), Vec::new());
    for i in 1000..data.len() {
        let win = &data[i - QUIET..=i];
        let up = win.iter().map(unit).sum::<DVec3>().normalize_or_zero();
        let quiet = win.iter().all(|r| {
            omega(r) < 2.0
                && (DVec3::new(r[4], r[5], r[6]).length() - 1.0).abs() < 0.02
                && unit(r).angle_between(up).to_degrees() < 1.0
        });
        if !quiet {
            continue;
        }
        // Against the last 0.1 s of the accelerometer, which averages its noise.
        let a = data[i - 10..=i].iter().map(unit).sum::<DVec3>().normalize_or_zero();
        let err = |q: DQuat| (q * a).angle_between(DVec3::Z).to_degrees();
        errs_g.push(err(qg[i]));
        errs_h.push(err(qh[i]));
        bias.push(omega(&data[i]));
    }
    let max = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(*x));
    let mean_rate = bias.iter().sum::<f64>() / bias.len().max(1) as f64;
    eprintln!(
        "still rows {}: |ω| mean {mean_rate:.3} °/s; worst gravity error madgwick {:.3}°, mahony {:.3}°",
        bias.len(),
        max(&errs_g),
        max(&errs_h)
    );
    assert!(bias.len() > 1000, "the log's still phases: {} rows", bias.len());
    // A gyro that reads b while still leaves a steady error of at most asin(b / 2β) for
    // Madgwick and b / k_P for Mahony; the log reads 0.17 °/s on average while still
    // (0.003 rad/s), so ≤ 0.85° and ≤ 0.2°, plus the 0.1 s mean accelerometer's
    // direction noise of about 0.2°: 1° bounds both.
    assert!(max(&errs_g) < 1.0, "madgwick's up is {}° from gravity while still", max(&errs_g));
    assert!(max(&errs_h) < 1.0, "mahony's up is {}° from gravity while still", max(&errs_h));
}
