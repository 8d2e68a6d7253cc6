//! The baked glTF, `OUT/<stem>.gltf` + `OUT/<stem>.bin`: the input document as it was (every
//! node, mesh, material, animation, extension and extra), plus what an engine needs to draw
//! it with the bake's light maps: generated `TEXCOORD_1` where the loader made them
//! ([`meshes`]) and, per node, which light map and where in it (the schema below, documented
//! in README.md).
//!
//! It is edited as JSON (`serde_json::Value`), not parsed into `gltf_json` types and written
//! back: typed round trips drop what the types do not know (extensions we do not enable,
//! unknown keys), and the promise is the input, unchanged except where we say. All binary
//! data goes into the one `.bin`: the input's buffers merged (bufferViews re-based), and
//! external images embedded as bufferViews rather than copied beside the file, so the
//! output folder holds no files whose names could collide with the light maps'
//! (`<map>.png`) or each other (`../textures/a.png` and `textures/a.png`), and the pair
//! moves as one. Data-URI images stay as they are.
//!
//! Schema, node `extras.bundlebake.baked_lightmap` ([`BAKED_LIGHTMAP`]):
//! `{"name", "file" (EXR), "preview" (PNG), "texCoord": 1, "scale_offset": [sx, sy, ox, oy],
//! "width", "height"}`, and `"directional"` (the `<map>.sh.exr` of `--directional sh-l1`)
//! when the bake writes one; the light-map UV of a vertex is `TEXCOORD_1 * (sx, sy) + (ox, oy)`
//! (Unity's `lightmapScaleOffset`). bundlebake writes every node's UVs in its map's own
//! space, so it is `[1, 1, 0, 0]`; engines that pack maps further change only it. The input
//! keys stay (`lightmap`, the atlas name) or are set (`lightmap_res`, the map's size), so
//! the baked file bakes again into the same layout. Root `extras.bundlebake.baked`
//! ([`BAKED_ROOT`]) marks a baked document and names its manifest.

mod buffers;
mod meshes;

use std::path::Path;

use anyhow::{anyhow, bail, Context as _, Result};
use serde_json::{json, Value};

use buffers::Bin;
pub use meshes::Rewritten;

use super::extras::bundlebake_extras;
use crate::scene::{sanitize_name, Scene};

/// Node key of the baked light map (not `lightmap`, which on input names the atlas).
pub const BAKED_LIGHTMAP: &str = "baked_lightmap";
/// Root key that marks a baked document.
pub const BAKED_ROOT: &str = "baked";
/// The bake's manifest beside the baked glTF, which `render` reads the layout from.
pub const MANIFEST: &str = "manifest.json";
const GENERATOR: &str = concat!("bundlebake ", env!("CARGO_PKG_VERSION"));

/// One file of the baked glTF, with its contents (written by the caller with the bake's
/// other outputs, so everything goes through one mechanism).
#[derive(Clone, Debug)]
pub struct OutputFile {
    pub name: String,
    pub bytes: Vec<u8>,
}

/// The baked glTF, ready to write: `files` are the `.bin` (and a copied environment map,
/// if any) and, last, the `.gltf` that refers to them.
#[derive(Clone, Debug)]
pub struct BakedGltf {
    pub files: Vec<OutputFile>,
    pub rewritten: Rewritten,
    pub embedded_images: usize,
}

impl BakedGltf {
    /// The `.gltf` file's name.
    pub fn gltf_name(&self) -> &str {
        &self.files.last().expect("the .gltf is always there").name
    }
}

/// The file stem of the baked glTF of `scene_path`: its own, made safe as a URI and file.
pub fn stem_of(scene_path: &Path) -> String {
    let stem = scene_path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned());
    Some(sanitize_name(&stem.unwrap_or_default()))
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "scene".into())
}

