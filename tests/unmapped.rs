//! Meshes without a light map (`extras.bundlebake.lightmap: false`, and emitters without
//! `TEXCOORD_1`): what the loader makes of them, and that they still occlude and emit in the
//! bake, against analytic values, the CPU reference and the same scenes with a map.

mod common;

use anyhow::Result;
use bundlebake::bake::{BakeSettings, Pass};
use bundlebake::io::Image;
use bundlebake::reference::{reference, ReferenceSettings};
use bundlebake::scene::builder::{chart_quads, MaterialDesc, NodeDesc, SceneBuilder};
use bundlebake::scene::library::{self, horizontal_square, GUTTER_TEXELS};
use bundlebake::scene::{load, LoadOptions, Scene, Unmapped, UnmappedReason, UvMode};
use glam::Vec3;
use serde_json::Value;

/// Writes `builder`, lets `edit` change the glTF JSON, and loads it with `options`.
fn load_edited(
    builder: &SceneBuilder,
    name: &str,
    options: &LoadOptions,
    edit: impl FnOnce(&mut Value),
) -> Result<Scene> {
    let dir = common::temp_dir(name);
    let path = dir.path().join(format!("{name}.gltf"));
    builder.write_gltf(&path).unwrap();
    let mut json: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    edit(&mut json);
    std::fs::write(&path, serde_json::to_string(&json).unwrap()).unwrap();
    load(&path, options)
}

fn load_with(builder: &SceneBuilder, name: &str, options: &LoadOptions) -> Result<Scene> {
    load_edited(builder, name, options, |_| {})
}

/// glTF node `name`'s `extras.bundlebake`, created when missing.
fn node_extras<'a>(json: &'a mut Value, name: &str) -> &'a mut serde_json::Map<String, Value> {
    let node = json["nodes"]
        .as_array_mut()
        .unwrap()
        .iter_mut()
        .find(|n| n["name"] == name)
        .unwrap();
    if node.get("extras").is_none() {
        node["extras"] = serde_json::json!({"bundlebake": {}});
    }
    node["extras"]["bundlebake"].as_object_mut().unwrap()
}

/// [`library::occluder`] with the floor grey (albedo `floor`) and the square (albedo
/// `square`) marked `lightmap: false` when `unmapped`; the floor keeps the chart it has in
/// the library scene, so maps of both variants compare texel by texel.
fn occluder_scene(floor: f32, square: f32, unmapped: bool, res: u32) -> SceneBuilder {
    let mut s = SceneBuilder::new();
    s.environment([1.0; 3]);
    let floor_m = s.material(MaterialDesc::diffuse("floor", [floor; 3]));
    let square_m = s.material(MaterialDesc {
        double_sided: true,
        ..MaterialDesc::diffuse("occluder", [square; 3])
    });
    let g = chart_quads(
        &[
            vec![horizontal_square(
                library::OCCLUDER_FLOOR_SIDE,
                0.0,
                Vec3::Y,
            )],
            vec![horizontal_square(
                library::OCCLUDER_SIDE,
                library::OCCLUDER_HEIGHT,
                Vec3::Y,
            )],
        ],
        res,
        GUTTER_TEXELS,
    )
    .expect("two charts fit");
    let floor_mesh = s.mesh(g[0].to_mesh("floor", floor_m));
    let mut square_mesh = g[1].to_mesh("occluder", square_m);
    let node = NodeDesc::new("floor", Some(floor_mesh)).with_lightmap("occluder", res);
    s.node(node);
    let node = if unmapped {
        square_mesh.uv1 = None; // no UVs needed, none generated
        NodeDesc::new("occluder", None).without_lightmap()
    } else {
        NodeDesc::new("occluder", None).with_lightmap("occluder", res)
    };
    let square_mesh = s.mesh(square_mesh);
    s.node(NodeDesc {
        mesh: Some(square_mesh),
        ..node
    });
    s
}

