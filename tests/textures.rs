//! Textured materials: `baseColorTexture` and `emissiveTexture` through the loader, the
//! per-texel means of the bake and the CPU reference, on the test device with validation
//! on; and bad texture input, which must fail with the image and material named.

mod common;

use bundlebake::io::Image;
use bundlebake::reference::{reference, ReferenceSettings};
use bundlebake::scene::builder::SceneBuilder;
use bundlebake::scene::builder::{box_faces, chart_quads, reverse_quad, MaterialDesc, NodeDesc};
use bundlebake::scene::library::GUTTER_TEXELS;
use bundlebake::scene::{load, LoadOptions};
use glam::Vec3;

/// An 8-bit sRGB value (above the linear segment) decoded to linear (IEC 61966-2-1), in f64.
fn srgb(v: u8) -> f64 {
    ((f64::from(v) / 255.0 + 0.055) / 1.055).powf(2.4)
}

fn srgb_188() -> f64 {
    srgb(188)
}

/// The furnace (a closed unit cube, inward faces, light map `furnace`), its one material
/// made by `material` from a uniform 4 × 4 texture of sRGB 188.
fn textured_furnace(material: impl Fn(usize) -> MaterialDesc) -> SceneBuilder {
    let faces: Vec<[Vec3; 4]> = box_faces(Vec3::ZERO, Vec3::splat(0.5))
        .into_iter()
        .map(reverse_quad)
        .collect();
    let mut s = SceneBuilder::new();
    let texture = s.rgb_texture(4, 4, &[188u8; 48]);
    let m = s.material(material(texture));
    let g = chart_quads(&[faces], 16, GUTTER_TEXELS).expect("six charts fit");
    let mesh = s.mesh(g[0].to_mesh("box", m));
    s.node(NodeDesc::new("box", Some(mesh)).with_lightmap("furnace", 16));
    s
}

/// Base colour = texture of sRGB 188 × factor 1, emission 1: E/π = 1 / (1 − ρ) with
/// ρ = 0.50289 (2.0116); without the sRGB decode ρ would be 0.737 and E/π 3.80.
#[test]
fn furnace_with_a_base_colour_texture_uses_its_linear_value() {
    let builder = textured_furnace(|t| MaterialDesc {
        base_color_texture: Some(t),
        ..MaterialDesc::emissive("textured furnace", [1.0; 3], [1.0; 3])
    });
    let scene = common::scene(&builder, "textured_furnace");
    let expected = 1.0 / (1.0 - srgb_188());
    let out = common::bake_checked(&scene, &common::small(256, 128));
    let cmp = common::Comparison::constant(&out.lightmaps, expected as f32);
    let common::Deviation {
        mean,
        worst,
        texels,
    } = cmp.deviation();
    eprintln!("textured furnace: mean {mean:.5} (expected {expected:.5}), worst {worst:.2e}, {texels} texels");
    cmp.check(
        (mean - expected).abs() / expected < 0.01,
        format!("mean {mean}, expected {expected} within 1%"),
    );
    // Measured: mean 2.01156 against 2.01161, worst texel 4.2e-5 (lavapipe, 256 directions,
    // 128² bundles, 24 texels).
    cmp.check(worst < 0.01, format!("a texel is off by {worst}"));
}

/// Emission = texture of sRGB 188 × factor 1, albedo 0.5: E/π = 0.50289 / (1 − 0.5).
#[test]
fn furnace_with_an_emissive_texture_uses_its_linear_value() {
    let builder = textured_furnace(|t| MaterialDesc {
        emissive_texture: Some(t),
        ..MaterialDesc::emissive("glowing furnace", [0.5; 3], [1.0; 3])
    });
    let scene = common::scene(&builder, "emissive_furnace");
    let expected = srgb_188() / 0.5;
    let out = common::bake_checked(&scene, &common::small(256, 128));
    let cmp = common::Comparison::constant(&out.lightmaps, expected as f32);
    let common::Deviation {
        mean,
        worst,
        texels,
    } = cmp.deviation();
    eprintln!("emissive-texture furnace: mean {mean:.5} (expected {expected:.5}), worst {worst:.2e}, {texels} texels");
    cmp.check(
        (mean - expected).abs() / expected < 0.01,
        format!("mean {mean}, expected {expected} within 1%"),
    );
    // Measured: mean 1.00569 against 1.00577, worst texel 1.0e-4.
    cmp.check(worst < 0.01, format!("a texel is off by {worst}"));
}

