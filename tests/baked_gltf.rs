//! The baked glTF (`OUT/<scene>.gltf` + `.bin`) end to end, through the command line: it
//! passes the Khronos glTF-Validator with no errors, carries the input's attributes
//! bit-exactly through generated UVs, bakes again into the same pixels, and renders with
//! nothing else given as the input does with `--lightmaps`.
//!
//! The validator is `scripts/validate-gltf.mjs` over the npm package that
//! `scripts/setup-debian.sh` installs; the suite always runs after set-up, so a missing node
//! or validator fails here, loudly, rather than skipping.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use bundlebake::io::read_exr;
use bundlebake::scene::builder::{chart_quads, MaterialDesc, MeshDesc, NodeDesc, SceneBuilder};
use bundlebake::scene::geometry::{box_faces, quad};
use bundlebake::scene::library::GUTTER_TEXELS;
use bundlebake::scene::{load, LoadOptions, Scene};
use glam::Vec3;
use serde_json::{json, Value};

const SETTINGS: [&str; 6] = [
    "--directions",
    "32",
    "--bundle-res",
    "64",
    "--lightmap-res",
    "64",
];

fn bundlebake(args: &[&str]) -> String {
    let (ok, text) = common::run_bundlebake(args);
    assert!(ok, "bundlebake {}:\n{text}", args.join(" "));
    text
}

fn bake(scene: &Path, out: &Path) -> String {
    let mut args = vec!["bake", scene.to_str().unwrap(), "-o", out.to_str().unwrap()];
    args.extend(SETTINGS);
    bundlebake(&args)
}

/// Runs the validator on `file` and returns its report, failing on any error.
fn validate(file: &Path) -> Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/validate-gltf.mjs");
    let out = Command::new("node")
        .arg(&script)
        .arg(file)
        .output()
        .unwrap_or_else(|e| panic!("cannot run node ({e}): run scripts/setup-debian.sh, which installs node and the glTF validator"));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let report: Value = serde_json::from_str(&stdout).unwrap_or_else(|_| {
        panic!(
            "the glTF validator did not run (exit {:?}): {}{stdout}\n(scripts/setup-debian.sh installs it)",
            out.status.code(),
            String::from_utf8_lossy(&out.stderr)
        )
    });
    let errors: Vec<&Value> = report["messages"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|m| m["severity"] == "error")
        .collect();
    assert_eq!(
        report["errors"],
        json!(0),
        "{} fails validation: {errors:#?}",
        file.display()
    );
    eprintln!(
        "{}: validator {}: {} errors, {} warnings, {} infos",
        file.display(),
        report["validator"],
        report["errors"],
        report["warnings"],
        report["infos"]
    );
    report
}

/// Every map the manifest in `dir` lists, read back.
fn maps(dir: &Path) -> Vec<(String, bundlebake::io::Image)> {
    let manifest: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).unwrap()).unwrap();
    manifest["lightmaps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| {
            let name = m["name"].as_str().unwrap().to_string();
            let image = read_exr(&dir.join(m["file"].as_str().unwrap())).unwrap();
            (name, image)
        })
        .collect()
}

/// The baked file bakes again, with the same settings and seed, into bit-identical maps:
/// its TEXCOORD_1 is the layout the first bake used, its geometry the same bits.
fn assert_rebakes_identically(out: &Path, stem: &str, tmp: &Path) {
    let again = tmp.join(format!("{stem}-again"));
    bake(&out.join(format!("{stem}.gltf")), &again);
    let (first, second) = (maps(out), maps(&again));
    assert_eq!(first.len(), second.len());
    for ((name, a), (name2, b)) in first.iter().zip(&second) {
        assert_eq!(name, name2, "map names differ on the re-bake");
        assert_eq!(
            (a.width, a.height),
            (b.width, b.height),
            "map '{name}' changed size"
        );
        let differing = a
            .rgba
            .iter()
            .zip(&b.rgba)
            .filter(|(x, y)| x.to_bits() != y.to_bits())
            .count();
        assert_eq!(
            differing, 0,
            "map '{name}': {differing} values differ on the re-bake"
        );
    }
    // A second generation of baked glTF: the same document but for the extras' source name.
    validate(&again.join(format!("{stem}.gltf")));
}

