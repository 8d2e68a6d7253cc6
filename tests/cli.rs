//! The command line end to end: a real bake writes its files; bad input fails cleanly with
//! a message that names the problem and writes nothing.

mod common;

use std::path::Path;
use std::process::Command;

use bundlebake::scene::builder::{LightDesc, MaterialDesc, MeshDesc, NodeDesc, SceneBuilder};
use bundlebake::scene::library;

fn bundlebake(args: &[&str]) -> (bool, String) {
    common::run_bundlebake(args)
}

/// `bundlebake bake SCENE -o OUT --directions N --bundle-res 64`.
fn bake(scene: &Path, out: &Path, directions: u32) -> (bool, String) {
    bake_with(scene, out, directions, &[])
}

/// [`bake`] with further arguments.
fn bake_with(scene: &Path, out: &Path, directions: u32, more: &[&str]) -> (bool, String) {
    let directions = directions.to_string();
    let mut args = vec!["--directions", &directions, "--bundle-res", "64"];
    args.extend_from_slice(more);
    bake_args(scene, out, &args)
}

/// `bundlebake bake SCENE -o OUT` with `args` (no defaults of the tests').
fn bake_args(scene: &Path, out: &Path, args: &[&str]) -> (bool, String) {
    let mut all = vec!["bake", scene.to_str().unwrap(), "-o", out.to_str().unwrap()];
    all.extend_from_slice(args);
    bundlebake(&all)
}

fn assert_fails_cleanly(scene: &Path, expected_words: &[&str], out: &Path) {
    assert_fails_cleanly_with(scene, &[], expected_words, out);
}

fn assert_fails_cleanly_with(scene: &Path, more: &[&str], expected_words: &[&str], out: &Path) {
    let (ok, text) = bake_with(scene, out, 4, more);
    assert!(!ok, "bake of {} succeeded:\n{text}", scene.display());
    for w in expected_words {
        assert!(text.contains(w), "message lacks '{w}':\n{text}");
    }
    assert!(!text.contains("panicked"), "panic:\n{text}");
    assert!(
        !out.exists() || std::fs::read_dir(out).unwrap().next().is_none(),
        "files were written to {}",
        out.display()
    );
}

fn triangle_scene(uv1: bool, position_x: f32) -> SceneBuilder {
    let mut s = SceneBuilder::new();
    s.environment([1.0, 1.0, 1.0]);
    let m = s.material(MaterialDesc::diffuse("grey", [0.5; 3]));
    let mesh = s.mesh(MeshDesc {
        name: "bad_mesh".into(),
        positions: vec![[position_x, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]],
        normals: None,
        uv0: None,
        uv1: uv1.then(|| vec![[0.1, 0.1], [0.9, 0.1], [0.1, 0.9]]),
        indices: vec![0, 1, 2],
        material: m,
    });
    s.node(NodeDesc::new("tri", Some(mesh)));
    s
}

#[test]
fn bad_input_fails_with_a_named_problem_and_writes_nothing() {
    let tmp = common::temp_dir("cli-bad");
    let dir = tmp.path();
    let out = dir.join("out");

    assert_fails_cleanly(
        &dir.join("missing.gltf"),
        &["missing.gltf", "does not exist"],
        &out,
    );

    let not_gltf = dir.join("notes.gltf");
    std::fs::write(&not_gltf, "this is not a glTF file").unwrap();
    assert_fails_cleanly(&not_gltf, &["notes.gltf", "not a readable glTF"], &out);

    let no_uv = dir.join("no_uv1.gltf");
    triangle_scene(false, 0.0).write_gltf(&no_uv).unwrap();
    assert_fails_cleanly_with(
        &no_uv,
        &["--uv", "keep"],
        &[
            "mesh 'bad_mesh' (node 'tri'): has no TEXCOORD_1",
            "--uv keep",
        ],
        &out,
    );
    assert_fails_cleanly_with(
        &no_uv,
        &["--texel-size", "0"],
        &["--texel-size must be a positive"],
        &out,
    );

    let nan = dir.join("nan.gltf");
    triangle_scene(true, f32::NAN).write_gltf(&nan).unwrap();
    assert_fails_cleanly(&nan, &["bad_mesh", "non-finite position"], &out);

    let (ok, text) = bundlebake(&[
        "bake",
        no_uv.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--bundle-res",
        "0",
    ]);
    assert!(!ok && !text.contains("panicked"), "{text}");

    // By default the same file bakes, with generated UVs, and says so: the right triangle
    // of 1 m legs lies along its hypotenuse, 142 texels + margins + 2 gutters of 2.
    let (ok, text) = bake_with(&no_uv, &out, 4, &["--texel-size", "0.01"]);
    assert!(ok, "{text}");
    for words in [
        "generated light-map UVs of light map 'tri': 1 charts, 146x146 texels of 0.0100 m",
        "mesh 'bad_mesh' (node 'tri'): has no TEXCOORD_1",
    ] {
        assert!(text.contains(words), "'{words}' missing from:\n{text}");
    }
}

