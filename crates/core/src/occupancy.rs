//! The occupancy grid (instant-ngp's density grid; the paper's gradient masking): a bit
//! grid of cubic cells over the scene box, refreshed from the field's density with decay.
//! Training and rendering only evaluate samples in occupied cells.

use glam::Vec3;
use selvedge_types::camera::Aabb;

/// Cap on a cell's density estimate, in multiples of the occupancy threshold density.
pub const OCCUPANCY_CAP: f32 = 10.0;

/// Cubic cells over the scene box with a decayed density estimate and occupancy bits.
#[derive(Debug, Clone, PartialEq)]
pub struct OccupancyGrid {
    aabb: Aabb,
    res: [u32; 3],
    cell: f32,
    /// Decayed density estimate per cell (x fastest).
    pub density: Vec<f32>,
    bits: Vec<u64>,
}

impl OccupancyGrid {
    /// A grid with `longest` cells along the box's longest edge, every cell occupied.
    pub fn new(aabb: Aabb, longest: u32) -> Self {
        let size = aabb.size();
        let cell = size.max_element() / longest.max(1) as f32;
        let res = [0, 1, 2].map(|a| ((size[a] / cell).ceil() as u32).clamp(1, longest.max(1)));
        let n = (res[0] * res[1] * res[2]) as usize;
        let mut g = OccupancyGrid { aabb, res, cell, density: vec![0.0; n], bits: vec![0; n.div_ceil(64)] };
        g.fill(true);
        g
    }

    /// Cells along each axis.
    pub fn resolution(&self) -> [u32; 3] {
        self.res
    }
    /// Edge length of a cell in world units.
    pub fn cell_size(&self) -> f32 {
        self.cell
    }
    /// The box the grid covers.
    pub fn aabb(&self) -> &Aabb {
        &self.aabb
    }
    /// Number of cells.
    pub fn len(&self) -> usize {
        self.density.len()
    }
    /// Whether the grid has no cells.
    pub fn is_empty(&self) -> bool {
        self.density.is_empty()
    }
    /// The occupancy bits (bit i%64 of word i/64 is cell i).
    pub fn bits(&self) -> &[u64] {
        &self.bits
    }

    /// Sets every cell's bit.
    pub fn fill(&mut self, occupied: bool) {
        let n = self.len();
        for (w, word) in self.bits.iter_mut().enumerate() {
            let valid = (n - w * 64).min(64);
            *word = if occupied {
                if valid == 64 {
                    u64::MAX
                } else {
                    (1u64 << valid) - 1
                }
            } else {
                0
            };
        }
    }

    /// Linear index of cell (x, y, z).
    #[inline(always)]
    pub fn index(&self, c: [u32; 3]) -> usize {
        (c[0] + self.res[0] * (c[1] + self.res[1] * c[2])) as usize
    }

    /// Cell coordinates of linear index `i`.
    pub fn coords(&self, i: usize) -> [u32; 3] {
        let i = i as u32;
        [i % self.res[0], (i / self.res[0]) % self.res[1], i / (self.res[0] * self.res[1])]
    }

