//! Light-map charts (`TEXCOORD_1`) for generated scenes: a shelf packer and the charting of
//! planar quads.
//!
//! Next to [`super::lightmap`] (which reads the layout back at bake time) rather than inside
//! the glTF writer: charting decides where texels land, which is light-map layout, and the
//! writer only stores what it is given. A shelf packer is enough here because the fixtures
//! are a few dozen rectangles; charts snap to whole texels so that chart edges lie on texel
//! boundaries and gutters are exact.
//!
//! Conventions: texel `(x, y)` of a `W x H` map covers `u in [x/W, (x+1)/W]`,
//! `v in [y/H, (y+1)/H]`; glTF `v = 0` is the top row. Chart `u` follows edge `p0 -> p1`,
//! chart `v` follows `p0 -> p3`.

use anyhow::bail;
use glam::{DVec3, Vec3};

///
/// Charts are snapped to whole texels and keep `gutter` free texels between each other and
/// between themselves and the atlas border.
#[derive(Clone, Debug)]
pub struct ChartPacker {
    res: u32,
    gutter: u32,
    x: u32,
    y: u32,
    shelf_height: u32,
}

impl ChartPacker {
    pub fn new(res: u32, gutter_texels: u32) -> Self {
        Self {
            res,
            gutter: gutter_texels,
            x: gutter_texels,
            y: gutter_texels,
            shelf_height: 0,
        }
    }

    pub fn res(&self) -> u32 {
        self.res
    }

    /// Reserves a rectangle for a planar chart of world size `(width, height)` at
    /// `texels_per_unit`; returns its uv rect `[u0, v0, u1, v1]` (whole texels, at least one
    /// texel each way), or an error if it does not fit.
    pub fn place(
        &mut self,
        width: f32,
        height: f32,
        texels_per_unit: f32,
    ) -> anyhow::Result<[f32; 4]> {
        let (w, h) = (
            texel_extent(width, texels_per_unit),
            texel_extent(height, texels_per_unit),
        );
        let [x0, y0, x1, y1] = self.place_texels(w, h)?;
        let r = self.res as f32;
        Ok([x0 as f32 / r, y0 as f32 / r, x1 as f32 / r, y1 as f32 / r])
    }

    /// Reserves `w x h` texels; returns the texel rect `[x0, y0, x1, y1]` (exclusive ends).
    pub fn place_texels(&mut self, w: u32, h: u32) -> anyhow::Result<[u32; 4]> {
        let g = self.gutter;
        if w + 2 * g > self.res || h + 2 * g > self.res {
            bail!(
                "chart of {w}x{h} texels does not fit a {} atlas with {g}-texel gutters",
                self.res
            );
        }
        if self.x + w + g > self.res {
            self.y += self.shelf_height + g;
            self.x = g;
            self.shelf_height = 0;
        }
        if self.y + h + g > self.res {
            bail!("light-map atlas of {} texels is full", self.res);
        }
        let rect = [self.x, self.y, self.x + w, self.y + h];
        self.x += w + g;
        self.shelf_height = self.shelf_height.max(h);
        Ok(rect)
    }
}

/// Texels covered by a world length at a scale (at least 1; tiny float noise is not rounded up).
fn texel_extent(length: f32, texels_per_unit: f32) -> u32 {
    ((f64::from(length) * f64::from(texels_per_unit) - 1e-4).ceil() as u32).max(1)
}

/// Packs charts of world sizes `(width, height)` in order of decreasing texel height (better
/// shelves) and returns their uv rects in the order given.
pub fn pack_charts(
    sizes: &[(f32, f32)],
    res: u32,
    gutter_texels: u32,
    texels_per_unit: f32,
) -> anyhow::Result<Vec<[f32; 4]>> {
    let mut order: Vec<usize> = (0..sizes.len()).collect();
    let key = |i: usize| {
        (
            texel_extent(sizes[i].1, texels_per_unit),
            texel_extent(sizes[i].0, texels_per_unit),
        )
    };
    order.sort_by_key(|&i| std::cmp::Reverse(key(i)));
    let mut packer = ChartPacker::new(res, gutter_texels);
    let mut rects = vec![[0.0; 4]; sizes.len()];
    for i in order {
        rects[i] = packer.place(sizes[i].0, sizes[i].1, texels_per_unit)?;
    }
    Ok(rects)
}