#[test]
fn overlapping_atlas_charts_name_both_nodes() {
    let tmp = common::temp_dir("cli-overlap");
    let dir = tmp.path();
    let mut s = triangle_scene(true, 0.0);
    // A second node with the same mesh in the same atlas: identical charts.
    let mut a = NodeDesc::new("first", Some(0));
    a.lightmap = Some("shared".into());
    let mut b = NodeDesc::new("second", Some(0));
    b.lightmap = Some("shared".into());
    b.translation = [0.0, 1.0, 0.0];
    s.node(a);
    s.node(b);
    let path = dir.join("overlap.gltf");
    s.write_gltf(&path).unwrap();
    assert_fails_cleanly(&path, &["first", "second", "overlap"], &dir.join("out"));
}

#[test]
fn bake_writes_exr_png_and_manifest() {
    let tmp = common::temp_dir("cli-bake");
    let dir = tmp.path();
    let scene = dir.join("open_sky.gltf");
    library::open_sky(32).write_gltf(&scene).unwrap();
    let out = dir.join("out");
    let (ok, text) = bake(&scene, &out, 16);
    assert!(ok, "{text}");
    assert!(
        text.contains("device: "),
        "the run must say which device it used:\n{text}"
    );
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    let file = manifest["lightmaps"][0]["file"].as_str().unwrap();
    let map = bundlebake::io::read_exr(&out.join(file)).unwrap();
    assert_eq!((map.width, map.height), (32, 32));
    let covered: Vec<_> = map.rgba.chunks_exact(4).filter(|t| t[3] == 1.0).collect();
    assert_eq!(
        covered.len() as u64,
        manifest["lightmaps"][0]["covered_texels"].as_u64().unwrap()
    );
    assert!(
        covered.iter().all(|t| (t[0] - 1.0).abs() < 1e-4),
        "open sky must read 1.0"
    );
    assert!(out.join(file.replace(".exr", ".png")).exists());
    assert!(std::fs::read_dir(&out).unwrap().all(|e| !e
        .unwrap()
        .file_name()
        .to_string_lossy()
        .ends_with(".tmp")));
}

/// Without `--bundle-res` the bake picks a resolution from the light maps' texel size
/// (`bake::resolution`), says which and why, and records both in the manifest; the maps are
/// those of the same resolution asked for.
#[test]
fn a_bake_without_bundle_res_chooses_one_and_says_why() {
    let tmp = common::temp_dir("cli-auto-res");
    let dir = tmp.path();
    let scene = dir.join("open_sky.gltf");
    library::open_sky(32).write_gltf(&scene).unwrap();
    let run = |out: &Path, more: &[&str]| {
        let mut args = vec!["--directions", "8"];
        args.extend_from_slice(more);
        let (ok, text) = bake_args(&scene, out, &args);
        assert!(ok, "{text}");
        let manifest: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap())
                .unwrap();
        (text, manifest)
    };
    let (text, auto) = run(&dir.join("auto"), &[]);
    let chosen = auto["bake"]["bundle_resolution"].as_u64().unwrap() as u32;
    assert!(
        chosen.is_power_of_two() && (64..=1024).contains(&chosen),
        "chose {chosen}"
    );
    let line = format!("bundle resolution {chosen}²: ");
    assert!(text.contains(&line), "no '{line}' line:\n{text}");
    let why = auto["bake"]["bundle_resolution_chosen"].as_str().unwrap();
    assert!(why.contains("area-median texel"), "{why}");

    let asked = chosen.to_string();
    let (text, explicit) = run(&dir.join("asked"), &["--bundle-res", &asked]);
    assert!(!text.contains("bundle resolution "), "{text}");
    assert!(explicit["bake"]["bundle_resolution_chosen"].is_null());
    let map = |name: &str| bundlebake::io::read_exr(&dir.join(name).join("open_sky.exr")).unwrap();
    assert_eq!(map("auto").rgba, map("asked").rgba);
}

