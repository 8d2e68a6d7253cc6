//! Light-map charts for meshes that come without usable `TEXCOORD_1`: segment triangles
//! into charts by normal similarity and connectivity, flatten each chart by projecting it on
//! the plane of its seed's normal, and prove the flattening has no overlaps.
//!
//! Why our own charting rather than a crate: the fast unwrapper we looked at (`uvunwrap`)
//! costs over a minute of build with its default features and ~40 µs a triangle without,
//! and the xatlas bindings do not link on Linux. What the bake needs is narrow: charts
//! without overlaps, bounded stretch, and a layout snapped to whole texels with exact gutters
//! (which [`super::charts`] already does for the fixtures). Planar projection inside a
//! normal cone gives that: every triangle of a chart faces within [`CONE_DEGREES`] of the
//! chart's axis, so projected triangles keep their orientation and their area shrinks by at
//! most `cos(CONE_DEGREES)` (texel density varies by at most 1/cos ≈ 1.33 across a chart).
//! Positive orientation alone does not rule out a chart whose boundary wraps over itself
//! (a helix), so each chart is checked triangle against triangle and, if it overlaps,
//! regrown with a narrower cone, down to one triangle per chart, which cannot overlap.

use std::collections::HashMap;

use glam::{DVec2, DVec3, Vec3};

/// Half-angle of the normal cone a chart's triangles must stay within, degrees.
/// Smaller: more charts (more gutter texels), less stretch; larger: fewer charts, more
/// stretch and more charts that fold and must be regrown.
pub const CONE_DEGREES: f64 = 41.0;

/// One flattened chart of a mesh.
#[derive(Clone, Debug)]
pub struct Chart {
    /// Triangle indices (into the mesh's index list / 3).
    pub triangles: Vec<u32>,
    /// Per triangle, its three corners in the chart's plane, metres, with the chart's
    /// bounding rectangle starting at (0, 0).
    pub corners: Vec<[DVec2; 3]>,
    /// The bounding rectangle's size, metres, `width >= height`.
    pub size: DVec2,
}

/// Charts of the triangle list `indices` over `positions` (world space, metres).
pub fn charts(positions: &[Vec3], indices: &[u32]) -> Vec<Chart> {
    let mesh = Adjacency::new(positions, indices);
    let all: Vec<u32> = (0..mesh.normals.len() as u32).collect();
    let mut out = Vec::new();
    let mut pending = vec![(all, CONE_DEGREES)];
    while let Some((triangles, cone)) = pending.pop() {
        for group in mesh.grow(&triangles, cone.to_radians().cos()) {
            let chart = flatten(&mesh, &group);
            if group.len() == 1 || !overlaps(&chart.corners) {
                out.push(chart);
            } else if cone < 1.0 {
                // Coplanar triangles on top of each other: one chart each.
                out.extend(group.iter().map(|&t| flatten(&mesh, &[t])));
            } else {
                pending.push((group, cone * 0.5));
            }
        }
    }
    out
}

/// The triangles of a mesh with their normals and who neighbours whom across an edge.
struct Adjacency {
    /// World positions of each triangle's corners (double precision for the projection).
    corners: Vec<[DVec3; 3]>,
    /// Unit normal, zero for a degenerate triangle.
    normals: Vec<DVec3>,
    area: Vec<f64>,
    /// Up to three neighbours across manifold edges (`u32::MAX`: none).
    neighbours: Vec<[u32; 3]>,
}

