//! The lookups' resolution bias: the part of the error that the two replicates cannot see,
//! because they share the lookups.
//!
//! A fragment sends on the light of its cell's lookup, the cell's mean. Where a cell
//! straddles a crease, a gap or the mouth of a bore, a receiver that sees only its dark part
//! gets the mean, lit part included: light leaks into gaps narrower than a cell. That bias
//! shrinks with the cell's side h but not with directions. On the 2CylinderEngine sample it
//! was most of the error (estimate / measured 0.32–0.48 before this probe).
//!
//! The probe measures it by what doubling the cell's side changes. After the loop, with the
//! lookups frozen ([`shared::PASS_FREEZE_LOOKUPS`](crate::vk::shaders::shared::PASS_FREEZE_LOOKUPS)),
//! the same [`probe_directions`] run twice: against the bake's lookups, and against them
//! pooled over blocks of 2 × 2 cells within a chart ([`Groups`]). Both runs rasterize the
//! same fragments, so per texel their difference D carries only what the pooling changed,
//! with little noise. A leak reaches about a cell deep, so the bias grows in proportion to
//! the cell's side h: b(2h) − b(h) = b(h), i.e. D estimates the bias of the bake's own cells
//! ([`estimate`]).
//!
//! - The RMS of D comes from the product of the probe's two halves (odd and even
//!   directions), whose noise is independent: E[D_odd·D_even] = D², where D² itself would
//!   count the noise as bias.
//! - A lookup's error is itself reflected on: the bias of one bounce comes back amplified by
//!   the bounces after it, 1 / (1 − λ) with λ the measured transport.
//! - Measured against the CPU reference (README, "Self-estimated error"): on fins 0.04 m
//!   apart with texels of 0.08 m the bias is 1.0 D and the estimate 1.24 of it. A third
//!   level (4 × 4 cells) to fit the power instead gave 0.93 for the growth from the second
//!   level to the third there, where the blocks outgrow the slots' depth of light, and
//!   extrapolated to 3× the true bias; it is not run.
//! - What the probe cannot see is bias that is not the lookups' resolution: shadow-map bias
//!   of the direct pass along contact edges, or texels whose fragments and footprint
//!   disagree (faces buried in other parts, charts smaller than a texel).

use crate::bake::denoise;

/// Most directions of each probe run (half of them odd, half even). The probe costs twice
/// this many directions; the bake's time budget keeps room for it.
pub const PROBE_DIRECTIONS: u32 = 32;

/// Directions of each probe run after `accumulated` directions: an eighth of them (even, at
/// least 8, at most [`PROBE_DIRECTIONS`]), so that the two runs cost a quarter of a bake of
/// 64 to 256 directions (a preview of 64 would otherwise double) and 64 directions of a
/// longer one.
pub fn probe_directions(accumulated: u32) -> u32 {
    (accumulated / 8).clamp(8, PROBE_DIRECTIONS) & !1
}

/// Per cell (the lookups' maps one after another), the group its lookup is pooled with at
/// one level: the covered cells of one chart within the same block of 2ˡ × 2ˡ cells.
pub struct Groups {
    /// Group index per cell; [`Groups::NONE`] for cells outside every chart.
    of_cell: Vec<u32>,
    count: usize,
}

impl Groups {
    const NONE: u32 = u32::MAX;

    /// The groups of `level` over `maps` (width, height of each) with coverage `covered`.
    pub fn new(maps: &[(usize, usize)], covered: &[bool], level: u32) -> Self {
        let mut of_cell = vec![Self::NONE; covered.len()];
        let mut count = 0usize;
        let mut offset = 0;
        for &(width, height) in maps {
            let range = offset..offset + width * height;
            offset = range.end;
            let blocks_x = (width >> level) + 1;
            for chart in denoise::charts(width, height, &covered[range.clone()]) {
                // Blocks of this chart, numbered in the order their first cell comes.
                let mut first_of_block = std::collections::HashMap::new();
                for &t in &chart.texels {
                    let block = ((t / width) >> level) * blocks_x + ((t % width) >> level);
                    let id = *first_of_block.entry(block).or_insert_with(|| {
                        count += 1;
                        (count - 1) as u32
                    });
                    of_cell[range.start + t] = id;
                }
            }
        }
        Self { of_cell, count }
    }

