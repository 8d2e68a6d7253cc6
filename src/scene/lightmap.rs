//! Light-map texel coverage in UV space, and overlap checks between charts.
//!
//! A texel is *covered* when any triangle's TEXCOORD_1 footprint touches its square
//! (conservative rasterization), so texels along chart edges that only part of a triangle
//! reaches still count: those are exactly the texels bundle fragments can land in. Overlap
//! between nodes sharing an atlas is judged on texel centres (strictly inside, by a small
//! margin), so charts that merely touch are not reported.

use anyhow::{bail, Result};
use glam::{Vec2, Vec3};

use super::Scene;

/// Coverage mask per light map, row y = 0 first; `true` where geometry touches the texel.
pub fn coverage(scene: &Scene) -> Result<Vec<Vec<bool>>> {
    let mut masks: Vec<Vec<bool>> = scene
        .lightmaps
        .iter()
        .map(|lm| vec![false; lm.texel_count()])
        .collect();
    // Which node's chart holds each texel centre (for overlap between nodes).
    let mut owners: Vec<Vec<u32>> = scene
        .lightmaps
        .iter()
        .map(|lm| vec![u32::MAX; lm.texel_count()])
        .collect();
    let mut node_ids: Vec<&str> = Vec::new();

    for instance in &scene.instances {
        let Some(map) = instance.lightmap else {
            continue; // no light map: no texels to cover
        };
        let lm = &scene.lightmaps[map];
        let (w, h) = (lm.width, lm.height);
        let scale = Vec2::new(w as f32, h as f32);
        let node_id = match node_ids.iter().position(|n| *n == instance.node) {
            Some(i) => i as u32,
            None => {
                node_ids.push(&instance.node);
                (node_ids.len() - 1) as u32
            }
        };
        let mask = &mut masks[map];
        let owner = &mut owners[map];
        for tri in instance.indices.chunks_exact(3) {
            let t = [tri[0], tri[1], tri[2]].map(|i| instance.lightmap_uvs[i as usize] * scale);
            for (x, y) in touched_texels(t, w, h) {
                let i = (y * w + x) as usize;
                mask[i] = true;
                let centre = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                if point_strictly_inside(t, centre) {
                    let previous = owner[i];
                    if previous != u32::MAX && previous != node_id {
                        bail!(
                            "light map '{}': the TEXCOORD_1 charts of nodes '{}' and '{}' overlap (texel {x}, {y}); nodes sharing an atlas need disjoint charts",
                            lm.name, node_ids[previous as usize], instance.node
                        );
                    }
                    owner[i] = node_id;
                }
            }
        }
    }
    Ok(masks)
}

/// Overlap inside one node's charts (`instances` are its primitives in one `w` × `h` map):
/// the number of texel centres strictly inside two of its triangles, and the first such
/// texel. The same rule as between nodes in [`coverage`], applied between triangles.
pub fn overlap_within(instances: &[&super::Instance], w: u32, h: u32) -> Option<(usize, [u32; 2])> {
    let scale = Vec2::new(w as f32, h as f32);
    let mut owner = vec![u32::MAX; w as usize * h as usize];
    let mut found: Option<(usize, [u32; 2])> = None;
    let mut triangle = 0u32;
    for instance in instances {
        for tri in instance.indices.chunks_exact(3) {
            let t = [tri[0], tri[1], tri[2]].map(|i| instance.lightmap_uvs[i as usize] * scale);
            for (x, y) in touched_texels(t, w, h) {
                let centre = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                if point_strictly_inside(t, centre) {
                    let i = (y * w + x) as usize;
                    if owner[i] != u32::MAX && owner[i] != triangle {
                        let f = found.get_or_insert((0, [x, y]));
                        f.0 += 1;
                    }
                    owner[i] = triangle;
                }
            }
            triangle += 1;
        }
    }
    found
}

