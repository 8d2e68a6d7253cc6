//! From accumulated sums to finished light maps: E/π per texel (the bundles' mean plus the
//! direct pass's light-sampled part), then filling.
//!
//! A covered texel that no bundle fragment reached (smaller than a bundle pixel, or seen
//! only at grazing angles) takes the mean of its reached neighbours. Gutter texels around
//! charts get the same dilation so that bilinear filtering at chart edges does not pull in
//! black; they keep alpha 0 so tools can still tell coverage.

use crate::io::Image;

/// How many texel rings of gutter are dilated into.
pub const GUTTER_DILATION: usize = 4;

/// What the passes produced for one light map, per texel (row y = 0 first).
#[derive(Clone, Copy, Debug)]
pub struct TexelResults<'a> {
    /// (Σ gathered radiance rgb, Σ fragment count) of the bundles, when they ran.
    pub bundles: Option<&'a [[f64; 4]]>,
    /// E/π of the direct pass (rgb), when it ran.
    pub direct: Option<&'a [[f32; 4]]>,
}

/// One finished light map and how many of its covered texels were filled from neighbours.
pub struct Finished {
    /// RGB = E/π, A = 1 on covered texels (0 on gutters, which hold dilated values).
    pub image: Image,
    pub filled_texels: usize,
}

/// E/π per covered texel = bundles' part ([`bundle_values`]) + direct; then gutters.
pub fn finish(width: u32, height: u32, results: TexelResults, covered: &[bool]) -> Finished {
    let (w, h) = (width as usize, height as usize);
    let n = w * h;
    let (bundle, filled_texels) = match results.bundles {
        Some(sums) => bundle_values(w, h, sums, covered),
        None => ((0..n).map(|i| covered[i].then_some([0.0; 3])).collect(), 0),
    };

    // The direct part is known at every covered texel (the texel G-buffer covers them all).
    let value: Vec<Option<[f32; 3]>> = (0..n)
        .map(|i| {
            let b = bundle[i]?;
            let d = results.direct.map_or([0.0; 4], |d| d[i]);
            Some([b[0] + d[0], b[1] + d[1], b[2] + d[2]])
        })
        .collect();

    Finished {
        image: with_gutters(width, height, value, covered),
        filled_texels,
    }
}

/// Dilates the covered texels' values of `image` (alpha > 0) into its gutters again, as
/// [`finish`] does: after a step that changed them (denoising).
pub fn dilate_gutters(image: &mut Image) {
    let covered: Vec<bool> = image.rgba.chunks_exact(4).map(|t| t[3] > 0.0).collect();
    let value = image
        .rgba
        .chunks_exact(4)
        .zip(&covered)
        .map(|(t, &c)| c.then(|| [t[0], t[1], t[2]]))
        .collect();
    *image = with_gutters(image.width, image.height, value, &covered);
}

/// The light map of per-texel `value`s (`None`: no value) with [`GUTTER_DILATION`] rings of
/// gutter dilated into, so that bilinear filtering at chart edges does not pull in black;
/// alpha is 1 on `covered` texels.
fn with_gutters(
    width: u32,
    height: u32,
    mut value: Vec<Option<[f32; 3]>>,
    covered: &[bool],
) -> Image {
    let (w, h) = (width as usize, height as usize);
    let n = w * h;
    for _ in 0..GUTTER_DILATION {
        let updates: Vec<(usize, [f32; 3])> = (0..n)
            .filter(|&i| value[i].is_none() && !covered[i])
            .filter_map(|i| neighbour_mean(&value, w, h, i).map(|v| (i, v)))
            .collect();
        if updates.is_empty() {
            break;
        }
        for (i, v) in updates {
            value[i] = Some(v);
        }
    }
    let mut rgba = vec![0.0f32; 4 * n];
    for i in 0..n {
        let v = value[i].unwrap_or([0.0; 3]);
        rgba[4 * i..4 * i + 3].copy_from_slice(&v);
        rgba[4 * i + 3] = if covered[i] { 1.0 } else { 0.0 };
    }
    Image::new(width, height, rgba)
}

