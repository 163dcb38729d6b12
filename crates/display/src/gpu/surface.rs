//! The baked surface drawn by wgpu's render pipeline (`shaders/surface/`): the grid mesh
//! of a [`BakedSheet`] displaced in the vertex stage by the deformation's field (the
//! [`GpuDeformation`] of the sheet, rewritten in place per frame), coloured in the
//! fragment stage from the texels (half floats in a texture array, one layer per SH
//! coefficient, bilinear in the sampler). The same maths as selvedge-surface's CPU
//! reference (`render_baked`), to ≥ 45 dB (88–91 dB measured; 53 dB at grazing pressed).

use bytemuck::Zeroable;
use selvedge_core::render::RenderedView;
use selvedge_surface::raster::SheetMesh;
use selvedge_surface::sheet::{MAX_PARALLAX_TEXELS, MIN_COS, PARALLAX_MIN_COS};
use selvedge_surface::BakedSheet;
use selvedge_surface::MeshLayout;
use selvedge_types::camera::Camera;
use wgpu::util::DeviceExt;

use super::context::{GpuContext, GpuError};
use super::deformation::GpuDeformation;
use super::renderer::read_bytes;
use crate::shader_types::{SurfaceParams, SURFACE_WGSL, SURFACE_WGSL_PATH};

/// Most texel layers (SH coefficients) the shader's scale and offset tables hold.
const MAX_LAYERS: usize = 16;

/// How the texels are stored on the GPU (both filterable, sampled bilinearly in one
/// operation; decoded as stored × scale + offset per layer and channel).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TexelPrecision {
    /// Half floats: the bake's values to three significant digits (the reference output).
    Half,
    /// 8 bits per value over each layer's and channel's range: half the memory and the
    /// filtering fast path of a software rasteriser, within half a step of the range
    /// (1/510 of the colour's), below an 8-bit display's own rounding (the display output).
    Byte,
}

impl TexelPrecision {
    fn format(self) -> wgpu::TextureFormat {
        match self {
            TexelPrecision::Half => wgpu::TextureFormat::Rgba16Float,
            TexelPrecision::Byte => wgpu::TextureFormat::Rgba8Unorm,
        }
    }
}

/// The texel layers in `precision`'s bytes, layer-major (layer k: coefficient k's rgb
/// per node; in layer 0's alpha the optical depth τ in half floats, interpolated as the
/// CPU reference interpolates it, or the transmittance e^(−τ) in 8 bits, whose range is
/// [0, 1] however opaque the sheet), and the per-layer scale and offset that decode what
/// the sampler returns.
fn encode_texels(sheet: &BakedSheet, precision: TexelPrecision) -> (Vec<u8>, Vec<[f32; 4]>, Vec<[f32; 4]>) {
    let m = sheet.coefficients();
    let n = sheet.grid.len();
    let value = |k: usize, node: usize, c: usize| -> f32 {
        if c < 3 {
            sheet.colour[node * 3 * m + 3 * k + c]
        } else if k == 0 && precision == TexelPrecision::Byte {
            (-sheet.tau[node]).exp()
        } else if k == 0 {
            sheet.tau[node]
        } else {
            0.0
        }
    };
    match precision {
        TexelPrecision::Half => {
            let mut halves: Vec<u16> = Vec::with_capacity(n * 4 * m);
            for k in 0..m {
                for node in 0..n {
                    halves.extend((0..4).map(|c| half::f16::from_f32(value(k, node, c)).to_bits()));
                }
            }
            (bytemuck::cast_slice(&halves).to_vec(), vec![[1.0; 4]; m], vec![[0.0; 4]; m])
        }
        TexelPrecision::Byte => {
            let (mut scale, mut offset) = (vec![[0f32; 4]; m], vec![[0f32; 4]; m]);
            for k in 0..m {
                for c in 0..4 {
                    let (lo, hi) = (0..n).fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), node| {
                        let v = value(k, node, c);
                        (lo.min(v), hi.max(v))
                    });
                    // The sampler returns stored / 255: the range is the scale.
                    offset[k][c] = if lo.is_finite() { lo } else { 0.0 };
                    scale[k][c] = if hi > lo { hi - lo } else { 0.0 };
                }
            }
            let mut bytes = Vec::with_capacity(n * 4 * m);
            for k in 0..m {
                for node in 0..n {
                    bytes.extend((0..4).map(|c| {
                        let range = scale[k][c];
                        if range > 0.0 {
                            ((value(k, node, c) - offset[k][c]) / range * 255.0).round().clamp(0.0, 255.0) as u8
                        } else {
                            0
                        }
                    }));
                }
            }
            (bytes, scale, offset)
        }
    }
}
/// The baked heights: half floats, filterable.
const HEIGHT_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R16Float;
/// Colour target: straight-alpha RGBA, f32 (read back exactly).
const COLOUR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba32Float;
/// Distance target: the hit distance per pixel.
const DISTANCE_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Float;
/// The z-buffer.
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// Floats per vertex: rest position, material (s, t), rest normal, height (`VertexIn`).
const VERTEX_FLOATS: usize = 9;
/// Near and far planes of the projection, metres (a station's camera is 0.5–5 m away).
const NEAR_M: f32 = 0.02;
const FAR_M: f32 = 200.0;

