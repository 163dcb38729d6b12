//! Element matrices of the Bogner–Fox–Schmit sheet and their assembly into the global
//! stiffness and mass matrices, with boundary conditions applied by eliminating the
//! fixed dofs.
//!
//! Transverse (u_n): bending energy ½∫ D [w_ss² + w_tt² + 2ν w_ss w_tt + 2(1−ν) w_st²]
//! plus the prestress (geometric) energy ½∫ N_ab w_a w_b, kinetic ½∫ ρ_A ẇ².
//! In-plane (u_s, u_t): plane-stress membrane energy ½∫ εᵀ C ε with
//! C = A [[1, ν, 0], [ν, 1, 0], [0, 0, (1−ν)/2]], A = E h / (1 − ν²).
//! All integrals use the 4×4 Gauss rule, exact for these polynomial integrands.

use super::mesh::{gauss4, hermite_1d, local_basis, SheetMesh, DOFS_PER_NODE};
use super::sheet::{in_plane_fix, transverse_fix, Edge, EdgeFix, Sheet};
use super::sparse::{SparseSym, TripletBuilder};

use std::collections::HashMap;

/// A 16 × 16 element matrix.
type Mat16 = [[f64; 16]; 16];

/// Maps the dofs of one Hermite field to equation numbers, fixed dofs removed.
#[derive(Debug, Clone)]
pub struct DofMap {
    eq: Vec<usize>,
    free: usize,
}

/// Marks a fixed dof.
const FIXED: usize = usize::MAX;

impl DofMap {
    /// Equations of a field on `mesh` with `fix(edge)` applied on each edge.
    pub fn new(mesh: &SheetMesh, fix: impl Fn(Edge) -> EdgeFix) -> Self {
        let [ni, nj] = mesh.nodes();
        let mut fixed = vec![false; mesh.node_count() * DOFS_PER_NODE];
        for edge in Edge::ALL {
            let f = fix(edge);
            if f == EdgeFix::None {
                continue;
            }
            // Dofs along the edge: the value and the derivative along it; clamped adds
            // the derivative across it and the cross derivative.
            let (along, nodes): (usize, Vec<(usize, usize)>) = match edge {
                Edge::SMin => (2, (0..nj).map(|j| (0, j)).collect()),
                Edge::SMax => (2, (0..nj).map(|j| (ni - 1, j)).collect()),
                Edge::TMin => (1, (0..ni).map(|i| (i, 0)).collect()),
                Edge::TMax => (1, (0..ni).map(|i| (i, nj - 1)).collect()),
            };
            for (i, j) in nodes {
                let base = mesh.node(i, j) * DOFS_PER_NODE;
                fixed[base] = true;
                fixed[base + along] = true;
                if f == EdgeFix::ValueAndSlope {
                    fixed[base + 1] = true;
                    fixed[base + 2] = true;
                    fixed[base + 3] = true;
                }
            }
        }
        let mut free = 0;
        let eq = fixed
            .iter()
            .map(|&f| {
                if f {
                    FIXED
                } else {
                    free += 1;
                    free - 1
                }
            })
            .collect();
        Self { eq, free }
    }

    /// Number of free dofs (equations).
    pub fn equations(&self) -> usize {
        self.free
    }

    /// Total dofs including fixed ones.
    pub fn dofs(&self) -> usize {
        self.eq.len()
    }

    /// Equation of dof `d`, `None` when fixed.
    #[inline]
    pub fn equation(&self, d: usize) -> Option<usize> {
        match self.eq.get(d) {
            Some(&e) if e != FIXED => Some(e),
            _ => None,
        }
    }

    /// Scatters an equation vector back to all dofs (fixed dofs are zero).
    pub fn expand(&self, x: &[f64]) -> Vec<f64> {
        self.eq.iter().map(|&e| if e == FIXED { 0.0 } else { x[e] }).collect()
    }

    /// Gathers all-dof values into an equation vector.
    pub fn restrict(&self, full: &[f64]) -> Vec<f64> {
        let mut x = vec![0.0; self.free];
        for (d, &e) in self.eq.iter().enumerate() {
            if e != FIXED {
                x[e] = full[d];
            }
        }
        x
    }
}

/// Precomputed 1-D Hermite functions at the Gauss points of one cell size.
struct GaussBasis {
    w: [f64; 4],
    /// [gauss point][derivative order][function]
    f: [[[f64; 4]; 3]; 4],
    x: [f64; 4],
}

