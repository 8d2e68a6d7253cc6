//! The runtime preview renderer: what it shows, and that it runs the bake's tessellation code.

mod common;

use std::process::Command;

use bundlebake::io::Image;
use bundlebake::render::{self, View};
use bundlebake::scene::library;
use glam::Vec3;
use serde_json::json;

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

/// The preview runs the tessellation the bake runs. Both build their tessellated pipeline
/// from the shared stages (`bake::surface::tessellation_stages`, the SPIR-V build.rs emits
/// for `glsl/tess/`); what can be checked independently is what those stages draw. A
/// displaced, Phong-tessellated dome rendered through the hardware stages must match the
/// same surface refined on the CPU (`scene::tessellation`, the oracle the bake's
/// tessellation is held to in tests/tessellation.rs) and drawn as a plain mesh, and differ
/// clearly from the untessellated control mesh. The light map is a ramp over its texels, so
/// each pixel's colour says which surface point it shows.
#[test]
fn render_draws_the_tessellated_surface_the_cpu_refines() {
    let level = 16;
    let scene = common::scene(
        &library::displaced_ground(
            Some(
                json!({"mode": "phong", "level": level, "displacement": {"scale": 0.15, "bias": -0.05}}),
            ),
            4,
            1.5,
            32,
        ),
        "render_tess",
    );
    assert!(scene.materials.iter().any(|m| m.tessellation.is_some()));
    let refined = common::refined_on_cpu(&scene, level);
    let mut control = scene.clone();
    for m in &mut control.materials {
        m.tessellation = None;
    }
    let ramp: Vec<Image> = scene
        .lightmaps
        .iter()
        .map(|d| {
            let rgba = (0..d.height)
                .flat_map(|y| {
                    (0..d.width).flat_map(move |x| {
                        [
                            (x as f32 + 0.5) / d.width as f32,
                            (y as f32 + 0.5) / d.height as f32,
                            1.0,
                            1.0,
                        ]
                    })
                })
                .collect();
            Image::new(d.width, d.height, rgba)
        })
        .collect();
    let ctx = common::context();
    let eye = Vec3::new(0.0, 0.6, 2.2);
    let view = View {
        eye,
        forward: (Vec3::new(0.0, 0.1, 0.0) - eye).normalize(),
        up: Vec3::Y,
        yfov: 50f32.to_radians(),
        znear: 0.01,
    };
    let draw =
        |s: &bundlebake::scene::Scene| render::render(&ctx, s, &ramp, &view, [160, 120]).unwrap();
    let (hardware, oracle, plain) = (draw(&scene), draw(&refined), draw(&control));
    assert!(
        ctx.validation_messages().is_empty(),
        "{:?}",
        ctx.validation_messages()
    );
    // Mean |difference| of the ramp's two coordinates over pixels drawn in both, and the
    // share of pixels drawn in one picture only.
    let difference = |a: &Image, b: &Image| {
        let (mut sum, mut both, mut one) = (0.0f64, 0usize, 0usize);
        for (p, q) in a.rgba.chunks_exact(4).zip(b.rgba.chunks_exact(4)) {
            match (p[3] > 0.0, q[3] > 0.0) {
                (true, true) => {
                    sum += ((p[0] - q[0]).abs() + (p[1] - q[1]).abs()) as f64 / 2.0;
                    both += 1;
                }
                (false, false) => {}
                _ => one += 1,
            }
        }
        (
            sum / both as f64,
            one as f64 / (a.rgba.len() / 4) as f64,
            both,
        )
    };
    let (to_oracle, oracle_only, drawn) = difference(&hardware, &oracle);
    let (to_plain, plain_only, _) = difference(&hardware, &plain);
    eprintln!(
        "tessellated preview, {drawn} pixels: mean ramp difference to the CPU refinement {to_oracle:.5} ({oracle_only:.4} of pixels drawn in one only), to the control mesh {to_plain:.5} ({plain_only:.4})"
    );
    let check = |ok: bool, message: String| {
        if !ok {
            let dir = common::write_comparison_images(
                &common::test_name(),
                std::slice::from_ref(&hardware),
                std::slice::from_ref(&oracle),
            );
            panic!("{message}\n(pictures in {})", dir.display());
        }
    };
    // Measured (lavapipe, 160 × 120): 5e-5 mean difference and 1e-4 of pixels (two) drawn in
    // one picture only, against 0.041 and 0.003 for the control mesh. One light-map texel is
    // 1/32 = 0.031 of the ramp: the bound 1e-3 asks for agreement well inside a texel, and
    // 0.002 of pixels (38) leaves room for another rasterizer's silhouette rounding.
    check(drawn > 5000, format!("only {drawn} pixels drawn"));
    check(
        to_oracle < 1e-3 && oracle_only < 0.002,
        format!("preview vs CPU refinement: {to_oracle} mean difference, {oracle_only} of pixels drawn in one only"),
    );
    check(
        to_plain > 0.02,
        format!("the view cannot tell tessellated from untessellated: the control mesh differs by {to_plain} only"),
    );
    assert_eq!(
        ctx.live_objects(),
        0,
        "Vulkan objects leaked by the preview"
    );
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
    let picture = bundlebake::io::read_exr(&exr).unwrap();
    assert_eq!((picture.width, picture.height), (64, 48));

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

/// Share of a picture's pixels that show a lit front face (back faces and empty pixels are
/// black), and the mean luminance over all pixels.
fn lit_share_and_mean(picture: &Image) -> (f32, f32) {
    let lum: Vec<f32> = picture
        .rgba
        .chunks_exact(4)
        .map(|p| {
            if p[3] > 0.0 {
                0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2]
            } else {
                0.0
            }
        })
        .collect();
    let lit = lum.iter().filter(|&&l| l > 1e-4).count();
    let mean = lum.iter().sum::<f32>() / lum.len() as f32;
    (lit as f32 / lum.len() as f32, mean)
}

