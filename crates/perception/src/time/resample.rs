//! The 1 kHz resampler's building block: a short history of timestamped samples of one
//! signal, read back at arbitrary (increasing) tick times by linear interpolation — or
//! spherical interpolation for orientations — between the samples that bracket the tick.
//! A tick after the newest sample holds that sample and reports its age, so the caller can
//! mark the stream stale instead of inventing motion (DESIGN §5).

use std::collections::VecDeque;

/// A value that can be interpolated between two samples.
pub trait Interpolate: Copy {
    /// The value a fraction `u ∈ [0, 1]` of the way from `self` to `other`.
    fn interpolate(&self, other: &Self, u: f64) -> Self;
}

impl<const N: usize> Interpolate for [f64; N] {
    fn interpolate(&self, other: &Self, u: f64) -> Self {
        let mut out = *self;
        for i in 0..N {
            out[i] = self[i] + (other[i] - self[i]) * u;
        }
        out
    }
}

/// A unit quaternion `[w, x, y, z]`, interpolated along the shorter great arc.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Orientation(pub [f64; 4]);

impl Interpolate for Orientation {
    fn interpolate(&self, other: &Self, u: f64) -> Self {
        Orientation(slerp(self.0, other.0, u))
    }
}

/// Spherical linear interpolation of unit quaternions (Shoemake 1985), the short way round;
/// falls back to normalised linear interpolation when the two are nearly equal.
pub fn slerp(a: [f64; 4], b: [f64; 4], u: f64) -> [f64; 4] {
    let mut d: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
    let b = if d < 0.0 {
        d = -d;
        b.map(|x| -x)
    } else {
        b
    };
    let (wa, wb) = if d > 0.9995 {
        (1.0 - u, u)
    } else {
        let theta = d.clamp(-1.0, 1.0).acos();
        let s = theta.sin();
        (((1.0 - u) * theta).sin() / s, (u * theta).sin() / s)
    };
    let q = [0, 1, 2, 3].map(|i| wa * a[i] + wb * b[i]);
    let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    if n.is_finite() && n > 0.0 {
        q.map(|x| x / n)
    } else {
        a
    }
}

/// A signal's value at a tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Resampled<V> {
    /// The interpolated (or held) value.
    pub value: V,
    /// Seconds from the newest sample at or before the tick to the tick: 0 between two
    /// samples would be misleading, so it is the distance to the earlier bracket sample.
    pub age_s: f64,
    /// Whether a later sample brackets the tick (interpolated), rather than held.
    pub bracketed: bool,
}

/// Timestamped samples of one signal, in arrival order, with times in seconds.
#[derive(Debug, Clone)]
pub struct SampleTrack<V> {
    samples: VecDeque<(f64, V)>,
    /// Samples older than the newest one by more than this are dropped.
    keep_s: f64,
}

impl<V: Interpolate> SampleTrack<V> {
    /// An empty track that remembers `keep_s` seconds of history.
    pub fn new(keep_s: f64) -> Self {
        Self { samples: VecDeque::new(), keep_s }
    }

    /// Adds a sample. Non-finite times are ignored; a sample no later than the newest one
    /// replaces it (two reports stamped alike carry one instant), so time stays increasing.
    pub fn push(&mut self, t: f64, v: V) {
        if !t.is_finite() {
            return;
        }
        if let Some(last) = self.samples.back_mut() {
            if t <= last.0 {
                if t == last.0 {
                    last.1 = v;
                }
                return;
            }
        }
        self.samples.push_back((t, v));
        while self.samples.len() > 2 && self.samples.front().is_some_and(|f| t - f.0 > self.keep_s) {
            self.samples.pop_front();
        }
    }

    /// The newest sample.
    pub fn last(&self) -> Option<(f64, V)> {
        self.samples.back().copied()
    }

    /// The oldest sample kept.
    pub fn first(&self) -> Option<(f64, V)> {
        self.samples.front().copied()
    }

