//! Directional light maps (`--directional sh-l1`): the L1 spherical-harmonic projection of
//! incident radiance per texel (`bake::directional`), against analytic projections and
//! quadrature of the environment map, and its reconstruction against the irradiance map.

mod common;

use bundlebake::bake::directional::{irradiance_over_pi, BASIS};
use bundlebake::bake::{BakeOutput, BakeSettings, Directional, Pass};
use bundlebake::scene::builder::{
    chart_quads, look_at_rotation, LightDesc, MaterialDesc, NodeDesc, SceneBuilder,
};
use bundlebake::scene::environment::EnvironmentMap;
use bundlebake::scene::library::{self, GUTTER_TEXELS};
use glam::Vec3;

const Y00: f64 = 0.282_094_791_773_878_1;
const Y1: f64 = 0.488_602_511_902_919_9;

fn directional(directions: u32, bundle_res: u32) -> BakeSettings {
    BakeSettings {
        directional: Directional::ShL1,
        ..common::small(directions, bundle_res)
    }
}

/// The red channel's mean over the covered texels of the first map: per basis function
/// ([`BASIS`] order), then of the irradiance map.
fn plane_means(out: &BakeOutput) -> ([f64; 4], f64) {
    let maps = &out.directional.as_ref().expect("no directional maps")[0];
    let mean = |image: &bundlebake::io::Image| {
        let covered: Vec<f64> = image
            .rgba
            .chunks_exact(4)
            .filter(|t| t[3] > 0.0)
            .map(|t| f64::from(t[0]))
            .collect();
        covered.iter().sum::<f64>() / covered.len() as f64
    };
    (
        std::array::from_fn(|k| mean(&maps.coefficients[k])),
        mean(&out.lightmaps[0]),
    )
}

/// `∫ L(ω) Y(ω) dω` over the upper hemisphere of `map` for Y00 and Y1 along x, y, z, by
/// midpoint quadrature in (cos θ, φ) of the map's own (bilinear) lookup: an answer
/// independent of the bake's direction sampling.
fn hemisphere_projection(map: &EnvironmentMap) -> [f64; 4] {
    let n = 1000;
    let mut sums = [0.0f64; 4];
    for i in 0..n {
        for j in 0..n {
            let y = (i as f64 + 0.5) / n as f64; // uniform in cos θ: dω = 2π/n² each
            let r = (1.0 - y * y).sqrt();
            let phi = std::f64::consts::TAU * (j as f64 + 0.5) / n as f64;
            let d = Vec3::new((r * phi.cos()) as f32, y as f32, (r * phi.sin()) as f32);
            let l = f64::from(map.radiance(d).x);
            let basis = [
                Y00,
                Y1 * f64::from(d.x),
                Y1 * f64::from(d.y),
                Y1 * f64::from(d.z),
            ];
            for k in 0..4 {
                sums[k] += l * basis[k];
            }
        }
    }
    sums.map(|s| s * std::f64::consts::TAU / (n * n) as f64)
}

/// A plane under a sky whose upper half is 1.5 towards +x and 0.5 towards -x: every
/// coefficient within 1 % of the quadrature (the ones that vanish within 1 % of L0), and the
/// coefficients give back the irradiance map's E/π at the plane's normal within 1 %.
/// Analytically c0 = π·Y00·(1.5 + 0.5), c1x = Y1·(1.5 − 0.5)·π/2, c1y = Y1·(1.5 + 0.5)·π/2.
#[test]
fn a_plane_under_a_sky_split_into_a_bright_and_a_dark_half() {
    let scene =
        common::scene_with_map(library::open_sky(32), "split_sky", (256, 128), |d| {
            match (d.y > 0.0, d.x > 0.0) {
                (false, _) => 0.0,
                (true, true) => 1.5,
                (true, false) => 0.5,
            }
        });
    let expected = hemisphere_projection(scene.environment_map.as_ref().unwrap());
    let pi = std::f64::consts::PI;
    let analytic = [pi * Y00 * 2.0, Y1 * pi / 2.0, Y1 * pi, 0.0];
    for k in 0..4 {
        assert!(
            (expected[k] - analytic[k]).abs() < 0.005 * analytic[0],
            "quadrature {expected:?} against analytic {analytic:?}"
        );
    }
    // One lookup cell per texel, and 2 × 2 (the cells' sums are added back per texel).
    for detail in [1, 2] {
        let settings = BakeSettings {
            lookup_detail: Some(detail),
            ..directional(2048, 128)
        };
        let out = common::bake_checked(&scene, &settings);
        assert!(out.plan.runs(Pass::Directional));
        assert_eq!(out.plan.lookup_detail, detail);
        check_split_sky(&out, &expected);
        check_tilted_normals(&out, &expected, scene.environment_map.as_ref().unwrap());
    }
}