/// The largest `texels_per_unit` (found by bisection) at which [`pack_charts`] still fits the
/// charts, times 0.95 (lowered further if that does not pack). Errors if the charts do not fit
/// even at one texel each.
pub fn fit_texels_per_unit(
    sizes: &[(f32, f32)],
    res: u32,
    gutter_texels: u32,
) -> anyhow::Result<f32> {
    let fits = |s: f32| pack_charts(sizes, res, gutter_texels, s).is_ok();
    let area: f64 = sizes
        .iter()
        .map(|&(w, h)| f64::from(w) * f64::from(h))
        .sum();
    let longest = sizes.iter().fold(0.0f32, |m, &(w, h)| m.max(w).max(h));
    if sizes.is_empty() || area <= 0.0 || longest <= 0.0 {
        bail!("no charts (or only degenerate ones) to fit");
    }
    let mut lo = 1e-6f32;
    if !fits(lo) {
        bail!(
            "{} charts do not fit a {res}-texel atlas with {gutter_texels}-texel gutters",
            sizes.len()
        );
    }
    // Area bound: the charts cannot cover more texels than the atlas has.
    let mut hi = (f64::from(res) / area.sqrt()).min(f64::from(res) / f64::from(longest)) as f32;
    hi *= 1.01;
    if fits(hi) {
        lo = hi;
    } else {
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if fits(mid) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
    }
    let mut s = lo * 0.95;
    while !fits(s) {
        s *= 0.95;
    }
    Ok(s)
}

/// Packs rectangles of `sizes` texels (width, height) into a `res`² atlas, tallest first on
/// shelves, with `gutter` free texels between rectangles and along the border. Returns each
/// rectangle's texel rect `[x0, y0, x1, y1]` (exclusive ends) in the order given, or `None`
/// when they do not fit. What [`pack_charts`] does for world sizes, for callers that have
/// already snapped their charts to texels (generated light-map UVs).
pub fn pack_texel_rects(sizes: &[(u32, u32)], res: u32, gutter: u32) -> Option<Vec<[u32; 4]>> {
    let mut order: Vec<usize> = (0..sizes.len()).collect();
    order.sort_by_key(|&i| std::cmp::Reverse((sizes[i].1, sizes[i].0)));
    let mut packer = ChartPacker::new(res, gutter);
    let mut rects = vec![[0; 4]; sizes.len()];
    for i in order {
        rects[i] = packer.place_texels(sizes[i].0, sizes[i].1).ok()?;
    }
    Some(rects)
}

/// Maps a quad's corners into a uv rect: `p0 -> (u0, v0)`, `p1 -> (u1, v0)`, `p2 -> (u1, v1)`,
/// `p3 -> (u0, v1)` (chart u follows edge `p0 -> p1`, v follows `p0 -> p3`).
pub fn quad_uvs(rect: [f32; 4]) -> [[f32; 2]; 4] {
    let [u0, v0, u1, v1] = rect;
    [[u0, v0], [u1, v0], [u1, v1], [u0, v1]]
}

/// A quad's corners in its own plane basis: `s` along `p0 -> p1`, `t` perpendicular to it
/// towards `p3` (in the plane whose normal is the diagonal cross product).
fn quad_plane_coords(p: [Vec3; 4]) -> [[f64; 2]; 4] {
    let p = p.map(|v| v.as_dvec3());
    let n = (p[2] - p[0]).cross(p[3] - p[1]).normalize();
    let eu = (p[1] - p[0]).normalize();
    let eu = (eu - n * eu.dot(n)).normalize();
    let ev = n.cross(eu);
    p.map(|q| [(q - p[0]).dot(eu), (q - p[0]).dot(ev)])
}

/// Mesh data for one group of quads, one light-map chart per quad (see [`chart_quads`]).
#[derive(Clone, Debug, Default)]
pub struct ChartedQuads {
    pub positions: Vec<[f32; 3]>,
    pub normals: Vec<[f32; 3]>,
    /// Light-map uvs, one chart per quad.
    pub uvs: Vec<[f32; 2]>,
    pub indices: Vec<u32>,
    /// The uv rect `[u0, v0, u1, v1]` of each quad's chart.
    pub chart_rects: Vec<[f32; 4]>,
}

