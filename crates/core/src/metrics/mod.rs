//! Image-quality metrics as NeRF papers report them: PSNR, SSIM and LPIPS ([`lpips`],
//! AlexNet with the v0.1 heads, from fetched weights); [`evaluate`] scores folders of
//! rendered views with them for `selvedge eval`, DESIGN §8.
//!
//! SSIM follows Wang et al. 2004 exactly as the common NeRF evaluation code computes it:
//! an 11×11 Gaussian window (σ = 1.5, normalised), K1 = 0.01, K2 = 0.03, data range 1,
//! separable 'valid' filtering (only windows entirely inside the image), variances clipped
//! to ≥ 0 and the covariance to |σ01| ≤ √(σ00·σ11), computed per channel and averaged.

use rayon::prelude::*;

pub mod evaluate;
pub mod lpips;
pub mod moved;

pub use evaluate::{evaluate_folders, evaluate_split, lpips_of_images, score_images, EvalError, EvalReport, ViewScore};
pub use lpips::{default_weights_path, Lpips, LpipsError};
pub use moved::{evaluate_moved, moved_mask, psnr_masked, MovedReport, MovedView, MOVED_THRESHOLD};

/// Side of the SSIM window in pixels; images must be at least this wide and high.
pub const SSIM_WINDOW: usize = 11;
/// Standard deviation of the SSIM Gaussian window, in pixels.
pub const SSIM_SIGMA: f64 = 1.5;
const SSIM_K1: f64 = 0.01;
const SSIM_K2: f64 = 0.03;

/// The PSNR written for a view whose prediction equals the ground truth exactly: PSNR is
/// then infinite, which JSON cannot hold, so reports store this finite value instead.
pub const PSNR_CAP_DB: f64 = 100.0;

/// Errors from computing a metric on two images.
#[derive(Debug, thiserror::Error)]
pub enum MetricError {
    /// The two images have different numbers of values.
    #[error("images differ in size: {a} vs {b} values")]
    LengthMismatch {
        /// Values in the first image.
        a: usize,
        /// Values in the second image.
        b: usize,
    },
    /// The buffer does not hold `width × height × channels` values.
    #[error("buffer has {actual} values, {width}×{height}×{channels} needs {expected}")]
    Shape {
        /// Image width.
        width: usize,
        /// Image height.
        height: usize,
        /// Channels per pixel.
        channels: usize,
        /// The length needed.
        expected: usize,
        /// The length given.
        actual: usize,
    },
    /// No values at all.
    #[error("images are empty")]
    Empty,
    /// The image is smaller than the SSIM window.
    #[error("SSIM needs images of at least {SSIM_WINDOW}×{SSIM_WINDOW} pixels, got {width}×{height}")]
    TooSmall {
        /// Image width.
        width: usize,
        /// Image height.
        height: usize,
    },
    /// The image is smaller than a network metric's receptive stages need.
    #[error("{metric} needs images of at least {side}×{side} pixels, got {width}×{height}")]
    TooSmallFor {
        /// The metric.
        metric: &'static str,
        /// The smallest side it takes.
        side: usize,
        /// Image width.
        width: usize,
        /// Image height.
        height: usize,
    },
    /// A value is NaN or infinite.
    #[error("value {index} is not finite ({value})")]
    NonFinite {
        /// Index of the first offending value.
        index: usize,
        /// The value.
        value: f32,
    },
}

fn check_finite(v: &[f32]) -> Result<(), MetricError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(MetricError::NonFinite { index, value: v[index] }),
        None => Ok(()),
    }
}