/// [`library::small_emitter`] (a 0.2 m light of radiance 10, 0.5 m above a black floor) with
/// the light's `TEXCOORD_1` dropped and its node naming no light map when `unmapped`; a
/// white 1×1 `emissiveTexture` on the light when `textured`.
fn small_emitter_scene(unmapped: bool, textured: bool, res: u32) -> SceneBuilder {
    let mut s = SceneBuilder::new();
    let white = textured.then(|| s.rgb_texture(1, 1, &[255, 255, 255]));
    let floor_m = s.material(MaterialDesc::diffuse("floor", [0.0; 3]));
    let light_m = s.material(MaterialDesc {
        emissive_texture: white,
        ..MaterialDesc::emissive("light", [0.0; 3], [library::SMALL_EMITTER_RADIANCE; 3])
    });
    let g = chart_quads(
        &[
            vec![horizontal_square(
                library::SMALL_EMITTER_FLOOR_SIDE,
                0.0,
                Vec3::Y,
            )],
            vec![horizontal_square(
                library::SMALL_EMITTER_SIDE,
                library::SMALL_EMITTER_HEIGHT,
                Vec3::NEG_Y,
            )],
        ],
        res,
        GUTTER_TEXELS,
    )
    .expect("two charts fit");
    let floor = s.mesh(g[0].to_mesh("floor", floor_m));
    let mut lamp = g[1].to_mesh("light", light_m);
    let node = if unmapped {
        lamp.uv1 = None;
        NodeDesc::new("light", None)
    } else {
        NodeDesc::new("light", None).with_lightmap("small_emitter", res)
    };
    let lamp = s.mesh(lamp);
    s.node(NodeDesc::new("floor", Some(floor)).with_lightmap("small_emitter", res));
    s.node(NodeDesc {
        mesh: Some(lamp),
        ..node
    });
    s
}

fn unmapped(node: &str, reason: UnmappedReason) -> Unmapped {
    Unmapped {
        node: node.into(),
        mesh: node.into(),
        reason,
    }
}

#[test]
fn a_node_with_lightmap_false_gets_no_map_and_needs_no_uvs() {
    // --uv keep would reject the occluder's missing TEXCOORD_1 if it needed a map.
    let options = LoadOptions {
        uv: UvMode::Keep,
        ..Default::default()
    };
    let scene = load_with(&occluder_scene(0.0, 0.0, true, 64), "off", &options).unwrap();
    assert_eq!(scene.lightmaps.len(), 1);
    assert_eq!(scene.lightmaps[0].nodes, vec!["floor".to_string()]);
    assert!(scene.lightmaps[0].generated_uvs.is_none());
    assert_eq!(scene.instances[1].lightmap, None);
    assert!(scene.instances[1].lightmap_uvs.is_empty());
    assert_eq!(
        scene.unmapped,
        vec![unmapped("occluder", UnmappedReason::Extras)]
    );
    // Even --uv regenerate leaves it alone: the node said no.
    let options = LoadOptions {
        uv: UvMode::Regenerate,
        ..Default::default()
    };
    let scene = load_with(&occluder_scene(0.0, 0.0, true, 64), "off-regen", &options).unwrap();
    assert_eq!(
        (scene.lightmaps.len(), scene.instances[1].lightmap),
        (1, None)
    );
}

#[test]
fn emitters_without_texcoord_1_get_no_map_unless_asked_for_one() {
    let builder = small_emitter_scene(true, false, 64);
    for uv in [UvMode::Auto, UvMode::Keep] {
        let options = LoadOptions {
            uv,
            ..Default::default()
        };
        let scene = load_with(&builder, "emitter", &options).unwrap();
        assert_eq!(scene.lightmaps.len(), 1, "{uv:?}");
        assert!(scene.lightmaps[0].generated_uvs.is_none(), "{uv:?}");
        assert_eq!(
            scene.unmapped,
            vec![unmapped("light", UnmappedReason::EmitterWithoutUvs)]
        );
    }
    // --uv regenerate, a light-map name or a textured emission give it a map.
    let options = LoadOptions {
        uv: UvMode::Regenerate,
        ..Default::default()
    };
    let regenerated = load_with(&builder, "emitter-regen", &options).unwrap();
    let named = load_edited(&builder, "emitter-named", &LoadOptions::default(), |j| {
        node_extras(j, "light").insert("lightmap".into(), "lamp".into());
    })
    .unwrap();
    let textured = small_emitter_scene(true, true, 64);
    let textured = load_with(&textured, "emitter-textured", &LoadOptions::default()).unwrap();
    for (what, scene) in [
        ("--uv regenerate", regenerated),
        ("named", named),
        ("textured", textured),
    ] {
        assert!(scene.unmapped.is_empty(), "{what}");
        assert!(scene.instances[1].lightmap.is_some(), "{what}");
        let map = &scene.lightmaps[scene.instances[1].lightmap.unwrap()];
        assert!(map.generated_uvs.is_some(), "{what}");
    }
}

