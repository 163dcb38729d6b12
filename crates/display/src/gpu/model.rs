//! The model on the GPU, uploaded once: hash tables, both MLPs' weights (and a lit
//! model's lighting and the hierarchical query's light decoder after them), the level
//! table and the occupancy bits. Frames only
//! rewrite the uniform (DESIGN §6).

use selvedge_core::model::NerfModel;
use wgpu::util::DeviceExt;

use super::context::{GpuContext, GpuError};
use crate::shader_types::{GridLevel, DENSITY_OUT, MAX_WIDTH, SH_COEFFS};

/// A [`NerfModel`]'s parameters in device buffers, with the shapes the shader needs.
pub struct GpuModel {
    pub(crate) table: wgpu::Buffer,
    pub(crate) levels: wgpu::Buffer,
    pub(crate) weights: wgpu::Buffer,
    pub(crate) occupancy: wgpu::Buffer,
    pub(crate) shape: ModelShape,
}

/// What the uniform says about the model.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ModelShape {
    pub levels: u32,
    pub features: u32,
    pub density_in: u32,
    pub density_hidden: u32,
    pub colour_hidden: u32,
    pub colour_layers: u32,
    pub density_offset: u32,
    pub colour_offset: u32,
    pub lighting_offset: u32,
    /// The hierarchical query's light decoder: offset, levels (0: none), hidden width,
    /// lattice steps per bin.
    pub coarse_offset: u32,
    pub coarse_levels: u32,
    pub coarse_hidden: u32,
    pub coarse_factor: u32,
}

fn check(what: &str, width: usize) -> Result<u32, GpuError> {
    if width == 0 || width > MAX_WIDTH as usize {
        return Err(GpuError::Model(format!("{what} is {width} wide; the shader holds 1..={MAX_WIDTH}")));
    }
    Ok(width as u32)
}

impl GpuModel {
    /// Uploads `model`. Errors when a width exceeds the shader's [`MAX_WIDTH`] or a buffer
    /// the adapter's storage limit.
    pub fn upload(ctx: &GpuContext, model: &NerfModel) -> Result<Self, GpuError> {
        let f = &model.field;
        let grid = &f.grid;
        let d = f.density.dims();
        let c = f.colour.dims();
        if d.len() != 3 || d[2] != DENSITY_OUT as usize {
            return Err(GpuError::Model(format!("density MLP {d:?}: expected [encoding, hidden, {DENSITY_OUT}]")));
        }
        let colour_in = (SH_COEFFS + DENSITY_OUT - 1) as usize;
        if c.len() < 2 || c[0] != colour_in || c[c.len() - 1] != 3 || c[1..c.len() - 1].iter().any(|&w| w != c[1]) {
            return Err(GpuError::Model(format!("colour MLP {c:?}: expected [{colour_in}, hidden…, 3]")));
        }
        let shape = ModelShape {
            levels: grid.levels().len() as u32,
            features: grid.features() as u32,
            density_in: check("the hash encoding", grid.output_dim())?,
            density_hidden: check("the density MLP's hidden layer", d[1])?,
            colour_hidden: if c.len() > 2 { check("the colour MLP's hidden layers", c[1])? } else { 0 },
            colour_layers: (c.len() - 2) as u32,
            density_offset: 0,
            colour_offset: f.density.params.len() as u32,
            lighting_offset: if model.lighting.is_some() {
                (f.density.params.len() + f.colour.params.len()) as u32
            } else {
                0
            },
            coarse_offset: 0,
            coarse_levels: 0,
            coarse_hidden: 0,
            coarse_factor: 0,
        };
        check("the colour MLP's input", colour_in)?;
        let mut weights = Vec::with_capacity(f.density.params.len() + f.colour.params.len());
        weights.extend_from_slice(&f.density.params);
        weights.extend_from_slice(&f.colour.params);
        if let Some(l) = &model.lighting {
            weights.extend(l.coefficients.iter().flatten());
        }
        let mut shape = shape;
        if let Some(c) = model.coarse.as_ref().filter(|c| c.fits(model)) {
            let dims = c.mlp().dims();
            check("the light decoder's input", dims[0])?;
            shape.coarse_hidden = check("the light decoder's hidden layer", dims[1])?;
            shape.coarse_levels = c.levels() as u32;
            shape.coarse_factor = c.step_factor();
            shape.coarse_offset = weights.len() as u32;
            weights.extend_from_slice(&c.mlp().params);
        }
        let levels: Vec<GridLevel> = grid
            .levels()
            .iter()
            .map(|l| GridLevel {
                resolution: l.resolution,
                first_entry: l.offset,
                entries: l.size,
                dense: u32::from(l.dense),
            })
            .collect();
        // Bit i % 32 of word i / 32 is cell i: the low half of each u64 first.
        let occupancy: Vec<u32> = model.occupancy.bits().iter().flat_map(|w| [*w as u32, (*w >> 32) as u32]).collect();
        let limit = ctx.limits.max_storage_buffer_binding_size;
        let storage = |label: &str, bytes: &[u8]| -> Result<wgpu::Buffer, GpuError> {
            if bytes.len() as u64 > limit {
                return Err(GpuError::Model(format!("{label}: {} bytes exceed the adapter's {limit}", bytes.len())));
            }
            // An empty binding is invalid; pad to one word.
            let padded;
            let contents = if bytes.is_empty() {
                padded = [0u8; 4];
                &padded[..]
            } else {
                bytes
            };
            Ok(ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents,
                usage: wgpu::BufferUsages::STORAGE,
            }))
        };
        Ok(Self {
            table: storage("hash table", bytemuck::cast_slice(&grid.params))?,
            levels: storage("levels", bytemuck::cast_slice(&levels))?,
            weights: storage("mlp weights", bytemuck::cast_slice(&weights))?,
            occupancy: storage("occupancy", bytemuck::cast_slice(&occupancy))?,
            shape,
        })
    }
}
