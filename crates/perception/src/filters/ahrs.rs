//! Attitude and heading reference: Madgwick's gradient-descent filter (S. Madgwick, "An
//! efficient orientation filter for inertial and inertial/magnetic sensor arrays", 2010,
//! IMU and MARG forms) and Mahony's explicit complementary filter (R. Mahony, T. Hamel,
//! J.-M. Pflimlin, "Nonlinear complementary filters on the special orthogonal group",
//! IEEE TAC 2008), implemented from the papers.
//!
//! Both keep a unit quaternion q = (w, x, y, z) that rotates sensor-frame vectors into a
//! z-up world frame, v_world = q v_sensor q*. Gyro in rad/s; accelerometer and
//! magnetometer in any unit (only their directions are used). A zero or non-finite
//! measurement is skipped for that step (the gyro still integrates), so a device can
//! send anything without the attitude becoming NaN.

/// (w, x, y, z), unit.
pub type Quaternion = [f64; 4];

fn normalize(v: [f64; 3]) -> Option<[f64; 3]> {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    (n.is_finite() && n > 0.0).then(|| [v[0] / n, v[1] / n, v[2] / n])
}

fn normalize_q(q: Quaternion) -> Quaternion {
    let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    if n.is_finite() && n > 0.0 {
        q.map(|x| x / n)
    } else {
        [1.0, 0.0, 0.0, 0.0]
    }
}

fn finite3(v: Option<[f64; 3]>) -> Option<[f64; 3]> {
    v.filter(|v| v.iter().all(|x| x.is_finite()))
}

/// q̇ = ½ q ⊗ (0, ω).
fn rate(q: Quaternion, g: [f64; 3]) -> Quaternion {
    let [w, x, y, z] = q;
    [
        0.5 * (-x * g[0] - y * g[1] - z * g[2]),
        0.5 * (w * g[0] + y * g[2] - z * g[1]),
        0.5 * (w * g[1] - x * g[2] + z * g[0]),
        0.5 * (w * g[2] + x * g[1] - y * g[0]),
    ]
}

/// Madgwick's filter with gain β (rad/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Madgwick {
    /// Gradient-descent step gain β.
    pub beta: f64,
    q: Quaternion,
}

impl Madgwick {
    /// Starts at the identity attitude.
    pub fn new(beta: f64) -> Self {
        Self { beta, q: [1.0, 0.0, 0.0, 0.0] }
    }

    /// The attitude.
    pub fn quaternion(&self) -> Quaternion {
        self.q
    }

