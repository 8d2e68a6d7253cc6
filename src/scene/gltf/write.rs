//! [`SceneBuilder`] to glTF 2.0: `.gltf` with its buffer embedded as a base64 data URI, or
//! `.glb`.
//!
//! The document is a typed [`gltf_json::Root`], the same schema types the loader's `gltf`
//! crate parses, so a misspelt key or a wrong nesting is a compile error rather than a file
//! that loads with a silently ignored field. Numbers stay exact: `f32` fields serialize with
//! their shortest decimal form (`0.278`), which reads back to the same `f32`; `-0.0` is
//! written as `0.0`. One buffer holds every accessor, each buffer view 4-byte aligned.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Context as _;
use gltf_json::accessor::{self, Accessor, ComponentType, GenericComponentType};
use gltf_json::buffer::{self, Target};
use gltf_json::extensions::material::{EmissiveStrength, EmissiveStrengthFactor};
use gltf_json::extensions::scene::khr_lights_punctual as punctual;
use gltf_json::material::{EmissiveFactor, PbrBaseColorFactor, PbrMetallicRoughness};
use gltf_json::material::{Material, StrengthFactor};
use gltf_json::mesh::{Mesh, Mode, Primitive, Semantic};
use gltf_json::scene::{Node, Scene, UnitQuaternion};
use gltf_json::validation::{Checked::Valid, USize64};
use gltf_json::{camera, extensions, image, texture, Extras, Index, Root};
use serde_json::value::RawValue;
use serde_json::Value;

use crate::scene::builder::{
    nums, split_emission, CameraDesc, LightDesc, MaterialDesc, MeshDesc, NodeDesc, SceneBuilder,
    GENERATOR,
};

const GLB_MAGIC: u32 = 0x4654_6C67;
const GLB_CHUNK_JSON: u32 = 0x4E4F_534A;
const GLB_CHUNK_BIN: u32 = 0x004E_4942;

/// The writer as methods of the builder (here rather than in `builder.rs`, so the builder
/// does not depend on its writer).
impl SceneBuilder {
    /// The glTF document with its single buffer embedded as a base64 data URI, as JSON.
    ///
    /// # Panics
    /// If a child index is out of range or a node has two parents (or is its own ancestor).
    pub fn to_gltf_json(&self) -> Value {
        to_value(self)
    }

    /// Writes pretty-printed `.gltf` JSON to `path` (through `path.tmp` and a rename).
    pub fn write_gltf(&self, path: &Path) -> anyhow::Result<()> {
        write_gltf(self, path)
    }

    /// Writes a binary `.glb` container (JSON chunk + BIN chunk) to `path` (through `path.tmp`
    /// and a rename).
    pub fn write_glb(&self, path: &Path) -> anyhow::Result<()> {
        write_glb(self, path)
    }

    /// The `.glb` bytes.
    pub fn to_glb(&self) -> Vec<u8> {
        to_glb(self)
    }
}

/// The `.gltf` document as JSON (as it would be read back from the file).
pub fn to_value(scene: &SceneBuilder) -> Value {
    let text = gltf_root(scene).to_vec().expect("glTF JSON serializes");
    serde_json::from_slice(&text).expect("glTF JSON parses back")
}

/// Writes pretty-printed `.gltf` JSON to `path` (through `path.tmp` and a rename).
pub fn write_gltf(scene: &SceneBuilder, path: &Path) -> anyhow::Result<()> {
    let mut text = gltf_root(scene)
        .to_vec_pretty()
        .context("serializing glTF JSON")?;
    text.push(b'\n');
    write_atomic(path, &text)
}

/// Writes a binary `.glb` container to `path` (through `path.tmp` and a rename).
pub fn write_glb(scene: &SceneBuilder, path: &Path) -> anyhow::Result<()> {
    write_atomic(path, &to_glb(scene))
}

/// The document with buffer 0 embedded as a base64 data URI.
fn gltf_root(scene: &SceneBuilder) -> Root {
    let (mut root, bin) = build(scene);
    if !bin.is_empty() {
        let uri = format!(
            "data:application/octet-stream;base64,{}",
            base64::encode(&bin)
        );
        root.buffers = vec![buffer_of(bin.len(), Some(uri))];
    }
    root
}

