//! Shards and their merge, end to end through the command line: `bake --shard i/N` in
//! separate processes, `merge` in any order or grouping, against the plain bake and the
//! analytic answer; shards of different bakes, twins, gaps and damaged files are refused
//! by name, and nothing is written then.

mod common;

use std::path::{Path, PathBuf};

use bundlebake::scene::library;

fn bundlebake(args: &[&str]) -> (bool, String) {
    common::run_bundlebake(args)
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// `bake SCENE -o OUT` with `args`, which must succeed.
fn bake(scene: &Path, out: &Path, args: &[&str]) -> String {
    let mut all = vec!["bake", s(scene), "-o", s(out)];
    all.extend_from_slice(args);
    let (ok, text) = bundlebake(&all);
    assert!(ok, "bake {args:?} failed:\n{text}");
    assert!(!text.contains("panicked"), "{text}");
    text
}

/// The N shards of one bake, run as concurrent processes (as a job array would).
fn bake_shards(scene: &Path, dir: &Path, count: u32, args: &[&str]) -> Vec<PathBuf> {
    let outs: Vec<PathBuf> = (0..count).map(|i| dir.join(format!("shard{i}"))).collect();
    std::thread::scope(|scope| {
        for (i, out) in outs.iter().enumerate() {
            scope.spawn(move || {
                let shard = format!("{i}/{count}");
                let mut all = args.to_vec();
                all.extend_from_slice(&["--shard", &shard]);
                bake(scene, out, &all)
            });
        }
    });
    outs
}

/// `merge SHARDS... -o OUT` with `more`; whether it succeeded, and its output.
fn merge(shards: &[&Path], out: &Path, more: &[&str]) -> (bool, String) {
    let mut all = vec!["merge"];
    all.extend(shards.iter().map(|p| s(p)));
    all.extend_from_slice(&["-o", s(out)]);
    all.extend_from_slice(more);
    bundlebake(&all)
}

/// `bundlebake args` fails with every one of `words` in its message, without a panic, and
/// `out` is not created.
fn assert_refused(args: &[&str], words: &[&str], out: &Path) {
    let (ok, text) = bundlebake(args);
    assert!(!ok, "{args:?} succeeded:\n{text}");
    assert!(!text.contains("panicked"), "{args:?}:\n{text}");
    for w in words {
        assert!(text.contains(w), "{args:?}: message lacks '{w}':\n{text}");
    }
    assert!(!out.exists(), "{args:?} wrote {}", out.display());
}

fn merged(shards: &[&Path], out: &Path, more: &[&str]) -> String {
    let (ok, text) = merge(shards, out, more);
    assert!(ok, "merge failed:\n{text}");
    text
}

/// A closed furnace of albedo 0.5 and emission 1 (E/π = 2), 16² texels, in `dir`.
fn furnace(dir: &Path) -> PathBuf {
    let scene = dir.join("furnace.gltf");
    library::furnace(0.5, 1.0, 16).write_gltf(&scene).unwrap();
    scene
}

/// Every light map, preview and directional map of a bake folder, by name, as bytes.
fn maps(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut files: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| matches!(p.extension().and_then(|e| e.to_str()), Some("exr" | "png")))
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no maps in {}", dir.display());
    files
}

fn manifest(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap()
}

/// The bake's self-estimated relative RMSE, from its manifest.
fn estimate(dir: &Path) -> f64 {
    manifest(dir)["bake"]["estimated_relative_rmse"]
        .as_f64()
        .unwrap()
}

/// `a / b` within `range`; `what` names the two on failure.
fn assert_ratio(a: f64, b: f64, range: std::ops::RangeInclusive<f64>, what: &str) {
    let ratio = a / b;
    assert!(
        range.contains(&ratio),
        "{what}: {a} against {b}, ratio {ratio} outside {range:?}"
    );
}

