//! The One Euro filter (Casiez, Roussel & Vogel, "1€ Filter: A Simple Speed-based Low-pass
//! Filter for Noisy Input in Interactive Systems", CHI 2012), used on contact positions and
//! pressure: it removes jitter when a finger rests and adds little lag when it moves fast.
//!
//! The filter is a first-order low-pass `x̂ᵢ = α·xᵢ + (1 − α)·x̂ᵢ₋₁` with
//! `α = 1 / (1 + τ/Tₑ)`, `τ = 1 / (2π·f_c)` and `Tₑ = 1 / rate`. Its cutoff adapts to the
//! speed: the derivative `ẋᵢ = (xᵢ − x̂ᵢ₋₁)·rate` (taken against the previous *filtered*
//! value, as the authors' reference implementation does since 2023) is low-passed with the
//! fixed cutoff `d_cutoff_hz`, and `f_c = min_cutoff_hz + beta·|ẋ̂ᵢ|`. The first sample
//! passes through unfiltered and starts the derivative at 0.
//!
//! Sampling rate: [`OneEuroFilter::filter`] uses the current rate (initially
//! [`OneEuroParams::freq_hz`]); [`OneEuroFilter::filter_at`] first re-estimates it as
//! `1 / (t − t_prev)` whenever the new timestamp is later than the previous one.
//!
//! Robustness (nothing an input does can panic or poison the state):
//! - a NaN or infinite value is skipped: the state (including the last timestamp) is left
//!   as it was and the last output is returned (the value itself if there is no output yet);
//! - a timestamp that is not later than the previous one (duplicate or backwards) keeps the
//!   previous rate; it still becomes the reference for the next sample, as in the reference
//!   implementation, so a device clock that restarts is followed after one sample;
//! - a non-finite timestamp counts as "no timestamp": the current rate is used and the next
//!   timestamped sample does not re-estimate the rate;
//! - a rate estimate that is not a positive finite number (a sub-nanosecond `dt` that
//!   overflows) is ignored, and intermediate values saturate at ±`f64::MAX`.

use std::f64::consts::PI;
use std::io::{BufRead, BufWriter, Write};

use selvedge_types::Timestamp;
use serde::{Deserialize, Serialize};

/// Parameters of a One Euro filter, named as in the paper (`mincutoff`, `beta`, `dcutoff`)
/// plus the sampling rate used when timestamps do not give one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OneEuroParams {
    /// Sampling rate in Hz: used for every sample by [`OneEuroFilter::filter`], and by
    /// [`OneEuroFilter::filter_at`] until two increasing timestamps give an estimate.
    pub freq_hz: f64,
    /// Cutoff in Hz at rest (`mincutoff`): lower removes more jitter but adds lag.
    pub min_cutoff_hz: f64,
    /// Speed coefficient (`beta`, in cutoff Hz per unit/s of speed): higher lags less when
    /// moving fast. 0 makes the filter a fixed low-pass at `min_cutoff_hz`.
    pub beta: f64,
    /// Cutoff in Hz of the low-pass filter on the derivative (`dcutoff`).
    pub d_cutoff_hz: f64,
}

impl Default for OneEuroParams {
    /// The authors' defaults: 120 Hz, `mincutoff` 1 Hz, `beta` 0, `dcutoff` 1 Hz.
    fn default() -> Self {
        OneEuroParams { freq_hz: 120.0, min_cutoff_hz: 1.0, beta: 0.0, d_cutoff_hz: 1.0 }
    }
}

impl OneEuroParams {
    /// Checks that the rate and cutoffs are positive and finite and `beta` is finite and
    /// non-negative (otherwise the smoothing factor would leave (0, 1]).
    pub fn validate(&self) -> Result<(), OneEuroError> {
        let positive = "must be a positive finite number";
        check("freq_hz", self.freq_hz, self.freq_hz.is_finite() && self.freq_hz > 0.0, positive)?;
        check(
            "min_cutoff_hz",
            self.min_cutoff_hz,
            self.min_cutoff_hz.is_finite() && self.min_cutoff_hz > 0.0,
            positive,
        )?;
        check("beta", self.beta, self.beta.is_finite() && self.beta >= 0.0, "must be a finite number >= 0")?;
        check("d_cutoff_hz", self.d_cutoff_hz, self.d_cutoff_hz.is_finite() && self.d_cutoff_hz > 0.0, positive)
    }
}