/// Where stderr is no terminal (as here: the test pipes it), the bake prints plain progress
/// lines (every 5 s; every direction with `BUNDLEBAKE_PROGRESS_SECONDS=0`).
/// A time budget without `--directions` used to stop at the default 1024 directions, short of
/// the budget (the Cornell box at `--time-budget 20` after 17 s). Now the budget ends the
/// bake: a 16² bake of a small plane (about 2 ms a direction here, so 1024 took 2 s) with
/// `--time-budget 6` is stopped by the budget, not by a direction count.
#[test]
fn a_time_budget_without_directions_runs_until_the_budget() {
    let tmp = common::temp_dir("cli-budget");
    let scene = tmp.path().join("open_sky.gltf");
    library::open_sky(16).write_gltf(&scene).unwrap();
    let out = tmp.path().join("out");
    let args = ["--bundle-res", "16", "--time-budget", "6"];
    let (ok, text) = bake_args(&scene, &out, &args);
    assert!(ok, "{text}");
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    let bake = &manifest["bake"];
    eprintln!("--time-budget 6: {} directions", bake["directions"]);
    assert_eq!(bake["stopped_by"], "time budget", "{bake}");
}

#[test]
fn a_bake_without_a_terminal_prints_progress_lines() {
    let tmp = common::temp_dir("cli-progress");
    let scene = tmp.path().join("open_sky.gltf");
    library::open_sky(16).write_gltf(&scene).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_bundlebake"))
        .args(["bake", scene.to_str().unwrap(), "-o"])
        .arg(tmp.path().join("out"))
        .args(["--directions", "6", "--bundle-res", "32"])
        .env("BUNDLEBAKE_PROGRESS_SECONDS", "0")
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{text}");
    let lines: Vec<&str> = text
        .lines()
        .filter(|l| l.contains(" directions ("))
        .collect();
    assert!(lines.len() >= 6, "{text}");
    assert!(
        lines[0].starts_with("1/6 directions (17 %), ") && lines[0].ends_with(" s left"),
        "{text}"
    );
    assert!(lines.last().unwrap().ends_with("done"), "{text}");
}

fn sweep(scene: &Path, out: &Path, extra: &[&str]) -> (bool, String) {
    let mut args = vec![
        "sweep",
        scene.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    bundlebake(&args)
}

/// (bundle_res, directions, rel_rmse, noise floor, denoised) per CSV row, after checking
/// the header.
fn sweep_csv(out: &Path) -> Vec<(u32, u32, f64, f64, bool)> {
    let text = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("bundle_res,directions,denoised,wall_seconds,device_seconds,rel_rmse,reference_noise_rel_rmse,estimated_rel_rmse")
    );
    lines
        .map(|line| {
            let f: Vec<&str> = line.split(',').collect();
            assert_eq!(f.len(), 8, "{line}");
            let seconds: [f64; 2] = [f[3].parse().unwrap(), f[4].parse().unwrap()];
            assert!(seconds.iter().all(|s| s.is_finite() && *s > 0.0), "{line}");
            (
                f[0].parse().unwrap(),
                f[1].parse().unwrap(),
                f[5].parse().unwrap(),
                f[6].parse().unwrap(),
                f[2] == "1",
            )
        })
        .collect()
}

fn assert_sweep_files(out: &Path) {
    for f in ["sweep.csv", "sweep.md", "sweep.png"] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let decoder = png::Decoder::new(std::fs::File::open(out.join("sweep.png")).unwrap());
    let info = decoder.read_info().unwrap().info().clone();
    assert!(info.width >= 400 && info.height >= 300);
    assert!(std::fs::read_dir(out).unwrap().all(|e| !e
        .unwrap()
        .file_name()
        .to_string_lossy()
        .ends_with(".tmp")));
}