    /// Whether the track holds no sample.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// The value at time `t`: interpolated between the samples around it, held after the
    /// newest, `None` before the oldest.
    pub fn at(&self, t: f64) -> Option<Resampled<V>> {
        let (t_last, v_last) = *self.samples.back()?;
        if t >= t_last {
            return Some(Resampled { value: v_last, age_s: t - t_last, bracketed: t == t_last });
        }
        let (t0, _) = *self.samples.front()?;
        if t < t0 {
            return None;
        }
        // Ticks query near the newest samples: search back from the end.
        let mut i = self.samples.len() - 1;
        while i > 0 && self.samples[i - 1].0 > t {
            i -= 1;
        }
        let (ta, va) = self.samples[i - 1];
        let (tb, vb) = self.samples[i];
        let u = ((t - ta) / (tb - ta)).clamp(0.0, 1.0);
        Some(Resampled { value: va.interpolate(&vb, u), age_s: t - ta, bracketed: true })
    }

    /// Drops samples not needed to answer queries at or after `t`.
    pub fn forget_before(&mut self, t: f64) {
        while self.samples.len() > 1 && self.samples.get(1).is_some_and(|s| s.0 <= t) {
            self.samples.pop_front();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_linear_signal_is_reproduced_exactly_at_every_tick() {
        // Irregular sample times (a jittery 120 Hz stream) of x(t) = 3 t - 1, y(t) = -2 t.
        let mut track = SampleTrack::new(1.0);
        let mut t = 0.0137;
        let mut k = 0u64;
        let mut times = Vec::new();
        while t < 1.0 {
            track.push(t, [3.0 * t - 1.0, -2.0 * t]);
            times.push(t);
            k += 1;
            t += 1.0 / 120.0 + 0.002 * ((k * 7919 % 13) as f64 / 13.0);
        }
        let last = *times.last().unwrap();
        let mut tick = 0;
        while (tick as f64) * 1e-3 <= last {
            let tt = tick as f64 * 1e-3;
            if tt >= times[0] {
                let r = track.at(tt).unwrap();
                assert!(r.bracketed);
                assert!((r.value[0] - (3.0 * tt - 1.0)).abs() < 1e-12, "tick {tick}");
                assert!((r.value[1] + 2.0 * tt).abs() < 1e-12);
            } else {
                assert!(track.at(tt).is_none());
            }
            tick += 1;
        }
        // After the newest sample the value is held and its age grows.
        let r = track.at(last + 0.02).unwrap();
        assert!(!r.bracketed);
        assert!((r.age_s - 0.02).abs() < 1e-12);
        assert!((r.value[0] - (3.0 * last - 1.0)).abs() < 1e-12);
    }

    #[test]
    fn out_of_order_and_nan_times_keep_the_track_increasing() {
        let mut track = SampleTrack::new(1.0);
        track.push(0.1, [1.0]);
        track.push(f64::NAN, [5.0]);
        track.push(0.05, [9.0]);
        track.push(0.1, [2.0]);
        track.push(0.2, [4.0]);
        assert_eq!(track.at(0.15).unwrap().value, [3.0]);
        track.forget_before(0.15);
        assert_eq!(track.first().unwrap().0, 0.1, "the bracket below 0.15 stays");
        track.forget_before(0.25);
        assert_eq!(track.first().unwrap().0, 0.2);
    }

    #[test]
    fn slerp_takes_the_short_arc_at_constant_rate() {
        let half = std::f64::consts::FRAC_PI_4; // a 90° turn about z
        let a = [1.0, 0.0, 0.0, 0.0];
        let b = [half.cos(), 0.0, 0.0, half.sin()];
        for k in 0..=10 {
            let u = k as f64 / 10.0;
            let q = slerp(a, b, u);
            let angle = 2.0 * q[3].atan2(q[0]);
            assert!((angle - u * std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        }
        // -b is the same rotation: still the short way.
        let q = slerp(a, b.map(|x| -x), 0.5);
        assert!((2.0 * q[3].atan2(q[0]).abs() - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
    }
}
