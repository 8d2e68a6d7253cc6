//! Numerically hard cases: each must stay finite and within an explicit bound.

mod common;

use bundlebake::bake::BakeSettings;
use bundlebake::scene::{library, load, LoadOptions, UvMode};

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
    // Floor texels within 0.5 m of the centre (the light is white: all three channels).
    let cmp = common::Comparison::per_texel(&out.lightmaps, |map, x, y| {
        let p = common::texel_world_position(&scene, map, x, y)?;
        if map != 0 || p.y.abs() > 1e-4 || p.x.hypot(p.z) > 0.5 {
            return None;
        }
        let expected = radiance as f64
            * library::parallel_square_form_factor(
                p.x as f64,
                p.z as f64,
                side as f64,
                library::SMALL_EMITTER_HEIGHT as f64,
            );
        Some([expected as f32; 3])
    });
    let common::Deviation {
        worst,
        texels: checked,
        ..
    } = cmp.deviation();
    eprintln!(
        "tiny bright emitter: {checked} floor texels within 0.5 m, worst relative error {worst:.5}"
    );
    cmp.check(checked > 300, format!("only {checked} texels"));
    cmp.check(worst < 0.05, format!("worst relative error {worst}"));
}

/// Lookup cells that a direction seldom reaches: a furnace of albedo 0.9 (E/π = 10) with
/// 64² texels at 64² bundles and 4 × 4 cells a texel, 0.13 fragments a cell a direction.
/// When lookups forgot only on the directions that reached them, such a cell remembered
/// eight times its window, back to a field still short of its bounces, and the furnace
/// read 28 % dark after 1024 directions; forgetting per direction leaves 0.9 %.
#[test]
fn lookup_cells_a_direction_seldom_reaches_still_converge() {
    let scene = common::scene(&library::furnace(0.9, 1.0, 64), "furnace_sparse_cells");
    let out = common::bake_checked(
        &scene,
        &BakeSettings {
            lookup_detail: Some(4),
            probe_lookup_bias: false,
            ..common::small(1024, 64)
        },
    );
    assert_eq!(out.plan.lookup_detail, 4);
    let cmp = common::Comparison::constant(&out.lightmaps, 10.0);
    let common::Deviation {
        mean,
        worst,
        texels: n,
    } = cmp.deviation();
    eprintln!("furnace 0.9, sparse cells: mean {mean:.4}, worst {worst:.4}, {n} texels");
    cmp.check(n > 1500, format!("only {n} texels"));
    cmp.check(
        (mean / 10.0 - 1.0).abs() < 0.02,
        format!("mean {mean}, expected 10 within 2 %"),
    );
}