#[test]
fn sweep_measures_analytic_scenes_and_writes_table_and_chart() {
    let tmp = common::temp_dir("cli-sweep");
    let dir = tmp.path();
    let grid = ["--directions", "16,64", "--bundle-res", "64"];

    let furnace = dir.join("furnace.gltf");
    library::furnace(0.5, 1.0, 16).write_gltf(&furnace).unwrap();
    let out = dir.join("furnace");
    let (ok, text) = sweep(&furnace, &out, &grid);
    assert!(ok, "{text}");
    assert!(
        text.contains("[1/2]") && text.contains("[2/2]"),
        "one line per bake:\n{text}"
    );
    assert_sweep_files(&out);
    let rows = sweep_csv(&out);
    assert_eq!(
        rows.iter().map(|r| (r.0, r.1)).collect::<Vec<_>>(),
        [(64, 16), (64, 64)]
    );
    assert!(
        rows.iter()
            .all(|r| r.2.is_finite() && r.2 > 0.0 && r.3 == 0.0),
        "{rows:?}"
    );
    assert!(
        rows[1].2 < rows[0].2,
        "error must fall with directions: {rows:?}"
    );
    let md = std::fs::read_to_string(out.join("sweep.md")).unwrap();
    assert!(
        md.contains("analytic") && md.contains("| 64² | 16 |"),
        "{md}"
    );

    let sky = dir.join("open_sky.gltf");
    library::open_sky(16).write_gltf(&sky).unwrap();
    let out = dir.join("open_sky");
    let (ok, text) = sweep(&sky, &out, &grid);
    assert!(ok, "{text}");
    assert_sweep_files(&out);
    let rows = sweep_csv(&out);
    assert_eq!(rows.len(), 2);
    assert!(
        rows.iter().all(|r| r.2 < 1e-4),
        "open sky is exact: {rows:?}"
    );
}

/// `sweep --denoise oidn`: every bake gives its raw row and its denoised row; on the
/// furnace (E/π = 2 everywhere) both stay within 1 % and the report has a denoised curve.
#[cfg(feature = "oidn")]
#[test]
fn a_denoised_sweep_gives_each_bake_a_raw_and_a_denoised_row() {
    let tmp = common::temp_dir("cli-sweep-denoise");
    let furnace = tmp.path().join("furnace.gltf");
    library::furnace(0.5, 1.0, 16).write_gltf(&furnace).unwrap();
    let out = tmp.path().join("out");
    let grid = [
        "--directions",
        "128,256",
        "--bundle-res",
        "64",
        "--denoise",
        "oidn",
    ];
    let (ok, text) = sweep(&furnace, &out, &grid);
    assert!(ok, "{text}");
    let rows = sweep_csv(&out);
    let keys: Vec<(u32, bool)> = rows.iter().map(|r| (r.1, r.4)).collect();
    assert_eq!(keys, [(128, false), (128, true), (256, false), (256, true)]);
    assert!(rows.iter().all(|r| r.2 < 0.01), "{rows:?}");
    let md = std::fs::read_to_string(out.join("sweep.md")).unwrap();
    assert!(md.contains("| 64² denoised | 128 |"), "{md}");
}

#[test]
fn bad_sweep_options_name_the_option_and_write_nothing() {
    let tmp = common::temp_dir("cli-sweep-bad");
    let dir = tmp.path();
    let scene = dir.join("furnace.gltf");
    library::furnace(0.5, 1.0, 16).write_gltf(&scene).unwrap();
    let no_expected = dir.join("triangle.gltf");
    triangle_scene(true, 0.0).write_gltf(&no_expected).unwrap();
    let out = dir.join("out");
    for (path, args, words) in [
        (&scene, &["--directions", ""][..], "--directions"),
        (
            &scene,
            &["--directions", "0,16"],
            "--directions values must be at least 1",
        ),
        (
            &scene,
            &["--bundle-res", "64,8"],
            "--bundle-res must be at least 16",
        ),
        (
            &scene,
            &["--bundle-res", "64,1000000"],
            "--bundle-res 1000000 exceeds",
        ),
        (&scene, &["--lightmap-res", "0"], "--lightmap-res"),
        (
            &no_expected,
            &["--reference-samples", "1"],
            "--reference-samples",
        ),
    ] {
        let (ok, text) = sweep(path, &out, args);
        assert!(!ok, "{args:?} succeeded:\n{text}");
        assert!(
            text.contains(words),
            "{args:?}: message lacks '{words}':\n{text}"
        );
        assert!(!text.contains("panicked"), "panic:\n{text}");
        assert!(!out.exists(), "{args:?} wrote {}", out.display());
    }
}

