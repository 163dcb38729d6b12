//! Shading and supersampled rendering of the sheet: view-independent Lambertian
//! lighting, stratified jittered supersampling, straight-alpha RGBA8 output.

use glam::DVec3;
use image::RgbaImage;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg32;
use rayon::prelude::*;
use selvedge_types::camera::{Camera, Ray};

use crate::surface::{Hit, SheetSurface};
use crate::texture::TapestryTexture;

/// A fixed directional light plus ambient light, both white.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lighting {
    /// Unit world direction towards the light.
    pub direction: DVec3,
    /// Ambient irradiance (fraction of full white).
    pub ambient: f64,
    /// Directional irradiance at normal incidence.
    pub diffuse: f64,
}

impl Default for Lighting {
    /// Light from the upper left, in front of the sheet (world +z side).
    fn default() -> Self {
        let d = DVec3::new(-0.55, 0.45, 0.70);
        Lighting { direction: d / d.length(), ambient: 0.30, diffuse: 0.75 }
    }
}

impl Lighting {
    /// Irradiance on a surface with unit normal `n` (facing the viewer's side).
    pub fn irradiance(&self, n: DVec3) -> f64 {
        let c = n.dot(self.direction);
        self.ambient + self.diffuse * c.max(0.0)
    }
}

/// Renders the tapestry texture on a sheet surface: the ground-truth image generator.
#[derive(Debug, Clone)]
pub struct Renderer {
    /// The geometry to trace.
    pub surface: SheetSurface,
    /// The fabric's colours.
    pub texture: TapestryTexture,
    /// The light.
    pub lighting: Lighting,
    /// Supersamples per pixel side (n × n stratified jittered samples per pixel).
    pub samples_per_side: u32,
    /// Seed of the per-pixel sample jitter.
    pub seed: u64,
}

impl Renderer {
    /// Linear-light radiance leaving the hit towards the viewer: albedo (sRGB decoded to
    /// linear) × irradiance, with the normal flipped to the side the ray arrived from.
    pub fn shade(&self, hit: &Hit) -> [f32; 3] {
        let (albedo, n) = if hit.front {
            (self.texture.albedo(hit.s, hit.t), hit.normal)
        } else {
            (self.texture.back_albedo(hit.s, hit.t), -hit.normal)
        };
        let e = self.lighting.irradiance(n) as f32;
        albedo.map(|c| srgb_to_linear(c) * e)
    }

    /// The nearest hit of `ray` with the sheet.
    pub fn trace(&self, ray: &Ray) -> Option<Hit> {
        self.surface.trace(ray)
    }

    /// Coverage and mean linear colour of pixel (i, j): alpha is the fraction of the
    /// n × n jittered samples that hit the sheet, rgb the mean over those that hit.
    pub fn pixel(&self, camera: &Camera, key: u64, i: u32, j: u32) -> ([f32; 3], f32) {
        let n = self.samples_per_side.max(1);
        let pixel_index = u64::from(j) * u64::from(camera.width) + u64::from(i);
        let mut rng = Pcg32::seed_from_u64(mix(mix(self.seed, key), pixel_index));
        let mut sum = [0.0f32; 3];
        let mut hits = 0u32;
        let inv = 1.0 / n as f32;
        for sy in 0..n {
            for sx in 0..n {
                let px = i as f32 + (sx as f32 + rng.gen::<f32>()) * inv;
                let py = j as f32 + (sy as f32 + rng.gen::<f32>()) * inv;
                if let Some(hit) = self.surface.trace(&camera.ray_through(px, py)) {
                    let c = self.shade(&hit);
                    for k in 0..3 {
                        sum[k] += c[k];
                    }
                    hits += 1;
                }
            }
        }
        if hits == 0 {
            return ([0.0; 3], 0.0);
        }
        let m = 1.0 / hits as f32;
        (sum.map(|v| v * m), hits as f32 / (n * n) as f32)
    }

    /// Renders a view as straight-alpha RGBA8 (sRGB colour, transparent background). The
    /// sample jitter is seeded from the renderer's seed, the camera's parameters and the
    /// pixel, so the same camera always gets the same samples (and a deformed render
    /// with the same camera differs only where the surface moved).
    pub fn render_view(&self, camera: &Camera) -> RgbaImage {
        let key = camera_key(camera);
        let (w, h) = (camera.width, camera.height);
        let mut buf = vec![0u8; w as usize * h as usize * 4];
        buf.par_chunks_mut((w as usize * 4).max(1)).enumerate().for_each(|(j, row)| {
            for (i, px) in row.chunks_exact_mut(4).enumerate() {
                let (c, a) = self.pixel(camera, key, i as u32, j as u32);
                if a > 0.0 {
                    for k in 0..3 {
                        px[k] = to_u8(linear_to_srgb(c[k]));
                    }
                }
                px[3] = to_u8(a);
            }
        });
        // The buffer has exactly w·h·4 bytes, so this cannot fail.
        RgbaImage::from_raw(w, h, buf).unwrap_or_else(|| RgbaImage::new(w, h))
    }
}

/// A hash of every camera parameter (bit patterns), used to seed its sample pattern.
pub fn camera_key(camera: &Camera) -> u64 {
    let mut k = 0x6a09_e667_f3bc_c908u64;
    for row in &camera.c2w {
        for v in row {
            k = mix(k, u64::from(v.to_bits()));
        }
    }
    for v in [camera.fx, camera.fy, camera.cx, camera.cy] {
        k = mix(k, u64::from(v.to_bits()));
    }
    mix(mix(k, u64::from(camera.width)), u64::from(camera.height))
}

/// Combines two words into a well-mixed one (splitmix64 finaliser).
fn mix(a: u64, b: u64) -> u64 {
    let mut z = a.rotate_left(17) ^ b.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// sRGB transfer function, decoding.
pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// sRGB transfer function, encoding.
pub fn linear_to_srgb(c: f32) -> f32 {
    let c = c.clamp(0.0, 1.0);
    if c <= 0.0031308 {
        c * 12.92
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

fn to_u8(v: f32) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0).round() as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_round_trip() {
        for k in 0..=255u32 {
            let v = k as f32 / 255.0;
            assert!((linear_to_srgb(srgb_to_linear(v)) - v).abs() < 1e-5);
        }
    }

    #[test]
    fn default_light_is_unit_and_in_front() {
        let l = Lighting::default();
        let n = l.direction.length();
        assert!((n - 1.0).abs() < 1e-12 && l.direction[2] > 0.0);
        assert!(l.irradiance(DVec3::Z) < 1.0 && l.irradiance(DVec3::NEG_Z) == l.ambient);
    }
}