/// What a surface pipeline draws into.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SurfaceOutput {
    /// Straight-alpha RGBA in f32 and the hit distance: read back exactly, to check
    /// against the CPU reference and to pick.
    Reference,
    /// One colour target of `format` (8-bit for a window or a display image), the
    /// nearest surface composited over `background` (and cleared to it): what a visitor
    /// sees, and the least a frame can cost.
    Display {
        /// The target's format.
        format: wgpu::TextureFormat,
        /// RGB the sheet is drawn over, in the colours' own (sRGB) encoding.
        background: [f64; 3],
    },
}

/// The surface pipelines: one for the sheet at rest, one deformed (specialised by the
/// shader's `DEFORMED` constant).
pub struct GpuSurfaceRenderer {
    rest: wgpu::RenderPipeline,
    deformed: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    output: SurfaceOutput,
}

/// A baked sheet on the GPU: its texels, the mesh's triangles, the lattice.
pub struct GpuBakedSheet {
    texels: wgpu::TextureView,
    heights: wgpu::TextureView,
    sampler: wgpu::Sampler,
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    index_count: u32,
    base: SurfaceParams,
}

/// The textures one view size renders into (the distance only for
/// [`SurfaceOutput::Reference`]).
pub struct SurfaceTarget {
    colour: wgpu::Texture,
    distance: Option<wgpu::Texture>,
    clear: wgpu::Color,
    depth: wgpu::TextureView,
    width: u32,
    height: u32,
}

impl GpuBakedSheet {
    /// Uploads `sheet` (checked: every texture matches its lattice) with its mesh on
    /// `layout`'s lines ([`MeshLayout::for_sheet`], for the fields it will be shown under)
    /// and half-float texels.
    pub fn upload(ctx: &GpuContext, sheet: &BakedSheet, layout: &MeshLayout) -> Result<Self, GpuError> {
        Self::upload_with(ctx, sheet, layout, TexelPrecision::Half)
    }

