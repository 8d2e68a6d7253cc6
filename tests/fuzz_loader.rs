//! Fuzzing the loader (issue 12, item 5): the bundled scenes, as `.gltf` with a data URI,
//! as `.gltf` + `.bin` and as `.glb`, with their JSON fields and binary bytes mutated, each
//! loaded by [`bundlebake::scene::load`] and, when it loads, written out by the baked-glTF
//! builder. Every case must either succeed or fail with an error naming the file; a panic
//! is caught and turned into a failure, with the input kept under
//! `target/test-output/fuzz/` for reproduction (`BUNDLEBAKE_FUZZ_CASE=<n>` reruns one case).
//! The input being tried is written there before loading, so an abort or a stack overflow,
//! which no `catch_unwind` can catch, leaves it behind too.
//!
//! The generator is a small hand-rolled one with a seeded SplitMix64 rather than proptest or
//! arbitrary: mutations of a JSON tree need structure-aware moves (a node's children, an
//! index out of range) that those crates would take as much code to express, shrinking is
//! of little use when the saved input is a few kilobytes of readable JSON, and on a 2-core
//! CI machine another dependency tree to compile costs more than the test runs. Case `n`
//! draws from its own seed, so any case is reproduced alone.
//!
//! Measured (`cargo test --release`, 2 cores shared with other builds): 10,000 cases in
//! 13.3 s (26.6 s to 38 s while other builds ran), about 3,150 loading and 6,850 refused with a named error, the slowest
//! case 0.04–0.2 s; the report printed at the end gives the figures of each run. Before the
//! fixes that came with it, the first 3,000 cases found 8 panics inside gltf-json's own
//! validation (POSITION naming an accessor that does not exist), and the 10,000 one more
//! (indices above u32 truncated by gltf-json, so the loader read mesh 0 while the baked
//! glTF's JSON said 4294967296) and 11 errors that named no file; the dev profile (overflow
//! checks on) then found 8 underflows in the reader on accessors of count 0. Dev profile,
//! quiet machine: 10,000 cases in 7.1 s.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use bundlebake::scene::gltf::baked::{baked_gltf, baked_lightmaps};
use bundlebake::scene::{load, LoadOptions, UvMode};
use serde_json::{json, Value};

const SEED: u64 = 0x6275_6e64_6c65_0012;
const CASES: u64 = 10_000;
/// One case taking longer than this is reported as a hang (the slowest take milliseconds).
const SLOW: Duration = Duration::from_secs(20);

/// SplitMix64: tiny, fast, and the same sequence everywhere.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
    fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }
}

/// A seed input: the scene's JSON and its one buffer's bytes.
struct Seed {
    name: String,
    doc: Value,
    bin: Vec<u8>,
}

fn seeds() -> Vec<Seed> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let mut names: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "gltf"))
        .collect();
    names.sort();
    names
        .iter()
        .map(|p| {
            let doc: Value = serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap();
            let uri = doc["buffers"][0]["uri"].as_str().unwrap();
            let b64 = uri.split_once(";base64,").unwrap().1;
            Seed {
                name: p.file_stem().unwrap().to_string_lossy().into_owned(),
                bin: base64::decode(b64).unwrap(),
                doc,
            }
        })
        .collect()
}

/// Every path to a value in `v` (object keys and array indices), `v` itself first.
fn paths(v: &Value, at: String, out: &mut Vec<String>) {
    out.push(at.clone());
    match v {
        Value::Object(m) => m
            .iter()
            .for_each(|(k, c)| paths(c, format!("{at}/{k}"), out)),
        Value::Array(a) => a
            .iter()
            .enumerate()
            .for_each(|(i, c)| paths(c, format!("{at}/{i}"), out)),
        _ => {}
    }
}

