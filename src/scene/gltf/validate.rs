//! Checks of a glTF document that the `gltf` crate's own validation leaves to its readers:
//! asset.version, where URIs point, the node graph, and that every accessor the loader or
//! the baked-glTF writer reads holds what glTF allows for its semantic and lies inside its
//! buffer.
//!
//! They run before anything reads, because the crate's readers trust the document: they
//! slice buffers with the accessor's numbers, read elements at the view's stride, and
//! `unreachable!()` on component types the spec forbids for a semantic, so a malformed file
//! panics inside them (and a node cycle overflows the walk's stack). Each check returns a
//! sentence naming the accessor, view, buffer, image or node at fault; the caller adds the
//! file, mesh and primitive.

use std::path::Path;

use anyhow::{bail, Result};
use gltf::accessor::{DataType, Dimensions};

/// `gltf::Gltf::open`, minus a panic in the crate's own validation: gltf-json 1.4.1 looks up
/// `accessors[POSITION]` (for its min/max rule) before checking that the index exists
/// (`mesh.rs:151`), so that one index is checked here first. The message is the crate's.
pub(crate) fn open(path: &Path) -> Result<gltf::Gltf, String> {
    let bytes = std::fs::read(path).map_err(|e| e.to_string())?;
    indices_fit_u32(&bytes)?;
    let gltf::Gltf { document, blob } =
        gltf::Gltf::from_slice_without_validation(&bytes).map_err(|e| e.to_string())?;
    let json = document.into_json();
    let positions = gltf::json::validation::Checked::Valid(gltf::Semantic::Positions);
    for (m, mesh) in json.meshes.iter().enumerate() {
        for (p, primitive) in mesh.primitives.iter().enumerate() {
            let Some(index) = primitive.attributes.get(&positions) else {
                continue;
            };
            if index.value() >= json.accessors.len() {
                return Err(format!(
                    "invalid glTF: meshes[{m}].primitives[{p}].attributes[\"POSITION\"]: accessor {} does not exist ({} accessors)",
                    index.value(),
                    json.accessors.len()
                ));
            }
        }
    }
    let document = gltf::Document::from_json(json).map_err(|e| e.to_string())?;
    Ok(gltf::Gltf { document, blob })
}

/// No integer in the JSON (outside extras, and but for the 64-bit sizes) exceeds u32:
/// gltf-json 1.4.1 reads indices `as u32`, so `"mesh": 4294967296` would load mesh 0 while
/// the baked glTF, edited as JSON, still says 4294967296.
fn indices_fit_u32(bytes: &[u8]) -> Result<(), String> {
    let json = if bytes.starts_with(b"glTF") {
        match gltf::binary::Glb::from_slice(bytes) {
            Ok(glb) => glb.json.into_owned(),
            Err(_) => return Ok(()), // the crate's own parse reports it
        }
    } else {
        bytes.to_vec()
    };
    let Ok(value) = serde_json::from_slice::<serde_json::Value>(&json) else {
        return Ok(());
    };
    match too_big(&value, "") {
        Some(at) => Err(format!("invalid glTF: {at} is larger than 4294967295")),
        None => Ok(()),
    }
}

/// The JSON pointer of the first integer above u32 in `v`, skipping extras and sizes.
fn too_big(v: &serde_json::Value, at: &str) -> Option<String> {
    use serde_json::Value;
    match v {
        Value::Number(n) => n
            .as_u64()
            .filter(|&n| n > u64::from(u32::MAX))
            .map(|_| at.to_string()),
        Value::Array(a) => a
            .iter()
            .enumerate()
            .find_map(|(i, c)| too_big(c, &format!("{at}/{i}"))),
        Value::Object(m) => m
            .iter()
            .filter(|(k, _)| {
                !matches!(k.as_str(), "extras" | "byteLength" | "byteOffset" | "count")
            })
            .find_map(|(k, c)| too_big(c, &format!("{at}/{k}"))),
        _ => None,
    }
}

