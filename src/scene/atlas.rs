//! Generated light-map layout: the charts of [`super::unwrap`] placed in one light map at a
//! world-space texel density, and written into the instances as their `TEXCOORD_1`.
//!
//! Charts are packed as their bounding rectangles snapped to whole texels (by the shelf
//! packer of [`super::charts`]), [`GUTTER_TEXELS`] apart and from the border, so dilation
//! and bilinear lookups never mix two charts. A chart sits [`MARGIN`] of a texel inside its
//! rectangle, so float rounding of the UVs cannot push conservative rasterization into the
//! gutter. The density is a choice of the caller: maps whose resolution is free get the
//! scene's texel size and a side just large enough; maps with a fixed resolution
//! (`lightmap_res`) get the largest density that fits.

use std::collections::HashMap;

use glam::{DVec2, Vec2};

use super::charts::pack_texel_rects;
use super::unwrap::{self, Chart};
use super::Instance;

/// Free texels between generated charts and along the map's border.
pub const GUTTER_TEXELS: u32 = 2;
/// How far inside its texel rectangle a chart starts, texels.
const MARGIN: f64 = 0.01;
/// Fraction of a map the shelf packer fills with chart rectangles and their gutters, as
/// measured on many-chart meshes (0.8 to 0.9); used only to size the default texel budget.
pub const PACKING_EFFICIENCY: f64 = 0.8;

/// The charts of the instances that share one generated light map.
#[derive(Clone, Debug)]
pub struct MapCharts {
    /// Instance indices, each with its charts.
    pub members: Vec<(usize, Vec<Chart>)>,
}

impl MapCharts {
    pub fn new(instances: &[Instance], members: &[usize]) -> Self {
        Self {
            members: members
                .iter()
                .map(|&i| {
                    let inst = &instances[i];
                    (i, unwrap::charts(&inst.positions, &inst.indices))
                })
                .collect(),
        }
    }

    fn charts(&self) -> impl Iterator<Item = &Chart> {
        self.members.iter().flat_map(|(_, c)| c)
    }

    pub fn chart_count(&self) -> usize {
        self.charts().count()
    }

    /// Texel sizes of every chart's rectangle at `density` texels per metre.
    fn texel_sizes(&self, density: f64) -> Vec<(u32, u32)> {
        self.charts()
            .map(|c| (extent(c.size.x, density), extent(c.size.y, density)))
            .collect()
    }

    /// Texels the chart rectangles and their gutters take at `density` (before packing).
    pub fn rect_texels(&self, density: f64) -> f64 {
        let g = f64::from(GUTTER_TEXELS);
        self.texel_sizes(density)
            .iter()
            .map(|&(w, h)| (f64::from(w) + g) * (f64::from(h) + g))
            .sum()
    }
}

/// Texels a chart side of `length` metres spans at `density`, margins included.
fn extent(length: f64, density: f64) -> u32 {
    ((length * density + 2.0 * MARGIN).ceil() as u32).max(1)
}

/// Where a map's charts went.
#[derive(Clone, Debug)]
pub struct Layout {
    pub res: u32,
    /// Texels per metre.
    pub density: f64,
    /// Per chart (in [`MapCharts`] order), its texel rect.
    rects: Vec<[u32; 4]>,
}

