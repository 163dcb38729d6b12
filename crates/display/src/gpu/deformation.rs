//! A deformation of the fabric on the GPU: the sheet frame and solve settings
//! (`DeformParams`), the rest offset and displacement nodes, and the cells whose lattice
//! points go through the world → canonical map. A new displacement of the same grid
//! rewrites the buffers in place (DESIGN §6: per frame only what changed is written).

use selvedge_core::deform::{DeformedSampler, RestSheet, SheetDeformation, SlopeBounds, RESIDUAL_TOLERANCE};
use selvedge_types::scene::DisplacementField;

use super::context::{GpuContext, GpuError};
use crate::shader_types::{DeformParams, NodeGrid};

/// The f32 solve stops at this residual, as a fraction of the sheet size: about the
/// rounding of a point's sheet coordinates (the CPU's f64 solve goes to 1e-11).
const GPU_SOLVE_TOLERANCE: f32 = 2e-7;
/// A point's residual may exceed the CPU's [`RESIDUAL_TOLERANCE`] by this factor in f32
/// before it counts as unresolved (f32 rounding of coordinates near 1 m is ~1e-7 m).
const GPU_RESIDUAL_SLACK: f64 = 4.0;

/// The deformation's device buffers, bound by the renderer's `draw` when given.
pub struct GpuDeformation {
    pub(crate) params: wgpu::Buffer,
    pub(crate) nodes: wgpu::Buffer,
    pub(crate) marked: wgpu::Buffer,
    nodes_len: usize,
    marked_len: usize,
    /// Deformed (1) or the canonical scene (0), as the uniform says.
    pub(crate) deformed: u32,
}

fn contraction_rate(lipschitz: f64) -> f32 {
    // canonical_map.rs: a Newton step is kept when it shrinks the residual by max(L, ½).
    if lipschitz < 1.0 {
        lipschitz.max(0.5) as f32
    } else {
        1.0
    }
}

fn moves_in_plane(f: &DisplacementField) -> bool {
    f.u_s().iter().chain(f.u_t()).any(|v| *v != 0.0)
}

fn push_nodes(out: &mut Vec<[f32; 4]>, f: &DisplacementField) {
    let (us, ut, un) = (f.u_s(), f.u_t(), f.u_n());
    out.extend((0..us.len()).map(|k| [us[k] as f32, ut[k] as f32, un[k] as f32, 0.0]));
}

/// The grid a missing field reads: 2×2 nodes from the first (the shader never samples it,
/// but its indices stay in range).
const EMPTY_GRID: NodeGrid = NodeGrid { nx: 2, ny: 2, first: 0, _pad: 0 };

/// Where `field`'s nodes lie in the node buffer, from node `first`.
fn node_grid(field: &DisplacementField, first: u32) -> NodeGrid {
    NodeGrid { nx: field.nx() as u32, ny: field.ny() as u32, first, _pad: 0 }
}

/// What goes into the deformation's buffers: the uniform, the field nodes, the mask words.
type Contents = (DeformParams, Vec<[f32; 4]>, Vec<u32>);

/// The uniform, node and mask contents of `sampler`'s deformation.
fn contents(sampler: &DeformedSampler<'_>) -> Result<Contents, GpuError> {
    let (params, nodes) = sheet_contents(sampler.map())?;
    let marked: Vec<u32> = sampler.marked_words().iter().flat_map(|w| [*w as u32, (*w >> 32) as u32]).collect();
    Ok((params, nodes, marked))
}

/// The uniform and node contents of a sheet deformation (no occupancy marks: what the
/// baked surface's vertex and fragment stages read).
fn sheet_contents(map: &SheetDeformation<'_>) -> Result<(DeformParams, Vec<[f32; 4]>), GpuError> {
    let rest = map.rest();
    let sheet = rest.sheet();
    let u = map.displacement();
    let mut nodes = Vec::new();
    let (rest_grid, rest_in_plane, rest_rate) = match rest.rest_offset() {
        Some(r) => {
            push_nodes(&mut nodes, r);
            let l = SlopeBounds::of(r).in_plane_norm();
            (node_grid(r, 0), moves_in_plane(r), contraction_rate(l))
        }
        None => (EMPTY_GRID, false, 1.0),
    };
    let u_first = nodes.len() as u32;
    push_nodes(&mut nodes, u);
    for (what, f) in [("rest offset", rest.rest_offset()), ("displacement", Some(u))] {
        if let Some(f) = f {
            if f.nx() < 2 || f.ny() < 2 {
                return Err(GpuError::Model(format!("the {what} has {}×{} nodes; at least 2×2", f.nx(), f.ny())));
            }
        }
    }
    // The shader maps world → sheet frame by Qᵀ: the axes must be orthonormal (scene files
    // are checked on load; a sheet built in code may not be).
    let (s_axis, t_axis) = (sheet.s_axis, sheet.t_axis);
    let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let off = [dot(s_axis, s_axis) - 1.0, dot(t_axis, t_axis) - 1.0, dot(s_axis, t_axis)];
    if off.iter().any(|v| v.is_nan() || v.abs() > 1e-6) {
        return Err(GpuError::Model(format!(
            "sheet.s_axis {s_axis:?} and sheet.t_axis {t_axis:?} must be orthonormal for the GPU renderer"
        )));
    }
    let axis = |v: [f64; 3]| [v[0] as f32, v[1] as f32, v[2] as f32, 0.0];
    let size = rest.size();
    let params = DeformParams {
        origin: sheet.origin_m.map(|v| v as f32),
        band: sheet.band_m as f32,
        axes: [axis(sheet.s_axis), axis(sheet.t_axis), axis(sheet.normal())],
        sheet_width: sheet.width_m as f32,
        sheet_height: sheet.height_m as f32,
        edge_margin: rest.edge_margin() as f32,
        sheet_size: size as f32,
        deformed: 1,
        has_rest: u32::from(rest.rest_offset().is_some()),
        rest_in_plane: u32::from(rest_in_plane),
        any_in_plane: u32::from(rest_in_plane || moves_in_plane(u)),
        rest_grid,
        u_grid: node_grid(u, u_first),
        accept_rate: contraction_rate(map.convergence().lipschitz_bound),
        tolerance: GPU_SOLVE_TOLERANCE * size as f32,
        max_residual: (GPU_RESIDUAL_SLACK * RESIDUAL_TOLERANCE * size) as f32,
        rest_accept_rate: rest_rate,
    };
    Ok((params, nodes))
}