    /// [`Self::upload`] with the texels stored in `precision`.
    pub fn upload_with(
        ctx: &GpuContext,
        sheet: &BakedSheet,
        layout: &MeshLayout,
        precision: TexelPrecision,
    ) -> Result<Self, GpuError> {
        sheet.check().map_err(GpuError::Model)?;
        let m = sheet.coefficients();
        let (nu, nv) = (sheet.grid.nu as u32, sheet.grid.nv as u32);
        let max = ctx.limits.max_texture_dimension_2d;
        if m > MAX_LAYERS {
            return Err(GpuError::Model(format!(
                "the bake has {m} SH coefficients; the surface shader takes at most {MAX_LAYERS} (degree 3)"
            )));
        }
        if nu > max || nv > max || m as u32 > ctx.limits.max_texture_array_layers {
            return Err(GpuError::Model(format!(
                "the bake's {nu}×{nv} texels exceed the adapter's {max}-texel textures; bake with fewer --texels-per-m"
            )));
        }
        let (texel_bytes, scale, offset) = encode_texels(sheet, precision);
        let texels = ctx.device.create_texture_with_data(
            &ctx.queue,
            &wgpu::TextureDescriptor {
                label: Some("surface texels"),
                size: wgpu::Extent3d { width: nu, height: nv, depth_or_array_layers: m as u32 },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: precision.format(),
                usage: wgpu::TextureUsages::TEXTURE_BINDING,
                view_formats: &[],
            },
            wgpu::util::TextureDataOrder::LayerMajor,
            &texel_bytes,
        );
        let height_halves: Vec<u16> = sheet.height.iter().map(|&h| half::f16::from_f32(h).to_bits()).collect();
        let heights = ctx.device.create_texture_with_data(
            &ctx.queue,
            &wgpu::TextureDescriptor {
                label: Some("surface heights"),
                size: wgpu::Extent3d { width: nu, height: nv, depth_or_array_layers: 1 },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: HEIGHT_FORMAT,
                usage: wgpu::TextureUsages::TEXTURE_BINDING,
                view_formats: &[],
            },
            wgpu::util::TextureDataOrder::LayerMajor,
            bytemuck::cast_slice(&height_halves),
        );
        let texel_view = texels.create_view(&wgpu::TextureViewDescriptor {
            dimension: Some(wgpu::TextureViewDimension::D2Array),
            ..Default::default()
        });
        let sampler = ctx.device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("surface texels"),
            address_mode_u: wgpu::AddressMode::ClampToEdge,
            address_mode_v: wgpu::AddressMode::ClampToEdge,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        let mesh = SheetMesh::new(sheet, layout, None);
        let indices: Vec<u32> = (0..mesh.triangles()).flat_map(|k| mesh.triangle(k).map(|v| v as u32)).collect();
        let vertices: Vec<[f32; VERTEX_FLOATS]> = (0..mesh.world.len())
            .map(|k| {
                let (x, [s, t], n, h) = (mesh.world[k], mesh.material[k], mesh.frames[k].n_rest, mesh.heights[k]);
                [x.x as f32, x.y as f32, x.z as f32, s as f32, t as f32, n.x as f32, n.y as f32, n.z as f32, h as f32]
            })
            .collect();
        let init = |label, contents: &[u8], usage| {
            ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some(label), contents, usage })
        };
        let g = &sheet.grid;
        let mut lighting = [[0f32; 4]; 9];
        if let Some(l) = &sheet.lighting {
            for (k, c) in l.coefficients.iter().enumerate() {
                lighting[k] = [c[0], c[1], c[2], 0.0];
            }
        }
        let spec = sheet.rest.sheet();
        let normal = spec.normal();
        let [gs, gt] = g.spacing();
        let base = SurfaceParams {
            grid_min: [g.s_min as f32, g.t_min as f32],
            grid_max: [g.s_max as f32, g.t_max as f32],
            grid_nu: g.nu as u32,
            grid_nv: g.nv as u32,
            normal: normal.map(|v| v as f32),
            min_cos: MIN_COS as f32,
            sh_coeffs: m as u32,
            lit: u32::from(sheet.lighting.is_some()),
            lighting,
            s_axis: spec.s_axis.map(|v| v as f32),
            t_axis: spec.t_axis.map(|v| v as f32),
            parallax_limit: (MAX_PARALLAX_TEXELS * gs.min(gt)) as f32,
            parallax_min_cos: PARALLAX_MIN_COS as f32,
            transmittance: u32::from(precision == TexelPrecision::Byte),
            texel_scale: std::array::from_fn(|k| scale.get(k).copied().unwrap_or([0.0; 4])),
            texel_offset: std::array::from_fn(|k| offset.get(k).copied().unwrap_or([0.0; 4])),
            ..Zeroable::zeroed()
        };
        Ok(GpuBakedSheet {
            texels: texel_view,
            heights: heights.create_view(&Default::default()),
            sampler,
            vertices: init("surface vertices", bytemuck::cast_slice(&vertices), wgpu::BufferUsages::VERTEX),
            indices: init("surface triangles", bytemuck::cast_slice(&indices), wgpu::BufferUsages::INDEX),
            index_count: indices.len() as u32,
            base,
        })
    }
}