/// E/π at unit normal `n` under `map` (light only from above the plane), by midpoint
/// quadrature over the upper hemisphere: the CPU reference for a perturbed normal.
fn irradiance_quadrature(map: &EnvironmentMap, n: Vec3) -> f64 {
    let steps = 1000;
    let mut sum = 0.0f64;
    for i in 0..steps {
        for j in 0..steps {
            let y = (i as f64 + 0.5) / steps as f64;
            let r = (1.0 - y * y).sqrt();
            let phi = std::f64::consts::TAU * (j as f64 + 0.5) / steps as f64;
            let d = Vec3::new((r * phi.cos()) as f32, y as f32, (r * phi.sin()) as f32);
            let cos = f64::from(n.dot(d)).max(0.0);
            sum += f64::from(map.radiance(d).x) * cos;
        }
    }
    sum * std::f64::consts::TAU / (steps * steps) as f64 / std::f64::consts::PI
}

/// What normal mapping reads: E/π for normals tilted 30° towards ±x and ±z, reconstructed
/// from the baked coefficients, within 1 % of the same reconstruction from the quadrature's
/// coefficients (the bake's part), and within the L1 band's own error plus 1 % of the
/// quadrature of the irradiance itself (printed: that error is the representation's).
fn check_tilted_normals(out: &BakeOutput, expected: &[f64; 4], map: &EnvironmentMap) {
    let (got, _) = plane_means(out);
    let tilt = 30f32.to_radians();
    for towards in [Vec3::X, -Vec3::X, Vec3::Z, -Vec3::Z] {
        let n = (Vec3::Y * tilt.cos() + towards * tilt.sin()).normalize();
        let baked = f64::from(irradiance_over_pi(got.map(|c| [c as f32; 3]), n.to_array())[0]);
        let ideal = f64::from(irradiance_over_pi(expected.map(|c| [c as f32; 3]), n.to_array())[0]);
        let truth = irradiance_quadrature(map, n);
        let band_error = (ideal - truth).abs() / truth;
        eprintln!(
            "normal tilted towards {towards}: baked L1 {baked:.4}, quadrature's L1 {ideal:.4}, true E/pi {truth:.4} (L1's own error {:.2} %)",
            100.0 * band_error
        );
        assert!(
            (baked - ideal).abs() < 0.01 * ideal,
            "baked {baked} against {ideal}"
        );
        assert!(
            (baked - truth).abs() < (band_error + 0.01) * truth,
            "baked {baked} against the true {truth}"
        );
    }
}

fn check_split_sky(out: &BakeOutput, expected: &[f64; 4]) {
    let (got, irradiance) = plane_means(out);
    eprintln!("split sky: coefficients {got:?}, quadrature {expected:?}; E/pi {irradiance:.5}");
    for k in 0..4 {
        let scale = if expected[k].abs() > 0.1 {
            expected[k].abs()
        } else {
            expected[0]
        };
        assert!(
            (got[k] - expected[k]).abs() < 0.01 * scale,
            "{}: {} against {}",
            BASIS[k],
            got[k],
            expected[k]
        );
    }
    let coefficients = got.map(|c| [c as f32; 3]);
    let at_normal = f64::from(irradiance_over_pi(coefficients, [0.0, 1.0, 0.0])[0]);
    assert!(
        (at_normal - irradiance).abs() < 0.01 * irradiance,
        "reconstructed E/pi {at_normal} against the map's {irradiance}"
    );
}