impl GpuDeformation {
    /// No deformation: the renderer draws the canonical scene.
    pub fn none(ctx: &GpuContext) -> Self {
        let params = DeformParams { rest_grid: EMPTY_GRID, u_grid: EMPTY_GRID, ..bytemuck::Zeroable::zeroed() };
        let nodes = vec![[0f32; 4]; 4];
        Self::create(ctx, &params, &nodes, &[0u32])
    }

    /// Uploads `sampler`'s deformation (made from the same model's occupancy grid).
    pub fn upload(ctx: &GpuContext, sampler: &DeformedSampler<'_>) -> Result<Self, GpuError> {
        let (params, nodes, marked) = contents(sampler)?;
        let limit = ctx.limits.max_storage_buffer_binding_size;
        if (nodes.len() * 16) as u64 > limit || (marked.len() * 4) as u64 > limit {
            return Err(GpuError::Model(format!("the deformation's buffers exceed the adapter's {limit} bytes")));
        }
        Ok(Self::create(ctx, &params, &nodes, &marked))
    }

    /// Writes a new deformation into the same buffers when its sizes match (the usual
    /// case at the station: one physics grid), else uploads new ones.
    pub fn update(&mut self, ctx: &GpuContext, sampler: &DeformedSampler<'_>) -> Result<(), GpuError> {
        let (params, nodes, marked) = contents(sampler)?;
        if nodes.len() != self.nodes_len || marked.len() != self.marked_len {
            *self = Self::upload(ctx, sampler)?;
            return Ok(());
        }
        ctx.queue.write_buffer(&self.params, 0, bytemuck::bytes_of(&params));
        ctx.queue.write_buffer(&self.nodes, 0, bytemuck::cast_slice(&nodes));
        ctx.queue.write_buffer(&self.marked, 0, bytemuck::cast_slice(&marked));
        self.deformed = params.deformed;
        Ok(())
    }

    /// The sheet of `rest` for the baked surface: deformed by `map` (a deformation of the
    /// same rest sheet), or at rest (`deformed` = 0, the rest offset still applied).
    pub fn of_sheet(ctx: &GpuContext, rest: &RestSheet, map: Option<&SheetDeformation<'_>>) -> Result<Self, GpuError> {
        let (params, nodes) = Self::sheet_parts(rest, map)?;
        Ok(Self::create(ctx, &params, &nodes, &[0u32]))
    }

    /// Writes a new deformation of the sheet into the same buffers when its node count
    /// matches (the station's one physics grid), else uploads new ones.
    pub fn update_sheet(
        &mut self,
        ctx: &GpuContext,
        rest: &RestSheet,
        map: Option<&SheetDeformation<'_>>,
    ) -> Result<(), GpuError> {
        let (params, nodes) = Self::sheet_parts(rest, map)?;
        if nodes.len() != self.nodes_len {
            *self = Self::create(ctx, &params, &nodes, &[0u32]);
            return Ok(());
        }
        ctx.queue.write_buffer(&self.params, 0, bytemuck::bytes_of(&params));
        ctx.queue.write_buffer(&self.nodes, 0, bytemuck::cast_slice(&nodes));
        self.deformed = params.deformed;
        Ok(())
    }

    fn sheet_parts(
        rest: &RestSheet,
        map: Option<&SheetDeformation<'_>>,
    ) -> Result<(DeformParams, Vec<[f32; 4]>), GpuError> {
        match map {
            Some(m) => sheet_contents(m),
            None => {
                let sheet = rest.sheet();
                let zero = DisplacementField::zeros(2, 2, sheet.width_m, sheet.height_m)
                    .map_err(|e| GpuError::Model(e.to_string()))?;
                let still = rest.deform(&zero, "rest").map_err(|e| GpuError::Model(e.to_string()))?;
                let (mut params, nodes) = sheet_contents(&still)?;
                params.deformed = 0;
                Ok((params, nodes))
            }
        }
    }

    fn create(ctx: &GpuContext, params: &DeformParams, nodes: &[[f32; 4]], marked: &[u32]) -> Self {
        use wgpu::util::DeviceExt;
        let init = |label, contents: &[u8], usage| {
            ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some(label), contents, usage })
        };
        let copy = wgpu::BufferUsages::COPY_DST;
        GpuDeformation {
            params: init("deform params", bytemuck::bytes_of(params), wgpu::BufferUsages::UNIFORM | copy),
            nodes: init("field nodes", bytemuck::cast_slice(nodes), wgpu::BufferUsages::STORAGE | copy),
            marked: init("marked cells", bytemuck::cast_slice(marked), wgpu::BufferUsages::STORAGE | copy),
            nodes_len: nodes.len(),
            marked_len: marked.len(),
            deformed: params.deformed,
        }
    }
}