/// Texels at chart borders of a closed furnace read what its interior does (E/π = 2 at albedo
/// 0.5). Generated UVs cut each face's last row and column of texels to slivers, which get
/// a fragment only every few directions, on lines that mostly graze a face's edge. Where two
/// faces meet, the rasterizer decides coverage from snapped vertices and interpolates depth
/// from the exact ones, so lines up to 1/256 pixel past a corner got a fragment of both
/// faces in back-to-back order, and both gathered the (black) sky: 48 of 926,280
/// fragments, but a sliver texel's few. The line pass now drops such pairs
/// (`order_unsure`, glsl/include/fragment.glsl).
///
/// Measured (256 directions, 64² bundles, lavapipe, 59² map, 384 border and 1,350 interior
/// texels): border texels 1.26e-3 short of 2 on average (interior 5.5e-4, the burn-in's
/// residual), worst 6.3 % (a sliver whose lookup some early direction left low); before,
/// 6.2e-3 and 14.4 %. Bounds: border texels' mean within 2e-3 of the interior's, worst 10 %.
#[test]
fn furnace_texels_at_chart_borders_match_its_interior() {
    let dir = common::temp_dir("furnace_generated_uvs");
    let path = dir.path().join("furnace.gltf");
    let mut builder = library::furnace(0.5, 1.0, 16);
    for node in builder.nodes_mut() {
        node.lightmap_res = None;
    }
    builder.write_gltf(&path).unwrap();
    let options = LoadOptions {
        uv: UvMode::Regenerate,
        texel_size: Some(0.0625),
        ..LoadOptions::default()
    };
    let scene = load(&path, &options).unwrap();
    let out = common::bake_checked(&scene, &common::small(256, 64));
    let map = &out.lightmaps[0];
    let covered = |x: i64, y: i64| {
        (0..map.width as i64).contains(&x)
            && (0..map.height as i64).contains(&y)
            && map.texel(x as u32, y as u32)[3] > 0.0
    };
    let on_border = |x: u32, y: u32| {
        let (x, y) = (i64::from(x), i64::from(y));
        ![(x - 1, y), (x + 1, y), (x, y - 1), (x, y + 1)]
            .iter()
            .all(|&(x, y)| covered(x, y))
    };
    let part = |border: bool| {
        common::Comparison::per_texel(&out.lightmaps, move |_, x, y| {
            (on_border(x, y) == border).then_some([2.0; 3])
        })
    };
    let (border, interior) = (part(true), part(false));
    let (b, i) = (border.deviation(), interior.deviation());
    eprintln!(
        "furnace 0.5, generated UVs: border texels {} short by {:.2e} (worst {:.4}), \
         interior {} by {:.2e} (worst {:.4})",
        b.texels,
        1.0 - b.mean / 2.0,
        b.worst,
        i.texels,
        1.0 - i.mean / 2.0,
        i.worst
    );
    border.check(
        b.texels > 300 && i.texels > 1000,
        format!("{} border and {} interior texels", b.texels, i.texels),
    );
    border.check(
        (b.mean - i.mean).abs() / 2.0 < 2e-3,
        format!("border mean {} against the interior's {}", b.mean, i.mean),
    );
    border.check(b.worst < 0.10, format!("a border texel is {} off", b.worst));
}

/// Furnace of albedo 0.99: E/π = 100. The iterative scheme's bias goes like ρ^i, so this
/// needs the EMA lookups and a burn-in of about W·ln(ρ/0.005)/(1−ρ) directions, which the
/// measured transport (0.99) asks for (W = 2: about 1050).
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
    let cmp = common::Comparison::constant(&out.lightmaps, 100.0);
    let common::Deviation {
        mean,
        worst,
        texels: n,
    } = cmp.deviation();
    eprintln!(
        "furnace 0.99: mean {mean:.3}, worst {worst:.4}, {n} texels, burn-in {} of {} directions",
        out.stats.burn_in, out.stats.directions
    );
    assert!(!out.stats.burn_in_cut, "burn-in was capped");
    assert!(out.stats.burn_in > 1000, "burn-in {}", out.stats.burn_in);
    cmp.check((mean - 100.0).abs() / 100.0 < 0.03, format!("mean {mean}"));
    cmp.check(worst < 0.05, format!("worst texel {worst}"));
}

