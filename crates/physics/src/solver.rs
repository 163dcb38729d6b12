//! The static sheet solver: K u = f on the Bogner–Fox–Schmit mesh, by sparse Cholesky.
//! Linear theory decouples the transverse problem (bending + prestress, u_n) from the
//! in-plane membrane problem (u_s, u_t); each is factored once and reused.

use std::sync::OnceLock;

use selvedge_types::scene::DisplacementField;

use super::assembly::{assemble_in_plane, assemble_transverse, in_plane_map, transverse_map, DofMap, System};
use super::loads::LoadCase;
use super::mesh::{SheetMesh, DOFS_PER_NODE};
use super::sparse::Factor;
use super::{PhysicsError, Sheet};

/// Elements along the sheet's longer side when no mesh size is given.
pub const DEFAULT_MESH: usize = 48;

/// The mesh a static solve of `sheet` under `load` uses: `n` elements along the longer
/// side, graded around every concentrated force down to half the bending length
/// ℓ = √(D / N_max) (a quarter cell for a plate without prestress) or half the contact
/// radius, whichever is smaller, so the dent under a touch is resolved.
pub fn mesh_for_load(sheet: &Sheet, n: usize, load: &LoadCase) -> SheetMesh {
    let base = SheetMesh::with_long_side(n, sheet.size);
    let h = base.spacing()[0].min(base.spacing()[1]);
    let tension = sheet.prestress.max_tension(sheet.size);
    let bending_length =
        if tension > 0.0 { (sheet.material.bending_rigidity() / tension).sqrt() } else { f64::INFINITY };
    let mut focus = Vec::new();
    let mut h_min = 0.25 * h;
    for p in &load.points {
        let finite = p.at.iter().chain(&p.force).all(|x| x.is_finite());
        if !finite || p.force == [0.0; 3] {
            continue;
        }
        let r = if p.radius.is_finite() { p.radius.max(0.0) } else { 0.0 };
        if r >= h {
            continue;
        }
        focus.push(p.at);
        h_min = h_min.min(0.5 * bending_length);
        if r > 0.0 {
            h_min = h_min.min(0.5 * r).max(0.25 * r.min(h));
        }
    }
    if focus.is_empty() {
        base
    } else {
        SheetMesh::graded(&base, &focus, h_min)
    }
}

/// A static solve with what a report of it needs.
#[derive(Debug, Clone)]
pub struct StaticSolution {
    /// The displacement (already multiplied by `load_scale`).
    pub displacement: SheetDisplacement,
    /// Largest |u_n|, metres.
    pub max_abs_u_n_m: f64,
    /// Where, material coordinates (s, t), metres.
    pub at_m: [f64; 2],
    /// Factor the loads were scaled by (1 unless a depth was asked for).
    pub load_scale: f64,
    /// Free unknowns of the discretisation.
    pub equations: usize,
    /// Elements (s, t) of the mesh the solve used.
    pub mesh_cells: [usize; 2],
}

/// Solves `sheet` under `load` on `n` elements along the longer side, graded around the
/// point forces ([`mesh_for_load`]). With `depth_m`, every load is scaled so that the
/// largest |u_n| is that many metres (linear theory: "press it 6 cm deep").
pub fn solve_static(
    sheet: Sheet,
    n: usize,
    load: &LoadCase,
    depth_m: Option<f64>,
) -> Result<StaticSolution, PhysicsError> {
    let mesh = mesh_for_load(&sheet, n, load);
    let solver = SheetSolver::new(sheet, mesh)?;
    let mut displacement = solver.solve(load)?;
    let points: Vec<[f64; 2]> = load.points.iter().map(|p| p.at).collect();
    let (mut max, at) = displacement.max_abs_normal(&points);
    let mut load_scale = 1.0;
    if let Some(depth) = depth_m {
        if !(depth.is_finite() && depth > 0.0) {
            return Err(PhysicsError::Unsupported(format!("a press depth must be positive (found {depth} m)")));
        }
        if max == 0.0 {
            return Err(PhysicsError::Unsupported(
                "the load does not move the sheet out of its plane, so it cannot be scaled to a depth".into(),
            ));
        }
        load_scale = depth / max;
        displacement = displacement.scaled(load_scale);
        max = depth;
    }
    Ok(StaticSolution {
        displacement,
        max_abs_u_n_m: max,
        at_m: at,
        load_scale,
        equations: solver.equations(),
        mesh_cells: solver.mesh().cells,
    })
}

/// Static and modal analysis of one sheet on one mesh.
#[derive(Debug)]
pub struct SheetSolver {
    sheet: Sheet,
    mesh: SheetMesh,
    transverse_map: DofMap,
    transverse: System,
    transverse_factor: OnceLock<Result<Factor, String>>,
    in_plane_map: DofMap,
    in_plane: OnceLock<(System, Result<Factor, String>)>,
}