/// A closed unit box: the five other faces emit 1 with albedo 0.5, the floor is a 4 × 4
/// checker of sRGB 240 and 40 (linear 0.871 and 0.021) with factor 1 and no emission; one
/// 32² atlas. What the walls get reflected from the floor follows the checker.
fn checker_box() -> SceneBuilder {
    let faces: Vec<[Vec3; 4]> = box_faces(Vec3::ZERO, Vec3::splat(0.5))
        .into_iter()
        .map(reverse_quad)
        .collect();
    // box_faces' order: the face whose quad lies lowest in y is the floor.
    let floor = (0..faces.len())
        .min_by(|&a, &b| {
            let y = |f: usize| faces[f].iter().map(|p| p.y).sum::<f32>();
            y(a).total_cmp(&y(b))
        })
        .unwrap();
    let walls: Vec<[Vec3; 4]> = (0..faces.len())
        .filter(|&f| f != floor)
        .map(|f| faces[f])
        .collect();
    let mut s = SceneBuilder::new();
    let mut rgb = Vec::new();
    for y in 0..4 {
        for x in 0..4 {
            rgb.extend([if (x + y) % 2 == 0 { 240u8 } else { 40 }; 3]);
        }
    }
    let checker = s.rgb_texture(4, 4, &rgb);
    let floor_m = s.material(MaterialDesc {
        base_color_texture: Some(checker),
        ..MaterialDesc::diffuse("checker floor", [1.0; 3])
    });
    let wall_m = s.material(MaterialDesc::emissive("walls", [0.5; 3], [1.0; 3]));
    let g = chart_quads(&[vec![faces[floor]], walls], 32, GUTTER_TEXELS).expect("charts fit");
    let floor_mesh = s.mesh(g[0].to_mesh("floor", floor_m));
    let wall_mesh = s.mesh(g[1].to_mesh("walls", wall_m));
    s.node(NodeDesc::new("floor", Some(floor_mesh)).with_lightmap("box", 32));
    s.node(NodeDesc::new("walls", Some(wall_mesh)).with_lightmap("box", 32));
    s
}

#[test]
fn checker_floor_matches_the_reference_reading_the_same_texture() {
    let scene = common::scene(&checker_box(), "checker_box");
    let settings = ReferenceSettings {
        samples_per_texel: 4096,
        ..Default::default()
    };
    let truth = common::reference_images(&reference(&scene, &settings).unwrap());
    // The same box with the floor's texture left out (factor 1: a white floor): how far off a
    // bake that ignored the texture would be.
    let mut white = scene.clone();
    white.materials[0].base_color_texture = None;
    let white_truth = common::reference_images(&reference(&white, &settings).unwrap());
    let ignored = common::Comparison::reference(&white_truth, &truth).relative_rmse();
    // And with the checker's mean albedo everywhere on the floor (what a bake that averaged
    // the texture per material would give).
    let mean_albedo = ((srgb(240) + srgb(40)) / 2.0) as f32;
    let mut flat = white.clone();
    flat.materials[0].albedo = Vec3::splat(mean_albedo);
    let flat_truth = common::reference_images(&reference(&flat, &settings).unwrap());
    let averaged = common::Comparison::reference(&flat_truth, &truth).relative_rmse();

    let out = common::bake_checked(&scene, &common::small(1024, 128));
    let cmp = common::Comparison::reference(&out.lightmaps, &truth);
    let rmse = cmp.relative_rmse();
    let common::Deviation { worst, texels, .. } = cmp.deviation();
    eprintln!("checker box: rel. RMSE {rmse:.4}, worst {worst:.4} over {texels} texels; the texture ignored: {ignored:.4}, averaged: {averaged:.4}");
    // Measured (lavapipe, 1024 directions, 128² bundles, 4096 paths a texel, 384 texels):
    // rel. RMSE 0.74 %, worst texel 3.0 %; the texture ignored 21 %, the checker's mean
    // albedo on the whole floor 3.0 %. The bounds are twice the measured figures, and a
    // per-material mean must fall outside them.
    cmp.check(texels > 300, format!("only {texels} texels compared"));
    cmp.check(
        ignored > 0.1,
        format!("the checker changes the light by only {ignored}"),
    );
    cmp.check(
        averaged > 0.02,
        format!("the checker's layout changes the light by only {averaged}: the test cannot tell per-texel albedo from a mean"),
    );
    cmp.check(
        rmse < 0.015,
        format!("relative RMSE {rmse} against the reference (> 1.5%)"),
    );
    cmp.check(worst < 0.06, format!("a texel is off by {worst} (> 6%)"));
}

