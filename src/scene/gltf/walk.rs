//! The walk over a glTF node tree: every triangle primitive of every node becomes an
//! [`Instance`] in world space, every camera and punctual light is placed by its node's
//! world transform.
//!
//! Flattening here, once, is what lets the bake passes draw everything with one vertex
//! format and no per-node matrices. Each primitive's attributes are checked as they are read
//! (lengths, finiteness, index range), so the GPU never sees a NaN or a stray index, and
//! every error names the file, the mesh, the node and the primitive.

use anyhow::{anyhow, bail, Context as _, Result};
use glam::{Mat3, Mat4, Vec2, Vec3};

use super::extras::node_lightmap;
use super::options::LoadOptions;
use super::validate::{self, Semantic};
use crate::scene::{Camera, Instance, LightKind, PunctualLight, SourcePrimitive};

/// A `KHR_lights_punctual` light on node `node_name`, placed by the node's world transform
/// (lights shine along local -Z). Checks the values the extension allows.
fn punctual_light(
    light: &gltf::khr_lights_punctual::Light,
    node_name: &str,
    world: Mat4,
) -> Result<PunctualLight> {
    use gltf::khr_lights_punctual::Kind;
    let name = light
        .name()
        .map(str::to_string)
        .unwrap_or_else(|| format!("light {}", light.index()));
    let what = format!("node '{node_name}': light '{name}'");
    let color = Vec3::from(light.color());
    let intensity = light.intensity();
    if !color.is_finite() || color.min_element() < 0.0 || !intensity.is_finite() || intensity < 0.0
    {
        bail!("{what}: colour and intensity must be finite and non-negative");
    }
    let kind = match light.kind() {
        Kind::Directional => LightKind::Directional,
        Kind::Point => LightKind::Point,
        Kind::Spot {
            inner_cone_angle,
            outer_cone_angle,
        } => {
            let half_pi = std::f32::consts::FRAC_PI_2;
            if !(0.0..half_pi + 1e-6).contains(&outer_cone_angle)
                || !(0.0..=outer_cone_angle).contains(&inner_cone_angle)
                || outer_cone_angle <= 0.0
            {
                bail!("{what}: spot cone angles must satisfy 0 <= innerConeAngle <= outerConeAngle <= pi/2, got {inner_cone_angle} and {outer_cone_angle}");
            }
            LightKind::Spot {
                inner_cone: inner_cone_angle,
                outer_cone: outer_cone_angle,
            }
        }
    };
    let range = light.range();
    if let Some(r) = range {
        if !(r > 0.0 && r.is_finite()) {
            bail!("{what}: range must be positive, got {r}");
        }
    }
    let direction = world.transform_vector3(Vec3::NEG_Z);
    if direction.length_squared().is_nan() || direction.length_squared() <= 0.0 {
        bail!("{what}: the node's transform collapses the light's direction");
    }
    Ok(PunctualLight {
        name,
        kind,
        intensity: color * intensity,
        position: world.transform_point3(Vec3::ZERO),
        direction: direction.normalize(),
        range,
    })
}

/// Which light map a node bakes into, before names are assigned.
#[derive(Clone)]
pub(super) struct LightmapKey {
    /// Grouping key: `atlas:<name>` or `node:<index>`.
    pub key: String,
    pub atlas: Option<String>,
    pub res: u32,
    /// The node's extras set `lightmap_res` (so generated UVs must fit that resolution).
    pub explicit_res: bool,
}

/// The walk over the default scene's node tree, collecting what [`super::load::load`] needs.
pub(super) struct Walk<'a> {
    pub display: String,
    pub buffers: &'a [gltf::buffer::Data],
    /// Index of glTF's default material, for primitives without one.
    pub default_material: usize,
    pub instances: Vec<Instance>,
    pub lights: Vec<PunctualLight>,
    pub cameras: Vec<Camera>,
    /// One per instance; `None` for a node whose extras say `lightmap: false`.
    pub lightmap_keys: Vec<Option<LightmapKey>>,
    /// One per instance: what is wrong with its TEXCOORD_1, if anything.
    pub uv_problems: Vec<Option<String>>,
}