/// Numbers that break assumptions: negative, zero, fractional, huge, just past a count.
fn odd_number(rng: &mut Rng, was: &Value) -> Value {
    let n = was.as_f64().unwrap_or(0.0);
    match rng.below(12) {
        0 => json!(-1),
        1 => json!(0),
        2 => json!(n + 1.0),
        3 => json!(n * 2.0 + 1.0),
        4 => json!(0.5),
        5 => json!(4294967296u64),
        6 => json!(2147483647),
        7 => json!(1e30),
        8 => json!(-1e30),
        9 => json!(u64::MAX),
        10 => json!(n - 1.0),
        _ => json!(rng.below(70000)),
    }
}

/// A value of another type than `was`.
fn other_type(rng: &mut Rng, was: &Value) -> Value {
    let options = [
        json!(null),
        json!(true),
        json!("x"),
        json!([]),
        json!({}),
        json!([0, 0]),
        json!(7),
    ];
    let v = rng.pick(&options).clone();
    if &v == was {
        json!("VEC3")
    } else {
        v
    }
}

/// One structure-aware change to the document.
fn mutate_json(rng: &mut Rng, doc: &mut Value) {
    let mut all = Vec::new();
    paths(doc, String::new(), &mut all);
    let at = rng.pick(&all[1..]).clone();
    match rng.below(9) {
        0..=2 => {
            let was = doc.pointer(&at).unwrap().clone();
            *doc.pointer_mut(&at).unwrap() = if was.is_number() {
                odd_number(rng, &was)
            } else {
                other_type(rng, &was)
            };
        }
        3 => {
            let (parent, key) = at.rsplit_once('/').unwrap();
            match doc.pointer_mut(parent).unwrap() {
                Value::Object(m) => drop(m.remove(key)),
                Value::Array(a) => drop(a.remove(key.parse::<usize>().unwrap())),
                _ => {}
            }
        }
        4 => {
            // Duplicate an array element (a node twice, an accessor twice, …).
            if let Some(Value::Array(a)) = doc.pointer_mut(&at).filter(|v| v.is_array()) {
                if let Some(first) = a.first().cloned() {
                    a.push(first);
                }
            }
        }
        5 => make_cycle_or_second_parent(rng, doc),
        6 => {
            let keys = [
                "type",
                "version",
                "uri",
                "mimeType",
                "alphaMode",
                "name",
                "minVersion",
            ];
            let key = *rng.pick(&keys);
            let values = [
                json!("VEC3"),
                json!("MAT4"),
                json!("1.0"),
                json!("3.0"),
                json!("../x.bin"),
                json!("/etc/hostname"),
                json!("%ff"),
                json!("data:,"),
                json!(""),
                json!("MASK"),
            ];
            if let Some(Value::Object(m)) = doc.pointer_mut(&at) {
                m.insert(key.into(), rng.pick(&values).clone());
            }
        }
        7 => {
            // An index-like key pointed somewhere valid but wrong.
            let keys = [
                "mesh",
                "material",
                "indices",
                "bufferView",
                "buffer",
                "byteStride",
                "byteOffset",
                "count",
                "componentType",
                "mode",
                "source",
                "sampler",
                "camera",
            ];
            let key = *rng.pick(&keys);
            let n = rng.below(12);
            if let Some(Value::Object(m)) = doc.pointer_mut(&at) {
                let v = [
                    json!(n),
                    json!(5126),
                    json!(5125),
                    json!(5121),
                    json!(4),
                    json!(3),
                ][rng.below(6)]
                .clone();
                m.insert(key.into(), v);
            }
        }
        _ => {
            let extras = [
                json!({"lightmap_res": 0}),
                json!({"lightmap_res": 1e9}),
                json!({"lightmap": 3}),
                json!({"lightmap": false}),
                json!({"tessellation": {"mode": "pn"}}),
                json!("x"),
            ];
            if let Some(Value::Object(m)) = doc.pointer_mut(&at) {
                m.insert(
                    "extras".into(),
                    json!({"bundlebake": rng.pick(&extras).clone()}),
                );
            }
        }
    }
}

