//! PSNR and SSIM against implementations independent of ours: the image pairs in
//! `../shared/fixtures/metrics/` with scikit-image's scores (Gaussian window σ = 1.5,
//! K1 0.01, K2 0.03, population covariance, data range 1, channel-averaged: the NeRF
//! papers' setting).

use std::path::PathBuf;

use selvedge_core::metrics::score_images;
use selvedge_core::rgba::RgbaImage;

fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/fixtures/metrics")
}

#[test]
fn psnr_and_ssim_match_scikit_image_on_every_reference_pair() {
    let dir = fixtures();
    let path = dir.join("reference.json");
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{}: {e} (the shared fixtures must sit beside the checkout)", path.display()));
    let reference: serde_json::Value = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}"));
    let pairs = reference["pairs"].as_array().unwrap_or_else(|| panic!("{}: no pairs", path.display()));
    assert!(pairs.len() >= 7, "expected the seven reference pairs, found {}", pairs.len());
    for pair in pairs {
        let name = pair["name"].as_str().unwrap_or("?");
        let load = |key: &str| {
            let file = pair[key].as_str().unwrap_or_else(|| panic!("{name}: no {key}"));
            RgbaImage::load_png(&dir.join(file)).unwrap_or_else(|e| panic!("{e}"))
        };
        // Opaque RGB images: the background does not matter.
        let (psnr, ssim) = score_images(&load("a"), &load("b"), [0.0; 3]).unwrap_or_else(|e| panic!("{name}: {e}"));
        let want_ssim = pair["ssim"].as_f64().unwrap_or_else(|| panic!("{name}: no ssim"));
        eprintln!("{name}: PSNR {psnr:.5} dB (scikit-image {}), SSIM {ssim:.7} ({want_ssim:.7})", pair["psnr_db"]);
        assert!((ssim - want_ssim).abs() < 1e-4, "{name}: SSIM {ssim} vs scikit-image {want_ssim}");
        match pair["psnr_db"].as_f64() {
            Some(want) => assert!((psnr - want).abs() < 0.01, "{name}: PSNR {psnr} dB vs scikit-image {want} dB"),
            None => assert!(psnr.is_infinite(), "{name}: identical images, PSNR {psnr}"),
        }
    }
}

/// LPIPS (AlexNet, v0.1 heads) on the same pairs against the reference implementation's
/// scores, to 0.005 as issue 16 asks. The weights come from `cargo xtask fetch-lpips`
/// (CI runs it first); without them this test fails and says how to get them.
#[test]
fn lpips_matches_the_reference_implementation_on_every_pair() {
    use selvedge_core::metrics::{lpips_of_images, Lpips};
    let net = Lpips::load_default().unwrap_or_else(|e| panic!("{e}"));
    let dir = fixtures();
    let path = dir.join("reference.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let reference: serde_json::Value = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}"));
    let pairs = reference["pairs"].as_array().unwrap_or_else(|| panic!("{}: no pairs", path.display()));
    let mut worst = 0.0f64;
    for pair in pairs {
        let name = pair["name"].as_str().unwrap_or("?");
        let load = |key: &str| {
            let file = pair[key].as_str().unwrap_or_else(|| panic!("{name}: no {key}"));
            RgbaImage::load_png(&dir.join(file)).unwrap_or_else(|e| panic!("{e}"))
        };
        let (a, b) = (load("a"), load("b"));
        let got = lpips_of_images(&net, &a, &b, [0.0; 3]).unwrap_or_else(|e| panic!("{name}: {e}"));
        let back = lpips_of_images(&net, &b, &a, [0.0; 3]).unwrap_or_else(|e| panic!("{name}: {e}"));
        let want = pair["lpips_alex"].as_f64().unwrap_or_else(|| panic!("{name}: no lpips_alex"));
        eprintln!("{name}: LPIPS {got:.6} (reference {want:.6}, reversed {back:.6})");
        assert!((got - want).abs() <= 0.005, "{name}: LPIPS {got} vs reference {want}");
        assert!((got - back).abs() < 1e-6, "{name}: LPIPS is not symmetric ({got} vs {back})");
        worst = worst.max((got - want).abs());
    }
    eprintln!("largest LPIPS difference from the reference: {worst:.2e}");
}