/// Charts groups of quads (one group per mesh) into one shared `res x res` light-map atlas with
/// `gutter_texels` gutters, scaled automatically by [`fit_texels_per_unit`].
///
/// Each quad becomes triangles `(0,1,2)`, `(0,2,3)`. Planar quads get 4 vertices with one flat
/// normal; non-planar ones 6 vertices with per-triangle flat normals. A quad's chart is its
/// projection onto its plane basis (u along `p0 -> p1`, v perpendicular towards `p3`), its
/// bounding box mapped onto the packed texel-snapped rect (so chart edges lie on texel
/// boundaries; the two axes' scales differ by less than one texel across the chart).
pub fn chart_quads(
    groups: &[Vec<[Vec3; 4]>],
    res: u32,
    gutter_texels: u32,
) -> anyhow::Result<Vec<ChartedQuads>> {
    let coords: Vec<Vec<[[f64; 2]; 4]>> = groups
        .iter()
        .map(|g| g.iter().map(|&q| quad_plane_coords(q)).collect())
        .collect();
    let bbox = |c: &[[f64; 2]; 4]| {
        let mut b = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        for st in c {
            b[0] = b[0].min(st[0]);
            b[1] = b[1].min(st[1]);
            b[2] = b[2].max(st[0]);
            b[3] = b[3].max(st[1]);
        }
        b
    };
    let sizes: Vec<(f32, f32)> = coords
        .iter()
        .flatten()
        .map(|c| {
            let b = bbox(c);
            ((b[2] - b[0]) as f32, (b[3] - b[1]) as f32)
        })
        .collect();
    let scale = fit_texels_per_unit(&sizes, res, gutter_texels)?;
    let rects = pack_charts(&sizes, res, gutter_texels, scale)?;

    let mut rect_iter = rects.into_iter();
    let mut out = Vec::with_capacity(groups.len());
    for (group, group_coords) in groups.iter().zip(&coords) {
        let mut g = ChartedQuads::default();
        for (&q, c) in group.iter().zip(group_coords) {
            let rect = rect_iter.next().expect("one rect per quad");
            let b = bbox(c);
            let uv: Vec<[f32; 2]> = c
                .iter()
                .map(|st| {
                    let fu = (st[0] - b[0]) / (b[2] - b[0]);
                    let fv = (st[1] - b[1]) / (b[3] - b[1]);
                    [
                        (f64::from(rect[0]) + fu * f64::from(rect[2] - rect[0])) as f32,
                        (f64::from(rect[1]) + fv * f64::from(rect[3] - rect[1])) as f32,
                    ]
                })
                .collect();
            let p = q.map(|v| v.as_dvec3());
            let na = (p[1] - p[0]).cross(p[2] - p[0]).normalize();
            let nb = (p[2] - p[0]).cross(p[3] - p[0]).normalize();
            assert!(
                na.is_finite() && nb.is_finite(),
                "degenerate quad {q:?} in chart_quads"
            );
            let base = g.positions.len() as u32;
            if na.dot(nb) > 1.0 - 1e-10 {
                let n = (na + nb).normalize().as_vec3().to_array();
                for k in 0..4 {
                    g.positions.push(q[k].to_array());
                    g.normals.push(n);
                    g.uvs.push(uv[k]);
                }
                g.indices
                    .extend([0, 1, 2, 0, 2, 3].into_iter().map(|i| base + i));
            } else {
                for (tri, n) in [([0, 1, 2], na), ([0, 2, 3], nb)] {
                    let n: DVec3 = n;
                    for k in tri {
                        g.positions.push(q[k].to_array());
                        g.normals.push(n.as_vec3().to_array());
                        g.uvs.push(uv[k]);
                    }
                }
                g.indices.extend((0..6).map(|i| base + i));
            }
            g.chart_rects.push(rect);
        }
        out.push(g);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::geometry::quad_normal;

    #[test]
    fn texel_rects_pack_inside_apart_and_without_overlap() {
        // Sizes from a small LCG: tall, wide, tiny and one nearly as wide as the atlas.
        let mut state = 12345u64;
        let mut next = |n: u32| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            1 + ((state >> 33) % u64::from(n)) as u32
        };
        let mut sizes: Vec<(u32, u32)> = (0..300).map(|_| (next(24), next(24))).collect();
        sizes.push((250, 3));
        sizes.push((1, 1));
        let (res, gutter) = (512, 2);
        let rects = pack_texel_rects(&sizes, res, gutter).expect("fits");
        for (i, (r, s)) in rects.iter().zip(&sizes).enumerate() {
            assert_eq!((r[2] - r[0], r[3] - r[1]), *s, "chart {i} keeps its size");
            assert!(
                r[0] >= gutter && r[1] >= gutter,
                "chart {i} {r:?} off the border"
            );
            assert!(
                r[2] + gutter <= res && r[3] + gutter <= res,
                "chart {i} {r:?}"
            );
            for (j, q) in rects.iter().enumerate().skip(i + 1) {
                // Apart by at least the gutter along x or along y.
                let gap_x = (q[0] as i64 - r[2] as i64).max(r[0] as i64 - q[2] as i64);
                let gap_y = (q[1] as i64 - r[3] as i64).max(r[1] as i64 - q[3] as i64);
                assert!(
                    gap_x.max(gap_y) >= i64::from(gutter),
                    "charts {i} {r:?} and {j} {q:?} are {gap_x}, {gap_y} texels apart"
                );
            }
        }
        assert!(pack_texel_rects(&[(509, 4)], 512, 2).is_none(), "too wide");
        assert!(
            pack_texel_rects(&[(200, 200); 6], 512, 2).is_none(),
            "too many"
        );
    }

    /// Texel rects of packed charts: inside, `gutter` apart, no overlap.
    fn check_rects(rects: &[[f32; 4]], res: u32, gutter: u32) {
        let r = res as f32;
        let texel = |v: f32| {
            let t = v * r;
            assert!((t - t.round()).abs() < 1e-3, "{v} not on a texel boundary");
            t.round() as i64
        };
        let t: Vec<[i64; 4]> = rects.iter().map(|rc| rc.map(texel)).collect();
        let g = i64::from(gutter);
        for (i, a) in t.iter().enumerate() {
            assert!(a[0] >= g && a[1] >= g, "{a:?} too close to border");
            assert!(a[2] <= i64::from(res) - g && a[3] <= i64::from(res) - g);
            assert!(a[2] > a[0] && a[3] > a[1]);
            for b in &t[i + 1..] {
                let separated =
                    a[2] + g <= b[0] || b[2] + g <= a[0] || a[3] + g <= b[1] || b[3] + g <= a[1];
                assert!(separated, "{a:?} and {b:?} closer than {g} texels");
            }
        }
    }

    #[test]
    fn packer_respects_gutters() {
        let mut p = ChartPacker::new(64, 2);
        let mut rects = Vec::new();
        for k in 0..12 {
            rects.push(p.place(1.0 + 0.3 * k as f32, 2.0, 3.0).unwrap());
        }
        check_rects(&rects, 64, 2);
        assert_eq!(rects[0], [2.0 / 64.0, 2.0 / 64.0, 5.0 / 64.0, 8.0 / 64.0]);
        // A chart larger than the atlas minus gutters is refused.
        assert!(ChartPacker::new(16, 2).place(13.0, 1.0, 1.0).is_err());
        assert!(ChartPacker::new(16, 2).place(12.0, 12.0, 1.0).is_ok());
        // Filling up fails cleanly.
        let mut p = ChartPacker::new(16, 1);
        let placed = (0..100)
            .take_while(|_| p.place(1.0, 1.0, 3.0).is_ok())
            .count();
        assert_eq!(placed, 9); // 3 per shelf: 1 + 3 * (3 + 1) <= 16
    }

    #[test]
    fn fit_fills_atlas() {
        let sizes = [(1.0, 1.0), (2.0, 0.5), (0.3, 0.7), (1.5, 1.5), (0.2, 0.2)];
        let s = fit_texels_per_unit(&sizes, 128, 2).unwrap();
        let rects = pack_charts(&sizes, 128, 2, s).unwrap();
        check_rects(&rects, 128, 2);
        assert!(pack_charts(&sizes, 128, 2, s / 0.95 * 1.05).is_err());
        // One square chart fills ~95% of the usable atlas.
        let s = fit_texels_per_unit(&[(1.0, 1.0)], 64, 2).unwrap();
        assert!((s - 0.95 * 60.0).abs() < 1.0, "{s}");
        assert!(fit_texels_per_unit(&vec![(1.0, 1.0); 100], 16, 2).is_err());
    }

    #[test]
    fn charted_quads_map_corners() {
        let square = [
            Vec3::ZERO,
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(2.0, 0.0, -1.0),
            Vec3::new(0.0, 0.0, -1.0),
        ];
        assert!(quad_normal(square).dot(Vec3::Y) > 0.99);
        let bent = [
            Vec3::ZERO,
            Vec3::X,
            Vec3::new(1.0, 1.0, 0.1),
            Vec3::new(0.0, 1.0, 0.0),
        ];
        let g = chart_quads(&[vec![square], vec![bent]], 32, 2).unwrap();
        assert_eq!(g[0].positions.len(), 4);
        assert_eq!(g[1].positions.len(), 6);
        let expect = quad_uvs(g[0].chart_rects[0]);
        for (uv, e) in g[0].uvs.iter().zip(expect) {
            assert!((uv[0] - e[0]).abs() < 1e-6 && (uv[1] - e[1]).abs() < 1e-6);
        }
        for ch in &g {
            for t in ch.indices.chunks(3) {
                let p = [t[0], t[1], t[2]].map(|i| Vec3::from_array(ch.positions[i as usize]));
                let w = (p[1] - p[0]).cross(p[2] - p[0]);
                for &i in t {
                    assert!(w.dot(Vec3::from_array(ch.normals[i as usize])) > 0.0);
                }
            }
        }
        check_rects(&[g[0].chart_rects[0], g[1].chart_rects[0]], 32, 2);
    }
}