/// A node made its own child, a parent's child, or a second node's child.
fn make_cycle_or_second_parent(rng: &mut Rng, doc: &mut Value) {
    let n = doc["nodes"].as_array().map_or(0, Vec::len);
    if n == 0 {
        return;
    }
    let (a, b) = (rng.below(n), rng.below(n));
    for (p, c) in [(a, b), (b, a)].into_iter().take(1 + rng.below(2)) {
        let node = &mut doc["nodes"][p];
        if !node.is_object() {
            continue; // an earlier mutation made it something else
        }
        if !node["children"].is_array() {
            node["children"] = json!([]);
        }
        node["children"].as_array_mut().unwrap().push(json!(c));
    }
}

/// One change to the binary bytes: special floats, random bytes, truncation.
fn mutate_bytes(rng: &mut Rng, bin: &mut Vec<u8>) {
    if bin.is_empty() {
        return;
    }
    let at = rng.below(bin.len()) & !3;
    let specials = [
        f32::NAN,
        f32::INFINITY,
        -f32::INFINITY,
        1e30,
        -1e30,
        0.0,
        3.0,
        f32::MIN_POSITIVE,
        1e20,
    ];
    match rng.below(4) {
        0 if at + 4 <= bin.len() => {
            bin[at..at + 4].copy_from_slice(&rng.pick(&specials).to_le_bytes())
        }
        1 => bin.truncate(at),
        2 => bin[at] = rng.next() as u8,
        _ if at + 4 <= bin.len() => {
            bin[at..at + 4].copy_from_slice(&(rng.next() as u32 % 100_000).to_le_bytes())
        }
        _ => {}
    }
}

/// How a case's document is written.
#[derive(Clone, Copy, Debug)]
enum Container {
    DataUri,
    ExternalBin,
    Glb,
}

/// Writes the case into `dir`, returning the scene file's path.
fn write_case(dir: &Path, stem: &str, doc: &Value, bin: &[u8], container: Container) -> PathBuf {
    let mut doc = doc.clone();
    let set_uri = |doc: &mut Value, uri: Option<String>| {
        if let Some(Value::Object(b)) = doc.pointer_mut("/buffers/0") {
            match uri {
                Some(u) => drop(b.insert("uri".into(), json!(u))),
                None => drop(b.remove("uri")),
            }
        }
    };
    match container {
        Container::DataUri => {
            set_uri(
                &mut doc,
                Some(format!(
                    "data:application/octet-stream;base64,{}",
                    base64::encode(bin)
                )),
            );
            let path = dir.join(format!("{stem}.gltf"));
            std::fs::write(&path, serde_json::to_vec_pretty(&doc).unwrap()).unwrap();
            path
        }
        Container::ExternalBin => {
            set_uri(&mut doc, Some(format!("{stem}.bin")));
            std::fs::write(dir.join(format!("{stem}.bin")), bin).unwrap();
            let path = dir.join(format!("{stem}.gltf"));
            std::fs::write(&path, serde_json::to_vec_pretty(&doc).unwrap()).unwrap();
            path
        }
        Container::Glb => {
            set_uri(&mut doc, None);
            let path = dir.join(format!("{stem}.glb"));
            std::fs::write(&path, glb(&serde_json::to_vec(&doc).unwrap(), bin)).unwrap();
            path
        }
    }
}

/// A binary glTF: header, JSON chunk, BIN chunk (each padded to 4 bytes).
fn glb(json: &[u8], bin: &[u8]) -> Vec<u8> {
    let pad = |mut v: Vec<u8>, with: u8| {
        while v.len() % 4 != 0 {
            v.push(with);
        }
        v
    };
    let (json, bin) = (pad(json.to_vec(), b' '), pad(bin.to_vec(), 0));
    let total = 12 + 8 + json.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend(b"glTF");
    out.extend(2u32.to_le_bytes());
    out.extend((total as u32).to_le_bytes());
    out.extend((json.len() as u32).to_le_bytes());
    out.extend(b"JSON");
    out.extend(&json);
    out.extend((bin.len() as u32).to_le_bytes());
    out.extend(b"BIN\0");
    out.extend(&bin);
    out
}

