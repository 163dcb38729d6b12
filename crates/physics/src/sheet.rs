//! The fabric as the solver sees it: a rectangle in material coordinates (s, t) with a
//! material, a boundary condition per edge and the in-plane prestress of its rest state.

use selvedge_types::materials::MaterialLibrary;
use selvedge_types::scene::{BoundarySpec, EdgeCondition, SceneSpec};

use super::{Material, PhysicsError};

/// One of the sheet's four edges.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Edge {
    /// s = 0.
    SMin,
    /// s = W.
    SMax,
    /// t = 0.
    TMin,
    /// t = H.
    TMax,
}

impl Edge {
    /// All four, in scene.toml order.
    pub const ALL: [Edge; 4] = [Edge::SMin, Edge::SMax, Edge::TMin, Edge::TMax];

    /// The condition `boundary` gives this edge.
    pub fn condition(self, boundary: &BoundarySpec) -> EdgeCondition {
        match self {
            Edge::SMin => boundary.s_min,
            Edge::SMax => boundary.s_max,
            Edge::TMin => boundary.t_min,
            Edge::TMax => boundary.t_max,
        }
    }
}

/// In-plane stress resultants (N_ss, N_tt, N_st) of the rest state, N/m.
///
/// Uniform frame tension plus, for a hanging piece, the weight of the fabric below each
/// point: gravity's in-plane component g_a along an axis is carried by the edge it pulls
/// away from if that edge holds in-plane load (pinned or clamped), so the tension grows
/// linearly towards that edge, N = ρ_A |g_a| · (distance from the opposite edge), as in
/// a hanging chain. Fabric carries no compression: where gravity would push the sheet
/// onto its support the prestress is zero (the cloth goes slack).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prestress {
    uniform: [f64; 2],
    /// Per axis: slope (N/m per m) and the coordinate where the gravity part is zero.
    gravity: [(f64, f64); 2],
}

impl Prestress {
    /// No prestress.
    pub const NONE: Prestress = Prestress { uniform: [0.0; 2], gravity: [(0.0, 0.0); 2] };

    /// Uniform tension (N_ss, N_tt) only.
    pub fn uniform(tension: [f64; 2]) -> Self {
        Self { uniform: tension, gravity: [(0.0, 0.0); 2] }
    }

    /// (N_ss, N_tt, N_st) at (s, t).
    pub fn at(&self, s: f64, t: f64) -> [f64; 3] {
        let g = |axis: usize, x: f64| {
            let (k, x0) = self.gravity[axis];
            (k * (x - x0)).max(0.0)
        };
        [self.uniform[0] + g(0, s), self.uniform[1] + g(1, t), 0.0]
    }

    /// The largest tension anywhere on a `size` sheet (for choosing scales).
    pub fn max_tension(&self, size: [f64; 2]) -> f64 {
        let c = [self.at(0.0, 0.0), self.at(size[0], size[1])];
        c.iter().flat_map(|n| [n[0], n[1]]).fold(0.0, f64::max)
    }
}

/// A sheet ready to be meshed: extent, material, edges and prestress.
#[derive(Debug, Clone, PartialEq)]
pub struct Sheet {
    /// (W, H), metres.
    pub size: [f64; 2],
    /// Per-edge conditions.
    pub boundary: BoundarySpec,
    /// The material.
    pub material: Material,
    /// Rest-state in-plane stress.
    pub prestress: Prestress,
}

fn carries_in_plane(c: EdgeCondition) -> bool {
    matches!(c, EdgeCondition::Pinned | EdgeCondition::Clamped)
}

fn holds_transverse(c: EdgeCondition) -> bool {
    !matches!(c, EdgeCondition::Free)
}