impl Adjacency {
    fn new(positions: &[Vec3], indices: &[u32]) -> Self {
        // Weld by exact position: glTF splits vertices at normal and UV seams, but the split
        // copies keep the same position bits, and charts must grow across those seams.
        let mut weld: HashMap<[u32; 3], u32> = HashMap::new();
        let welded: Vec<u32> = positions
            .iter()
            .map(|p| {
                let key = p.to_array().map(|c| (c + 0.0).to_bits());
                let next = weld.len() as u32;
                *weld.entry(key).or_insert(next)
            })
            .collect();
        let triangles = indices.len() / 3;
        let mut corners = Vec::with_capacity(triangles);
        let mut normals = Vec::with_capacity(triangles);
        let mut area = Vec::with_capacity(triangles);
        let mut edges: HashMap<(u32, u32), Vec<(u32, u8)>> = HashMap::new();
        for (t, tri) in indices.chunks_exact(3).enumerate() {
            let p = [tri[0], tri[1], tri[2]].map(|i| positions[i as usize].as_dvec3());
            let cross = (p[1] - p[0]).cross(p[2] - p[0]);
            let twice = cross.length();
            corners.push(p);
            area.push(0.5 * twice);
            normals.push(if twice > 0.0 && twice.is_finite() {
                cross / twice
            } else {
                DVec3::ZERO
            });
            let w = [tri[0], tri[1], tri[2]].map(|i| welded[i as usize]);
            for k in 0..3 {
                let (a, b) = (w[k], w[(k + 1) % 3]);
                if a != b {
                    edges
                        .entry((a.min(b), a.max(b)))
                        .or_default()
                        .push((t as u32, k as u8));
                }
            }
        }
        let mut neighbours = vec![[u32::MAX; 3]; triangles];
        for sides in edges.values() {
            if let [(t0, k0), (t1, k1)] = sides[..] {
                neighbours[t0 as usize][k0 as usize] = t1;
                neighbours[t1 as usize][k1 as usize] = t0;
            }
        }
        Self {
            corners,
            normals,
            area,
            neighbours,
        }
    }

    /// Splits `triangles` into connected groups whose normals lie within the cone
    /// `dot >= cos_limit` around their seed's (the largest unassigned triangle). Degenerate
    /// triangles join whichever group reaches them: they cover no area to overlap with.
    fn grow(&self, triangles: &[u32], cos_limit: f64) -> Vec<Vec<u32>> {
        // 0: not in this set, 1: waiting, 2: taken.
        let mut state: HashMap<u32, u8> = triangles.iter().map(|&t| (t, 1)).collect();
        let mut seeds = triangles.to_vec();
        seeds.sort_by(|&a, &b| self.area[b as usize].total_cmp(&self.area[a as usize]));
        let mut groups = Vec::new();
        for seed in seeds {
            if state[&seed] != 1 {
                continue;
            }
            let axis = self.normals[seed as usize];
            let mut group = vec![seed];
            state.insert(seed, 2);
            let mut k = 0;
            while k < group.len() {
                let t = group[k] as usize;
                k += 1;
                for &n in &self.neighbours[t] {
                    if state.get(&n) != Some(&1) {
                        continue;
                    }
                    let normal = self.normals[n as usize];
                    if normal == DVec3::ZERO || normal.dot(axis) >= cos_limit {
                        state.insert(n, 2);
                        group.push(n);
                    }
                }
            }
            groups.push(group);
        }
        groups
    }
}

/// Projects `group` on the plane of its area-weighted normal, turned so its bounding
/// rectangle is the smallest over the convex hull's edge directions and lies wide.
fn flatten(mesh: &Adjacency, group: &[u32]) -> Chart {
    let mut axis = DVec3::ZERO;
    for &t in group {
        axis += mesh.normals[t as usize] * mesh.area[t as usize];
    }
    let axis = axis
        .try_normalize()
        .or_else(|| {
            group
                .iter()
                .map(|&t| mesh.normals[t as usize])
                .find(|n| *n != DVec3::ZERO)
        })
        .unwrap_or(DVec3::Z);
    let e1 = axis.any_orthonormal_vector();
    let e2 = axis.cross(e1);
    let mut corners: Vec<[DVec2; 3]> = group
        .iter()
        .map(|&t| mesh.corners[t as usize].map(|p| DVec2::new(p.dot(e1), p.dot(e2))))
        .collect();
    let points: Vec<DVec2> = corners.iter().flatten().copied().collect();
    let hull = convex_hull(&points);
    // The best direction for the rectangle's u axis.
    let mut best = (f64::INFINITY, DVec2::X);
    for k in 0..hull.len() {
        let Some(dir) = (hull[(k + 1) % hull.len()] - hull[k]).try_normalize() else {
            continue;
        };
        let (lo, hi) = extent(&hull, dir);
        let area = (hi - lo).x * (hi - lo).y;
        if area < best.0 {
            best = (area, dir);
        }
    }
    let mut dir = best.1;
    let (lo, hi) = extent(&hull, dir);
    if (hi - lo).y > (hi - lo).x {
        dir = dir.perp();
    }
    let (lo, hi) = extent(&points, dir);
    let rotate = |p: DVec2| DVec2::new(p.dot(dir), p.dot(dir.perp())) - lo;
    for c in &mut corners {
        *c = c.map(rotate);
    }
    Chart {
        triangles: group.to_vec(),
        corners,
        size: hi - lo,
    }
}