fn check(name: &'static str, value: f64, ok: bool, requirement: &'static str) -> Result<(), OneEuroError> {
    if ok {
        Ok(())
    } else {
        Err(OneEuroError::InvalidParam { name, value, requirement })
    }
}

/// Why a One Euro filter could not be built or a CSV stream could not be filtered.
#[derive(Debug, thiserror::Error)]
pub enum OneEuroError {
    /// A parameter is out of range.
    #[error("one-euro parameter {name} = {value}: {requirement}")]
    InvalidParam {
        /// The parameter's field name in [`OneEuroParams`], e.g. `min_cutoff_hz`.
        name: &'static str,
        /// The rejected value.
        value: f64,
        /// What the value must be.
        requirement: &'static str,
    },
    /// A CSV line is malformed.
    #[error("{origin}:{line}: {field}: {message}")]
    Csv {
        /// The file (or stream name) being read.
        origin: String,
        /// 1-based line number.
        line: usize,
        /// The column (`timestamp_s`, `value`) or `line` when the whole line is wrong.
        field: &'static str,
        /// What is wrong.
        message: String,
    },
    /// Reading the CSV input failed.
    #[error("{origin}:{line}: cannot read: {source}")]
    Read {
        /// The file (or stream name) being read.
        origin: String,
        /// 1-based number of the line being read.
        line: usize,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// Writing the filtered output failed.
    #[error("cannot write filtered output of {origin} (input line {line}): {source}")]
    Write {
        /// The file (or stream name) being filtered.
        origin: String,
        /// 1-based input line whose output was being written (0: the header).
        line: usize,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
}

impl OneEuroError {
    /// The 1-based input line the error is about (`None` for parameter errors).
    pub fn line(&self) -> Option<usize> {
        match self {
            OneEuroError::InvalidParam { .. } => None,
            OneEuroError::Csv { line, .. } | OneEuroError::Read { line, .. } | OneEuroError::Write { line, .. } => {
                Some(*line)
            }
        }
    }
}

/// The smoothing factor `α = 1 / (1 + τ/Tₑ)` of a first-order low-pass with cutoff
/// `cutoff_hz` (`τ = 1/(2π·cutoff)`) sampled at `rate_hz` (`Tₑ = 1/rate`); in (0, 1] for
/// positive inputs, and 1 (no smoothing) for an infinite cutoff.
pub fn smoothing_factor(cutoff_hz: f64, rate_hz: f64) -> f64 {
    let te = 1.0 / rate_hz;
    let tau = 1.0 / (2.0 * PI * cutoff_hz);
    1.0 / (1.0 + tau / te)
}

/// Clamps overflowed intermediates to ±`f64::MAX` so the state stays finite.
fn saturate(v: f64) -> f64 {
    if v.is_nan() {
        0.0
    } else {
        v.clamp(f64::MIN, f64::MAX)
    }
}

/// A One Euro filter for one scalar channel (filter x and y of a contact separately).
/// See the module docs for the equations and for what happens on bad input.
///
/// ```
/// use selvedge_perception::filters::{OneEuroFilter, OneEuroParams};
/// let params = OneEuroParams { freq_hz: 120.0, min_cutoff_hz: 1.0, beta: 0.1, d_cutoff_hz: 1.0 };
/// let mut f = OneEuroFilter::new(params)?;
/// assert_eq!(f.filter_at(0.5, 0.0), 0.5); // the first sample passes through
/// let smoothed = f.filter_at(0.6, 1.0 / 120.0);
/// assert!(smoothed > 0.5 && smoothed < 0.6); // a jump is followed, not copied
/// assert_eq!(f.filter_at(f64::NAN, 2.0 / 120.0), smoothed); // bad input is skipped
/// # Ok::<(), selvedge_perception::filters::OneEuroError>(())
/// ```
#[derive(Debug, Clone)]
pub struct OneEuroFilter {
    params: OneEuroParams,
    /// Current sampling-rate estimate in Hz.
    freq_hz: f64,
    /// Last filtered value x̂ (None before the first finite sample).
    x: Option<f64>,
    /// Last filtered derivative (units per second).
    dx: f64,
    /// Timestamp of the last sample, in seconds, when it had a finite one.
    last_time_s: Option<f64>,
}

impl OneEuroFilter {
    /// A filter with the given parameters, or an error naming the first bad parameter.
    pub fn new(params: OneEuroParams) -> Result<Self, OneEuroError> {
        params.validate()?;
        Ok(OneEuroFilter { params, freq_hz: params.freq_hz, x: None, dx: 0.0, last_time_s: None })
    }

    /// Filters `value` at the current sampling rate (no timestamp), returning x̂.
    pub fn filter(&mut self, value: f64) -> f64 {
        self.step(value, None)
    }

    /// Filters `value` sampled at `time_s` seconds; the rate is re-estimated as
    /// `1 / (time_s − previous time)` when that difference is positive.
    pub fn filter_at(&mut self, value: f64, time_s: f64) -> f64 {
        self.step(value, Some(time_s))
    }

    /// [`OneEuroFilter::filter_at`] with a station [`Timestamp`].
    pub fn filter_at_timestamp(&mut self, value: f64, time: Timestamp) -> f64 {
        self.step(value, Some(time.as_secs_f64()))
    }

    /// Forgets all samples: the next one passes through, and the rate is back to
    /// [`OneEuroParams::freq_hz`]. Use it when a contact lifts.
    pub fn reset(&mut self) {
        self.freq_hz = self.params.freq_hz;
        self.x = None;
        self.dx = 0.0;
        self.last_time_s = None;
    }

    /// The parameters the filter was built with.
    pub fn params(&self) -> &OneEuroParams {
        &self.params
    }

    /// The sampling rate (Hz) the next untimed sample would use.
    pub fn frequency_hz(&self) -> f64 {
        self.freq_hz
    }

    /// The last output x̂, or `None` before the first finite sample.
    pub fn last_output(&self) -> Option<f64> {
        self.x
    }

    /// The last filtered speed (units per second) that set the cutoff.
    pub fn last_derivative(&self) -> f64 {
        self.dx
    }

    fn step(&mut self, value: f64, time_s: Option<f64>) -> f64 {
        if !value.is_finite() {
            return self.x.unwrap_or(value);
        }
        match time_s {
            Some(t) if t.is_finite() => {
                if let Some(prev) = self.last_time_s {
                    let dt = t - prev;
                    if dt.is_finite() && dt > 0.0 {
                        let rate = 1.0 / dt;
                        if rate.is_finite() && rate > 0.0 {
                            self.freq_hz = rate;
                        }
                    }
                }
                self.last_time_s = Some(t);
            }
            _ => self.last_time_s = None,
        }
        let Some(prev) = self.x else {
            self.x = Some(value);
            self.dx = 0.0;
            return value;
        };
        let speed = saturate((value - prev) * self.freq_hz);
        let a_d = smoothing_factor(self.params.d_cutoff_hz, self.freq_hz);
        self.dx = saturate(a_d * speed + (1.0 - a_d) * self.dx);
        let cutoff = self.params.min_cutoff_hz + self.params.beta * self.dx.abs();
        let a = smoothing_factor(cutoff, self.freq_hz);
        let out = saturate(a * value + (1.0 - a) * prev);
        self.x = Some(out);
        out
    }
}

/// Where [`filter_csv`] takes the sampling rate from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RateSource {
    /// Re-estimate the rate from the `timestamp_s` column ([`OneEuroFilter::filter_at`]);
    /// [`OneEuroParams::freq_hz`] is used until two increasing timestamps arrive.
    Timestamps,
    /// Use [`OneEuroParams::freq_hz`] for every row ([`OneEuroFilter::filter`]); timestamps
    /// are only copied to the output. Needed when timestamps were printed with too few
    /// digits to give the true rate.
    Fixed,
}

/// What [`filter_csv`] read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CsvSummary {
    /// Data rows filtered (and written).
    pub rows: usize,
    /// Whether the first line was a header.
    pub header: bool,
    /// Rows whose value was NaN or infinite (skipped by the filter; their `filtered`
    /// column repeats the last output).
    pub non_finite: usize,
}