/// A plane lit by one directional light of 2 lux from 60° elevation, under a black sky:
/// c0 = E·Y00 and c1 = E·Y1·s (s towards the light) within 1 %, from the direct pass's light
/// samples; and E/π = E·sin 60°/π in the irradiance map.
#[test]
fn a_plane_under_one_directional_light() {
    let lux = 2.0f32;
    let mut s = SceneBuilder::new();
    let grey = s.material(MaterialDesc::diffuse("grey", [0.5; 3]));
    let plane = library::horizontal_square(1.0, 0.0, Vec3::Y);
    let g = chart_quads(&[vec![plane]], 32, GUTTER_TEXELS).unwrap();
    let mesh = s.mesh(g[0].to_mesh("plane", grey));
    s.node(NodeDesc::new("plane", Some(mesh)).with_lightmap("sun", 32));
    let elevation = 60f32.to_radians();
    let azimuth = 30f32.to_radians();
    let towards_light = Vec3::new(
        elevation.cos() * azimuth.cos(),
        elevation.sin(),
        elevation.cos() * azimuth.sin(),
    );
    let at = Vec3::new(0.0, 3.0, 0.0);
    s.light(
        LightDesc::directional("sun", [1.0; 3], lux),
        NodeDesc {
            translation: at.to_array(),
            rotation: look_at_rotation(at, at - towards_light, Vec3::Z),
            ..NodeDesc::new("sun", None)
        },
    );
    let scene = common::scene(&s, "directional_sun");
    let out = common::bake_checked(&scene, &directional(8, 64));
    assert!(out.plan.runs(Pass::Punctual));
    let (got, irradiance) = plane_means(&out);
    let e = f64::from(lux);
    let expected = [
        e * Y00,
        e * Y1 * f64::from(towards_light.x),
        e * Y1 * f64::from(towards_light.y),
        e * Y1 * f64::from(towards_light.z),
    ];
    eprintln!(
        "directional light: coefficients {got:?}, expected {expected:?}; E/pi {irradiance:.5}"
    );
    for k in 0..4 {
        assert!(
            (got[k] - expected[k]).abs() < 0.01 * expected[k].abs(),
            "{}: {} against {}",
            BASIS[k],
            got[k],
            expected[k]
        );
    }
    let expected_irradiance = e * f64::from(elevation.sin()) / std::f64::consts::PI;
    assert!((irradiance - expected_irradiance).abs() < 0.01 * expected_irradiance);
}

/// The files: `<map>.sh.exr` beside the irradiance map, its layers, the manifest and the
/// baked glTF naming it, and none of that without `--directional`.
#[test]
fn the_cli_writes_the_coefficients_beside_the_irradiance_map() {
    let dir = common::temp_dir("directional_cli");
    let scene = dir.path().join("open_sky.gltf");
    library::open_sky(16).write_gltf(&scene).unwrap();
    let bake = |out: &str, extra: &[&str]| {
        let status = std::process::Command::new(env!("CARGO_BIN_EXE_bundlebake"))
            .args(["bake", scene.to_str().unwrap(), "-o", out])
            .args(["--directions", "64", "--bundle-res", "64"])
            .args(extra)
            .output()
            .unwrap();
        assert!(
            status.status.success(),
            "{}",
            String::from_utf8_lossy(&status.stderr)
        );
    };
    let with = dir.path().join("with");
    let without = dir.path().join("without");
    bake(with.to_str().unwrap(), &["--directional", "sh-l1"]);
    bake(without.to_str().unwrap(), &[]);
    let file = bundlebake::io::read_exr_channels(&with.join("open_sky.sh.exr")).unwrap();
    assert_eq!((file.width, file.height), (16, 16));
    let mut names: Vec<&str> = file.channels.iter().map(|c| c.0.as_str()).collect();
    names.sort_unstable();
    let mut wanted = vec!["A".to_string()];
    for b in BASIS {
        for c in ["R", "G", "B"] {
            wanted.push(format!("{b}.{c}"));
        }
    }
    wanted.sort_unstable();
    assert_eq!(names, wanted);
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(with.join("manifest.json")).unwrap())
            .unwrap();
    assert_eq!(
        manifest["lightmaps"][0]["directional"]["file"],
        "open_sky.sh.exr"
    );
    // The baked glTF names the file where it names the irradiance map.
    let baked: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(with.join("open_sky.gltf")).unwrap())
            .unwrap();
    let node = &baked["nodes"][0]["extras"]["bundlebake"]["baked_lightmap"];
    assert_eq!(node["file"], "open_sky.exr");
    assert_eq!(node["directional"], "open_sky.sh.exr");
    assert!(!without.join("open_sky.sh.exr").exists());
    let baked: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(without.join("open_sky.gltf")).unwrap())
            .unwrap();
    assert!(baked["nodes"][0]["extras"]["bundlebake"]["baked_lightmap"]
        .get("directional")
        .is_none());
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(without.join("manifest.json")).unwrap())
            .unwrap();
    assert!(manifest["lightmaps"][0].get("directional").is_none());
}

