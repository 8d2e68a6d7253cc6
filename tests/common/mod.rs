//! Shared GPU test setup: one headless device with validation on; every bake asserts that
//! the validation layer stayed silent and that no Vulkan object leaked.
#![allow(dead_code)]

use std::path::PathBuf;
use std::sync::Arc;

use bundlebake::bake::{bake, BakeOutput, BakeSettings};
use bundlebake::scene::builder::SceneBuilder;
use bundlebake::scene::{load, LoadOptions, Scene};
use bundlebake::vk::{Context, ContextDesc};

/// A headless context with `VK_LAYER_KHRONOS_validation` on.
pub fn context() -> Arc<Context> {
    let ctx = Context::new(&ContextDesc {
        validation: true,
        device_filter: std::env::var("BUNDLEBAKE_TEST_DEVICE").ok(),
    })
    .expect("creating a Vulkan context (is mesa-vulkan-drivers installed?)");
    assert!(ctx.validation_enabled(), "validation layer did not load");
    eprintln!("test device: {}", ctx.describe());
    ctx
}

/// A fresh, empty directory under the system temp dir, removed when the result is dropped.
pub fn temp_dir(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("bundlebake-test-{name}-"))
        .tempdir()
        .expect("creating a temporary directory")
}

/// Writes `builder` as glTF and loads it back through the real loader (the scene keeps no
/// file open, so the directory goes when it returns).
pub fn scene(builder: &SceneBuilder, name: &str) -> Scene {
    let dir = temp_dir(name);
    let path = dir.path().join(format!("{name}.gltf"));
    builder.write_gltf(&path).unwrap();
    load(&path, &LoadOptions::default()).unwrap()
}

/// Bakes and checks validation and leaks.
pub fn bake_checked(scene: &Scene, settings: &BakeSettings) -> BakeOutput {
    let ctx = context();
    let out = bake(&ctx, scene, settings, &mut |_, _| {}).expect("bake failed");
    let messages = ctx.validation_messages();
    assert!(
        messages.is_empty(),
        "validation messages:\n{}",
        messages.join("\n")
    );
    assert_eq!(ctx.live_objects(), 0, "Vulkan objects leaked by the bake");
    out
}

/// Small, CI-sized settings.
pub fn small(directions: u32, bundle_res: u32) -> BakeSettings {
    BakeSettings {
        directions,
        bundle_res,
        ..Default::default()
    }
}

/// Mean and worst relative deviation from `expected` over covered texels of all maps (RGB).
pub fn deviation(out: &BakeOutput, expected: f32) -> (f64, f64, usize) {
    let (mut sum, mut worst, mut n) = (0.0f64, 0.0f64, 0usize);
    for lm in &out.lightmaps {
        for t in lm.rgba.chunks_exact(4) {
            if t[3] == 0.0 {
                continue;
            }
            for &c in &t[..3] {
                let rel = (c as f64 - expected as f64) / expected as f64;
                sum += c as f64;
                worst = worst.max(rel.abs());
                n += 1;
            }
        }
    }
    (sum / n as f64, worst, n / 3)
}

/// World position of the centre of texel (x, y) of light map `lightmap`, if a triangle's
/// light-map UVs contain it.
pub fn texel_world_position(scene: &Scene, lightmap: usize, x: u32, y: u32) -> Option<glam::Vec3> {
    let lm = &scene.lightmaps[lightmap];
    let p = glam::Vec2::new(
        (x as f32 + 0.5) / lm.width as f32,
        (y as f32 + 0.5) / lm.height as f32,
    );
    for inst in scene.instances.iter().filter(|i| i.lightmap == lightmap) {
        for tri in inst.indices.chunks_exact(3) {
            let [a, b, c] = [tri[0], tri[1], tri[2]].map(|i| inst.lightmap_uvs[i as usize]);
            let area = (b - a).perp_dot(c - a);
            if area.abs() < 1e-12 {
                continue;
            }
            let wb = (p - a).perp_dot(c - a) / area;
            let wc = (b - a).perp_dot(p - a) / area;
            let wa = 1.0 - wb - wc;
            if wa >= 0.0 && wb >= 0.0 && wc >= 0.0 {
                let [pa, pb, pc] = [tri[0], tri[1], tri[2]].map(|i| inst.positions[i as usize]);
                return Some(pa * wa + pb * wb + pc * wc);
            }
        }
    }
    None
}

/// Writes a `width` × `height` lat-long map with radiance `f(direction)` at texel centres.
pub fn write_map(path: &std::path::Path, width: u32, height: u32, f: impl Fn(glam::Vec3) -> f32) {
    let mut rgba = Vec::with_capacity((4 * width * height) as usize);
    for y in 0..height {
        for x in 0..width {
            let d = bundlebake::scene::environment::EnvironmentMap::direction_of(
                (x as f32 + 0.5) / width as f32,
                (y as f32 + 0.5) / height as f32,
                0.0,
            );
            let l = f(d);
            rgba.extend_from_slice(&[l, l, l, 1.0]);
        }
    }
    let image = bundlebake::bake::LightmapImage {
        width,
        height,
        rgba,
        covered_texels: 0,
        filled_texels: 0,
    };
    bundlebake::io::write_exr(path, &image).unwrap();
}

/// `builder` under the map `f`, written next to the glTF and loaded through the real loader.
pub fn scene_with_map(
    mut builder: SceneBuilder,
    name: &str,
    size: (u32, u32),
    f: impl Fn(glam::Vec3) -> f32,
) -> Scene {
    let dir = temp_dir(name);
    let dir = dir.path();
    write_map(&dir.join("sky.exr"), size.0, size.1, f);
    builder.root_extra(
        "environment",
        serde_json::json!({ "map": "sky.exr", "intensity": 1.0 }),
    );
    let path = dir.join(format!("{name}.gltf"));
    builder.write_gltf(&path).unwrap();
    load(&path, &LoadOptions::default()).unwrap()
}
