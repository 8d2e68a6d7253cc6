//! Malformed and odd glTF input (issue 12, item 4): each case once panicked, overflowed the
//! stack, baked nothing without a word, or said something untrue; now each loads correctly
//! or fails with a message naming what is at fault. No GPU: the loader alone.

use std::path::PathBuf;

use bundlebake::scene::{load, LoadOptions, Scene, UvMode};
use serde_json::{json, Value};

/// The Cornell box's JSON, to be edited by a case.
fn cornell() -> Value {
    serde_json::from_str(include_str!("../scenes/cornell_box.gltf")).unwrap()
}

/// Writes `doc` as `<name>.gltf` into a fresh directory and loads it with `options`.
fn load_doc(
    doc: &Value,
    name: &str,
    options: &LoadOptions,
) -> (tempfile::TempDir, anyhow::Result<Scene>) {
    let dir = tempfile::Builder::new()
        .prefix(&format!("bundlebake-malformed-{name}-"))
        .tempdir()
        .unwrap();
    let path: PathBuf = dir.path().join(format!("{name}.gltf"));
    std::fs::write(&path, serde_json::to_vec(doc).unwrap()).unwrap();
    let scene = load(&path, options);
    (dir, scene)
}

/// `doc` fails to load with a message holding every one of `words` and the file's name.
fn fails_with(doc: &Value, name: &str, words: &[&str]) {
    let (_dir, result) = load_doc(doc, name, &LoadOptions::default());
    let message = format!(
        "{:#}",
        result.err().unwrap_or_else(|| panic!("{name}: loaded"))
    );
    for w in words.iter().chain([&format!("{name}.gltf").as_str()]) {
        assert!(message.contains(w), "{name}: '{w}' not in: {message}");
    }
}

/// One triangle (no indices unless `indices` is given) with the given positions and
/// light-map UVs, in mode `mode`, all in one data-URI buffer.
fn tiny(positions: &[[f32; 3]], uv1: &[[f32; 2]], indices: Option<&[u32]>, mode: u32) -> Value {
    let mut bytes: Vec<u8> = Vec::new();
    positions
        .iter()
        .flatten()
        .for_each(|f| bytes.extend(f.to_le_bytes()));
    let uv_offset = bytes.len();
    uv1.iter()
        .flatten()
        .for_each(|f| bytes.extend(f.to_le_bytes()));
    let ix_offset = bytes.len();
    indices
        .unwrap_or(&[])
        .iter()
        .for_each(|i| bytes.extend(i.to_le_bytes()));
    let uri = format!(
        "data:application/octet-stream;base64,{}",
        base64::encode(&bytes)
    );
    let mut primitive = json!({"attributes": {"POSITION": 0, "TEXCOORD_1": 1}, "mode": mode});
    let bound = |f: fn(f32, f32) -> f32| {
        (0..3)
            .map(|k| positions.iter().map(|p| p[k]).reduce(f).unwrap())
            .collect::<Vec<f32>>()
    };
    let mut accessors = vec![
        json!({"bufferView": 0, "componentType": 5126, "count": positions.len(), "type": "VEC3",
               "min": bound(f32::min), "max": bound(f32::max)}),
        json!({"bufferView": 1, "componentType": 5126, "count": uv1.len(), "type": "VEC2"}),
    ];
    let mut views = vec![
        json!({"buffer": 0, "byteOffset": 0, "byteLength": uv_offset}),
        json!({"buffer": 0, "byteOffset": uv_offset, "byteLength": ix_offset - uv_offset}),
    ];
    if let Some(ix) = indices {
        views.push(json!({"buffer": 0, "byteOffset": ix_offset, "byteLength": 4 * ix.len()}));
        accessors.push(
            json!({"bufferView": 2, "componentType": 5125, "count": ix.len(), "type": "SCALAR"}),
        );
        primitive["indices"] = json!(2);
    }
    json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"name": "plane", "mesh": 0}],
        "meshes": [{"name": "quad", "primitives": [primitive]}],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": bytes.len(), "uri": uri}],
    })
}

