//! Rust mirrors of what the WGSL shaders in `shaders/` declare: the `#[repr(C)]` structs
//! the CPU writes into uniform buffers, and the constants both sides must agree on. A
//! test reads each shader with naga and checks every member offset, struct size and
//! constant against these (DESIGN §1), so a change on one side cannot silently break
//! the other.

use bytemuck::{Pod, Zeroable};
use wgpu::naga;

/// One file of a shader module written in several: its path from the workspace root and
/// its text.
#[derive(Debug, Clone, Copy)]
pub struct ShaderPart<'a> {
    /// Path relative to the workspace root, for error messages.
    pub path: &'a str,
    /// The file's WGSL.
    pub source: &'a str,
}

/// Declares the render kernel's parts once: [`RENDER_PARTS`] lists them and
/// [`RENDER_WGSL`] is their text joined at build time, in the same order.
macro_rules! render_kernel {
    ($($file:literal),+ $(,)?) => {
        /// The render kernel's files (`shaders/render/`), in the order they are joined.
        pub const RENDER_PARTS: &[ShaderPart<'static>] = &[$(ShaderPart {
            path: concat!("shaders/render/", $file),
            source: include_str!(concat!("../../../shaders/render/", $file)),
        }),+];
        /// The render kernel's WGSL: [`RENDER_PARTS`] joined into one module.
        pub const RENDER_WGSL: &str = concat!($(include_str!(concat!("../../../shaders/render/", $file))),+);
    };
}

render_kernel!("params.wgsl", "grid.wgsl", "field.wgsl", "deform.wgsl", "shading.wgsl", "march.wgsl");

/// Declares the surface shader's parts once: [`SURFACE_PARTS`] and [`SURFACE_WGSL`].
macro_rules! surface_shader {
    ($($file:literal),+ $(,)?) => {
        /// The surface shader's files (under `shaders/`), in the order they are joined:
        /// its own and the deformation and shading parts it shares with the render kernel.
        pub const SURFACE_PARTS: &[ShaderPart<'static>] = &[$(ShaderPart {
            path: concat!("shaders/", $file),
            source: include_str!(concat!("../../../shaders/", $file)),
        }),+];
        /// The surface shader's WGSL: [`SURFACE_PARTS`] joined into one module.
        pub const SURFACE_WGSL: &str = concat!($(include_str!(concat!("../../../shaders/", $file))),+);
    };
}

surface_shader!("surface/params.wgsl", "render/deform.wgsl", "render/shading.wgsl", "surface/sheet.wgsl");

/// What the surface shader is called in messages about the joined module.
pub const SURFACE_WGSL_PATH: &str = "shaders/surface/*.wgsl";

/// `SurfaceParams` of the surface shader (surface/params.wgsl): the camera, the texel
/// lattice, one uniform per view.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct SurfaceParams {
    /// World → clip, column-major.
    pub view_proj: [[f32; 4]; 4],
    /// Camera centre.
    pub eye: [f32; 3],
    /// Deformed (1) or at rest (0).
    pub deformed: u32,
    /// First texel node (s, t).
    pub grid_min: [f32; 2],
    /// Last texel node (s, t).
    pub grid_max: [f32; 2],
    /// Texel nodes along s.
    pub grid_nu: u32,
    /// Texel nodes along t.
    pub grid_nv: u32,
    /// Unused.
    pub _pad2: u32,
    /// Unused.
    pub _pad3: u32,
    /// The sheet normal (world).
    pub normal: [f32; 3],
    /// Floor of |d_c·n̂| in the opacity law.
    pub min_cos: f32,
    /// SH coefficients per channel.
    pub sh_coeffs: u32,
    /// A lit bake (1) or a radiance one (0).
    pub lit: u32,
    /// Layer 0's alpha holds the transmittance e^(−τ) (1, 8-bit texels) or τ (0).
    pub transmittance: u32,
    /// Unused.
    pub _pad1: u32,
    /// The lighting's SH2 coefficients (rgb, w unused).
    pub lighting: [[f32; 4]; 9],
    /// The sheet's s axis (world).
    pub s_axis: [f32; 3],
    /// Longest parallax step, metres.
    pub parallax_limit: f32,
    /// The sheet's t axis (world).
    pub t_axis: [f32; 3],
    /// Floor of |d_c·n̂| in the parallax step.
    pub parallax_min_cos: f32,
    /// What the display output composites the sheet over (RGB, the colours' encoding).
    pub background: [f32; 3],
    /// Unused.
    pub _pad5: f32,
    /// Per texel layer: what a sampled value is multiplied by (rgb; transmittance in
    /// layer 0's w).
    pub texel_scale: [[f32; 4]; 16],
    /// Per texel layer: what is then added.
    pub texel_offset: [[f32; 4]; 16],
}

