//! `[render]`: which renderer draws the station's frames, at what size and rate, on what
//! background.

use serde::Deserialize;

/// Which renderer draws the frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum RendererChoice {
    /// The NeRF through the ray cache on the CPU (the reference; bit-reproducible).
    #[default]
    NerfCpu,
    /// The NeRF through the ray cache on the GPU (wgpu on Vulkan: a real GPU or lavapipe).
    NerfGpu,
    /// The baked surface on wgpu's render pipeline (a real GPU or lavapipe): the real-time
    /// path on modest hardware (`selvedge bake`; `model.surface`).
    Surface,
    /// The baked surface on the CPU reference renderer (machines without Vulkan).
    SurfaceCpu,
}

impl RendererChoice {
    /// Whether this renderer draws the baked surface.
    pub fn is_surface(self) -> bool {
        matches!(self, RendererChoice::Surface | RendererChoice::SurfaceCpu)
    }

    /// The renderer a name (as the config and `--renderer` write it) means.
    pub fn from_name(name: &str) -> Option<Self> {
        Some(match name {
            "nerf-cpu" => RendererChoice::NerfCpu,
            "nerf-gpu" => RendererChoice::NerfGpu,
            "surface" => RendererChoice::Surface,
            "surface-cpu" => RendererChoice::SurfaceCpu,
            _ => return None,
        })
    }
}

/// `[render]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderConfig {
    /// Frame size in pixels (square).
    pub size: u32,
    /// Frame size while the camera moves (refined to `size` once it is still).
    pub interactive_size: u32,
    /// nerf-cpu, nerf-gpu, surface (the baked surface on wgpu) or surface-cpu.
    pub renderer: RendererChoice,
    /// Frames per second of a replay's virtual clock (and the live station's target).
    pub frame_rate_hz: f64,
    /// Background behind the fabric: white, black or r,g,b (0..1).
    pub background: String,
    /// Worker threads of the renderer (0: all cores but the two 1 kHz threads').
    pub threads: usize,
}

impl Default for RenderConfig {
    fn default() -> Self {
        RenderConfig {
            size: 256,
            interactive_size: 128,
            renderer: RendererChoice::NerfCpu,
            frame_rate_hz: 30.0,
            background: "white".into(),
            threads: 0,
        }
    }
}

/// white, black or r,g,b with each within 0..1.
pub fn parse_background(s: &str) -> Option<[f32; 3]> {
    match s {
        "white" => Some([1.0; 3]),
        "black" => Some([0.0; 3]),
        _ => {
            let v: Vec<f32> = s.split(',').map(|x| x.trim().parse::<f32>()).collect::<Result<_, _>>().ok()?;
            let rgb: [f32; 3] = v.try_into().ok()?;
            rgb.iter().all(|c| c.is_finite() && (0.0..=1.0).contains(c)).then_some(rgb)
        }
    }
}
