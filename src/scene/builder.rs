//! Describing glTF 2.0 scenes from code.
//!
//! The scenes used by the tests, the ones in the `scenes/` folder and the examples are all
//! generated from code rather than modelled in a DCC tool, so that analytic scenes are exact
//! (corner positions, normals and light-map charts are exactly what the doc comments say) and
//! reproducible byte for byte.
//!
//! This module holds only the description: [`SceneBuilder`] collects [`MaterialDesc`],
//! [`MeshDesc`], [`NodeDesc`], cameras and lights and checks indices as they are added, so a
//! mistake panics where it is made. Turning that into a file is [`super::gltf::write`]'s job
//! (typed `gltf-json`, `.gltf` with an embedded buffer or `.glb`). The geometry helpers
//! ([`super::geometry`]) and the chart packer ([`super::charts`]) live in files of their own;
//! they are re-exported here because every scene-writing caller wants all three.
//!
//! Bake parameters live in `extras.bundlebake`: on the glTF root (`environment`, ...) and on
//! nodes (`lightmap`, `lightmap_res`).

use serde_json::{Map, Value};

pub use super::charts::{
    chart_quads, fit_texels_per_unit, pack_charts, quad_uvs, ChartPacker, ChartedQuads,
};
pub use super::geometry::{
    box_faces, look_at_rotation, orient_quad, quad, quad_normal, reverse_quad,
};

/// Generator string written to `asset.generator`.
pub const GENERATOR: &str = "bundlebake scene builder";

// ---------------------------------------------------------------------------------------------
// Scene description
// ---------------------------------------------------------------------------------------------

/// A diffuse (Lambertian) material, optionally emissive.
#[derive(Clone, Debug)]
pub struct MaterialDesc {
    pub name: String,
    /// Diffuse reflectance, written as `pbrMetallicRoughness.baseColorFactor` `[r, g, b, 1]`
    /// with `metallicFactor` 0 and `roughnessFactor` 1.
    pub albedo: [f32; 3],
    /// Emitted radiance (W sr^-1 m^-2 per channel, not clamped to 1). Written as
    /// `emissiveFactor` plus `KHR_materials_emissive_strength` when a component exceeds 1.
    pub emission: [f32; 3],
    pub double_sided: bool,
    /// Written verbatim as the material's `extras`.
    pub extras: Option<Value>,
    /// glTF texture index (from [`SceneBuilder::rgb_texture`]) written as
    /// `baseColorTexture`, read with TEXCOORD_0; `albedo` is then its factor.
    pub base_color_texture: Option<usize>,
    /// Likewise `emissiveTexture`, with `emission` its factor.
    pub emissive_texture: Option<usize>,
    /// `normalTexture` (a texture of [`SceneBuilder::rgb_texture`], read linear) and its
    /// `scale`, with TEXCOORD_0.
    pub normal_texture: Option<(usize, f32)>,
    /// `alphaMode: MASK` with this `alphaCutoff` (the alpha is the base colour texture's).
    pub alpha_cutoff: Option<f32>,
}

impl MaterialDesc {
    /// A single-sided, non-emissive diffuse material.
    pub fn diffuse(name: impl Into<String>, albedo: [f32; 3]) -> Self {
        Self {
            name: name.into(),
            albedo,
            emission: [0.0; 3],
            double_sided: false,
            extras: None,
            base_color_texture: None,
            emissive_texture: None,
            normal_texture: None,
            alpha_cutoff: None,
        }
    }

    /// A single-sided diffuse material emitting radiance `emission`.
    pub fn emissive(name: impl Into<String>, albedo: [f32; 3], emission: [f32; 3]) -> Self {
        Self {
            emission,
            ..Self::diffuse(name, albedo)
        }
    }
}

/// One triangle mesh (written as one glTF primitive).
#[derive(Clone, Debug)]
pub struct MeshDesc {
    pub name: String,
    pub positions: Vec<[f32; 3]>,
    pub normals: Option<Vec<[f32; 3]>>,
    pub uv0: Option<Vec<[f32; 2]>>,
    /// Light-map UVs (`TEXCOORD_1`).
    pub uv1: Option<Vec<[f32; 2]>>,
    /// Triangle list, counter-clockwise front faces.
    pub indices: Vec<u32>,
    /// Index returned by [`SceneBuilder::material`].
    pub material: usize,
}