/// The `.glb` bytes: a JSON chunk and, if there is geometry, a BIN chunk.
pub fn to_glb(scene: &SceneBuilder) -> Vec<u8> {
    let (mut root, mut bin) = build(scene);
    if !bin.is_empty() {
        root.buffers = vec![buffer_of(bin.len(), None)];
    }
    let mut json_bytes = root.to_vec().expect("glTF JSON serializes");
    while json_bytes.len() % 4 != 0 {
        json_bytes.push(b' ');
    }
    while bin.len() % 4 != 0 {
        bin.push(0);
    }
    let mut total = 12 + 8 + json_bytes.len();
    if !bin.is_empty() {
        total += 8 + bin.len();
    }
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(&GLB_MAGIC.to_le_bytes());
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json_bytes.len() as u32).to_le_bytes());
    out.extend_from_slice(&GLB_CHUNK_JSON.to_le_bytes());
    out.extend_from_slice(&json_bytes);
    if !bin.is_empty() {
        out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
        out.extend_from_slice(&GLB_CHUNK_BIN.to_le_bytes());
        out.extend_from_slice(&bin);
    }
    debug_assert_eq!(out.len(), total);
    out
}

/// The document without `buffers`, and the binary buffer its accessors refer to (buffer 0).
// The extension structs grow fields when another crate in the build enables more gltf-json
// extensions (cargo unifies features); `..Default::default()` keeps this compiling then.
#[allow(clippy::needless_update)]
fn build(s: &SceneBuilder) -> (Root, Vec<u8>) {
    let mut root = Root {
        asset: gltf_json::Asset {
            generator: Some(GENERATOR.into()),
            ..Default::default()
        },
        scene: Some(Index::new(0)),
        scenes: vec![Scene {
            extensions: None,
            extras: Default::default(),
            name: None,
            nodes: s.roots().into_iter().map(index).collect(),
        }],
        ..Default::default()
    };
    let mut bin = Vec::new();
    for m in &s.meshes {
        let mesh = mesh(&mut root, &mut bin, m);
        root.meshes.push(mesh);
    }
    root.materials = s.materials.iter().map(material).collect();
    if root.materials.iter().any(|m| m.extensions.is_some()) {
        root.extensions_used
            .push("KHR_materials_emissive_strength".into());
    }
    root.nodes = s
        .nodes
        .iter()
        .zip(&s.node_camera)
        .zip(&s.node_light)
        .map(|((n, &camera), &light)| node(n, camera, light))
        .collect();
    root.cameras = s.cameras.iter().map(camera).collect();
    root.images = s.textures.iter().map(|png| png_image(png)).collect();
    root.textures = (0..s.textures.len()).map(texture_of).collect();
    if !s.lights.is_empty() {
        root.extensions_used.push("KHR_lights_punctual".into());
        root.extensions = Some(extensions::root::Root {
            khr_lights_punctual: Some(extensions::root::KhrLightsPunctual {
                lights: s.lights.iter().map(light).collect(),
            }),
            ..Default::default()
        });
    }
    if !s.root_extras.is_empty() {
        root.extras = extras(&serde_json::json!({ "bundlebake": s.root_extras }));
    }
    (root, bin)
}

/// One mesh as one triangle primitive, its attributes appended to `bin`.
fn mesh(root: &mut Root, bin: &mut Vec<u8>, m: &MeshDesc) -> Mesh {
    let mut attributes = BTreeMap::new();
    let (min, max) = bounds(&m.positions);
    let vec3 = accessor::Type::Vec3;
    let pos = push_accessor(root, bin, &floats(&m.positions), m.positions.len(), vec3);
    root.accessors[pos.value()].min = Some(nums(&min));
    root.accessors[pos.value()].max = Some(nums(&max));
    attributes.insert(Valid(Semantic::Positions), pos);
    if let Some(normals) = &m.normals {
        let a = push_accessor(root, bin, &floats(normals), normals.len(), vec3);
        attributes.insert(Valid(Semantic::Normals), a);
    }
    for (set, uv) in [(0, &m.uv0), (1, &m.uv1)] {
        if let Some(uv) = uv {
            let a = push_accessor(root, bin, &floats(uv), uv.len(), accessor::Type::Vec2);
            attributes.insert(Valid(Semantic::TexCoords(set)), a);
        }
    }
    let idx_bytes: Vec<u8> = m.indices.iter().flat_map(|i| i.to_le_bytes()).collect();
    let indices = push_view(
        bin,
        &mut root.buffer_views,
        &idx_bytes,
        Target::ElementArrayBuffer,
    );
    root.accessors.push(accessor_of(
        indices,
        m.indices.len(),
        ComponentType::U32,
        accessor::Type::Scalar,
    ));
    Mesh {
        extensions: None,
        extras: Default::default(),
        name: Some(m.name.clone()),
        primitives: vec![Primitive {
            attributes,
            extensions: None,
            extras: Default::default(),
            indices: Some(index(root.accessors.len() - 1)),
            material: Some(index(m.material)),
            mode: Valid(Mode::Triangles),
            targets: None,
        }],
        weights: None,
    }
}

