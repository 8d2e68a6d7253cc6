//! All or nothing in OUT, through the command line: a bake leaves OUT holding exactly its
//! complete set plus files that are not ours, or byte-for-byte as it was (a failed swap,
//! a bake that accumulated nothing, SIGINT/SIGTERM), with no staging folder left beside it;
//! light-map file names are unique (ignoring case) and bounded, and the manifest lists
//! exactly the files in OUT.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use bundlebake::scene::builder::{MaterialDesc, MeshDesc, NodeDesc, SceneBuilder};

fn bundlebake_cmd(scene: &Path, out: &Path, directions: u32, more: &[&str]) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_bundlebake"));
    cmd.args(["bake", scene.to_str().unwrap(), "-o", out.to_str().unwrap()])
        .args([
            "--directions",
            &directions.to_string(),
            "--bundle-res",
            "64",
        ])
        .args(["--lightmap-res", "16"])
        .args(more)
        .env("BUNDLEBAKE_VALIDATION", "1");
    cmd
}

fn bake(scene: &Path, out: &Path, directions: u32, more: &[&str]) -> (bool, String) {
    let out = bundlebake_cmd(scene, out, directions, more)
        .output()
        .expect("running bundlebake");
    let text =
        String::from_utf8_lossy(&out.stderr).into_owned() + &String::from_utf8_lossy(&out.stdout);
    assert!(!text.contains("panicked"), "panic:\n{text}");
    (out.status.success(), text)
}

/// Unit quads in a row under a white sky, one node (and light map) per name.
fn scene_of(dir: &Path, file: &str, names: &[&str]) -> PathBuf {
    let mut s = SceneBuilder::new();
    s.environment([1.0, 1.0, 1.0]);
    let m = s.material(MaterialDesc::diffuse("grey", [0.5; 3]));
    for (i, name) in names.iter().enumerate() {
        let x = 1.5 * i as f32;
        let p = [
            [x, 0.0, 0.0],
            [x, 0.0, -1.0],
            [x + 1.0, 0.0, -1.0],
            [x + 1.0, 0.0, 0.0],
        ];
        let mesh = s.mesh(MeshDesc {
            name: format!("quad{i}"),
            positions: p.to_vec(),
            normals: None,
            uv0: None,
            uv1: Some(vec![[0.1, 0.1], [0.9, 0.1], [0.9, 0.9], [0.1, 0.9]]),
            indices: vec![0, 1, 2, 0, 2, 3],
            material: m,
        });
        s.node(NodeDesc::new(*name, Some(mesh)));
    }
    std::fs::create_dir_all(dir).unwrap();
    let path = dir.join(file);
    s.write_gltf(&path).unwrap();
    path
}

/// Every entry of `dir`: files with their bytes, folders (and their files) by name.
fn snapshot(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut all = BTreeMap::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let entry = entry.unwrap();
        let name = entry.file_name().to_string_lossy().into_owned();
        if entry.file_type().unwrap().is_dir() {
            for (inner, bytes) in snapshot(&entry.path()) {
                all.insert(format!("{name}/{inner}"), bytes);
            }
            all.insert(format!("{name}/"), Vec::new());
        } else {
            all.insert(name, std::fs::read(entry.path()).unwrap());
        }
    }
    all
}

fn names_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn manifest(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap()
}