/// What the render kernel is called in messages about the joined module.
pub const RENDER_WGSL_PATH: &str = "shaders/render/*.wgsl";

/// Parses and validates one WGSL file with naga; the error names `path`, the line and
/// the column (wgpu's own would name neither).
pub fn validate_wgsl(source: &str, path: &str) -> Result<naga::Module, String> {
    validate_parts(path, &[ShaderPart { path, source }])
}

/// Parses and validates the module joined from `parts` (called `name` in naga's report);
/// an error starts with the part file, its line and column, then gives naga's report.
pub fn validate_parts(name: &str, parts: &[ShaderPart<'_>]) -> Result<naga::Module, String> {
    let joined: String = parts.iter().map(|p| p.source).collect();
    // The first span the report shows (naga also keeps undefined spans, which it skips).
    let report = |span: Option<naga::Span>, text: String| {
        let loc = span.map(|s| s.location(&joined));
        match loc.and_then(|l| part_line(parts, l.line_number).map(|p| (p, l.line_position))) {
            Some(((path, line), col)) => format!("{path}:{line}:{col}: {text}"),
            None => text,
        }
    };
    let module = naga::front::wgsl::parse_str(&joined).map_err(|e| {
        report(e.labels().map(|(s, _)| s).find(naga::Span::is_defined), e.emit_to_string_with_path(&joined, name))
    })?;
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all())
        .validate(&module)
        .map_err(|e| {
            report(e.spans().map(|(s, _)| *s).find(naga::Span::is_defined), e.emit_to_string_with_path(&joined, name))
        })?;
    Ok(module)
}

/// The part and 1-based line within it of 1-based `line` of the joined module.
fn part_line<'a>(parts: &[ShaderPart<'a>], line: u32) -> Option<(&'a str, u32)> {
    let mut first = 1u32;
    for p in parts {
        let lines = p.source.lines().count() as u32;
        if line < first + lines {
            return Some((p.path, line - first + 1));
        }
        first += lines;
    }
    None
}

/// The window's blit shader (`shaders/blit.wgsl`).
pub const BLIT_WGSL: &str = include_str!("../../../shaders/blit.wgsl");
/// Path of [`BLIT_WGSL`] relative to the workspace root.
pub const BLIT_WGSL_PATH: &str = "shaders/blit.wgsl";

/// `BlitParams` of blit.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct BlitParams {
    /// Image width, height; surface width, height.
    pub size: [u32; 4],
    /// Background colour (rgb), unused.
    pub background: [f32; 4],
}

/// Widest MLP layer and hash encoding the shader holds per invocation.
pub const MAX_WIDTH: u32 = 64;
/// Density MLP output width (log-density + 15 geometry features).
pub const DENSITY_OUT: u32 = 16;
/// Degree-4 spherical-harmonic coefficients.
pub const SH_COEFFS: u32 = 16;
/// Pixels per workgroup of the render kernel.
pub const WORKGROUP_SIZE: u32 = 64;