#[test]
fn bad_lightmap_extras_are_errors_that_name_the_node() {
    let builder = occluder_scene(0.0, 0.0, false, 64);
    let bad = |tag: &str, value: Value, res: Option<Value>| -> String {
        let e = load_edited(&builder, tag, &LoadOptions::default(), |j| {
            let extras = node_extras(j, "occluder");
            extras.insert("lightmap".into(), value);
            extras.remove("lightmap_res");
            if let Some(r) = res {
                extras.insert("lightmap_res".into(), r);
            }
        })
        .unwrap_err();
        format!("{e:#}")
    };
    for (tag, value) in [
        ("number", serde_json::json!(3)),
        ("true", serde_json::json!(true)),
        ("empty", serde_json::json!(" ")),
    ] {
        let e = bad(tag, value, None);
        assert!(
            e.contains("node 'occluder'")
                && e.contains("extras.bundlebake.lightmap must be an atlas name")
                && e.contains("or false"),
            "{tag}: {e}"
        );
    }
    let e = bad("false-res", serde_json::json!(false), Some(64.into()));
    assert!(
        e.contains("node 'occluder'") && e.contains("lightmap is false") && e.contains("64"),
        "{e}"
    );
    // Nothing left to bake.
    let e = load_edited(&builder, "none", &LoadOptions::default(), |j| {
        for node in ["floor", "occluder"] {
            let extras = node_extras(j, node);
            extras.clear();
            extras.insert("lightmap".into(), false.into());
        }
    })
    .unwrap_err();
    assert!(
        format!("{e:#}").contains("no mesh has a light map"),
        "{e:#}"
    );
}

#[test]
fn an_unmapped_emitter_whose_texture_reads_the_missing_texcoord_1_is_an_error() {
    let builder = small_emitter_scene(true, true, 64);
    let e = load_edited(&builder, "texcoord1", &LoadOptions::default(), |j| {
        j["materials"][1]["emissiveTexture"]["texCoord"] = 1.into(); // the light's material
        node_extras(j, "light").insert("lightmap".into(), false.into());
    })
    .unwrap_err();
    let e = format!("{e:#}");
    assert!(
        e.contains("node 'light'") && e.contains("'light'") && e.contains("TEXCOORD_1"),
        "{e}"
    );
}

/// Floor texels within `radius` of the centre against `expected(p)`.
fn floor_comparison<'a>(
    scene: &Scene,
    maps: &'a [Image],
    radius: f32,
    expected: impl Fn(Vec3) -> Option<f64>,
) -> common::Comparison<'a> {
    common::Comparison::per_texel(maps, |map, x, y| {
        let p = common::texel_world_position(scene, map, x, y)?;
        if map != 0 || p.y.abs() > 1e-4 || p.x.hypot(p.z) > radius {
            return None;
        }
        expected(p).map(|e| [e as f32; 3])
    })
}

/// Mean of the compared values over the mean of what they are compared with.
fn mean_ratio(cmp: &common::Comparison) -> f64 {
    let expected: Vec<f64> = cmp
        .expected
        .iter()
        .flat_map(|e| e.rgba.chunks_exact(4))
        .filter(|t| t[3] > 0.0)
        .map(|t| t[0] as f64)
        .collect();
    let mean = expected.iter().sum::<f64>() / expected.len() as f64;
    cmp.deviation().mean / mean
}

/// `maps[0]` where `actual[0]` is covered: a map of the same layout whose other texels
/// (the chart of a node that has no map in `actual`) are left out.
fn same_texels<'a>(actual: &'a [Image], maps: &[Image]) -> common::Comparison<'a> {
    common::Comparison::per_texel(actual, |map, x, y| {
        let t = maps[map].texel(x, y);
        (t[3] > 0.0).then_some([t[0], t[1], t[2]])
    })
}

/// The reference's maps as images, only texels wholly inside the charts compared.
fn reference_images(scene: &Scene, samples_per_texel: u32) -> Vec<Image> {
    let settings = ReferenceSettings {
        samples_per_texel,
        ..Default::default()
    };
    common::reference_images(&reference(scene, &settings).unwrap())
}