/// Coplanar overlapping surfaces (z-fighting): a second square lying exactly on one wall of
/// an albedo-0.5 furnace (emission 1, same material, its own light map) creates no energy:
/// no texel above the furnace value E/π = 2 (3 % allowed for noise), no NaN.
///
/// Nor is energy lost: the two coincident squares (the +x wall and its twin) are one surface
/// to every line, and which of them sorts in front along a line comes down to ulp-level
/// depth differences (or, at equal depth, the texel order). The one behind looks past its
/// twin (exchange.comp `twins`) and gathers what the front one does, so every texel, the
/// twins' too, has the furnace value E/π = 1 / (1 - 0.5) = 2. Before that, the one behind
/// gathered from its twin's back (nothing): the pair read 0.95 and the furnace's mean 1.57.
/// Bounds: the mean of the other walls, of the +x wall and of the twin each within 1 % of 2.
/// Measured (512 directions, 128² bundles, lavapipe): 1.9999 on the other walls, the +x wall
/// and the twin alike (mean 1.9999, worst texel 1e-4 off); before, 1.8230, 0.9536 and
/// 0.9474 (mean 1.5737).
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
    let furnace = 1.0 / (1.0 - 0.5);
    // Is texel (x, y) of light map `map` on the coincident pair (box_faces order: +x first)?
    let on_pair = |map: usize, x: u32, y: u32| {
        common::texel_world_position(&scene, map, x, y).map(|p| (p.x - 0.5).abs() < 1e-4)
    };
    let cmp = common::Comparison::constant(&out.lightmaps, furnace as f32);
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
    let mean = values.iter().map(|&v| v as f64).sum::<f64>() / values.len() as f64;
    // Mean E/π of light map `map`'s texels on (or off) the pair.
    let mean_of = |map: usize, pair_texels: bool| {
        let lm = &out.lightmaps[map];
        let mut v = Vec::new();
        for y in 0..lm.height {
            for x in 0..lm.width {
                if lm.texel(x, y)[3] > 0.0 && on_pair(map, x, y) == Some(pair_texels) {
                    v.push(lm.texel(x, y)[0] as f64);
                }
            }
        }
        (v.iter().sum::<f64>() / v.len() as f64, v.len())
    };
    let (walls_mean, walls_n) = mean_of(0, false);
    let (wall_mean, wall_n) = mean_of(0, true);
    let (twin_mean, twin_n) = mean_of(1, true);
    let worst = cmp.deviation().worst;
    eprintln!(
        "coplanar quads in a furnace: {} texels, mean {mean:.4}, brightest {brightest:.4}, worst relative deviation {worst:.4}; other walls {walls_n} texels mean {walls_mean:.4}; +x wall {wall_n} texels {wall_mean:.4}, twin {twin_n} texels {twin_mean:.4} (all {furnace})",
        values.len()
    );
    cmp.check(
        brightest < 2.0 * 1.03,
        format!("a texel reads {brightest}, above the furnace bound 2"),
    );
    cmp.check(
        walls_n > 200 && wall_n > 40 && twin_n > 40,
        format!("texels: {walls_n} on the other walls, {wall_n} + {twin_n} on the pair"),
    );
    for (what, mean) in [
        ("other walls", walls_mean),
        ("+x wall", wall_mean),
        ("twin", twin_mean),
    ] {
        cmp.check(
            (mean / furnace - 1.0).abs() < 0.01,
            format!("{what}: mean {mean}, furnace {furnace} (1 %)"),
        );
    }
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
    let cmp = common::Comparison::constant(&out.lightmaps, 1.0);
    let common::Deviation {
        mean,
        worst,
        texels: n,
    } = cmp.deviation();
    eprintln!("grazing sliver plane: {n} texels, mean {mean:.5}, worst {worst:.5}");
    assert!(out.lightmaps[0].rgba.iter().all(|v| v.is_finite()));
    cmp.check(n > 500, format!("only {n} texels"));
    cmp.check(
        (mean - 1.0).abs() < 0.01 && worst < 0.05,
        format!("mean {mean}, worst {worst}"),
    );
}