/// Mean E/π (red) over the covered texels of `OUT/<map>.exr`, and the worst relative
/// deviation from `expected`.
fn covered_mean_and_worst(path: &Path, expected: f32) -> (f32, f32) {
    let map = bundlebake::io::read_exr(path).unwrap();
    let covered: Vec<f32> = map
        .rgba
        .chunks_exact(4)
        .filter(|t| t[3] == 1.0)
        .map(|t| t[0])
        .collect();
    assert!(!covered.is_empty(), "{} covers nothing", path.display());
    let mean = covered.iter().sum::<f32>() / covered.len() as f32;
    let worst = covered
        .iter()
        .fold(0.0f32, |w, v| w.max((v - expected).abs() / expected));
    (mean, worst)
}

/// A scene in which nothing emits is an error that writes nothing; `--environment` lights
/// it (a constant, or a map with an intensity) and replaces the file's own environment.
#[test]
fn environment_option_lights_a_dark_scene_which_otherwise_fails() {
    let tmp = common::temp_dir("cli-environment");
    let dir = tmp.path();
    let mut dark = library::open_sky(16);
    dark.root_extra("environment", serde_json::json!([0.0, 0.0, 0.0]));
    let scene = dir.join("dark.gltf");
    dark.write_gltf(&scene).unwrap();

    let out = dir.join("none");
    let (ok, text) = bake_with(&scene, &out, 16, &[]);
    assert!(!ok, "a bake with nothing emitting succeeded:\n{text}");
    for w in ["nothing in", "emits light", "--environment", "dark.gltf"] {
        assert!(text.contains(w), "message lacks '{w}':\n{text}");
    }
    assert!(
        !out.exists() || std::fs::read_dir(&out).unwrap().next().is_none(),
        "files were written"
    );

    let out = dir.join("constant");
    let (ok, text) = bake_with(&scene, &out, 16, &["--environment", "1,1,1"]);
    assert!(ok, "{text}");
    let (mean, worst) = covered_mean_and_worst(&out.join("open_sky.exr"), 1.0);
    eprintln!("--environment 1,1,1: mean E/π {mean:.5}, worst {worst:.5}");
    assert!(
        worst < 0.01,
        "open plane under 1,1,1: worst texel off by {worst}"
    );

    let sky = dir.join("half.exr");
    common::write_map(&sky, 32, 16, |_| 0.5);
    let out = dir.join("map");
    let (ok, text) = bake_with(
        &scene,
        &out,
        16,
        &[
            "--environment",
            sky.to_str().unwrap(),
            "--environment-intensity",
            "2",
        ],
    );
    assert!(ok, "{text}");
    let (mean, worst) = covered_mean_and_worst(&out.join("open_sky.exr"), 1.0);
    eprintln!("--environment half.exr x2: mean E/π {mean:.5}, worst {worst:.5}");
    assert!(worst < 0.01, "0.5 map x 2: worst texel off by {worst}");

    // The file's own sky (1) is replaced, not added to.
    let lit = dir.join("lit.gltf");
    library::open_sky(16).write_gltf(&lit).unwrap();
    let out = dir.join("override");
    let (ok, text) = bake_with(&lit, &out, 16, &["--environment", "0.25,0.25,0.25"]);
    assert!(ok, "{text}");
    let (mean, worst) = covered_mean_and_worst(&out.join("open_sky.exr"), 0.25);
    assert!(worst < 0.01, "override 0.25: mean {mean}, worst {worst}");

    let out = dir.join("bad");
    for (args, words) in [
        (
            &["--environment", "nope.hdr"][..],
            &["--environment", "nope.hdr"][..],
        ),
        (&["--environment", "1,x,1"], &["--environment", "1,x,1"]),
        (&["--environment-intensity", "2"], &["--environment"]),
    ] {
        let (ok, text) = bake_with(&scene, &out, 16, args);
        assert!(!ok, "{args:?} succeeded:\n{text}");
        for w in words {
            assert!(text.contains(w), "{args:?}: message lacks '{w}':\n{text}");
        }
        assert!(!out.exists(), "{args:?} wrote {}", out.display());
    }
}

