//! 8-bit RGBA images: the in-memory form of dataset photographs and rendered frames.
//!
//! Pixels are RGBA8 with straight (non-premultiplied) alpha, stored row-major from the
//! top-left. Storage is `u8` on purpose: a 100-view 800×800 Blender dataset is 256 MB this
//! way and would be four times that as `f32`. Colours are used as stored (sRGB-encoded
//! values, no linearisation, DESIGN §8).

use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use image::{DynamicImage, ExtendedColorType, ImageFormat, ImageReader};

/// Errors from reading, writing or building an [`RgbaImage`].
#[derive(Debug, thiserror::Error)]
pub enum RgbaError {
    /// The file could not be opened or read.
    #[error("{}: cannot read image: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The underlying I/O error.
        source: std::io::Error,
    },
    /// The file is not a PNG the decoder accepts.
    #[error("{}: cannot decode PNG: {source}", path.display())]
    Decode {
        /// The file.
        path: PathBuf,
        /// The decoder's error (boxed: it is large).
        source: Box<image::ImageError>,
    },
    /// The file could not be written.
    #[error("{}: cannot write PNG: {source}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The encoder's error (boxed: it is large).
        source: Box<image::ImageError>,
    },
    /// PNG bytes held in memory (a frame off the network) are not a PNG the decoder
    /// accepts, or an image could not be encoded into memory.
    #[error("{what}: {source}")]
    Memory {
        /// What the bytes are (e.g. "frame 12 from 10.0.0.1:7070").
        what: String,
        /// The codec's error (boxed: it is large).
        source: Box<image::ImageError>,
    },
    /// A pixel buffer does not hold `width × height × channels` values.
    #[error("{what}: buffer has {actual} values, a {width}×{height} image needs {expected}")]
    Length {
        /// Which buffer (e.g. "rgba f32").
        what: &'static str,
        /// Image width.
        width: u32,
        /// Image height.
        height: u32,
        /// The length needed.
        expected: usize,
        /// The length given.
        actual: usize,
    },
}

/// An RGBA8 image with straight alpha, row-major from the top-left.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbaImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width × height × 4` bytes: R, G, B, A per pixel.
    pub data: Vec<u8>,
}

/// Converts one [0, 1] float to a byte: rounded to nearest, clamped, NaN → 0.
#[inline]
fn to_u8(v: f32) -> u8 {
    if v.is_nan() {
        0
    } else {
        (v * 255.0).round().clamp(0.0, 255.0) as u8
    }
}

/// `width × height × channels` as a `usize`, or `None` on overflow.
fn len_for(width: u32, height: u32, channels: usize) -> Option<usize> {
    (width as usize).checked_mul(height as usize)?.checked_mul(channels)
}

fn check_len(what: &'static str, width: u32, height: u32, channels: usize, actual: usize) -> Result<(), RgbaError> {
    let expected = len_for(width, height, channels).unwrap_or(usize::MAX);
    if expected != actual {
        return Err(RgbaError::Length { what, width, height, expected, actual });
    }
    Ok(())
}

impl RgbaImage {
    /// A fully transparent black image.
    pub fn new(width: u32, height: u32) -> Self {
        let n = len_for(width, height, 4).unwrap_or(0);
        RgbaImage { width, height, data: vec![0; n] }
    }

    /// Wraps an existing RGBA8 buffer; errors when its length is not `width × height × 4`.
    pub fn from_raw(width: u32, height: u32, data: Vec<u8>) -> Result<Self, RgbaError> {
        check_len("rgba8", width, height, 4, data.len())?;
        Ok(RgbaImage { width, height, data })
    }

    /// Loads a PNG of any colour type the decoder supports: RGBA, RGB (alpha becomes 255),
    /// grey, grey + alpha, palette; 16-bit channels are converted to 8 bits.
    pub fn load_png(path: &Path) -> Result<Self, RgbaError> {
        let file = File::open(path).map_err(|source| RgbaError::Read { path: path.into(), source })?;
        let decoded = ImageReader::with_format(BufReader::new(file), ImageFormat::Png)
            .decode()
            .map_err(|e| RgbaError::Decode { path: path.into(), source: Box::new(e) })?;
        let rgba = match decoded {
            // Already RGBA8: take the buffer without a copy.
            DynamicImage::ImageRgba8(buf) => buf,
            other => other.to_rgba8(),
        };
        let (width, height) = rgba.dimensions();
        Ok(RgbaImage { width, height, data: rgba.into_raw() })
    }