/// World → clip for `camera` (column-major): pixel centres (i + ½, j + ½) land where
/// [`Camera::ray_through`] casts; depth 0 at [`NEAR_M`], 1 at [`FAR_M`].
pub fn view_projection(camera: &Camera) -> [[f32; 4]; 4] {
    let m = &camera.c2w;
    let rot = glam::Mat3::from_cols(
        glam::Vec3::new(m[0][0], m[1][0], m[2][0]),
        glam::Vec3::new(m[0][1], m[1][1], m[2][1]),
        glam::Vec3::new(m[0][2], m[1][2], m[2][2]),
    );
    let w2c_rot = rot.inverse();
    let eye = camera.position();
    let w2c = glam::Mat4::from_mat3(w2c_rot) * glam::Mat4::from_translation(-eye);
    let (w, h) = (camera.width as f32, camera.height as f32);
    let (n, f) = (NEAR_M, FAR_M);
    // Rows: x_clip = 2fx/W·X + (1 − 2cx/W)·Z, y_clip = 2fy/H·Y + (2cy/H − 1)·Z,
    // z_clip = f/(n − f)·Z + n f/(n − f), w_clip = −Z (camera axes, looking down −Z).
    let proj = glam::Mat4::from_cols(
        glam::Vec4::new(2.0 * camera.fx / w, 0.0, 0.0, 0.0),
        glam::Vec4::new(0.0, 2.0 * camera.fy / h, 0.0, 0.0),
        glam::Vec4::new(1.0 - 2.0 * camera.cx / w, 2.0 * camera.cy / h - 1.0, f / (n - f), -1.0),
        glam::Vec4::new(0.0, 0.0, n * f / (n - f), 0.0),
    );
    (proj * w2c).to_cols_array_2d()
}

impl GpuSurfaceRenderer {
    /// Builds the reference pipeline (naga validates the joined shader here).
    pub fn new(ctx: &GpuContext) -> Result<Self, GpuError> {
        Self::with_output(ctx, SurfaceOutput::Reference)
    }