/// A unit quad (two triangles, light-map UVs over [0.1, 0.9]²) with corner `a` and edges
/// `e1`, `e2`; its front face is on the side of e1 × e2.
fn quad(name: &str, a: [f32; 3], e1: [f32; 3], e2: [f32; 3], material: usize) -> MeshDesc {
    let p = |s: f32, t: f32| [0, 1, 2].map(|k| a[k] + s * e1[k] + t * e2[k]);
    MeshDesc {
        name: name.into(),
        positions: vec![p(0.0, 0.0), p(1.0, 0.0), p(1.0, 1.0), p(0.0, 1.0)],
        normals: None,
        uv0: None,
        uv1: Some(vec![[0.1, 0.1], [0.9, 0.1], [0.9, 0.9], [0.1, 0.9]]),
        indices: vec![0, 1, 2, 0, 2, 3],
        material,
    }
}

/// sRGB byte → linear, then Reinhard undone: the exposed value x of x / (1 + x).
fn unexposed(byte: u8) -> f32 {
    let s = byte as f32 / 255.0;
    let v = if s <= 0.04045 {
        s / 12.92
    } else {
        ((s + 0.055) / 1.055).powf(2.4)
    };
    v / (1.0 - v).max(1e-6)
}

/// Mean of [`unexposed`] red over the covered texels of a preview PNG.
fn preview_mean(png_path: &Path, exr: &bundlebake::io::Image) -> f32 {
    let decoder = png::Decoder::new(std::fs::File::open(png_path).unwrap());
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    reader.next_frame(&mut buf).unwrap();
    let values: Vec<f32> = exr
        .rgba
        .chunks_exact(4)
        .enumerate()
        .filter(|(_, t)| t[3] == 1.0)
        .map(|(i, _)| unexposed(buf[3 * i]))
        .collect();
    values.iter().sum::<f32>() / values.len() as f32
}