/// A square without a light map over a grey floor under a white sky still casts its
/// shadow, and reflects nothing: the floor (which does not see itself) reads 1 − F although
/// the square's albedo is 0.8, in the bake, in the CPU reference, and exactly as in the
/// same scene with a black square that has a map.
#[test]
fn an_occluder_without_a_light_map_casts_its_shadow_and_reflects_nothing() {
    let res = 128;
    let scene = common::scene(&occluder_scene(0.5, 0.8, true, res), "unmapped_occluder");
    let mapped = common::scene(&occluder_scene(0.5, 0.0, false, res), "mapped_occluder");
    let settings = common::small(2048, 256);
    let out = common::bake_checked(&scene, &settings);
    let with_map = common::bake_checked(&mapped, &settings);
    assert_eq!(out.lightmaps.len(), 1, "no map for the square");
    assert_eq!(out.plan.running(), with_map.plan.running());

    let analytic = |p: Vec3| Some(1.0 - library::occluder_form_factor(p.x as f64, p.z as f64));
    let cmp = floor_comparison(&scene, &out.lightmaps, 0.15, analytic);
    let centre = cmp.deviation();
    // The whole floor against the bake with a mapped black square: the same light.
    let same = same_texels(&out.lightmaps, &with_map.lightmaps);
    let same_rmse = same.relative_rmse();
    let truth = reference_images(&scene, 1024);
    let against_reference = common::Comparison::reference(&out.lightmaps, &truth);
    let reference_rmse = against_reference.relative_rmse();
    // Were the square to reflect (albedo 0.8 over a floor of 0.5), the reference would read
    // about a third more than 1 − F under it.
    let ref_cmp = floor_comparison(&scene, &truth, 0.15, analytic);
    let reference_ratio = mean_ratio(&ref_cmp);
    eprintln!(
        "unmapped occluder: {} texels under the centre, worst {:.4} against 1 - F; {} floor texels, rel. RMSE {same_rmse:.2e} against the mapped black square, {reference_rmse:.4} against the reference (1024 paths a texel); reference mean / (1 - F) under the centre {reference_ratio:.4}",
        centre.texels,
        centre.worst,
        same.deviation().texels
    );
    // Measured (lavapipe): 37 texels, worst 2.3 % (the tolerance of the mapped occluder's
    // test, tests/analytic.rs); 8649 floor texels identical to the mapped square's bake;
    // 0.74 % RMSE against the reference, whose mean is 1.006 × (1 − F) under the square.
    cmp.check(centre.texels >= 9, format!("only {} texels", centre.texels));
    cmp.check(centre.worst < 0.03, format!("worst {} > 3 %", centre.worst));
    same.check(
        same_rmse < 1e-6,
        format!("{same_rmse} against the mapped square"),
    );
    against_reference.check(
        reference_rmse < 0.02,
        format!("relative RMSE {reference_rmse} against the reference"),
    );
    ref_cmp.check(
        (reference_ratio - 1.0).abs() < 0.02,
        format!("the reference reads {reference_ratio} × (1 - F) under the unmapped square"),
    );
}

