//! From accumulated sums to finished light maps: E/π per texel, then filling.
//!
//! A covered texel that no bundle fragment reached (smaller than a bundle pixel, or seen
//! only at grazing angles) takes the mean of its reached neighbours. Gutter texels around
//! charts get the same dilation so that bilinear filtering at chart edges does not pull in
//! black; they keep alpha 0 so tools can still tell coverage.

use super::LightmapImage;

/// How many texel rings of gutter are dilated into.
pub const GUTTER_DILATION: usize = 4;

/// `texels[i]` = (Σ radiance rgb, Σ fragment count) of texel i; `covered[i]` from UV coverage.
pub fn finish(width: u32, height: u32, texels: &[[f64; 4]], covered: &[bool]) -> LightmapImage {
    let (w, h) = (width as usize, height as usize);
    let n = w * h;
    let mut value: Vec<Option<[f32; 3]>> = (0..n)
        .map(|i| {
            let t = texels[i];
            (covered[i] && t[3] > 0.0).then(|| {
                [
                    (t[0] / t[3]) as f32,
                    (t[1] / t[3]) as f32,
                    (t[2] / t[3]) as f32,
                ]
            })
        })
        .collect();

    // Fill covered texels without fragments, then dilate into the gutter.
    let mut filled_texels = 0;
    let mut holes: Vec<usize> = (0..n)
        .filter(|&i| covered[i] && value[i].is_none())
        .collect();
    for pass in 0..(w.max(h) + GUTTER_DILATION) {
        if pass >= GUTTER_DILATION && holes.is_empty() {
            break;
        }
        // Gutter rings join once the covered holes have had their chance.
        if pass < GUTTER_DILATION {
            holes.extend((0..n).filter(|&i| {
                !covered[i] && value[i].is_none() && has_value_neighbour(&value, w, h, i)
            }));
            holes.sort_unstable();
            holes.dedup();
        }
        let updates: Vec<(usize, [f32; 3])> = holes
            .iter()
            .filter_map(|&i| neighbour_mean(&value, w, h, i).map(|v| (i, v)))
            .collect();
        if updates.is_empty() {
            if pass >= GUTTER_DILATION {
                break;
            }
            continue;
        }
        for &(i, v) in &updates {
            if covered[i] {
                filled_texels += 1;
            }
            value[i] = Some(v);
        }
        holes.retain(|&i| value[i].is_none() && covered[i]);
    }

    let mut rgba = vec![0.0f32; 4 * n];
    for i in 0..n {
        let v = value[i].unwrap_or([0.0; 3]);
        rgba[4 * i..4 * i + 3].copy_from_slice(&v);
        rgba[4 * i + 3] = if covered[i] { 1.0 } else { 0.0 };
    }
    LightmapImage {
        width,
        height,
        rgba,
        covered_texels: covered.iter().filter(|&&c| c).count(),
        filled_texels,
    }
}

fn neighbours(w: usize, h: usize, i: usize) -> impl Iterator<Item = usize> {
    let (x, y) = ((i % w) as isize, (i / w) as isize);
    (-1isize..=1)
        .flat_map(move |dy| (-1isize..=1).map(move |dx| (dx, dy)))
        .filter_map(move |(dx, dy)| {
            let (nx, ny) = (x + dx, y + dy);
            ((dx, dy) != (0, 0) && nx >= 0 && ny >= 0 && (nx as usize) < w && (ny as usize) < h)
                .then(|| ny as usize * w + nx as usize)
        })
}

fn has_value_neighbour(value: &[Option<[f32; 3]>], w: usize, h: usize, i: usize) -> bool {
    neighbours(w, h, i).any(|j| value[j].is_some())
}

fn neighbour_mean(value: &[Option<[f32; 3]>], w: usize, h: usize, i: usize) -> Option<[f32; 3]> {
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
    use super::*;

    #[test]
    fn radiance_is_sum_over_count_and_holes_take_neighbour_means() {
        // 3x1 map: covered, covered but unreached, covered.
        let texels = [[2.0, 4.0, 6.0, 2.0], [0.0; 4], [6.0, 6.0, 6.0, 3.0]];
        let covered = [true, true, true];
        let img = finish(3, 1, &texels, &covered);
        assert_eq!(img.texel(0, 0), [1.0, 2.0, 3.0, 1.0]);
        assert_eq!(img.texel(1, 0), [1.5, 2.0, 2.5, 1.0]);
        assert_eq!(img.filled_texels, 1);
        assert_eq!(img.covered_texels, 3);
    }

    #[test]
    fn gutters_are_dilated_but_stay_uncovered() {
        let mut texels = vec![[0.0; 4]; 8];
        texels[0] = [3.0, 3.0, 3.0, 1.0];
        let mut covered = vec![false; 8];
        covered[0] = true;
        let img = finish(8, 1, &texels, &covered);
        for x in 1..=GUTTER_DILATION as u32 {
            assert_eq!(img.texel(x, 0), [3.0, 3.0, 3.0, 0.0], "gutter texel {x}");
        }
        assert_eq!(img.texel(GUTTER_DILATION as u32 + 1, 0), [0.0; 4]);
    }
}