/// `asset.version` must be 2.x and `asset.minVersion`, if given, at most 2.0: glTF 1.0 has
/// another schema that parses here only by accident, and a minor version's minVersion says
/// which features a loader must know.
pub(super) fn asset_version(doc: &gltf::Document) -> Result<(), String> {
    let asset = &doc.as_json().asset;
    let parse = |v: &str| -> Option<(u32, u32)> {
        let (major, minor) = v.split_once('.')?;
        Some((major.parse().ok()?, minor.parse().ok()?))
    };
    match parse(&asset.version) {
        Some((2, _)) => {}
        _ => {
            return Err(format!(
                "asset.version is '{}'; bundlebake reads glTF 2.x",
                asset.version
            ))
        }
    }
    if let Some(min) = &asset.min_version {
        if !matches!(parse(min), Some((2, 0))) {
            return Err(format!(
                "asset.minVersion is '{min}'; bundlebake reads glTF 2.0"
            ));
        }
    }
    Ok(())
}

/// Buffer and image URIs: `data:` or a relative path that stays inside the scene's folder.
/// A scene names any path it likes, and what the loader reads the baked glTF embeds in its
/// `.bin`, so a downloaded scene could otherwise copy private files into output that gets
/// shared. The test is lexical (after percent-decoding, as the `gltf` crate decodes), so
/// symbolic links inside the folder are followed.
pub(super) fn uris(doc: &gltf::Document) -> Result<(), String> {
    let json = doc.as_json();
    let buffers = json
        .buffers
        .iter()
        .enumerate()
        .map(|(i, b)| (format!("buffer {i}"), b.uri.as_deref()));
    let images = json
        .images
        .iter()
        .enumerate()
        .map(|(i, im)| (format!("image {i}"), im.uri.as_deref()));
    for (what, uri) in buffers.chain(images) {
        if let Some(uri) = uri {
            uri_inside(uri).map_err(|why| format!("{what}'s uri '{}': {why}", shorten(uri)))?;
        }
    }
    Ok(())
}

/// Whether `uri` is a data URI or a relative path that does not leave its folder.
fn uri_inside(uri: &str) -> Result<(), &'static str> {
    if uri.starts_with("data:") {
        return Ok(());
    }
    if uri.contains(':') {
        return Err("only data: URIs and paths relative to the scene's folder are read");
    }
    let decoded = percent_decode(uri).ok_or("its percent-encoding is not UTF-8")?;
    if decoded.starts_with('/') || decoded.starts_with('\\') {
        return Err("an absolute path (only paths relative to the scene's folder are read)");
    }
    let mut depth = 0i64;
    for part in decoded.split(['/', '\\']) {
        match part {
            "" | "." => {}
            ".." => depth -= 1,
            _ => depth += 1,
        }
        if depth < 0 {
            return Err("it leaves the scene's folder (bundlebake reads files beside the scene or below it)");
        }
    }
    Ok(())
}

/// `%XX` sequences decoded; `None` when they do not spell UTF-8.
fn percent_decode(s: &str) -> Option<String> {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        let hex = bytes
            .get(i + 1..i + 3)
            .and_then(|h| std::str::from_utf8(h).ok());
        match (bytes[i], hex.and_then(|h| u8::from_str_radix(h, 16).ok())) {
            (b'%', Some(b)) => {
                out.push(b);
                i += 3;
            }
            (b, _) => {
                out.push(b);
                i += 1;
            }
        }
    }
    String::from_utf8(out).ok()
}

/// A long (data) URI cut for messages.
fn shorten(uri: &str) -> String {
    match uri.char_indices().nth(60) {
        Some((i, _)) => format!("{}…", &uri[..i]),
        None => uri.to_string(),
    }
}

