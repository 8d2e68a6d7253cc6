//! Numerically hard cases: each must stay finite and within an explicit bound.

mod common;

use bundlebake::bake::BakeSettings;
use bundlebake::scene::library;

/// A 1 cm² light of radiance 1e5 half a metre above a dim floor (albedo 0.2): no NaN or Inf
/// anywhere, and the floor below within 5 % of the analytic small-source value.
#[test]
fn tiny_very_bright_emitter_stays_finite_and_accurate() {
    let side = 0.01;
    let radiance = 1e5;
    let scene = common::scene(
        &library::small_emitter_with(side, radiance, 0.2, 64),
        "tiny_bright",
    );
    let out = common::bake_checked(
        &scene,
        &BakeSettings {
            light_samples: 64,
            ..common::small(128, 256)
        },
    );
    let lm = &out.lightmaps[0];
    assert!(
        lm.rgba.iter().all(|v| v.is_finite()),
        "NaN or Inf in the light map"
    );
    let (mut worst, mut checked) = (0.0f64, 0);
    for y in 0..lm.height {
        for x in 0..lm.width {
            let Some(p) = common::texel_world_position(&scene, 0, x, y) else {
                continue;
            };
            if p.y.abs() > 1e-4 || p.x.hypot(p.z) > 0.5 {
                continue;
            }
            let expected = radiance as f64
                * library::parallel_square_form_factor(
                    p.x as f64,
                    p.z as f64,
                    side as f64,
                    library::SMALL_EMITTER_HEIGHT as f64,
                );
            let got = lm.texel(x, y)[0] as f64;
            worst = worst.max((got - expected).abs() / expected);
            checked += 1;
        }
    }
    eprintln!(
        "tiny bright emitter: {checked} floor texels within 0.5 m, worst relative error {worst:.5}"
    );
    assert!(checked > 300);
    assert!(worst < 0.05, "worst relative error {worst}");
}

/// Furnace of albedo 0.99: E/π = 100. The iterative scheme's bias goes like ρ^i, so this
/// needs the EMA lookups and a burn-in of W·ln(200)/(1−ρ) directions (W = 2: 1060).
#[test]
fn furnace_albedo_099_reaches_one_hundred() {
    let scene = common::scene(&library::furnace(0.99, 1.0, 16), "furnace099");
    let out = common::bake_checked(
        &scene,
        &BakeSettings {
            lookup_window: 2.0,
            ..common::small(2400, 64)
        },
    );
    let (mean, worst, n) = common::deviation(&out, 100.0);
    eprintln!(
        "furnace 0.99: mean {mean:.3}, worst {worst:.4}, {n} texels, burn-in {} of {} directions",
        out.stats.burn_in, out.stats.directions
    );
    assert!(out.plan.burn_in_wanted.is_none(), "burn-in was capped");
    assert!((mean - 100.0).abs() / 100.0 < 0.03, "mean {mean}");
    assert!(worst < 0.05, "worst texel {worst}");
}