/// An emitter without TEXCOORD_1 (so without a map) lights the floor by radiance × F through
/// the direct pass, and through the bundles alone with `--direct off`, exactly as the same
/// emitter with a map does.
#[test]
fn an_emitter_without_a_light_map_lights_the_floor() {
    let scene = common::scene(&small_emitter_scene(true, false, 64), "unmapped_emitter");
    let mapped = common::scene(&small_emitter_scene(false, false, 64), "mapped_emitter");
    assert_eq!(scene.lightmaps.len(), 1);
    let expected = |p: Vec3| {
        Some(
            library::SMALL_EMITTER_RADIANCE as f64
                * library::parallel_square_form_factor(
                    p.x as f64,
                    p.z as f64,
                    library::SMALL_EMITTER_SIDE as f64,
                    library::SMALL_EMITTER_HEIGHT as f64,
                ),
        )
    };
    // The shadow maps' resolution follows the maps' texel size, which the lamp's own texels
    // change: pinned, so both variants sample the same shadows.
    let direct = BakeSettings {
        light_samples: 64,
        shadow_res: Some(256),
        ..common::small(1, 256)
    };
    let bundles = BakeSettings {
        direct_light: false,
        ..common::small(640, 256)
    };
    for (what, settings, pass) in [
        ("direct pass", direct, Pass::DirectEmitters),
        ("bundles", bundles, Pass::Bundles),
    ] {
        let out = common::bake_checked(&scene, &settings);
        let with_map = common::bake_checked(&mapped, &settings);
        assert_eq!(out.plan.running(), vec![pass], "{what}");
        let cmp = floor_comparison(&scene, &out.lightmaps, 0.8, expected);
        let dev = cmp.deviation();
        let rmse = cmp.relative_rmse();
        let mean_error = mean_ratio(&cmp) - 1.0;
        let same = same_texels(&out.lightmaps, &with_map.lightmaps);
        let same_rmse = same.relative_rmse();
        eprintln!(
            "unmapped emitter, {what}: {} floor texels, rel. RMSE {rmse:.4}, worst {:.4}, mean off by {mean_error:.4}; rel. RMSE {same_rmse:.2e} against the mapped emitter",
            dev.texels, dev.worst
        );
        // Measured (lavapipe, 1264 texels): direct pass worst 1.6 % (the mapped emitter's
        // tolerance, tests/direct.rs), mean off by 0.03 %; bundles alone RMSE 18 % (a 2.5 %
        // target found by few directions) but mean off by 0.4 %; both bit-identical to the
        // mapped emitter's bakes (the floor sees the same emission either way).
        cmp.check(dev.texels > 500, format!("{} texels", dev.texels));
        if pass == Pass::DirectEmitters {
            cmp.check(dev.worst < 0.02, format!("{what}: worst {}", dev.worst));
        } else {
            cmp.check(
                mean_error.abs() < 0.03,
                format!("{what}: mean off by {mean_error}"),
            );
        }
        same.check(
            same_rmse < 1e-6,
            format!("{what}: {same_rmse} against the mapped emitter"),
        );
    }
}

/// A half-black emissive texture on a small light without a map: the direct pass reads the
/// texture at its samples, as the reference does at its path vertices. With `--direct off`
/// the bundles would need per-texel emission it has not got, which is an error.
#[test]
fn a_textured_emitter_without_a_light_map_is_sampled_or_refused() {
    let mut s = SceneBuilder::new();
    let halves = s.rgb_texture(2, 1, &[0, 0, 0, 255, 255, 255]);
    let floor_m = s.material(MaterialDesc::diffuse("floor", [0.0; 3]));
    let light_m = s.material(MaterialDesc {
        emissive_texture: Some(halves),
        ..MaterialDesc::emissive("half lit", [0.0; 3], [10.0; 3])
    });
    let g = chart_quads(
        &[
            vec![horizontal_square(2.0, 0.0, Vec3::Y)],
            vec![horizontal_square(0.4, 0.5, Vec3::NEG_Y)],
        ],
        48,
        GUTTER_TEXELS,
    )
    .expect("two charts fit");
    let floor = s.mesh(g[0].to_mesh("floor", floor_m));
    let mut lamp = g[1].to_mesh("light", light_m);
    lamp.uv0 = Some(vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]);
    lamp.uv1 = None;
    let lamp = s.mesh(lamp);
    s.node(NodeDesc::new("floor", Some(floor)).with_lightmap("room", 48));
    s.node(NodeDesc::new("light", Some(lamp)).without_lightmap());
    let scene = common::scene(&s, "unmapped_textured_emitter");
    assert_eq!(scene.instances[1].lightmap, None);

    let truth = reference_images(&scene, 2048);
    let out = common::bake_checked(
        &scene,
        &BakeSettings {
            light_samples: 1024,
            ..common::small(1, 128)
        },
    );
    let cmp = common::Comparison::per_texel(&out.lightmaps, |map, x, y| {
        let p = common::texel_world_position(&scene, map, x, y)?;
        let t = truth[map].texel(x, y);
        (p.x.hypot(p.z) < 0.6 && t[3] > 0.0).then_some([t[0], t[1], t[2]])
    });
    let rmse = cmp.relative_rmse();
    let dev = cmp.deviation();
    eprintln!(
        "unmapped textured emitter: rel. RMSE {rmse:.4}, worst {:.4} over {} texels against the reference",
        dev.worst, dev.texels
    );
    // Measured (lavapipe): 1.8 % RMSE, worst 6.0 % over 332 texels, as with a map
    // (tests/textures.rs, same bounds).
    cmp.check(dev.texels > 300, format!("only {} texels", dev.texels));
    cmp.check(rmse < 0.04, format!("relative RMSE {rmse} (> 4%)"));

    let ctx = common::context();
    let settings = BakeSettings {
        direct_light: false,
        ..common::small(8, 64)
    };
    let e = bundlebake::bake::bake(&ctx, &scene, &settings, &mut |_, _| {})
        .err()
        .expect("the bundles cannot carry a texture without texels");
    let e = format!("{e:#}");
    assert!(
        e.contains("node 'light'") && e.contains("'half lit'") && e.contains("emissiveTexture"),
        "{e}"
    );
    assert!(ctx.validation_messages().is_empty());
}