/// The output header written by [`filter_csv`].
pub const CSV_OUTPUT_HEADER: &str = "timestamp_s,value,filtered";

/// Filters a stream of `timestamp_s,value` lines and writes `timestamp_s,value,filtered`
/// (header first, numbers in shortest round-trip form, so no precision is lost).
///
/// A first line whose `timestamp_s` field is not a number is taken as a header and must
/// still have two fields; blank lines and `#` comments are skipped. Values may be `NaN` or
/// `inf` (see the module docs). Errors name `origin`, the 1-based line and the column.
pub fn filter_csv<R: BufRead, W: Write>(
    mut reader: R,
    writer: W,
    params: &OneEuroParams,
    rate: RateSource,
    origin: &str,
) -> Result<CsvSummary, OneEuroError> {
    let mut filter = OneEuroFilter::new(*params)?;
    let mut out = BufWriter::new(writer);
    let write_err =
        |line: usize, source: std::io::Error| OneEuroError::Write { origin: origin.to_string(), line, source };
    writeln!(out, "{CSV_OUTPUT_HEADER}").map_err(|e| write_err(0, e))?;

    let mut summary = CsvSummary::default();
    let mut seen_content = false;
    let mut buf = Vec::new();
    let mut line_no = 0usize;
    loop {
        buf.clear();
        line_no += 1;
        let n = reader.read_until(b'\n', &mut buf).map_err(|source| OneEuroError::Read {
            origin: origin.to_string(),
            line: line_no,
            source,
        })?;
        if n == 0 {
            break;
        }
        let csv_err = |field: &'static str, message: String| OneEuroError::Csv {
            origin: origin.to_string(),
            line: line_no,
            field,
            message,
        };
        let text = std::str::from_utf8(&buf).map_err(|e| csv_err("line", format!("not valid UTF-8 ({e})")))?;
        let text = text.trim();
        if text.is_empty() || text.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = text.split(',').map(str::trim).collect();
        let first_content = !seen_content;
        seen_content = true;
        if fields.len() != 2 {
            return Err(csv_err("line", format!("expected 2 fields (timestamp_s,value), found {}", fields.len())));
        }
        let t = fields[0].parse::<f64>();
        if first_content && t.is_err() {
            summary.header = true;
            continue;
        }
        let t = t.map_err(|_| csv_err("timestamp_s", format!("`{}` is not a number", fields[0])))?;
        let v = fields[1].parse::<f64>().map_err(|_| csv_err("value", format!("`{}` is not a number", fields[1])))?;
        if !v.is_finite() {
            summary.non_finite += 1;
        }
        let filtered = match rate {
            RateSource::Timestamps => filter.filter_at(v, t),
            RateSource::Fixed => filter.filter(v),
        };
        writeln!(out, "{t},{v},{filtered}").map_err(|e| write_err(line_no, e))?;
        summary.rows += 1;
    }
    out.flush().map_err(|e| write_err(line_no, e))?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(beta: f64) -> OneEuroParams {
        OneEuroParams { freq_hz: 100.0, min_cutoff_hz: 1.0, beta, d_cutoff_hz: 1.0 }
    }

    #[test]
    fn first_sample_passes_through_with_zero_speed() {
        let mut f = OneEuroFilter::new(params(0.5)).unwrap();
        assert_eq!(f.filter_at(3.25, 10.0), 3.25);
        assert_eq!(f.last_derivative(), 0.0);
        assert_eq!(f.frequency_hz(), 100.0);
    }

    #[test]
    fn matches_hand_computed_second_step() {
        let p = params(0.5);
        let mut f = OneEuroFilter::new(p).unwrap();
        f.filter_at(0.0, 0.0);
        let y = f.filter_at(1.0, 0.02);
        let rate = 1.0 / 0.02;
        let te = 1.0 / rate;
        let a_d = 1.0 / (1.0 + 1.0 / (2.0 * PI * 1.0) / te);
        let edx = a_d * (1.0 - 0.0) * rate;
        let fc = 1.0 + 0.5 * edx;
        let a = 1.0 / (1.0 + 1.0 / (2.0 * PI * fc) / te);
        assert!((y - a).abs() < 1e-15, "{y} vs {a}");
        assert!((f.frequency_hz() - 50.0).abs() < 1e-9);
    }

    #[test]
    fn constant_input_is_a_fixed_point() {
        let mut f = OneEuroFilter::new(params(1.0)).unwrap();
        for i in 0..100 {
            // a·x + (1 − a)·x as in the paper, so equal only up to rounding.
            assert!((f.filter_at(7.5, i as f64 * 0.01) - 7.5).abs() < 1e-12);
        }
        assert!(f.last_derivative().abs() < 1e-9);
    }

    #[test]
    fn beta_zero_is_a_fixed_low_pass() {
        let mut f = OneEuroFilter::new(params(0.0)).unwrap();
        let a = smoothing_factor(1.0, 100.0);
        f.filter(0.0);
        assert!((f.filter(1.0) - a).abs() < 1e-15);
        assert!((f.filter(1.0) - (a + (1.0 - a) * a)).abs() < 1e-15);
    }

    #[test]
    fn higher_beta_lags_less_on_a_ramp() {
        let mut slow = OneEuroFilter::new(params(0.0)).unwrap();
        let mut fast = OneEuroFilter::new(params(1.0)).unwrap();
        let (mut ys, mut yf) = (0.0, 0.0);
        for i in 0..200 {
            let x = i as f64 * 0.1;
            ys = slow.filter(x);
            yf = fast.filter(x);
        }
        let x = 199.0 * 0.1;
        assert!((x - yf) < (x - ys) * 0.5, "lag beta=1 {} vs beta=0 {}", x - yf, x - ys);
    }

    #[test]
    fn non_finite_values_are_skipped() {
        let mut f = OneEuroFilter::new(params(0.5)).unwrap();
        assert!(f.filter(f64::NAN).is_nan(), "nothing to return yet");
        assert_eq!(f.last_output(), None);
        f.filter_at(1.0, 0.0);
        let y = f.filter_at(2.0, 0.01);
        assert_eq!(f.filter_at(f64::NAN, 0.02), y);
        assert_eq!(f.filter_at(f64::INFINITY, 0.03), y);
        assert_eq!(f.filter_at(f64::NEG_INFINITY, 0.04), y);
        // The skipped samples left the timestamp at 0.01: dt = 0.04 → 25 Hz.
        let z = f.filter_at(2.0, 0.05);
        assert!(z.is_finite());
        assert!((f.frequency_hz() - 25.0).abs() < 1e-9);
    }

    #[test]
    fn bad_timestamps_keep_the_rate() {
        let mut f = OneEuroFilter::new(params(0.5)).unwrap();
        f.filter_at(0.0, 1.0);
        f.filter_at(0.1, 1.01);
        assert!((f.frequency_hz() - 100.0).abs() < 1e-6);
        f.filter_at(0.2, 1.01); // duplicate
        assert!((f.frequency_hz() - 100.0).abs() < 1e-6);
        f.filter_at(0.3, 0.5); // backwards: keeps the rate, becomes the new reference
        assert!((f.frequency_hz() - 100.0).abs() < 1e-6);
        f.filter_at(0.4, 0.52);
        assert!((f.frequency_hz() - 50.0).abs() < 1e-6);
        f.filter_at(0.5, f64::NAN); // no timestamp: current rate, reference forgotten
        assert!((f.frequency_hz() - 50.0).abs() < 1e-6);
        f.filter_at(0.6, 0.6);
        assert!((f.frequency_hz() - 50.0).abs() < 1e-6);
        f.filter_at(0.7, 0.6 + 1e-320); // dt so small that 1/dt overflows: ignored
        assert!((f.frequency_hz() - 50.0).abs() < 1e-6);
        f.filter_at(0.8, f64::MAX);
        f.filter_at(0.9, -f64::MAX);
        assert!(f.frequency_hz().is_finite() && f.frequency_hz() > 0.0);
        assert!(f.last_output().is_some_and(f64::is_finite));
    }

    #[test]
    fn extreme_values_never_poison_the_state() {
        let mut f = OneEuroFilter::new(params(1e300)).unwrap();
        let inputs = [0.0, f64::MAX, -f64::MAX, 1e-300, f64::MAX, 0.0, 5.0, 5.0, 5.0];
        for (i, x) in inputs.into_iter().enumerate() {
            let y = f.filter_at(x, i as f64 * 1e-12);
            assert!(y.is_finite(), "step {i}: {y}");
            assert!(f.last_derivative().is_finite());
        }
        for _ in 0..2000 {
            f.filter(5.0);
        }
        assert!((f.last_output().unwrap() - 5.0).abs() < 1e-9);
    }

    #[test]
    fn reset_forgets_everything() {
        let mut f = OneEuroFilter::new(params(0.5)).unwrap();
        f.filter_at(1.0, 0.0);
        f.filter_at(5.0, 0.001);
        f.reset();
        assert_eq!(f.frequency_hz(), 100.0);
        assert_eq!(f.filter_at(-4.0, 7.0), -4.0);
    }

    #[test]
    fn invalid_params_name_the_field() {
        for (p, name) in [
            (OneEuroParams { freq_hz: 0.0, ..params(0.0) }, "freq_hz"),
            (OneEuroParams { min_cutoff_hz: f64::NAN, ..params(0.0) }, "min_cutoff_hz"),
            (params(-1.0), "beta"),
            (OneEuroParams { d_cutoff_hz: f64::INFINITY, ..params(0.0) }, "d_cutoff_hz"),
        ] {
            let err = OneEuroFilter::new(p).unwrap_err();
            assert!(err.to_string().contains(name), "{err}");
            assert_eq!(err.line(), None);
        }
    }

    fn run_csv(input: &str, rate: RateSource) -> Result<(String, CsvSummary), OneEuroError> {
        let mut out = Vec::new();
        let s = filter_csv(input.as_bytes(), &mut out, &params(0.1), rate, "in.csv")?;
        Ok((String::from_utf8(out).unwrap(), s))
    }

    #[test]
    fn csv_with_and_without_header() {
        let body = "0,1\n0.01,2\n0.02,3\n";
        let (a, sa) = run_csv(&format!("timestamp_s,value\n{body}"), RateSource::Timestamps).unwrap();
        let (b, sb) = run_csv(body, RateSource::Timestamps).unwrap();
        assert_eq!(a, b);
        assert!(sa.header && !sb.header);
        assert_eq!(sa.rows, 3);
        let mut lines = a.lines();
        assert_eq!(lines.next(), Some(CSV_OUTPUT_HEADER));
        assert_eq!(lines.next(), Some("0,1,1"));
        let mut f = OneEuroFilter::new(params(0.1)).unwrap();
        f.filter_at(1.0, 0.0);
        let y = f.filter_at(2.0, 0.01);
        assert_eq!(lines.next(), Some(format!("0.01,2,{y}").as_str()));
        let back: f64 = a.lines().nth(2).unwrap().rsplit(',').next().unwrap().parse().unwrap();
        assert_eq!(back.to_bits(), y.to_bits(), "full precision");
    }

    #[test]
    fn csv_fixed_rate_ignores_timestamps() {
        let (fixed, _) = run_csv("0,1\n5,2\n5,3\n", RateSource::Fixed).unwrap();
        let (evenly, _) = run_csv("0,1\n0.01,2\n0.02,3\n", RateSource::Timestamps).unwrap();
        let last = |s: &str| s.lines().last().unwrap().rsplit(',').next().unwrap().to_string();
        assert_eq!(last(&fixed), last(&evenly));
    }

    #[test]
    fn csv_blank_lines_comments_crlf_and_nan() {
        let (out, s) =
            run_csv("# recorded\r\ntimestamp_s,value\r\n\r\n0,1\r\n0.01,nan\r\n 0.02 , 1 \r\n", RateSource::Timestamps)
                .unwrap();
        assert_eq!(s.rows, 3);
        assert_eq!(s.non_finite, 1);
        assert_eq!(out.lines().nth(2), Some("0.01,NaN,1"));
    }

    #[test]
    fn csv_errors_name_line_and_field() {
        let cases = [
            ("t,v\n0,1\n0.1,x\n", 3, "value"),
            ("0,1\nabc,2\n", 2, "timestamp_s"),
            ("0,1\n\n0,1,2\n", 3, "line"),
            ("timestamp,signal,noisy\n", 1, "line"),
            ("0,1\n0.1\n", 2, "line"),
        ];
        for (input, line, field) in cases {
            let err = run_csv(input, RateSource::Timestamps).unwrap_err();
            assert_eq!(err.line(), Some(line), "{input:?}: {err}");
            let msg = err.to_string();
            assert!(msg.starts_with(&format!("in.csv:{line}: {field}:")), "{msg}");
        }
        let mut out = Vec::new();
        let bad = [b'0', b',', 0xff, b'\n'];
        let err = filter_csv(&bad[..], &mut out, &params(0.1), RateSource::Fixed, "b").unwrap_err();
        assert_eq!(err.line(), Some(1));
    }

    #[test]
    fn csv_rejects_bad_params_before_reading() {
        let mut out = Vec::new();
        let p = OneEuroParams { beta: f64::NAN, ..params(0.0) };
        let err = filter_csv(&b"0,1\n"[..], &mut out, &p, RateSource::Fixed, "x").unwrap_err();
        assert!(matches!(err, OneEuroError::InvalidParam { name: "beta", .. }));
    }

    #[test]
    fn params_deserialize_strictly() {
        let p: OneEuroParams =
            toml::from_str("freq_hz = 60.0\nmin_cutoff_hz = 0.5\nbeta = 0.01\nd_cutoff_hz = 2.0\n").unwrap();
        assert_eq!(p.freq_hz, 60.0);
        assert_eq!(p.d_cutoff_hz, 2.0);
        let err = toml::from_str::<OneEuroParams>("freq_hz = 60.0\nmincutoff = 0.5\nbeta = 0.01\nd_cutoff_hz = 2.0\n")
            .unwrap_err();
        assert!(err.to_string().contains("mincutoff"), "{err}");
    }
}