/// Coplanar overlapping surfaces (z-fighting): a second square lying exactly on one wall of
/// an albedo-0.5 furnace (same material, its own light map) creates no energy: no texel
/// above the furnace value 2 (3 % allowed for noise), no NaN.
#[test]
fn coplanar_overlapping_quads_create_no_energy() {
    use bundlebake::scene::builder::{
        box_faces, chart_quads, reverse_quad, MaterialDesc, NodeDesc, SceneBuilder,
    };
    let mut s = SceneBuilder::new();
    let m = s.material(MaterialDesc::emissive("furnace", [0.5; 3], [1.0; 3]));
    let faces: Vec<_> = box_faces(glam::Vec3::ZERO, glam::Vec3::splat(0.5))
        .into_iter()
        .map(reverse_quad)
        .collect();
    let overlay = faces[0];
    let g = chart_quads(&[faces, vec![overlay]], 32, library::GUTTER_TEXELS).unwrap();
    let walls = s.mesh(g[0].to_mesh("box", m));
    let twin = s.mesh(g[1].to_mesh("twin", m));
    s.node(NodeDesc::new("box", Some(walls)).with_lightmap("furnace", 32));
    s.node(NodeDesc::new("twin", Some(twin)).with_lightmap("twin", 32));
    let scene = common::scene(&s, "coplanar");
    let out = common::bake_checked(&scene, &common::small(512, 128));
    let values: Vec<f32> = out
        .lightmaps
        .iter()
        .flat_map(|l| {
            l.rgba
                .chunks_exact(4)
                .filter(|t| t[3] > 0.0)
                .map(|t| t[0])
                .collect::<Vec<_>>()
        })
        .collect();
    assert!(values.iter().all(|v| v.is_finite()));
    let brightest = values.iter().copied().fold(0.0f32, f32::max);
    let mean = values.iter().sum::<f32>() / values.len() as f32;
    eprintln!("coplanar quads in a furnace: {} texels, mean {mean:.4}, brightest {brightest:.4} (bound 2)", values.len());
    assert!(
        brightest < 2.0 * 1.03,
        "a texel reads {brightest}, above the furnace bound 2"
    );
    // Energy is lost instead (mean 1.57): where the two coincide, the one behind gathers
    // from the one in front, which faces away from it. Stated, not asserted.
    assert!(mean > 1.0, "mean {mean}");
}

/// Grazing geometry and slivers: a 1 m plane tilted 89° from the horizontal, triangulated
/// as a fan of 400 long thin triangles (1 m by 2.5 mm), alone under a white sky: E/π = 1 at
/// every texel (both hemispheres see only sky), finite everywhere.
#[test]
fn grazing_sliver_plane_sees_the_whole_sky() {
    use bundlebake::scene::builder::{MaterialDesc, MeshDesc, NodeDesc, SceneBuilder};
    let tilt = 89f32.to_radians();
    let (axis_u, axis_v) = (glam::Vec3::X, glam::Vec3::new(0.0, tilt.sin(), tilt.cos()));
    let slivers = 400;
    let mut mesh = MeshDesc {
        name: "slivers".into(),
        positions: Vec::new(),
        normals: None,
        uv0: None,
        uv1: Some(Vec::new()),
        indices: Vec::new(),
        material: 0,
    };
    // Strip of slivers: vertices along the bottom and top edges, alternating.
    for k in 0..=slivers {
        let u = k as f32 / slivers as f32;
        for v in [0.0f32, 1.0] {
            let p = axis_u * (u - 0.5) + axis_v * (v - 0.5);
            mesh.positions.push(p.to_array());
            mesh.uv1
                .as_mut()
                .unwrap()
                .push([0.05 + 0.9 * u, 0.05 + 0.9 * v]);
        }
    }
    for k in 0..slivers {
        let (a, b, c, d) = (2 * k, 2 * k + 1, 2 * k + 2, 2 * k + 3);
        mesh.indices.extend([a, c, b, b, c, d]);
    }
    let mut s = SceneBuilder::new();
    s.environment([1.0; 3]);
    s.material(MaterialDesc::diffuse("grey", [0.5; 3]));
    let m = s.mesh(mesh);
    s.node(NodeDesc::new("slivers", Some(m)).with_lightmap("slivers", 32));
    let scene = common::scene(&s, "grazing");
    let out = common::bake_checked(&scene, &common::small(256, 128));
    let (mean, worst, n) = common::deviation(&out, 1.0);
    eprintln!("grazing sliver plane: {n} texels, mean {mean:.5}, worst {worst:.5}");
    assert!(out.lightmaps[0].rgba.iter().all(|v| v.is_finite()));
    assert!(n > 500);
    assert!(
        (mean - 1.0).abs() < 0.01 && worst < 0.05,
        "mean {mean}, worst {worst}"
    );
}