/// Writes the checker box as `.gltf` JSON after `edit`, and loads it.
fn load_edited(name: &str, edit: impl Fn(&mut serde_json::Value)) -> String {
    let dir = common::temp_dir(name);
    let mut json = checker_box().to_gltf_json();
    edit(&mut json);
    let path = dir.path().join("scene.gltf");
    std::fs::write(&path, serde_json::to_vec(&json).unwrap()).unwrap();
    let err = load(&path, &LoadOptions::default()).expect_err("the load must fail");
    format!("{err:#}")
}

/// A JPEG in a file next to the glTF (no mime type: known by its extension) decodes, and
/// its sRGB 188 grey becomes linear 0.5029 (within JPEG's ±1 of a uniform image).
#[test]
fn jpeg_file_next_to_the_gltf_is_decoded_to_linear() {
    let dir = common::temp_dir("tex_jpeg");
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 95)
        .encode(&[188u8; 3 * 64], 8, 8, image::ExtendedColorType::Rgb8)
        .unwrap();
    std::fs::write(dir.path().join("grey.jpg"), jpeg).unwrap();
    let mut json = checker_box().to_gltf_json();
    json["images"][0] = serde_json::json!({ "uri": "grey.jpg" });
    let path = dir.path().join("scene.gltf");
    std::fs::write(&path, serde_json::to_vec(&json).unwrap()).unwrap();
    let scene = load(&path, &LoadOptions::default()).unwrap();
    assert_eq!(scene.textures.len(), 1);
    let (lo, hi) = (srgb(187), srgb(189));
    for t in &scene.textures[0].texels {
        for c in t.to_array() {
            assert!(
                (lo..=hi).contains(&f64::from(c)),
                "{c} outside [{lo}, {hi}]"
            );
        }
    }
}

#[test]
fn bad_textures_are_errors_naming_image_and_material() {
    let missing = load_edited("tex_missing", |j| {
        j["images"][0]["uri"] = "checker.png".into();
        j["images"][0]["name"] = "checker".into();
    });
    assert!(
        missing.contains("checker floor")
            && missing.contains("image 'checker'")
            && missing.contains("does not exist"),
        "{missing}"
    );
    let corrupt = load_edited("tex_corrupt", |j| {
        j["images"][0]["uri"] = "data:image/png;base64,AAECAwQFBgcICQ==".into();
    });
    assert!(
        corrupt.contains("checker floor")
            && corrupt.contains("image 0")
            && corrupt.contains("decode"),
        "{corrupt}"
    );
    let ktx = load_edited("tex_ktx2", |j| {
        j["images"][0]["uri"] = "checker.ktx2".into();
    });
    assert!(
        ktx.contains("checker floor") && ktx.contains("ktx2"),
        "{ktx}"
    );
    eprintln!("{missing}\n{corrupt}\n{ktx}");
    let out_of_range = load_edited("tex_index", |j| {
        j["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]["index"] = 7.into();
    });
    eprintln!("{out_of_range}");
    assert!(
        out_of_range.contains("materials[0]")
            && out_of_range.contains("baseColorTexture")
            && out_of_range.contains("'checker floor'"),
        "{out_of_range}"
    );
}

/// A 0.4 m square light 0.5 m above a black 2 m floor, factor 10, its emissive texture
/// black on one half (u < 1/2, nearest) and white on the other; one 48² atlas. Small enough
/// (3.8 % of the area) for the direct pass to sample it.
fn half_lit_emitter() -> SceneBuilder {
    let mut s = SceneBuilder::new();
    let halves = s.rgb_texture(2, 1, &[0, 0, 0, 255, 255, 255]);
    let floor_m = s.material(MaterialDesc::diffuse("floor", [0.0; 3]));
    let light_m = s.material(MaterialDesc {
        emissive_texture: Some(halves),
        ..MaterialDesc::emissive("half lit", [0.0; 3], [10.0; 3])
    });
    let square = bundlebake::scene::library::horizontal_square;
    let g = chart_quads(
        &[
            vec![square(2.0, 0.0, Vec3::Y)],
            vec![square(0.4, 0.5, Vec3::NEG_Y)],
        ],
        48,
        GUTTER_TEXELS,
    )
    .expect("two charts fit");
    let floor = s.mesh(g[0].to_mesh("floor", floor_m));
    let mut lamp = g[1].to_mesh("light", light_m);
    assert_eq!(lamp.positions.len(), 4, "a planar quad");
    lamp.uv0 = Some(vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]);
    let lamp = s.mesh(lamp);
    s.node(NodeDesc::new("floor", Some(floor)).with_lightmap("room", 48));
    s.node(NodeDesc::new("light", Some(lamp)).with_lightmap("room", 48));
    s
}