/// Peak signal-to-noise ratio in dB of two images with values in [0, 1] (peak 1):
/// 10·log10(1 / MSE), the MSE taken over all values (all channels of all pixels).
///
/// Identical images give `f64::INFINITY`; reports clamp it to [`PSNR_CAP_DB`].
///
/// ```
/// use selvedge_core::metrics::psnr;
/// let truth = [0.2f32, 0.4, 0.6, 0.8];
/// let pred = [0.3f32, 0.4, 0.6, 0.8]; // MSE = 0.01 / 4
/// assert!((psnr(&truth, &pred)? - 26.0206).abs() < 1e-3);
/// assert!(psnr(&truth, &truth)?.is_infinite());
/// assert!(psnr(&truth, &pred[..3]).is_err()); // sizes must agree
/// # Ok::<(), selvedge_core::metrics::MetricError>(())
/// ```
pub fn psnr(a: &[f32], b: &[f32]) -> Result<f64, MetricError> {
    if a.len() != b.len() {
        return Err(MetricError::LengthMismatch { a: a.len(), b: b.len() });
    }
    if a.is_empty() {
        return Err(MetricError::Empty);
    }
    check_finite(a)?;
    check_finite(b)?;
    let sse: f64 = a
        .iter()
        .zip(b)
        .map(|(&x, &y)| {
            let d = x as f64 - y as f64;
            d * d
        })
        .sum();
    let mse = sse / a.len() as f64;
    Ok(if mse == 0.0 { f64::INFINITY } else { -10.0 * mse.log10() })
}

/// The normalised 11-tap Gaussian (σ = 1.5) the SSIM window is the outer product of.
fn gaussian_window() -> [f64; SSIM_WINDOW] {
    let half = (SSIM_WINDOW / 2) as f64;
    let mut w = [0.0; SSIM_WINDOW];
    for (k, v) in w.iter_mut().enumerate() {
        let x = (k as f64 - half) / SSIM_SIGMA;
        *v = (-0.5 * x * x).exp();
    }
    let s: f64 = w.iter().sum();
    w.iter_mut().for_each(|v| *v /= s);
    w
}

/// SSIM of one window from its local statistics (means, second moments), with the
/// variance and covariance clipping of the reference NeRF evaluation code.
#[inline]
fn ssim_from_moments(mu0: f64, mu1: f64, e00: f64, e11: f64, e01: f64) -> f64 {
    let c1 = SSIM_K1 * SSIM_K1;
    let c2 = SSIM_K2 * SSIM_K2;
    let s00 = (e00 - mu0 * mu0).max(0.0);
    let s11 = (e11 - mu1 * mu1).max(0.0);
    let s01 = e01 - mu0 * mu1;
    let s01 = s01.signum() * (s00 * s11).sqrt().min(s01.abs());
    let num = (2.0 * mu0 * mu1 + c1) * (2.0 * s01 + c2);
    let den = (mu0 * mu0 + mu1 * mu1 + c1) * (s00 + s11 + c2);
    num / den
}

