//! Quads and boxes as the scene builder's fixtures need them.
//!
//! Kept apart from the glTF writer and the chart packer because it is pure vector math with
//! one convention that everything else relies on: a quad is `[p0, p1, p2, p3]`,
//! counter-clockwise seen from the side its normal points to, normal
//! `normalize((p1 - p0) x (p3 - p0))`, triangles `(0,1,2)`, `(0,2,3)`.

use glam::{Quat, Vec3};

/// Rotation (quaternion `[x, y, z, w]`) for a glTF camera node at `eye` looking at `target`
/// (glTF cameras look along local -z, with local +y up).
pub fn look_at_rotation(eye: Vec3, target: Vec3, up: Vec3) -> [f32; 4] {
    let forward = (target - eye).normalize();
    let right = forward.cross(up).normalize();
    let up = right.cross(forward);
    let q = Quat::from_mat3(&glam::Mat3::from_cols(right, up, -forward)).normalize();
    q.to_array()
}

/// A planar quad with corners `p0, p1, p2, p3` given counter-clockwise when seen from the side
/// its normal points to (normal = `normalize((p1 - p0) x (p3 - p0))`). Triangles `(0,1,2)`,
/// `(0,2,3)`. Returns positions, flat normals and indices (4 vertices, 6 indices). For
/// non-planar quads with per-triangle normals and light-map charts use [`chart_quads`](super::charts::chart_quads).
pub fn quad(p: [Vec3; 4]) -> (Vec<[f32; 3]>, Vec<[f32; 3]>, Vec<u32>) {
    let n = quad_normal(p).to_array();
    (
        p.iter().map(|v| v.to_array()).collect(),
        vec![n; 4],
        vec![0, 1, 2, 0, 2, 3],
    )
}

/// `normalize((p1 - p0) x (p3 - p0))`.
pub fn quad_normal(p: [Vec3; 4]) -> Vec3 {
    (p[1] - p[0]).cross(p[3] - p[0]).normalize()
}

/// The same quad wound the other way, `[p0, p3, p2, p1]` (the normal flips, `p0` stays first).
pub fn reverse_quad(p: [Vec3; 4]) -> [Vec3; 4] {
    [p[0], p[3], p[2], p[1]]
}

/// The quad wound so that its normal (from the diagonals, robust for slightly non-planar
/// quads) has a positive component along `towards`.
pub fn orient_quad(p: [Vec3; 4], towards: Vec3) -> [Vec3; 4] {
    let n = (p[2] - p[0]).cross(p[3] - p[1]);
    if n.dot(towards) < 0.0 {
        reverse_quad(p)
    } else {
        p
    }
}

/// The 6 faces of an axis-aligned box as quads with outward normals (order: +x, -x, +y, -y,
/// +z, -z). Reverse them with [`reverse_quad`] for a box seen from inside.
pub fn box_faces(center: Vec3, half_extent: Vec3) -> Vec<[Vec3; 4]> {
    let mut faces = Vec::with_capacity(6);
    for axis in 0..3 {
        let e = |k: usize| Vec3::AXES[k % 3] * half_extent[k % 3];
        let (n, u, v) = (e(axis), e(axis + 1), e(axis + 2)); // u x v along +n
        for sign in [1.0f32, -1.0] {
            let c = center + n * sign;
            let (a, b) = if sign > 0.0 { (u, v) } else { (v, u) };
            faces.push([c - a - b, c + a - b, c + a + b, c - a + b]);
        }
    }
    faces
}

// ---------------------------------------------------------------------------------------------
// Light-map charts
// ---------------------------------------------------------------------------------------------

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quad_and_box_normals() {
        let q = [Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y];
        let (p, n, i) = quad(q);
        assert_eq!(p.len(), 4);
        assert_eq!(n[0], [0.0, 0.0, 1.0]);
        assert_eq!(i, vec![0, 1, 2, 0, 2, 3]);
        assert_eq!(quad_normal(reverse_quad(q)), -Vec3::Z);
        assert_eq!(orient_quad(q, -Vec3::Z), reverse_quad(q));

        let c = Vec3::new(1.0, 2.0, 3.0);
        let faces = box_faces(c, Vec3::new(0.5, 1.0, 2.0));
        assert_eq!(faces.len(), 6);
        let mut normals = Vec::new();
        for f in &faces {
            let n = quad_normal(*f);
            let centre = (f[0] + f[1] + f[2] + f[3]) / 4.0;
            assert!(n.dot(centre - c) > 0.0, "face {f:?} not outward");
            for corner in f {
                let d = (*corner - c).abs() - Vec3::new(0.5, 1.0, 2.0);
                assert!(
                    d.abs().max_element() < 1e-6,
                    "corner {corner} not on the box"
                );
            }
            normals.push(n);
        }
        for a in 0..6 {
            for b in a + 1..6 {
                assert!(normals[a].dot(normals[b]) < 0.5);
            }
        }
    }

    #[test]
    fn look_at_camera() {
        let q = Quat::from_array(look_at_rotation(
            Vec3::new(0.0, 0.0, -1.0),
            Vec3::ZERO,
            Vec3::Y,
        ));
        assert!((q * -Vec3::Z - Vec3::Z).length() < 1e-6);
        assert!((q * Vec3::Y - Vec3::Y).length() < 1e-6);
    }
}