/// How many fragments the chart neighbours' mean counts for in a texel's value. A texel
/// whose chart covers a sliver of it (a thin strip of a generated chart, a corner) gets a
/// handful of fragments in a whole bake, and its mean of them is mostly noise: on the
/// 2CylinderEngine sample (texels 12 units, thousands of small charts) the texels under 1 %
/// coverage held half the squared error. Leaning on the neighbours' pooled mean as a prior
/// of this many fragments takes most of that noise; a texel with a few hundred fragments
/// moves about 1 % of the way towards its neighbours.
pub const NEIGHBOUR_PRIOR_FRAGMENTS: f64 = 4.0;

/// The bundles' part of E/π (rgb) per texel of one `width × height` map, from its sums
/// (Σ gathered radiance rgb, Σ fragment count). A covered texel takes its own mean with the
/// pooled mean of its covered neighbours (their sums added) as a prior worth
/// [`NEIGHBOUR_PRIOR_FRAGMENTS`]; one that no fragment reached (a hole) takes the
/// neighbours' mean alone, ring by ring where those were holes too. `None` on uncovered
/// texels and on holes with no reached texel around them. Also returns how many holes
/// were filled.
pub fn bundle_values(
    width: usize,
    height: usize,
    sums: &[[f64; 4]],
    covered: &[bool],
) -> (Vec<Option<[f32; 3]>>, usize) {
    let n = width * height;
    let mut value: Vec<Option<[f32; 3]>> = (0..n)
        .map(|i| {
            if !covered[i] {
                return None;
            }
            let own = sums[i];
            let mut pool = [0.0f64; 4];
            for j in neighbours(width, height, i).filter(|&j| covered[j]) {
                for k in 0..4 {
                    pool[k] += sums[j][k];
                }
            }
            // The prior's weight: NEIGHBOUR_PRIOR_FRAGMENTS counts of the pooled mean.
            let prior = if pool[3] > 0.0 {
                NEIGHBOUR_PRIOR_FRAGMENTS / pool[3]
            } else {
                0.0
            };
            let count = own[3] + prior * pool[3];
            (count > 0.0)
                .then(|| std::array::from_fn(|k| ((own[k] + prior * pool[k]) / count) as f32))
        })
        .collect();
    let mut filled = (0..n)
        .filter(|&i| covered[i] && sums[i][3] <= 0.0 && value[i].is_some())
        .count();

    // Holes with no reached neighbour take the mean of their filled neighbours, ring by ring.
    let mut holes: Vec<usize> = (0..n)
        .filter(|&i| covered[i] && value[i].is_none())
        .collect();
    while !holes.is_empty() {
        let updates: Vec<(usize, [f32; 3])> = holes
            .iter()
            .filter_map(|&i| neighbour_mean(&value, width, height, i).map(|v| (i, v)))
            .collect();
        if updates.is_empty() {
            break;
        }
        for &(i, v) in &updates {
            value[i] = Some(v);
            filled += 1;
        }
        holes.retain(|&i| value[i].is_none());
    }
    (value, filled)
}

/// Normals at least this aligned (cosine) make a reached texel a donor for an unreached
/// chart ([`fill_unreached_charts`]): the same side of the same kind of surface.
pub const DONOR_MIN_COSINE: f32 = 0.5;

/// Charts that no fragment reached at all (a chart of a texel or two, smaller than a bundle
/// pixel and seen by no line) have no chart neighbour to fill from, and read black: on the
/// 2CylinderEngine sample at 512² bundles one such texel, under open sky, held 5.6 % of the
/// whole map's squared error. Each of their texels takes the sums of the nearest reached
/// texel in space (over all maps, `maps` in order, the G-buffer's `positions` and `normals`)
/// whose normal is within 60° of its own, so that it reads the light of the surface beside
/// it. `halves`: sums of a part of the same directions (the odd half), given the same
/// donors. Returns the texels filled.
pub fn fill_unreached_charts(
    sums: &mut [[f64; 4]],
    halves: Option<&mut [[f64; 4]]>,
    maps: &[(usize, usize)],
    covered: &[bool],
    positions: &[[f32; 4]],
    normals: &[[f32; 4]],
) -> Vec<usize> {
    let unreached = unreached_charts(sums, maps, covered);
    if unreached.is_empty() {
        return unreached;
    }
    let donors = DonorGrid::new(sums, covered, positions);
    let mut filled = Vec::with_capacity(unreached.len());
    let mut copies = Vec::with_capacity(unreached.len());
    for &t in &unreached {
        if let Some(d) = donors.nearest(t, positions, normals) {
            copies.push((t, d));
            filled.push(t);
        }
    }
    // Donors are reached texels, never other holes, so the order does not matter.
    for &(t, d) in &copies {
        sums[t] = sums[d];
    }
    if let Some(halves) = halves {
        for &(t, d) in &copies {
            halves[t] = halves[d];
        }
    }
    filled
}

