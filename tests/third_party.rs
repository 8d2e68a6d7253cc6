//! Third-party glTF files, baked as a new user would: files nobody here wrote, without
//! `TEXCOORD_1`, with textures and with many nodes, lit by a command-line sky.
//!
//! - `scenes/third_party/box_textured/` (Khronos sample model BoxTextured, © Cesium, CC BY
//!   4.0; see `scenes/README.md`): in the repository.
//! - 2CylinderEngine (Khronos sample model, 75,730 triangles placed 121,496 times by 67 of
//!   its 82 nodes): its upstream has no
//!   licence that lets us redistribute it, so it is read from Debian's `assimp-testmodels`
//!   package, which `scripts/setup-debian.sh` installs.

mod common;

use std::path::{Path, PathBuf};

use bundlebake::reference::{reference, ReferenceSettings};
use bundlebake::scene::{load, EnvironmentOverride, LoadOptions, Scene};
use glam::Vec3;

fn white_sky() -> LoadOptions {
    LoadOptions {
        environment: Some(EnvironmentOverride::Constant(Vec3::ONE)),
        ..LoadOptions::default()
    }
}

fn box_textured() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/third_party/box_textured/BoxTextured.gltf")
}

/// Where Debian's assimp-testmodels puts the engine.
const ENGINE: &str =
    "/usr/share/assimp/models/glTF2/2CylinderEngine-glTF-Binary/2CylinderEngine.glb";

fn engine(options: &LoadOptions) -> Scene {
    assert!(
        Path::new(ENGINE).exists(),
        "{ENGINE} is missing: run scripts/setup-debian.sh (it installs assimp-testmodels)"
    );
    load(Path::new(ENGINE), options).unwrap()
}

/// A convex box under a white sky sees the whole sky from every point: E/π = 1 on the
/// covered texels, which only holds if the generated UVs cover each face once, the packing
/// keeps the charts apart and every texel's footprint is found (bounds as for our own
/// boxes without UVs in `tests/uv.rs`).
#[test]
fn box_textured_gets_generated_uvs_and_one_under_a_white_sky() {
    let scene = load(&box_textured(), &white_sky()).unwrap();
    assert_eq!(scene.lightmaps.len(), 1);
    let generated = scene.lightmaps[0]
        .generated_uvs
        .as_ref()
        .expect("BoxTextured has no TEXCOORD_1: its UVs are generated");
    assert_eq!(generated.charts, 6, "one chart per face of the box");
    assert!(
        scene.materials[0].base_color_texture.is_some() && scene.textures.len() == 1,
        "the Cesium logo is the base colour"
    );
    let out = common::bake_checked(&scene, &common::small(64, 128));
    let texels = common::check_reads_one(&out.lightmaps);
    assert!(texels > 10_000, "only {texels} covered texels");
}

/// The engine at coarse texels (12 units, about 1.5 % of its extent: 3,096 texels) under a white
/// sky against the CPU reference tracing the same 121,496 triangles: the light-map means per
/// map agree, and no texel leaves [0, 1] (under a sky of radiance 1 with albedos below 1
/// nothing can be brighter than the sky).
#[test]
fn engine_with_generated_uvs_matches_the_reference_under_a_white_sky() {
    let coarse = LoadOptions {
        texel_size: Some(12.0),
        ..white_sky()
    };
    let scene = engine(&coarse);
    assert!(
        scene.triangle_count() > 50_000,
        "{} triangles",
        scene.triangle_count()
    );
    assert!(
        scene.lightmaps.len() > 60,
        "{} light maps",
        scene.lightmaps.len()
    );
    assert!(scene.lightmaps.iter().all(|m| m.generated_uvs.is_some()));
    let settings = ReferenceSettings {
        samples_per_texel: 256,
        ..Default::default()
    };
    let truth = common::reference_images(&reference(&scene, &settings).unwrap());
    let out = common::bake_checked(&scene, &common::small(256, 256));
    let cmp = common::Comparison::reference(&out.lightmaps, &truth);
    let rmse = cmp.relative_rmse();
    let common::Deviation { texels, .. } = cmp.deviation();
    let brightest = out
        .lightmaps
        .iter()
        .flat_map(|m| m.rgba.chunks_exact(4))
        .filter(|t| t[3] > 0.0)
        .map(|t| t[0].max(t[1]).max(t[2]))
        .fold(0.0f32, f32::max);
    let mean = |maps: &[bundlebake::io::Image]| {
        let (sum, n) = maps
            .iter()
            .zip(&truth)
            .flat_map(|(m, t)| m.rgba.chunks_exact(4).zip(t.rgba.chunks_exact(4)))
            .filter(|(_, t)| t[3] > 0.0)
            .fold((0.0f64, 0usize), |(s, n), (m, _)| (s + m[0] as f64, n + 1));
        sum / n as f64
    };
    let (baked_mean, true_mean) = (mean(&out.lightmaps), mean(&truth));
    eprintln!("engine under a white sky: {texels} texels, rel. RMSE {rmse:.4}, mean {baked_mean:.4} against {true_mean:.4}, brightest texel {brightest:.4}");
    // Measured (lavapipe, 256 directions, 256² bundles, 256 paths a texel, 3096 texels):
    // rel. RMSE 4.2 %, mean 0.4176 against 0.4138 (+0.9 %), brightest texel 1.0000. The
    // bounds are about twice the measured figures.
    cmp.check(texels > 2000, format!("only {texels} texels compared"));
    cmp.check(
        brightest <= 1.0 + 1e-4,
        format!("a texel is brighter than the sky: {brightest}"),
    );
    cmp.check(
        (baked_mean - true_mean).abs() / true_mean < 0.02,
        format!("mean E/π {baked_mean} against the reference's {true_mean} (> 2%)"),
    );
    cmp.check(rmse < 0.09, format!("relative RMSE {rmse} (> 9%)"));
}
