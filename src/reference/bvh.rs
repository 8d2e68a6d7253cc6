//! A bounding-volume hierarchy over triangles in f64, for the reference path tracer.
//!
//! Built with binned SAH (16 bins on each axis, the cheapest split of the three taken,
//! leaves where splitting would not pay), children stored next to each other, and traversed
//! iteratively with a small stack, nearer child first. The triangle test is Möller–Trumbore in
//! f64 with a hair of tolerance on the barycentric bounds (1e-12), so a ray through a shared
//! edge hits at least one of the two triangles; the slab test widens each box's far distance by
//! a relative 1e-12 so rounding cannot prune the box that holds the closest hit. Nothing here
//! offsets ray origins: callers do that along the geometric normal (see `super::Tracer`).
//!
//! Triangles keep the index they were given (`Hit::triangle`), whatever order the leaves
//! store them in.

use glam::DVec3;

/// Barycentric slack of the triangle test: a point this far outside an edge still hits.
const EDGE_TOLERANCE: f64 = 1e-12;
/// Most triangles in a leaf when a split is still possible.
const MAX_LEAF: usize = 8;
/// SAH bins per axis.
const BINS: usize = 16;
/// Cost of visiting a node relative to one triangle test.
const TRAVERSAL_COST: f64 = 1.0;
/// Depth of the traversal stack, and so the deepest the builder goes (a node this deep stays
/// a leaf); binned SAH trees over realistic scenes are far shallower.
const STACK: usize = 64;

/// A ray `origin + t·dir` for `t` in `(0, t_max)`; `dir` need not be unit length (`t` is in
/// units of it).
#[derive(Clone, Copy, Debug)]
pub struct Ray {
    pub origin: DVec3,
    pub dir: DVec3,
}

/// The closest intersection along a ray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub t: f64,
    /// Index of the triangle in the slice given to [`Bvh::build`].
    pub triangle: u32,
}

#[derive(Clone, Copy, Debug)]
struct Triangle {
    p0: DVec3,
    e1: DVec3,
    e2: DVec3,
    id: u32,
}

impl Triangle {
    fn new(p: [DVec3; 3], id: u32) -> Self {
        Self {
            p0: p[0],
            e1: p[1] - p[0],
            e2: p[2] - p[0],
            id,
        }
    }

    /// Möller–Trumbore, both sides; `t` in `(0, t_max)`.
    fn intersect(&self, ray: &Ray, t_max: f64) -> Option<f64> {
        let pvec = ray.dir.cross(self.e2);
        let det = self.e1.dot(pvec);
        if det.abs() < 1e-300 || !det.is_finite() {
            return None; // parallel to the plane (or degenerate)
        }
        let inv = 1.0 / det;
        let tvec = ray.origin - self.p0;
        let u = tvec.dot(pvec) * inv;
        if !(-EDGE_TOLERANCE..=1.0 + EDGE_TOLERANCE).contains(&u) {
            return None;
        }
        let qvec = tvec.cross(self.e1);
        let v = ray.dir.dot(qvec) * inv;
        if v < -EDGE_TOLERANCE || u + v > 1.0 + EDGE_TOLERANCE {
            return None;
        }
        let t = self.e2.dot(qvec) * inv;
        (t > 0.0 && t < t_max).then_some(t)
    }
}

#[derive(Clone, Copy, Debug)]
struct Bounds {
    min: DVec3,
    max: DVec3,
}

impl Bounds {
    const EMPTY: Self = Self {
        min: DVec3::INFINITY,
        max: DVec3::NEG_INFINITY,
    };

    fn grow(&mut self, p: DVec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }

    fn union(mut self, other: &Self) -> Self {
        self.min = self.min.min(other.min);
        self.max = self.max.max(other.max);
        self
    }

    fn half_area(&self) -> f64 {
        let d = (self.max - self.min).max(DVec3::ZERO);
        d.x * d.y + d.y * d.z + d.z * d.x
    }

    /// Entry distance of the ray into the box if it enters before `t_max`. Axes where the
    /// ray is parallel and starts on a slab plane give NaN, which `f64::min`/`max` ignore, so
    /// such an axis simply does not constrain the interval (conservative).
    fn entry(&self, origin: DVec3, inv_dir: DVec3, t_max: f64) -> Option<f64> {
        let t0 = (self.min - origin) * inv_dir;
        let t1 = (self.max - origin) * inv_dir;
        let lo = t0.min(t1);
        let hi = t0.max(t1);
        let near = lo.x.max(lo.y).max(lo.z).max(0.0);
        let far = hi.x.min(hi.y).min(hi.z).min(t_max) * (1.0 + 1e-12);
        (near <= far).then_some(near)
    }
}