/// The baked glTF of `scene` (loaded from `scene.source`), its files named `<stem>.gltf`
/// and `<stem>.bin`. Everything is built in memory, so an input it cannot carry over is an
/// error before any file is written.
pub fn baked_gltf(scene: &Scene, stem: &str, directional: bool) -> Result<BakedGltf> {
    let path = &scene.source;
    let display = path.display();
    let bytes = std::fs::read(path).with_context(|| format!("reading '{display}'"))?;
    let gltf = gltf::Gltf::from_slice(&bytes)
        .map_err(|e| anyhow!("'{display}' is not a readable glTF 2.0 file: {e}"))?;
    let json = if bytes.starts_with(b"glTF") {
        let glb = gltf::Glb::from_slice(&bytes).map_err(|e| anyhow!("'{display}': {e}"))?;
        glb.json
    } else {
        std::borrow::Cow::Borrowed(&bytes[..])
    };
    let mut doc: Value =
        serde_json::from_slice(&json).with_context(|| format!("'{display}' is not JSON"))?;
    let base = path.parent().unwrap_or(Path::new("."));
    let buffers = gltf::import_buffers(&gltf.document, Some(base), gltf.blob.clone())
        .map_err(|e| anyhow!("'{display}': cannot load buffers: {e}"))?;

    let what = || format!("baked glTF of '{display}'");
    let mut bin = Bin::merge(&mut doc, &buffers).with_context(what)?;
    let rewritten = meshes::rewrite(&mut doc, &mut bin, scene).with_context(what)?;
    let embedded_images = embed_images(&mut doc, &mut bin, base).with_context(what)?;
    let mut files = Vec::new();
    if let Some(file) = copy_environment_map(&mut doc, base, stem, scene).with_context(what)? {
        files.push(file);
    }
    node_extras(&mut doc, scene, directional).with_context(what)?;
    let source = path.file_name().map(|n| n.to_string_lossy().into_owned());
    let root = json!({ "generator": GENERATOR, "manifest": MANIFEST, "source": source });
    merge_extras(&mut doc, BAKED_ROOT, root).with_context(what)?;

    let bin_name = format!("{stem}.bin");
    doc["buffers"] = json!([{ "uri": bin_name, "byteLength": bin.bytes.len() }]);
    let mut text = serde_json::to_vec_pretty(&doc).context("serializing the baked glTF")?;
    text.push(b'\n');
    files.insert(
        0,
        OutputFile {
            name: bin_name,
            bytes: bin.bytes,
        },
    );
    files.push(OutputFile {
        name: format!("{stem}.gltf"),
        bytes: text,
    });
    Ok(BakedGltf {
        files,
        rewritten,
        embedded_images,
    })
}

/// Sets `extras.bundlebake.<key> = value` on `target`, keeping every other extra; extras
/// that are not an object cannot take it and are an error naming the object.
fn merge_extras_of(target: &mut Value, key: &str, value: Value, what: &str) -> Result<()> {
    let extras = target
        .as_object_mut()
        .ok_or_else(|| anyhow!("{what} is not an object"))?
        .entry("extras")
        .or_insert_with(|| json!({}));
    let Some(extras) = extras.as_object_mut() else {
        bail!("{what}: its extras are not an object, so extras.bundlebake.{key} cannot be added");
    };
    let ours = extras.entry("bundlebake").or_insert_with(|| json!({}));
    let Some(ours) = ours.as_object_mut() else {
        bail!("{what}: extras.bundlebake is not an object");
    };
    ours.insert(key.into(), value);
    Ok(())
}

fn merge_extras(doc: &mut Value, key: &str, value: Value) -> Result<()> {
    merge_extras_of(doc, key, value, "the document")
}