/// The texels of charts (8-connected covered texels of one map) none of whose texels a
/// fragment reached.
fn unreached_charts(sums: &[[f64; 4]], maps: &[(usize, usize)], covered: &[bool]) -> Vec<usize> {
    let mut out = Vec::new();
    let mut offset = 0;
    for &(w, h) in maps {
        let range = offset..offset + w * h;
        offset = range.end;
        let (map_sums, map_covered) = (&sums[range.clone()], &covered[range.clone()]);
        // Charts are labelled only where some covered texel was missed.
        if !(0..w * h).any(|i| map_covered[i] && map_sums[i][3] <= 0.0) {
            continue;
        }
        for chart in super::denoise::charts(w, h, map_covered) {
            if chart.texels.iter().all(|&i| map_sums[i][3] <= 0.0) {
                out.extend(chart.texels.iter().map(|&i| range.start + i));
            }
        }
    }
    out
}

/// Reached texels binned on a uniform grid in space, for the nearest-donor search.
struct DonorGrid {
    cell: f32,
    bins: std::collections::HashMap<[i32; 3], Vec<usize>>,
}

impl DonorGrid {
    /// Rings of bins searched around a texel: donors farther than about this many bins
    /// (each 4 median texels) are not the surface beside it. Most charts no fragment
    /// reached are buried in other parts, and find no donor facing alike: each of those
    /// scans every donor in reach (on the 2CylinderEngine sample 16,000 such texels took
    /// 2.6 s with 4 rings).
    const RINGS: i32 = 2;

    fn new(sums: &[[f64; 4]], covered: &[bool], positions: &[[f32; 4]]) -> Self {
        let mut sizes: Vec<f32> = (0..sums.len())
            .filter(|&i| covered[i] && sums[i][3] > 0.0)
            .map(|i| positions[i][3])
            .collect();
        sizes.sort_by(f32::total_cmp);
        let cell = 4.0
            * sizes
                .get(sizes.len() / 2)
                .copied()
                .unwrap_or(1.0)
                .max(1e-30);
        let mut bins: std::collections::HashMap<[i32; 3], Vec<usize>> = Default::default();
        for i in (0..sums.len()).filter(|&i| covered[i] && sums[i][3] > 0.0) {
            bins.entry(Self::bin(cell, positions[i]))
                .or_default()
                .push(i);
        }
        Self { cell, bins }
    }

    fn bin(cell: f32, p: [f32; 4]) -> [i32; 3] {
        [0, 1, 2].map(|k| (p[k] / cell).floor().clamp(-1e9, 1e9) as i32)
    }

    /// The nearest donor of texel `t` within [`DonorGrid::RINGS`] rings whose normal agrees.
    fn nearest(&self, t: usize, positions: &[[f32; 4]], normals: &[[f32; 4]]) -> Option<usize> {
        let centre = Self::bin(self.cell, positions[t]);
        let (p, n) = (positions[t], normals[t]);
        let mut best: Option<(f32, usize)> = None;
        for ring in 0..=Self::RINGS {
            for dz in -ring..=ring {
                for dy in -ring..=ring {
                    for dx in -ring..=ring {
                        if dx.abs().max(dy.abs()).max(dz.abs()) != ring {
                            continue;
                        }
                        let key = [centre[0] + dx, centre[1] + dy, centre[2] + dz];
                        for &d in self.bins.get(&key).into_iter().flatten() {
                            let (q, m) = (positions[d], normals[d]);
                            if n[0] * m[0] + n[1] * m[1] + n[2] * m[2] < DONOR_MIN_COSINE {
                                continue;
                            }
                            let dist = (0..3).map(|k| (q[k] - p[k]).powi(2)).sum::<f32>();
                            if best.map_or(true, |(b, _)| dist < b) {
                                best = Some((dist, d));
                            }
                        }
                    }
                }
            }
            // A donor found within this ring can only be beaten by one at most a ring out.
            if let Some((dist, d)) = best {
                if dist.sqrt() <= ring as f32 * self.cell {
                    return Some(d);
                }
            }
        }
        best.map(|(_, d)| d)
    }
}

