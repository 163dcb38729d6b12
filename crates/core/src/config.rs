//! Model and training configuration. Stored in every checkpoint's metadata (as JSON) so a
//! model file is self-describing.

use serde::{Deserialize, Serialize};

/// The hash-grid encoding's shape (instant-ngp §3).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HashGridConfig {
    /// Number of resolution levels L.
    pub levels: u32,
    /// Features per level F (1, 2, 4 or 8).
    pub features_per_level: u32,
    /// log2 of the per-level table size T.
    pub log2_table_size: u32,
    /// Coarsest resolution N_min (cells along the longest box edge).
    pub base_resolution: u32,
    /// Finest resolution N_max.
    pub finest_resolution: u32,
}

impl HashGridConfig {
    /// Per-level growth factor b = exp((ln N_max − ln N_min)/(L − 1)).
    pub fn growth(&self) -> f64 {
        if self.levels <= 1 {
            return 1.0;
        }
        ((self.finest_resolution as f64).ln() - (self.base_resolution as f64).ln()) / (self.levels as f64 - 1.0)
    }
    /// Resolution of level `l`: N_l = floor(N_min · b^l).
    pub fn resolution(&self, l: u32) -> u32 {
        // The tiny epsilon makes the last level exactly N_max despite round-off in b^(L-1).
        ((self.base_resolution as f64) * (self.growth() * l as f64).exp() + 1e-9).floor() as u32
    }
    /// Width of the encoding output (L · F).
    pub fn output_dim(&self) -> usize {
        (self.levels * self.features_per_level) as usize
    }
}

/// The full radiance-field model: encoding, density MLP and colour MLP widths, and the
/// occupancy grid used to skip empty space.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// The position encoding.
    pub grid: HashGridConfig,
    /// Hidden width of the density MLP (encoding → hidden → 16).
    pub density_hidden: u32,
    /// Hidden width of the colour MLP (SH + 15 geometry features → hidden → hidden → 3).
    pub colour_hidden: u32,
    /// Number of hidden layers of the colour MLP.
    pub colour_layers: u32,
    /// Occupancy cells along the longest box edge (others scaled to keep cells cubic).
    pub occupancy_resolution: u32,
    /// Ray-marching steps across the box diagonal; the step is diagonal / this.
    pub steps_per_diagonal: u32,
}

impl Default for ModelConfig {
    fn default() -> Self {
        ModelConfig {
            grid: HashGridConfig {
                levels: 8,
                features_per_level: 4,
                log2_table_size: 17,
                base_resolution: 16,
                finest_resolution: 1024,
            },
            density_hidden: 64,
            colour_hidden: 64,
            colour_layers: 2,
            occupancy_resolution: 128,
            steps_per_diagonal: 1024,
        }
    }
}

/// Optimiser and schedule settings for [`crate::train::Trainer`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Adam learning rate.
    pub learning_rate: f32,
    /// Adam β1.
    pub beta1: f32,
    /// Adam β2.
    pub beta2: f32,
    /// Adam ε.
    pub epsilon: f32,
    /// L2 weight decay on MLP weights (not on the hash table).
    pub mlp_weight_decay: f32,
    /// Network samples per training step (the ray count adapts to reach it).
    pub samples_per_batch: u32,
    /// Huber loss δ (in colour units).
    pub huber_delta: f32,
    /// Steps between occupancy refreshes.
    pub occupancy_interval: u32,
    /// Steps during which every occupancy cell is refreshed.
    pub occupancy_warmup: u32,
    /// Occupancy decay per refresh (`max(old · decay, new)`).
    pub occupancy_decay: f32,
    /// Opacity σ·Δt above which a cell counts as occupied.
    pub occupancy_threshold: f32,
    /// Maximum samples a single ray may take.
    pub max_samples_per_ray: u32,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            learning_rate: 1e-2,
            beta1: 0.9,
            beta2: 0.99,
            epsilon: 1e-15,
            mlp_weight_decay: 1e-6,
            samples_per_batch: 1 << 16,
            huber_delta: 0.1,
            occupancy_interval: 16,
            occupancy_warmup: 256,
            occupancy_decay: 0.8,
            occupancy_threshold: 0.01,
            max_samples_per_ray: 1024,
        }
    }
}
