//! Engine-identical tessellation: hardware tessellation stages in the bundle pass against
//! the same surface refined on the CPU.

mod common;

use bundlebake::bake::{pass, BakeOutput};
use bundlebake::scene::builder::{chart_quads, MaterialDesc, MeshDesc, NodeDesc, SceneBuilder};
use bundlebake::scene::library;
use bundlebake::scene::tessellation::tessellate_on_cpu;
use bundlebake::scene::Scene;
use serde_json::{json, Value};

/// An `n` × `n` grid over [-1, 1]² at y = 0, facing up, with normals leaning out like a
/// dome of radius `dome` (flat for `dome` = inf), light-map UVs inset in [0.05, 0.95] and
/// TEXCOORD_0 over [0, 1].
fn grid(n: u32, dome: f32, material: usize) -> MeshDesc {
    let mut positions = Vec::new();
    let mut normals = Vec::new();
    let mut uv0 = Vec::new();
    let mut uv1 = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            let (u, v) = (i as f32 / n as f32, j as f32 / n as f32);
            let (x, z) = (2.0 * u - 1.0, 2.0 * v - 1.0);
            positions.push([x, 0.0, z]);
            let normal = glam::Vec3::new(x / dome, 1.0, z / dome).normalize();
            normals.push(normal.to_array());
            uv0.push([u, v]);
            uv1.push([0.05 + 0.9 * u, 0.05 + 0.9 * v]);
        }
    }
    let mut indices = Vec::new();
    let at = |i: u32, j: u32| j * (n + 1) + i;
    for j in 0..n {
        for i in 0..n {
            // Counter-clockwise seen from +y: (i, j) -> (i, j+1) -> (i+1, j+1).
            indices.extend([at(i, j), at(i, j + 1), at(i + 1, j + 1)]);
            indices.extend([at(i, j), at(i + 1, j + 1), at(i + 1, j)]);
        }
    }
    MeshDesc {
        name: "ground".into(),
        positions,
        normals: Some(normals),
        uv0: Some(uv0),
        uv1: Some(uv1),
        indices,
        material,
    }
}