const TRIANGLE: [[f32; 3]; 3] = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]];
const UVS: [[f32; 2]; 3] = [[0.1, 0.1], [0.9, 0.1], [0.1, 0.9]];

#[test]
fn node_cycles_and_second_parents_are_named_errors() {
    let mut own = cornell();
    own["nodes"][2]["children"] = json!([2]);
    fails_with(&own, "own_child", &["(node 2)", "own child"]);
    let mut pair = cornell();
    pair["nodes"][0]["children"] = json!([1]);
    pair["nodes"][1]["children"] = json!([0]);
    fails_with(
        &pair,
        "pair",
        &["'floor' (node 0)", "'ceiling' (node 1)", "cycle"],
    );
    let mut two = cornell();
    two["scenes"][0]["nodes"] = json!([0, 1]);
    two["nodes"][0]["children"] = json!([2]);
    two["nodes"][1]["children"] = json!([2]);
    fails_with(
        &two,
        "two_parents",
        &["two parents", "'floor' (node 0)", "'ceiling' (node 1)"],
    );
    let mut root = cornell();
    root["nodes"][0]["children"] = json!([1]);
    fails_with(
        &root,
        "root_child",
        &["root of the scene", "child of 'floor'"],
    );
}

#[test]
fn a_deep_hierarchy_does_not_overflow_the_stack() {
    let mut doc = tiny(&TRIANGLE, &UVS, None, 4);
    let depth = 20_000;
    let mut nodes: Vec<Value> = (0..depth).map(|i| json!({"children": [i + 1]})).collect();
    nodes.push(json!({"name": "plane", "mesh": 0}));
    doc["nodes"] = json!(nodes);
    let (_dir, scene) = load_doc(&doc, "deep", &LoadOptions::default());
    assert_eq!(scene.unwrap().instances.len(), 1);
}

#[test]
fn accessors_the_spec_forbids_are_named_before_the_readers_see_them() {
    let cases: [(&str, &str, Value, &[&str]); 6] = [
        (
            "float_indices",
            "/accessors/4/componentType",
            json!(5126),
            &["indices", "accessor 4", "SCALAR of UNSIGNED_BYTE"],
        ),
        (
            "uint_uv1_keep",
            "/accessors/3/componentType",
            json!(5125),
            &["TEXCOORD_1 is unusable", "accessor 3"],
        ),
        (
            "stride_4",
            "/bufferViews/0/byteStride",
            json!(4),
            &["POSITION", "accessor 0", "byteStride 4"],
        ),
        (
            "u8_positions",
            "/accessors/0/componentType",
            json!(5121),
            &[
                "POSITION",
                "accessor 0 is VEC3 of UNSIGNED_BYTE (5121)",
                "allows VEC3 of FLOAT",
            ],
        ),
        (
            "count_past_end",
            "/accessors/0/count",
            json!(400),
            &["POSITION", "accessor 0", "bufferView 0 has 48"],
        ),
        (
            "vec3_uv1_keep",
            // Over the normals' view, where VEC3 elements fit.
            "/accessors/3",
            json!({"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC3"}),
            &[
                "TEXCOORD_1 is unusable",
                "accessor 3 is VEC3 of FLOAT (5126)",
            ],
        ),
    ];
    for (name, pointer, value, words) in cases {
        let mut doc = cornell();
        let (parent, key) = pointer.rsplit_once('/').unwrap();
        match doc.pointer_mut(parent).unwrap() {
            Value::Array(a) => a[key.parse::<usize>().unwrap()] = value,
            object => object[key] = value,
        }
        if name.ends_with("_keep") {
            let options = LoadOptions {
                uv: UvMode::Keep,
                ..LoadOptions::default()
            };
            let (_dir, result) = load_doc(&doc, name, &options);
            let Err(e) = result else {
                panic!("{name}: --uv keep loaded it")
            };
            let message = format!("{e:#}");
            assert!(
                words.iter().all(|w| message.contains(w)),
                "{name}: {message}"
            );
            // With --uv auto the unusable UVs are replaced, with the usual warning.
            let (_dir, scene) = load_doc(&doc, name, &LoadOptions::default());
            let scene = scene.unwrap();
            let replaced = |l: &bundlebake::scene::LightmapDesc| {
                l.generated_uvs
                    .as_ref()
                    .is_some_and(|g| g.replaced_unusable)
            };
            assert!(scene.lightmaps.iter().any(replaced), "{name}: UVs replaced");
        } else {
            fails_with(&doc, name, words);
        }
    }
}