/// glTF's nodes form disjoint trees: no node is its own ancestor, none has two parents, and
/// the scene's roots are nobody's children, listed once. Anything else would recurse forever
/// or bake one node twice into the same texels.
pub(super) fn node_tree(doc: &gltf::Document, scene: &gltf::Scene) -> Result<(), String> {
    let name = |i: usize| {
        let n = doc.nodes().nth(i);
        n.and_then(|n| n.name().map(|s| format!("'{s}' (node {i})")))
            .unwrap_or_else(|| format!("node {i}"))
    };
    let mut parent: Vec<Option<usize>> = vec![None; doc.nodes().len()];
    for node in doc.nodes() {
        let p = node.index();
        for c in node.children().map(|c| c.index()) {
            if c == p {
                return Err(format!("{} lists itself as its own child", name(p)));
            }
            if let Some(q) = parent[c] {
                return Err(format!(
                    "{} has two parents, {} and {} (glTF's nodes form trees: one parent each)",
                    name(c),
                    name(q),
                    name(p)
                ));
            }
            parent[c] = Some(p);
        }
    }
    if let Some(cycle) = find_cycle(&parent) {
        let names: Vec<String> = cycle.into_iter().map(name).collect();
        return Err(format!(
            "nodes {} are each other's ancestors (a cycle)",
            names.join(" → ")
        ));
    }
    let mut roots = Vec::new();
    for root in scene.nodes().map(|n| n.index()) {
        if let Some(p) = parent[root] {
            return Err(format!(
                "{} is a root of the scene and also a child of {}",
                name(root),
                name(p)
            ));
        }
        if roots.contains(&root) {
            return Err(format!(
                "{} is listed twice among the scene's roots",
                name(root)
            ));
        }
        roots.push(root);
    }
    Ok(())
}

/// A cycle among the parent links, in child-to-parent order, if there is one. Each node has
/// at most one parent, so following parents from any node either ends or loops; a node
/// marked as on the current path when met again closes a loop.
fn find_cycle(parent: &[Option<usize>]) -> Option<Vec<usize>> {
    const NEW: u8 = 0;
    const ON_PATH: u8 = 1;
    const DONE: u8 = 2;
    let mut state = vec![NEW; parent.len()];
    for start in 0..parent.len() {
        let mut path = Vec::new();
        let mut at = Some(start);
        while let Some(i) = at.filter(|&i| state[i] != DONE) {
            if state[i] == ON_PATH {
                let from = path.iter().position(|&p| p == i).unwrap_or(0);
                return Some(path[from..].to_vec());
            }
            state[i] = ON_PATH;
            path.push(i);
            at = parent[i];
        }
        for i in path {
            state[i] = DONE;
        }
    }
    None
}

/// Every bufferView inside its buffer, with a byteStride glTF allows (4 to 252): images in
/// a `.glb` are read by slicing views, before any accessor is looked at.
pub(super) fn buffer_views(
    doc: &gltf::Document,
    buffers: &[gltf::buffer::Data],
) -> Result<(), String> {
    for view in doc.views() {
        let buffer = view.buffer().index();
        let have = buffers.get(buffer).map_or(0, |b| b.0.len());
        let end = view.offset().checked_add(view.length());
        if end.map_or(true, |end| end > have) {
            return Err(format!(
                "bufferView {} (byteOffset {}, byteLength {}) ends past the end of buffer {buffer} ({have} bytes)",
                view.index(),
                view.offset(),
                view.length()
            ));
        }
        if let Some(stride) = view.stride() {
            if !(4..=252).contains(&stride) {
                return Err(format!(
                    "bufferView {} has byteStride {stride}; glTF allows 4 to 252",
                    view.index()
                ));
            }
        }
    }
    Ok(())
}

/// What an accessor is read as: the glTF semantic decides which types are allowed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Semantic {
    Position,
    Normal,
    TexCoord(u32),
    Indices,
    /// Any other attribute or morph target: only its layout matters (the baked glTF copies it).
    Other,
}

impl Semantic {
    /// Whether glTF 2.0 (without extensions) allows `t` × `d`, `normalized`, here.
    fn allows(self, t: DataType, d: Dimensions, normalized: bool) -> bool {
        let float = t == DataType::F32 && !normalized;
        match self {
            Semantic::Position | Semantic::Normal => d == Dimensions::Vec3 && float,
            Semantic::TexCoord(_) => {
                let unorm = matches!(t, DataType::U8 | DataType::U16) && normalized;
                d == Dimensions::Vec2 && (float || unorm)
            }
            Semantic::Indices => {
                d == Dimensions::Scalar
                    && matches!(t, DataType::U8 | DataType::U16 | DataType::U32)
                    && !normalized
            }
            Semantic::Other => true,
        }
    }