    /// Builds the pipeline drawing into `output`'s targets.
    pub fn with_output(ctx: &GpuContext, output: SurfaceOutput) -> Result<Self, GpuError> {
        let device = &ctx.device;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(SURFACE_WGSL_PATH),
            source: wgpu::ShaderSource::Wgsl(SURFACE_WGSL.into()),
        });
        let both = wgpu::ShaderStages::VERTEX | wgpu::ShaderStages::FRAGMENT;
        let entry = |binding, ty| wgpu::BindGroupLayoutEntry { binding, visibility: both, ty, count: None };
        let uniform = wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        };
        let storage = wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only: true },
            has_dynamic_offset: false,
            min_binding_size: None,
        };
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("surface"),
            entries: &[
                entry(0, uniform),
                entry(
                    1,
                    wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2Array,
                        multisampled: false,
                    },
                ),
                entry(2, uniform),
                entry(3, storage),
                entry(4, wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering)),
                entry(
                    5,
                    wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                ),
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("surface"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let target = |format| Some(wgpu::ColorTargetState { format, blend: None, write_mask: wgpu::ColorWrites::ALL });
        let (fs_entry, targets) = match output {
            SurfaceOutput::Reference => ("fs_main", vec![target(COLOUR_FORMAT), target(DISTANCE_FORMAT)]),
            // Composited in the shader, so only the nearest surface counts.
            SurfaceOutput::Display { format, .. } => ("fs_display", vec![target(format)]),
        };
        let pipeline = |deformed: bool| {
            let constants = [("DEFORMED", if deformed { 1.0 } else { 0.0 })];
            let options = wgpu::PipelineCompilationOptions { constants: &constants, ..Default::default() };
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("surface"),
            layout: Some(&pipeline_layout),
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some("vs_main"),
                compilation_options: options.clone(),
                buffers: &[Some(wgpu::VertexBufferLayout {
                    array_stride: (VERTEX_FLOATS * 4) as u64,
                    step_mode: wgpu::VertexStepMode::Vertex,
                    attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x2, 2 => Float32x3, 3 => Float32],
                })],
            },
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some(fs_entry),
                compilation_options: options,
                targets: &targets,
            }),
            primitive: wgpu::PrimitiveState { cull_mode: None, ..Default::default() },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Less),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: wgpu::MultisampleState::default(),
            multiview_mask: None,
            cache: None,
            })
        };
        let (rest, deformed) = (pipeline(false), pipeline(true));
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Operation(format!("{SURFACE_WGSL_PATH}: {e}")));
        }
        Ok(GpuSurfaceRenderer { rest, deformed, layout, output })
    }

    /// Textures for `width`×`height` views (reuse them across frames).
    pub fn target(&self, ctx: &GpuContext, width: u32, height: u32) -> Result<SurfaceTarget, GpuError> {
        if width == 0 || height == 0 {
            return Err(GpuError::Operation("an empty image".into()));
        }
        let max = ctx.limits.max_texture_dimension_2d;
        if width > max || height > max {
            return Err(GpuError::Operation(format!("{width}×{height} exceeds the adapter's {max}-pixel textures")));
        }
        let texture = |label, format, usage| {
            ctx.device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let out = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC;
        let depth = texture("surface depth", DEPTH_FORMAT, wgpu::TextureUsages::RENDER_ATTACHMENT);
        let (colour, distance, clear) = match self.output {
            SurfaceOutput::Reference => (
                texture("surface colour", COLOUR_FORMAT, out),
                Some(texture("surface distance", DISTANCE_FORMAT, out)),
                wgpu::Color::TRANSPARENT,
            ),
            SurfaceOutput::Display { format, background: [r, g, b] } => (
                texture("surface display", format, out | wgpu::TextureUsages::TEXTURE_BINDING),
                None,
                wgpu::Color { r, g, b, a: 1.0 },
            ),
        };
        Ok(SurfaceTarget { colour, distance, clear, depth: depth.create_view(&Default::default()), width, height })
    }

    /// Draws `camera`'s view of `sheet` into `target` (the camera's size must be the
    /// target's), deformed as `deformation` says ([`GpuDeformation::of_sheet`] of the
    /// bake's rest sheet). A relit view is not drawn here (the CPU reference draws it).
    pub fn draw(
        &self,
        ctx: &GpuContext,
        sheet: &GpuBakedSheet,
        deformation: &GpuDeformation,
        target: &SurfaceTarget,
        camera: &Camera,
    ) -> Result<(), GpuError> {
        if (camera.width, camera.height) != (target.width, target.height) {
            return Err(GpuError::Operation(format!(
                "a {}×{} camera drawn into a {}×{} target",
                camera.width, camera.height, target.width, target.height
            )));
        }
        let device = &ctx.device;
        let background = match self.output {
            SurfaceOutput::Display { background, .. } => background.map(|c| c as f32),
            SurfaceOutput::Reference => [0.0; 3],
        };
        let params = SurfaceParams {
            view_proj: view_projection(camera),
            background,
            eye: camera.position().to_array(),
            deformed: deformation.deformed,
            ..sheet.base
        };
        let uniform = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("surface params"),
            contents: bytemuck::bytes_of(&params),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("surface"),
            layout: &self.layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&sheet.texels) },
                wgpu::BindGroupEntry { binding: 2, resource: deformation.params.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 3, resource: deformation.nodes.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 4, resource: wgpu::BindingResource::Sampler(&sheet.sampler) },
                wgpu::BindGroupEntry { binding: 5, resource: wgpu::BindingResource::TextureView(&sheet.heights) },
            ],
        });
        let colour = target.colour.create_view(&Default::default());
        let distance = target.distance.as_ref().map(|d| d.create_view(&Default::default()));
        let clear = |view, colour| {
            Some(wgpu::RenderPassColorAttachment {
                view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations { load: wgpu::LoadOp::Clear(colour), store: wgpu::StoreOp::Store },
            })
        };
        let mut attachments = vec![clear(&colour, target.clear)];
        if let Some(d) = &distance {
            attachments.push(clear(d, wgpu::Color::TRANSPARENT));
        }
        let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("surface") });
        {
            let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("surface"),
                color_attachments: &attachments,
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &target.depth,
                    depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Store }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(if deformation.deformed == 1 { &self.deformed } else { &self.rest });
            pass.set_bind_group(0, &bind, &[]);
            pass.set_vertex_buffer(0, sheet.vertices.slice(..));
            pass.set_index_buffer(sheet.indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..sheet.index_count, 0, 0..1);
        }
        ctx.queue.submit([enc.finish()]);
        Ok(())
    }

    /// Draws and reads back one view (straight-alpha RGBA and the hit distance).
    pub fn render(
        &self,
        ctx: &GpuContext,
        sheet: &GpuBakedSheet,
        deformation: &GpuDeformation,
        camera: &Camera,
    ) -> Result<RenderedView, GpuError> {
        let target = self.target(ctx, camera.width, camera.height)?;
        self.draw(ctx, sheet, deformation, &target, camera)?;
        target.read(ctx)
    }
}