/// The direct pass's light samples carry the emissive texture at their points: the floor
/// under a half-lit emitter matches the reference, whose light is brighter on the lit side.
#[test]
fn half_lit_emitter_lights_the_floor_like_the_reference() {
    let scene = common::scene(&half_lit_emitter(), "half_lit_emitter");
    let settings = ReferenceSettings {
        samples_per_texel: 2048,
        ..Default::default()
    };
    let truth = common::reference_images(&reference(&scene, &settings).unwrap());
    let out = common::bake_checked(
        &scene,
        &bundlebake::bake::BakeSettings {
            light_samples: 1024,
            ..common::small(1, 128)
        },
    );
    assert_eq!(
        out.plan.running(),
        vec![bundlebake::bake::Pass::DirectEmitters]
    );
    // Floor texels within 0.6 m of the centre, where the light is strong.
    let floor = |map: usize, x: u32, y: u32| {
        let p = common::texel_world_position(&scene, map, x, y)?;
        (p.y.abs() < 1e-4 && p.x.hypot(p.z) < 0.6).then_some(p)
    };
    let cmp = common::Comparison::per_texel(&out.lightmaps, |map, x, y| {
        floor(map, x, y)?;
        let t = truth[map].texel(x, y);
        (t[3] > 0.0).then_some([t[0], t[1], t[2]])
    });
    // How lopsided the light is: mean E/π over floor texels with x > 0.05 over those with
    // x < −0.05 (the emitter's u runs along x here), in the reference and in the bake.
    let lopsided = |maps: &[Image]| {
        let (mut sides, mut counts) = ([0.0f64; 2], [0usize; 2]);
        for y in 0..48 {
            for x in 0..48 {
                if let Some(p) = floor(0, x, y) {
                    if p.x.abs() > 0.05 && truth[0].texel(x, y)[3] > 0.0 {
                        let k = usize::from(p.x > 0.0);
                        sides[k] += maps[0].texel(x, y)[0] as f64;
                        counts[k] += 1;
                    }
                }
            }
        }
        (sides[1] / counts[1] as f64) / (sides[0] / counts[0] as f64)
    };
    let (truth_ratio, bake_ratio) = (lopsided(&truth), lopsided(&out.lightmaps));
    let rmse = cmp.relative_rmse();
    let common::Deviation { worst, texels, .. } = cmp.deviation();
    eprintln!("half-lit emitter: rel. RMSE {rmse:.4}, worst {worst:.4} over {texels} texels; lit / dark side {truth_ratio:.4} (reference), {bake_ratio:.4} (bake)");
    // Measured (lavapipe, 1024 light samples; reference 2048 paths a texel, 332 texels): rel.
    // RMSE 1.8 %, worst 6.0 %, sides 1.266 in both. Uniform emission would give a ratio of 1
    // (or, at the factor, twice the light); bounds about twice the measured errors.
    cmp.check(texels > 300, format!("only {texels} texels compared"));
    cmp.check(
        truth_ratio > 1.15,
        format!("the reference's lit side is only {truth_ratio} times the dark one"),
    );
    cmp.check(
        (bake_ratio / truth_ratio - 1.0).abs() < 0.03,
        format!("lit / dark side {bake_ratio} in the bake, {truth_ratio} in the reference"),
    );
    cmp.check(rmse < 0.04, format!("relative RMSE {rmse} (> 4%)"));
    cmp.check(worst < 0.12, format!("a texel is off by {worst} (> 12%)"));
}