/// A node. `Default` is the identity transform (not the all-zero derive).
#[derive(Clone, Debug)]
pub struct NodeDesc {
    pub name: String,
    pub mesh: Option<usize>,
    pub translation: [f32; 3],
    /// Quaternion `[x, y, z, w]`; identity `[0, 0, 0, 1]`.
    pub rotation: [f32; 4],
    pub scale: [f32; 3],
    /// Light-map (atlas) name, `extras.bundlebake.lightmap`. Nodes with the same name share
    /// one atlas.
    pub lightmap: Option<String>,
    /// Atlas resolution in texels (square), `extras.bundlebake.lightmap_res`.
    pub lightmap_res: Option<u32>,
    /// Writes `extras.bundlebake.lightmap: false` (no light map; `lightmap` is then not
    /// written).
    pub no_lightmap: bool,
    /// Node indices returned by [`SceneBuilder::node`]; may refer to nodes added later.
    pub children: Vec<usize>,
}

impl Default for NodeDesc {
    fn default() -> Self {
        Self {
            name: String::new(),
            mesh: None,
            translation: [0.0; 3],
            rotation: [0.0, 0.0, 0.0, 1.0],
            scale: [1.0; 3],
            lightmap: None,
            lightmap_res: None,
            no_lightmap: false,
            children: Vec::new(),
        }
    }
}

impl NodeDesc {
    /// A node with the identity transform, no light map and no children.
    pub fn new(name: impl Into<String>, mesh: Option<usize>) -> Self {
        Self {
            name: name.into(),
            mesh,
            ..Self::default()
        }
    }

    /// Sets `lightmap` and `lightmap_res`.
    pub fn with_lightmap(mut self, lightmap: impl Into<String>, res: u32) -> Self {
        self.lightmap = Some(lightmap.into());
        self.lightmap_res = Some(res);
        self
    }

    /// Marks the node as baked without a light map (`"lightmap": false`): it occludes and
    /// emits, and reflects nothing.
    pub fn without_lightmap(mut self) -> Self {
        self.no_lightmap = true;
        self
    }
}

/// A glTF perspective camera (attached to a node by [`SceneBuilder::camera`]).
#[derive(Clone, Debug)]
pub struct CameraDesc {
    pub name: String,
    /// Vertical field of view in radians.
    pub yfov: f32,
    pub aspect_ratio: Option<f32>,
    pub znear: f32,
    /// `None` = infinite projection.
    pub zfar: Option<f32>,
}

/// A `KHR_lights_punctual` light (attached to a node by [`SceneBuilder::light`]; it shines
/// along the node's local -Z).
#[derive(Clone, Debug)]
pub struct LightDesc {
    pub name: String,
    /// `"directional"`, `"point"` or `"spot"`.
    pub kind: &'static str,
    pub color: [f32; 3],
    /// Candela (point, spot) or lux (directional).
    pub intensity: f32,
    pub range: Option<f32>,
    /// Spot cone half-angles (radians): inner, outer.
    pub cone: Option<(f32, f32)>,
}

impl LightDesc {
    pub fn point(name: impl Into<String>, color: [f32; 3], candela: f32) -> Self {
        Self {
            name: name.into(),
            kind: "point",
            color,
            intensity: candela,
            range: None,
            cone: None,
        }
    }

    pub fn spot(
        name: impl Into<String>,
        color: [f32; 3],
        candela: f32,
        inner: f32,
        outer: f32,
    ) -> Self {
        Self {
            kind: "spot",
            cone: Some((inner, outer)),
            ..Self::point(name, color, candela)
        }
    }

    pub fn directional(name: impl Into<String>, color: [f32; 3], lux: f32) -> Self {
        Self {
            kind: "directional",
            ..Self::point(name, color, lux)
        }
    }
}