/// `RenderParams` of the render kernel: the camera, the scene box, the sampling lattice
/// and the shapes of the model, one uniform per view (fields as in params.wgsl).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct RenderParams {
    /// Rows of the 3×4 camera-to-world matrix.
    pub c2w: [[f32; 4]; 3],
    /// Focal length along x, in pixels.
    pub fx: f32,
    /// Focal length along y, in pixels.
    pub fy: f32,
    /// Principal point x, in pixels.
    pub cx: f32,
    /// Principal point y, in pixels.
    pub cy: f32,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Hash-grid levels.
    pub grid_levels: u32,
    /// Features per hash-grid level.
    pub grid_features: u32,
    /// Scene box minimum corner.
    pub box_min: [f32; 3],
    /// Distance between lattice points along a ray.
    pub step: f32,
    /// Scene box maximum corner.
    pub box_max: [f32; 3],
    /// Lattice offset in steps: point k lies at t = (k + jitter) · step.
    pub jitter: f32,
    /// Origin of the unit cube the hash grid encodes.
    pub cube_origin: [f32; 3],
    /// Edge length of that cube.
    pub cube_size: f32,
    /// Occupancy cells along x, y, z.
    pub occupancy_cells: [u32; 3],
    /// Most samples per ray.
    pub max_samples: u32,
    /// Occupancy cell edge.
    pub cell_size: f32,
    /// Compositing weight below which a sample's colour is skipped.
    pub min_weight: f32,
    /// Transmittance below which a ray stops.
    pub min_transmittance: f32,
    /// Unused.
    pub _pad0: f32,
    /// Density MLP input width.
    pub density_in: u32,
    /// Density MLP hidden width.
    pub density_hidden: u32,
    /// Colour MLP hidden width.
    pub colour_hidden: u32,
    /// Colour MLP hidden layers.
    pub colour_layers: u32,
    /// Offset in floats of the density weights in the weight buffer.
    pub density_offset: u32,
    /// Offset in floats of the colour weights.
    pub colour_offset: u32,
    /// Offset in floats of a lit model's lighting (SH2 × rgb) in the weight buffer; 0 for
    /// a radiance model (nothing is reshaded).
    pub lighting_offset: u32,
    /// Unused.
    pub _pad2: u32,
    /// 1 in the first pass of a view, 0 in later ones.
    pub first_pass: u32,
    /// Walking work (lattice points plus in-plane iterations) a ray may do in one pass.
    pub walk_per_pass: u32,
    /// Samples a ray may take in one pass.
    pub samples_per_pass: u32,
    /// Ray jobs in the job buffer (0: one whole ray per pixel).
    pub job_count: u32,
    /// Offset in floats of the hierarchical query's light decoder in the weight buffer.
    pub coarse_offset: u32,
    /// Hash levels the decoder reads (0: the model has no decoder).
    pub coarse_levels: u32,
    /// The decoder's hidden width.
    pub coarse_hidden: u32,
    /// Lattice steps per coarse bin.
    pub coarse_factor: u32,
}

/// `NodeGrid` of the render kernel: where a bilinear field's nodes lie in the node buffer.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct NodeGrid {
    /// Nodes along s.
    pub nx: u32,
    /// Nodes along t.
    pub ny: u32,
    /// Index of the first node.
    pub first: u32,
    /// Unused.
    pub _pad: u32,
}

/// `GridLevel` of the render kernel: one hash-grid level as the level buffer holds it.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GridLevel {
    /// Cells per axis.
    pub resolution: u32,
    /// Index of the level's first entry in the feature table.
    pub first_entry: u32,
    /// Entries of the level.
    pub entries: u32,
    /// 1 where the level is indexed densely, 0 where it is hashed.
    pub dense: u32,
}

/// `DeformParams` of the render kernel: the sheet frame and how to read the rest offset
/// and the displacement in the node buffer, written when the deformation changes.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct DeformParams {
    /// Sheet-frame origin.
    pub origin: [f32; 3],
    /// Half-thickness of the fabric band along the normal.
    pub band: f32,
    /// World directions of s, t and the normal: the columns of a WGSL `mat3x3` (each
    /// padded to four floats).
    pub axes: [[f32; 4]; 3],
    /// Sheet width.
    pub sheet_width: f32,
    /// Sheet height.
    pub sheet_height: f32,
    /// Width of the band strip beyond each edge.
    pub edge_margin: f32,
    /// max(width, height).
    pub sheet_size: f32,
    /// 1 for a deformed scene, 0 for the static renderer.
    pub deformed: u32,
    /// 1 where a rest offset is present.
    pub has_rest: u32,
    /// 1 where the rest offset moves points in plane.
    pub rest_in_plane: u32,
    /// 1 where the rest offset or the displacement moves points in plane.
    pub any_in_plane: u32,
    /// The rest offset's nodes.
    pub rest_grid: NodeGrid,
    /// The displacement's nodes.
    pub u_grid: NodeGrid,
    /// Newton acceptance rate with the displacement.
    pub accept_rate: f32,
    /// In-plane solve tolerance (m).
    pub tolerance: f32,
    /// Largest residual of a resolved point (m).
    pub max_residual: f32,
    /// Newton acceptance rate of the rest offset alone.
    pub rest_accept_rate: f32,
}