/// The texel G-buffer: for every texel of every light map (in [`Scene::lightmaps`] order,
/// row y = 0 first), the surface point it stands for. Passes that work per texel (direct
/// light) read it instead of rasterizing the scene in UV space on the GPU.
#[derive(Clone, Debug, Default)]
pub struct TexelGbuffer {
    /// World position (xyz) and the texel's side in world units (w).
    pub positions: Vec<[f32; 4]>,
    /// Front-face geometric normal (xyz); w = 1 for covered texels, 0 for empty ones.
    pub normals: Vec<[f32; 4]>,
}

impl TexelGbuffer {
    pub fn is_covered(&self, texel: usize) -> bool {
        self.normals[texel][3] != 0.0
    }

    /// Median world size of the covered texels (0 when none is covered).
    pub fn median_texel_size(&self) -> f32 {
        let mut sizes: Vec<f32> = (0..self.positions.len())
            .filter(|&i| self.is_covered(i))
            .map(|i| self.positions[i][3])
            .collect();
        if sizes.is_empty() {
            return 0.0;
        }
        let mid = sizes.len() / 2;
        *sizes.select_nth_unstable_by(mid, f32::total_cmp).1
    }
}

/// Builds the [`TexelGbuffer`] by conservative rasterization in UV space: the same texels
/// [`coverage`] marks. A texel stands for the point of its triangles nearest its centre in
/// UV (the centre itself when a triangle contains it, else the nearest point of the
/// nearest triangle, so edge texels only partly covered sit on the surface, never beside
/// it). The normal is the triangle's geometric front-face normal, which is what bundle
/// fragments' facing uses too.
pub fn texel_gbuffer(scene: &Scene) -> TexelGbuffer {
    let total = scene.texel_count();
    let mut out = TexelGbuffer {
        positions: vec![[0.0; 4]; total],
        normals: vec![[0.0; 4]; total],
    };
    // Texels a triangle only touches keep the point of it nearest their centre; the others
    // get the centroid of their footprint (texel square ∩ triangles, area-weighted), the
    // surface the texel's value stands for. For a texel along a chart edge that is not its
    // centre, and the edge point nearest the centre lies on the crease itself (where a floor
    // meets a wall), which samples the light of neither surface well.
    let mut best = vec![f32::INFINITY; total];
    let mut footprint = vec![Footprint::default(); total];
    let mut first_texel = Vec::with_capacity(scene.lightmaps.len());
    let mut offset = 0usize;
    for lm in &scene.lightmaps {
        first_texel.push(offset);
        offset += lm.texel_count();
    }

    for instance in &scene.instances {
        let Some(map) = instance.lightmap else {
            continue; // no light map: no texels to stand for
        };
        let lm = &scene.lightmaps[map];
        let (w, h) = (lm.width, lm.height);
        let scale = Vec2::new(w as f32, h as f32);
        let base = first_texel[map];
        for tri in instance.indices.chunks_exact(3) {
            let uv = [tri[0], tri[1], tri[2]].map(|i| instance.lightmap_uvs[i as usize] * scale);
            let p = [tri[0], tri[1], tri[2]].map(|i| instance.positions[i as usize]);
            let cross = (p[1] - p[0]).cross(p[2] - p[0]);
            let uv_area = 0.5 * (uv[1] - uv[0]).perp_dot(uv[2] - uv[0]).abs();
            if cross.length_squared() == 0.0 || uv_area < 1e-12 || !cross.is_finite() {
                continue;
            }
            let normal = cross.normalize();
            // Texels per world area is constant over a triangle: its side in world units.
            let texel_size = (0.5 * cross.length() / uv_area).sqrt();
            let world =
                |bary: [f32; 3]| -> Vec3 { p[0] * bary[0] + p[1] * bary[1] + p[2] * bary[2] };
            for (x, y) in touched_texels(uv, w, h) {
                let centre = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                let (point, bary) = closest_point_in_triangle(uv, centre);
                let distance = point.distance(centre);
                let i = base + (y * w + x) as usize;
                if distance < best[i] {
                    best[i] = distance;
                    let world = world(bary);
                    out.positions[i] = [world.x, world.y, world.z, texel_size];
                    out.normals[i] = [normal.x, normal.y, normal.z, 1.0];
                }
                let (area, centroid) = clipped_to_texel(uv, x, y);
                if area > 0.0 {
                    let f = &mut footprint[i];
                    f.area += area;
                    f.position += world(barycentric(uv, centroid)) * area;
                    f.normal += normal * area;
                    f.size += texel_size * area;
                }
            }
        }
    }
    for (i, f) in footprint.iter().enumerate() {
        if f.area > MIN_FOOTPRINT {
            let position = f.position / f.area;
            let normal = f
                .normal
                .normalize_or(Vec3::from_slice(&out.normals[i][..3]));
            out.positions[i] = [position.x, position.y, position.z, f.size / f.area];
            out.normals[i] = [normal.x, normal.y, normal.z, 1.0];
        }
    }
    out
}

