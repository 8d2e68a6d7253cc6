//! The runtime preview renderer: what it shows, and that it runs the bake's tessellation code.

mod common;

use std::process::Command;

use bundlebake::bake::bundle;
use bundlebake::render::{self, View};
use bundlebake::scene::library;
use bundlebake::vk::shaders::shared;
use bundlebake::vk::BindingLayout;
use glam::Vec3;

/// A flat plane of albedo 0.5 under a constant sky of 1 (E/π = 1): every pixel that shows the
/// plane's front is 0.5 before tone mapping, within 1 %.
#[test]
fn render_shows_albedo_times_the_light_map() {
    let scene = common::scene(&library::open_sky(32), "render_open_sky");
    let baked = common::bake_checked(&scene, &common::small(64, 128));
    let ctx = common::context();
    let view = View {
        eye: Vec3::new(0.0, 1.5, 1.2),
        forward: Vec3::new(0.0, -1.5, -1.2).normalize(),
        up: Vec3::Y,
        yfov: 50f32.to_radians(),
        znear: 0.01,
    };
    let picture = render::render(&ctx, &scene, &baked.lightmaps, &view, [160, 120]).unwrap();
    assert!(
        ctx.validation_messages().is_empty(),
        "{:?}",
        ctx.validation_messages()
    );
    let drawn: Vec<f32> = picture
        .rgba
        .chunks_exact(4)
        .filter(|p| p[3] > 0.0)
        .map(|p| p[0])
        .collect();
    let worst = drawn
        .iter()
        .fold(0.0f32, |w, v| w.max((v - 0.5).abs() / 0.5));
    eprintln!(
        "render: {} plane pixels, worst relative deviation from 0.5: {worst:.5}",
        drawn.len()
    );
    assert!(
        drawn.len() > 2000,
        "only {} pixels show the plane",
        drawn.len()
    );
    assert!(worst < 0.01, "worst pixel off by {worst}");
    // The camera looks down at the plane's centre: the centre pixel shows it, the top row
    // (above the horizon of a 1 m plane) shows nothing.
    let centre = 4 * (60 * 160 + 80);
    assert!(picture.rgba[centre + 3] > 0.0);
    assert!(picture.rgba[..4 * 160].chunks_exact(4).all(|p| p[3] == 0.0));
}

/// The bake's tessellated bundle pipeline and the preview's tessellated pipeline are built
/// from byte-identical control and evaluation stages.
#[test]
fn bake_and_render_run_the_same_tessellation_spirv() {
    let ctx = common::context();
    let layout = BindingLayout::new(&ctx, shared::BINDING_COUNT).unwrap();
    let bake = bundle::raster_pipelines(&ctx, &layout, [64, 64], true).unwrap();
    let preview = render::pipelines(&ctx, &layout, [64, 48], true).unwrap();
    let bake_stages = bake
        .tessellated
        .as_ref()
        .unwrap()
        .tessellation_spirv
        .clone()
        .unwrap();
    let preview_stages = preview
        .tessellated
        .as_ref()
        .unwrap()
        .tessellation_spirv
        .clone()
        .unwrap();
    assert!(bake_stages[0].len() > 100 && bake_stages[1].len() > 100);
    assert_eq!(bake_stages, preview_stages);
    assert!(bake.plain.tessellation_spirv.is_none());
    drop((bake, preview, layout));
    assert!(
        ctx.validation_messages().is_empty(),
        "{:?}",
        ctx.validation_messages()
    );
    assert_eq!(ctx.live_objects(), 0);
}

/// `bundlebake render` writes the PNG (and EXR) of a bake, and names a missing camera.
#[test]
fn render_command_writes_the_picture_and_rejects_unknown_cameras() {
    let tmp = common::temp_dir("render_cli");
    let dir = tmp.path();
    let scene_path = dir.join("open_sky.gltf");
    library::open_sky(16).write_gltf(&scene_path).unwrap();
    let baked = dir.join("baked");
    let run = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_bundlebake"))
            .args(args)
            .env("BUNDLEBAKE_VALIDATION", "1")
            .output()
            .unwrap();
        (
            out.status.success(),
            String::from_utf8_lossy(&out.stderr).into_owned()
                + &String::from_utf8_lossy(&out.stdout),
        )
    };
    let s = scene_path.to_str().unwrap();
    let (ok, text) = run(&[
        "bake",
        s,
        "-o",
        baked.to_str().unwrap(),
        "--directions",
        "8",
        "--bundle-res",
        "64",
        "--lightmap-res",
        "16",
    ]);
    assert!(ok, "{text}");
    let png = dir.join("view.png");
    let exr = dir.join("view.exr");
    let (ok, text) = run(&[
        "render",
        s,
        "--lightmaps",
        baked.to_str().unwrap(),
        "--size",
        "64x48",
        "--lightmap-res",
        "16",
        "-o",
        png.to_str().unwrap(),
        "--exr",
        exr.to_str().unwrap(),
    ]);
    assert!(ok, "{text}");
    assert!(png.exists() && exr.exists());
    let (w, h, _) = bundlebake::io::read_exr(&exr).unwrap();
    assert_eq!((w, h), (64, 48));

    let other = dir.join("other.png");
    let (ok, text) = run(&[
        "render",
        s,
        "--lightmaps",
        baked.to_str().unwrap(),
        "--camera",
        "nope",
        "--lightmap-res",
        "16",
        "-o",
        other.to_str().unwrap(),
    ]);
    assert!(
        !ok && text.contains("nope") && text.contains("no such camera"),
        "{text}"
    );
    assert!(!other.exists());
    let (ok, text) = run(&[
        "render",
        s,
        "--lightmaps",
        dir.join("missing").to_str().unwrap(),
        "--lightmap-res",
        "16",
        "-o",
        other.to_str().unwrap(),
    ]);
    assert!(!ok && text.contains("missing"), "{text}");
    let (ok, text) = run(&[
        "render",
        s,
        "--lightmaps",
        baked.to_str().unwrap(),
        "--size",
        "64",
        "-o",
        other.to_str().unwrap(),
    ]);
    assert!(!ok && text.contains("--size"), "{text}");
    assert!(!other.exists());
}