/// Structural similarity of two images with values in [0, 1], interleaved
/// (`channels` values per pixel, row-major), as NeRF papers report it (see the module
/// docs): the mean over channels and over all 'valid' window positions.
///
/// Separable filtering in f64, parallel over rows; an 800×800 RGB image takes tens of
/// milliseconds. Images narrower or lower than 11 pixels are an error.
pub fn ssim(a: &[f32], b: &[f32], width: usize, height: usize, channels: usize) -> Result<f64, MetricError> {
    if a.len() != b.len() {
        return Err(MetricError::LengthMismatch { a: a.len(), b: b.len() });
    }
    let expected = width.saturating_mul(height).saturating_mul(channels);
    if expected != a.len() {
        return Err(MetricError::Shape { width, height, channels, expected, actual: a.len() });
    }
    if a.is_empty() {
        return Err(MetricError::Empty);
    }
    if width < SSIM_WINDOW || height < SSIM_WINDOW {
        return Err(MetricError::TooSmall { width, height });
    }
    check_finite(a)?;
    check_finite(b)?;

    let w = gaussian_window();
    let wo = width - SSIM_WINDOW + 1;
    let ho = height - SSIM_WINDOW + 1;
    // Horizontally filtered moments, laid out [row][moment][x] so that the vertical pass
    // runs along contiguous memory. Moments: a, b, a², b², a·b.
    let mut hbuf = vec![0.0f64; height * 5 * wo];
    let mut total = 0.0f64;
    for c in 0..channels {
        hbuf.par_chunks_mut(5 * wo).enumerate().for_each_init(
            || vec![0.0f64; 5 * width],
            |src, (y, out)| {
                let row = y * width;
                let (ra, rest) = src.split_at_mut(width);
                let (rb, rest) = rest.split_at_mut(width);
                let (raa, rest) = rest.split_at_mut(width);
                let (rbb, rab) = rest.split_at_mut(width);
                for x in 0..width {
                    let va = a[(row + x) * channels + c] as f64;
                    let vb = b[(row + x) * channels + c] as f64;
                    ra[x] = va;
                    rb[x] = vb;
                    raa[x] = va * va;
                    rbb[x] = vb * vb;
                    rab[x] = va * vb;
                }
                out.fill(0.0);
                for (q, input) in [&*ra, &*rb, &*raa, &*rbb, &*rab].into_iter().enumerate() {
                    let o = &mut out[q * wo..(q + 1) * wo];
                    for (k, &wk) in w.iter().enumerate() {
                        for (ov, iv) in o.iter_mut().zip(&input[k..k + wo]) {
                            *ov += wk * iv;
                        }
                    }
                }
            },
        );
        // Vertical pass fused with the SSIM map; per-row sums are added in order so the
        // result does not depend on the thread count.
        let hbuf = &hbuf;
        let row_sums: Vec<f64> = (0..ho)
            .into_par_iter()
            .map_init(
                || vec![0.0f64; 5 * wo],
                |acc, yo| {
                    acc.fill(0.0);
                    for (k, &wk) in w.iter().enumerate() {
                        let src = &hbuf[(yo + k) * 5 * wo..(yo + k + 1) * 5 * wo];
                        for (av, sv) in acc.iter_mut().zip(src) {
                            *av += wk * sv;
                        }
                    }
                    let (m0, rest) = acc.split_at(wo);
                    let (m1, rest) = rest.split_at(wo);
                    let (e00, rest) = rest.split_at(wo);
                    let (e11, e01) = rest.split_at(wo);
                    (0..wo).map(|x| ssim_from_moments(m0[x], m1[x], e00[x], e11[x], e01[x])).sum()
                },
            )
            .collect();
        total += row_sums.iter().sum::<f64>();
    }
    Ok(total / (wo * ho * channels) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Brute-force SSIM: the full 2-D window at every valid position, no separability.
    fn ssim_brute(a: &[f32], b: &[f32], w: usize, h: usize, ch: usize) -> f64 {
        let g = gaussian_window();
        let mut total = 0.0;
        let mut count = 0usize;
        for c in 0..ch {
            for y0 in 0..=h - SSIM_WINDOW {
                for x0 in 0..=w - SSIM_WINDOW {
                    let (mut m0, mut m1, mut e00, mut e11, mut e01) = (0.0, 0.0, 0.0, 0.0, 0.0);
                    for dy in 0..SSIM_WINDOW {
                        for dx in 0..SSIM_WINDOW {
                            let wt = g[dy] * g[dx];
                            let i = ((y0 + dy) * w + x0 + dx) * ch + c;
                            let (va, vb) = (a[i] as f64, b[i] as f64);
                            m0 += wt * va;
                            m1 += wt * vb;
                            e00 += wt * va * va;
                            e11 += wt * vb * vb;
                            e01 += wt * va * vb;
                        }
                    }
                    total += ssim_from_moments(m0, m1, e00, e11, e01);
                    count += 1;
                }
            }
        }
        total / count as f64
    }

    fn random_image(rng: &mut rand_pcg::Pcg64, n: usize) -> Vec<f32> {
        (0..n).map(|_| rng.gen::<f32>()).collect()
    }

    fn noisy(rng: &mut rand_pcg::Pcg64, img: &[f32], amp: f32) -> Vec<f32> {
        img.iter().map(|&v| (v + amp * (rng.gen::<f32>() - 0.5)).clamp(0.0, 1.0)).collect()
    }

    /// A smooth image (gradients and a ripple) so SSIM is not dominated by noise.
    fn smooth_image(w: usize, h: usize, ch: usize) -> Vec<f32> {
        let mut v = Vec::with_capacity(w * h * ch);
        for y in 0..h {
            for x in 0..w {
                for c in 0..ch {
                    let t = (x as f32 * 0.3 + y as f32 * 0.17 + c as f32).sin();
                    v.push(0.5 + 0.4 * t * (x as f32 / w as f32));
                }
            }
        }
        v
    }

    #[test]
    fn gaussian_window_is_normalised_and_symmetric() {
        let g = gaussian_window();
        assert!((g.iter().sum::<f64>() - 1.0).abs() < 1e-15);
        for k in 0..SSIM_WINDOW {
            assert_eq!(g[k], g[SSIM_WINDOW - 1 - k]);
        }
        assert!(g[5] > g[4] && g[4] > g[0]);
    }

    #[test]
    fn identical_images_give_one_and_infinity() {
        let img = smooth_image(20, 16, 3);
        assert_eq!(psnr(&img, &img).expect("psnr"), f64::INFINITY);
        assert!((ssim(&img, &img, 20, 16, 3).expect("ssim") - 1.0).abs() < 1e-12);
    }

    #[test]
    fn psnr_known_value() {
        // MSE = 0.01 everywhere → 20 dB.
        let a = vec![0.5f32; 30];
        let b = vec![0.6f32; 30];
        assert!((psnr(&a, &b).expect("psnr") - 20.0).abs() < 1e-5);
        assert!(psnr(&a, &b[..29]).is_err());
        assert!(psnr(&[], &[]).is_err());
        assert!(psnr(&[f32::NAN], &[0.0]).is_err());
    }

    #[test]
    fn ssim_closed_form_for_constant_images() {
        // No variance: SSIM = (2 μ0 μ1 + C1) / (μ0² + μ1² + C1).
        let (w, h) = (13, 12);
        let a = vec![0.5f32; w * h];
        let b = vec![0.25f32; w * h];
        let c1 = 1e-4;
        let want = (2.0 * 0.5 * 0.25 + c1) / (0.25 + 0.0625 + c1);
        assert!((ssim(&a, &b, w, h, 1).expect("ssim") - want).abs() < 1e-12);
    }

    #[test]
    fn separable_matches_brute_force_2d() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        let (w, h, ch) = (23, 17, 3);
        let a = random_image(&mut rng, w * h * ch);
        let b = noisy(&mut rng, &a, 0.6);
        let fast = ssim(&a, &b, w, h, ch).expect("ssim");
        let slow = ssim_brute(&a, &b, w, h, ch);
        assert!((fast - slow).abs() < 1e-12, "{fast} vs {slow}");
        assert!(fast > 0.0 && fast < 1.0);
        // And on a structured image with mild noise.
        let a = smooth_image(31, 29, 2);
        let b = noisy(&mut rng, &a, 0.1);
        let fast = ssim(&a, &b, 31, 29, 2).expect("ssim");
        assert!((fast - ssim_brute(&a, &b, 31, 29, 2)).abs() < 1e-12);
    }

    #[test]
    fn metrics_are_symmetric_and_noise_lowers_them() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
        let (w, h) = (40, 30);
        let a = smooth_image(w, h, 3);
        let small = noisy(&mut rng, &a, 0.05);
        let large = noisy(&mut rng, &a, 0.4);
        let s = |x: &[f32], y: &[f32]| ssim(x, y, w, h, 3).expect("ssim");
        let p = |x: &[f32], y: &[f32]| psnr(x, y).expect("psnr");
        assert_eq!(s(&a, &small), s(&small, &a));
        assert_eq!(p(&a, &small), p(&small, &a));
        assert!(s(&a, &large) < s(&a, &small) && s(&a, &small) < 1.0);
        assert!(p(&a, &large) < p(&a, &small));
    }

    #[test]
    fn ssim_rejects_small_or_misshaped_images() {
        let a = vec![0.0f32; 10 * 20];
        let e = ssim(&a, &a, 10, 20, 1).expect_err("too narrow");
        assert!(e.to_string().contains("11×11"), "{e}");
        assert!(matches!(e, MetricError::TooSmall { .. }));
        assert!(matches!(ssim(&a, &a, 20, 11, 1), Err(MetricError::Shape { .. })));
        assert!(matches!(ssim(&a, &a[1..], 20, 10, 1), Err(MetricError::LengthMismatch { .. })));
    }
}