/// Without a glTF camera, the Cornell box (five walls, open at z = 0) is seen from inside:
/// the automatic view finds it enclosed and looks in through its opening at the lit back
/// wall, where the view from outside the bounding sphere shows the backs of the walls.
#[test]
fn automatic_view_of_the_cornell_box_without_camera_is_from_inside() {
    let mut scene = common::scene(&library::cornell_box(), "render_auto_cornell");
    scene.cameras.clear();
    let view = View::automatic(&scene);
    eprintln!(
        "automatic view: eye {:?}, forward {:?}",
        view.eye.to_array(),
        view.forward.to_array()
    );
    let inside = View::inside(&scene).expect("the Cornell box is an enclosure");
    assert_eq!(view.eye, inside.eye);
    assert!(
        view.eye.z < 0.0 && view.forward == Vec3::Z,
        "the eye must look in through the opening (z = 0) at the back wall: {view:?}"
    );
    // An open plane is not an enclosure.
    assert!(View::inside(&common::scene(&library::open_sky(8), "render_auto_plane")).is_none());

    let baked = common::bake_checked(&scene, &common::small(64, 128));
    let ctx = common::context();
    let size = [160, 120];
    let from_inside = render::render(&ctx, &scene, &baked.lightmaps, &view, size).unwrap();
    let outside = View::outside(&scene);
    let from_outside = render::render(&ctx, &scene, &baked.lightmaps, &outside, size).unwrap();
    assert!(
        ctx.validation_messages().is_empty(),
        "{:?}",
        ctx.validation_messages()
    );
    let (lit_in, mean_in) = lit_share_and_mean(&from_inside);
    let (lit_out, mean_out) = lit_share_and_mean(&from_outside);
    eprintln!(
        "Cornell box without camera: from inside {:.1} % of pixels lit, mean {mean_in:.4}; from outside {:.1} %, mean {mean_out:.4}",
        100.0 * lit_in,
        100.0 * lit_out
    );
    // The box is square and the picture 4:3: a full view of it lights 3/4 of the pixels.
    assert!(
        lit_in > 0.65,
        "from inside only {lit_in} of the pixels are lit"
    );
    assert!(
        lit_in > 2.0 * lit_out && mean_in > 2.0 * mean_out,
        "inside {lit_in}/{mean_in} against outside {lit_out}/{mean_out}"
    );

    // A closed room (the furnace: a cube whose faces look inwards) is seen from within,
    // every pixel a lit wall (E/π 2 × albedo 0.5 + emission 1 = 2).
    let furnace = common::scene(&library::furnace(0.5, 1.0, 16), "render_auto_furnace");
    let view = View::automatic(&furnace);
    let b = furnace.bounds;
    assert!(
        view.eye.cmpgt(b.min).all() && view.eye.cmplt(b.max).all(),
        "the eye must be inside the closed box: {view:?}"
    );
    let baked = common::bake_checked(&furnace, &common::small(64, 64));
    let picture = render::render(&ctx, &furnace, &baked.lightmaps, &view, size).unwrap();
    let outside = View::outside(&furnace);
    let from_outside = render::render(&ctx, &furnace, &baked.lightmaps, &outside, size).unwrap();
    let (lit_in, mean_in) = lit_share_and_mean(&picture);
    let (lit_out, _) = lit_share_and_mean(&from_outside);
    eprintln!(
        "furnace without camera: from inside {:.1} % of pixels lit, mean {mean_in:.4}; from outside {:.1} %",
        100.0 * lit_in,
        100.0 * lit_out
    );
    assert!(
        lit_in == 1.0 && (mean_in - 2.0).abs() < 0.05,
        "inside the furnace: {lit_in} lit, mean {mean_in}"
    );
    assert!(lit_out < 0.01, "outside the furnace: {lit_out} lit");
    assert!(
        ctx.validation_messages().is_empty(),
        "{:?}",
        ctx.validation_messages()
    );
}
