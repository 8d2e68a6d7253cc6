//! The job definitions in `deploy/` (a Kubernetes Indexed Job and a Slurm job array, each
//! with its merge) are checked without a cluster: the manifests parse and agree with each
//! other (shard count, index variable, the merge's shard folders), the shell scripts parse,
//! and every `bundlebake` command they run is one the command line takes (it fails on the
//! missing scene or shard folder it is given here, not on its arguments).

mod common;

use std::path::{Path, PathBuf};

use yaml_rust2::{Yaml, YamlLoader};

fn deploy(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("deploy")
        .join(path)
}

fn yaml(path: &str) -> Yaml {
    let text = std::fs::read_to_string(deploy(path)).unwrap();
    let mut docs = YamlLoader::load_from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"));
    assert_eq!(docs.len(), 1, "{path}: one document");
    docs.remove(0)
}

/// The `sh -c` script of a Job's only container.
fn container_script(job: &Yaml, path: &str) -> String {
    assert_eq!(job["apiVersion"].as_str(), Some("batch/v1"), "{path}");
    assert_eq!(job["kind"].as_str(), Some("Job"), "{path}");
    let container = &job["spec"]["template"]["spec"]["containers"][0];
    let command: Vec<&str> = container["command"]
        .as_vec()
        .unwrap()
        .iter()
        .map(|c| c.as_str().unwrap())
        .collect();
    assert_eq!(command, ["/bin/sh", "-c"], "{path}");
    container["args"][0].as_str().unwrap().to_string()
}

/// `script` with its variables given values (`vars`), split into words as `sh` would
/// split these plain scripts (no quoting inside a word), from `bundlebake` on.
fn bundlebake_words(script: &str, vars: &[(&str, &str)]) -> Vec<String> {
    let mut text = script.to_string();
    for (name, value) in vars {
        text = text
            .replace(&format!("${{{name}}}"), value)
            .replace(&format!("${name}"), value);
    }
    let words: Vec<String> = text
        .split_whitespace()
        .map(|w| w.trim_matches('"').to_string())
        .collect();
    let start = words
        .iter()
        .position(|w| w == "bundlebake")
        .expect("a bundlebake command");
    words[start + 1..].to_vec()
}

/// Runs `bundlebake words`: it must get past argument parsing (clap's usage errors exit
/// with 2) and fail on the missing input named in `missing`.
fn check_command(words: &[String], missing: &str) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_bundlebake"))
        .args(words)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{words:?}: {text}");
    assert!(
        text.contains(missing),
        "{words:?} failed, but not on '{missing}': {text}"
    );
}

#[test]
fn the_kubernetes_indexed_job_and_its_merge_agree_and_run_real_commands() {
    let bake = yaml("kubernetes/bake-shards.yaml");
    let spec = &bake["spec"];
    assert_eq!(spec["completionMode"].as_str(), Some("Indexed"));
    let shards = spec["completions"].as_i64().unwrap();
    assert_eq!(spec["parallelism"].as_i64(), Some(shards));
    let container = &spec["template"]["spec"]["containers"][0];
    let env = container["env"].as_vec().unwrap();
    let declared = env
        .iter()
        .find(|e| e["name"].as_str() == Some("SHARDS"))
        .unwrap();
    assert_eq!(
        declared["value"].as_str(),
        Some(shards.to_string().as_str())
    );
    let script = container_script(&bake, "bake-shards.yaml");
    assert!(
        script.contains("--shard $JOB_COMPLETION_INDEX/$SHARDS"),
        "{script}"
    );

    let dir = common::temp_dir("deploy_k8s");
    let work = dir.path().to_str().unwrap();
    let scene_dir = format!("{work}/scene");
    let words = bundlebake_words(
        &script.replace("/work", work),
        &[
            ("JOB_COMPLETION_INDEX", "1"),
            ("SHARDS", &shards.to_string()),
        ],
    );
    assert_eq!(words[0], "bake");
    check_command(&words, &scene_dir);

    let merge = yaml("kubernetes/merge.yaml");
    let script = container_script(&merge, "merge.yaml");
    let words = bundlebake_words(&script.replace("/work", work), &[]);
    assert_eq!(words[0], "merge");
    let folders: Vec<String> = (0..shards).map(|i| format!("{work}/shards/{i}")).collect();
    assert_eq!(
        words[1..=shards as usize],
        folders[..],
        "the merge takes every shard's folder"
    );
    check_command(&words, &format!("{work}/shards/0"));
}

#[test]
fn the_slurm_array_and_its_dependent_merge_parse_and_run_real_commands() {
    for script in [
        "slurm/bake-shards.sbatch",
        "slurm/merge.sbatch",
        "slurm/submit.sh",
    ] {
        let status = std::process::Command::new("bash")
            .arg("-n")
            .arg(deploy(script))
            .status()
            .unwrap();
        assert!(status.success(), "bash -n {script}");
    }
    let bake = std::fs::read_to_string(deploy("slurm/bake-shards.sbatch")).unwrap();
    assert!(bake.contains("#SBATCH --array=0-3") && bake.contains("SHARDS=${SHARDS:-4}"));
    let submit = std::fs::read_to_string(deploy("slurm/submit.sh")).unwrap();
    assert!(
        submit.contains("--dependency=afterok:\"$array\" merge.sbatch"),
        "{submit}"
    );
    assert!(submit.contains("--array=0-$((SHARDS - 1))"), "{submit}");

    let dir = common::temp_dir("deploy_slurm");
    let work = dir.path().to_str().unwrap();
    let scene = format!("{work}/level.gltf");
    let vars = [
        ("SLURM_ARRAY_TASK_ID", "2"),
        ("SHARDS", "4"),
        ("SCENE", scene.as_str()),
        ("WORK", work),
    ];
    let line = bake.lines().find(|l| l.starts_with("bundlebake ")).unwrap();
    let words = bundlebake_words(line, &vars);
    assert!(
        words.windows(2).any(|w| w == ["--shard", "2/4"]),
        "{words:?}"
    );
    check_command(&words, &scene);

    let merge = std::fs::read_to_string(deploy("slurm/merge.sbatch")).unwrap();
    let line = merge
        .lines()
        .find(|l| l.starts_with("bundlebake "))
        .unwrap();
    // What `seq -f "$WORK/shards/%g" 0 3` prints.
    let folders: Vec<String> = (0..4).map(|i| format!("{work}/shards/{i}")).collect();
    let line = line.replace(
        r#"$(seq -f "$WORK/shards/%g" 0 $((SHARDS - 1)))"#,
        &folders.join(" "),
    );
    let words = bundlebake_words(&line, &vars);
    assert_eq!(words[0], "merge");
    assert_eq!(words[1..5], folders[..]);
    check_command(&words, &folders[0]);
}