/// The command line: an emitter without a map writes no file, is listed in the manifest
/// with its reason, is said so at load, and gets no map in the baked glTF.
#[test]
fn the_command_line_lists_meshes_without_a_map_and_writes_no_file_for_them() {
    let tmp = common::temp_dir("cli-unmapped");
    let (scene, out) = (tmp.path().join("lamp.gltf"), tmp.path().join("out"));
    small_emitter_scene(true, false, 32)
        .write_gltf(&scene)
        .unwrap();
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_bundlebake"))
        .args(["bake", scene.to_str().unwrap(), "-o", out.to_str().unwrap()])
        .args([
            "--directions",
            "4",
            "--bundle-res",
            "64",
            "--light-samples",
            "16",
        ])
        .env("BUNDLEBAKE_VALIDATION", "1")
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&run.stderr).into_owned();
    assert!(run.status.success(), "{text}");
    assert!(
        text.contains("not light-mapped: mesh 'light' (node 'light'), emitter without TEXCOORD_1"),
        "{text}"
    );
    let mut files: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    files.sort();
    assert_eq!(
        files,
        [
            "lamp.bin",
            "lamp.gltf",
            "manifest.json",
            "small_emitter.exr",
            "small_emitter.png"
        ]
    );
    // The baked glTF names a map for the mapped nodes only, and leaves the lamp's extras
    // alone (a re-bake leaves it out again).
    let baked: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("lamp.gltf")).unwrap()).unwrap();
    for node in baked["nodes"].as_array().unwrap() {
        let has_map = !node["extras"]["bundlebake"]["baked_lightmap"].is_null();
        assert_eq!(has_map, node["name"] != "light", "{node}");
    }
    let manifest: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["lightmaps"].as_array().unwrap().len(), 1);
    assert_eq!(manifest["not_lightmapped"][0]["node"], "light");
    assert!(manifest["not_lightmapped"][0]["reason"]
        .as_str()
        .unwrap()
        .starts_with("emitter without TEXCOORD_1"));
}

/// The preview draws a surface without a map as its emission alone: looking up at the lamp
/// from below, every pixel is its radiance, 10.
#[test]
fn the_preview_shows_a_surface_without_a_map_by_its_emission() {
    let scene = common::scene(&small_emitter_scene(true, false, 32), "render_unmapped");
    let baked = common::bake_checked(
        &scene,
        &BakeSettings {
            light_samples: 16,
            ..common::small(1, 64)
        },
    );
    let ctx = common::context();
    let view = bundlebake::render::View {
        eye: Vec3::new(0.0, 0.1, 0.0),
        forward: Vec3::Y,
        up: Vec3::Z,
        yfov: 10f32.to_radians(),
        znear: 0.01,
    };
    let picture =
        bundlebake::render::render(&ctx, &scene, &baked.lightmaps, &view, [32, 32]).unwrap();
    assert!(
        ctx.validation_messages().is_empty(),
        "{:?}",
        ctx.validation_messages()
    );
    let pixels: Vec<&[f32]> = picture.rgba.chunks_exact(4).collect();
    assert!(pixels.iter().all(|p| p[3] > 0.0), "the lamp fills the view");
    let worst = pixels
        .iter()
        .map(|p| (p[0] - library::SMALL_EMITTER_RADIANCE).abs())
        .fold(0.0f32, f32::max);
    eprintln!("unmapped lamp in the preview: worst pixel off its emission by {worst}");
    assert!(worst < 1e-5, "worst pixel off by {worst}");
}