/// Relative RMSE of `baked` against `reference` over the reference's covered texels, all
/// maps and RGB channels together: sqrt(mean (b - r)²) / mean(r).
pub fn relative_rmse(baked: &[Image], reference: &[Image]) -> f64 {
    let (mut squares, mut sum, mut n) = (0.0f64, 0.0f64, 0usize);
    for (b, r) in baked.iter().zip(reference) {
        for (tb, tr) in b.rgba.chunks_exact(4).zip(r.rgba.chunks_exact(4)) {
            if tr[3] == 0.0 {
                continue;
            }
            for k in 0..3 {
                squares += (tb[k] as f64 - tr[k] as f64).powi(2);
                sum += tr[k] as f64;
                n += 1;
            }
        }
    }
    if n == 0 || sum <= 0.0 {
        return f64::NAN;
    }
    (squares / n as f64).sqrt() / (sum / n as f64)
}

/// The 8 neighbours of texel `i` of a `w × h` grid that lie inside it.
pub(crate) fn neighbours(w: usize, h: usize, i: usize) -> impl Iterator<Item = usize> {
    let (x, y) = ((i % w) as isize, (i / w) as isize);
    (-1isize..=1)
        .flat_map(move |dy| (-1isize..=1).map(move |dx| (dx, dy)))
        .filter_map(move |(dx, dy)| {
            let (nx, ny) = (x + dx, y + dy);
            ((dx, dy) != (0, 0) && nx >= 0 && ny >= 0 && (nx as usize) < w && (ny as usize) < h)
                .then(|| ny as usize * w + nx as usize)
        })
}

/// The mean of texel `i`'s 8 neighbours that have a value, if any has.
pub(crate) fn neighbour_mean(
    value: &[Option<[f32; 3]>],
    w: usize,
    h: usize,
    i: usize,
) -> Option<[f32; 3]> {
    let mut sum = [0.0f32; 3];
    let mut count = 0;
    for j in neighbours(w, h, i) {
        if let Some(v) = value[j] {
            for k in 0..3 {
                sum[k] += v[k];
            }
            count += 1;
        }
    }
    (count > 0).then(|| sum.map(|s| s / count as f32))
}

#[cfg(test)]
mod tests {
    /// A one-texel chart that no fragment reached takes the sums of the nearest reached
    /// texel whose normal agrees, not of a nearer one facing away, nor of anything for a
    /// texel whose chart was reached elsewhere (its neighbours fill it).
    #[test]
    fn charts_no_fragment_reached_take_the_nearest_reached_texel_facing_alike() {
        // Map 0 (3×1): reached at x = 0 and 2, missed at x = 1 (same chart). Map 1 (1×1):
        // unreached, beside map 0's last texel. Map 2 (1×1): reached, nearer, facing down.
        let maps = [(3, 1), (1, 1), (1, 1)];
        let covered = [true; 5];
        let mut sums = [
            [1.0, 1.0, 1.0, 1.0],
            [0.0; 4],
            [6.0, 6.0, 6.0, 3.0],
            [0.0; 4],
            [9.0, 9.0, 9.0, 1.0],
        ];
        let mut odd = sums.map(|s| s.map(|v| v / 2.0));
        let at = |x: f32| [x, 0.0, 0.0, 0.1];
        let positions = [at(0.0), at(1.0), at(2.0), at(2.2), at(2.15)];
        let (up, down) = ([0.0, 1.0, 0.0, 1.0], [0.0, -1.0, 0.0, 1.0]);
        let normals = [up, up, up, up, down];
        let filled = fill_unreached_charts(
            &mut sums,
            Some(&mut odd),
            &maps,
            &covered,
            &positions,
            &normals,
        );
        assert_eq!(filled, vec![3]);
        assert_eq!(sums[3], [6.0, 6.0, 6.0, 3.0]);
        assert_eq!(odd[3], [3.0, 3.0, 3.0, 1.5]);
        assert_eq!(sums[1], [0.0; 4]);
    }