    /// Reads only the PNG header: the image's (width, height), without decoding pixels.
    pub fn png_dimensions(path: &Path) -> Result<(u32, u32), RgbaError> {
        let file = File::open(path).map_err(|source| RgbaError::Read { path: path.into(), source })?;
        ImageReader::with_format(BufReader::new(file), ImageFormat::Png)
            .into_dimensions()
            .map_err(|e| RgbaError::Decode { path: path.into(), source: Box::new(e) })
    }

    /// Writes the image as an 8-bit RGBA PNG.
    pub fn save_png(&self, path: &Path) -> Result<(), RgbaError> {
        check_len("rgba8", self.width, self.height, 4, self.data.len())?;
        image::save_buffer_with_format(
            path,
            &self.data,
            self.width,
            self.height,
            ExtendedColorType::Rgba8,
            ImageFormat::Png,
        )
        .map_err(|e| RgbaError::Write { path: path.into(), source: Box::new(e) })
    }

    /// The image as PNG bytes in memory, compressed for speed rather than size (a frame
    /// streamed to a thin client: encoding must cost a few milliseconds, not tens).
    pub fn encode_png(&self) -> Result<Vec<u8>, RgbaError> {
        use image::codecs::png::{CompressionType, FilterType, PngEncoder};
        use image::ImageEncoder;
        check_len("rgba8", self.width, self.height, 4, self.data.len())?;
        let mut out = Vec::with_capacity(self.data.len() / 2);
        PngEncoder::new_with_quality(&mut out, CompressionType::Fast, FilterType::Sub)
            .write_image(&self.data, self.width, self.height, ExtendedColorType::Rgba8)
            .map_err(|e| RgbaError::Memory { what: "encoding a PNG in memory".into(), source: Box::new(e) })?;
        Ok(out)
    }

    /// Decodes PNG bytes held in memory (any colour type [`Self::load_png`] takes);
    /// `what` names them in the error.
    pub fn decode_png(bytes: &[u8], what: &str) -> Result<Self, RgbaError> {
        let decoded = image::load_from_memory_with_format(bytes, ImageFormat::Png)
            .map_err(|e| RgbaError::Memory { what: format!("{what}: cannot decode PNG"), source: Box::new(e) })?;
        let rgba = match decoded {
            DynamicImage::ImageRgba8(buf) => buf,
            other => other.to_rgba8(),
        };
        let (width, height) = rgba.dimensions();
        Ok(RgbaImage { width, height, data: rgba.into_raw() })
    }

    /// Builds an image from `width × height × 4` floats in [0, 1] (RGBA, straight alpha):
    /// each value is scaled by 255, rounded to nearest and clamped; NaN becomes 0.
    pub fn from_rgba_f32(width: u32, height: u32, rgba: &[f32]) -> Result<Self, RgbaError> {
        check_len("rgba f32", width, height, 4, rgba.len())?;
        Ok(RgbaImage { width, height, data: rgba.iter().map(|&v| to_u8(v)).collect() })
    }

    /// Builds an opaque image from `width × height × 3` floats in [0, 1] (e.g. a render
    /// already composited on its background); same rounding as [`Self::from_rgba_f32`].
    pub fn from_rgb_f32(width: u32, height: u32, rgb: &[f32]) -> Result<Self, RgbaError> {
        check_len("rgb f32", width, height, 3, rgb.len())?;
        let mut data = Vec::with_capacity(rgb.len() / 3 * 4);
        for px in rgb.chunks_exact(3) {
            data.extend([to_u8(px[0]), to_u8(px[1]), to_u8(px[2]), 255]);
        }
        Ok(RgbaImage { width, height, data })
    }

    /// Number of pixels.
    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Pixel (column `i`, row `j` from the top) as RGBA in [0, 1].
    ///
    /// # Panics
    /// When (i, j) is outside the image (a caller bug, like slice indexing).
    #[inline]
    pub fn pixel_f32(&self, i: u32, j: u32) -> [f32; 4] {
        assert!(i < self.width && j < self.height, "pixel ({i}, {j}) outside image");
        let k = (j as usize * self.width as usize + i as usize) * 4;
        let p = &self.data[k..k + 4];
        [p[0] as f32 / 255.0, p[1] as f32 / 255.0, p[2] as f32 / 255.0, p[3] as f32 / 255.0]
    }

