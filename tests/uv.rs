//! Generated light-map UVs: meshes without (or with unusable) `TEXCOORD_1`, loaded through
//! the real loader and baked on the test device under a white sky, where every covered
//! texel of a convex mesh must read E/π = 1.

mod common;

use anyhow::Result;
use bundlebake::scene::builder::{chart_quads, MaterialDesc, MeshDesc, NodeDesc, SceneBuilder};
use bundlebake::scene::geometry::box_faces;
use bundlebake::scene::library::{uv_sphere, GUTTER_TEXELS};
use bundlebake::scene::{lightmap, load, LoadOptions, Scene, UvMode};
use glam::{Vec2, Vec3};

/// A white-sky scene of `meshes`, one node each (named after the mesh), no light-map extras.
fn sky_scene(meshes: Vec<MeshDesc>) -> SceneBuilder {
    let mut s = SceneBuilder::new();
    s.environment([1.0, 1.0, 1.0]);
    s.material(MaterialDesc::diffuse("white", [0.5; 3]));
    for m in meshes {
        let name = m.name.clone();
        let mesh = s.mesh(m);
        s.node(NodeDesc::new(name, Some(mesh)));
    }
    s
}

/// A 1 m box (outward faces, one chart per face) named `name`, its TEXCOORD_1 dropped.
fn box_without_uvs(name: &str, centre: Vec3) -> MeshDesc {
    let faces = box_faces(centre, Vec3::splat(0.5));
    let g = chart_quads(&[faces], 64, GUTTER_TEXELS).expect("six charts fit");
    let mut mesh = g[0].to_mesh(name, 0);
    mesh.uv1 = None;
    mesh
}

fn load_with(builder: &SceneBuilder, name: &str, options: &LoadOptions) -> Result<Scene> {
    let dir = common::temp_dir(name);
    let path = dir.path().join(format!("{name}.gltf"));
    builder.write_gltf(&path).unwrap();
    load(&path, options)
}

/// No texel centre of a map claimed by two triangles, every UV inside [0, 1].
fn assert_no_overlaps(scene: &Scene) {
    lightmap::coverage(scene).expect("no overlap between nodes");
    for (m, lm) in scene.lightmaps.iter().enumerate() {
        let parts: Vec<_> = scene
            .instances
            .iter()
            .filter(|i| i.lightmap == Some(m))
            .collect();
        assert_eq!(
            lightmap::overlap_within(&parts, lm.width, lm.height),
            None,
            "light map '{}' overlaps itself",
            lm.name
        );
        for i in &parts {
            assert!(i
                .lightmap_uvs
                .iter()
                .all(|uv| uv.cmpge(Vec2::ZERO).all() && uv.cmple(Vec2::ONE).all()));
        }
    }
}

/// Bakes under the white sky (64 directions, 128² bundles) and checks the covered texels
/// read 1 ([`common::check_reads_one`]).
fn bake_reads_one(scene: &Scene) -> usize {
    let out = common::bake_checked(scene, &common::small(64, 128));
    common::check_reads_one(&out.lightmaps)
}

#[test]
fn a_box_without_light_map_uvs_gets_six_charts_that_all_read_the_sky() {
    let builder = sky_scene(vec![box_without_uvs("box", Vec3::ZERO)]);
    let scene = load_with(&builder, "box", &LoadOptions::default()).unwrap();
    let lm = &scene.lightmaps[0];
    let g = lm.generated_uvs.as_ref().expect("generated");
    eprintln!("{g:?}, {}x{}", lm.width, lm.height);
    assert_eq!(g.charts, 6);
    assert!(!g.replaced_unusable);
    assert!(g.reasons[0].contains("mesh 'box'") && g.reasons[0].contains("no TEXCOORD_1"));
    // The default budget: about --lightmap-res² (256²) texels for the one map.
    assert!(
        (200..=300).contains(&lm.width),
        "{}x{} map",
        lm.width,
        lm.height
    );
    assert_no_overlaps(&scene);
    // The six faces' charts hold about 6 / texel_size² texels.
    let texels = bake_reads_one(&scene);
    let faces = 6.0 / f64::from(g.texel_size).powi(2);
    assert!(
        (texels as f64) > faces && (texels as f64) < 1.15 * faces,
        "{texels} covered texels for {faces:.0} texels of faces"
    );
}