/// One shard of one is the plain bake: the same directions, burn-in and sums, so the same
/// maps bit for bit. On a scene with a direct pass (a small emitter) and directional maps,
/// so every array a shard carries goes through the file.
#[test]
fn one_shard_of_one_is_the_plain_bake_bit_for_bit() {
    let dir = common::temp_dir("shard_whole");
    let scene = dir.path().join("small_emitter.gltf");
    library::small_emitter(16).write_gltf(&scene).unwrap();
    let args = [
        "--directions",
        "24",
        "--bundle-res",
        "64",
        "--directional",
        "sh-l1",
    ];
    let plain = dir.path().join("plain");
    bake(&scene, &plain, &args);
    let shard = dir.path().join("shard");
    let mut sharded = args.to_vec();
    sharded.extend_from_slice(&["--shard", "0/1"]);
    let text = bake(&scene, &shard, &sharded);
    assert!(text.contains("baked shard 0/1"), "{text}");
    let whole = dir.path().join("whole");
    merged(&[&shard], &whole, &[]);
    assert_eq!(maps(&plain), maps(&whole));
    assert!(maps(&whole)
        .iter()
        .any(|(name, _)| name.ends_with(".sh.exr")));
    let (a, b) = (manifest(&plain), manifest(&whole));
    for key in [
        "estimated_relative_rmse",
        "burn_in_directions",
        "directions",
        "fragments",
    ] {
        assert_eq!(a["bake"][key], b["bake"][key], "{key}");
    }
    assert!(a["bake"]["direct_pass"]["light_samples"].as_u64().unwrap() > 0);
}

/// Four shards run as concurrent processes, merged in two orders, and as a merge of two
/// merges: the same maps bit for bit. A closed furnace (albedo 0.5, E/π = 2) has no noise to
/// speak of: its error is the bias of bounces still arriving, which each shard has as a bake
/// of its own length has it (its burn-in, its lookups' window growing with its own
/// directions). So the merge of four shards of 128 is within [0.5, 2] of one bake of 128
/// against the analytic answer, and its self-estimate, which weighs the shards' biases,
/// within [0.5, 2] of its measured error.
#[test]
fn shards_merge_bit_identically_in_any_order_and_grouping() {
    let dir = common::temp_dir("shard_orders");
    let scene = furnace(dir.path());
    let args = ["--directions", "512", "--bundle-res", "64"];
    let shards = bake_shards(&scene, dir.path(), 4, &args);
    let [s0, s1, s2, s3] = [&shards[0], &shards[1], &shards[2], &shards[3]].map(PathBuf::as_path);
    let (forward, backward) = (dir.path().join("forward"), dir.path().join("backward"));
    merged(&[s0, s1, s2, s3], &forward, &[]);
    merged(&[s3, s1, s0, s2], &backward, &["--keep-shards"]);
    assert_eq!(maps(&forward), maps(&backward));
    // Halves that miss shards say so, and kept records merge again into the whole.
    let (low, high) = (dir.path().join("low"), dir.path().join("high"));
    let text = merged(&[s1, s0], &low, &["--allow-missing", "--keep-shards"]);
    assert!(text.contains("merged without 2 of 4 shards"), "{text}");
    assert_eq!(
        manifest(&low)["bake"]["shards"]["missing"],
        serde_json::json!([2, 3])
    );
    merged(&[s2, s3], &high, &["--allow-missing", "--keep-shards"]);
    let of_merges = dir.path().join("of_merges");
    merged(&[&high, &low], &of_merges, &[]);
    assert_eq!(maps(&forward), maps(&of_merges));
    let m = manifest(&of_merges);
    assert_eq!(
        m["bake"]["shards"]["merged"],
        serde_json::json!([0, 1, 2, 3])
    );
    assert_eq!(m["bake"]["directions"], 512);

    let shard_long = dir.path().join("shard_long");
    bake(
        &scene,
        &shard_long,
        &["--directions", "128", "--bundle-res", "64"],
    );
    let error = |dir: &Path| {
        let image = bundlebake::io::read_exr(&dir.join("furnace.exr")).unwrap();
        common::Comparison::constant(std::slice::from_ref(&image), 2.0).relative_rmse()
    };
    let (sharded, one, estimate) = (error(&forward), error(&shard_long), estimate(&forward));
    eprintln!("furnace 0.5: 4 shards of 128 merged {sharded:.2e} (estimate {estimate:.2e}); one bake of 128 {one:.2e}");
    assert_ratio(
        sharded,
        one,
        0.5..=2.0,
        "merged against one bake of a shard's length",
    );
    assert_ratio(estimate, sharded, 0.5..=2.0, "estimate against measured");
}