/// A zero-thickness wall: two rooms (1 m cubes, seen from inside) share the plane x = 0,
/// where each room's wall is its own quad, back to back and exactly coincident. Room A has
/// an emissive ceiling (carried by the bundles) and a point light (the direct pass); room B
/// has no light and no path to A, so its light map should be black. Baked at the origin and
/// again 10 km out along x and z, where the vertex coordinates, and so the depths' rounding
/// and the exchange's tie tolerance, are 10⁴ times larger than the rooms' own size.
///
/// Bounds: B's mean below 1e-4 of A's mean, and every texel of B below 2e-3 of it. Not zero:
/// a bundle line that passes exactly through an edge where both rooms' faces meet (the
/// rasterizer snaps vertices to a sub-pixel grid, so a few lines per bake do) can miss B's
/// faces there and meet A's at the same depth; each such line adds one fragment's worth,
/// about 1e-3 of a texel's value. Before the wall fix the dark room's mean was 8.4 % of the
/// lit room's; with black walls, the point light alone lit the dark texels next to the wall
/// to 0.84 through the shadow maps, against a lit-room mean of 1.53.
/// Measured (512 directions, 128², lavapipe): the dark room's mean 5.0e-6 and brightest
/// texel 3.1e-4 of the lit mean at the origin, 0 and 0 at 10 km.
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
    for offset in [[0.0f32; 3], [10_000.0, 0.0, 10_000.0]] {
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
        let at = |name: &str, mesh: Option<usize>| NodeDesc {
            translation: offset,
            ..NodeDesc::new(name, mesh)
        };
        s.node(at("room_a", Some(meshes[0])).with_lightmap("lit", 64));
        s.node(at("ceiling_a", Some(meshes[1])).with_lightmap("lit", 64));
        s.node(at("room_b", Some(meshes[2])).with_lightmap("dark", 64));
        s.light(
            LightDesc::point("lamp", [1.0; 3], 2.0),
            NodeDesc {
                translation: (Vec3::from(offset) + Vec3::new(-0.5, 0.6, 0.5)).to_array(),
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
            "zero-thickness wall at {offset:?}: lit room mean {lit_mean:.4}; dark room {} texels, mean {:.2e} and brightest {:.2e} of the lit mean",
            dark.len(),
            dark_mean / lit_mean,
            dark_max / lit_mean
        );
        assert!(
            lit_mean > 1.0,
            "the lit room is dark at {offset:?}: {lit_mean}"
        );
        assert!(dark.iter().all(|v| v.is_finite()));
        assert!(
            dark_mean <= 1e-4 * lit_mean,
            "light leaks through the wall at {offset:?}: the dark room's mean is {dark_mean}, the lit room's {lit_mean}"
        );
        assert!(
            dark_max <= 2e-3 * lit_mean,
            "light leaks through the wall at {offset:?}: a dark-room texel reads {dark_max}, the lit room's mean is {lit_mean}"
        );
    }
}

/// The box's texels (light map 1) by face: the top's, the four sides', the bottom's values.
fn box_faces_of(
    scene: &bundlebake::scene::Scene,
    out: &bundlebake::bake::BakeOutput,
) -> [Vec<f32>; 3] {
    let gbuffer = bundlebake::scene::lightmap::texel_gbuffer(scene);
    let first = scene.lightmaps[0].texel_count();
    let lm = &out.lightmaps[1];
    let mut faces: [Vec<f32>; 3] = Default::default();
    for t in 0..lm.rgba.len() / 4 {
        if !gbuffer.is_covered(first + t) || lm.rgba[4 * t + 3] == 0.0 {
            continue;
        }
        let face = match gbuffer.normals[first + t][1] {
            y if y > 0.5 => 0,
            y if y < -0.5 => 2,
            _ => 1,
        };
        faces[face].push(lm.rgba[4 * t]);
    }
    faces
}

/// Relative RMS of `values` against `expected`.
fn rms_from(values: &[f32], expected: f64) -> f64 {
    common::relative_rmse(values.iter().map(|&v| (v as f64, expected)))
}