/// A Lambertian material: base colour, metallic 0, roughness 1, emission split into
/// `emissiveFactor` and `KHR_materials_emissive_strength`.
// See `build` for why `..Default::default()` stays.
#[allow(clippy::needless_update)]
fn material(m: &MaterialDesc) -> Material {
    let [r, g, b] = m.albedo;
    let (factor, strength) = split_emission(m.emission);
    Material {
        name: Some(m.name.clone()),
        pbr_metallic_roughness: PbrMetallicRoughness {
            base_color_factor: PbrBaseColorFactor([r, g, b, 1.0].map(exact)),
            base_color_texture: m.base_color_texture.map(texture_info),
            metallic_factor: StrengthFactor(0.0),
            roughness_factor: StrengthFactor(1.0),
            ..Default::default()
        },
        emissive_factor: EmissiveFactor(factor.map(exact)),
        emissive_texture: m.emissive_texture.map(texture_info),
        normal_texture: m.normal_texture.map(|(texture, scale)| {
            gltf_json::material::NormalTexture {
                index: index(texture),
                scale: exact(scale),
                tex_coord: 0,
                extensions: None,
                extras: Default::default(),
            }
        }),
        double_sided: m.double_sided,
        alpha_mode: Valid(match m.alpha_cutoff {
            Some(_) => gltf_json::material::AlphaMode::Mask,
            None => gltf_json::material::AlphaMode::Opaque,
        }),
        alpha_cutoff: m
            .alpha_cutoff
            .map(|c| gltf_json::material::AlphaCutoff(exact(c))),
        extensions: strength.map(|s| extensions::material::Material {
            emissive_strength: Some(EmissiveStrength {
                emissive_strength: EmissiveStrengthFactor(exact(s)),
            }),
            ..Default::default()
        }),
        extras: m.extras.as_ref().and_then(extras),
        ..Default::default()
    }
}

/// A node; the identity parts of its transform are left out, its light map goes to
/// `extras.bundlebake`.
fn node(n: &NodeDesc, camera: Option<usize>, light: Option<usize>) -> Node {
    let mut bb = serde_json::Map::new();
    if n.no_lightmap {
        bb.insert("lightmap".into(), false.into());
    } else if let Some(lm) = &n.lightmap {
        bb.insert("lightmap".into(), lm.clone().into());
    }
    if let Some(res) = n.lightmap_res {
        bb.insert("lightmap_res".into(), res.into());
    }
    Node {
        name: Some(n.name.clone()),
        mesh: n.mesh.map(index),
        camera: camera.map(index),
        translation: (n.translation != [0.0; 3]).then(|| n.translation.map(exact)),
        rotation: (n.rotation != [0.0, 0.0, 0.0, 1.0])
            .then(|| UnitQuaternion(n.rotation.map(exact))),
        scale: (n.scale != [1.0; 3]).then(|| n.scale.map(exact)),
        children: (!n.children.is_empty()).then(|| n.children.iter().copied().map(index).collect()),
        extensions: light.map(|light| extensions::scene::Node {
            khr_lights_punctual: Some(punctual::KhrLightsPunctual {
                light: index(light),
            }),
        }),
        extras: if bb.is_empty() {
            None
        } else {
            extras(&serde_json::json!({ "bundlebake": bb }))
        },
        ..Default::default()
    }
}

fn light(l: &LightDesc) -> punctual::Light {
    let kind = match l.kind {
        "directional" => punctual::Type::Directional,
        "spot" => punctual::Type::Spot,
        "point" => punctual::Type::Point,
        other => panic!("light {:?}: unknown kind {other:?}", l.name),
    };
    punctual::Light {
        color: l.color.map(exact),
        extensions: None,
        extras: Default::default(),
        intensity: exact(l.intensity),
        name: Some(l.name.clone()),
        range: l.range.map(exact),
        spot: l.cone.map(|(inner, outer)| punctual::Spot {
            inner_cone_angle: exact(inner),
            outer_cone_angle: exact(outer),
        }),
        type_: Valid(kind),
    }
}