/// `render OUT/<stem>.gltf` with nothing else gives the picture of `render SCENE --lightmaps OUT`.
fn assert_renders_alike(scene: &Path, out: &Path, stem: &str, tmp: &Path) {
    let size = ["--size", "160x120"];
    let (a, b) = (
        tmp.join(format!("{stem}-a.exr")),
        tmp.join(format!("{stem}-b.exr")),
    );
    let baked = out.join(format!("{stem}.gltf"));
    let png = tmp.join("pic.png");
    let png = png.to_str().unwrap();
    let mut args = vec![
        "render",
        baked.to_str().unwrap(),
        "-o",
        png,
        "--exr",
        a.to_str().unwrap(),
    ];
    args.extend(size);
    bundlebake(&args);
    let mut args = vec![
        "render",
        scene.to_str().unwrap(),
        "--lightmaps",
        out.to_str().unwrap(),
    ];
    args.extend(["-o", png, "--exr", b.to_str().unwrap()]);
    args.extend(size);
    bundlebake(&args);
    let (a, b) = (read_exr(&a).unwrap(), read_exr(&b).unwrap());
    assert!(a.rgba.iter().any(|&v| v > 0.0), "the picture is black");
    let differing = a
        .rgba
        .iter()
        .zip(&b.rgba)
        .filter(|(x, y)| x.to_bits() != y.to_bits())
        .count();
    assert_eq!(
        differing, 0,
        "{differing} values of the two pictures differ"
    );
}

#[test]
fn the_baked_cornell_box_validates_rebakes_and_renders_alone() {
    let tmp = common::temp_dir("baked-cornell");
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/cornell_box.gltf");
    let out = tmp.path().join("out");
    bake(&scene, &out);
    let report = validate(&out.join("cornell_box.gltf"));
    assert_eq!(report["warnings"], json!(0));
    let manifest: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    for file in manifest["files"].as_array().unwrap() {
        assert!(
            out.join(file.as_str().unwrap()).is_file(),
            "{file} listed but missing"
        );
    }
    assert_eq!(manifest["baked_gltf"]["file"], json!("cornell_box.gltf"));
    // Authored UVs: the document's geometry is the input's, accessor for accessor.
    let input: Value = serde_json::from_slice(&std::fs::read(&scene).unwrap()).unwrap();
    let baked: Value =
        serde_json::from_slice(&std::fs::read(out.join("cornell_box.gltf")).unwrap()).unwrap();
    assert_eq!(input["meshes"], baked["meshes"]);
    assert_eq!(input["accessors"], baked["accessors"]);
    let floor = &baked["nodes"][0]["extras"]["bundlebake"];
    assert_eq!(floor["lightmap"], json!("cornell"), "the atlas name stays");
    assert_eq!(
        floor["baked_lightmap"],
        json!({"name": "cornell", "file": "cornell.exr", "preview": "cornell.png", "texCoord": 1,
               "scale_offset": [1.0, 1.0, 0.0, 0.0], "width": 256, "height": 256})
    );
    assert_rebakes_identically(&out, "cornell_box", tmp.path());
    assert_renders_alike(&scene, &out, "cornell_box", tmp.path());
}

/// A sky-lit ground and a box mesh without TEXCOORD_1, the box used by two nodes (the second
/// mirrored), so the loader generates UVs per node and the writer must copy the mesh.
fn generated_scene() -> SceneBuilder {
    let mut s = SceneBuilder::new();
    s.environment([1.0, 1.0, 1.0]);
    let texture = s.rgb_texture(
        2,
        2,
        &[200, 100, 50, 50, 100, 200, 255, 255, 255, 90, 90, 90],
    );
    let white = s.material(MaterialDesc::diffuse("white", [0.6; 3]));
    let textured = s.material(MaterialDesc {
        base_color_texture: Some(texture),
        ..MaterialDesc::diffuse("textured", [1.0; 3])
    });
    let g = chart_quads(
        &[box_faces(Vec3::ZERO, Vec3::splat(0.4))],
        64,
        GUTTER_TEXELS,
    )
    .unwrap();
    let mut cube = g[0].to_mesh("cube", textured);
    cube.uv1 = None;
    let cube = s.mesh(cube);
    let (positions, normals, indices) = quad([
        Vec3::new(-2.0, -0.4, 2.0),
        Vec3::new(2.0, -0.4, 2.0),
        Vec3::new(2.0, -0.4, -2.0),
        Vec3::new(-2.0, -0.4, -2.0),
    ]);
    let ground = s.mesh(MeshDesc {
        name: "ground".into(),
        positions,
        normals: Some(normals),
        uv0: None,
        uv1: None,
        indices,
        material: white,
    });
    s.node(NodeDesc::new("ground", Some(ground)));
    s.node(NodeDesc {
        translation: [-0.8, 0.0, 0.0],
        ..NodeDesc::new("cube_a", Some(cube))
    });
    s.node(NodeDesc {
        translation: [0.8, 0.0, 0.3],
        scale: [-1.0, 1.0, 1.0],
        ..NodeDesc::new("cube_b", Some(cube))
    });
    s
}