/// Every node that bakes into a light map gets [`BAKED_LIGHTMAP`] and `lightmap_res`; nodes
/// without one keep their extras as they were (so a re-bake leaves them out again).
fn node_extras(doc: &mut Value, scene: &Scene, directional: bool) -> Result<()> {
    for instance in &scene.instances {
        let (Some(source), Some(map)) = (&instance.source, instance.lightmap) else {
            continue;
        };
        let lm = &scene.lightmaps[map];
        let mut baked = json!({
            "name": lm.name,
            "file": format!("{}.exr", lm.name),
            "preview": format!("{}.png", lm.name),
            "texCoord": 1,
            "scale_offset": [1.0, 1.0, 0.0, 0.0],
            "width": lm.width,
            "height": lm.height,
        });
        if directional {
            baked["directional"] = json!(format!("{}.sh.exr", lm.name));
        }
        let node = doc
            .get_mut("nodes")
            .and_then(|n| n.get_mut(source.node))
            .ok_or_else(|| anyhow!("nodes[{}] does not exist", source.node))?;
        let what = format!("node '{}'", instance.node);
        merge_extras_of(node, BAKED_LIGHTMAP, baked, &what)?;
        // Maps are square; the size the bake gave it makes a bake of this file lay it out alike.
        merge_extras_of(node, "lightmap_res", json!(lm.width), &what)?;
    }
    Ok(())
}

/// Embeds every image that lives in a file next to the glTF as a bufferView of the `.bin`;
/// returns how many.
fn embed_images(doc: &mut Value, bin: &mut Bin, base: &Path) -> Result<usize> {
    let count = doc
        .get("images")
        .and_then(Value::as_array)
        .map_or(0, Vec::len);
    let mut embedded = 0;
    for i in 0..count {
        let image = doc["images"][i].clone();
        let Some(uri) = image.get("uri").and_then(Value::as_str) else {
            continue;
        };
        if uri.starts_with("data:") {
            continue;
        }
        let file = base.join(percent_decode(uri));
        let what = || format!("image {i} ('{uri}')");
        let data = std::fs::read(&file)
            .with_context(|| format!("{}: reading '{}'", what(), file.display()))?;
        let declared = image
            .get("mimeType")
            .and_then(Value::as_str)
            .map(str::to_string);
        let mime = mime_type(&data)
            .map(str::to_string)
            .or(declared)
            .ok_or_else(|| {
                anyhow!(
                    "{}: not PNG, JPEG, WebP or KTX2, so it cannot be embedded",
                    what()
                )
            })?;
        let view = bin.push_view(doc, &data, None, None);
        let image = doc["images"][i]
            .as_object_mut()
            .ok_or_else(|| anyhow!("{} is not an object", what()))?;
        image.remove("uri");
        image.insert("bufferView".into(), json!(view));
        image.insert("mimeType".into(), json!(mime));
        embedded += 1;
    }
    Ok(embedded)
}

/// The image formats glTF (and its extensions) allow, by their magic bytes.
fn mime_type(data: &[u8]) -> Option<&'static str> {
    if data.starts_with(b"\x89PNG\r\n\x1a\n") {
        Some("image/png")
    } else if data.starts_with(&[0xFF, 0xD8, 0xFF]) {
        Some("image/jpeg")
    } else if data.len() >= 12 && &data[..4] == b"RIFF" && &data[8..12] == b"WEBP" {
        Some("image/webp")
    } else if data.starts_with(b"\xABKTX 20\xBB") {
        Some("image/ktx2")
    } else {
        None
    }
}

