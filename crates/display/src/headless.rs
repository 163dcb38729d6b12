//! Headless output: rendered views to PNG files (RGBA8, straight alpha, so the same file
//! composites correctly on any background).

use selvedge_core::render::RenderedView;
use selvedge_core::rgba::{RgbaError, RgbaImage};
use std::path::Path;

/// Converts a rendered view to an 8-bit image (rounded, clamped; NaN becomes 0).
pub fn to_image(view: &RenderedView) -> Result<RgbaImage, RgbaError> {
    RgbaImage::from_rgba_f32(view.width, view.height, &view.rgba)
}

/// Writes a rendered view as a PNG.
pub fn save_view(view: &RenderedView, path: &Path) -> Result<(), RgbaError> {
    to_image(view)?.save_png(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn view_round_trips_through_png() {
        let view = RenderedView {
            width: 2,
            height: 1,
            rgba: vec![1.0, 0.5, 0.0, 1.0, 0.2, 0.4, f32::NAN, 0.5],
            depth: vec![1.0, 2.0],
            density_samples: 0,
            colour_samples: 0,
        };
        let dir = tempfile::tempdir().expect("tempdir");
        let p = dir.path().join("v.png");
        save_view(&view, &p).expect("save");
        let img = RgbaImage::load_png(&p).expect("load");
        assert_eq!(img.data, vec![255, 128, 0, 255, 51, 102, 0, 128]);
    }
}