    /// One step of `dt` seconds with gyro (rad/s), accelerometer and optional magnetometer.
    pub fn update(&mut self, gyro: [f64; 3], accel: [f64; 3], mag: Option<[f64; 3]>, dt: f64) {
        if !(dt.is_finite() && dt > 0.0) || gyro.iter().any(|x| !x.is_finite()) {
            return;
        }
        let [q0, q1, q2, q3] = self.q;
        let mut qdot = rate(self.q, gyro);
        if let Some(a) = finite3(normalize(accel)) {
            let step: [f64; 4] = match finite3(mag.and_then(normalize)) {
                Some(m) => {
                    // Earth's field direction in the world frame: h = q m q*, b = (|h_xy|, 0, h_z).
                    let hx = 2.0
                        * (m[0] * (0.5 - q2 * q2 - q3 * q3) + m[1] * (q1 * q2 - q0 * q3) + m[2] * (q1 * q3 + q0 * q2));
                    let hy = 2.0
                        * (m[0] * (q1 * q2 + q0 * q3) + m[1] * (0.5 - q1 * q1 - q3 * q3) + m[2] * (q2 * q3 - q0 * q1));
                    let bx = (hx * hx + hy * hy).sqrt();
                    let bz = 2.0
                        * (m[0] * (q1 * q3 - q0 * q2) + m[1] * (q2 * q3 + q0 * q1) + m[2] * (0.5 - q1 * q1 - q2 * q2));
                    // Objective f (gravity and field residuals in the sensor frame) and Jᵀf.
                    let f = [
                        2.0 * (q1 * q3 - q0 * q2) - a[0],
                        2.0 * (q0 * q1 + q2 * q3) - a[1],
                        2.0 * (0.5 - q1 * q1 - q2 * q2) - a[2],
                        2.0 * bx * (0.5 - q2 * q2 - q3 * q3) + 2.0 * bz * (q1 * q3 - q0 * q2) - m[0],
                        2.0 * bx * (q1 * q2 - q0 * q3) + 2.0 * bz * (q0 * q1 + q2 * q3) - m[1],
                        2.0 * bx * (q0 * q2 + q1 * q3) + 2.0 * bz * (0.5 - q1 * q1 - q2 * q2) - m[2],
                    ];
                    let j: [[f64; 4]; 6] = [
                        [-2.0 * q2, 2.0 * q3, -2.0 * q0, 2.0 * q1],
                        [2.0 * q1, 2.0 * q0, 2.0 * q3, 2.0 * q2],
                        [0.0, -4.0 * q1, -4.0 * q2, 0.0],
                        [-2.0 * bz * q2, 2.0 * bz * q3, -4.0 * bx * q2 - 2.0 * bz * q0, -4.0 * bx * q3 + 2.0 * bz * q1],
                        [
                            -2.0 * bx * q3 + 2.0 * bz * q1,
                            2.0 * bx * q2 + 2.0 * bz * q0,
                            2.0 * bx * q1 + 2.0 * bz * q3,
                            -2.0 * bx * q0 + 2.0 * bz * q2,
                        ],
                        [2.0 * bx * q2, 2.0 * bx * q3 - 4.0 * bz * q1, 2.0 * bx * q0 - 4.0 * bz * q2, 2.0 * bx * q1],
                    ];
                    std::array::from_fn(|c| (0..6).map(|r| j[r][c] * f[r]).sum::<f64>())
                }
                None => {
                    let f = [
                        2.0 * (q1 * q3 - q0 * q2) - a[0],
                        2.0 * (q0 * q1 + q2 * q3) - a[1],
                        2.0 * (0.5 - q1 * q1 - q2 * q2) - a[2],
                    ];
                    let j: [[f64; 4]; 3] = [
                        [-2.0 * q2, 2.0 * q3, -2.0 * q0, 2.0 * q1],
                        [2.0 * q1, 2.0 * q0, 2.0 * q3, 2.0 * q2],
                        [0.0, -4.0 * q1, -4.0 * q2, 0.0],
                    ];
                    std::array::from_fn(|c| (0..3).map(|r| j[r][c] * f[r]).sum::<f64>())
                }
            };
            let n = step.iter().map(|x| x * x).sum::<f64>().sqrt();
            if n > 0.0 && n.is_finite() {
                for k in 0..4 {
                    qdot[k] -= self.beta * step[k] / n;
                }
            }
        }
        self.q = normalize_q(std::array::from_fn(|k| self.q[k] + qdot[k] * dt));
    }
}

/// Mahony's explicit complementary filter with proportional gain k_P and integral gain
/// k_I (rad/s per unit error; the error is the full cross product of measured and
/// estimated directions). The integral term is the gyro-bias estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mahony {
    /// Proportional gain k_P.
    pub kp: f64,
    /// Integral gain k_I.
    pub ki: f64,
    q: Quaternion,
    bias: [f64; 3],
}

impl Mahony {
    /// Starts at the identity attitude with zero bias.
    pub fn new(kp: f64, ki: f64) -> Self {
        Self { kp, ki, q: [1.0, 0.0, 0.0, 0.0], bias: [0.0; 3] }
    }

    /// The attitude.
    pub fn quaternion(&self) -> Quaternion {
        self.q
    }

    /// The integral term (minus the estimated gyro bias), rad/s.
    pub fn integral(&self) -> [f64; 3] {
        self.bias
    }