impl Walk<'_> {
    /// Every node of `scene`, depth first in document order, parents before children. The
    /// walk keeps its own stack rather than recursing, so a deep (valid) hierarchy cannot
    /// overflow the thread's stack; [`super::validate::node_tree`] has ruled out cycles.
    pub fn scene(&mut self, scene: &gltf::Scene, options: &LoadOptions) -> Result<()> {
        let mut stack: Vec<(gltf::Node, Mat4)> =
            scene.nodes().map(|n| (n, Mat4::IDENTITY)).collect();
        stack.reverse();
        while let Some((node, parent)) = stack.pop() {
            let world = self.node(&node, parent, options)?;
            let first = stack.len();
            stack.extend(node.children().map(|c| (c, world)));
            stack[first..].reverse();
        }
        Ok(())
    }

    /// One node's mesh, camera and light; returns its world transform for its children.
    fn node(&mut self, node: &gltf::Node, parent: Mat4, options: &LoadOptions) -> Result<Mat4> {
        let local = Mat4::from_cols_array_2d(&node.transform().matrix());
        let world = parent * local;
        let node_name = node
            .name()
            .map(str::to_string)
            .unwrap_or_else(|| format!("node {}", node.index()));
        if !world.is_finite() {
            bail!(
                "'{}': node '{node_name}' has a non-finite transform",
                self.display
            );
        }
        if let Some(mesh) = node.mesh() {
            self.mesh(&mesh, &node_name, node, world, options)?;
        }
        if let Some(camera) = node.camera() {
            self.camera(&camera, &node_name, world)?;
        }
        if let Some(light) = node.light() {
            let light = punctual_light(&light, &node_name, world)
                .with_context(|| format!("'{}'", self.display))?;
            self.lights.push(light);
        }
        Ok(world)
    }

    /// A perspective camera (orthographic ones are ignored: the renderer has no use for them).
    fn camera(&mut self, camera: &gltf::Camera, node_name: &str, world: Mat4) -> Result<()> {
        let gltf::camera::Projection::Perspective(p) = camera.projection() else {
            return Ok(());
        };
        let forward = world.transform_vector3(Vec3::NEG_Z).normalize_or_zero();
        let up = world.transform_vector3(Vec3::Y).normalize_or_zero();
        if forward == Vec3::ZERO || up == Vec3::ZERO || !(p.yfov() > 0.0 && p.yfov() < 3.1) {
            bail!(
                "'{}': node '{node_name}': camera has a degenerate transform or field of view",
                self.display
            );
        }
        self.cameras.push(Camera {
            name: camera
                .name()
                .map_or_else(|| node_name.to_string(), str::to_string),
            position: world.transform_point3(Vec3::ZERO),
            forward,
            up,
            yfov: p.yfov(),
            znear: p.znear(),
            aspect_ratio: p.aspect_ratio(),
        });
        Ok(())
    }

    /// Every triangle primitive of `mesh` as an instance in world space.
    fn mesh(
        &mut self,
        mesh: &gltf::Mesh,
        node_name: &str,
        node: &gltf::Node,
        world: Mat4,
        options: &LoadOptions,
    ) -> Result<()> {
        let display = self.display.clone();
        let mesh_name = mesh
            .name()
            .map(str::to_string)
            .unwrap_or_else(|| format!("mesh {}", mesh.index()));
        let key = node_lightmap(node, options)
            .with_context(|| format!("'{display}': node '{node_name}'"))?
            .map(|(atlas, res, explicit_res)| LightmapKey {
                key: match &atlas {
                    Some(a) => format!("atlas:{a}"),
                    None => format!("node:{}", node.index()),
                },
                atlas,
                res,
                explicit_res,
            });
        for (k, primitive) in mesh.primitives().enumerate() {
            use gltf::mesh::Mode;
            let mode = primitive.mode();
            if !matches!(
                mode,
                Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan
            ) {
                continue; // points and lines carry no surface to light.
            }
            let what =
                format!("'{display}': mesh '{mesh_name}' (node '{node_name}', primitive {k})");
            let attributes = Attributes::read(&primitive, self.buffers, &what)?;
            let (mut instance, uv_problem) = attributes.into_world(mode, world, &what)?;
            instance.node = node_name.to_string();
            instance.mesh = mesh_name.clone();
            if let Some(source) = &mut instance.source {
                (source.node, source.mesh, source.primitive) = (node.index(), mesh.index(), k);
            }
            instance.material = primitive
                .material()
                .index()
                .unwrap_or(self.default_material);
            self.instances.push(instance);
            self.uv_problems.push(uv_problem);
            self.lightmap_keys.push(key.clone());
        }
        Ok(())
    }
}

