//! Texel footprints: every triangle's UV triangle clipped against the texel squares it
//! overlaps (Sutherland–Hodgman) and mapped to world space, so a texel's samples are uniform
//! over its covered world area (see the module notes of [`super`]).

use glam::{DVec2, DVec3};

use super::sampling::{area, uniform_in_triangle, Rng};
use super::tracer::Surface;

/// A world-space piece of a texel's footprint: part of one surface.
#[derive(Clone, Copy, Debug)]
pub(super) struct Piece {
    pub(super) surface: u32,
    pub(super) corners: [DVec3; 3],
    /// World area of this and the texel's earlier pieces.
    pub(super) cumulative: f64,
}

/// Every texel's footprint as world-space triangles (see the module notes).
pub(super) struct Footprint {
    pub(super) pieces: Vec<Piece>,
    /// `pieces[ranges[t]..ranges[t + 1]]` belong to texel `t`.
    pub(super) ranges: Vec<usize>,
    pub(super) uv_coverage: Vec<f64>,
}

impl Footprint {
    pub(super) fn build(surfaces: &[Surface], lightmap: usize, width: u32, height: u32) -> Self {
        let texels = width as usize * height as usize;
        let size = DVec2::new(f64::from(width), f64::from(height));
        let mut found: Vec<(usize, Piece)> = Vec::new();
        let mut uv_coverage = vec![0.0; texels];
        for (id, s) in surfaces.iter().enumerate() {
            if s.lightmap != Some(lightmap) {
                continue;
            }
            let t = s.uv.map(|uv| uv * size);
            let det = (t[1] - t[0]).perp_dot(t[2] - t[0]);
            if det == 0.0 || !det.is_finite() {
                continue; // no UV area: the triangle reaches no texel
            }
            let to_world = |q: DVec2| {
                let b1 = (q - t[0]).perp_dot(t[2] - t[0]) / det;
                let b2 = (t[1] - t[0]).perp_dot(q - t[0]) / det;
                s.p[0] + (s.p[1] - s.p[0]) * b1 + (s.p[2] - s.p[0]) * b2
            };
            let lo = t[0].min(t[1]).min(t[2]).floor().clamp(DVec2::ZERO, size);
            let hi = t[0].max(t[1]).max(t[2]).ceil().clamp(DVec2::ZERO, size);
            for y in lo.y as u32..hi.y as u32 {
                for x in lo.x as u32..hi.x as u32 {
                    let poly = clip_to_texel(&t, x, y);
                    let texel = y as usize * width as usize + x as usize;
                    for k in 1..poly.len().saturating_sub(1) {
                        let q = [poly[0], poly[k], poly[k + 1]];
                        let corners = q.map(to_world);
                        let a = area(&corners);
                        if a > 0.0 {
                            uv_coverage[texel] += 0.5 * (q[1] - q[0]).perp_dot(q[2] - q[0]).abs();
                            found.push((
                                texel,
                                Piece {
                                    surface: id as u32,
                                    corners,
                                    cumulative: a,
                                },
                            ));
                        }
                    }
                }
            }
        }
        found.sort_by_key(|(texel, _)| *texel); // stable: pieces keep their order
        let mut ranges = vec![0; texels + 1];
        for (texel, _) in &found {
            ranges[texel + 1] += 1;
        }
        for t in 0..texels {
            ranges[t + 1] += ranges[t];
        }
        let mut pieces: Vec<Piece> = found.into_iter().map(|(_, p)| p).collect();
        for t in 0..texels {
            let mut acc = 0.0;
            for p in &mut pieces[ranges[t]..ranges[t + 1]] {
                acc += p.cumulative;
                p.cumulative = acc;
            }
        }
        Self {
            pieces,
            ranges,
            uv_coverage,
        }
    }

    pub(super) fn texels(&self) -> usize {
        self.ranges.len() - 1
    }

    pub(super) fn pieces(&self, texel: usize) -> &[Piece] {
        &self.pieces[self.ranges[texel]..self.ranges[texel + 1]]
    }

    /// World area of the texel's footprint.
    pub(super) fn area(&self, texel: usize) -> f64 {
        self.pieces(texel).last().map_or(0.0, |p| p.cumulative)
    }

    /// A point uniformly distributed over the texel's footprint and its surface.
    pub(super) fn sample(&self, texel: usize, rng: &mut Rng) -> (DVec3, u32) {
        let pieces = self.pieces(texel);
        let r = rng.f64() * self.area(texel);
        let k = pieces
            .partition_point(|p| p.cumulative <= r)
            .min(pieces.len() - 1);
        let p = &pieces[k];
        (
            uniform_in_triangle(&p.corners, rng.f64(), rng.f64()),
            p.surface,
        )
    }
}

/// The part of triangle `t` (texel units) inside the square `[x, x+1] × [y, y+1]`.
pub(super) fn clip_to_texel(t: &[DVec2; 3], x: u32, y: u32) -> Vec<DVec2> {
    let (x0, y0) = (f64::from(x), f64::from(y));
    let mut poly = t.to_vec();
    for (axis, bound, keep_above) in [
        (0, x0, true),
        (0, x0 + 1.0, false),
        (1, y0, true),
        (1, y0 + 1.0, false),
    ] {
        poly = clip_half_plane(&poly, axis, bound, keep_above);
        if poly.len() < 3 {
            return Vec::new();
        }
    }
    poly
}

/// Sutherland–Hodgman against `p[axis] >= bound` (`keep_above`) or `p[axis] <= bound`.
pub(super) fn clip_half_plane(
    poly: &[DVec2],
    axis: usize,
    bound: f64,
    keep_above: bool,
) -> Vec<DVec2> {
    let inside = |p: DVec2| {
        if keep_above {
            p[axis] >= bound
        } else {
            p[axis] <= bound
        }
    };
    let mut out = Vec::with_capacity(poly.len() + 1);
    for (i, &a) in poly.iter().enumerate() {
        let b = poly[(i + 1) % poly.len()];
        if inside(a) {
            out.push(a);
        }
        if inside(a) != inside(b) {
            let f = (bound - a[axis]) / (b[axis] - a[axis]);
            let mut q = a + (b - a) * f;
            q[axis] = bound; // exactly on the edge, whatever the rounding
            out.push(q);
        }
    }
    out
}