#[test]
fn scenes_that_would_bake_nothing_say_why() {
    let two = tiny(&TRIANGLE, &UVS, Some(&[0, 1]), 4);
    fails_with(&two, "two_indices", &["'quad'", "'plane'", "2 indices"]);
    let strip = tiny(&TRIANGLE[..2], &UVS[..2], None, 5);
    fails_with(&strip, "short_strip", &["2 indices", "TriangleStrip"]);
    let flat = tiny(&[[1.0, 2.0, 3.0]; 3], &UVS, None, 4);
    fails_with(
        &flat,
        "zero_area",
        &["'quad'", "every triangle has zero area"],
    );
    for (name, key, value, words) in [
        (
            "far",
            "translation",
            json!([1e30, 0.0, 0.0]),
            &["beyond"][..],
        ),
        (
            "scale_0",
            "scale",
            json!([0.0, 0.0, 0.0]),
            &["collapse every triangle"][..],
        ),
        (
            "scale_1e20",
            "scale",
            json!([1e20, 1e20, 1e20]),
            &["beyond"][..],
        ),
        (
            "scale_1e30",
            "scale",
            json!([1e30, 1e30, 1e30]),
            &["beyond"][..],
        ),
        (
            "near",
            "translation",
            json!([1e10, 0.0, 0.0]),
            &["collapse every triangle"][..],
        ),
    ] {
        let mut doc = tiny(&TRIANGLE, &UVS, None, 4);
        doc["nodes"][0][key] = value;
        let words: Vec<&str> = words.iter().copied().chain(["node 'plane'"]).collect();
        fails_with(&doc, name, &words);
    }
    // UVs outside [0, 1] are unusable: --uv auto replaces them and says so.
    let shifted: Vec<[f32; 2]> = UVS.iter().map(|[u, v]| [u + 3.0, v + 3.0]).collect();
    let (_dir, scene) = load_doc(
        &tiny(&TRIANGLE, &shifted, None, 4),
        "shifted",
        &LoadOptions::default(),
    );
    let scene = scene.unwrap();
    let generated = scene.lightmaps[0].generated_uvs.as_ref().unwrap();
    assert!(generated.replaced_unusable && generated.reasons[0].contains("leaves [0, 1]"));
}

#[test]
fn out_of_range_colours_versions_and_uris_are_refused() {
    let mut colour = cornell();
    colour["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"] = json!([1.5, 0.5, 0.5, 1.0]);
    fails_with(
        &colour,
        "colour",
        &["material 'white'", "baseColorFactor", "[0, 1]"],
    );
    // gltf-json reads indices as u32, so this one would alias mesh 0.
    let mut alias = cornell();
    alias["nodes"][0]["mesh"] = json!(4294967296u64);
    fails_with(
        &alias,
        "alias",
        &["/nodes/0/mesh", "larger than 4294967295"],
    );
    let mut version = cornell();
    version["asset"]["version"] = json!("1.0");
    fails_with(&version, "version", &["asset.version is '1.0'"]);
    for (name, uri) in [
        ("parent", "../secret.bin"),
        ("absolute", "/etc/passwd"),
        ("file", "file:///etc/passwd"),
    ] {
        let mut doc = cornell();
        doc["buffers"][0]["uri"] = json!(uri);
        fails_with(&doc, name, &["buffer 0's uri", uri]);
    }
}