/// A displacement on the mesh: Hermite nodal values of u_s, u_t and u_n.
#[derive(Debug, Clone, PartialEq)]
pub struct SheetDisplacement {
    mesh: SheetMesh,
    components: [Vec<f64>; 3],
}

impl SheetSolver {
    /// Assembles the transverse system of `sheet` on `mesh` (the in-plane one is
    /// assembled on first use).
    pub fn new(sheet: Sheet, mesh: SheetMesh) -> Result<Self, PhysicsError> {
        if !(mesh.size[0] > 0.0 && mesh.size[1] > 0.0) {
            return Err(PhysicsError::Numerical(format!("mesh size {:?} must be positive", mesh.size)));
        }
        let tmap = transverse_map(&sheet, &mesh);
        let transverse = assemble_transverse(&sheet, &mesh, &tmap);
        let pmap = in_plane_map(&sheet, &mesh);
        Ok(Self {
            sheet,
            mesh,
            transverse_map: tmap,
            transverse,
            transverse_factor: OnceLock::new(),
            in_plane_map: pmap,
            in_plane: OnceLock::new(),
        })
    }

    /// The sheet.
    pub fn sheet(&self) -> &Sheet {
        &self.sheet
    }

    /// The mesh.
    pub fn mesh(&self) -> &SheetMesh {
        &self.mesh
    }

    /// Free transverse equations.
    pub fn transverse_equations(&self) -> usize {
        self.transverse_map.equations()
    }

    /// Free equations of the whole problem (transverse + both in-plane components).
    pub fn equations(&self) -> usize {
        self.transverse_map.equations() + 2 * self.in_plane_map.equations()
    }

    /// The transverse stiffness and mass (free dofs only).
    pub fn transverse_system(&self) -> &System {
        &self.transverse
    }

    /// The transverse equation map.
    pub fn transverse_dofs(&self) -> &DofMap {
        &self.transverse_map
    }

    fn transverse_factor(&self) -> Result<&Factor, PhysicsError> {
        if !self.sheet.transverse_is_held() {
            return Err(PhysicsError::Unsupported(format!(
                "the sheet can move freely out of its plane ({}): a static solve needs a clamped edge, \
                 two pinned/simply-supported edges, or one with tension across it",
                self.sheet.boundary_summary()
            )));
        }
        self.transverse_factor
            .get_or_init(|| self.transverse.stiffness.factor().map_err(|e| e.to_string()))
            .as_ref()
            .map_err(|e| PhysicsError::Numerical(e.clone()))
    }

    fn in_plane(&self) -> Result<(&System, &Factor), PhysicsError> {
        if !self.sheet.in_plane_is_held() {
            return Err(PhysicsError::Unsupported(format!(
                "the load pushes in the sheet's plane but no edge holds in-plane motion ({}): pin or clamp an edge",
                self.sheet.boundary_summary()
            )));
        }
        let (sys, f) = self.in_plane.get_or_init(|| {
            let sys = assemble_in_plane(&self.sheet, &self.mesh, &self.in_plane_map);
            let f = sys.stiffness.factor().map_err(|e| e.to_string());
            (sys, f)
        });
        Ok((sys, f.as_ref().map_err(|e| PhysicsError::Numerical(e.clone()))?))
    }

    /// Solves K x = b for the transverse system, b and x over every transverse dof of the
    /// mesh (fixed dofs of b are ignored and come back zero). K is symmetric, so this is
    /// also the adjoint solve that carries dL/du back to dL/df: one solve with the
    /// factor for any number of load parameters.
    pub fn solve_transverse(&self, rhs: &[f64]) -> Result<Vec<f64>, PhysicsError> {
        let n = self.mesh.node_count() * DOFS_PER_NODE;
        if rhs.len() != n {
            return Err(PhysicsError::Unsupported(format!(
                "a transverse right-hand side has {n} entries on this mesh (found {})",
                rhs.len()
            )));
        }
        let mut x = self.transverse_map.restrict(rhs);
        if x.iter().any(|&v| v != 0.0) {
            self.transverse_factor()?.solve_in_place(&mut x);
        }
        Ok(self.transverse_map.expand(&x))
    }

    /// The static displacement under `load`.
    pub fn solve(&self, load: &LoadCase) -> Result<SheetDisplacement, PhysicsError> {
        let vectors = load.vectors(&self.mesh, self.sheet.material.areal_density());
        let [fs, ft, fnn] = &vectors.components;
        let mut u_n = self.transverse_map.restrict(fnn);
        if u_n.iter().any(|&x| x != 0.0) {
            self.transverse_factor()?.solve_in_place(&mut u_n);
        }
        let u_n = self.transverse_map.expand(&u_n);
        let (u_s, u_t) = if vectors.has_in_plane() {
            let (_, factor) = self.in_plane()?;
            let n1 = self.in_plane_map.equations();
            let mut rhs = self.in_plane_map.restrict(fs);
            rhs.extend(self.in_plane_map.restrict(ft));
            factor.solve_in_place(&mut rhs);
            (self.in_plane_map.expand(&rhs[..n1]), self.in_plane_map.expand(&rhs[n1..]))
        } else {
            let z = vec![0.0; self.mesh.node_count() * DOFS_PER_NODE];
            (z.clone(), z)
        };
        let d = SheetDisplacement { mesh: self.mesh.clone(), components: [u_s, u_t, u_n] };
        if d.components.iter().flatten().any(|x| !x.is_finite()) {
            return Err(PhysicsError::Numerical("the solution is not finite (degenerate material values?)".into()));
        }
        Ok(d)
    }
}

