//! Madgwick and Mahony on the x-io Fusion example IMU log (real data, 100 Hz): a stable
//! attitude, and a final tilt that agrees with the peer package `imufusion` (a different
//! AHRS — Madgwick's revised filter — so only to within half a degree after convergence).

use selvedge_perception::filters::ahrs::{tilt_deg, Madgwick, Mahony};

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