/// Where noise is the error, shards add up to the whole: the Cornell box at 64² bundles (its
/// 256² map gets few fragments a texel), two shards of 256 merged against one bake of 512,
/// both against a bake of 2048 directions with another seed (its own noise taken out in
/// quadrature). Each shard runs its own burn-in, so the merge accumulates fewer directions:
/// its error within [0.8, 1.3] of the whole bake's, and its self-estimate within
/// [0.67, 1.5] of its own error.
#[test]
fn merged_shards_are_as_accurate_as_one_bake_where_noise_is_the_error() {
    let dir = common::temp_dir("shard_noise");
    let scene = dir.path().join("cornell_box.gltf");
    library::cornell_box().write_gltf(&scene).unwrap();
    let args = ["--bundle-res", "64", "--directions", "512"];
    let reference = dir.path().join("reference");
    bake(
        &scene,
        &reference,
        &["--bundle-res", "64", "--directions", "2048", "--seed", "9"],
    );
    let whole = dir.path().join("whole");
    bake(&scene, &whole, &args);
    let shards = bake_shards(&scene, dir.path(), 2, &args);
    let sharded = dir.path().join("sharded");
    merged(&[&shards[1], &shards[0]], &sharded, &[]);
    let read = |dir: &Path| bundlebake::io::read_exr(&dir.join("cornell.exr")).unwrap();
    // The reference's own error, noise of its bundles and of its light samples (another seed).
    let reference_noise = manifest(&reference)["bake"]["estimated_relative_rmse"]
        .as_f64()
        .unwrap();
    let error = |dir: &Path| {
        let actual = [read(dir)];
        let e = common::Comparison::reference(&actual, &[read(&reference)]).relative_rmse();
        (e * e - reference_noise * reference_noise).max(0.0).sqrt()
    };
    let (e_whole, e_sharded, estimate) = (error(&whole), error(&sharded), estimate(&sharded));
    eprintln!("Cornell box at 64², 512 directions (reference noise {reference_noise:.4}): one bake {e_whole:.4}, two shards merged {e_sharded:.4} (estimate {estimate:.4})");
    assert_ratio(e_sharded, e_whole, 0.8..=1.3, "merged against one bake");
    assert_ratio(estimate, e_sharded, 0.67..=1.5, "estimate against measured");
}

