//! Lookups finer than the output: the bake keeps its per-texel state (lookups, sums, the
//! direct pass's points) on a grid `factor` times finer than the light maps it writes, over
//! the same charts, and adds each block of `factor × factor` cells back into one output
//! texel at the end.
//!
//! Why: a fragment sends on the light of its texel's lookup, the texel's mean. Where a
//! texel straddles a crease, a gap or the mouth of a bore, a receiver that sees only the
//! dark part of it gets the mean, lit part included: light leaks a texel deep into gaps and
//! corners. On the 2CylinderEngine sample at 12-unit texels (thousands of charts of one to
//! three texels, lifters in their bores) that bias was about 7 % and invisible to the
//! replicates, which share the lookups. Halving the cells' side halves how far light leaks.
//!
//! The output stays exact: a texel's fragments are the union of its cells' fragments, so the
//! sum of the cells' sums is what a bake at the output's resolution would have accumulated
//! from the same fragments, only with better lookups. Cells cost memory and resolve time
//! (4× the per-texel state at factor 2), not fragments: the raster and the exchange, which
//! dominate a direction, do the same work. The direct pass stays on the texels
//! ([`Detail::broadcast`]).

use std::borrow::Cow;

use crate::scene::Scene;

/// How per-texel state on the lookups' grid maps onto the output's texels.
pub struct Detail {
    /// Cells per texel side (1: the lookups are the output's texels).
    pub factor: u32,
    /// The output's light maps (width, height), in order.
    pub maps: Vec<(usize, usize)>,
    /// Per output texel, over all maps in order: covered by the charts.
    pub covered: Vec<bool>,
}

impl Detail {
    /// `coverage`: the output maps' masks, one per `scene.lightmaps` entry.
    pub fn new(scene: &Scene, coverage: &[Vec<bool>], factor: u32) -> Self {
        Self {
            factor: factor.max(1),
            maps: scene
                .lightmaps
                .iter()
                .map(|l| (l.width as usize, l.height as usize))
                .collect(),
            covered: coverage.iter().flatten().copied().collect(),
        }
    }

    /// The scene with every light map `factor` times finer on the same UVs (light-map UVs
    /// span the map, so the charts and their gutters scale along).
    pub fn refine<'a>(&self, scene: &'a Scene) -> Cow<'a, Scene> {
        if self.factor == 1 {
            return Cow::Borrowed(scene);
        }
        let mut fine = scene.clone();
        for lm in &mut fine.lightmaps {
            lm.width *= self.factor;
            lm.height *= self.factor;
        }
        Cow::Owned(fine)
    }

    /// The lookups' maps (width, height), in order: the output's, `factor` times finer.
    pub fn cell_maps(&self) -> Vec<(usize, usize)> {
        let n = self.factor as usize;
        self.maps.iter().map(|&(w, h)| (w * n, h * n)).collect()
    }

    /// Per output texel, the sums of its cells (Σ radiance rgb, Σ count): what the output's
    /// grid would have accumulated from the same fragments.
    pub fn sums<'a>(&self, cells: &'a [[f64; 4]]) -> Cow<'a, [[f64; 4]]> {
        if self.factor == 1 {
            return Cow::Borrowed(cells);
        }
        let mut out = Vec::with_capacity(self.covered.len());
        self.for_each_block(|block| {
            let mut sum = [0.0f64; 4];
            for cell in block {
                for k in 0..4 {
                    sum[k] += cells[cell][k];
                }
            }
            out.push(sum);
        });
        Cow::Owned(out)
    }

    /// Per cell, the value of its texel: the direct pass runs on the output's texels, whose
    /// points the shadow maps are sized for (cells' points sit nearer contact edges, where
    /// a shadow map's bias lets light under a block: on the Cornell box that raised the
    /// chart-border texels' error from 1.5 % to 2.1 %), and the cells' lookups add it.
    pub fn broadcast(&self, texels: &[[f32; 4]]) -> Vec<[f32; 4]> {
        if self.factor == 1 {
            return texels.to_vec();
        }
        let n = self.factor as usize;
        let cells: usize = self.maps.iter().map(|(w, h)| w * h * n * n).sum();
        let mut out = vec![[0.0f32; 4]; cells];
        let mut texel = 0;
        self.for_each_block(|block| {
            for cell in block {
                out[cell] = texels[texel];
            }
            texel += 1;
        });
        out
    }

    /// Calls `f` with the cell indices of each output texel, maps and rows in order.
    fn for_each_block(&self, mut f: impl FnMut(&mut dyn Iterator<Item = usize>)) {
        let n = self.factor as usize;
        let mut base = 0;
        for &(width, height) in &self.maps {
            let fine_width = width * n;
            for y in 0..height {
                for x in 0..width {
                    let mut cells =
                        (0..n * n).map(|k| base + (y * n + k / n) * fine_width + x * n + k % n);
                    f(&mut cells);
                }
            }
            base += width * height * n * n;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn detail(maps: Vec<(usize, usize)>, factor: u32) -> Detail {
        let texels = maps.iter().map(|(w, h)| w * h).sum();
        Detail {
            factor,
            maps,
            covered: vec![true; texels],
        }
    }

    /// Two maps (2×1 and 1×1) at factor 2: cell (x, y) of the 4×2 and 2×2 grids adds into
    /// texel (x/2, y/2) of its own map.
    #[test]
    fn cells_add_into_their_texel_map_by_map() {
        let d = detail(vec![(2, 1), (1, 1)], 2);
        // Cells numbered 0..8 (first map, rows of 4) and 8..12 (second map, rows of 2);
        // each carries its own index as radiance and count 1.
        let cells: Vec<[f64; 4]> = (0..12).map(|i| [i as f64, 0.0, 0.0, 1.0]).collect();
        let sums = d.sums(&cells);
        assert_eq!(sums.len(), 3);
        // Cells 0, 1, 4, 5; 2, 3, 6, 7; 8, 9, 10, 11.
        assert_eq!(sums[0], [10.0, 0.0, 0.0, 4.0]);
        assert_eq!(sums[1], [18.0, 0.0, 0.0, 4.0]);
        assert_eq!(sums[2], [38.0, 0.0, 0.0, 4.0]);
        let same = detail(vec![(2, 1)], 1);
        assert!(matches!(same.sums(&cells[..2]), Cow::Borrowed(_)));
    }

    /// Each cell of a 2×1 map at factor 2 takes its texel's value.
    #[test]
    fn cells_take_their_texels_value() {
        let d = detail(vec![(2, 1)], 2);
        let cells = d.broadcast(&[[1.0; 4], [2.0; 4]]);
        let firsts: Vec<f32> = cells.iter().map(|c| c[0]).collect();
        assert_eq!(firsts, [1.0, 1.0, 2.0, 2.0, 1.0, 1.0, 2.0, 2.0]);
    }
}
