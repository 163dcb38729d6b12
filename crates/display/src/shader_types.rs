//! Rust mirrors of what the WGSL shaders in `shaders/` declare: the `#[repr(C)]` structs
//! the CPU writes into uniform buffers, and the constants both sides must agree on. A
//! test reads each shader with naga and checks every member offset, struct size and
//! constant against these (DESIGN §1), so a change on one side cannot silently break
//! the other.

use bytemuck::{Pod, Zeroable};
use wgpu::naga;

/// Parses and validates WGSL with naga; the error is naga's report naming `path`, the
/// line and the column (wgpu's own would name neither).
pub fn validate_wgsl(src: &str, path: &str) -> Result<naga::Module, String> {
    let module = naga::front::wgsl::parse_str(src).map_err(|e| e.emit_to_string_with_path(src, path))?;
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all())
        .validate(&module)
        .map_err(|e| e.emit_to_string_with_path(src, path))?;
    Ok(module)
}

/// The static renderer's WGSL source (`shaders/render.wgsl`).
pub const RENDER_WGSL: &str = include_str!("../../../shaders/render.wgsl");
/// Path of [`RENDER_WGSL`] relative to the workspace root, for error messages.
pub const RENDER_WGSL_PATH: &str = "shaders/render.wgsl";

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

/// `RenderParams` of render.wgsl: the camera, the scene box, the sampling lattice and
/// the shapes of the model, one uniform per frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct RenderParams {
    /// Rows of the 3×4 camera-to-world matrix.
    pub c2w: [[f32; 4]; 3],
    /// fx, fy, cx, cy in pixels.
    pub intrinsics: [f32; 4],
    /// Width, height, hash-grid levels, features per level.
    pub image: [u32; 4],
    /// Scene box minimum corner, and the sampling step.
    pub box_min: [f32; 4],
    /// Scene box maximum corner, and the lattice offset in steps.
    pub box_max: [f32; 4],
    /// Unit-cube origin and edge length.
    pub cube: [f32; 4],
    /// Occupancy cells along x, y, z, and the most samples per ray.
    pub occupancy: [u32; 4],
    /// Occupancy cell edge, minimum colour weight, minimum transmittance, unused.
    pub thresholds: [f32; 4],
    /// Density MLP input and hidden widths, colour hidden width, colour hidden layers.
    pub mlp: [u32; 4],
    /// Offsets in floats of the density and colour weights in the weight buffer.
    pub weight_offsets: [u32; 4],
    /// First pass (1) or a later one (0), walking work per pass, samples per pass, and
    /// the number of ray jobs (0: one whole ray per pixel); see render.wgsl's header.
    pub pass_info: [u32; 4],
}

/// `DeformParams` of render.wgsl: the sheet frame and how to read the rest offset and the
/// displacement in `field_nodes`, written when the deformation changes.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct DeformParams {
    /// Sheet-frame origin, band half-thickness.
    pub origin: [f32; 4],
    /// World directions of s, t and the normal.
    pub axes: [[f32; 4]; 3],
    /// Width, height, edge margin, size max(width, height).
    pub sheet: [f32; 4],
    /// Deformed (1) or static (0); rest offset present; rest offset moves in plane; rest
    /// offset or displacement moves in plane.
    pub flags: [u32; 4],
    /// Rest-offset nodes along s, t; first node; unused.
    pub rest_grid: [u32; 4],
    /// Displacement nodes along s, t; first node; unused.
    pub u_grid: [u32; 4],
    /// Newton acceptance rate, solve tolerance (m), largest resolved residual (m),
    /// acceptance rate of the rest offset alone.
    pub solve: [f32; 4],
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

    /// Every shader in shaders/ parses and validates; errors name the file and line.
    #[test]
    fn every_wgsl_file_validates() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shaders");
        let mut n = 0;
        for entry in std::fs::read_dir(dir).expect("shaders/") {
            let path = entry.expect("entry").path();
            if path.extension().is_some_and(|e| e == "wgsl") {
                let src = std::fs::read_to_string(&path).expect("read");
                parse(&src, &path.display().to_string());
                n += 1;
            }
        }
        assert!(n >= 1);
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

    #[test]
    fn render_params_mirror_matches_the_wgsl_struct() {
        let module = parse(RENDER_WGSL, RENDER_WGSL_PATH);
        let rust: [(&str, usize); 11] = [
            ("c2w", offset_of!(RenderParams, c2w)),
            ("intrinsics", offset_of!(RenderParams, intrinsics)),
            ("image", offset_of!(RenderParams, image)),
            ("box_min", offset_of!(RenderParams, box_min)),
            ("box_max", offset_of!(RenderParams, box_max)),
            ("cube", offset_of!(RenderParams, cube)),
            ("occupancy", offset_of!(RenderParams, occupancy)),
            ("thresholds", offset_of!(RenderParams, thresholds)),
            ("mlp", offset_of!(RenderParams, mlp)),
            ("weight_offsets", offset_of!(RenderParams, weight_offsets)),
            ("pass_info", offset_of!(RenderParams, pass_info)),
        ];
        check_struct(&module, "RenderParams", std::mem::size_of::<RenderParams>(), &rust);
    }

    #[test]
    fn deform_params_mirror_matches_the_wgsl_struct() {
        let module = parse(RENDER_WGSL, RENDER_WGSL_PATH);
        let rust: [(&str, usize); 7] = [
            ("origin", offset_of!(DeformParams, origin)),
            ("axes", offset_of!(DeformParams, axes)),
            ("sheet", offset_of!(DeformParams, sheet)),
            ("flags", offset_of!(DeformParams, flags)),
            ("rest_grid", offset_of!(DeformParams, rest_grid)),
            ("u_grid", offset_of!(DeformParams, u_grid)),
            ("solve", offset_of!(DeformParams, solve)),
        ];
        check_struct(&module, "DeformParams", std::mem::size_of::<DeformParams>(), &rust);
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
        assert_eq!(const_f32(&module, "MAX_LOG_DENSITY"), selvedge_core::field::MAX_LOG_DENSITY);
        assert_eq!(const_u32(&module, "MAX_SOLVE_ITERATIONS"), selvedge_core::deform::canonical_map::MAX_ITERATIONS);
        assert_eq!(const_u32(&module, "MAX_HALVINGS"), selvedge_core::deform::canonical_map::MAX_HALVINGS);
    }
}