/// Outcome counts, and what went wrong.
#[derive(Default)]
struct Report {
    loaded: usize,
    refused: usize,
    failures: Vec<String>,
    slowest: (Duration, u64),
}

/// Runs case `n` in `work` (a folder below target/test-output, kept on failure).
fn run_case(n: u64, seeds: &[Seed], work: &Path, report: &mut Report) {
    let mut rng = Rng(SEED ^ n.wrapping_mul(0x2545_f491_4f6c_dd1d));
    let seed = rng.pick(seeds);
    let (mut doc, mut bin) = (seed.doc.clone(), seed.bin.clone());
    for _ in 0..1 + rng.below(3) {
        if rng.below(4) == 0 {
            mutate_bytes(&mut rng, &mut bin);
        } else {
            mutate_json(&mut rng, &mut doc);
        }
    }
    let container = *rng.pick(&[Container::DataUri, Container::ExternalBin, Container::Glb]);
    let stem = format!("case{n}_{}", seed.name);
    let _ = std::fs::remove_dir_all(work);
    std::fs::create_dir_all(work).unwrap();
    let path = write_case(work, &stem, &doc, &bin, container);
    let start = Instant::now();
    let options = LoadOptions {
        uv: *rng.pick(&[UvMode::Auto, UvMode::Auto, UvMode::Keep, UvMode::Regenerate]),
        ..LoadOptions::default()
    };
    let outcome = catch_unwind(AssertUnwindSafe(|| {
        baked_lightmaps(&path)?;
        load(&path, &options).and_then(|scene| baked_gltf(&scene, "baked", false).map(|_| ()))
    }));
    let took = start.elapsed();
    report.slowest = report.slowest.max((took, n));
    let problem = match outcome {
        Ok(Ok(())) => {
            report.loaded += 1;
            None
        }
        Ok(Err(e)) => {
            report.refused += 1;
            let message = format!("{e:#}");
            (!message.contains(&stem)).then(|| format!("error names no file: {message}"))
        }
        Err(_) => Some("panicked".to_string()),
    };
    let problem = problem.or_else(|| (took > SLOW).then(|| format!("took {took:?}")));
    if let Some(p) = problem {
        let keep = work.with_file_name(format!("failed-{n}"));
        let _ = std::fs::remove_dir_all(&keep);
        std::fs::rename(work, &keep).unwrap();
        report.failures.push(format!(
            "case {n} ({:?} of {}): {p} — input in {}",
            container,
            seed.name,
            keep.display()
        ));
    }
}

#[test]
fn mutated_scenes_load_or_fail_with_a_named_error() {
    let seeds = seeds();
    let out = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/test-output/fuzz");
    std::fs::create_dir_all(&out).unwrap();
    let cases: Vec<u64> = match std::env::var("BUNDLEBAKE_FUZZ_CASE") {
        Ok(n) => vec![n.parse().expect("BUNDLEBAKE_FUZZ_CASE is a case number")],
        Err(_) => (0..CASES).collect(),
    };
    let mut report = Report::default();
    let start = Instant::now();
    for &n in &cases {
        run_case(n, &seeds, &out.join("current"), &mut report);
    }
    let _ = std::fs::remove_dir_all(out.join("current"));
    eprintln!(
        "{} cases in {:.1} s: {} loaded, {} refused with a named error, {} failed; slowest case {} ({:?})",
        cases.len(),
        start.elapsed().as_secs_f64(),
        report.loaded,
        report.refused,
        report.failures.len(),
        report.slowest.1,
        report.slowest.0
    );
    assert!(report.failures.is_empty(), "{}", report.failures.join("\n"));
}