/// The generated scene as a `.gltf` with what a real file brings: its texture in a file in a
/// folder of its own, a second buffer holding a COLOR_0 of 3-byte normalized colours, and
/// extras of another tool on a node.
fn write_rich_gltf(dir: &Path) -> PathBuf {
    let mut json = generated_scene().to_gltf_json();
    let png = json["images"][0]["uri"]
        .as_str()
        .unwrap()
        .split(',')
        .nth(1)
        .unwrap()
        .to_string();
    std::fs::create_dir(dir.join("textures")).unwrap();
    std::fs::write(
        dir.join("textures/albedo.png"),
        base64::decode(png).unwrap(),
    )
    .unwrap();
    json["images"][0] = json!({ "uri": "textures/albedo.png" });
    let vertices = 24;
    let colours: Vec<u8> = (0..vertices)
        .flat_map(|v| [v as u8 * 10, 255 - v as u8, 7, 0])
        .collect();
    let uri = format!(
        "data:application/octet-stream;base64,{}",
        base64::encode(&colours)
    );
    json["buffers"]
        .as_array_mut()
        .unwrap()
        .push(json!({ "uri": uri, "byteLength": colours.len() }));
    let view = json["bufferViews"].as_array().unwrap().len();
    json["bufferViews"].as_array_mut().unwrap().push(
        json!({ "buffer": 1, "byteLength": colours.len(), "byteStride": 4, "target": 34962 }),
    );
    let accessor = json["accessors"].as_array().unwrap().len();
    json["accessors"].as_array_mut().unwrap().push(json!({ "bufferView": view, "componentType": 5121, "normalized": true, "count": vertices, "type": "VEC3" }));
    json["meshes"][0]["primitives"][0]["attributes"]["COLOR_0"] = json!(accessor);
    json["nodes"][1]["extras"] = json!({ "studio": { "tag": 7 } });
    let path = dir.join("rich scene.gltf");
    std::fs::write(&path, serde_json::to_vec_pretty(&json).unwrap()).unwrap();
    path
}

/// Per instance of both loads, the world-space geometry, bit for bit.
fn assert_same_geometry(a: &Scene, b: &Scene) {
    assert_eq!(a.instances.len(), b.instances.len());
    for (x, y) in a.instances.iter().zip(&b.instances) {
        let what = format!("node '{}'", x.node);
        assert_eq!((&x.node, &x.mesh), (&y.node, &y.mesh));
        let bits = |v: &[Vec3]| {
            v.iter()
                .flat_map(|p| p.to_array().map(f32::to_bits))
                .collect::<Vec<_>>()
        };
        assert_eq!(bits(&x.positions), bits(&y.positions), "{what}: positions");
        assert_eq!(bits(&x.normals), bits(&y.normals), "{what}: normals");
        assert_eq!(x.uv0, y.uv0, "{what}: TEXCOORD_0");
        assert_eq!(x.lightmap_uvs, y.lightmap_uvs, "{what}: TEXCOORD_1");
        assert_eq!(x.indices, y.indices, "{what}: triangles");
    }
    let sizes = |s: &Scene| {
        s.lightmaps
            .iter()
            .map(|l| (l.name.clone(), l.width, l.height))
            .collect::<Vec<_>>()
    };
    assert_eq!(sizes(a), sizes(b));
}