    /// What [`Self::allows`] allows, for messages.
    fn allowed(self) -> &'static str {
        match self {
            Semantic::Position => {
                "VEC3 of FLOAT (quantized positions, KHR_mesh_quantization, are not read)"
            }
            Semantic::Normal => "VEC3 of FLOAT",
            Semantic::TexCoord(_) => {
                "VEC2 of FLOAT, or of normalized UNSIGNED_BYTE or UNSIGNED_SHORT"
            }
            Semantic::Indices => {
                "SCALAR of UNSIGNED_BYTE, UNSIGNED_SHORT or UNSIGNED_INT, not normalized"
            }
            Semantic::Other => "anything",
        }
    }
}

/// The component and element type of `accessor` are allowed for `semantic`.
pub(super) fn accessor_kind(accessor: &gltf::Accessor, semantic: Semantic) -> Result<(), String> {
    let (t, d, normalized) = (
        accessor.data_type(),
        accessor.dimensions(),
        accessor.normalized(),
    );
    if semantic.allows(t, d, normalized) {
        return Ok(());
    }
    Err(format!(
        "accessor {} is {} of {}{}; glTF allows {}",
        accessor.index(),
        spec_name(d),
        if normalized { "normalized " } else { "" },
        component_name(t),
        semantic.allowed()
    ))
}

/// glTF's own name of an element type, as in the file.
fn spec_name(d: Dimensions) -> &'static str {
    match d {
        Dimensions::Scalar => "SCALAR",
        Dimensions::Vec2 => "VEC2",
        Dimensions::Vec3 => "VEC3",
        Dimensions::Vec4 => "VEC4",
        Dimensions::Mat2 => "MAT2",
        Dimensions::Mat3 => "MAT3",
        Dimensions::Mat4 => "MAT4",
    }
}

/// glTF's name of a component type (the number is what the file says).
fn component_name(t: DataType) -> String {
    let (name, code) = match t {
        DataType::I8 => ("BYTE", 5120),
        DataType::U8 => ("UNSIGNED_BYTE", 5121),
        DataType::I16 => ("SHORT", 5122),
        DataType::U16 => ("UNSIGNED_SHORT", 5123),
        DataType::U32 => ("UNSIGNED_INT", 5125),
        DataType::F32 => ("FLOAT", 5126),
    };
    format!("{name} ({code})")
}

/// `accessor`'s elements lie inside its bufferView (and those of its sparse substitution),
/// at a stride no shorter than an element (a multiple of 4 for vertex attributes), and
/// sparse indices address its elements. Views are checked against their buffers by
/// [`buffer_views`] first.
pub(super) fn accessor_layout(
    accessor: &gltf::Accessor,
    buffers: &[gltf::buffer::Data],
    vertex_attribute: bool,
) -> Result<(), String> {
    let index = accessor.index();
    let element = accessor.size();
    let count = accessor.count();
    match accessor.view() {
        Some(view) => {
            let stride = view.stride().unwrap_or(element);
            if stride < element || (vertex_attribute && view.stride().is_some_and(|s| s % 4 != 0)) {
                return Err(format!(
                    "accessor {index}: bufferView {} has byteStride {stride} for elements of {element} bytes (it must be at least the element's size{})",
                    view.index(),
                    if vertex_attribute { " and a multiple of 4" } else { "" }
                ));
            }
            span_fits(accessor.offset(), count, stride, element, view.length())
                .map_err(|need| format!("accessor {index}: {count} elements of {element} bytes at stride {stride} from byteOffset {} need {need} bytes, but bufferView {} has {}", accessor.offset(), view.index(), view.length()))?;
        }
        None if accessor.sparse().is_none() => {
            return Err(format!(
                "accessor {index} has no bufferView (all zeros), which bundlebake does not read"
            ));
        }
        None => {}
    }
    if let Some(sparse) = accessor.sparse() {
        sparse_layout(&sparse, count, element, buffers)
            .map_err(|e| format!("accessor {index}: sparse {e}"))?;
    }
    Ok(())
}