impl Sheet {
    /// The sheet `scene` describes, its material resolved against `library`; errors name
    /// `origin` (the scene file) and the key.
    pub fn from_scene(scene: &SceneSpec, library: &MaterialLibrary, origin: &str) -> Result<Self, PhysicsError> {
        let values = library.resolve(&scene.material, origin).map_err(PhysicsError::Scene)?;
        let material = Material::new(values)?;
        let size = [scene.sheet.width_m, scene.sheet.height_m];
        let mut sheet = Sheet { size, boundary: scene.boundary, material, prestress: Prestress::NONE };
        if let Some(p) = &scene.prestress {
            if p.tension_n_m.iter().any(|&x| !(x.is_finite() && x >= 0.0)) {
                return Err(PhysicsError::Invalid {
                    origin: origin.to_string(),
                    key: "prestress.tension_n_m".into(),
                    message: format!(
                        "must be finite and >= 0: fabric carries no compression (found {:?})",
                        p.tension_n_m
                    ),
                });
            }
            let g = p.gravity_m_s2;
            let ga = [
                g[0] * scene.sheet.s_axis[0] + g[1] * scene.sheet.s_axis[1] + g[2] * scene.sheet.s_axis[2],
                g[0] * scene.sheet.t_axis[0] + g[1] * scene.sheet.t_axis[1] + g[2] * scene.sheet.t_axis[2],
            ];
            sheet.prestress = sheet.gravity_prestress(p.tension_n_m, ga);
        }
        Ok(sheet)
    }

    /// Prestress from uniform `tension` plus hanging under in-plane gravity `g_in`
    /// (components along s and t, m/s²); see [`Prestress`].
    pub fn gravity_prestress(&self, tension: [f64; 2], g_in: [f64; 2]) -> Prestress {
        let rho = self.material.areal_density();
        let edges = [(Edge::SMin, Edge::SMax), (Edge::TMin, Edge::TMax)];
        let mut gravity = [(0.0, 0.0); 2];
        for axis in 0..2 {
            let (lo, hi) = edges[axis];
            let g = g_in[axis];
            if g < 0.0 && carries_in_plane(hi.condition(&self.boundary)) {
                gravity[axis] = (rho * -g, 0.0);
            } else if g > 0.0 && carries_in_plane(lo.condition(&self.boundary)) {
                gravity[axis] = (-rho * g, self.size[axis]);
            }
        }
        Prestress { uniform: tension, gravity }
    }

    /// Whether the out-of-plane problem has no rigid motion: a clamped edge, two held
    /// edges, or one held edge with tension across it.
    pub fn transverse_is_held(&self) -> bool {
        let b = &self.boundary;
        if Edge::ALL.iter().any(|e| e.condition(b) == EdgeCondition::Clamped) {
            return true;
        }
        let held: Vec<Edge> = Edge::ALL.into_iter().filter(|e| holds_transverse(e.condition(b))).collect();
        match held.as_slice() {
            [] => false,
            [one] => {
                let n = [self.prestress.at(0.0, 0.0), self.prestress.at(self.size[0], self.size[1])];
                let axis = if matches!(one, Edge::SMin | Edge::SMax) { 0 } else { 1 };
                n.iter().any(|n| n[axis] > 0.0)
            }
            _ => true,
        }
    }

    /// Whether the in-plane problem has no rigid motion (a pinned or clamped edge).
    pub fn in_plane_is_held(&self) -> bool {
        Edge::ALL.iter().any(|e| carries_in_plane(e.condition(&self.boundary)))
    }

    /// The boundary as text, e.g. `s_min=free s_max=free t_min=free t_max=pinned`.
    pub fn boundary_summary(&self) -> String {
        let b = &self.boundary;
        format!("s_min={} s_max={} t_min={} t_max={}", b.s_min, b.s_max, b.t_min, b.t_max)
    }
}

/// What a boundary condition fixes of one Hermite field along an edge.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EdgeFix {
    /// Nothing.
    None,
    /// The value (so also its derivative along the edge).
    Value,
    /// The value and the slope across the edge (clamped).
    ValueAndSlope,
}

/// What `c` fixes of the transverse displacement u_n.
pub fn transverse_fix(c: EdgeCondition) -> EdgeFix {
    match c {
        EdgeCondition::Free => EdgeFix::None,
        EdgeCondition::Pinned | EdgeCondition::SimplySupported => EdgeFix::Value,
        EdgeCondition::Clamped => EdgeFix::ValueAndSlope,
    }
}

/// What `c` fixes of each in-plane displacement component (u_s, u_t).
pub fn in_plane_fix(c: EdgeCondition) -> EdgeFix {
    if carries_in_plane(c) {
        EdgeFix::Value
    } else {
        EdgeFix::None
    }
}