/// A zero-thickness wall: two rooms (1 m cubes, seen from inside) share the plane x = 0,
/// where each room's wall is its own quad, back to back and exactly coincident. Room A has
/// an emissive ceiling (carried by the bundles) and a point light (the direct pass); room B
/// has no light and no path to A, so its light map should be black.
///
/// Bounds: B's mean below 1e-4 of A's mean, and every texel of B below 2e-3 of it. Not zero:
/// a bundle line that passes exactly through an edge where both rooms' faces meet (the
/// rasterizer snaps vertices to a sub-pixel grid, so a few lines per bake do) can miss B's
/// faces there and meet A's at the same depth; each such line adds one fragment's worth,
/// about 1e-3 of a texel's value. Before the wall fix the dark room's mean was 8.4 % of the
/// lit room's; with black walls, the point light alone lit the dark texels next to the wall
/// to 0.84 through the shadow maps, against a lit-room mean of 1.53.
#[test]
fn zero_thickness_wall_does_not_leak() {
    use bundlebake::scene::builder::{
        box_faces, chart_quads, reverse_quad, LightDesc, MaterialDesc, NodeDesc, SceneBuilder,
    };
    use glam::Vec3;
    let room = |center_x: f32| -> Vec<[Vec3; 4]> {
        box_faces(Vec3::new(center_x, 0.5, 0.5), Vec3::splat(0.5))
            .into_iter()
            .map(reverse_quad)
            .collect()
    };
    // box_faces order: +x, -x, +y, -y, +z, -z. A's +x wall and B's -x wall lie on x = 0.
    let mut a = room(-0.5);
    let ceiling = a.remove(2);
    let b = room(0.5);
    let mut s = SceneBuilder::new();
    let grey = s.material(MaterialDesc::diffuse("grey", [0.7; 3]));
    let light = s.material(MaterialDesc::emissive("ceiling", [0.7; 3], [2.0; 3]));
    let g = chart_quads(&[a, vec![ceiling], b], 64, library::GUTTER_TEXELS).unwrap();
    let meshes = [
        s.mesh(g[0].to_mesh("room_a", grey)),
        s.mesh(g[1].to_mesh("ceiling_a", light)),
        s.mesh(g[2].to_mesh("room_b", grey)),
    ];
    s.node(NodeDesc::new("room_a", Some(meshes[0])).with_lightmap("lit", 64));
    s.node(NodeDesc::new("ceiling_a", Some(meshes[1])).with_lightmap("lit", 64));
    s.node(NodeDesc::new("room_b", Some(meshes[2])).with_lightmap("dark", 64));
    s.light(
        LightDesc::point("lamp", [1.0; 3], 2.0),
        NodeDesc {
            translation: [-0.5, 0.6, 0.5],
            ..NodeDesc::new("lamp", None)
        },
    );
    let scene = common::scene(&s, "zero_thickness_wall");
    let out = common::bake_checked(&scene, &common::small(512, 128));
    let covered = |name: &str| -> Vec<f32> {
        let index = scene.lightmaps.iter().position(|l| l.name == name).unwrap();
        out.lightmaps[index]
            .rgba
            .chunks_exact(4)
            .filter(|t| t[3] > 0.0)
            .map(|t| t[0])
            .collect()
    };
    let (lit, dark) = (covered("lit"), covered("dark"));
    let lit_mean = lit.iter().sum::<f32>() / lit.len() as f32;
    let dark_max = dark.iter().copied().fold(0.0f32, f32::max);
    let dark_mean = dark.iter().sum::<f32>() / dark.len() as f32;
    eprintln!(
        "zero-thickness wall: lit room mean {lit_mean:.4}; dark room {} texels, mean {:.2e} and brightest {:.2e} of the lit mean",
        dark.len(),
        dark_mean / lit_mean,
        dark_max / lit_mean
    );
    assert!(lit_mean > 1.0, "the lit room is dark: {lit_mean}");
    assert!(dark.iter().all(|v| v.is_finite()));
    assert!(
        dark_mean <= 1e-4 * lit_mean,
        "light leaks through the wall: the dark room's mean is {dark_mean}, the lit room's {lit_mean}"
    );
    assert!(
        dark_max <= 2e-3 * lit_mean,
        "light leaks through the wall: a dark-room texel reads {dark_max}, the lit room's mean is {lit_mean}"
    );
}