impl Layout {
    /// The largest density (within 1 %) at which the charts fit a `res`² map, if any.
    pub fn fit(charts: &MapCharts, res: u32) -> Option<Self> {
        let pack = |d: f64| pack_texel_rects(&charts.texel_sizes(d), res, GUTTER_TEXELS);
        let area: f64 = charts.charts().map(|c| c.size.x * c.size.y).sum();
        let longest = charts.charts().fold(0.0f64, |m, c| m.max(c.size.x));
        // Upper bound: the charts cannot cover more texels than the map has.
        let mut hi = (f64::from(res) / area.sqrt().max(1e-30))
            .min(f64::from(res) / longest.max(1e-30))
            * 1.01;
        let mut lo = hi * 1e-6;
        pack(lo)?;
        if pack(hi).is_some() {
            lo = hi;
        }
        while hi / lo > 1.01 {
            let mid = (lo * hi).sqrt();
            if pack(mid).is_some() {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Some(Self {
            res,
            density: lo,
            rects: pack(lo)?,
        })
    }

    /// The charts at `density`, in the smallest square map (growing by 2 %) that holds them,
    /// if that is at most `max_res`.
    pub fn at_density(charts: &MapCharts, density: f64, max_res: u32) -> Option<Self> {
        let sizes = charts.texel_sizes(density);
        let g = GUTTER_TEXELS;
        let mut res = (charts.rect_texels(density).sqrt().ceil() as u32 + g).max(1 + 2 * g);
        for &(w, h) in &sizes {
            res = res.max(w.max(h) + 2 * g);
        }
        while res <= max_res {
            if let Some(rects) = pack_texel_rects(&sizes, res, g) {
                return Some(Self {
                    res,
                    density,
                    rects,
                });
            }
            res = (res + 1).max((f64::from(res) * 1.02) as u32);
        }
        None
    }

    /// Writes the layout into the member instances as new `TEXCOORD_1`, splitting vertices
    /// where charts meet (positions, normals and `TEXCOORD_0` are copied, and the source
    /// vertex each came from is kept for the baked glTF).
    pub fn apply(&self, charts: &MapCharts, instances: &mut [Instance]) {
        let res = f64::from(self.res);
        let mut k = 0;
        for (index, member) in &charts.members {
            let inst = &mut instances[*index];
            let mut vertex_of: HashMap<(u32, usize), u32> = HashMap::new();
            let (mut positions, mut normals, mut uv0, mut uv1) =
                (Vec::new(), Vec::new(), Vec::new(), Vec::new());
            let mut sources = Vec::new();
            let mut indices = vec![0u32; inst.indices.len()];
            for (c, chart) in member.iter().enumerate() {
                let rect = self.rects[k];
                k += 1;
                let origin = DVec2::new(f64::from(rect[0]), f64::from(rect[1])) + MARGIN;
                for (&t, corners) in chart.triangles.iter().zip(&chart.corners) {
                    for (j, corner) in corners.iter().enumerate() {
                        let old = inst.indices[3 * t as usize + j];
                        let new = *vertex_of.entry((old, c)).or_insert_with(|| {
                            positions.push(inst.positions[old as usize]);
                            normals.push(inst.normals[old as usize]);
                            uv0.push(inst.uv0[old as usize]);
                            if let Some(s) = &inst.source {
                                sources.push(s.vertices[old as usize]);
                            }
                            let uv = (origin + *corner * self.density) / res;
                            uv1.push(uv.as_vec2().clamp(Vec2::ZERO, Vec2::ONE));
                            (positions.len() - 1) as u32
                        });
                        indices[3 * t as usize + j] = new;
                    }
                }
            }
            inst.positions = positions;
            inst.normals = normals;
            inst.uv0 = uv0;
            inst.lightmap_uvs = uv1;
            inst.indices = indices;
            if let Some(s) = &mut inst.source {
                s.vertices = sources;
            }
        }
    }

    /// Fraction of the map's texels that chart rectangles (without gutters) take.
    pub fn rect_utilisation(&self) -> f64 {
        let used: u64 = self
            .rects
            .iter()
            .map(|r| u64::from(r[2] - r[0]) * u64::from(r[3] - r[1]))
            .sum();
        used as f64 / (f64::from(self.res) * f64::from(self.res))
    }

    /// Fraction of the map's texels that the flattened triangles themselves cover (by area).
    pub fn chart_utilisation(&self, charts: &MapCharts) -> f64 {
        let area: f64 = charts
            .charts()
            .flat_map(|c| &c.corners)
            .map(|t| 0.5 * (t[1] - t[0]).perp_dot(t[2] - t[0]).abs())
            .sum();
        area * self.density * self.density / (f64::from(self.res) * f64::from(self.res))
    }
}

/// The density (texels per metre) at which the charts of `maps` take about `budget` texels
/// in all, packing losses included.
pub fn density_for_budget(maps: &[&MapCharts], budget: f64) -> f64 {
    let needed =
        |d: f64| -> f64 { maps.iter().map(|m| m.rect_texels(d)).sum::<f64>() / PACKING_EFFICIENCY };
    let (mut lo, mut hi) = (1e-6f64, 1e9f64);
    for _ in 0..100 {
        let mid = (lo * hi).sqrt();
        if needed(mid) <= budget {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi / lo < 1.001 {
            break;
        }
    }
    lo
}