/// Inside a closed furnace (albedo 0.5, emission 1) radiance is 2 from every direction, so
/// every texel's c0 = 2·2π·Y00 and c1 = 2·π·Y1 along its inward normal: the bounces, the
/// burn-in and the emission all go through the directional sums. Means over the texels
/// within 1 %, the tangential part within 1 % of c0, and the reconstruction at each texel's
/// normal (exact for light from the whole hemisphere) equal to the irradiance map within 1 %
/// on average.
#[test]
fn inside_a_furnace_every_texel_sees_uniform_radiance() {
    let scene = common::scene(&library::furnace(0.5, 1.0, 16), "directional_furnace");
    let out = common::bake_checked(&scene, &directional(1024, 128));
    let gbuffer = bundlebake::scene::lightmap::texel_gbuffer(&scene);
    let maps = &out.directional.as_ref().unwrap()[0];
    let pi = std::f64::consts::PI;
    let (mut c0, mut along, mut across, mut reconstruction, mut n) = (0.0, 0.0, 0.0, 0.0, 0);
    for (i, normal) in gbuffer.normals.iter().enumerate() {
        if !gbuffer.is_covered(i) {
            continue;
        }
        let at = |k: usize| maps.coefficients[k].rgba[4 * i] as f64;
        let c1 = Vec3::new(at(1) as f32, at(2) as f32, at(3) as f32);
        let normal = Vec3::new(normal[0], normal[1], normal[2]);
        c0 += at(0);
        along += f64::from(c1.dot(normal));
        across += f64::from((c1 - normal * c1.dot(normal)).length());
        let coefficients = [0, 1, 2, 3].map(|k| [at(k) as f32; 3]);
        let e = irradiance_over_pi(coefficients, normal.to_array())[0];
        reconstruction += f64::from(e) / f64::from(out.lightmaps[0].rgba[4 * i]);
        n += 1;
    }
    let n = f64::from(n);
    let (c0, along, across, reconstruction) = (c0 / n, along / n, across / n, reconstruction / n);
    eprintln!("furnace: c0 {c0:.4}, c1 along the normal {along:.4}, across {across:.4}, reconstruction / map {reconstruction:.4}");
    let (c0_expected, along_expected) = (2.0 * 2.0 * pi * Y00, 2.0 * pi * Y1);
    assert!(
        (c0 - c0_expected).abs() < 0.01 * c0_expected,
        "c0 {c0} against {c0_expected}"
    );
    assert!(
        (along - along_expected).abs() < 0.01 * along_expected,
        "c1 along the normal {along} against {along_expected}"
    );
    assert!(across < 0.01 * c0_expected, "c1 across the normal {across}");
    assert!(
        (reconstruction - 1.0).abs() < 0.01,
        "reconstruction / map {reconstruction}"
    );
}