    /// World position of the minimum corner of cell `c`.
    pub fn cell_min(&self, c: [u32; 3]) -> Vec3 {
        self.aabb.min + Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32) * self.cell
    }

    /// The cell containing world point `p`, or `None` outside the grid.
    #[inline(always)]
    pub fn cell_of(&self, p: Vec3) -> Option<[u32; 3]> {
        let q = (p - self.aabb.min) / self.cell;
        let mut c = [0u32; 3];
        for a in 0..3 {
            // Points on the far faces belong to the last cell.
            if !(q[a] >= 0.0 && q[a] <= self.res[a] as f32) {
                return None;
            }
            c[a] = (q[a] as u32).min(self.res[a] - 1);
        }
        Some(c)
    }

    /// Whether cell index `i` is occupied.
    #[inline(always)]
    pub fn is_occupied_index(&self, i: usize) -> bool {
        (self.bits[i >> 6] >> (i & 63)) & 1 == 1
    }

    /// Whether world point `p` lies in an occupied cell.
    #[inline(always)]
    pub fn is_occupied(&self, p: Vec3) -> bool {
        self.cell_of(p).is_some_and(|c| self.is_occupied_index(self.index(c)))
    }

    /// Number of occupied cells.
    pub fn occupied_count(&self) -> usize {
        self.bits.iter().map(|w| w.count_ones() as usize).sum()
    }

    /// Folds new density estimates into the chosen cells (`max(old · decay, new)`), then
    /// recomputes every bit: a cell is occupied when its density exceeds
    /// `min(threshold / step, mean density)` (opacity σ·Δt above `threshold`, or above the
    /// mean while the field is still nearly uniform early in training).
    ///
    /// Estimates are capped at [`OCCUPANCY_CAP`] times the threshold density: occupancy is
    /// a yes/no question, and an uncapped transient spike of the young field (σ of 10⁵ in
    /// free space is common in the first hundred steps) would otherwise take hundreds of
    /// decays to forget, keeping free space marked occupied for most of a short training.
    pub fn update(&mut self, cells: &[u32], new_density: &[f32], decay: f32, threshold: f32, step: f32) {
        let cap = OCCUPANCY_CAP * threshold / step;
        for (&c, &d) in cells.iter().zip(new_density) {
            let old = &mut self.density[c as usize];
            let d = if d.is_finite() { d.min(cap) } else { 0.0 };
            *old = (*old * decay).max(d);
        }
        let mean = self.density.iter().map(|d| *d as f64).sum::<f64>() / self.len().max(1) as f64;
        let thr = (threshold / step).min(mean as f32);
        self.bits.fill(0);
        for (i, d) in self.density.iter().enumerate() {
            if *d > thr {
                self.bits[i >> 6] |= 1u64 << (i & 63);
            }
        }
    }

    /// Rebuilds a grid from stored densities and bits (checkpoint loading).
    pub fn from_parts(aabb: Aabb, longest: u32, density: Vec<f32>, bits: Vec<u64>) -> Option<Self> {
        let mut g = Self::new(aabb, longest);
        if density.len() != g.density.len() || bits.len() != g.bits.len() {
            return None;
        }
        g.density = density;
        g.bits = bits;
        Some(g)
    }

    /// Distance along the ray from `t` to where it leaves cell `c` (always > 0 for a
    /// non-degenerate ray; axis-parallel components never limit the exit).
    #[inline(always)]
    pub fn exit_distance(&self, c: [u32; 3], origin: Vec3, inv_dir: Vec3) -> f32 {
        let lo = self.cell_min(c);
        let mut t_exit = f32::INFINITY;
        for a in 0..3 {
            let inv = inv_dir[a];
            if inv.is_finite() && inv != 0.0 {
                let bound = if inv > 0.0 { lo[a] + self.cell } else { lo[a] };
                t_exit = t_exit.min((bound - origin[a]) * inv);
            }
        }
        t_exit
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_are_cubic_and_cover_the_box() {
        let g = OccupancyGrid::new(Aabb::new(Vec3::ZERO, Vec3::new(2.0, 1.0, 0.5)), 16);
        assert_eq!(g.resolution(), [16, 8, 4]);
        assert_eq!(g.occupied_count(), 16 * 8 * 4);
        assert_eq!(g.cell_of(Vec3::new(2.0, 1.0, 0.5)), Some([15, 7, 3]));
        assert_eq!(g.cell_of(Vec3::new(-0.01, 0.5, 0.2)), None);
        assert_eq!(g.cell_of(Vec3::new(f32::NAN, 0.5, 0.2)), None);
        let i = g.index([3, 5, 2]);
        assert_eq!(g.coords(i), [3, 5, 2]);
    }

    #[test]
    fn update_decays_and_thresholds() {
        let mut g = OccupancyGrid::new(Aabb::new(Vec3::ZERO, Vec3::ONE), 4);
        let all: Vec<u32> = (0..64).collect();
        let mut d = vec![0.0f32; 64];
        d[5] = 100.0;
        g.update(&all, &d, 0.95, 0.01, 0.01);
        assert!(g.is_occupied_index(5));
        assert_eq!(g.occupied_count(), 1);
        // The cell keeps a decayed estimate when later samples see nothing there.
        g.update(&all, &vec![0.0; 64], 0.95, 0.01, 0.01);
        // Estimates are capped at OCCUPANCY_CAP × threshold / step = 10.
        assert!((g.density[5] - 9.5).abs() < 1e-4, "{}", g.density[5]);
        assert!(g.is_occupied_index(5));
        // Non-finite estimates count as empty.
        g.update(&[6], &[f32::NAN], 0.95, 0.01, 0.01);
        assert!(!g.is_occupied_index(6));
    }
}