    use super::*;

    fn bundles_only(texels: &[[f64; 4]]) -> TexelResults<'_> {
        TexelResults {
            bundles: Some(texels),
            direct: None,
        }
    }

    #[test]
    fn direct_light_adds_to_bundles_and_stands_alone() {
        let texels = [[2.0, 2.0, 2.0, 2.0], [0.0; 4]];
        let direct = [[0.5, 0.25, 0.0, 0.0], [3.0, 3.0, 3.0, 0.0]];
        let covered = [true, true];
        let both = finish(
            2,
            1,
            TexelResults {
                bundles: Some(&texels),
                direct: Some(&direct),
            },
            &covered,
        );
        // Texel 1 had no fragment: its bundle part comes from texel 0, its direct part is its own.
        assert_eq!(both.image.texel(0, 0), [1.5, 1.25, 1.0, 1.0]);
        assert_eq!(both.image.texel(1, 0), [4.0, 4.0, 4.0, 1.0]);
        let alone = finish(
            2,
            1,
            TexelResults {
                bundles: None,
                direct: Some(&direct),
            },
            &covered,
        );
        assert_eq!(alone.image.texel(1, 0), [3.0, 3.0, 3.0, 1.0]);
        assert_eq!(alone.filled_texels, 0);
    }

    #[test]
    fn radiance_is_sum_over_count_and_holes_take_the_neighbours_pooled_mean() {
        // 3x1 map: covered, covered but unreached, covered.
        let texels = [[2.0, 4.0, 6.0, 2.0], [0.0; 4], [6.0, 6.0, 6.0, 3.0]];
        let covered = [true, true, true];
        let img = finish(3, 1, bundles_only(&texels), &covered);
        assert_eq!(img.image.texel(0, 0), [1.0, 2.0, 3.0, 1.0]);
        // (2 + 6) / (2 + 3), (4 + 6) / 5, (6 + 6) / 5: the neighbours' sums pooled.
        assert_eq!(img.image.texel(1, 0), [1.6, 2.0, 2.4, 1.0]);
        assert_eq!(img.filled_texels, 1);
        assert_eq!(img.image.covered_texels(), 3);
    }

    /// A texel of one fragment leans on its neighbours' mean as on NEIGHBOUR_PRIOR_FRAGMENTS
    /// more; one of a thousand barely moves; the prior never crosses uncovered texels.
    #[test]
    fn sparse_texels_lean_on_their_chart_neighbours() {
        // 4x1: a sliver (1 fragment reading 5), a well-sampled texel reading 1, a gutter,
        // and a lone sliver of another chart.
        let texels = [
            [5.0, 5.0, 5.0, 1.0],
            [1000.0, 1000.0, 1000.0, 1000.0],
            [0.0; 4],
            [5.0, 5.0, 5.0, 1.0],
        ];
        let covered = [true, true, false, true];
        let (values, filled) = bundle_values(4, 1, &texels, &covered);
        let k = NEIGHBOUR_PRIOR_FRAGMENTS;
        let sliver = ((5.0 + k) / (1.0 + k)) as f32;
        assert_eq!(values[0], Some([sliver; 3]));
        let sampled = ((1000.0 + 5.0 * k) / (1000.0 + k)) as f32;
        assert_eq!(values[1], Some([sampled; 3]));
        assert!(sampled - 1.0 < 0.02, "{sampled}");
        assert_eq!(values[2], None);
        assert_eq!(values[3], Some([5.0; 3]), "the prior crossed the gutter");
        assert_eq!(filled, 0);
    }

    #[test]
    fn gutters_are_dilated_but_stay_uncovered() {
        let mut texels = vec![[0.0; 4]; 8];
        texels[0] = [3.0, 3.0, 3.0, 1.0];
        let mut covered = vec![false; 8];
        covered[0] = true;
        let img = finish(8, 1, bundles_only(&texels), &covered);
        for x in 1..=GUTTER_DILATION as u32 {
            assert_eq!(
                img.image.texel(x, 0),
                [3.0, 3.0, 3.0, 0.0],
                "gutter texel {x}"
            );
        }
        assert_eq!(img.image.texel(GUTTER_DILATION as u32 + 1, 0), [0.0; 4]);
    }
}