    /// One step of `dt` seconds.
    pub fn update(&mut self, gyro: [f64; 3], accel: [f64; 3], mag: Option<[f64; 3]>, dt: f64) {
        if !(dt.is_finite() && dt > 0.0) || gyro.iter().any(|x| !x.is_finite()) {
            return;
        }
        let [q0, q1, q2, q3] = self.q;
        let mut g = gyro;
        if let Some(a) = finite3(normalize(accel)) {
            // Estimated gravity direction in the sensor frame, v = q* (0,0,1) q.
            let v = [2.0 * (q1 * q3 - q0 * q2), 2.0 * (q0 * q1 + q2 * q3), q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3];
            let mut e = [a[1] * v[2] - a[2] * v[1], a[2] * v[0] - a[0] * v[2], a[0] * v[1] - a[1] * v[0]];
            if let Some(m) = finite3(mag.and_then(normalize)) {
                let hx =
                    2.0 * (m[0] * (0.5 - q2 * q2 - q3 * q3) + m[1] * (q1 * q2 - q0 * q3) + m[2] * (q1 * q3 + q0 * q2));
                let hy =
                    2.0 * (m[0] * (q1 * q2 + q0 * q3) + m[1] * (0.5 - q1 * q1 - q3 * q3) + m[2] * (q2 * q3 - q0 * q1));
                let bx = (hx * hx + hy * hy).sqrt();
                let bz =
                    2.0 * (m[0] * (q1 * q3 - q0 * q2) + m[1] * (q2 * q3 + q0 * q1) + m[2] * (0.5 - q1 * q1 - q2 * q2));
                let w = [
                    2.0 * (bx * (0.5 - q2 * q2 - q3 * q3) + bz * (q1 * q3 - q0 * q2)),
                    2.0 * (bx * (q1 * q2 - q0 * q3) + bz * (q0 * q1 + q2 * q3)),
                    2.0 * (bx * (q0 * q2 + q1 * q3) + bz * (0.5 - q1 * q1 - q2 * q2)),
                ];
                e[0] += m[1] * w[2] - m[2] * w[1];
                e[1] += m[2] * w[0] - m[0] * w[2];
                e[2] += m[0] * w[1] - m[1] * w[0];
            }
            if self.ki > 0.0 {
                for k in 0..3 {
                    self.bias[k] += self.ki * e[k] * dt;
                }
            } else {
                self.bias = [0.0; 3];
            }
            for k in 0..3 {
                g[k] += self.kp * e[k] + self.bias[k];
            }
        }
        let qdot = rate(self.q, g);
        self.q = normalize_q(std::array::from_fn(|k| self.q[k] + qdot[k] * dt));
    }
}

/// Tilt of the sensor's z axis from world up, degrees.
pub fn tilt_deg(q: Quaternion) -> f64 {
    let [w, x, y, _] = q;
    let zz = 1.0 - 2.0 * (x * x + y * y);
    zz.clamp(-1.0, 1.0).acos().to_degrees() * if w.is_finite() { 1.0 } else { f64::NAN }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_filters_converge_to_a_static_tilt_and_stay_finite_on_garbage() {
        // Sensor tilted 30° about x: gravity in the sensor frame (0, sin 30°, cos 30°).
        let t = 30f64.to_radians();
        let a = [0.0, t.sin(), t.cos()];
        let mut mg = Madgwick::new(0.1);
        let mut mh = Mahony::new(1.0, 0.0);
        for _ in 0..20_000 {
            mg.update([0.0; 3], a, None, 0.01);
            mh.update([0.0; 3], a, None, 0.01);
        }
        // Madgwick's normalised gradient step leaves a limit cycle of about β·dt (0.06°).
        assert!((tilt_deg(mg.quaternion()) - 30.0).abs() < 0.1, "{}", tilt_deg(mg.quaternion()));
        assert!((tilt_deg(mh.quaternion()) - 30.0).abs() < 0.01, "{}", tilt_deg(mh.quaternion()));
        for f in [f64::NAN, f64::INFINITY] {
            mg.update([f, 0.0, 0.0], [f, 0.0, 1.0], Some([f; 3]), 0.01);
            mh.update([0.0; 3], [0.0, 0.0, 0.0], Some([0.0; 3]), f);
            mh.update([0.0; 3], [f, 1.0, 0.0], None, 0.01);
        }
        assert!(mg.quaternion().iter().chain(&mh.quaternion()).all(|x| x.is_finite()));
    }

    #[test]
    fn gyro_integrates_a_known_rotation() {
        // 90°/s about z for 1 s without corrections: a quarter turn.
        let mut mh = Mahony::new(0.0, 0.0);
        for _ in 0..10_000 {
            mh.update([0.0, 0.0, std::f64::consts::FRAC_PI_2], [f64::NAN; 3], None, 1e-4);
        }
        let q = mh.quaternion();
        let half = std::f64::consts::FRAC_PI_4;
        assert!((q[0] - half.cos()).abs() < 1e-6 && (q[3] - half.sin()).abs() < 1e-6, "{q:?}");
    }

    #[test]
    fn mahony_integral_learns_a_gyro_bias() {
        let mut mh = Mahony::new(1.0, 0.1);
        let a = [0.0, 0.0, 1.0];
        for _ in 0..200_000 {
            mh.update([0.01, -0.02, 0.0], a, None, 0.01);
        }
        let b = mh.integral();
        assert!((b[0] + 0.01).abs() < 1e-4 && (b[1] - 0.02).abs() < 1e-4, "{b:?}");
        assert!(tilt_deg(mh.quaternion()) < 0.05);
    }
}