#[test]
fn generated_uvs_go_into_the_baked_gltf_bit_exactly_and_bake_again_alike() {
    let tmp = common::temp_dir("baked-generated");
    let scene_path = write_rich_gltf(tmp.path());
    let out = tmp.path().join("out");
    bake(&scene_path, &out);
    let baked_path = out.join("rich_scene.gltf");
    validate(&baked_path);
    let options = LoadOptions {
        default_lightmap_res: 64,
        ..Default::default()
    };
    let original = load(&scene_path, &options).unwrap();
    assert!(original.lightmaps.iter().all(|l| l.generated_uvs.is_some()));
    let baked = load(&baked_path, &options).unwrap();
    assert!(
        baked.lightmaps.iter().all(|l| l.generated_uvs.is_none()),
        "the baked TEXCOORD_1 is kept"
    );
    assert_same_geometry(&original, &baked);

    let doc: Value = serde_json::from_slice(&std::fs::read(&baked_path).unwrap()).unwrap();
    assert_eq!(
        doc["meshes"].as_array().unwrap().len(),
        3,
        "cube_b got a copy of the cube"
    );
    assert_eq!(
        doc["buffers"],
        json!([{ "uri": "rich_scene.bin", "byteLength": std::fs::metadata(out.join("rich_scene.bin")).unwrap().len() }])
    );
    assert!(doc["images"][0].get("uri").is_none() && doc["images"][0]["mimeType"] == "image/png");
    assert_eq!(
        doc["nodes"][1]["extras"]["studio"],
        json!({ "tag": 7 }),
        "foreign extras stay"
    );
    assert_eq!(
        doc["nodes"][1]["extras"]["bundlebake"]["baked_lightmap"]["name"],
        json!("cube_a")
    );
    assert_colours_follow_their_vertices(&baked_path, &original);

    assert_rebakes_identically(&out, "rich_scene", tmp.path());
    assert_renders_alike(&scene_path, &out, "rich_scene", tmp.path());
}

/// COLOR_0 of each baked cube vertex is the input colour of the vertex it was made from.
fn assert_colours_follow_their_vertices(baked: &Path, original: &Scene) {
    let (doc, buffers, _) = gltf::import(baked).unwrap();
    for (node, instance) in doc
        .nodes()
        .filter(|n| n.name().is_some_and(|n| n.starts_with("cube")))
        .zip(original.instances.iter().skip(1))
    {
        let source = instance.source.as_ref().unwrap();
        let primitive = node.mesh().unwrap().primitives().next().unwrap();
        let reader = primitive.reader(|b| Some(&buffers[b.index()].0[..]));
        let colours: Vec<[u8; 4]> = reader.read_colors(0).unwrap().into_rgba_u8().collect();
        assert_eq!(colours.len(), source.vertices.len());
        for (c, &v) in colours.iter().zip(&source.vertices) {
            assert_eq!(
                c[..3],
                [v as u8 * 10, 255 - v as u8, 7],
                "node '{}'",
                instance.node
            );
        }
    }
}

#[test]
fn a_glb_input_bakes_into_a_gltf_that_validates_and_bakes_again_alike() {
    let tmp = common::temp_dir("baked-glb");
    let scene_path = tmp.path().join("generated.glb");
    generated_scene().write_glb(&scene_path).unwrap();
    let out = tmp.path().join("out");
    bake(&scene_path, &out);
    validate(&out.join("generated.gltf"));
    assert_rebakes_identically(&out, "generated", tmp.path());
}

#[test]
fn input_the_baked_gltf_cannot_carry_is_an_error_before_anything_is_written() {
    let tmp = common::temp_dir("baked-bad");
    let mut json = generated_scene().to_gltf_json();
    // An image no material reads (the loader never opens it), in a file that is not there.
    json["images"]
        .as_array_mut()
        .unwrap()
        .push(json!({ "uri": "gone.png" }));
    let path = tmp.path().join("bad.gltf");
    std::fs::write(&path, serde_json::to_vec(&json).unwrap()).unwrap();
    let out = tmp.path().join("out");
    let result = Command::new(env!("CARGO_BIN_EXE_bundlebake"))
        .args(["bake", path.to_str().unwrap(), "-o", out.to_str().unwrap()])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&result.stderr);
    assert!(
        !result.status.success()
            && text.contains("image 1 ('gone.png')")
            && !text.contains("panicked"),
        "{text}"
    );
    assert!(!out.exists(), "files were written");
}