/// All maps of a bake share one exposure, recorded in the manifest: under a sky that is
/// 1 above the horizon and 0 below, a floor facing up reads E/π ≈ 1 and a wall ≈ 0.5, and
/// their previews keep that ratio (exposed one by one, both read the same).
#[test]
fn previews_of_one_bake_share_one_exposure() {
    let tmp = common::temp_dir("cli-exposure");
    let dir = tmp.path();
    let mut s = SceneBuilder::new();
    let black = s.material(MaterialDesc::diffuse("black", [0.0; 3]));
    let floor = s.mesh(quad(
        "floor",
        [-0.5, 0.0, 0.5],
        [1.0, 0.0, 0.0],
        [0.0, 0.0, -1.0],
        black,
    ));
    let wall = s.mesh(quad(
        "wall",
        [2.5, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        black,
    ));
    s.node(NodeDesc::new("floor", Some(floor)).with_lightmap("floor", 16));
    s.node(NodeDesc::new("wall", Some(wall)).with_lightmap("wall", 16));
    let scene = dir.join("two.gltf");
    s.write_gltf(&scene).unwrap();
    let sky = dir.join("upper.exr");
    common::write_map(&sky, 64, 32, |d| if d.y > 0.0 { 1.0 } else { 0.0 });
    let out = dir.join("out");
    let (ok, text) = bundlebake(&[
        "bake",
        scene.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--directions",
        "256",
        "--bundle-res",
        "64",
        "--environment",
        sky.to_str().unwrap(),
    ]);
    assert!(ok, "{text}");
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    let exposure = manifest["preview_exposure"].as_f64().unwrap() as f32;
    let mut linear = Vec::new();
    let mut exposed = Vec::new();
    for name in ["floor", "wall"] {
        let exr = bundlebake::io::read_exr(&out.join(format!("{name}.exr"))).unwrap();
        let (mean, _) = covered_mean_and_worst(&out.join(format!("{name}.exr")), 1.0);
        linear.push(mean);
        exposed.push(preview_mean(&out.join(format!("{name}.png")), &exr));
    }
    let (ratio_exr, ratio_png) = (linear[1] / linear[0], exposed[1] / exposed[0]);
    eprintln!(
        "exposure {exposure:.4}; E/π floor {:.4}, wall {:.4} (ratio {ratio_exr:.4}); previews unexposed {:.4}, {:.4} (ratio {ratio_png:.4})",
        linear[0], linear[1], exposed[0], exposed[1]
    );
    assert!(
        (0.4..0.6).contains(&ratio_exr),
        "the wall must read about half the floor: {ratio_exr}"
    );
    assert!(
        (ratio_png / ratio_exr - 1.0).abs() < 0.03,
        "previews changed the ratio: {ratio_png} against {ratio_exr}"
    );
    assert!(
        (exposed[0] / (exposure * linear[0]) - 1.0).abs() < 0.03,
        "the floor's preview is not exposed by the manifest's {exposure}: {} against {}",
        exposed[0],
        exposure * linear[0]
    );
}

/// `render` takes light-map sizes from the bake's manifest (no --lightmap-res repeated),
/// says when the option or the manifest disagrees with the scene, and exposes by
/// --exposure (a linear scale) when given.
#[test]
fn render_reads_light_map_sizes_from_the_manifest() {
    let tmp = common::temp_dir("cli-render-manifest");
    let dir = tmp.path();
    let scene = dir.join("tri.gltf");
    triangle_scene(true, 0.0).write_gltf(&scene).unwrap();
    let out = dir.join("bake");
    let (ok, text) = bake_with(&scene, &out, 16, &["--lightmap-res", "16"]);
    assert!(ok, "{text}");
    let render = |extra: &[&str]| {
        let picture = dir.join("picture.png");
        let exr = dir.join("picture.exr");
        let mut args = vec![
            "render",
            scene.to_str().unwrap(),
            "--lightmaps",
            out.to_str().unwrap(),
            "-o",
            picture.to_str().unwrap(),
            "--exr",
            exr.to_str().unwrap(),
            "--size",
            "64x48",
        ];
        args.extend_from_slice(extra);
        let (ok, text) = bundlebake(&args);
        (ok, text, picture, exr)
    };
    let (ok, text, _, _) = render(&[]);
    assert!(ok, "render without --lightmap-res:\n{text}");
    assert!(text.contains("the bake's preview exposure"), "{text}");

    let (ok, text, picture, exr) = render(&["--exposure", "2"]);
    assert!(ok, "{text}");
    let linear = bundlebake::io::read_exr(&exr).unwrap();
    let decoder = png::Decoder::new(std::fs::File::open(&picture).unwrap());
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    reader.next_frame(&mut buf).unwrap();
    let drawn: Vec<(f32, f32)> = linear
        .rgba
        .chunks_exact(4)
        .enumerate()
        .filter(|(_, p)| p[3] > 0.0 && p[0] > 0.05)
        .map(|(i, p)| (2.0 * p[0], unexposed(buf[3 * i])))
        .collect();
    assert!(drawn.len() > 50, "only {} pixels drawn", drawn.len());
    let worst = drawn
        .iter()
        .fold(0.0f32, |w, (want, got)| w.max((got / want - 1.0).abs()));
    assert!(
        worst < 0.03,
        "--exposure 2 is not a linear x2: worst {worst}"
    );

    let (ok, text, _, _) = render(&["--lightmap-res", "32"]);
    assert!(!ok, "{text}");
    assert!(
        text.contains("--lightmap-res 32") && text.contains("--lightmap-res 16"),
        "{text}"
    );

    // A manifest that disagrees with the scene (as if the scene changed since the bake).
    let path = out.join("manifest.json");
    let mut manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    manifest["lightmaps"][0]["resolution"] = serde_json::json!([8, 8]);
    std::fs::write(&path, manifest.to_string()).unwrap();
    let (ok, text, _, _) = render(&[]);
    assert!(!ok, "{text}");
    for w in ["light map 'tri'", "8x8", "manifest.json", "16x16"] {
        assert!(text.contains(w), "message lacks '{w}':\n{text}");
    }
    assert!(!text.contains("panicked"), "{text}");
}

/// Blender's exporter writes a point light of P W as P/(4π) × 683 cd and leaves emission
/// strength alone; --light-units blender divides by 683 again. A light of 683π cd 1 m above
/// a black floor gives E/π = 1 beneath it in Blender units, 683 in glTF's.
#[test]
fn blender_light_units_undo_the_exporters_683() {
    let tmp = common::temp_dir("cli-blender-units");
    let dir = tmp.path();
    let mut s = SceneBuilder::new();
    let black = s.material(MaterialDesc::diffuse("black", [0.0; 3]));
    let floor = s.mesh(quad(
        "floor",
        [-0.5, 0.0, 0.5],
        [1.0, 0.0, 0.0],
        [0.0, 0.0, -1.0],
        black,
    ));
    s.node(NodeDesc::new("floor", Some(floor)).with_lightmap("floor", 32));
    let candela = 683.0 * std::f32::consts::PI;
    s.light(
        LightDesc::point("lamp", [1.0; 3], candela),
        NodeDesc {
            translation: [0.0, 1.0, 0.0],
            ..NodeDesc::new("lamp", None)
        },
    );
    let scene = dir.join("blender.gltf");
    s.write_gltf(&scene).unwrap();
    let mut json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&scene).unwrap()).unwrap();
    json["asset"]["generator"] = serde_json::json!("Khronos glTF Blender I/O v4.2.69");
    std::fs::write(&scene, json.to_string()).unwrap();

    let brightest = |out: &Path| {
        let map = bundlebake::io::read_exr(&out.join("floor.exr")).unwrap();
        map.rgba
            .chunks_exact(4)
            .filter(|t| t[3] == 1.0)
            .map(|t| t[0])
            .fold(0.0f32, f32::max)
    };
    let (ok, gltf_text) = bake_with(&scene, &dir.join("gltf"), 16, &[]);
    assert!(ok, "{gltf_text}");
    for w in [
        "warning",
        "Khronos glTF Blender I/O",
        "683",
        "--light-units blender",
    ] {
        assert!(
            gltf_text.contains(w),
            "no '{w}' for a Blender file:\n{gltf_text}"
        );
    }
    let (ok, text) = bake_with(
        &scene,
        &dir.join("blender"),
        16,
        &["--light-units", "blender"],
    );
    assert!(ok, "{text}");
    for w in [
        "Blender units",
        "'lamp' point intensity [3.1416, 3.1416, 3.1416]",
    ] {
        assert!(text.contains(w), "the plan lacks '{w}':\n{text}");
    }
    assert!(!text.contains("warning: '"), "{text}");
    let (gltf, blender) = (
        brightest(&dir.join("gltf")),
        brightest(&dir.join("blender")),
    );
    eprintln!("brightest texel: glTF units {gltf:.3}, Blender units {blender:.5}");
    assert!(
        (blender - 1.0).abs() < 0.02,
        "E/π beneath the light in Blender units: {blender}"
    );
    assert!(
        (gltf / blender / 683.0 - 1.0).abs() < 1e-3,
        "glTF / Blender units: {}",
        gltf / blender
    );
}