/// A node: a leaf holds `count > 0` triangles from `start`; an interior node (`count == 0`)
/// has its children at `start` and `start + 1`.
#[derive(Clone, Copy, Debug)]
struct Node {
    bounds: Bounds,
    start: u32,
    count: u32,
}

/// The hierarchy and its triangles (in leaf order).
#[derive(Clone, Debug)]
pub struct Bvh {
    nodes: Vec<Node>,
    triangles: Vec<Triangle>,
}

impl Bvh {
    /// Builds over `triangles`; [`Hit::triangle`] indexes this slice.
    pub fn build(triangles: &[[DVec3; 3]]) -> Self {
        let mut tris: Vec<Triangle> = triangles
            .iter()
            .enumerate()
            .map(|(i, p)| Triangle::new(*p, i as u32))
            .collect();
        let centroids: Vec<DVec3> = triangles
            .iter()
            .map(|p| (p[0] + p[1] + p[2]) / 3.0)
            .collect();
        let mut order: Vec<u32> = (0..tris.len() as u32).collect();
        let mut nodes = vec![Node {
            bounds: Bounds::EMPTY,
            start: 0,
            count: tris.len() as u32,
        }];
        // Nodes to split, as (node index, first, count over `order`, depth).
        let mut pending = vec![(0usize, 0usize, tris.len(), 0usize)];
        while let Some((node, first, count, depth)) = pending.pop() {
            let items = &mut order[first..first + count];
            let mut bounds = Bounds::EMPTY;
            for &i in items.iter() {
                for p in triangles[i as usize] {
                    bounds.grow(p);
                }
            }
            nodes[node].bounds = bounds;
            nodes[node].start = first as u32;
            nodes[node].count = count as u32;
            if depth + 1 >= STACK {
                continue;
            }
            let Some(left_count) = split(items, triangles, &centroids, &bounds) else {
                continue;
            };
            let left = nodes.len();
            nodes.push(nodes[node]);
            nodes.push(nodes[node]);
            nodes[node].start = left as u32;
            nodes[node].count = 0;
            pending.push((left, first, left_count, depth + 1));
            pending.push((left + 1, first + left_count, count - left_count, depth + 1));
        }
        let by_id = tris.clone();
        for (slot, &i) in tris.iter_mut().zip(&order) {
            *slot = by_id[i as usize];
        }
        Self {
            nodes,
            triangles: tris,
        }
    }

    /// The closest hit with `t` in `(0, t_max)`.
    #[cfg(test)]
    pub fn closest(&self, ray: &Ray, t_max: f64) -> Option<Hit> {
        self.closest_accepted(ray, t_max, |_, _| true)
    }

    /// The closest hit with `t` in `(0, t_max)` that `accept(triangle, t)` keeps (cut-outs
    /// reject hits on their cut-away parts).
    pub fn closest_accepted(
        &self,
        ray: &Ray,
        t_max: f64,
        accept: impl Fn(u32, f64) -> bool,
    ) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        let mut t_best = t_max;
        self.traverse(ray, t_max, |tri, _| {
            if let Some(t) = tri.intersect(ray, t_best).filter(|&t| accept(tri.id, t)) {
                t_best = t;
                best = Some(Hit {
                    t,
                    triangle: tri.id,
                });
            }
            (false, t_best)
        });
        best
    }

    /// Whether anything is hit with `t` in `(0, t_max)`.
    #[cfg(test)]
    pub fn occluded(&self, ray: &Ray, t_max: f64) -> bool {
        self.occluded_accepted(ray, t_max, |_, _| true)
    }

    /// Whether anything that `accept(triangle, t)` keeps is hit with `t` in `(0, t_max)`.
    pub fn occluded_accepted(
        &self,
        ray: &Ray,
        t_max: f64,
        accept: impl Fn(u32, f64) -> bool,
    ) -> bool {
        let mut hit = false;
        self.traverse(ray, t_max, |tri, t| {
            hit = tri.intersect(ray, t).is_some_and(|t| accept(tri.id, t));
            (hit, t)
        });
        hit
    }

    /// Visits the triangles of every leaf the ray enters before the current `t_max`;
    /// `visit(triangle, t_max)` returns (stop, new t_max).
    fn traverse(
        &self,
        ray: &Ray,
        t_max: f64,
        mut visit: impl FnMut(&Triangle, f64) -> (bool, f64),
    ) {
        if self.triangles.is_empty() {
            return;
        }
        let inv_dir = ray.dir.recip();
        let mut t_max = t_max;
        let mut stack = [0u32; STACK];
        let mut len = 0usize;
        let mut node = &self.nodes[0];
        if node.bounds.entry(ray.origin, inv_dir, t_max).is_none() {
            return;
        }
        loop {
            if node.count > 0 {
                let start = node.start as usize;
                for tri in &self.triangles[start..start + node.count as usize] {
                    let (stop, t) = visit(tri, t_max);
                    if stop {
                        return;
                    }
                    t_max = t;
                }
            } else {
                let (a, b) = (node.start as usize, node.start as usize + 1);
                let ta = self.nodes[a].bounds.entry(ray.origin, inv_dir, t_max);
                let tb = self.nodes[b].bounds.entry(ray.origin, inv_dir, t_max);
                match (ta, tb) {
                    (Some(ta), Some(tb)) => {
                        let (near, far) = if ta <= tb { (a, b) } else { (b, a) };
                        stack[len] = far as u32;
                        len += 1;
                        node = &self.nodes[near];
                        continue;
                    }
                    (Some(_), None) => {
                        node = &self.nodes[a];
                        continue;
                    }
                    (None, Some(_)) => {
                        node = &self.nodes[b];
                        continue;
                    }
                    (None, None) => {}
                }
            }
            // Pop the next node the ray still reaches within the (possibly shrunk) t_max.
            loop {
                if len == 0 {
                    return;
                }
                len -= 1;
                let next = &self.nodes[stack[len] as usize];
                if next.bounds.entry(ray.origin, inv_dir, t_max).is_some() {
                    node = next;
                    break;
                }
            }
        }
    }
}