/// One primitive's vertex attributes as stored, checked for length and finiteness.
struct Attributes {
    positions: Vec<Vec3>,
    /// TEXCOORD_1, or what is wrong with it.
    lightmap_uvs: Result<Vec<Vec2>, String>,
    uv0: Vec<Vec2>,
    /// As stored (strip and fan order included), all in range.
    indices: Vec<u32>,
    /// Empty when the primitive has no NORMAL.
    normals: Vec<Vec3>,
}

impl Attributes {
    fn read(
        primitive: &gltf::Primitive,
        buffers: &[gltf::buffer::Data],
        what: &str,
    ) -> Result<Self> {
        let uv1_kind = check_accessors(primitive, buffers, what)?;
        let reader = primitive.reader(|b| buffers.get(b.index()).map(|d| &d.0[..]));
        let positions: Vec<Vec3> = reader
            .read_positions()
            .ok_or_else(|| anyhow!("{what} has no POSITION attribute"))?
            .map(Vec3::from)
            .collect();
        if let Some(bad) = positions.iter().position(|p| !p.is_finite()) {
            bail!("{what} has a non-finite position (NaN or infinity) at vertex {bad}");
        }
        let n = positions.len();
        // Light-map UV problems are not errors here: the loader decides (by `--uv`) whether
        // to generate UVs instead, and reports every mesh at once.
        // A kind the reader does not know is never handed to it (it would panic).
        let uv1 = match uv1_kind {
            Some(problem) => Err(problem),
            None => Ok(reader.read_tex_coords(1)),
        };
        let lightmap_uvs = match uv1 {
            Err(problem) => Err(problem),
            Ok(None) => Err("has no TEXCOORD_1".to_string()),
            Ok(Some(t)) => {
                let uvs: Vec<Vec2> = t.into_f32().map(Vec2::from).collect();
                if uvs.len() != n {
                    Err(format!(
                        "TEXCOORD_1 has {} entries for {n} positions",
                        uvs.len()
                    ))
                } else if let Some(bad) = uvs.iter().position(|p| !p.is_finite()) {
                    Err(format!("TEXCOORD_1 is not finite at vertex {bad}"))
                } else {
                    Ok(uvs)
                }
            }
        };
        let uv0: Vec<Vec2> = match reader.read_tex_coords(0) {
            Some(t) => t.into_f32().map(Vec2::from).collect(),
            None => vec![Vec2::ZERO; n],
        };
        if uv0.len() != n || uv0.iter().any(|p| !p.is_finite()) {
            bail!("{what} has a TEXCOORD_0 of the wrong length or with non-finite values");
        }
        let indices: Vec<u32> = match reader.read_indices() {
            Some(ix) => ix.into_u32().collect(),
            None => (0..n as u32).collect(),
        };
        if let Some(&bad) = indices.iter().find(|&&i| i as usize >= n) {
            bail!("{what}: index {bad} is out of range for {n} vertices");
        }
        let normals: Vec<Vec3> = match reader.read_normals() {
            Some(normals) => {
                let normals: Vec<Vec3> = normals.map(Vec3::from).collect();
                if normals.len() != n || normals.iter().any(|v| !v.is_finite()) {
                    bail!("{what} has a NORMAL attribute of the wrong length or with non-finite values");
                }
                normals
            }
            None => Vec::new(),
        };
        Ok(Self {
            positions,
            lightmap_uvs,
            uv0,
            indices,
            normals,
        })
    }

