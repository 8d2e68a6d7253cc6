//! Engine-identical tessellation: hardware tessellation stages in the bundle pass against
//! the same surface refined on the CPU.

mod common;

use bundlebake::bake::{BakeOutput, Pass};
use bundlebake::scene::builder::SceneBuilder;
use bundlebake::scene::library;
use bundlebake::scene::Scene;
use serde_json::{json, Value};

fn tessellated_ground(tessellation: Value, grid_n: u32, dome: f32) -> SceneBuilder {
    library::displaced_ground(Some(tessellation), grid_n, dome, 32)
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
    assert!(out.plan.runs(Pass::Tessellation), "{:?}", out.plan.passes);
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
    common::Comparison::constant(&out.lightmaps, 1.0)
        .only_maps(&[0])
        .check(
            (mean - 1.0).abs() < 0.01 && worst < 0.05,
            format!("mean {mean}, worst {worst}"),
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
    let oracle_scene = common::refined_on_cpu(&scene, level);
    let oracle = common::bake_checked(&oracle_scene, &settings);
    assert!(hardware.plan.runs(Pass::Tessellation));
    assert!(!oracle.plan.runs(Pass::Tessellation));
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
        / ground.covered_texels() as f64;
    eprintln!(
        "tessellation oracle, {} texels: mean relative difference {mean:.4}, 95th percentile {p95:.4} (mean E/pi {hw_mean:.4})",
        d.len()
    );
    let cmp = common::Comparison::reference(&hardware.lightmaps, &oracle.lightmaps).only_maps(&[0]);
    cmp.check(d.len() > 500, format!("only {} texels", d.len()));
    cmp.check(
        hw_mean < 0.99,
        format!("the bumps should shadow each other (mean {hw_mean})"),
    );
    cmp.check(mean <= 0.02, format!("mean relative difference {mean}"));
    cmp.check(p95 <= 0.05, format!("95th percentile {p95}"));
}

/// A sphere of radius 0.5 m resting on a floor under a white sky, as `segments` × `rings`
/// control mesh with `tessellation` extras (or none).
fn sphere_on_floor(segments: u32, rings: u32, tessellation: Option<Value>) -> SceneBuilder {
    use bundlebake::scene::builder::{chart_quads, MaterialDesc, NodeDesc};
    let mut s = SceneBuilder::new();
    s.environment([1.0; 3]);
    let floor = s.material(MaterialDesc::diffuse("floor", [0.5; 3]));
    let ball = s.material(MaterialDesc {
        extras: tessellation.map(|t| json!({ "bundlebake": { "tessellation": t } })),
        ..MaterialDesc::diffuse("ball", [0.5; 3])
    });
    let g = chart_quads(
        &[vec![library::horizontal_square(3.0, 0.0, glam::Vec3::Y)]],
        64,
        library::GUTTER_TEXELS,
    )
    .unwrap();
    let floor_mesh = s.mesh(g[0].to_mesh("floor", floor));
    s.node(NodeDesc::new("floor", Some(floor_mesh)).with_lightmap("floor", 64));
    let sphere = s.mesh(library::uv_sphere(
        glam::Vec3::new(0.0, 0.5, 0.0),
        0.5,
        segments,
        rings,
        ball,
    ));
    s.node(NodeDesc::new("ball", Some(sphere)).with_lightmap("ball", 64));
    s
}

/// Mean absolute difference over the mean reference value, over texels covered in both maps
/// (red channel); for the floor only within `radius` of the contact point (the contact
/// shadow). Normalising by the mean keeps the nearly black texels under the sphere from
/// dominating.
fn map_difference(
    scene: &Scene,
    a: &BakeOutput,
    b: &BakeOutput,
    map: usize,
    radius: Option<f32>,
) -> f64 {
    let (la, lb) = (&a.lightmaps[map], &b.lightmaps[map]);
    let (mut sum, mut reference, mut n) = (0.0f64, 0.0f64, 0usize);
    for y in 0..la.height {
        for x in 0..la.width {
            let (ta, tb) = (la.texel(x, y), lb.texel(x, y));
            if ta[3] == 0.0 || tb[3] == 0.0 || tb[0] <= 0.0 {
                continue;
            }
            if let Some(r) = radius {
                match common::texel_world_position(scene, map, x, y) {
                    Some(p) if p.x.hypot(p.z) <= r => {}
                    _ => continue,
                }
            }
            sum += (ta[0] - tb[0]).abs() as f64;
            reference += tb[0] as f64;
            n += 1;
        }
    }
    assert!(n > 50, "only {n} texels compared");
    sum / reference
}

/// A coarse (8 × 4) sphere, Phong- or PN-tessellated (level 16), on a floor under a white
/// sky comes closer to a finely triangulated (96 × 48) sphere than the coarse mesh alone: in
/// the sphere's own light map and in the floor's contact shadow (within 0.6 m).
#[test]
fn tessellated_coarse_sphere_approaches_a_fine_one() {
    let settings = common::small(384, 256);
    let bake = |name: &str, builder: SceneBuilder| {
        let scene = common::scene(&builder, name);
        let out = common::bake_checked(&scene, &settings);
        (scene, out)
    };
    let (fine_scene, fine) = bake("sphere_fine", sphere_on_floor(96, 48, None));
    let (_, coarse) = bake("sphere_coarse", sphere_on_floor(8, 4, None));
    let (_, phong) = bake(
        "sphere_phong",
        sphere_on_floor(8, 4, Some(json!({"mode": "phong", "level": 16}))),
    );
    let (_, pn) = bake(
        "sphere_pn",
        sphere_on_floor(8, 4, Some(json!({"mode": "pn", "level": 16}))),
    );
    let floor_of = |o: &BakeOutput| map_difference(&fine_scene, o, &fine, 0, Some(0.6));
    let ball_of = |o: &BakeOutput| map_difference(&fine_scene, o, &fine, 1, None);
    let (c_floor, c_ball) = (floor_of(&coarse), ball_of(&coarse));
    let (p_floor, p_ball) = (floor_of(&phong), ball_of(&phong));
    let (n_floor, n_ball) = (floor_of(&pn), ball_of(&pn));
    eprintln!(
        "sphere vs fine, mean relative difference: coarse floor {c_floor:.4} ball {c_ball:.4}; phong floor {p_floor:.4} ball {p_ball:.4}; pn floor {n_floor:.4} ball {n_ball:.4}"
    );
    // Measured: coarse 9.6 % (floor) / 5.0 % (ball); Phong 3.2 % / 3.9 %; PN 1.7 % / 1.1 %.
    // PN reproduces a sphere closely; Phong (alpha 0.75) on 45° patches less so.
    for (name, out, floor, ball, bound) in [
        ("phong", &phong, p_floor, p_ball, 0.05),
        ("pn", &pn, n_floor, n_ball, 0.025),
    ] {
        let cmp = common::Comparison::reference(&out.lightmaps, &fine.lightmaps);
        cmp.check(
            floor < c_floor && ball < c_ball,
            format!("{name} is not closer than the coarse mesh"),
        );
        cmp.check(
            floor < bound && ball < bound,
            format!("{name}: floor {floor}, ball {ball} (bound {bound})"),
        );
    }
}