impl GaussBasis {
    fn new(h: f64) -> Self {
        let (x, w) = gauss4();
        Self { w, f: std::array::from_fn(|g| hermite_1d(x[g], h)), x }
    }
}

/// Shape-function values and derivatives of the 16 element functions at a Gauss point.
struct ElementPoint {
    n: [f64; 16],
    ns: [f64; 16],
    nt: [f64; 16],
    nss: [f64; 16],
    ntt: [f64; 16],
    nst: [f64; 16],
    /// Quadrature weight × cell area.
    weight: f64,
    /// Local position inside the element, metres.
    at: [f64; 2],
}

fn element_points(h: [f64; 2]) -> Vec<ElementPoint> {
    let (bx, by) = (GaussBasis::new(h[0]), GaussBasis::new(h[1]));
    let mut pts = Vec::with_capacity(16);
    for gy in 0..4 {
        for gx in 0..4 {
            let mut p = ElementPoint {
                n: [0.0; 16],
                ns: [0.0; 16],
                nt: [0.0; 16],
                nss: [0.0; 16],
                ntt: [0.0; 16],
                nst: [0.0; 16],
                weight: bx.w[gx] * by.w[gy] * h[0] * h[1],
                at: [bx.x[gx] * h[0], by.x[gy] * h[1]],
            };
            let (fx, fy) = (&bx.f[gx], &by.f[gy]);
            for k in 0..16 {
                let (px, py) = local_basis(k);
                p.n[k] = fx[0][px] * fy[0][py];
                p.ns[k] = fx[1][px] * fy[0][py];
                p.nt[k] = fx[0][px] * fy[1][py];
                p.nss[k] = fx[2][px] * fy[0][py];
                p.ntt[k] = fx[0][px] * fy[2][py];
                p.nst[k] = fx[1][px] * fy[1][py];
            }
            pts.push(p);
        }
    }
    pts
}

/// Stiffness and mass of one field (or field pair) on the free dofs.
#[derive(Debug, Clone)]
pub struct System {
    /// Stiffness K.
    pub stiffness: SparseSym,
    /// Consistent mass M.
    pub mass: SparseSym,
}

/// Assembles the transverse (u_n) stiffness — bending plus prestress — and mass.
pub fn assemble_transverse(sheet: &Sheet, mesh: &SheetMesh, map: &DofMap) -> System {
    let d = sheet.material.bending_rigidity();
    let nu = sheet.material.poisson_ratio();
    let rho = sheet.material.areal_density();
    let n = map.equations();
    let (mut kt, mut mt) = (TripletBuilder::new(n), TripletBuilder::new(n));
    let mut ke = [[0.0f64; 16]; 16];
    // Bending and mass matrices depend only on the element's size: computed once per size.
    type Bending = (Vec<ElementPoint>, Box<Mat16>, Box<Mat16>);
    let mut cache: HashMap<(u64, u64), Bending> = HashMap::new();
    for ej in 0..mesh.cells[1] {
        for ei in 0..mesh.cells[0] {
            let (origin, h) = mesh.element(ei, ej);
            let (pts, kb, me) = cache.entry((h[0].to_bits(), h[1].to_bits())).or_insert_with(|| {
                let pts = element_points(h);
                let mut kb = Box::new([[0.0f64; 16]; 16]);
                let mut me = Box::new([[0.0f64; 16]; 16]);
                for p in &pts {
                    for i in 0..16 {
                        for j in 0..16 {
                            kb[i][j] += p.weight
                                * d
                                * (p.nss[i] * p.nss[j]
                                    + p.ntt[i] * p.ntt[j]
                                    + nu * (p.nss[i] * p.ntt[j] + p.ntt[i] * p.nss[j])
                                    + 2.0 * (1.0 - nu) * p.nst[i] * p.nst[j]);
                            me[i][j] += p.weight * rho * p.n[i] * p.n[j];
                        }
                    }
                }
                (pts, kb, me)
            });
            ke.clone_from(kb);
            for p in pts.iter() {
                let [nss, ntt, nst] = sheet.prestress.at(origin[0] + p.at[0], origin[1] + p.at[1]);
                if nss == 0.0 && ntt == 0.0 && nst == 0.0 {
                    continue;
                }
                for i in 0..16 {
                    for j in 0..16 {
                        ke[i][j] += p.weight
                            * (nss * p.ns[i] * p.ns[j]
                                + ntt * p.nt[i] * p.nt[j]
                                + nst * (p.ns[i] * p.nt[j] + p.nt[i] * p.ns[j]));
                    }
                }
            }
            scatter(mesh, map, ei, ej, &ke, me, &mut kt, &mut mt);
        }
    }
    System { stiffness: kt.build(), mass: mt.build() }
}

