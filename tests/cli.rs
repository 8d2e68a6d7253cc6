//! The command line end to end: a real bake writes its files; bad input fails cleanly with
//! a message that names the problem and writes nothing.

mod common;

use std::path::Path;
use std::process::Command;

use bundlebake::scene::builder::{MaterialDesc, MeshDesc, NodeDesc, SceneBuilder};
use bundlebake::scene::library;

fn bundlebake(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_bundlebake"))
        .args(args)
        .env("BUNDLEBAKE_VALIDATION", "1")
        .output()
        .expect("running bundlebake");
    let text =
        String::from_utf8_lossy(&out.stderr).into_owned() + &String::from_utf8_lossy(&out.stdout);
    (out.status.success(), text)
}

/// `bundlebake bake SCENE -o OUT --directions N --bundle-res 64`.
fn bake(scene: &Path, out: &Path, directions: u32) -> (bool, String) {
    bake_with(scene, out, directions, &[])
}

/// [`bake`] with further arguments.
fn bake_with(scene: &Path, out: &Path, directions: u32, more: &[&str]) -> (bool, String) {
    let directions = directions.to_string();
    let mut args = vec![
        "bake",
        scene.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--directions",
        &directions,
        "--bundle-res",
        "64",
    ];
    args.extend_from_slice(more);
    bundlebake(&args)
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

/// (bundle_res, directions, rel_rmse, noise floor) per CSV row, after checking the header.
fn sweep_csv(out: &Path) -> Vec<(u32, u32, f64, f64)> {
    let text = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("bundle_res,directions,wall_seconds,device_seconds,rel_rmse,reference_noise_rel_rmse")
    );
    lines
        .map(|line| {
            let f: Vec<&str> = line.split(',').collect();
            assert_eq!(f.len(), 6, "{line}");
            let seconds: [f64; 2] = [f[2].parse().unwrap(), f[3].parse().unwrap()];
            assert!(seconds.iter().all(|s| s.is_finite() && *s > 0.0), "{line}");
            (
                f[0].parse().unwrap(),
                f[1].parse().unwrap(),
                f[4].parse().unwrap(),
                f[5].parse().unwrap(),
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