/// The preview with a glTF `normalTexture`: a plane under the split sky whose normal map is
/// flat over u < 1/2 and tilted 30° towards +u (world +x, the bright half) over u > 1/2.
/// Rendered from above with the directional maps, the flat half reads albedo × the light
/// map within 1 %; the tilted half reads albedo × the light map × the L1 reconstruction's
/// ratio between the tilted and the geometric normal, from the quadrature's coefficients,
/// within 1.5 % (the shading: tangent frame, decoding, lookup); that is 8 % under the true
/// irradiance for the tilted normal, which the L1 band itself gives (printed). Without the
/// directional maps the normal map changes nothing.
#[test]
fn the_preview_lights_a_normal_mapped_plane_with_the_directional_maps() {
    use bundlebake::render::{self, View};
    let mut s = SceneBuilder::new();
    let side = 64u32;
    let tilt = 30f32.to_radians();
    let encode = |v: f32| (((v + 1.0) * 0.5) * 255.0).round() as u8;
    let tilted = [encode(tilt.sin()), encode(0.0), encode(tilt.cos())];
    let flat = [encode(0.0), encode(0.0), encode(1.0)];
    let pixels: Vec<u8> = (0..side * side)
        .flat_map(|i| if i % side < side / 2 { flat } else { tilted })
        .collect();
    let normal_map = s.rgb_texture(side, side, &pixels);
    let material = s.material(MaterialDesc {
        normal_texture: Some((normal_map, 1.0)),
        ..MaterialDesc::diffuse("grey", [0.5; 3])
    });
    let plane = library::horizontal_square(1.0, 0.0, Vec3::Y);
    let g = chart_quads(&[vec![plane]], 32, GUTTER_TEXELS).unwrap();
    let mut mesh = g[0].to_mesh("plane", material);
    // TEXCOORD_0 along the world axes: u with +x, v with +z.
    mesh.uv0 = Some(
        mesh.positions
            .iter()
            .map(|p| [p[0] + 0.5, p[2] + 0.5])
            .collect(),
    );
    let mesh = s.mesh(mesh);
    s.node(NodeDesc::new("plane", Some(mesh)).with_lightmap("plane", 32));
    let scene = common::scene_with_map(s, "normal_mapped", (256, 128), |d| {
        match (d.y > 0.0, d.x > 0.0) {
            (false, _) => 0.0,
            (true, true) => 1.5,
            (true, false) => 0.5,
        }
    });
    assert!(scene.materials[0].normal_texture.is_some());
    let out = common::bake_checked(&scene, &directional(2048, 128));
    let maps = out.directional.as_deref().unwrap();
    let ctx = common::context();
    let view = View {
        eye: Vec3::new(0.0, 1.5, 0.0),
        forward: -Vec3::Y,
        up: -Vec3::Z,
        yfov: 40f32.to_radians(),
        znear: 0.05,
    };
    let size = [120u32, 120];
    let with =
        render::render_with_directional(&ctx, &scene, &out.lightmaps, Some(maps), &view, size)
            .unwrap();
    let without = render::render(&ctx, &scene, &out.lightmaps, &view, size).unwrap();
    assert!(
        ctx.validation_messages().is_empty(),
        "{:?}",
        ctx.validation_messages()
    );

    // Means over the plane's pixels a sixth of the width to either side of the middle.
    let half_means = |picture: &bundlebake::io::Image| -> [f64; 2] {
        let mut sums = [(0.0f64, 0usize); 2];
        for y in size[1] / 4..3 * size[1] / 4 {
            for x in 0..size[0] {
                let side = if x < size[0] / 3 {
                    0
                } else if x >= 2 * size[0] / 3 {
                    1
                } else {
                    continue;
                };
                let t = picture.texel(x, y);
                if t[3] > 0.0 {
                    sums[side].0 += f64::from(t[0]);
                    sums[side].1 += 1;
                }
            }
        }
        sums.map(|(s, n)| {
            assert!(n > 500, "only {n} plane pixels on one side");
            s / n as f64
        })
    };
    let (_, irradiance) = plane_means(&out);
    let expected = hemisphere_projection(scene.environment_map.as_ref().unwrap());
    let n = Vec3::new(tilt.sin(), tilt.cos(), 0.0);
    let coefficients = expected.map(|c| [c as f32; 3]);
    let ratio = f64::from(irradiance_over_pi(coefficients, n.to_array())[0])
        / f64::from(irradiance_over_pi(coefficients, [0.0, 1.0, 0.0])[0]);
    let truth = irradiance_quadrature(scene.environment_map.as_ref().unwrap(), n);
    let [left, right] = half_means(&with);
    let [plain_left, plain_right] = half_means(&without);
    let (flat_expected, tilted_expected) = (0.5 * irradiance, 0.5 * irradiance * ratio);
    eprintln!(
        "normal-mapped preview: flat {left:.4} (expected {flat_expected:.4}), tilted {right:.4} (expected {tilted_expected:.4}, true {:.4}); without directional maps {plain_left:.4} / {plain_right:.4}",
        0.5 * truth
    );
    // Which side of the picture is world +x depends on the view's handedness: the tilted
    // half is whichever differs from the flat value.
    let (flat_side, tilted_side) = if (left - flat_expected).abs() < (right - flat_expected).abs() {
        (left, right)
    } else {
        (right, left)
    };
    assert!(
        (flat_side - flat_expected).abs() < 0.01 * flat_expected,
        "flat half {flat_side}"
    );
    assert!(
        (tilted_side - tilted_expected).abs() < 0.015 * tilted_expected,
        "tilted half {tilted_side} against {tilted_expected}"
    );
    for plain in [plain_left, plain_right] {
        assert!(
            (plain - flat_expected).abs() < 0.01 * flat_expected,
            "without: {plain}"
        );
    }
}
