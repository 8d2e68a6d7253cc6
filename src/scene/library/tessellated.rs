//! Fixtures for hardware tessellation: a domed grid, a sphere and a displaced ground.
//!
//! Apart from the analytic scenes because they are checked differently: a tessellated
//! surface is compared against the same surface finely meshed (or against itself at another
//! level), not against a closed form, so these functions expose the meshes as well as the
//! scene.

use glam::Vec3;
use serde_json::Value;

use super::{horizontal_square, GUTTER_TEXELS};
use crate::scene::builder::{chart_quads, MaterialDesc, MeshDesc, NodeDesc, SceneBuilder};

/// An `n` × `n` grid over [-1, 1]² at y = 0, facing up, with normals leaning out like a dome
/// of radius `dome` (flat for infinity), light-map UVs inset in [0.05, 0.95] and TEXCOORD_0
/// over [0, 1].
pub fn dome_grid(n: u32, dome: f32, material: usize) -> MeshDesc {
    let mut mesh = MeshDesc {
        name: "ground".into(),
        positions: Vec::new(),
        normals: Some(Vec::new()),
        uv0: Some(Vec::new()),
        uv1: Some(Vec::new()),
        indices: Vec::new(),
        material,
    };
    for j in 0..=n {
        for i in 0..=n {
            let (u, v) = (i as f32 / n as f32, j as f32 / n as f32);
            let (x, z) = (2.0 * u - 1.0, 2.0 * v - 1.0);
            mesh.positions.push([x, 0.0, z]);
            let normal = Vec3::new(x / dome, 1.0, z / dome).normalize();
            mesh.normals.as_mut().unwrap().push(normal.to_array());
            mesh.uv0.as_mut().unwrap().push([u, v]);
            mesh.uv1
                .as_mut()
                .unwrap()
                .push([0.05 + 0.9 * u, 0.05 + 0.9 * v]);
        }
    }
    let at = |i: u32, j: u32| j * (n + 1) + i;
    for j in 0..n {
        for i in 0..n {
            // Counter-clockwise seen from +y.
            mesh.indices
                .extend([at(i, j), at(i, j + 1), at(i + 1, j + 1)]);
            mesh.indices
                .extend([at(i, j), at(i + 1, j + 1), at(i + 1, j)]);
        }
    }
    mesh
}

/// A latitude-longitude sphere of `segments` × `rings` quads (triangles at the poles) around
/// `centre`, outward normals, wound counter-clockwise from outside. Its light-map chart is
/// the (φ, θ) rectangle inset in [0.05, 0.95]²; the seam duplicates vertices (same position
/// and normal), so smooth tessellation stays watertight across it.
pub fn uv_sphere(
    centre: Vec3,
    radius: f32,
    segments: u32,
    rings: u32,
    material: usize,
) -> MeshDesc {
    let mut mesh = MeshDesc {
        name: "sphere".into(),
        positions: Vec::new(),
        normals: Some(Vec::new()),
        uv0: None,
        uv1: Some(Vec::new()),
        indices: Vec::new(),
        material,
    };
    for j in 0..=rings {
        let theta = std::f32::consts::PI * j as f32 / rings as f32;
        for i in 0..=segments {
            let phi = std::f32::consts::TAU * i as f32 / segments as f32;
            let n = Vec3::new(
                theta.sin() * phi.cos(),
                theta.cos(),
                theta.sin() * phi.sin(),
            );
            mesh.positions.push((centre + n * radius).to_array());
            mesh.normals.as_mut().unwrap().push(n.to_array());
            let (u, v) = (i as f32 / segments as f32, j as f32 / rings as f32);
            mesh.uv1
                .as_mut()
                .unwrap()
                .push([0.05 + 0.9 * u, 0.05 + 0.9 * v]);
        }
    }
    let at = |i: u32, j: u32| j * (segments + 1) + i;
    for j in 0..rings {
        for i in 0..segments {
            // Seen from outside, (i, j) -> (i + 1, j) runs along +φ, (i, j + 1) down in θ.
            let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            if j > 0 {
                mesh.indices.extend([a, b, d]);
            }
            if j + 1 < rings {
                mesh.indices.extend([b, c, d]);
            }
        }
    }
    mesh
}

/// An 8-bit height map of `k` × `k` smooth bumps (a sine in u plus a cosine in v).
pub fn bump_heights(size: u32, k: f32) -> Vec<u8> {
    let mut v = Vec::with_capacity((size * size) as usize);
    for y in 0..size {
        for x in 0..size {
            let (u, w) = (x as f32 / size as f32, y as f32 / size as f32);
            let h = 0.5
                + 0.25 * (std::f32::consts::TAU * k * u).sin()
                + 0.25 * (std::f32::consts::TAU * k * w).cos();
            v.push((h.clamp(0.0, 1.0) * 255.0).round() as u8);
        }
    }
    v
}

/// A 2 x 2 m [`dome_grid`] `ground` (albedo 0.5, light map "ground" of `res` texels) with the
/// material extras `tessellation` (a `displacement` object gets the bump map's texture index
/// filled in; see [`bump_heights`]), over a black double-sided slab (so a texel gathering
/// from its back would see black), under a white sky.
pub fn displaced_ground(
    tessellation: Option<Value>,
    grid_n: u32,
    dome: f32,
    res: u32,
) -> SceneBuilder {
    let mut s = SceneBuilder::new();
    s.environment([1.0; 3]);
    let texture = s.grey_texture(64, 64, &bump_heights(64, 3.0));
    let extras = tessellation.map(|mut t| {
        if let Some(d) = t.get_mut("displacement") {
            d["texture"] = serde_json::json!(texture);
        }
        serde_json::json!({ "bundlebake": { "tessellation": t } })
    });
    let m = s.material(MaterialDesc {
        extras,
        ..MaterialDesc::diffuse("ground", [0.5; 3])
    });
    let mesh = s.mesh(dome_grid(grid_n, dome, m));
    s.node(NodeDesc::new("ground", Some(mesh)).with_lightmap("ground", res));
    let black = s.material(MaterialDesc {
        double_sided: true,
        ..MaterialDesc::diffuse("black", [0.0; 3])
    });
    let slab = horizontal_square(6.0, -0.3, Vec3::Y);
    let g = chart_quads(&[vec![slab]], 8, GUTTER_TEXELS).expect("one chart fits");
    let slab = s.mesh(g[0].to_mesh("slab", black));
    s.node(NodeDesc::new("slab", Some(slab)).with_lightmap("slab", 8));
    s
}