/// Huge extents: the 1 m box 1 cm over a 1, 10 and 50 km black ground, under a white sky.
/// With one window over the scene, a bundle pixel at 128² is 11 m wide at 1 km and the box's
/// texels (0.125 m) go without fragments in most directions; the plan gives the box a focus
/// window of 0.0625 m pixels. Analytic values: the top sees only sky (E/π = 1), each side sky
/// above the horizon and black ground below (0.5; the ground ends 500 m out at 1 km, which
/// adds 0.0005, less further out), the bottom only ground (0). The reference, "the box alone
/// on a small plane": the same box over a 4 m black square under a map that is 1 above the
/// horizon and black below, so past the square's edge it sees what the vast ground shows,
/// baked with one 256² window.
/// Bounds: 5 % relative RMS on top and sides against both, bottom below 0.005 at every
/// size. The bottom is the test of the exchange's tie tolerance: at 10 km the old one (2⁻²⁰
/// of the depth range) exceeded the 1 cm gap and the bottom read up to 0.26, at 50 km 0.50.
/// Measured (lavapipe, 512 directions, 128²; the 256² reference at 512 too): at 1, 10 and
/// 50 km the sides' relative RMS is 1.76 %, 1.75 %, 1.75 % against analytic and 1.96 %,
/// 1.91 %, 1.91 % against the small plane, the top's below 0.01 %, and the bottom's worst
/// texel 0 at all three (before the fix 0, 0.253, 0.494). At 1024 directions the sides read
/// 1.3 %; 512 keeps a factor 2.5 below the 5 % bound at half the time.
#[test]
fn huge_ground_keeps_a_small_box_accurate() {
    let directions = 512;
    let small = common::scene_with_map(
        library::box_over_ground(4.0, 0.0, 0.01),
        "small_ground",
        (128, 64),
        |d| {
            if d.y > 0.0 {
                1.0
            } else {
                0.0
            }
        },
    );
    let reference = common::bake_checked(&small, &common::small(directions, 256));
    assert!(!reference.plan.runs(bundlebake::bake::Pass::FocusWindows));
    let [ref_top, ref_sides, _] = box_faces_of(&small, &reference);
    let mean = |v: &[f32]| v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64;
    // Texel by texel against the small-plane bake (both light maps have the same layout).
    let against_reference = |a: &[f32], b: &[f32]| -> f64 {
        common::relative_rmse(a.iter().zip(b).map(|(&x, &y)| (x as f64, y as f64)))
    };
    // Every size is baked and printed before any bound is checked, so one run measures all
    // three; the images written are those of the first size that fails.
    let mut failures = Vec::new();
    let mut first_failed = None;
    for ground in [1000.0f32, 10_000.0, 50_000.0] {
        let huge = {
            let mut s = library::box_over_ground(ground, 0.0, 0.01);
            s.environment([1.0; 3]);
            common::scene(&s, &format!("huge_ground_{ground}"))
        };
        let focused = common::bake_checked(&huge, &common::small(directions, 128));
        let focus = focused
            .plan
            .passes
            .iter()
            .find(|p| p.pass == bundlebake::bake::Pass::FocusWindows)
            .unwrap();
        assert!(focus.runs, "no focus window at {ground} m: {}", focus.why);

        let [top, sides, bottom] = box_faces_of(&huge, &focused);
        // The ground's far edge, seen from the box, adds a sliver of sky below the horizon.
        let side_expected = 0.5 + 0.5 / ground as f64;
        let analytic = [rms_from(&top, 1.0), rms_from(&sides, side_expected)];
        let referenced = [
            against_reference(&top, &ref_top),
            against_reference(&sides, &ref_sides),
        ];
        let bottom_worst = bottom.iter().copied().fold(0.0f32, f32::max);
        eprintln!(
            "box over a {ground} m ground ({}): top mean {:.4}, sides mean {:.4} (reference {:.4} / {:.4}); relative RMS top/sides against analytic {:.4}/{:.4}, against the 4 m plane {:.4}/{:.4}; bottom worst {bottom_worst:.4}",
            focus.why,
            mean(&top),
            mean(&sides),
            mean(&ref_top),
            mean(&ref_sides),
            analytic[0],
            analytic[1],
            referenced[0],
            referenced[1],
        );
        assert!(top.len() > 30 && sides.len() > 120 && bottom.len() > 30);
        assert_eq!((top.len(), sides.len()), (ref_top.len(), ref_sides.len()));
        assert!(focused
            .lightmaps
            .iter()
            .all(|l| l.rgba.iter().all(|v| v.is_finite())));
        let failed_before = failures.len();
        for (what, rms) in [
            ("top against analytic", analytic[0]),
            ("sides against analytic", analytic[1]),
            ("top against the small plane", referenced[0]),
            ("sides against the small plane", referenced[1]),
        ] {
            if rms >= 0.05 {
                failures.push(format!("{ground} m, {what}: relative RMS {rms}"));
            }
        }
        if bottom_worst >= 0.005 {
            failures.push(format!("{ground} m: bottom reads {bottom_worst}"));
        }
        if failures.len() > failed_before && first_failed.is_none() {
            first_failed = Some(focused);
        }
    }
    if let Some(focused) = first_failed {
        common::Comparison::reference(&focused.lightmaps, &reference.lightmaps)
            .only_maps(&[1])
            .check(false, failures.join("; "));
    }
}