/// Footprints smaller than this (texel areas) are touches, not coverage, for the G-buffer.
const MIN_FOOTPRINT: f32 = 1e-6;

/// Area-weighted sums over the part of a texel the triangles cover.
#[derive(Clone, Copy, Default)]
struct Footprint {
    area: f32,
    position: Vec3,
    normal: Vec3,
    size: f32,
}

/// Barycentric coordinates of `q` in triangle `t` (which must have area).
pub(super) fn barycentric(t: [Vec2; 3], q: Vec2) -> [f32; 3] {
    let area = (t[1] - t[0]).perp_dot(t[2] - t[0]);
    let b1 = (q - t[0]).perp_dot(t[2] - t[0]) / area;
    let b2 = (t[1] - t[0]).perp_dot(q - t[0]) / area;
    [1.0 - b1 - b2, b1, b2]
}

/// Area and centroid of triangle `t` clipped to texel (x, y) (texel units), by
/// Sutherland–Hodgman against the square's four sides.
fn clipped_to_texel(t: [Vec2; 3], x: u32, y: u32) -> (f32, Vec2) {
    let (x0, y0) = (x as f32, y as f32);
    // Each side as (axis, bound, keep the side where coordinate >= bound?).
    let sides = [
        (0, x0, true),
        (0, x0 + 1.0, false),
        (1, y0, true),
        (1, y0 + 1.0, false),
    ];
    let mut polygon: Vec<Vec2> = t.to_vec();
    for (axis, bound, above) in sides {
        let inside = |p: Vec2| {
            if above {
                p[axis] >= bound
            } else {
                p[axis] <= bound
            }
        };
        let mut clipped = Vec::with_capacity(polygon.len() + 1);
        for k in 0..polygon.len() {
            let (a, b) = (polygon[k], polygon[(k + 1) % polygon.len()]);
            if inside(a) {
                clipped.push(a);
            }
            if inside(a) != inside(b) {
                let s = (bound - a[axis]) / (b[axis] - a[axis]);
                clipped.push(a + (b - a) * s);
            }
        }
        polygon = clipped;
        if polygon.len() < 3 {
            return (0.0, Vec2::ZERO);
        }
    }
    // Shoelace area and centroid, relative to the first vertex for precision.
    let origin = polygon[0];
    let (mut twice_area, mut weighted) = (0.0f32, Vec2::ZERO);
    for k in 1..polygon.len() - 1 {
        let (a, b) = (polygon[k] - origin, polygon[k + 1] - origin);
        let cross = a.perp_dot(b);
        twice_area += cross;
        weighted += (a + b) * cross;
    }
    if twice_area.abs() <= f32::EPSILON {
        return (0.0, Vec2::ZERO);
    }
    (
        0.5 * twice_area.abs(),
        origin + weighted / (3.0 * twice_area),
    )
}