/// `%20` and friends in a relative URI, as the file name they stand for.
fn percent_decode(uri: &str) -> String {
    let bytes = uri.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        let hex = |k: usize| bytes.get(k).and_then(|&b| (b as char).to_digit(16));
        match (bytes[i], hex(i + 1), hex(i + 2)) {
            (b'%', Some(h), Some(l)) => {
                out.push((h * 16 + l) as u8);
                i += 3;
            }
            (b, _, _) => {
                out.push(b);
                i += 1;
            }
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// The environment map that root `extras.bundlebake.environment.map` names, relative to the
/// input, copied as `<stem>.environment.<ext>` and the key pointed at the copy, so a bake of
/// the baked file finds it.
fn copy_environment_map(
    doc: &mut Value,
    base: &Path,
    stem: &str,
    scene: &Scene,
) -> Result<Option<OutputFile>> {
    let Some(map) = doc
        .pointer("/extras/bundlebake/environment/map")
        .and_then(Value::as_str)
        .map(str::to_string)
    else {
        return Ok(None);
    };
    let ext = Path::new(&map)
        .extension()
        .map_or("hdr".into(), |e| e.to_string_lossy().to_lowercase());
    let name = format!("{stem}.environment.{ext}");
    if scene
        .lightmaps
        .iter()
        .any(|lm| name == format!("{}.exr", lm.name) || name == format!("{}.png", lm.name))
    {
        bail!(
            "the copy of the environment map, '{name}', would overwrite a light map of that name"
        );
    }
    let bytes = std::fs::read(base.join(&map))
        .with_context(|| format!("reading environment map '{map}'"))?;
    doc["extras"]["bundlebake"]["environment"]["map"] = json!(name);
    Ok(Some(OutputFile { name, bytes }))
}

/// What a baked document says about its light maps: per node (named as the loader names
/// nodes), the name of its map. `None` for a document without [`BAKED_ROOT`].
pub fn baked_lightmaps(path: &Path) -> Result<Option<Vec<(String, String)>>> {
    let gltf = super::validate::open(path)
        .map_err(|e| anyhow!("'{}' is not a readable glTF 2.0 file: {e}", path.display()))?;
    let what = || format!("'{}'", path.display());
    let root = bundlebake_extras(&gltf.document.as_json().extras).with_context(what)?;
    if !root.is_some_and(|r| r.contains_key(BAKED_ROOT)) {
        return Ok(None);
    }
    let mut nodes = Vec::new();
    for node in gltf.document.nodes() {
        let Some(ours) = bundlebake_extras(node.extras()).with_context(what)? else {
            continue;
        };
        let Some(baked) = ours.get(BAKED_LIGHTMAP) else {
            continue;
        };
        let name = node
            .name()
            .map_or_else(|| format!("node {}", node.index()), str::to_string);
        let map = baked.get("name").and_then(Value::as_str).ok_or_else(|| {
            anyhow!(
                "{}: node '{name}': extras.bundlebake.{BAKED_LIGHTMAP}.name is missing",
                what()
            )
        })?;
        nodes.push((name, map.to_string()));
    }
    Ok(Some(nodes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uris_decode_and_images_are_told_by_their_bytes() {
        assert_eq!(percent_decode("my%20tex%2Fa.png"), "my tex/a.png");
        assert_eq!(percent_decode("100%"), "100%");
        assert_eq!(mime_type(b"\x89PNG\r\n\x1a\n...."), Some("image/png"));
        assert_eq!(mime_type(&[0xFF, 0xD8, 0xFF, 0xE0]), Some("image/jpeg"));
        assert_eq!(mime_type(b"GIF89a"), None);
    }

    #[test]
    fn extras_merge_into_what_is_there() {
        let mut node = json!({ "extras": { "other": 1, "bundlebake": { "lightmap": "atlas" } } });
        merge_extras_of(&mut node, "lightmap_res", json!(64), "node").unwrap();
        assert_eq!(
            node["extras"],
            json!({ "other": 1, "bundlebake": { "lightmap": "atlas", "lightmap_res": 64 } })
        );
        let mut bare = json!({});
        merge_extras_of(&mut bare, "k", json!(true), "node").unwrap();
        assert_eq!(bare["extras"]["bundlebake"]["k"], json!(true));
        let mut string = json!({ "extras": "a note" });
        let e = merge_extras_of(&mut string, "k", json!(1), "node 'n'").unwrap_err();
        assert!(format!("{e}").contains("node 'n'"), "{e}");
    }
}