/// Collects materials, meshes and nodes and writes them as glTF 2.0.
///
/// Add materials before the meshes that use them, and meshes before the nodes that use them
/// (`mesh()` and `node()` check the indices and panic otherwise). Nodes that are nobody's
/// child are the roots of the default scene.
#[derive(Clone, Debug, Default)]
pub struct SceneBuilder {
    pub(super) materials: Vec<MaterialDesc>,
    pub(super) meshes: Vec<MeshDesc>,
    pub(super) nodes: Vec<NodeDesc>,
    pub(super) node_camera: Vec<Option<usize>>,
    pub(super) cameras: Vec<CameraDesc>,
    pub(super) node_light: Vec<Option<usize>>,
    pub(super) lights: Vec<LightDesc>,
    /// PNG images (embedded as data URIs), one glTF texture each.
    pub(super) textures: Vec<Vec<u8>>,
    pub(super) root_extras: Map<String, Value>,
}

impl SceneBuilder {
    pub fn new() -> Self {
        Self::default()
    }

    /// Sets the constant environment radiance: root `extras.bundlebake.environment = [r, g, b]`.
    /// A scene without it has a black environment.
    pub fn environment(&mut self, rgb: [f32; 3]) -> &mut Self {
        self.root_extra("environment", nums(&rgb))
    }

    /// Sets root `extras.bundlebake.<key> = value` (replacing an earlier value).
    pub fn root_extra(&mut self, key: &str, value: Value) -> &mut Self {
        self.root_extras.insert(key.to_owned(), value);
        self
    }

    /// Adds a material and returns its index.
    pub fn material(&mut self, m: MaterialDesc) -> usize {
        self.materials.push(m);
        self.materials.len() - 1
    }

    /// Adds a mesh and returns its index.
    ///
    /// # Panics
    /// If attribute lengths differ from `positions.len()`, the mesh is empty, the index count is
    /// not a multiple of 3, an index is out of range or the material does not exist yet.
    pub fn mesh(&mut self, m: MeshDesc) -> usize {
        let n = m.positions.len();
        assert!(n > 0, "mesh {:?}: no positions", m.name);
        if let Some(normals) = &m.normals {
            assert_eq!(normals.len(), n, "mesh {:?}: normals length", m.name);
        }
        if let Some(uv) = &m.uv0 {
            assert_eq!(uv.len(), n, "mesh {:?}: uv0 length", m.name);
        }
        if let Some(uv) = &m.uv1 {
            assert_eq!(uv.len(), n, "mesh {:?}: uv1 length", m.name);
        }
        assert!(
            !m.indices.is_empty() && m.indices.len() % 3 == 0,
            "mesh {:?}: index count {} is not a positive multiple of 3",
            m.name,
            m.indices.len()
        );
        if let Some(&bad) = m.indices.iter().find(|&&i| i as usize >= n) {
            panic!("mesh {:?}: index {bad} out of range ({n} vertices)", m.name);
        }
        assert!(
            m.material < self.materials.len(),
            "mesh {:?}: material {} does not exist",
            m.name,
            m.material
        );
        self.meshes.push(m);
        self.meshes.len() - 1
    }

    /// Adds a node and returns its index.
    ///
    /// # Panics
    /// If `n.mesh` does not exist yet.
    pub fn node(&mut self, n: NodeDesc) -> usize {
        if let Some(mesh) = n.mesh {
            assert!(
                mesh < self.meshes.len(),
                "node {:?}: mesh {mesh} does not exist",
                n.name
            );
        }
        self.nodes.push(n);
        self.node_camera.push(None);
        self.node_light.push(None);
        self.nodes.len() - 1
    }

    /// Adds an 8-bit greyscale texture (`values` row by row, row 0 at v = 0), embedded as a
    /// PNG data URI; returns its glTF texture index.
    pub fn grey_texture(&mut self, width: u32, height: u32, values: &[u8]) -> usize {
        self.png_texture(width, height, png::ColorType::Grayscale, values)
    }