/// Chooses a binned-SAH split of `items` and partitions them in place; returns the size of
/// the left part, or `None` where a leaf is cheaper (or nothing separates the centroids).
fn split(
    items: &mut [u32],
    triangles: &[[DVec3; 3]],
    centroids: &[DVec3],
    bounds: &Bounds,
) -> Option<usize> {
    let count = items.len();
    if count <= 2 {
        return None;
    }
    let mut cbounds = Bounds::EMPTY;
    for &i in items.iter() {
        cbounds.grow(centroids[i as usize]);
    }
    let extent = cbounds.max - cbounds.min;
    let leaf_cost = count as f64;
    let parent_area = bounds.half_area();
    // (cost, axis, bin index of the first bin on the right)
    let mut best: Option<(f64, usize, usize)> = None;
    for axis in 0..3 {
        if extent[axis] <= 0.0 {
            continue;
        }
        let bin_of = |c: DVec3| {
            let f = (c[axis] - cbounds.min[axis]) / extent[axis] * BINS as f64;
            (f as usize).min(BINS - 1)
        };
        let mut bins = [(Bounds::EMPTY, 0usize); BINS];
        for &i in items.iter() {
            let b = &mut bins[bin_of(centroids[i as usize])];
            for p in triangles[i as usize] {
                b.0.grow(p);
            }
            b.1 += 1;
        }
        // Sweep from the right to get suffix areas and counts, then from the left.
        let mut right = [(0.0, 0usize); BINS];
        let (mut acc, mut n) = (Bounds::EMPTY, 0);
        for k in (1..BINS).rev() {
            acc = acc.union(&bins[k].0);
            n += bins[k].1;
            right[k] = (acc.half_area(), n);
        }
        let (mut acc, mut n) = (Bounds::EMPTY, 0);
        for k in 1..BINS {
            acc = acc.union(&bins[k - 1].0);
            n += bins[k - 1].1;
            let (right_area, right_n) = right[k];
            if n == 0 || right_n == 0 {
                continue;
            }
            let cost = TRAVERSAL_COST
                + (acc.half_area() * n as f64 + right_area * right_n as f64) / parent_area;
            if !matches!(best, Some((b, _, _)) if b <= cost) {
                best = Some((cost, axis, k));
            }
        }
    }
    let (cost, axis, k) = best?;
    if cost >= leaf_cost && count <= MAX_LEAF {
        return None;
    }
    let threshold = |c: DVec3| {
        let f = (c[axis] - cbounds.min[axis]) / extent[axis] * BINS as f64;
        (f as usize).min(BINS - 1) < k
    };
    let mut left = 0;
    for j in 0..count {
        if threshold(centroids[items[j] as usize]) {
            items.swap(left, j);
            left += 1;
        }
    }
    Some(left)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// SplitMix64, enough for test data.
    struct Rng(u64);

    impl Rng {
        fn f64(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        }

        fn vec(&mut self, scale: f64) -> DVec3 {
            DVec3::new(self.f64(), self.f64(), self.f64()) * 2.0 * scale - scale
        }
    }

    fn brute_force(tris: &[[DVec3; 3]], ray: &Ray) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        for (i, p) in tris.iter().enumerate() {
            let t_max = best.map_or(f64::INFINITY, |h| h.t);
            if let Some(t) = Triangle::new(*p, i as u32).intersect(ray, t_max) {
                best = Some(Hit {
                    t,
                    triangle: i as u32,
                });
            }
        }
        best
    }

    /// A soup of random small triangles plus a closed box around them (shared edges).
    fn test_triangles(rng: &mut Rng) -> Vec<[DVec3; 3]> {
        let mut tris = Vec::new();
        for _ in 0..2000 {
            let c = rng.vec(1.0);
            let size = 0.02 + 0.2 * rng.f64();
            tris.push([c + rng.vec(size), c + rng.vec(size), c + rng.vec(size)]);
        }
        let corner = |i: usize| {
            DVec3::new(
                if i & 1 == 0 { -1.5 } else { 1.5 },
                if i & 2 == 0 { -1.5 } else { 1.5 },
                if i & 4 == 0 { -1.5 } else { 1.5 },
            )
        };
        for (a, b, c, d) in [
            (0, 1, 3, 2),
            (4, 6, 7, 5),
            (0, 4, 5, 1),
            (2, 3, 7, 6),
            (0, 2, 6, 4),
            (1, 5, 7, 3),
        ] {
            tris.push([corner(a), corner(b), corner(c)]);
            tris.push([corner(a), corner(c), corner(d)]);
        }
        tris
    }

    #[test]
    fn closest_hits_match_brute_force() {
        let mut rng = Rng(7);
        let tris = test_triangles(&mut rng);
        let bvh = Bvh::build(&tris);
        let mut hits = 0;
        for k in 0..5000 {
            let origin = rng.vec(1.2);
            // Some rays along the axes, to exercise zero direction components.
            let dir = if k % 10 == 0 {
                DVec3::AXES[k / 10 % 3] * if k % 20 == 0 { 1.0 } else { -1.0 }
            } else {
                rng.vec(1.0)
            };
            let ray = Ray { origin, dir };
            let expected = brute_force(&tris, &ray);
            let got = bvh.closest(&ray, f64::INFINITY);
            assert_eq!(got, expected, "ray {k}: {ray:?}");
            // Every ray starts inside the closed box, so every ray hits something.
            assert!(got.is_some(), "ray {k} escaped the closed box");
            hits += 1;
            let h = got.unwrap();
            assert!(bvh.occluded(&ray, h.t * 1.000_001));
            assert_eq!(
                bvh.occluded(&ray, h.t * 0.999_999),
                brute_force(&tris, &ray).is_some_and(|b| b.t < h.t * 0.999_999)
            );
        }
        assert_eq!(hits, 5000);
    }

    /// Hits that `accept` rejects (as cut-outs reject their cut-away parts) are passed
    /// through: the closest accepted hit is the brute-force closest among the others.
    #[test]
    fn rejected_hits_let_the_ray_through() {
        let mut rng = Rng(5);
        let tris = test_triangles(&mut rng);
        let bvh = Bvh::build(&tris);
        let rejected = |id: u32| id % 3 == 0;
        for k in 0..2000 {
            let ray = Ray {
                origin: rng.vec(1.2),
                dir: rng.vec(1.0),
            };
            let kept: Vec<[DVec3; 3]> = tris
                .iter()
                .enumerate()
                .map(|(i, t)| {
                    if rejected(i as u32) {
                        [DVec3::ZERO; 3]
                    } else {
                        *t
                    }
                })
                .collect();
            let expected = brute_force(&kept, &ray);
            let got = bvh.closest_accepted(&ray, f64::INFINITY, |id, _| !rejected(id));
            assert_eq!(
                got.map(|h| h.triangle),
                expected.map(|h| h.triangle),
                "ray {k}"
            );
            let blocked = bvh.occluded_accepted(&ray, 1e9, |id, _| !rejected(id));
            assert_eq!(blocked, expected.is_some(), "ray {k}");
        }
    }

    #[test]
    fn tree_is_a_partition_of_the_triangles() {
        let mut rng = Rng(11);
        let tris = test_triangles(&mut rng);
        let bvh = Bvh::build(&tris);
        let mut seen = vec![false; tris.len()];
        for t in &bvh.triangles {
            assert!(!seen[t.id as usize], "triangle {} stored twice", t.id);
            seen[t.id as usize] = true;
        }
        assert!(seen.iter().all(|&s| s));
        let leaves = bvh.nodes.iter().filter(|n| n.count > 0).count();
        assert!(leaves > tris.len() / MAX_LEAF, "{leaves} leaves");
    }

    #[test]
    fn empty_and_single_triangle_trees() {
        let ray = Ray {
            origin: DVec3::new(0.2, 0.2, 1.0),
            dir: -DVec3::Z,
        };
        assert!(Bvh::build(&[]).closest(&ray, f64::INFINITY).is_none());
        let one = Bvh::build(&[[DVec3::ZERO, DVec3::X, DVec3::Y]]);
        let hit = one.closest(&ray, f64::INFINITY).unwrap();
        assert_eq!(hit.triangle, 0);
        assert!((hit.t - 1.0).abs() < 1e-15);
        assert!(one.closest(&ray, 0.5).is_none());
    }
}