/// `count` elements of `element` bytes at `stride` from `offset` fit in `length` bytes;
/// else how many bytes they need (saturating).
fn span_fits(
    offset: usize,
    count: usize,
    stride: usize,
    element: usize,
    length: usize,
) -> Result<(), usize> {
    if count == 0 {
        return Ok(());
    }
    let need = (count - 1)
        .checked_mul(stride)
        .and_then(|n| n.checked_add(element))
        .and_then(|n| n.checked_add(offset));
    match need {
        Some(need) if need <= length => Ok(()),
        need => Err(need.unwrap_or(usize::MAX)),
    }
}

/// A sparse substitution's index and value views hold `sparse.count()` entries, and every
/// index is below the accessor's `count`.
fn sparse_layout(
    sparse: &gltf::accessor::sparse::Sparse,
    count: usize,
    element: usize,
    buffers: &[gltf::buffer::Data],
) -> Result<(), String> {
    let n = sparse.count();
    if n == 0 || n > count {
        return Err(format!(
            "count {n} is not between 1 and the accessor's count {count}"
        ));
    }
    let (indices, values) = (sparse.indices(), sparse.values());
    let index_size = indices.index_type().size();
    let (iv, vv) = (indices.view(), values.view());
    for (what, view, offset, size) in [
        ("indices", &iv, indices.offset(), index_size),
        ("values", &vv, values.offset(), element),
    ] {
        let stride = view.stride().unwrap_or(size);
        if stride < size {
            return Err(format!(
                "{what}: bufferView {} has byteStride {stride} for {size}-byte elements",
                view.index()
            ));
        }
        span_fits(offset, n, stride, size, view.length()).map_err(|need| {
            format!(
                "{what}: bufferView {} has {} bytes for {need}",
                view.index(),
                view.length()
            )
        })?;
    }
    let data = &buffers[iv.buffer().index()].0[iv.offset() + indices.offset()..];
    let stride = iv.stride().unwrap_or(index_size);
    for k in 0..n {
        let bytes = &data[k * stride..][..index_size];
        let mut le = [0u8; 4];
        le[..index_size].copy_from_slice(bytes);
        let i = u32::from_le_bytes(le) as usize;
        if i >= count {
            return Err(format!(
                "index {i} (entry {k}) is out of range for {count} elements"
            ));
        }
    }
    Ok(())
}

/// Fails with `what: message` (the caller's file, mesh and primitive).
pub(super) fn named(what: &str, check: Result<(), String>) -> Result<()> {
    match check {
        Ok(()) => Ok(()),
        Err(e) => bail!("{what}: {e}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uris_stay_inside_the_scene_folder() {
        for ok in [
            "a.bin",
            "sub/a.bin",
            "sub/../a.bin",
            "./a%20b.bin",
            "data:application/octet-stream;base64,AA==",
        ] {
            assert!(uri_inside(ok).is_ok(), "{ok}");
        }
        for bad in [
            "../a.bin",
            "sub/../../a.bin",
            "%2e%2e/a.bin",
            "/etc/passwd",
            "file:///etc/passwd",
            "C:\\x.bin",
            "http://x/a.bin",
            "%ff.bin",
            "..\\a.bin",
        ] {
            assert!(uri_inside(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn cycles_are_found_and_trees_are_not() {
        assert_eq!(find_cycle(&[None, Some(0), Some(1)]), None);
        assert_eq!(find_cycle(&[Some(1), Some(0)]).map(|c| c.len()), Some(2));
        assert_eq!(
            find_cycle(&[None, Some(2), Some(3), Some(1)]).map(|c| c.len()),
            Some(3)
        );
    }
}