impl SurfaceTarget {
    /// Width and height in pixels.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Copies the last drawn colour (straight-alpha RGBA f32, rows unpadded) into
    /// `buffer` on the GPU and waits: what a window's blit reads. The width must be a
    /// multiple of 16 (wgpu's 256-byte row alignment).
    pub fn copy_colour(&self, ctx: &GpuContext, buffer: &wgpu::Buffer) -> Result<(), GpuError> {
        if self.colour.format() != COLOUR_FORMAT {
            return Err(GpuError::Operation("only a reference target's f32 colour is copied".into()));
        }
        let row = self.width * 16;
        if !row.is_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) {
            return Err(GpuError::Operation(format!("a {}-pixel row cannot be copied unpadded", self.width)));
        }
        let mut enc =
            ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("surface copy") });
        enc.copy_texture_to_buffer(
            self.colour.as_image_copy(),
            wgpu::TexelCopyBufferInfo {
                buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(row),
                    rows_per_image: Some(self.height),
                },
            },
            wgpu::Extent3d { width: self.width, height: self.height, depth_or_array_layers: 1 },
        );
        ctx.queue.submit([enc.finish()]);
        ctx.wait()
    }

    /// The colour texture (a display target's image, for a window to present).
    pub fn colour(&self) -> &wgpu::Texture {
        &self.colour
    }

    /// Reads the last drawn view of a reference target back (waits for the GPU).
    pub fn read(&self, ctx: &GpuContext) -> Result<RenderedView, GpuError> {
        let Some(distance) = &self.distance else {
            return Err(GpuError::Operation("a display target holds no straight-alpha view; read_rgba8 it".into()));
        };
        let rgba = bytemuck::pod_collect_to_vec(&read_texture(ctx, &self.colour, 16, self.width, self.height)?);
        let depth = bytemuck::pod_collect_to_vec(&read_texture(ctx, distance, 4, self.width, self.height)?);
        Ok(RenderedView {
            width: self.width,
            height: self.height,
            rgba,
            depth,
            density_samples: 0,
            colour_samples: 0,
            coarse_samples: 0,
        })
    }

    /// Reads the last drawn image of an 8-bit display target back (RGBA, rows unpadded;
    /// waits for the GPU).
    pub fn read_rgba8(&self, ctx: &GpuContext) -> Result<Vec<u8>, GpuError> {
        if self.colour.format().block_copy_size(None) != Some(4) || self.distance.is_some() {
            return Err(GpuError::Operation(format!("a {:?} target is not an 8-bit image", self.colour.format())));
        }
        read_texture(ctx, &self.colour, 4, self.width, self.height)
    }
}

/// Copies a texture of `texel_bytes` per pixel into a buffer (rows padded to wgpu's
/// 256-byte alignment) and returns its bytes, rows unpadded.
fn read_texture(
    ctx: &GpuContext,
    texture: &wgpu::Texture,
    texel_bytes: u32,
    w: u32,
    h: u32,
) -> Result<Vec<u8>, GpuError> {
    let row = w * texel_bytes;
    let padded = row.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
    let buf = ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("surface readback"),
        size: u64::from(padded) * u64::from(h),
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut enc =
        ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("surface readback") });
    enc.copy_texture_to_buffer(
        texture.as_image_copy(),
        wgpu::TexelCopyBufferInfo {
            buffer: &buf,
            layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(padded), rows_per_image: Some(h) },
        },
        wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
    );
    ctx.queue.submit([enc.finish()]);
    let bytes = read_bytes(ctx, &buf)?;
    let mut out = Vec::with_capacity((row * h) as usize);
    for r in 0..h as usize {
        let start = r * padded as usize;
        out.extend_from_slice(&bytes[start..start + row as usize]);
    }
    Ok(out)
}