#[test]
fn texel_size_sets_the_map_size_and_lightmap_res_overrides_it() {
    let builder = sky_scene(vec![box_without_uvs("box", Vec3::ZERO)]);
    let options = LoadOptions {
        texel_size: Some(0.05),
        ..LoadOptions::default()
    };
    let scene = load_with(&builder, "texel", &options).unwrap();
    let lm = &scene.lightmaps[0];
    let g = lm.generated_uvs.as_ref().unwrap();
    assert!((g.texel_size - 0.05).abs() < 1e-6, "{}", g.texel_size);
    // Six 20x20 charts (21 with margins) and 2-texel gutters: at least 6 * 23² texels.
    assert!(
        (60..=90).contains(&lm.width),
        "{}x{} map",
        lm.width,
        lm.height
    );
    assert_no_overlaps(&scene);

    let mut builder = builder;
    let mut pinned = NodeDesc::new("box", Some(0));
    pinned.lightmap_res = Some(32);
    builder = {
        let mut s = SceneBuilder::new();
        s.environment([1.0; 3]);
        s.material(MaterialDesc::diffuse("white", [0.5; 3]));
        s.mesh(builder.meshes()[0].clone());
        s.node(pinned);
        s
    };
    let scene = load_with(&builder, "pinned", &options).unwrap();
    let lm = &scene.lightmaps[0];
    assert_eq!((lm.width, lm.height), (32, 32));
    let g = lm.generated_uvs.as_ref().unwrap();
    assert!(g.texel_size > 0.1, "texel {} m fits 32²", g.texel_size);
    assert_no_overlaps(&scene);
}

#[test]
fn a_sphere_without_light_map_uvs_bakes_without_overlaps() {
    let mut sphere = uv_sphere(Vec3::ZERO, 1.0, 48, 24, 0);
    sphere.uv1 = None;
    let scene = load_with(&sky_scene(vec![sphere]), "sphere", &LoadOptions::default()).unwrap();
    let lm = &scene.lightmaps[0];
    let g = lm.generated_uvs.as_ref().unwrap();
    eprintln!("sphere: {g:?}, {}x{}", lm.width, lm.height);
    assert_no_overlaps(&scene);
    let covered = lightmap::coverage(&scene).unwrap()[0]
        .iter()
        .filter(|&&c| c)
        .count();
    let fraction = covered as f64 / lm.texel_count() as f64;
    // Measured: 0.494 of the 266² map covered (74 charts, 67 % of it in their rectangles).
    assert!(fraction > 0.45, "covered fraction {fraction}");
    // Convex, under a constant sky: E/π = 1 everywhere (faceted, so exactly).
    bake_reads_one(&scene);
}

/// The MultiUVTest case: all six faces of a cube on one patch of TEXCOORD_1.
fn cube_on_one_patch(name: &str) -> MeshDesc {
    let mut mesh = box_without_uvs(name, Vec3::ZERO);
    let corners = [[0.1, 0.1], [0.9, 0.1], [0.9, 0.9], [0.1, 0.9]];
    mesh.uv1 = Some((0..mesh.positions.len()).map(|v| corners[v % 4]).collect());
    mesh
}

#[test]
fn overlapping_light_map_uvs_are_an_error_with_keep_and_regenerated_with_auto() {
    let builder = sky_scene(vec![cube_on_one_patch("dice")]);
    let keep = LoadOptions {
        uv: UvMode::Keep,
        ..LoadOptions::default()
    };
    let message = format!("{:#}", load_with(&builder, "keep", &keep).unwrap_err());
    assert!(
        message.contains("mesh 'dice' (node 'dice')") && message.contains("overlap"),
        "{message}"
    );
    let scene = load_with(&builder, "auto", &LoadOptions::default()).unwrap();
    let g = scene.lightmaps[0].generated_uvs.as_ref().unwrap();
    assert!(g.replaced_unusable, "{g:?}");
    assert_eq!(g.charts, 6);
    assert_no_overlaps(&scene);
    bake_reads_one(&scene);
}

