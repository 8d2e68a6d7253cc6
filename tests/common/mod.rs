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

/// A fresh, empty directory under the system temp dir.
pub fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("bundlebake-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Writes `builder` as glTF and loads it back through the real loader.
pub fn scene(builder: &SceneBuilder, name: &str) -> Scene {
    let path = temp_dir(name).join(format!("{name}.gltf"));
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
