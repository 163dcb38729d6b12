//! An IMU log (CSV: time s, gyro x y z in °/s, accel x y z, optional mag x y z) run
//! through an attitude filter ([`ahrs_csv`]) — what `selvedge imu ahrs` writes, one
//! orientation per row.

use super::ahrs::{Madgwick, Mahony, Quaternion};

/// Either attitude filter, behind one `update`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AhrsFilter {
    /// Madgwick's gradient-descent filter.
    Madgwick(Madgwick),
    /// Mahony's complementary filter.
    Mahony(Mahony),
}

impl AhrsFilter {
    /// One measurement: gyro in rad/s, accelerometer and magnetometer in any unit.
    pub fn update(&mut self, gyro: [f64; 3], accel: [f64; 3], mag: Option<[f64; 3]>, dt: f64) {
        match self {
            AhrsFilter::Madgwick(f) => f.update(gyro, accel, mag, dt),
            AhrsFilter::Mahony(f) => f.update(gyro, accel, mag, dt),
        }
    }

    /// The current orientation.
    pub fn quaternion(&self) -> Quaternion {
        match self {
            AhrsFilter::Madgwick(f) => f.quaternion(),
            AhrsFilter::Mahony(f) => f.quaternion(),
        }
    }
}

/// Why an IMU log could not be read; the message names the file, line and column.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AhrsCsvError {
    /// A cell is not a number.
    #[error("{origin}:{line}: column {column} {text:?} is not a number")]
    NotANumber {
        /// The file.
        origin: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// The cell.
        text: String,
    },
    /// A row has fewer than seven columns.
    #[error("{origin}:{line}: {columns} columns; need time, gyro x y z, accel x y z [, mag x y z]")]
    TooFewColumns {
        /// The file.
        origin: String,
        /// 1-based line.
        line: usize,
        /// Columns found.
        columns: usize,
    },
}

/// Runs `filter` over the rows of the log `text` (a header line, then one row per
/// sample; blank lines skipped) and returns (time, orientation) per row. The step is
/// 1 / `rate_hz` when given, else the time to the previous row (to the next one for the
/// first row). `origin` names the file in errors.
pub fn ahrs_csv(
    text: &str,
    origin: &str,
    filter: &mut AhrsFilter,
    rate_hz: Option<f64>,
) -> Result<Vec<(f64, Quaternion)>, AhrsCsvError> {
    let rows = parse_rows(text, origin)?;
    let mut out = Vec::with_capacity(rows.len());
    for (i, v) in rows.iter().enumerate() {
        let dt = match rate_hz {
            Some(r) => 1.0 / r,
            None if i > 0 => v[0] - rows[i - 1][0],
            None => rows.get(1).map_or(0.0, |n| n[0] - v[0]),
        };
        let gyro = [v[1].to_radians(), v[2].to_radians(), v[3].to_radians()];
        let mag = (v.len() >= 10).then(|| [v[7], v[8], v[9]]);
        filter.update(gyro, [v[4], v[5], v[6]], mag, dt);
        out.push((v[0], filter.quaternion()));
    }
    Ok(out)
}

/// The numeric rows of the log, each with at least seven columns.
fn parse_rows(text: &str, origin: &str) -> Result<Vec<Vec<f64>>, AhrsCsvError> {
    let mut rows = Vec::new();
    for (n, line) in text.lines().enumerate().skip(1) {
        if line.trim().is_empty() {
            continue;
        }
        let v = line
            .split(',')
            .enumerate()
            .map(|(c, x)| {
                x.trim().parse::<f64>().map_err(|_| AhrsCsvError::NotANumber {
                    origin: origin.to_string(),
                    line: n + 1,
                    column: c + 1,
                    text: x.trim().to_string(),
                })
            })
            .collect::<Result<Vec<f64>, _>>()?;
        if v.len() < 7 {
            return Err(AhrsCsvError::TooFewColumns { origin: origin.to_string(), line: n + 1, columns: v.len() });
        }
        rows.push(v);
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filters::ahrs::tilt_deg;

    /// Gravity tilted 30° about x, still: the filter settles on a 30° tilt, with the
    /// step from the timestamps or from the rate.
    #[test]
    fn a_still_tilted_log_settles_on_its_tilt() {
        let (s, c) = 30f64.to_radians().sin_cos();
        let mut text = String::from("t,gx,gy,gz,ax,ay,az\n");
        for k in 0..4000 {
            text.push_str(&format!("{},0,0,0,0,{},{}\n", k as f64 * 0.01, s * 9.81, c * 9.81));
        }
        for rate in [None, Some(100.0)] {
            let mut f = AhrsFilter::Mahony(Mahony::new(1.0, 0.0));
            let q = ahrs_csv(&text, "log.csv", &mut f, rate).expect("log");
            assert_eq!(q.len(), 4000);
            let tilt = tilt_deg(q[3999].1);
            assert!((tilt - 30.0).abs() < 0.5, "{rate:?}: {tilt}°");
        }
    }

    #[test]
    fn errors_name_the_file_line_and_column() {
        let mut f = AhrsFilter::Madgwick(Madgwick::new(0.1));
        let e = ahrs_csv("h\n0,0,0,0,0,0,1\n0.01,0,x,0,0,0,1\n", "log.csv", &mut f, None).expect_err("bad cell");
        assert_eq!(e.to_string(), "log.csv:3: column 3 \"x\" is not a number");
        let e = ahrs_csv("h\n\n0,0,0\n", "log.csv", &mut f, None).expect_err("short row");
        assert!(e.to_string().starts_with("log.csv:3: 3 columns"), "{e}");
    }
}