#[allow(clippy::too_many_arguments)]
fn scatter(
    mesh: &SheetMesh,
    map: &DofMap,
    ei: usize,
    ej: usize,
    ke: &[[f64; 16]; 16],
    me: &[[f64; 16]; 16],
    kt: &mut TripletBuilder,
    mt: &mut TripletBuilder,
) {
    let eqs: [Option<usize>; 16] = std::array::from_fn(|k| map.equation(mesh.element_dof(ei, ej, k)));
    for i in 0..16 {
        let Some(r) = eqs[i] else { continue };
        for j in 0..16 {
            let Some(c) = eqs[j] else { continue };
            kt.add(r, c, ke[i][j]);
            mt.add(r, c, me[i][j]);
        }
    }
}

/// Equation maps of the in-plane pair (u_s, u_t): both use the same edge fixes.
pub fn in_plane_map(sheet: &Sheet, mesh: &SheetMesh) -> DofMap {
    DofMap::new(mesh, |e| in_plane_fix(e.condition(&sheet.boundary)))
}

/// Equation map of u_n.
pub fn transverse_map(sheet: &Sheet, mesh: &SheetMesh) -> DofMap {
    DofMap::new(mesh, |e| transverse_fix(e.condition(&sheet.boundary)))
}

/// Assembles the in-plane membrane stiffness and mass; unknowns are u_s's equations
/// followed by u_t's (both numbered by `map`).
pub fn assemble_in_plane(sheet: &Sheet, mesh: &SheetMesh, map: &DofMap) -> System {
    let a = sheet.material.membrane_stiffness();
    let nu = sheet.material.poisson_ratio();
    let rho = sheet.material.areal_density();
    let g = 0.5 * (1.0 - nu);
    let n1 = map.equations();
    let (mut kt, mut mt) = (TripletBuilder::new(2 * n1), TripletBuilder::new(2 * n1));
    type Membrane = (Box<[[Mat16; 2]; 2]>, Box<Mat16>);
    let mut cache: HashMap<(u64, u64), Membrane> = HashMap::new();
    for ej in 0..mesh.cells[1] {
        for ei in 0..mesh.cells[0] {
            let (_, h) = mesh.element(ei, ej);
            let (ke, me) = cache.entry((h[0].to_bits(), h[1].to_bits())).or_insert_with(|| {
                let mut ke = Box::new([[[[0.0f64; 16]; 16]; 2]; 2]);
                let mut me = Box::new([[0.0f64; 16]; 16]);
                for p in &element_points(h) {
                    for i in 0..16 {
                        for j in 0..16 {
                            let w = p.weight * a;
                            ke[0][0][i][j] += w * (p.ns[i] * p.ns[j] + g * p.nt[i] * p.nt[j]);
                            ke[1][1][i][j] += w * (p.nt[i] * p.nt[j] + g * p.ns[i] * p.ns[j]);
                            ke[0][1][i][j] += w * (nu * p.ns[i] * p.nt[j] + g * p.nt[i] * p.ns[j]);
                            ke[1][0][i][j] += w * (nu * p.nt[i] * p.ns[j] + g * p.ns[i] * p.nt[j]);
                            me[i][j] += p.weight * rho * p.n[i] * p.n[j];
                        }
                    }
                }
                (ke, me)
            });
            let eqs: [Option<usize>; 16] = std::array::from_fn(|k| map.equation(mesh.element_dof(ei, ej, k)));
            for ci in 0..2 {
                for i in 0..16 {
                    let Some(r) = eqs[i] else { continue };
                    for cj in 0..2 {
                        for j in 0..16 {
                            let Some(c) = eqs[j] else { continue };
                            kt.add(r + ci * n1, c + cj * n1, ke[ci][cj][i][j]);
                            if ci == cj {
                                mt.add(r + ci * n1, c + cj * n1, me[i][j]);
                            }
                        }
                    }
                }
            }
        }
    }
    System { stiffness: kt.build(), mass: mt.build() }
}