    /// Adds an 8-bit sRGB colour texture (`rgb` row by row, three bytes a pixel, row 0 at
    /// v = 0), embedded as a PNG data URI; returns its glTF texture index.
    pub fn rgb_texture(&mut self, width: u32, height: u32, rgb: &[u8]) -> usize {
        self.png_texture(width, height, png::ColorType::Rgb, rgb)
    }

    /// Adds an 8-bit sRGB colour texture with linear alpha (`rgba`, four bytes a pixel).
    pub fn rgba_texture(&mut self, width: u32, height: u32, rgba: &[u8]) -> usize {
        self.png_texture(width, height, png::ColorType::Rgba, rgba)
    }

    fn png_texture(
        &mut self,
        width: u32,
        height: u32,
        color: png::ColorType,
        data: &[u8],
    ) -> usize {
        let pixels = (width * height) as usize;
        assert_eq!(data.len(), color.samples() * pixels, "texture size");
        let mut bytes = Vec::new();
        {
            let mut encoder = png::Encoder::new(&mut bytes, width, height);
            encoder.set_color(color);
            encoder.set_depth(png::BitDepth::Eight);
            let mut writer = encoder.write_header().expect("PNG header");
            writer.write_image_data(data).expect("PNG data");
        }
        self.textures.push(bytes);
        self.textures.len() - 1
    }

    /// Adds a node carrying a punctual light and returns the node index. Lights shine along
    /// the node's local -z; see [`look_at_rotation`].
    pub fn light(&mut self, light: LightDesc, node: NodeDesc) -> usize {
        self.lights.push(light);
        let index = self.node(node);
        self.node_light[index] = Some(self.lights.len() - 1);
        index
    }

    /// Adds a node carrying a perspective camera and returns the node index. glTF cameras look
    /// along the node's local -z with +y up; see [`look_at_rotation`].
    pub fn camera(&mut self, camera: CameraDesc, node: NodeDesc) -> usize {
        self.cameras.push(camera);
        let index = self.node(node);
        self.node_camera[index] = Some(self.cameras.len() - 1);
        index
    }

    pub fn nodes(&self) -> &[NodeDesc] {
        &self.nodes
    }

    /// The nodes to change after a library scene built them (a test that drops their
    /// `lightmap_res`, say, to have the loader size generated maps by texel size).
    pub fn nodes_mut(&mut self) -> &mut [NodeDesc] {
        &mut self.nodes
    }

    pub fn meshes(&self) -> &[MeshDesc] {
        &self.meshes
    }

    pub fn materials(&self) -> &[MaterialDesc] {
        &self.materials
    }

    /// Nodes that are nobody's child, in index order; checks the hierarchy is a forest.
    pub(super) fn roots(&self) -> Vec<usize> {
        let n = self.nodes.len();
        let mut parent = vec![None; n];
        for (i, node) in self.nodes.iter().enumerate() {
            for &c in &node.children {
                assert!(c < n, "node {:?}: child {c} does not exist", node.name);
                assert!(
                    parent[c].is_none(),
                    "node {c} has two parents ({} and {i})",
                    parent[c].unwrap_or(0)
                );
                parent[c] = Some(i);
            }
        }
        // Every node must reach a root (no cycles).
        for start in 0..n {
            let mut cur = start;
            let mut steps = 0;
            while let Some(p) = parent[cur] {
                cur = p;
                steps += 1;
                assert!(
                    steps <= n,
                    "node hierarchy has a cycle through node {start}"
                );
            }
        }
        (0..n).filter(|&i| parent[i].is_none()).collect()
    }
}

/// Splits emitted radiance into glTF `emissiveFactor` and an optional
/// `KHR_materials_emissive_strength`: if the largest component `m` is at most 1 the factor is
/// the radiance itself; otherwise factor = radiance / m and strength = m.
pub fn split_emission(emission: [f32; 3]) -> ([f32; 3], Option<f32>) {
    let m = emission[0].max(emission[1]).max(emission[2]);
    if m <= 1.0 {
        (emission, None)
    } else {
        (emission.map(|c| c / m), Some(m))
    }
}
/// An `f32` as the JSON number with its shortest decimal form (`0.278`, not
/// `0.27799999713897705`), which reads back to the same `f32`; `-0.0` is written as `0.0`.
pub fn num(x: f32) -> Value {
    let x = if x == 0.0 { 0.0 } else { x };
    let v: f64 = x.to_string().parse().expect("f32 formats as a number");
    serde_json::Number::from_f64(v).map_or(Value::Null, Value::Number)
}