/// Texels (x, y) of a `w` × `h` map whose square the triangle `t` (in texel units) touches:
/// conservative rasterization, the one definition of coverage every pass shares.
pub(super) fn touched_texels(t: [Vec2; 3], w: u32, h: u32) -> impl Iterator<Item = (u32, u32)> {
    let scale = Vec2::new(w as f32, h as f32);
    let lo = t[0].min(t[1]).min(t[2]).floor().max(Vec2::ZERO);
    let hi = t[0].max(t[1]).max(t[2]).ceil().min(scale);
    let (x0, y0, x1, y1) = (lo.x as u32, lo.y as u32, hi.x as u32, hi.y as u32);
    (y0..y1.max(y0 + 1).min(h))
        .flat_map(move |y| (x0..x1.max(x0 + 1).min(w)).map(move |x| (x, y)))
        .filter(move |&(x, y)| {
            let cell = Vec2::new(x as f32, y as f32);
            triangle_overlaps_box(t, cell, cell + Vec2::ONE)
        })
}

/// The point of triangle `t` nearest `p` and its barycentric coordinates.
pub(super) fn closest_point_in_triangle(t: [Vec2; 3], p: Vec2) -> (Vec2, [f32; 3]) {
    let inside = barycentric(t, p);
    if inside.iter().all(|&b| b >= 0.0) {
        return (p, inside);
    }
    let mut best = (f32::INFINITY, t[0], [1.0, 0.0, 0.0]);
    for i in 0..3 {
        let (a, b) = (t[i], t[(i + 1) % 3]);
        let e = b - a;
        let s = ((p - a).dot(e) / e.length_squared().max(1e-30)).clamp(0.0, 1.0);
        let q = a + e * s;
        let d = q.distance_squared(p);
        if d < best.0 {
            let mut w = [0.0f32; 3];
            w[i] = 1.0 - s;
            w[(i + 1) % 3] = s;
            best = (d, q, w);
        }
    }
    (best.1, best.2)
}

/// Separating-axis test of a triangle against an axis-aligned box.
fn triangle_overlaps_box(t: [Vec2; 3], bmin: Vec2, bmax: Vec2) -> bool {
    let tmin = t[0].min(t[1]).min(t[2]);
    let tmax = t[0].max(t[1]).max(t[2]);
    if tmax.x < bmin.x || tmin.x > bmax.x || tmax.y < bmin.y || tmin.y > bmax.y {
        return false;
    }
    let center = (bmin + bmax) * 0.5;
    let half = (bmax - bmin) * 0.5;
    for i in 0..3 {
        let e = t[(i + 1) % 3] - t[i];
        let n = Vec2::new(-e.y, e.x);
        let proj = t.map(|p| n.dot(p));
        let (pmin, pmax) = (
            proj[0].min(proj[1]).min(proj[2]),
            proj[0].max(proj[1]).max(proj[2]),
        );
        let c = n.dot(center);
        let r = n.x.abs() * half.x + n.y.abs() * half.y;
        if pmax < c - r || pmin > c + r {
            return false;
        }
    }
    true
}