    /// The primitive as a triangle-list instance in world space (winding kept
    /// counter-clockwise under mirroring transforms, normals generated when missing). Node,
    /// mesh, material, light map and the source's indices are left for the caller; the light-map UVs are empty
    /// when the primitive's are unusable (the returned problem says why).
    fn into_world(
        self,
        mode: gltf::mesh::Mode,
        world: Mat4,
        what: &str,
    ) -> Result<(Instance, Option<String>)> {
        let mut indices = triangulate(mode, &self.indices);
        let mirrored = Mat3::from_mat4(world).determinant() < 0.0;
        if mirrored {
            for tri in indices.chunks_exact_mut(3) {
                tri.swap(1, 2);
            }
        }
        let positions: Vec<Vec3> = self
            .positions
            .iter()
            .map(|&p| world.transform_point3(p))
            .collect();
        let normals = if self.normals.is_empty() {
            smooth_normals(&positions, &indices)
        } else {
            let normal_matrix = Mat3::from_mat4(world).inverse().transpose();
            self.normals
                .iter()
                .map(|&n| (normal_matrix * n).normalize_or_zero())
                .collect()
        };
        if let Some(bad) = positions.iter().position(|p| !p.is_finite()) {
            bail!("{what}: vertex {bad} is not finite after the node transform");
        }
        check_triangles(
            mode,
            &self.indices,
            &self.positions,
            &positions,
            &indices,
            what,
        )?;
        let (lightmap_uvs, uv_problem) = match self.lightmap_uvs {
            Ok(uvs) => (uvs, None),
            Err(problem) => (Vec::new(), Some(problem)),
        };
        let instance = Instance {
            node: String::new(),
            mesh: String::new(),
            source: Some(SourcePrimitive {
                node: 0,
                mesh: 0,
                primitive: 0,
                mirrored,
                vertices: (0..positions.len() as u32).collect(),
            }),
            positions,
            normals,
            lightmap_uvs,
            uv0: self.uv0,
            indices,
            material: 0,
            lightmap: None,
        };
        Ok((instance, uv_problem))
    }
}

/// Checks every accessor of `primitive` before a reader touches it
/// ([`super::validate`]): each attribute's and morph target's layout and element count
/// (POSITION's), the indices', and the kind of those the loader reads. A TEXCOORD_1 of a
/// kind glTF does not allow is returned rather than failed: like UVs outside [0, 1] it is
/// unusable light-map UVs, which `--uv` decides about.
fn check_accessors(
    primitive: &gltf::Primitive,
    buffers: &[gltf::buffer::Data],
    what: &str,
) -> Result<Option<String>> {
    let position = primitive
        .get(&gltf::Semantic::Positions)
        .ok_or_else(|| anyhow!("{what} has no POSITION attribute"))?;
    let n = position.count();
    if n == 0 {
        bail!(
            "{what}: POSITION (accessor {}) has no vertices",
            position.index()
        );
    }
    let mut uv1_problem = None;
    for (semantic, accessor) in primitive.attributes() {
        let (label, ours) = match &semantic {
            gltf::Semantic::Positions => ("POSITION".to_string(), Semantic::Position),
            gltf::Semantic::Normals => ("NORMAL".to_string(), Semantic::Normal),
            gltf::Semantic::TexCoords(k) => (format!("TEXCOORD_{k}"), Semantic::TexCoord(*k)),
            other => (other.to_string(), Semantic::Other),
        };
        let at = format!("{what}: {label}");
        validate::named(&at, validate::accessor_layout(&accessor, buffers, true))?;
        match validate::accessor_kind(&accessor, ours) {
            Err(e) if ours == Semantic::TexCoord(1) => {
                uv1_problem = Some(format!("TEXCOORD_1 is unusable: {e}"));
            }
            kind => validate::named(&at, kind)?,
        }
        // TEXCOORD_1's length is the UV step's business (unusable UVs, like its kind); it is
        // not read then (the reader underflows on a count of 0).
        if accessor.count() != n && ours == Semantic::TexCoord(1) {
            uv1_problem.get_or_insert(format!(
                "TEXCOORD_1 (accessor {}) has {} entries for {n} positions",
                accessor.index(),
                accessor.count()
            ));
        } else if accessor.count() != n {
            bail!(
                "{at} (accessor {}) has {} elements for POSITION's {n} (accessor {})",
                accessor.index(),
                accessor.count(),
                position.index()
            );
        }
    }
    if let Some(indices) = primitive.indices() {
        let at = format!("{what}: indices");
        validate::named(&at, validate::accessor_layout(&indices, buffers, false))?;
        validate::named(&at, validate::accessor_kind(&indices, Semantic::Indices))?;
        if indices.count() == 0 {
            bail!("{at} (accessor {}) has count 0", indices.index());
        }
    }
    for (t, target) in primitive.morph_targets().enumerate() {
        for accessor in [target.positions(), target.normals(), target.tangents()]
            .into_iter()
            .flatten()
        {
            let at = format!("{what}: morph target {t}");
            validate::named(&at, validate::accessor_layout(&accessor, buffers, true))?;
            if accessor.count() != n {
                bail!(
                    "{at}: accessor {} has {} elements for POSITION's {n}",
                    accessor.index(),
                    accessor.count()
                );
            }
        }
    }
    Ok(uv1_problem)
}