    /// The lookups' `state` (per cell: decayed Σ radiance rgb, Σ count) with each group's
    /// cells given the group's mean state, whose ratio is the group's fragment-weighted mean;
    /// and `direct` (E/π per cell) averaged over the group with the same weights.
    pub fn pool(
        &self,
        state: &[[f32; 4]],
        direct: Option<&[[f32; 4]]>,
    ) -> (Vec<[f32; 4]>, Option<Vec<[f32; 4]>>) {
        // Per group: Σ state, members, Σ count · direct, Σ direct (for groups without counts).
        let mut sums = vec![[0.0f64; 4]; self.count];
        let mut members = vec![0u32; self.count];
        let mut direct_sums = vec![[0.0f64; 3]; self.count];
        let mut direct_plain = vec![[0.0f64; 3]; self.count];
        for (cell, &g) in self.of_cell.iter().enumerate() {
            if g == Self::NONE {
                continue;
            }
            let g = g as usize;
            members[g] += 1;
            for k in 0..4 {
                sums[g][k] += f64::from(state[cell][k]);
            }
            if let Some(direct) = direct {
                for k in 0..3 {
                    direct_sums[g][k] += f64::from(state[cell][3]) * f64::from(direct[cell][k]);
                    direct_plain[g][k] += f64::from(direct[cell][k]);
                }
            }
        }
        let mut pooled_state = state.to_vec();
        let mut pooled_direct = direct.map(<[_]>::to_vec);
        for (cell, &g) in self.of_cell.iter().enumerate() {
            if g == Self::NONE {
                continue;
            }
            let g = g as usize;
            let n = f64::from(members[g]);
            pooled_state[cell] = sums[g].map(|s| (s / n) as f32);
            if let Some(out) = &mut pooled_direct {
                let weight = sums[g][3];
                for k in 0..3 {
                    out[cell][k] = match weight > 0.0 {
                        true => direct_sums[g][k] / weight,
                        false => direct_plain[g][k] / n,
                    } as f32;
                }
            }
        }
        (pooled_state, pooled_direct)
    }
}

/// One probe run's accumulated sums per output texel: all its directions and the odd ones.
pub struct RunSums {
    pub all: Vec<[f64; 4]>,
    pub odd: Vec<[f64; 4]>,
}

impl RunSums {
    /// Texel `t`'s value (rgb) in the odd and the even half, when both reached it.
    fn halves(&self, t: usize) -> Option<([f64; 3], [f64; 3])> {
        let (all, odd) = (self.all[t], self.odd[t]);
        let even: [f64; 4] = std::array::from_fn(|k| all[k] - odd[k]);
        (odd[3] > 0.0 && even[3] > 0.0).then(|| {
            (
                std::array::from_fn(|k| odd[k] / odd[3]),
                std::array::from_fn(|k| even[k] / even[3]),
            )
        })
    }
}