/// Bit 31 of a ray's packed sample count: the ray is finished.
pub const RAY_DONE: u32 = 0x8000_0000;
/// vec4s of ray state (and of a ray's record after `resolve`) per ray.
pub const STATE_WORDS: u32 = 4;

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::offset_of;

    fn parse(src: &str, path: &str) -> naga::Module {
        validate_wgsl(src, path).unwrap_or_else(|e| panic!("{e}"))
    }

    /// The literal a WGSL constant is initialised with.
    fn constant(module: &naga::Module, name: &str) -> naga::Literal {
        let c = module
            .constants
            .iter()
            .find(|(_, c)| c.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("{RENDER_WGSL_PATH}: no constant {name}"))
            .1;
        match module.global_expressions[c.init] {
            naga::Expression::Literal(l) => l,
            ref e => panic!("{RENDER_WGSL_PATH}: {name} is {e:?}, not a literal"),
        }
    }

    fn const_u32(module: &naga::Module, name: &str) -> u32 {
        match constant(module, name) {
            naga::Literal::U32(v) => v,
            l => panic!("{RENDER_WGSL_PATH}: {name} is {l:?}, not a u32"),
        }
    }

    fn const_f32(module: &naga::Module, name: &str) -> f32 {
        match constant(module, name) {
            naga::Literal::F32(v) => v,
            l => panic!("{RENDER_WGSL_PATH}: {name} is {l:?}, not an f32"),
        }
    }

    /// Every shader in shaders/ parses and validates, and every file of shaders/render/
    /// is a part of the render kernel, which validates joined.
    #[test]
    fn every_wgsl_file_validates() {
        let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
        let wgsl_in = |dir: &str| -> Vec<std::path::PathBuf> {
            let mut files: Vec<_> = std::fs::read_dir(format!("{root}/{dir}"))
                .expect("shader folder")
                .map(|e| e.expect("entry").path())
                .filter(|p| p.extension().is_some_and(|e| e == "wgsl"))
                .collect();
            files.sort();
            files
        };
        let top = wgsl_in("shaders");
        assert!(!top.is_empty(), "no shaders/*.wgsl");
        for path in top {
            let src = std::fs::read_to_string(&path).expect("read");
            parse(&src, &path.display().to_string());
        }
        let surface = wgsl_in("shaders/surface");
        for path in &surface {
            let name = format!("shaders/surface/{}", path.file_name().expect("name").to_string_lossy());
            let part = SURFACE_PARTS.iter().find(|p| p.path == name).unwrap_or_else(|| panic!("{name} not joined"));
            assert_eq!(&std::fs::read_to_string(path).expect("read"), part.source, "{name}");
        }
        assert_eq!(SURFACE_WGSL, SURFACE_PARTS.iter().map(|p| p.source).collect::<String>());
        let module = validate_parts(SURFACE_WGSL_PATH, SURFACE_PARTS).unwrap_or_else(|e| panic!("{e}"));
        for entry in ["vs_main", "fs_main"] {
            assert!(module.entry_points.iter().any(|e| e.name == entry), "the surface shader has no {entry}");
        }
        let parts = wgsl_in("shaders/render");
        assert_eq!(parts.len(), RENDER_PARTS.len(), "shaders/render/ holds a file RENDER_PARTS does not join");
        for path in parts {
            let name = format!("shaders/render/{}", path.file_name().expect("name").to_string_lossy());
            let part = RENDER_PARTS.iter().find(|p| p.path == name).unwrap_or_else(|| panic!("{name} not joined"));
            assert_eq!(std::fs::read_to_string(&path).expect("read"), part.source, "{name}");
            assert!(
                part.source.ends_with('\n'),
                "{name} must end with a newline, or its last line joins the next file's first"
            );
        }
        assert_eq!(RENDER_WGSL, RENDER_PARTS.iter().map(|p| p.source).collect::<String>());
        validate_parts(RENDER_WGSL_PATH, RENDER_PARTS).unwrap_or_else(|e| panic!("{e}"));
    }

    /// An error in one part of a joined module names that part and the line within it.
    #[test]
    fn an_error_in_a_kernel_part_names_the_part_and_its_line() {
        let a = ShaderPart { path: "shaders/render/a.wgsl", source: "const A: u32 = 1u;\nconst B: u32 = 2u;\n" };
        for (bad, line) in
            [("\nfn f() -> u32 {\n    return 1.5;\n}\n", 3), ("fn g() -> u32 {\n    let x = A + B;\n}\n", 1)]
        {
            let b = ShaderPart { path: "shaders/render/b.wgsl", source: bad };
            let text = validate_parts("joined", &[a, b]).expect_err("an error");
            assert!(text.starts_with(&format!("shaders/render/b.wgsl:{line}:")), "{text:?}");
        }
        // The kernel's own parts: a type error planted in field.wgsl is reported there.
        let mut parts = RENDER_PARTS.to_vec();
        let field = parts.iter_mut().find(|p| p.path.ends_with("field.wgsl")).expect("field.wgsl");
        let broken = format!("{}fn broken() -> u32 {{\n    return 1.5;\n}}\n", field.source);
        let line = field.source.lines().count() + 2;
        field.source = &broken;
        let text = validate_parts(RENDER_WGSL_PATH, &parts).expect_err("an error");
        assert!(text.starts_with(&format!("shaders/render/field.wgsl:{line}:")), "{text}");
    }

    #[test]
    fn a_shader_error_names_the_file_and_line() {
        // A type error (caught while lowering) and a validation error (a missing return).
        for (bad, line) in
            [("fn f() -> u32 {\n    return 1.5;\n}\n", 2), ("\nfn g() -> u32 {\n    let x = 1u;\n}\n", 2)]
        {
            let text = validate_wgsl(bad, "shaders/bad.wgsl").expect_err("an error");
            assert!(text.contains(&format!("shaders/bad.wgsl:{line}")), "{text}");
        }
    }

    /// Checks a WGSL struct's size and its members' names, order and offsets against
    /// `rust` (name, offset) and the Rust size.
    fn check_struct(module: &naga::Module, name: &str, size: usize, rust: &[(&str, usize)]) {
        let (_, ty) = module
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("{name} in {RENDER_WGSL_PATH}"));
        let naga::TypeInner::Struct { members, span } = &ty.inner else { panic!("{name} is not a struct") };
        assert_eq!(*span as usize, size, "{name}: struct size");
        assert_eq!(members.len(), rust.len(), "{name}: member count");
        for (m, (member, off)) in members.iter().zip(rust) {
            assert_eq!(m.name.as_deref(), Some(*member), "{name}: member order");
            assert_eq!(m.offset as usize, *off, "{name}: offset of {member}");
        }
    }

    /// (member name, Rust offset) of each named field of a `#[repr(C)]` mirror.
    macro_rules! members {
        ($ty:ty; $($field:ident),+ $(,)?) => {
            [$((stringify!($field), offset_of!($ty, $field))),+]
        };
    }

    #[test]
    fn render_params_mirror_matches_the_wgsl_struct() {
        let module = parse(RENDER_WGSL, RENDER_WGSL_PATH);
        let rust = members!(RenderParams; c2w, fx, fy, cx, cy, width, height, grid_levels, grid_features,
            box_min, step, box_max, jitter, cube_origin, cube_size, occupancy_cells, max_samples,
            cell_size, min_weight, min_transmittance, _pad0, density_in, density_hidden, colour_hidden,
            colour_layers, density_offset, colour_offset, lighting_offset, _pad2, first_pass, walk_per_pass,
            samples_per_pass, job_count, coarse_offset, coarse_levels, coarse_hidden, coarse_factor);
        check_struct(&module, "RenderParams", std::mem::size_of::<RenderParams>(), &rust);
    }

    #[test]
    fn deform_params_mirror_matches_the_wgsl_struct() {
        let module = parse(RENDER_WGSL, RENDER_WGSL_PATH);
        let rust = members!(DeformParams; origin, band, axes, sheet_width, sheet_height, edge_margin,
            sheet_size, deformed, has_rest, rest_in_plane, any_in_plane, rest_grid, u_grid, accept_rate,
            tolerance, max_residual, rest_accept_rate);
        check_struct(&module, "DeformParams", std::mem::size_of::<DeformParams>(), &rust);
        let node_grid = members!(NodeGrid; nx, ny, first, _pad);
        check_struct(&module, "NodeGrid", std::mem::size_of::<NodeGrid>(), &node_grid);
    }

    #[test]
    fn surface_params_mirror_matches_the_wgsl_struct() {
        let module = parse(SURFACE_WGSL, SURFACE_WGSL_PATH);
        let rust = members!(SurfaceParams; view_proj, eye, deformed, grid_min, grid_max, grid_nu, grid_nv,
            _pad2, _pad3, normal, min_cos, sh_coeffs, lit, transmittance, _pad1, lighting, s_axis, parallax_limit, t_axis, parallax_min_cos, background, _pad5, texel_scale, texel_offset);
        check_struct(&module, "SurfaceParams", std::mem::size_of::<SurfaceParams>(), &rust);
        // The deformation's uniform is the render kernel's, joined from the same file.
        let deform = members!(DeformParams; origin, band, axes, sheet_width, sheet_height, edge_margin,
            sheet_size, deformed, has_rest, rest_in_plane, any_in_plane, rest_grid, u_grid, accept_rate,
            tolerance, max_residual, rest_accept_rate);
        check_struct(&module, "DeformParams", std::mem::size_of::<DeformParams>(), &deform);
    }

    #[test]
    fn grid_level_mirror_matches_the_wgsl_struct() {
        let module = parse(RENDER_WGSL, RENDER_WGSL_PATH);
        let rust = members!(GridLevel; resolution, first_entry, entries, dense);
        check_struct(&module, "GridLevel", std::mem::size_of::<GridLevel>(), &rust);
    }

    #[test]
    fn blit_params_mirror_matches_the_wgsl_struct() {
        let module = parse(BLIT_WGSL, BLIT_WGSL_PATH);
        let (_, ty) = module.types.iter().find(|(_, t)| t.name.as_deref() == Some("BlitParams")).expect("BlitParams");
        let naga::TypeInner::Struct { members, span } = &ty.inner else { panic!("BlitParams is not a struct") };
        assert_eq!(*span as usize, std::mem::size_of::<BlitParams>());
        let offsets: Vec<(Option<&str>, u32)> = members.iter().map(|m| (m.name.as_deref(), m.offset)).collect();
        assert_eq!(offsets, [(Some("size"), 0), (Some("background"), 16)]);
    }

    #[test]
    fn shader_constants_match_the_rust_side() {
        let module = parse(RENDER_WGSL, RENDER_WGSL_PATH);
        assert_eq!(const_u32(&module, "MAX_WIDTH"), MAX_WIDTH);
        assert_eq!(const_u32(&module, "DENSITY_OUT"), DENSITY_OUT);
        assert_eq!(DENSITY_OUT as usize, selvedge_core::field::DENSITY_OUT);
        assert_eq!(const_u32(&module, "SH_COEFFS"), SH_COEFFS);
        assert_eq!(SH_COEFFS as usize, selvedge_core::field::sh::SH_COEFFS);
        assert_eq!(const_u32(&module, "WORKGROUP_SIZE"), WORKGROUP_SIZE);
        assert_eq!(const_u32(&module, "RAY_DONE"), RAY_DONE);
        assert_eq!(const_u32(&module, "HASH_PRIME_1"), selvedge_core::field::HASH_PRIMES[1]);
        assert_eq!(const_u32(&module, "HASH_PRIME_2"), selvedge_core::field::HASH_PRIMES[2]);
        assert_eq!(const_u32(&module, "STATE_WORDS"), STATE_WORDS);
        assert_eq!(const_f32(&module, "KEY_WEIGHT"), selvedge_core::render::KEY_WEIGHT);
        assert_eq!(const_f32(&module, "CRITICAL_WEIGHT"), selvedge_core::hierarchical::CRITICAL_WEIGHT);
        assert_eq!(const_f32(&module, "MAX_LOG_DENSITY"), selvedge_core::field::MAX_LOG_DENSITY);
        assert_eq!(const_u32(&module, "MAX_SOLVE_ITERATIONS"), selvedge_core::deform::canonical_map::MAX_ITERATIONS);
        assert_eq!(const_u32(&module, "MAX_HALVINGS"), selvedge_core::deform::canonical_map::MAX_HALVINGS);
    }
}