fn camera(c: &CameraDesc) -> camera::Camera {
    camera::Camera {
        name: Some(c.name.clone()),
        orthographic: None,
        perspective: Some(camera::Perspective {
            aspect_ratio: c.aspect_ratio.map(exact),
            yfov: exact(c.yfov),
            zfar: c.zfar.map(exact),
            znear: exact(c.znear),
            extensions: None,
            extras: Default::default(),
        }),
        type_: Valid(camera::Type::Perspective),
        extensions: None,
        extras: Default::default(),
    }
}

fn png_image(png: &[u8]) -> image::Image {
    image::Image {
        buffer_view: None,
        mime_type: None,
        name: None,
        uri: Some(format!("data:image/png;base64,{}", base64::encode(png))),
        extensions: None,
        extras: Default::default(),
    }
}

/// A material's reference to texture `texture`, read with TEXCOORD_0.
fn texture_info(texture: usize) -> texture::Info {
    texture::Info {
        index: index(texture),
        tex_coord: 0,
        extensions: None,
        extras: Default::default(),
    }
}

fn texture_of(image: usize) -> texture::Texture {
    texture::Texture {
        name: None,
        sampler: None,
        source: index(image),
        extensions: None,
        extras: Default::default(),
    }
}

fn buffer_of(byte_length: usize, uri: Option<String>) -> buffer::Buffer {
    buffer::Buffer {
        byte_length: USize64::from(byte_length),
        name: None,
        uri,
        extensions: None,
        extras: Default::default(),
    }
}

/// Appends `data` (4-byte aligned) as a new vertex buffer view plus an `f32` accessor of
/// `count` elements; returns the accessor.
fn push_accessor(
    root: &mut Root,
    bin: &mut Vec<u8>,
    data: &[u8],
    count: usize,
    ty: accessor::Type,
) -> Index<Accessor> {
    let view = push_view(bin, &mut root.buffer_views, data, Target::ArrayBuffer);
    root.accessors
        .push(accessor_of(view, count, ComponentType::F32, ty));
    index(root.accessors.len() - 1)
}

/// Appends `data` to `bin` at the next 4-byte boundary as a new buffer view.
fn push_view(
    bin: &mut Vec<u8>,
    views: &mut Vec<buffer::View>,
    data: &[u8],
    target: Target,
) -> Index<buffer::View> {
    while bin.len() % 4 != 0 {
        bin.push(0);
    }
    views.push(buffer::View {
        buffer: Index::new(0),
        byte_length: USize64::from(data.len()),
        byte_offset: Some(USize64::from(bin.len())),
        byte_stride: None,
        name: None,
        target: Some(Valid(target)),
        extensions: None,
        extras: Default::default(),
    });
    bin.extend_from_slice(data);
    index(views.len() - 1)
}

fn accessor_of(
    view: Index<buffer::View>,
    count: usize,
    component: ComponentType,
    ty: accessor::Type,
) -> Accessor {
    Accessor {
        buffer_view: Some(view),
        byte_offset: None,
        count: USize64::from(count),
        component_type: Valid(GenericComponentType(component)),
        extensions: None,
        extras: Default::default(),
        type_: Valid(ty),
        min: None,
        max: None,
        name: None,
        normalized: false,
        sparse: None,
    }
}

/// A glTF index from a builder index (the builder checked it refers to something).
fn index<T>(i: usize) -> Index<T> {
    Index::new(u32::try_from(i).expect("glTF indices fit in u32"))
}

/// `-0.0` as `0.0`, so that files do not carry signed zeros the scenes never meant.
fn exact(x: f32) -> f32 {
    if x == 0.0 {
        0.0
    } else {
        x
    }
}

/// A JSON value as glTF `extras`.
fn extras(value: &Value) -> Extras {
    let text = serde_json::to_string(value).expect("JSON serializes");
    Some(RawValue::from_string(text).expect("serialized JSON is valid"))
}

fn floats<const N: usize>(v: &[[f32; N]]) -> Vec<u8> {
    v.iter()
        .flat_map(|a| a.iter().flat_map(|f| f.to_le_bytes()))
        .collect()
}

fn bounds(p: &[[f32; 3]]) -> ([f32; 3], [f32; 3]) {
    let mut min = [f32::INFINITY; 3];
    let mut max = [f32::NEG_INFINITY; 3];
    for q in p {
        for k in 0..3 {
            min[k] = min[k].min(q[k]);
            max[k] = max[k].max(q[k]);
        }
    }
    (min, max)
}

fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = std::path::PathBuf::from(tmp);
    std::fs::write(&tmp, bytes).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path)
        .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))
}