/// Bounds of `points` in the frame (dir, dir.perp()).
fn extent(points: &[DVec2], dir: DVec2) -> (DVec2, DVec2) {
    let mut lo = DVec2::splat(f64::INFINITY);
    let mut hi = DVec2::splat(f64::NEG_INFINITY);
    for p in points {
        let q = DVec2::new(p.dot(dir), p.dot(dir.perp()));
        lo = lo.min(q);
        hi = hi.max(q);
    }
    (lo, hi)
}

/// Convex hull, counter-clockwise (Andrew's monotone chain).
fn convex_hull(points: &[DVec2]) -> Vec<DVec2> {
    let mut p = points.to_vec();
    p.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let turn = |o: DVec2, a: DVec2, b: DVec2| (a - o).perp_dot(b - o);
    let mut hull: Vec<DVec2> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &DVec2>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for &q in iter {
            while hull.len() >= start + 2
                && turn(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0
            {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

/// Whether any two triangles' interiors overlap (by more than a relative 1e-9 of the chart's
/// size), tested pairwise within the cells of a uniform grid over the chart.
pub fn overlaps(triangles: &[[DVec2; 3]]) -> bool {
    if triangles.len() < 2 {
        return false;
    }
    let mut lo = DVec2::splat(f64::INFINITY);
    let mut hi = DVec2::splat(f64::NEG_INFINITY);
    for t in triangles {
        for p in t {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
    }
    let span = (hi - lo).max(DVec2::splat(1e-30));
    let eps = 1e-9 * span.max_element();
    // About one triangle per cell.
    let cells = (triangles.len() as f64).sqrt().ceil().clamp(1.0, 1024.0) as usize;
    let cell_of = |p: DVec2| -> (usize, usize) {
        let c = ((p - lo) / span * cells as f64).floor();
        (
            (c.x.max(0.0) as usize).min(cells - 1),
            (c.y.max(0.0) as usize).min(cells - 1),
        )
    };
    let mut grid: Vec<Vec<u32>> = vec![Vec::new(); cells * cells];
    for (i, t) in triangles.iter().enumerate() {
        let a = cell_of(t[0].min(t[1]).min(t[2]));
        let b = cell_of(t[0].max(t[1]).max(t[2]));
        for y in a.1..=b.1 {
            for x in a.0..=b.0 {
                let cell = &mut grid[y * cells + x];
                if cell
                    .iter()
                    .any(|&j| triangles_overlap(t, &triangles[j as usize], eps))
                {
                    return true;
                }
                cell.push(i as u32);
            }
        }
    }
    false
}

/// Separating-axis test of two triangles' interiors: they overlap when no edge normal of
/// either separates them by more than `-eps` (touching along an edge or at a corner is not
/// overlap). Degenerate triangles overlap nothing.
pub fn triangles_overlap(a: &[DVec2; 3], b: &[DVec2; 3], eps: f64) -> bool {
    let area = |t: &[DVec2; 3]| (t[1] - t[0]).perp_dot(t[2] - t[0]).abs();
    if area(a) <= eps * eps || area(b) <= eps * eps {
        return false;
    }
    for t in [a, b] {
        for k in 0..3 {
            let Some(n) = (t[(k + 1) % 3] - t[k]).perp().try_normalize() else {
                continue;
            };
            let project = |s: &[DVec2; 3]| {
                let d = s.map(|p| p.dot(n));
                (d[0].min(d[1]).min(d[2]), d[0].max(d[1]).max(d[2]))
            };
            let (a0, a1) = project(a);
            let (b0, b1) = project(b);
            if a1 <= b0 + eps || b1 <= a0 + eps {
                return false;
            }
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, y: f64) -> DVec2 {
        DVec2::new(x, y)
    }

    #[test]
    fn triangles_sharing_an_edge_or_corner_do_not_overlap_but_crossing_ones_do() {
        let a = [v(0.0, 0.0), v(1.0, 0.0), v(0.0, 1.0)];
        let edge = [v(1.0, 0.0), v(1.0, 1.0), v(0.0, 1.0)];
        let corner = [v(1.0, 0.0), v(2.0, 0.0), v(2.0, 1.0)];
        let crossing = [v(0.2, 0.2), v(2.0, 0.2), v(0.2, 2.0)];
        assert!(!triangles_overlap(&a, &edge, 1e-9));
        assert!(!triangles_overlap(&a, &corner, 1e-9));
        assert!(triangles_overlap(&a, &crossing, 1e-9));
        assert!(!overlaps(&[a, edge, corner]));
        assert!(overlaps(&[a, edge, corner, crossing]));
    }

    /// A unit cube as 12 triangles, outward and counter-clockwise.
    fn cube() -> (Vec<Vec3>, Vec<u32>) {
        let mut positions = Vec::new();
        let mut indices = Vec::new();
        for axis in 0..3 {
            for sign in [-1.0f32, 1.0] {
                let n =
                    Vec3::from_array(std::array::from_fn(|k| if k == axis { sign } else { 0.0 }));
                let u = Vec3::from_array(std::array::from_fn(|k| {
                    if k == (axis + 1) % 3 {
                        1.0
                    } else {
                        0.0
                    }
                }));
                let w = n.cross(u);
                let base = positions.len() as u32;
                for (s, t) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                    positions.push(0.5 * (n + u * s + w * t));
                }
                indices.extend([0, 1, 2, 0, 2, 3].map(|i| base + i));
            }
        }
        (positions, indices)
    }

    #[test]
    fn a_cube_gives_six_unit_charts() {
        let (p, ix) = cube();
        let charts = charts(&p, &ix);
        assert_eq!(charts.len(), 6, "{charts:?}");
        for c in &charts {
            assert_eq!(c.triangles.len(), 2);
            assert!(
                (c.size - DVec2::ONE).abs().max_element() < 1e-6,
                "{:?}",
                c.size
            );
        }
    }

    #[test]
    fn a_helix_strip_that_wraps_over_itself_is_split_until_no_chart_overlaps() {
        // A ramp winding twice around the z axis, rising slowly: every normal is nearly +z,
        // so one cone would take it all, and its projection overlaps itself.
        let (mut p, mut ix) = (Vec::new(), Vec::new());
        let steps = 96;
        for i in 0..=steps {
            let a = 4.0 * std::f32::consts::PI * i as f32 / steps as f32;
            let (s, c) = a.sin_cos();
            let z = 0.02 * i as f32;
            p.push(Vec3::new(c, s, z));
            p.push(Vec3::new(2.0 * c, 2.0 * s, z));
        }
        for i in 0..steps as u32 {
            let (a, b, c, d) = (2 * i, 2 * i + 1, 2 * i + 2, 2 * i + 3);
            ix.extend([a, b, d, a, d, c]);
        }
        let charts = charts(&p, &ix);
        assert!(charts.len() >= 2, "{} charts", charts.len());
        let total: usize = charts.iter().map(|c| c.triangles.len()).sum();
        assert_eq!(total, 2 * steps);
        for c in &charts {
            assert!(
                !overlaps(&c.corners),
                "a chart of {} triangles overlaps",
                c.triangles.len()
            );
        }
    }

    #[test]
    fn sphere_charts_stay_within_the_cone_stretch() {
        let sphere = crate::scene::library::uv_sphere(Vec3::ZERO, 1.0, 48, 24, 0);
        let p: Vec<Vec3> = sphere.positions.iter().map(|&q| Vec3::from(q)).collect();
        let ix = sphere.indices;
        let charts = charts(&p, &ix);
        let mut flat = 0.0;
        for c in &charts {
            assert!(!overlaps(&c.corners));
            flat += c
                .corners
                .iter()
                .map(|t| 0.5 * (t[1] - t[0]).perp_dot(t[2] - t[0]).abs())
                .sum::<f64>();
        }
        let world: f64 = ix
            .chunks_exact(3)
            .map(|t| {
                let [a, b, c] = [t[0], t[1], t[2]].map(|i| p[i as usize].as_dvec3());
                0.5 * (b - a).cross(c - a).length()
            })
            .sum();
        let ratio = flat / world;
        assert!(
            ratio > CONE_DEGREES.to_radians().cos() && ratio <= 1.0 + 1e-9,
            "flattened / world area {ratio}, {} charts",
            charts.len()
        );
        // 2 208 triangles; measured 74 charts (greedy caps and the slivers between them).
        assert!(charts.len() <= 80, "{} charts", charts.len());
    }
}