/// Where most texels lie on chart borders the summary says what the self-estimate misses
/// there, and the manifest gives the share; where few do, it says nothing. The summary
/// gives the lookups' bias its probe measured.
#[test]
fn a_bake_whose_texels_are_mostly_chart_borders_says_what_its_estimate_misses() {
    let tmp = common::temp_dir("cli-borders");
    let small = tmp.path().join("furnace.gltf");
    library::furnace(0.5, 1.0, 16).write_gltf(&small).unwrap();
    let large = tmp.path().join("cornell.gltf");
    library::cornell_box().write_gltf(&large).unwrap();
    let args = ["--directions", "16", "--bundle-res", "32"];
    for (scene, expect_note) in [(&small, true), (&large, false)] {
        let out = tmp.path().join(if expect_note { "small" } else { "large" });
        let (ok, text) = bake_args(scene, &out, &args);
        assert!(ok, "{text}");
        let note = text
            .contains("but not where a border texel's few fragments and its footprint disagree");
        assert_eq!(note, expect_note, "{text}");
        assert!(
            text.contains("lookup resolution ") && text.contains("by a probe of"),
            "{text}"
        );
        let manifest: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap())
                .unwrap();
        let share = manifest["bake"]["chart_border_share"].as_f64().unwrap();
        // The furnace's texels span 9 pixels of the 32² bundles: 4 × 4 cells, the finest,
        // still get 2.7 fragments a direction.
        let cells = manifest["bake"]["lookup_cells_per_side"].as_u64().unwrap();
        assert_eq!(
            (share >= 0.25, cells),
            (expect_note, if expect_note { 4 } else { 1 }),
            "{share}"
        );
    }
}