/// The estimated relative RMS bias of the output from the probe's runs against the bake's
/// lookups (`fine`) and the pooled ones (`pooled`), over the texels marked `covered`,
/// relative to the output's mean `mean`, amplified for the measured transport `lambda`.
pub fn estimate(fine: &RunSums, pooled: &RunSums, covered: &[bool], mean: f64, lambda: f64) -> f64 {
    // Σ over texel channels of D_odd · D_even.
    let (mut products, mut n) = (0.0f64, 0usize);
    for (t, _) in covered.iter().enumerate().filter(|(_, &c)| c) {
        let (Some(f), Some(p)) = (fine.halves(t), pooled.halves(t)) else {
            continue;
        };
        for k in 0..3 {
            products += (p.0[k] - f.0[k]) * (p.1[k] - f.1[k]);
            n += 1;
        }
    }
    if n == 0 || products <= 0.0 || mean <= 0.0 {
        return 0.0;
    }
    (products / n as f64).sqrt() / (1.0 - lambda.clamp(0.0, 0.95)) / mean
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_probe_takes_an_eighth_of_the_directions_within_its_bounds() {
        let runs: Vec<u32> = [2, 64, 100, 144, 256, 4096].map(probe_directions).into();
        assert_eq!(runs, [8, 8, 12, 18, 32, 32]);
    }

    /// A 4×2 map whose cells are all covered except (3, 1): one chart; at level 1 its blocks
    /// are the 2×2 squares, the last one with three cells.
    #[test]
    fn groups_are_blocks_of_a_chart() {
        let mut covered = vec![true; 8];
        covered[7] = false;
        let g = Groups::new(&[(4, 2)], &covered, 1);
        assert_eq!(g.count, 2);
        assert_eq!(g.of_cell[..7], [0, 0, 1, 1, 0, 0, 1]);
        assert_eq!(g.of_cell[7], Groups::NONE);
        // Two charts side by side in one block stay apart.
        let g = Groups::new(&[(2, 1)], &[true, false], 1);
        assert_eq!(g.count, 1);
        let g = Groups::new(&[(3, 1)], &[true, false, true], 2);
        assert_eq!(g.count, 2);
    }

    /// Pooled lookups read the group's fragment-weighted mean; direct light takes the same
    /// weights; cells outside charts keep their own.
    #[test]
    fn pooled_lookups_read_the_groups_weighted_mean() {
        let g = Groups::new(&[(2, 1), (1, 1)], &[true, true, false], 1);
        // Cell 0: radiance 1 over 1 fragment; cell 1: 9 over 3 (3 each).
        let state = [
            [1.0, 1.0, 1.0, 1.0],
            [9.0, 9.0, 9.0, 3.0],
            [5.0, 5.0, 5.0, 1.0],
        ];
        let direct = [[2.0; 4], [6.0; 4], [7.0; 4]];
        let (s, d) = g.pool(&state, Some(&direct));
        assert_eq!(s[0][0] / s[0][3], 2.5);
        assert_eq!(s[1], s[0]);
        assert_eq!(s[2], state[2]);
        let d = d.unwrap();
        assert_eq!(d[0][0], 5.0);
        assert_eq!(d[1][0], 5.0);
        assert_eq!(d[2][0], 7.0);
    }

    fn run(values: &[(f64, f64)]) -> RunSums {
        // Per texel: odd half value, even half value, one fragment each.
        RunSums {
            all: values
                .iter()
                .map(|&(o, e)| [o + e, o + e, o + e, 2.0])
                .collect(),
            odd: values.iter().map(|&(o, _)| [o, o, o, 1.0]).collect(),
        }
    }

    /// The RMS of what pooling changed, over the output's mean and amplified by 1/(1 − λ);
    /// noise that differs between the halves does not count: four texels without a change
    /// carry noise ±ε in patterns orthogonal between the halves.
    #[test]
    fn the_bias_is_what_pooling_changed_in_both_halves() {
        let (odd_signs, even_signs) = ([1.0, 1.0, -1.0, -1.0], [1.0, -1.0, 1.0, -1.0]);
        let fine = run(&[(1.0, 1.0); 5]);
        let mut pooled = vec![(1.1, 1.1)];
        pooled.extend((0..4).map(|j| (1.0 + 0.03 * odd_signs[j], 1.0 + 0.03 * even_signs[j])));
        let pooled = run(&pooled);
        // RMS over five texels, one changed by 0.1.
        let expected = 0.1 / 5f64.sqrt();
        let found = estimate(&fine, &pooled, &[true; 5], 1.0, 0.0);
        assert!(
            (found - expected).abs() < 1e-12,
            "{found} against {expected}"
        );
        let found = estimate(&fine, &pooled, &[true; 5], 2.0, 0.5);
        assert!((found - expected / 2.0 / 0.5).abs() < 1e-12);
        // Texels left out or unreached do not count; nothing changed, nothing estimated.
        assert!(estimate(&fine, &pooled, &[false, true, true, true, true], 1.0, 0.0) < 1e-6);
        assert_eq!(estimate(&fine, &fine, &[true; 5], 1.0, 0.0), 0.0);
    }
}