/// Coordinates beyond this (metres) are refused after the node transforms: the bake squares
/// and sums them in f32 (bounds, distances), which overflows near 1.8e19, and long before
/// that a mesh of ordinary size has no precision left. 1e15 m is far beyond any scene.
const MAX_COORDINATE: f32 = 1e15;

/// A primitive's triangles, checked where the bake would silently bake nothing: too few
/// indices to make one, coordinates the f32 arithmetic cannot hold, or every triangle of
/// zero area (in the mesh, or only after the node's transform: scale 0, or a translation so
/// far out that f32 merges the vertices).
fn check_triangles(
    mode: gltf::mesh::Mode,
    stored: &[u32],
    local: &[Vec3],
    world: &[Vec3],
    triangles: &[u32],
    what: &str,
) -> Result<()> {
    let k = stored.len();
    if k < 3 || (mode == gltf::mesh::Mode::Triangles && k % 3 != 0) {
        bail!("{what}: {k} indices do not make {mode:?} (at least 3, and a multiple of 3 for Triangles)");
    }
    if let Some(bad) = world
        .iter()
        .position(|p| p.abs().max_element() > MAX_COORDINATE)
    {
        bail!(
            "{what}: vertex {bad} lies at {} after the node transforms, beyond ±{MAX_COORDINATE:e} m, where the bake's f32 arithmetic fails (check the nodes' scale and translation)",
            world[bad]
        );
    }
    let has_area = |p: &[Vec3]| {
        triangles.chunks_exact(3).any(|t| {
            let [a, b, c] = [t[0], t[1], t[2]].map(|i| p[i as usize]);
            (b - a).cross(c - a).length_squared() > 0.0
        })
    };
    if !has_area(world) {
        if has_area(local) {
            bail!("{what}: the node transforms collapse every triangle to zero area (a zero scale, or a translation so far out that f32 merges the vertices)");
        }
        bail!("{what}: every triangle has zero area (its vertices coincide or lie on a line)");
    }
    Ok(())
}

/// Strips and fans as triangle lists, dropping degenerate index triples.
fn triangulate(mode: gltf::mesh::Mode, ix: &[u32]) -> Vec<u32> {
    use gltf::mesh::Mode;
    let mut out = Vec::with_capacity(ix.len());
    match mode {
        Mode::TriangleStrip => {
            for i in 2..ix.len() {
                if i % 2 == 0 {
                    out.extend([ix[i - 2], ix[i - 1], ix[i]]);
                } else {
                    out.extend([ix[i - 1], ix[i - 2], ix[i]]);
                }
            }
        }
        Mode::TriangleFan => {
            for i in 2..ix.len() {
                out.extend([ix[0], ix[i - 1], ix[i]]);
            }
        }
        _ => out.extend(ix.chunks_exact(3).flatten()),
    }
    out
}

/// Area-weighted vertex normals, for meshes that come without NORMAL.
fn smooth_normals(positions: &[Vec3], indices: &[u32]) -> Vec<Vec3> {
    let mut normals = vec![Vec3::ZERO; positions.len()];
    for tri in indices.chunks_exact(3) {
        let [a, b, c] = [tri[0], tri[1], tri[2]].map(|i| positions[i as usize]);
        let n = (b - a).cross(c - a);
        for &i in tri {
            normals[i as usize] += n;
        }
    }
    normals.iter().map(|n| n.normalize_or_zero()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use gltf::mesh::Mode;

    #[test]
    fn strips_and_fans_become_consistently_wound_lists() {
        assert_eq!(
            triangulate(Mode::TriangleStrip, &[0, 1, 2, 3]),
            vec![0, 1, 2, 2, 1, 3]
        );
        assert_eq!(
            triangulate(Mode::TriangleFan, &[0, 1, 2, 3]),
            vec![0, 1, 2, 0, 2, 3]
        );
        assert_eq!(triangulate(Mode::Triangles, &[0, 1, 2, 3]), vec![0, 1, 2]);
    }

    #[test]
    fn generated_normals_follow_the_winding() {
        let p = [Vec3::ZERO, Vec3::X, Vec3::Z];
        // (X - 0) x (Z - 0) = -Y.
        let n = smooth_normals(&p, &[0, 1, 2]);
        assert!(
            n.iter().all(|n| (*n - Vec3::NEG_Y).length() < 1e-6),
            "{n:?}"
        );
    }
}