/// Shards of other bakes (another seed, another scene), a shard given twice, a missing one
/// and a truncated file are refused by name, and the merge writes nothing.
#[test]
fn a_merge_refuses_strangers_twins_gaps_and_damage_and_writes_nothing() {
    let dir = common::temp_dir("shard_refusals");
    let scene = furnace(dir.path());
    let other_scene = dir.path().join("other.gltf");
    library::furnace(0.6, 1.0, 16)
        .write_gltf(&other_scene)
        .unwrap();
    let args = [
        "--directions",
        "16",
        "--bundle-res",
        "32",
        "--lookup-bias-probe",
        "off",
    ];
    let shards = bake_shards(&scene, dir.path(), 2, &args);
    let (s0, s1) = (shards[0].as_path(), shards[1].as_path());
    let reseeded = dir.path().join("reseeded");
    bake(
        &scene,
        &reseeded,
        &[&args[..], &["--seed", "7", "--shard", "1/2"]].concat(),
    );
    let stranger = dir.path().join("stranger");
    bake(
        &other_scene,
        &stranger,
        &[&args[..], &["--shard", "1/2"]].concat(),
    );
    let truncated = dir.path().join("truncated");
    std::fs::create_dir(&truncated).unwrap();
    let bytes = std::fs::read(s1.join("shards.bin")).unwrap();
    std::fs::write(truncated.join("shards.bin"), &bytes[..bytes.len() - 100]).unwrap();
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();

    let cases: [(&[&Path], &[&str], &[&str]); 6] = [
        (
            &[s0, &reseeded],
            &[],
            &["shard 1/2", "reseeded", "settings differs"],
        ),
        (&[s0, &stranger], &[], &["shard 1/2", "stranger", "scene"]),
        (&[s0, s0], &[], &["shard 0/2 is given twice"]),
        (
            &[s0],
            &[],
            &["1 of 2 shards missing: 1/2", "--allow-missing"],
        ),
        (&[s0, &truncated], &[], &["truncated", "ends early"]),
        (&[s0, &empty], &[], &["empty", "no readable shards.bin"]),
    ];
    let merge_args = |inputs: &[&Path], out: &Path, more: &[&str]| -> Vec<String> {
        let mut all = vec!["merge".to_string()];
        all.extend(inputs.iter().map(|p| s(p).to_string()));
        all.extend(["-o".to_string(), s(out).to_string()]);
        all.extend(more.iter().map(|m| m.to_string()));
        all
    };
    let refused = |args: Vec<String>, words: &[&str], out: &Path| {
        assert_refused(
            &args.iter().map(String::as_str).collect::<Vec<_>>(),
            words,
            out,
        )
    };
    for (k, (inputs, more, words)) in cases.iter().enumerate() {
        let out = dir.path().join(format!("out{k}"));
        refused(merge_args(inputs, &out, more), words, &out);
    }
    // The scene changed since the shards were baked: named, with the way out.
    std::fs::copy(&other_scene, &scene).unwrap();
    let out = dir.path().join("changed");
    let words = ["is not the scene the shards were baked from", "--scene"];
    refused(merge_args(&[s0, s1], &out, &[]), &words, &out);
    // Too many shards for the directions, before any work.
    let args = [
        "bake",
        s(&scene),
        "-o",
        s(&out),
        "--directions",
        "6",
        "--shard",
        "0/4",
    ];
    assert_refused(&args, &["4 shards need at least 8 directions"], &out);
}

/// `--devices`: one shard per device, side by side in one process and merged in memory,
/// gives the maps a merge of the same shards' files gives, bit for bit (here the one
/// lavapipe device, named twice, takes both shards). Devices that are not there are named.
#[test]
fn several_devices_bake_what_a_merge_of_their_shards_gives() {
    let dir = common::temp_dir("shard_devices");
    let scene = furnace(dir.path());
    let args = ["--directions", "64", "--bundle-res", "32"];
    let shards = bake_shards(&scene, dir.path(), 2, &args);
    let from_files = dir.path().join("from_files");
    merged(&[&shards[0], &shards[1]], &from_files, &[]);
    let in_memory = dir.path().join("in_memory");
    let text = bake(
        &scene,
        &in_memory,
        &[&args[..], &["--devices", "0,0"]].concat(),
    );
    assert_eq!(text.matches("device for shard").count(), 2, "{text}");
    assert_eq!(maps(&from_files), maps(&in_memory));
    let m = manifest(&in_memory);
    assert_eq!(m["bake"]["shards"]["merged"], serde_json::json!([0, 1]));
    assert_eq!(m["bake"]["directions"], 64);

    let out = dir.path().join("refused");
    for (devices, words) in [
        ("7", "no usable Vulkan device 7"),
        ("0,,0", "--devices '0,,0'"),
    ] {
        let args = [
            "bake",
            s(&scene),
            "-o",
            s(&out),
            "--directions",
            "8",
            "--devices",
            devices,
        ];
        assert_refused(&args, &[words], &out);
    }
    let args = [
        "bake",
        s(&scene),
        "-o",
        s(&out),
        "--devices",
        "all",
        "--shard",
        "0/2",
    ];
    assert_refused(&args, &["cannot be used with"], &out);
}