#[test]
fn every_mesh_with_unusable_uvs_is_named_in_one_error() {
    let mut outside = box_without_uvs("outside", Vec3::new(3.0, 0.0, 0.0));
    outside.uv1 = Some(vec![[1.5, 0.5]; outside.positions.len()]);
    let builder = sky_scene(vec![
        box_without_uvs("missing_a", Vec3::ZERO),
        cube_on_one_patch("stacked"),
        outside,
        box_without_uvs("missing_b", Vec3::new(-3.0, 0.0, 0.0)),
    ]);
    let keep = LoadOptions {
        uv: UvMode::Keep,
        ..LoadOptions::default()
    };
    let message = format!("{:#}", load_with(&builder, "all", &keep).unwrap_err());
    for words in [
        "mesh 'missing_a' (node 'missing_a'): has no TEXCOORD_1",
        "mesh 'missing_b' (node 'missing_b'): has no TEXCOORD_1",
        "mesh 'stacked' (node 'stacked'): TEXCOORD_1 triangles overlap",
        "mesh 'outside' (node 'outside'): TEXCOORD_1 leaves [0, 1]",
    ] {
        assert!(
            message.contains(words),
            "'{words}' missing from:\n{message}"
        );
    }
    // Auto: all four maps generated, the same texel size everywhere.
    let scene = load_with(&builder, "all_auto", &LoadOptions::default()).unwrap();
    let sizes: Vec<f32> = scene
        .lightmaps
        .iter()
        .map(|lm| lm.generated_uvs.as_ref().unwrap().texel_size)
        .collect();
    assert!(sizes.iter().all(|&s| s == sizes[0]), "{sizes:?}");
    assert_no_overlaps(&scene);
}

#[test]
fn regenerate_replaces_valid_uvs_and_valid_uvs_are_kept_otherwise() {
    let faces = box_faces(Vec3::ZERO, Vec3::splat(0.5));
    let g = chart_quads(&[faces], 64, GUTTER_TEXELS).unwrap();
    let builder = sky_scene(vec![g[0].to_mesh("authored", 0)]);
    let kept = load_with(&builder, "kept", &LoadOptions::default()).unwrap();
    assert!(kept.lightmaps[0].generated_uvs.is_none());
    assert_eq!(kept.lightmaps[0].width, 256, "--lightmap-res default");
    let options = LoadOptions {
        uv: UvMode::Regenerate,
        ..LoadOptions::default()
    };
    let regenerated = load_with(&builder, "regen", &options).unwrap();
    let g = regenerated.lightmaps[0].generated_uvs.as_ref().unwrap();
    assert_eq!(g.reasons, vec!["--uv regenerate".to_string()]);
    assert_ne!(
        kept.instances[0].lightmap_uvs,
        regenerated.instances[0].lightmap_uvs
    );
}

/// Time, charts and utilisation on a mesh of 50 k triangles (printed; the timing is not
/// asserted, the layout is).
#[test]
fn a_fifty_thousand_triangle_mesh_is_charted_without_overlaps() {
    let mut sphere = uv_sphere(Vec3::ZERO, 1.0, 224, 114, 0);
    sphere.uv1 = None;
    let triangles = sphere.indices.len() / 3;
    assert!(triangles >= 50_000, "{triangles}");
    let builder = sky_scene(vec![sphere]);
    let start = std::time::Instant::now();
    let scene = load_with(&builder, "dense", &LoadOptions::default()).unwrap();
    let lm = &scene.lightmaps[0];
    let g = lm.generated_uvs.as_ref().unwrap();
    eprintln!(
        "{triangles} triangles: load {:.2} s (charting + packing {:.2} s), {} charts, {}x{} map, {:.1} % in rectangles, {:.1} % in charts",
        start.elapsed().as_secs_f64(),
        g.seconds,
        g.charts,
        lm.width,
        lm.height,
        100.0 * g.rect_utilisation,
        100.0 * g.chart_utilisation
    );
    assert_no_overlaps(&scene);
    assert!(g.chart_utilisation > 0.4, "{g:?}");
}