fn manifest_files(out: &Path) -> Vec<String> {
    let mut files: Vec<String> = manifest(out)["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_str().unwrap().to_string())
        .collect();
    files.sort();
    files
}

fn map_names(out: &Path) -> Vec<String> {
    let m = manifest(out);
    m["lightmaps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l["name"].as_str().unwrap().to_string())
        .collect()
}

/// Issue 12: nodes `a`, `a`, `a_2` gave maps a, a_2, a_2 — one overwrote the other, exit 0,
/// the manifest listed `a_2` twice. A generated suffix must not take a real name, and names
/// that differ only in case are one file on macOS and Windows.
#[test]
fn colliding_names_give_distinct_files_and_an_exact_manifest() {
    let tmp = common::temp_dir("out-collide");
    let names = ["a", "a", "a_2", "Floor", "floor"];
    let scene = scene_of(&tmp.path().join("scenes"), "rows.gltf", &names);
    let out = tmp.path().join("out");
    let (ok, text) = bake(&scene, &out, 8, &[]);
    assert!(ok, "{text}");
    assert_eq!(map_names(&out), ["a", "a_3", "a_2", "Floor", "floor_2"]);
    assert!(text.contains("written as 'a_3'"), "not reported:\n{text}");
    assert_eq!(manifest(&out)["lightmaps"][1]["wanted_name"], "a");
    assert_eq!(manifest_files(&out), names_in(&out));
    assert_eq!(
        names_in(&out).len(),
        2 * names.len() + 3,
        "{:?}",
        names_in(&out)
    );
}

/// Issue 12: a node named by 300 characters wrote `floor.exr` and `floor.png`, then failed
/// with "File name too long". Stems are bounded now, so it bakes.
#[test]
fn a_300_character_node_name_bakes_into_a_bounded_stem() {
    let tmp = common::temp_dir("out-long");
    let long = "n".repeat(300);
    let scene = scene_of(&tmp.path().join("scenes"), "long.gltf", &["floor", &long]);
    let out = tmp.path().join("out");
    let (ok, text) = bake(&scene, &out, 8, &[]);
    assert!(ok, "{text}");
    let names = map_names(&out);
    assert_eq!(names[0], "floor");
    assert!(
        names[1].starts_with("nnnn") && names[1].len() <= 96,
        "{}",
        names[1]
    );
    assert_eq!(manifest_files(&out), names_in(&out));
}

/// OUT held an earlier bake (maps `old` and `shared`) and a file of the user's: afterwards
/// it holds exactly the new bake's files and the user's file, nothing of the old bake.
#[test]
fn a_new_bake_replaces_the_earlier_one_completely() {
    let tmp = common::temp_dir("out-replace");
    let scenes = tmp.path().join("scenes");
    let out = tmp.path().join("out");
    let first = scene_of(&scenes, "first.gltf", &["old", "shared"]);
    let (ok, text) = bake(&first, &out, 8, &[]);
    assert!(ok, "{text}");
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let second = scene_of(&scenes, "second.gltf", &["shared", "new"]);
    let (ok, text) = bake(&second, &out, 8, &[]);
    assert!(ok, "{text}");
    let mut expected = manifest_files(&out);
    expected.push("notes.txt".into());
    expected.sort();
    assert_eq!(names_in(&out), expected);
    assert_eq!(std::fs::read(out.join("notes.txt")).unwrap(), b"mine");
    assert_eq!(
        names_in(tmp.path()),
        ["out", "scenes"],
        "staging left beside OUT"
    );
}

/// Issue 12: a failure while writing left part of the new set mixed into the earlier bake.
/// A folder where a new file must go fails the swap after other files have moved; OUT is
/// then byte-for-byte the earlier bake.
#[test]
fn a_failure_while_moving_in_leaves_out_as_it_was() {
    let tmp = common::temp_dir("out-fail");
    let scenes = tmp.path().join("scenes");
    let out = tmp.path().join("out");
    let first = scene_of(&scenes, "first.gltf", &["old", "shared"]);
    let (ok, text) = bake(&first, &out, 8, &[]);
    assert!(ok, "{text}");
    std::fs::create_dir(out.join("new.png")).unwrap();
    std::fs::write(out.join("new.png").join("inside"), "x").unwrap();
    let before = snapshot(&out);
    let second = scene_of(&scenes, "second.gltf", &["shared", "new"]);
    let (ok, text) = bake(&second, &out, 8, &[]);
    assert!(!ok, "the bake succeeded:\n{text}");
    assert!(
        text.contains("new.png") && text.contains("as it was"),
        "{text}"
    );
    assert!(snapshot(&out) == before, "OUT changed");
    assert_eq!(
        names_in(tmp.path()),
        ["out", "scenes"],
        "staging left beside OUT"
    );
}

/// A time budget the burn-in would use up no longer ends in black maps (the Cornell
/// box at `--time-budget 20`) or in nothing: past half the budget the burn-in is cut, even an
/// asked one, so the bake writes its complete set and says it is not converged.
#[test]
fn a_budget_spent_in_the_burn_in_still_bakes_and_says_not_converged() {
    let tmp = common::temp_dir("out-short-budget");
    let scene = scene_of(&tmp.path().join("scenes"), "s.gltf", &["floor"]);
    let out = tmp.path().join("out");
    let more = [
        "--time-budget",
        "0.000001",
        "--burn-in",
        "40",
        "--direct",
        "off",
    ];
    let (ok, text) = bake(&scene, &out, 64, &more);
    assert!(ok, "the bake failed:\n{text}");
    assert!(
        text.contains("not converged: the burn-in was cut"),
        "{text}"
    );
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    let bake = &manifest["bake"];
    assert_eq!(bake["burn_in_cut"], true, "{bake}");
    assert!(bake["directions"].as_u64().unwrap() > bake["burn_in_directions"].as_u64().unwrap());
    assert!(bake["not_converged"].as_str().is_some(), "{bake}");
}

/// Waits for `path` to exist, at most `limit`.
fn wait_for(path: &Path, limit: Duration) -> bool {
    let start = Instant::now();
    while start.elapsed() < limit {
        if path.exists() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    false
}

/// What an interrupted bake is busy with when the signal comes.
#[derive(Clone, Copy)]
enum LongPart {
    /// A million directions over a plain scene.
    Directions,
    /// The direct pass: the Cornell box with 10⁵ light samples into 1024² shadow maps
    /// (hours), before any direction.
    DirectPass,
}

/// Sends `signal` to a long bake once it is baking into its staging folder; OUT (holding
/// an earlier bake) must be byte-for-byte as it was, nothing left beside it, exit non-zero.
fn interrupt_a_bake(signal: &str, part: LongPart) {
    let tmp = common::temp_dir("out-signal");
    let scenes = tmp.path().join("scenes");
    let out = tmp.path().join("out");
    let (scene, directions, more): (PathBuf, u32, &[&str]) = match part {
        LongPart::Directions => (
            scene_of(&scenes, "s.gltf", &["floor", "wall"]),
            1_000_000,
            &[],
        ),
        LongPart::DirectPass => (
            Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/cornell_box.gltf"),
            8,
            &["--light-samples", "100000", "--shadow-res", "1024"],
        ),
    };
    let (ok, text) = bake(&scene, &out, 8, &[]);
    assert!(ok, "{text}");
    let before = snapshot(&out);
    let beside = names_in(tmp.path());
    let log = tmp.path().join("log.txt");
    let mut child = bundlebake_cmd(&scene, &out, directions, more)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .unwrap();
    let staging = tmp
        .path()
        .join(format!(".out.bundlebake-staging-{}", child.id()));
    let started = wait_for(&staging, Duration::from_secs(120));
    std::thread::sleep(Duration::from_millis(500));
    let kill = Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success() && started, "the bake never started staging");
    let start = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if start.elapsed() > Duration::from_secs(120) {
            let _ = child.kill();
            panic!("the bake did not stop within 120 s of {signal}");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let text = std::fs::read_to_string(&log).unwrap();
    assert_eq!(status.code(), Some(1), "{signal}: {status:?}\n{text}");
    assert!(text.contains("interrupted"), "{text}");
    assert!(snapshot(&out) == before, "{signal} changed OUT");
    std::fs::remove_file(&log).unwrap();
    assert_eq!(names_in(tmp.path()), beside, "left beside OUT");
}

/// Issue 12: SIGINT while writing left `big.exr.tmp`, or a first map and no manifest.
#[test]
fn sigint_and_sigterm_leave_out_as_it_was() {
    interrupt_a_bake("-INT", LongPart::Directions);
    interrupt_a_bake("-TERM", LongPart::Directions);
}

/// The direct pass heeded no signal: a bake with many light samples ran its whole direct
/// pass (hours here) before the direction loop saw the flag. It now stops between batches
/// of shadow maps.
#[test]
fn sigint_during_the_direct_pass_stops_it() {
    interrupt_a_bake("-INT", LongPart::DirectPass);
}

/// Issue 12: SIGINT while the files were written left a first map and no manifest. A bake
/// of many small maps is signalled as soon as its first map appears in the staging folder;
/// whichever way the race goes, OUT must be all or nothing: the earlier bake byte for byte
/// (exit 1), or, had the swap begun, exactly the new set (exit 0). Never a mix.
#[test]
fn sigint_while_writing_is_all_or_nothing() {
    let tmp = common::temp_dir("out-signal-write");
    let scenes = tmp.path().join("scenes");
    let out = tmp.path().join("out");
    let first = scene_of(&scenes, "first.gltf", &["old"]);
    let (ok, text) = bake(&first, &out, 8, &[]);
    assert!(ok, "{text}");
    let before = snapshot(&out);
    let names: Vec<String> = (0..300).map(|i| format!("m{i}")).collect();
    let names: Vec<&str> = names.iter().map(String::as_str).collect();
    let second = scene_of(&scenes, "many.gltf", &names);
    let mut child = bundlebake_cmd(&second, &out, 4, &["--direct", "off"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let staging = tmp
        .path()
        .join(format!(".out.bundlebake-staging-{}", child.id()));
    let writing = wait_for(&staging.join("m0.exr"), Duration::from_secs(300));
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    let status = child.wait().unwrap();
    assert!(writing && kill.success(), "the bake never wrote a map");
    if status.success() {
        eprintln!("the swap had begun: the bake completed");
        assert_eq!(manifest_files(&out), names_in(&out), "a mix in OUT");
        assert!(!out.join("old.exr").exists(), "the old map survived");
    } else {
        assert_eq!(status.code(), Some(1), "{status:?}");
        assert!(snapshot(&out) == before, "SIGINT while writing changed OUT");
    }
    assert_eq!(names_in(tmp.path()), ["out", "scenes"], "left beside OUT");
}