    /// The image over a uniform background `bg` (RGB in [0, 1]): rgb·a + bg·(1 − a) per
    /// pixel (straight alpha, colours as stored), 3 floats per pixel, row-major.
    pub fn composite(&self, bg: [f32; 3]) -> Vec<f32> {
        let mut out = Vec::with_capacity(self.data.len() / 4 * 3);
        for p in self.data.chunks_exact(4) {
            let a = p[3] as f32 / 255.0;
            for c in 0..3 {
                out.push(p[c] as f32 / 255.0 * a + bg[c] * (1.0 - a));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn f32_conversion_rounds_clamps_and_zeroes_nan() {
        let img = RgbaImage::from_rgba_f32(2, 1, &[0.5, -1.0, 2.0, f32::NAN, 1.0 / 255.0, 0.499 / 255.0, 1.0, 0.0])
            .expect("valid length");
        assert_eq!(img.data, vec![128, 0, 255, 0, 1, 0, 255, 0]);
        assert!(RgbaImage::from_rgba_f32(2, 2, &[0.0; 15]).is_err());
        let rgb = RgbaImage::from_rgb_f32(1, 1, &[0.0, 1.0, 0.2]).expect("valid length");
        assert_eq!(rgb.data, vec![0, 255, 51, 255]);
    }

    #[test]
    fn pixel_and_composite_use_straight_alpha() {
        let img = RgbaImage::from_raw(2, 1, vec![255, 0, 0, 255, 255, 255, 255, 51]).expect("len");
        assert_eq!(img.pixel_f32(1, 0), [1.0, 1.0, 1.0, 0.2]);
        let c = img.composite([0.0, 0.0, 1.0]);
        assert_eq!(&c[0..3], &[1.0, 0.0, 0.0]);
        assert!((c[3] - 0.2).abs() < 1e-6 && (c[4] - 0.2).abs() < 1e-6);
        assert!((c[5] - 1.0).abs() < 1e-6);
    }

    #[test]
    fn png_bytes_in_memory_round_trip_and_garbage_is_named() {
        let img = RgbaImage::from_raw(5, 3, (0..60).map(|v| (v * 7 % 256) as u8).collect()).expect("len");
        let bytes = img.encode_png().expect("encode");
        assert_eq!(RgbaImage::decode_png(&bytes, "frame 3").expect("decode"), img);
        let e = RgbaImage::decode_png(&bytes[..bytes.len() / 2], "frame 3").expect_err("truncated");
        assert!(e.to_string().starts_with("frame 3: cannot decode PNG"), "{e}");
        assert!(RgbaImage::decode_png(b"not a png", "frame 4").is_err());
    }

    #[test]
    fn png_round_trip_and_colour_types() {
        let dir = tempfile::tempdir().expect("tempdir");
        let img = RgbaImage::from_raw(3, 2, (0..24).map(|v| (v * 10) as u8).collect()).expect("len");
        let p = dir.path().join("a.png");
        img.save_png(&p).expect("save");
        assert_eq!(RgbaImage::load_png(&p).expect("load"), img);
        assert_eq!(RgbaImage::png_dimensions(&p).expect("dims"), (3, 2));

        // RGB: alpha 255.
        let p = dir.path().join("rgb.png");
        image::save_buffer(&p, &[10, 20, 30, 40, 50, 60], 2, 1, ExtendedColorType::Rgb8).expect("rgb");
        let rgb = RgbaImage::load_png(&p).expect("load rgb");
        assert_eq!(rgb.data, vec![10, 20, 30, 255, 40, 50, 60, 255]);

        // Grey and grey + alpha.
        let p = dir.path().join("l.png");
        image::save_buffer(&p, &[7, 200], 2, 1, ExtendedColorType::L8).expect("l8");
        assert_eq!(RgbaImage::load_png(&p).expect("l8").data, vec![7, 7, 7, 255, 200, 200, 200, 255]);
        let p = dir.path().join("la.png");
        image::save_buffer(&p, &[7, 100], 1, 1, ExtendedColorType::La8).expect("la8");
        assert_eq!(RgbaImage::load_png(&p).expect("la8").data, vec![7, 7, 7, 100]);

        // 16-bit RGBA: converted to 8 bits.
        let p = dir.path().join("16.png");
        let px16: [u16; 4] = [65535, 0, 32896, 65535];
        let bytes: Vec<u8> = px16.iter().flat_map(|v| v.to_ne_bytes()).collect();
        image::save_buffer(&p, &bytes, 1, 1, ExtendedColorType::Rgba16).expect("rgba16");
        assert_eq!(RgbaImage::load_png(&p).expect("16").data, vec![255, 0, 128, 255]);
    }

    #[test]
    fn load_errors_name_the_path() {
        let dir = tempfile::tempdir().expect("tempdir");
        let missing = dir.path().join("nope.png");
        let e = RgbaImage::load_png(&missing).expect_err("missing");
        assert!(e.to_string().contains("nope.png"), "{e}");
        let bad = dir.path().join("bad.png");
        std::fs::write(&bad, b"not a png").expect("write");
        let e = RgbaImage::load_png(&bad).expect_err("garbage");
        assert!(e.to_string().contains("bad.png"), "{e}");
        assert!(RgbaImage::png_dimensions(&bad).is_err());
    }
}