/// A slice of `f32` as a JSON array of [`num`]s.
pub fn nums(xs: &[f32]) -> Value {
    Value::Array(xs.iter().map(|&x| num(x)).collect())
}

/// Charted quads as a mesh of the builder (here, so the charts do not depend on it).
impl ChartedQuads {
    /// A mesh with `uv1 = uv0 = uvs`.
    pub fn to_mesh(&self, name: impl Into<String>, material: usize) -> MeshDesc {
        MeshDesc {
            name: name.into(),
            positions: self.positions.clone(),
            normals: Some(self.normals.clone()),
            uv0: Some(self.uvs.clone()),
            uv1: Some(self.uvs.clone()),
            indices: self.indices.clone(),
            material,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;
    use serde_json::json;

    fn temp_dir(tag: &str) -> std::path::PathBuf {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos();
        let dir = std::env::temp_dir().join(format!(
            "bundlebake-builder-{tag}-{}-{nanos}",
            std::process::id()
        ));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn numbers_are_short_and_exact() {
        assert_eq!(num(0.278).to_string(), "0.278");
        assert_eq!(num(-0.0).to_string(), "0.0");
        assert_eq!(num(17.0).to_string(), "17.0");
        for x in [0.1f32, 1.0 / 3.0, 0.63, 1e-7, 12.0 / 17.0] {
            assert_eq!(num(x).as_f64().unwrap() as f32, x);
        }
    }

    #[test]
    fn emission_split() {
        assert_eq!(split_emission([0.5, 1.0, 0.0]), ([0.5, 1.0, 0.0], None));
        let (f, s) = split_emission([17.0, 12.0, 4.0]);
        assert_eq!(s, Some(17.0));
        assert_eq!(f[0], 1.0);
        assert!((f[1] - 12.0 / 17.0).abs() < 1e-7);
    }

    fn test_scene() -> SceneBuilder {
        let mut s = SceneBuilder::new();
        s.environment([0.25, 0.5, 1.0])
            .root_extra("note", json!("hello"));
        let lamp = s.material(MaterialDesc::emissive("lamp", [0.5; 3], [17.0, 12.0, 4.0]));
        let dim = s.material(MaterialDesc {
            extras: Some(json!({"k": 1})),
            double_sided: true,
            ..MaterialDesc::emissive("dim", [0.2, 0.3, 0.4], [0.5, 0.25, 0.0])
        });
        let (positions, normals, indices) =
            quad([Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y]);
        let m0 = s.mesh(MeshDesc {
            name: "q".into(),
            positions: positions.clone(),
            normals: Some(normals),
            uv0: None,
            uv1: Some(quad_uvs([0.0, 0.0, 1.0, 1.0]).to_vec()),
            indices: indices.clone(),
            material: lamp,
        });
        let m1 = s.mesh(MeshDesc {
            name: "bare".into(),
            positions,
            normals: None,
            uv0: None,
            uv1: None,
            indices,
            material: dim,
        });
        let child = s.node(NodeDesc {
            translation: [1.0, 2.0, 3.0],
            ..NodeDesc::new("child", Some(m1))
        });
        s.node(NodeDesc {
            children: vec![child, 2],
            ..NodeDesc::new("parent", Some(m0)).with_lightmap("atlas", 64)
        });
        s.camera(
            CameraDesc {
                name: "cam".into(),
                yfov: 0.7,
                aspect_ratio: None,
                znear: 0.01,
                zfar: None,
            },
            NodeDesc::new("camera", None),
        );
        s.node(NodeDesc::new("root2", None));
        s
    }

    #[test]
    fn json_structure() {
        let doc = test_scene().to_gltf_json();
        assert_eq!(doc["asset"]["version"], "2.0");
        assert_eq!(doc["scenes"][0]["nodes"], json!([1, 3]));
        assert_eq!(
            doc["extras"]["bundlebake"]["environment"],
            json!([0.25, 0.5, 1.0])
        );
        assert_eq!(doc["extras"]["bundlebake"]["note"], "hello");
        assert_eq!(
            doc["extensionsUsed"],
            json!(["KHR_materials_emissive_strength"])
        );
        let m = &doc["materials"];
        assert_eq!(
            m[0]["extensions"]["KHR_materials_emissive_strength"]["emissiveStrength"],
            17.0
        );
        assert!(m[1].get("extensions").is_none());
        assert_eq!(m[1]["emissiveFactor"], json!([0.5, 0.25, 0.0]));
        assert_eq!(m[1]["extras"], json!({"k": 1}));
        assert_eq!(m[1]["doubleSided"], true);
        assert_eq!(m[0]["pbrMetallicRoughness"]["metallicFactor"], 0.0);
        let n = &doc["nodes"];
        assert_eq!(
            n[1]["extras"],
            json!({"bundlebake": {"lightmap": "atlas", "lightmap_res": 64}})
        );
        assert!(n[0].get("extras").is_none());
        assert_eq!(n[2]["camera"], 0);
        for v in doc["bufferViews"].as_array().unwrap() {
            assert_eq!(v["byteOffset"].as_u64().unwrap() % 4, 0);
        }
        let uri = doc["buffers"][0]["uri"].as_str().unwrap();
        assert!(uri.starts_with("data:application/octet-stream;base64,"));
    }

    #[test]
    #[should_panic(expected = "two parents")]
    fn two_parents_panics() {
        let mut s = SceneBuilder::new();
        s.node(NodeDesc::new("a", None));
        s.node(NodeDesc {
            children: vec![0],
            ..NodeDesc::new("b", None)
        });
        s.node(NodeDesc {
            children: vec![0],
            ..NodeDesc::new("c", None)
        });
        s.to_gltf_json();
    }

    #[test]
    #[should_panic(expected = "out of range")]
    fn bad_index_panics() {
        let mut s = SceneBuilder::new();
        let m = s.material(MaterialDesc::diffuse("m", [0.5; 3]));
        s.mesh(MeshDesc {
            name: "bad".into(),
            positions: vec![[0.0; 3]; 3],
            normals: None,
            uv0: None,
            uv1: None,
            indices: vec![0, 1, 3],
            material: m,
        });
    }

    #[test]
    fn round_trip_gltf_and_glb() {
        let dir = temp_dir("roundtrip");
        let s = test_scene();
        for name in ["t.gltf", "t.glb"] {
            let path = dir.join(name);
            if name.ends_with("glb") {
                s.write_glb(&path).unwrap();
                let bytes = std::fs::read(&path).unwrap();
                assert_eq!(&bytes[0..4], b"glTF");
                assert_eq!(bytes.len() % 4, 0);
                assert_eq!(
                    u32::from_le_bytes(bytes[8..12].try_into().unwrap()) as usize,
                    bytes.len()
                );
            } else {
                s.write_gltf(&path).unwrap();
            }
            let (doc, buffers, _) = gltf::import(&path).unwrap();
            assert_eq!(doc.nodes().count(), 4);
            let mesh = doc.meshes().next().unwrap();
            let prim = mesh.primitives().next().unwrap();
            let reader = prim.reader(|b| Some(&buffers[b.index()]));
            let p: Vec<[f32; 3]> = reader.read_positions().unwrap().collect();
            assert_eq!(p[2], [1.0, 1.0, 0.0]);
            let uv: Vec<[f32; 2]> = reader.read_tex_coords(1).unwrap().into_f32().collect();
            assert_eq!(uv[1], [1.0, 0.0]);
            let idx: Vec<u32> = reader.read_indices().unwrap().into_u32().collect();
            assert_eq!(idx, vec![0, 1, 2, 0, 2, 3]);
            let mat = doc.materials().next().unwrap();
            assert_eq!(mat.emissive_strength(), Some(17.0));
            assert!(!dir.join(format!("{name}.tmp")).exists());
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}