/// A bumpy height map: `k` × `k` smooth bumps in [0, 1].
fn bumps(size: u32, k: f32) -> Vec<u8> {
    let mut v = Vec::new();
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

/// A coarse grid under a white sky with `tessellation` extras (a `texture` key inside
/// `displacement` is filled in with the bump map's index).
fn tessellated_ground(tessellation: Value, grid_n: u32, dome: f32) -> SceneBuilder {
    let mut s = SceneBuilder::new();
    s.environment([1.0; 3]);
    let texture = s.grey_texture(64, 64, &bumps(64, 3.0));
    let mut tessellation = tessellation;
    if let Some(d) = tessellation.get_mut("displacement") {
        d["texture"] = json!(texture);
    }
    let m = s.material(MaterialDesc {
        extras: Some(json!({ "bundlebake": { "tessellation": tessellation } })),
        ..MaterialDesc::diffuse("ground", [0.5; 3])
    });
    let mesh = s.mesh(grid(grid_n, dome, m));
    s.node(NodeDesc::new("ground", Some(mesh)).with_lightmap("ground", 32));
    // A black, double-sided slab under the ground: a texel that gathered from its back side
    // (a flipped winding) would see it instead of the sky.
    let black = s.material(MaterialDesc {
        double_sided: true,
        ..MaterialDesc::diffuse("black", [0.0; 3])
    });
    let slab = library::horizontal_square(6.0, -0.3, glam::Vec3::Y);
    let g = chart_quads(&[vec![slab]], 8, library::GUTTER_TEXELS).unwrap();
    let slab = s.mesh(g[0].to_mesh("slab", black));
    s.node(NodeDesc::new("slab", Some(slab)).with_lightmap("slab", 8));
    s
}

/// The same scene with every tessellated instance refined on the CPU (`n` × `n` per
/// triangle) and its material's tessellation removed: the oracle.
fn refined_on_cpu(scene: &Scene, n: u32) -> Scene {
    let mut out = scene.clone();
    for instance in &mut out.instances {
        if let Some(t) = scene.materials[instance.material].tessellation {
            *instance = tessellate_on_cpu(instance, &t, &scene.height_maps, n);
        }
    }
    for m in &mut out.materials {
        m.tessellation = None;
    }
    out
}

/// Per covered texel, |a - b| / b (red channel).
fn relative_differences(a: &BakeOutput, b: &BakeOutput) -> Vec<f64> {
    let (la, lb) = (&a.lightmaps[0], &b.lightmaps[0]);
    la.rgba
        .chunks_exact(4)
        .zip(lb.rgba.chunks_exact(4))
        .filter(|(_, y)| y[3] > 0.0 && y[0] > 0.0)
        .map(|(x, y)| ((x[0] - y[0]) as f64 / y[0] as f64).abs())
        .collect()
}

/// A flat tessellated plane under a white sky keeps its front face: it sees the sky
/// (E/π = 1), not the black slab below it.
#[test]
fn tessellated_flat_plane_keeps_its_winding() {
    let scene = common::scene(
        &tessellated_ground(json!({"mode": "flat", "level": 8}), 2, f32::INFINITY),
        "tess_flat",
    );
    let out = common::bake_checked(&scene, &common::small(64, 128));
    assert!(out.plan.runs(pass::TESSELLATION), "{:?}", out.plan.passes);
    let ground = &out.lightmaps[0];
    let values: Vec<f64> = ground
        .rgba
        .chunks_exact(4)
        .filter(|t| t[3] > 0.0)
        .map(|t| t[0] as f64)
        .collect();
    let n = values.len();
    let mean = values.iter().sum::<f64>() / n as f64;
    let worst = values.iter().fold(0.0f64, |w, v| w.max((v - 1.0).abs()));
    eprintln!("tessellated flat plane: mean {mean:.5}, worst {worst:.5}, {n} texels");
    assert!(
        (mean - 1.0).abs() < 0.01 && worst < 0.05,
        "mean {mean}, worst {worst}"
    );
}

/// Oracle: a displaced, Phong-tessellated dome through the hardware stages against the same
/// surface refined on the CPU and baked as a plain mesh: mean relative difference <= 2 %,
/// 95th percentile <= 5 %.
#[test]
fn hardware_tessellation_matches_the_cpu_refined_surface() {
    let level = 16;
    let scene = common::scene(
        &tessellated_ground(
            json!({"mode": "phong", "level": level, "displacement": {"scale": 0.15, "bias": -0.05}}),
            4,
            1.5,
        ),
        "tess_oracle",
    );
    let settings = common::small(512, 256);
    let hardware = common::bake_checked(&scene, &settings);
    let oracle_scene = refined_on_cpu(&scene, level);
    let oracle = common::bake_checked(&oracle_scene, &settings);
    assert!(hardware.plan.runs(pass::TESSELLATION));
    assert!(!oracle.plan.runs(pass::TESSELLATION));
    let mut d = relative_differences(&hardware, &oracle);
    d.sort_by(f64::total_cmp);
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    let p95 = d[(0.95 * d.len() as f64) as usize];
    let ground = &hardware.lightmaps[0];
    let hw_mean = ground
        .rgba
        .chunks_exact(4)
        .filter(|t| t[3] > 0.0)
        .map(|t| t[0] as f64)
        .sum::<f64>()
        / ground.covered_texels as f64;
    eprintln!(
        "tessellation oracle, {} texels: mean relative difference {mean:.4}, 95th percentile {p95:.4} (mean E/pi {hw_mean:.4})",
        d.len()
    );
    assert!(d.len() > 500);
    assert!(
        hw_mean < 0.99,
        "the bumps should shadow each other (mean {hw_mean})"
    );
    assert!(mean <= 0.02, "mean relative difference {mean}");
    assert!(p95 <= 0.05, "95th percentile {p95}");
}