/// `p` lies inside the triangle by more than a thousandth of a texel from every edge.
fn point_strictly_inside(t: [Vec2; 3], p: Vec2) -> bool {
    let area = (t[1] - t[0]).perp_dot(t[2] - t[0]);
    if area.abs() < 1e-12 {
        return false;
    }
    let sign = area.signum();
    (0..3).all(|i| {
        let a = t[i];
        let e = t[(i + 1) % 3] - a;
        let len = e.length();
        len > 0.0 && sign * e.perp_dot(p - a) / len > 1e-3
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closest_point_is_the_point_itself_inside_and_on_an_edge_outside() {
        let t = tri([0.0, 0.0], [4.0, 0.0], [0.0, 4.0]);
        let (q, b) = closest_point_in_triangle(t, Vec2::new(1.0, 1.0));
        assert_eq!(q, Vec2::new(1.0, 1.0));
        assert!((b[0] - 0.5).abs() < 1e-6 && (b[1] - 0.25).abs() < 1e-6);
        // Beyond the hypotenuse: the nearest point is its foot on x + y = 4.
        let (q, b) = closest_point_in_triangle(t, Vec2::new(3.0, 3.0));
        assert!((q - Vec2::new(2.0, 2.0)).length() < 1e-5, "{q}");
        assert!(b[0].abs() < 1e-6 && (b[1] - 0.5).abs() < 1e-6);
        // Below the bottom edge, past its end: the vertex.
        let (q, _) = closest_point_in_triangle(t, Vec2::new(5.0, -1.0));
        assert!((q - Vec2::new(4.0, 0.0)).length() < 1e-5);
    }

    #[test]
    fn clipping_gives_the_covered_part_and_its_centroid() {
        // Inside: the whole texel, centred.
        let big = tri([-5.0, -5.0], [10.0, -5.0], [-5.0, 10.0]);
        let (a, c) = clipped_to_texel(big, 1, 1);
        assert!((a - 1.0).abs() < 1e-5 && (c - Vec2::splat(1.5)).length() < 1e-5);
        // The diagonal x + y = 1 halves texel (0, 0): area 1/2, centroid (1/3, 1/3).
        let half = tri([0.0, 0.0], [1.0, 0.0], [0.0, 1.0]);
        let (a, c) = clipped_to_texel(half, 0, 0);
        assert!((a - 0.5).abs() < 1e-6 && (c - Vec2::splat(1.0 / 3.0)).length() < 1e-5);
        // A chart edge through the middle of a texel: the covered half's centre.
        let left = tri([-4.0, -4.0], [0.5, -4.0], [0.5, 8.0]);
        let (a, c) = clipped_to_texel(left, 0, 0);
        assert!(
            (a - 0.5).abs() < 1e-5 && (c - Vec2::new(0.25, 0.5)).length() < 1e-4,
            "{a} {c}"
        );
        // Disjoint: nothing.
        assert_eq!(clipped_to_texel(half, 3, 3).0, 0.0);
    }

    fn tri(a: [f32; 2], b: [f32; 2], c: [f32; 2]) -> [Vec2; 3] {
        [Vec2::from(a), Vec2::from(b), Vec2::from(c)]
    }

    #[test]
    fn box_test_is_conservative_and_separates() {
        let t = tri([0.0, 0.0], [4.0, 0.0], [0.0, 4.0]);
        assert!(triangle_overlaps_box(
            t,
            Vec2::new(1.0, 1.0),
            Vec2::new(2.0, 2.0)
        ));
        // Touched only at a corner by the hypotenuse x + y = 4 at (2, 2).
        assert!(triangle_overlaps_box(
            t,
            Vec2::new(2.0, 2.0),
            Vec2::new(3.0, 3.0)
        ));
        // Beyond the hypotenuse.
        assert!(!triangle_overlaps_box(
            t,
            Vec2::new(2.5, 2.5),
            Vec2::new(3.5, 3.5)
        ));
        assert!(!triangle_overlaps_box(
            t,
            Vec2::new(5.0, 0.0),
            Vec2::new(6.0, 1.0)
        ));
    }

    #[test]
    fn centres_on_shared_edges_belong_to_neither_triangle() {
        let a = tri([0.0, 0.0], [2.0, 0.0], [0.0, 2.0]);
        let b = tri([2.0, 0.0], [2.0, 2.0], [0.0, 2.0]);
        let on_edge = Vec2::new(1.0, 1.0);
        assert!(!point_strictly_inside(a, on_edge) && !point_strictly_inside(b, on_edge));
        assert!(point_strictly_inside(a, Vec2::new(0.5, 0.5)));
        assert!(point_strictly_inside(b, Vec2::new(1.5, 1.5)));
    }
}