/// Long bakes: 10⁵ directions over a plane under a sky with a bright sun, importance
/// sampled, so the weights differ from direction to direction. Every texel's accumulated
/// (radiance, count) must match the host's f64 sum of the same per-direction samples
/// within 1e-6 relative. Measured: 7.4e-9 at 10⁵ (161 s here); with a plain f32 running sum
/// in place of the compensated one, 4.4e-5 already at 10⁴ directions.
/// Then two bakes with the same seed must be bit-identical: the sky plane at 2000
/// directions, and the Cornell box (direct pass and bounces) at 200.
#[test]
fn long_bakes_keep_precision_and_repeat_bit_for_bit() {
    // BUNDLEBAKE_LONG_DIRECTIONS shortens the run while working on the accumulation.
    let directions: u32 = std::env::var("BUNDLEBAKE_LONG_DIRECTIONS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(100_000);
    let sun = glam::Vec3::new(0.4, 0.8, -0.3).normalize();
    let scene = common::scene_with_map(library::open_sky(8), "long_bake", (64, 32), move |d| {
        if d.angle_between(sun) < 0.2 {
            50.0
        } else if d.y > 0.0 {
            0.5
        } else {
            0.0
        }
    });
    let texels = scene.texel_count() as u32;
    let settings = BakeSettings {
        trace_texels: (0..texels).collect(),
        ..common::small(directions, 16)
    };
    let started = std::time::Instant::now();
    let out = common::bake_checked(&scene, &settings);
    let (mut worst, mut traced) = (0.0f64, 0);
    for t in &out.stats.traced {
        if t.host[3] == 0.0 {
            continue;
        }
        for k in 0..4 {
            let rel = (t.gpu[k] - t.host[k]).abs() / t.host[k].abs().max(1e-30);
            worst = worst.max(rel);
        }
        traced += 1;
    }
    eprintln!(
        "{directions} directions in {:.1} s: {traced} texels, worst relative difference from the f64 sums {worst:.2e}",
        started.elapsed().as_secs_f64()
    );
    assert!(traced >= 4, "{traced} texels traced");
    assert!(worst < 1e-6, "accumulation drifted by {worst:.2e}");
    assert!(out.lightmaps[0].rgba.iter().all(|v| v.is_finite()));

    let short = BakeSettings {
        trace_texels: Vec::new(),
        ..common::small(2000, 16)
    };
    let cornell = common::scene(&library::cornell_box(), "long_bake_cornell");
    let small_cornell = BakeSettings {
        light_samples: 16,
        ..common::small(200, 64)
    };
    for (scene, settings) in [(&scene, &short), (&cornell, &small_cornell)] {
        let a = common::bake_checked(scene, settings);
        let b = common::bake_checked(scene, settings);
        for (la, lb) in a.lightmaps.iter().zip(&b.lightmaps) {
            let same = la
                .rgba
                .iter()
                .zip(&lb.rgba)
                .all(|(x, y)| x.to_bits() == y.to_bits());
            assert!(same, "two bakes with the same seed differ");
        }
    }
}

/// An open sky far brighter than 2^63 (the fixed-point sums' range at zero fraction bits,
/// where 1e19 used to saturate at 9.2e18): every texel reads the sky's radiance to f32
/// precision up to 1e30, and a brighter source is refused by name.
#[test]
fn very_bright_skies_bake_exactly_and_brighter_ones_are_refused() {
    let base = common::scene(&library::open_sky(16), "bright_sky");
    for radiance in [1e19f32, 1e30] {
        let mut scene = base.clone();
        scene.environment = glam::Vec3::splat(radiance);
        let out = common::bake_checked(&scene, &common::small(16, 64));
        let cmp = common::Comparison::constant(&out.lightmaps, radiance);
        let common::Deviation { worst, texels, .. } = cmp.deviation();
        eprintln!("sky {radiance:e}: worst relative error {worst:.2e} over {texels} texels");
        // Measured: exact (0) at both radiances.
        cmp.check(
            texels > 100 && worst < 1e-5,
            format!("sky {radiance:e}: worst {worst}"),
        );
    }
    let mut scene = base.clone();
    scene.environment = glam::Vec3::splat(1e35);
    let ctx = common::context();
    let err = bundlebake::bake::bake(&ctx, &scene, &common::small(4, 32), &mut |_, _| {})
        .err()
        .expect("a sky of 1e35 must be refused");
    assert!(
        err.to_string().contains("environment sends radiance 1e35"),
        "{err}"
    );
}

/// An object resting on a floor hides part of the floor texels along its foot. The bottom
/// row of its sides gathers most of its bounced light from those texels, and must see the
/// light of their visible part, not a mean diluted by the hidden part, which no line can
/// reach. The scene: the grey 1 m box standing on a 4 m ground of albedo 0.8 under a white
/// sky, 32² maps (texels of about 15 cm, so the ground's foot row is partly under the box),
/// against the CPU reference (1024 paths a texel), which traces each point's light.
/// Bound: the sides' bottom row within 2 % of the reference in the mean and 3 % relative
/// RMSE, the rest of the sides within 2 % in the mean.
/// Measured (lavapipe, 1024 directions, 128² bundles, 32 bottom-row texels): mean +0.73 %,
/// relative RMSE 1.14 %, the rest +0.13 %. With the hidden fragments in the lookups' mean:
/// bottom row -3.44 % and 3.58 %, the rest +0.09 %.
#[test]
fn a_box_on_a_bright_ground_gets_the_light_of_the_ground_at_its_foot() {
    use bundlebake::reference::{reference, ReferenceSettings};
    let mut builder = library::box_over_ground(4.0, 0.8, 0.0);
    builder.environment([1.0; 3]);
    let scene = common::scene(&builder, "box_on_ground");
    let settings = ReferenceSettings {
        samples_per_texel: 1024,
        ..Default::default()
    };
    let truth = common::reference_images(&reference(&scene, &settings).unwrap());
    let out = common::bake_checked(&scene, &common::small(1024, 128));

    let gbuffer = bundlebake::scene::lightmap::texel_gbuffer(&scene);
    let first = scene.lightmaps[0].texel_count();
    let (baked, expected) = (&out.lightmaps[1], &truth[1]);
    let (mut bottom, mut rest) = (Vec::new(), Vec::new());
    for t in 0..baked.rgba.len() / 4 {
        let g = first + t;
        if !gbuffer.is_covered(g) || expected.rgba[4 * t + 3] == 0.0 {
            continue;
        }
        if gbuffer.normals[g][1].abs() > 0.5 {
            continue; // top or bottom face
        }
        let pair = (baked.rgba[4 * t] as f64, expected.rgba[4 * t] as f64);
        let texel_size = gbuffer.positions[g][3];
        if gbuffer.positions[g][1] < texel_size {
            bottom.push(pair);
        } else {
            rest.push(pair);
        }
    }
    let mean_error = |pairs: &[(f64, f64)]| {
        let (b, e) = pairs
            .iter()
            .fold((0.0, 0.0), |(b, e), &(x, y)| (b + x, e + y));
        b / e - 1.0
    };
    let (bottom_bias, rest_bias) = (mean_error(&bottom), mean_error(&rest));
    let bottom_rmse = common::relative_rmse(bottom.iter().copied());
    let report = format!(
        "sides' bottom row ({} texels): mean {bottom_bias:+.4}, relative RMSE {bottom_rmse:.4}; rest of the sides ({} texels): mean {rest_bias:+.4}",
        bottom.len(),
        rest.len()
    );
    eprintln!("{report}");
    let cmp = common::Comparison::reference(&out.lightmaps, &truth).only_maps(&[1]);
    cmp.check(bottom.len() >= 16 && rest.len() >= 100, &report);
    cmp.check(bottom_bias.abs() < 0.02 && bottom_rmse < 0.03, &report);
    cmp.check(rest_bias.abs() < 0.02, &report);
}
