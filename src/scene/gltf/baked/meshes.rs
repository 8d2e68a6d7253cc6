//! Generated light-map UVs put back on the input's meshes.
//!
//! Generated UVs belong to an instance (node × primitive), and generation splits vertices at
//! chart seams, so a primitive is rewritten from its instance: every attribute (and morph
//! target) gathered through the instance's vertex map
//! ([`crate::scene::SourcePrimitive::vertices`]), the new `TEXCOORD_1`, and the instance's
//! triangle list as new indices, in local space and in the file's own winding. A mesh that
//! several nodes use gets one copy per node that got generated UVs, since each has its own
//! charts; the first such node keeps the original index when no other node uses the mesh.

use std::collections::{BTreeMap, BTreeSet};

use anyhow::{anyhow, bail, Context as _, Result};
use serde_json::{json, Value};

use super::buffers::{item, Bin};
use crate::scene::{Instance, Scene};

/// What [`rewrite`] changed, for the bake's report.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Rewritten {
    /// Primitives given generated `TEXCOORD_1`.
    pub primitives: usize,
    /// Meshes added because several nodes shared one.
    pub mesh_copies: usize,
}

/// Rewrites the primitives of every instance in a map with generated UVs.
pub(super) fn rewrite(doc: &mut Value, bin: &mut Bin, scene: &Scene) -> Result<Rewritten> {
    let mut by_node: BTreeMap<usize, Vec<&Instance>> = BTreeMap::new();
    for instance in &scene.instances {
        // Meshes without a light map keep their primitives as they are.
        let generated = instance
            .lightmap
            .is_some_and(|m| scene.lightmaps[m].generated_uvs.is_some());
        if let (true, Some(source)) = (generated, &instance.source) {
            by_node.entry(source.node).or_default().push(instance);
        }
    }
    let originals = doc.get("meshes").cloned().unwrap_or(json!([]));
    let users = mesh_users(doc);
    let mut claimed: BTreeSet<usize> = BTreeSet::new();
    let mut out = Rewritten::default();
    for (&node, instances) in &by_node {
        let mesh = instances[0].source.as_ref().map_or(0, |s| s.mesh);
        let mut json = originals
            .get(mesh)
            .cloned()
            .ok_or_else(|| anyhow!("meshes[{mesh}] does not exist"))?;
        for instance in instances {
            rewrite_primitive(doc, bin, &mut json, instance)
                .with_context(|| format!("mesh '{}' (node '{}')", instance.mesh, instance.node))?;
            out.primitives += 1;
        }
        // Only regenerated nodes use the mesh, and none has claimed it yet: rewrite in place.
        let in_place = users[&mesh].iter().all(|n| by_node.contains_key(n)) && claimed.insert(mesh);
        let index = if in_place {
            doc["meshes"][mesh] = json;
            mesh
        } else {
            out.mesh_copies += 1;
            let meshes = doc["meshes"]
                .as_array_mut()
                .ok_or_else(|| anyhow!("no meshes"))?;
            meshes.push(json);
            meshes.len() - 1
        };
        doc["nodes"][node]["mesh"] = json!(index);
    }
    Ok(out)
}

/// Per mesh index, every node of the document that uses it (in any scene or none).
fn mesh_users(doc: &Value) -> BTreeMap<usize, Vec<usize>> {
    let mut users: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    let nodes = doc.get("nodes").and_then(Value::as_array);
    for (n, node) in nodes.into_iter().flatten().enumerate() {
        if let Some(m) = node.get("mesh").and_then(Value::as_u64) {
            users.entry(m as usize).or_default().push(n);
        }
    }
    users
}

/// Primitive `instance.source.primitive` of `mesh` (its JSON) rebuilt from the instance.
fn rewrite_primitive(
    doc: &mut Value,
    bin: &mut Bin,
    mesh: &mut Value,
    instance: &Instance,
) -> Result<()> {
    let source = instance
        .source
        .as_ref()
        .ok_or_else(|| anyhow!("the instance has no source primitive"))?;
    if source.vertices.len() != instance.lightmap_uvs.len() {
        bail!(
            "{} source vertices for {} light-map UVs",
            source.vertices.len(),
            instance.lightmap_uvs.len()
        );
    }
    let mut primitive = mesh
        .get("primitives")
        .and_then(|p| p.get(source.primitive))
        .cloned()
        .ok_or_else(|| anyhow!("primitive {} does not exist", source.primitive))?;
    let mut attributes = gathered(doc, bin, &primitive["attributes"], &source.vertices)?;
    if !attributes.contains_key("TEXCOORD_0") {
        // glTF numbers each attribute set from 0, so TEXCOORD_1 needs a TEXCOORD_0: zeros,
        // which is what the loader read for the missing set (textures and height maps).
        let zeros = vec![glam::Vec2::ZERO; source.vertices.len()];
        attributes.insert("TEXCOORD_0".into(), json!(bin.push_uvs(doc, &zeros)));
    }
    attributes.insert(
        "TEXCOORD_1".into(),
        json!(bin.push_uvs(doc, &instance.lightmap_uvs)),
    );
    primitive["attributes"] = Value::Object(attributes);
    if let Some(targets) = primitive.get("targets").and_then(Value::as_array).cloned() {
        let targets: Vec<Value> = targets
            .iter()
            .map(|t| gathered(doc, bin, t, &source.vertices).map(Value::Object))
            .collect::<Result<_>>()
            .context("morph targets")?;
        primitive["targets"] = Value::Array(targets);
    }
    let mut indices = instance.indices.clone();
    if source.mirrored {
        // The loader turned these to keep the front face under the mirroring transform;
        // glTF renderers do that themselves, so the file keeps its own winding.
        indices.chunks_exact_mut(3).for_each(|t| t.swap(1, 2));
    }
    primitive["indices"] = json!(bin.push_indices(doc, &indices));
    // Strips and fans were triangulated by the loader.
    primitive["mode"] = json!(4);
    mesh["primitives"][source.primitive] = primitive;
    Ok(())
}

/// Every accessor of an attribute map (a primitive's `attributes` or a morph target),
/// except `TEXCOORD_1`, gathered through `vertices` into new accessors.
fn gathered(
    doc: &mut Value,
    bin: &mut Bin,
    attributes: &Value,
    vertices: &[u32],
) -> Result<serde_json::Map<String, Value>> {
    let mut out = serde_json::Map::new();
    let Some(map) = attributes.as_object() else {
        return Ok(out);
    };
    for (semantic, accessor) in map {
        if semantic == "TEXCOORD_1" {
            continue;
        }
        let index = accessor
            .as_u64()
            .ok_or_else(|| anyhow!("attribute {semantic} is not an accessor index"))?;
        item(doc, "accessors", index as usize)?;
        let raw = bin
            .read(doc, index as usize)
            .with_context(|| format!("attribute {semantic}"))?;
        let elements = raw
            .gather(vertices)
            .with_context(|| format!("attribute {semantic}"))?;
        // glTF requires bounds on POSITION (morph targets' too).
        let bounds = raw.has_bounds || semantic == "POSITION";
        out.insert(
            semantic.clone(),
            json!(bin.push_attribute(doc, &raw, &elements, bounds)),
        );
    }
    Ok(out)
}