impl SheetDisplacement {
    /// A displacement given by its Hermite nodal values (per node: value, ∂/∂s, ∂/∂t,
    /// ∂²/∂s∂t) of u_s, u_t and u_n on `mesh`, e.g. a learned model sampled at the nodes.
    pub fn from_nodal(mesh: SheetMesh, components: [Vec<f64>; 3]) -> Result<Self, PhysicsError> {
        let n = mesh.node_count() * DOFS_PER_NODE;
        if let Some((c, v)) = components.iter().enumerate().find(|(_, v)| v.len() != n) {
            return Err(PhysicsError::Unsupported(format!(
                "nodal displacement component {c} has {} values, the mesh needs {n}",
                v.len()
            )));
        }
        if components.iter().flatten().any(|x| !x.is_finite()) {
            return Err(PhysicsError::Numerical("a nodal displacement value is not finite".into()));
        }
        Ok(SheetDisplacement { mesh, components })
    }

    /// The sum of two displacements on the same mesh (linear theory: the response to the
    /// sum of their loads).
    pub fn plus(&self, other: &SheetDisplacement) -> Result<SheetDisplacement, PhysicsError> {
        if self.mesh != other.mesh {
            return Err(PhysicsError::Unsupported("adding displacements on different meshes".into()));
        }
        let components =
            std::array::from_fn(|c| self.components[c].iter().zip(&other.components[c]).map(|(a, b)| a + b).collect());
        Ok(SheetDisplacement { mesh: self.mesh.clone(), components })
    }

    /// The mesh.
    pub fn mesh(&self) -> &SheetMesh {
        &self.mesh
    }

    /// Hermite nodal values of component `c` (0 = u_s, 1 = u_t, 2 = u_n).
    pub fn component(&self, c: usize) -> &[f64] {
        &self.components[c]
    }

    /// The displacement under `k` times the load (linear theory).
    pub fn scaled(&self, k: f64) -> SheetDisplacement {
        SheetDisplacement {
            mesh: self.mesh.clone(),
            components: self.components.clone().map(|c| c.into_iter().map(|x| x * k).collect()),
        }
    }

    /// (u_s, u_t, u_n) at (s, t).
    pub fn sample(&self, s: f64, t: f64) -> [f64; 3] {
        std::array::from_fn(|c| self.mesh.evaluate(&self.components[c], s, t).value)
    }

    /// Sampled on a regular grid of `nodes` = (nx, ny) nodes (DESIGN §8 CSV layout).
    pub fn to_field(&self, nodes: [usize; 2]) -> Result<DisplacementField, PhysicsError> {
        let [w, h] = self.mesh.size;
        let (nx, ny) = (nodes[0].max(2), nodes[1].max(2));
        DisplacementField::from_fn(nx, ny, w, h, |s, t| self.sample(s, t)).map_err(PhysicsError::Scene)
    }

    /// Largest |u_n| and where: the best node, refined by sampling the cubic field in the
    /// elements around it and at `extra` candidate points (e.g. where loads act).
    pub fn max_abs_normal(&self, extra: &[[f64; 2]]) -> (f64, [f64; 2]) {
        let [ni, nj] = self.mesh.nodes();
        let un = &self.components[2];
        let mut best = (0.0f64, [0.0, 0.0]);
        for j in 0..nj {
            for i in 0..ni {
                let v = un[self.mesh.node(i, j) * DOFS_PER_NODE].abs();
                if v > best.0 {
                    best = (v, self.mesh.node_position(i, j));
                }
            }
        }
        let h = self.mesh.spacing();
        let mut candidates: Vec<[f64; 2]> = extra.to_vec();
        let c = best.1;
        let steps = 16;
        for b in -steps..=steps {
            for a in -steps..=steps {
                candidates.push([c[0] + a as f64 * h[0] / steps as f64, c[1] + b as f64 * h[1] / steps as f64]);
            }
        }
        for p in candidates {
            if !(0.0..=self.mesh.size[0]).contains(&p[0]) || !(0.0..=self.mesh.size[1]).contains(&p[1]) {
                continue;
            }
            let v = self.mesh.evaluate(un, p[0], p[1]).value.abs();
            if v > best.0 {
                best = (v, p);
            }
        }
        best
    }
}
