//! glTF 2.0 (`.gltf`, `.glb`) to [`Scene`].
//!
//! Every triangle primitive of every node of the default scene becomes an [`Instance`] in
//! world space. Input is checked here, once, so that the GPU passes never see NaNs, missing
//! light-map UVs or out-of-range indices; every error names the file and the mesh or node.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{anyhow, bail, Context as _, Result};
use glam::{Mat3, Mat4, Vec2, Vec3};
use serde_json::Value;

use super::environment::{load_environment_map, EnvironmentMap};
use super::tessellation::{self, HeightMap, Tessellation, TessellationMode};
use super::{
    sanitize_name, Aabb, Camera, Instance, LightKind, LightmapDesc, Material, PunctualLight, Scene,
};

/// Options that come from the command line rather than the file.
#[derive(Clone, Debug)]
pub struct LoadOptions {
    /// Light-map resolution for nodes whose extras don't set `lightmap_res`.
    pub default_lightmap_res: u32,
}

impl Default for LoadOptions {
    fn default() -> Self {
        Self {
            default_lightmap_res: 256,
        }
    }
}

/// Largest light-map side we accept; beyond this a single map would not fit GPU limits.
pub const MAX_LIGHTMAP_RES: u32 = 8192;

/// Our keys inside a glTF `extras` object: `{"bundlebake": {...}}`.
fn bundlebake_extras(
    extras: &gltf::json::Extras,
) -> Result<Option<serde_json::Map<String, Value>>> {
    let Some(raw) = extras else { return Ok(None) };
    let value: Value = serde_json::from_str(raw.get()).context("extras are not valid JSON")?;
    match value.get("bundlebake") {
        None => Ok(None),
        Some(Value::Object(map)) => Ok(Some(map.clone())),
        Some(_) => bail!("extras.bundlebake must be an object"),
    }
}

fn rgb(value: &Value, what: &str) -> Result<Vec3> {
    let arr = value
        .as_array()
        .filter(|a| a.len() == 3)
        .ok_or_else(|| anyhow!("{what} must be an array [r, g, b]"))?;
    let mut out = [0.0f32; 3];
    for (o, v) in out.iter_mut().zip(arr) {
        let x = v
            .as_f64()
            .ok_or_else(|| anyhow!("{what} must hold numbers"))? as f32;
        if !x.is_finite() || x < 0.0 {
            bail!("{what} must be finite and non-negative, got {x}");
        }
        *o = x;
    }
    Ok(Vec3::from(out))
}

/// `extras.bundlebake.environment`: a constant `[r, g, b]`, or a lat-long map
/// `{"map": "sky.hdr", "intensity": 1, "rotation": 0}` (`.exr` or `.hdr`, the path relative
/// to the glTF file, rotation in degrees about +Y).
fn environment(value: &Value, base: &Path) -> Result<(Vec3, Option<EnvironmentMap>)> {
    const WHAT: &str = "extras.bundlebake.environment";
    let Some(object) = value.as_object() else {
        return Ok((rgb(value, WHAT)?, None));
    };
    if let Some(key) = object
        .keys()
        .find(|k| !["map", "intensity", "rotation"].contains(&k.as_str()))
    {
        bail!("{WHAT}: unknown key '{key}' (expected map, intensity, rotation)");
    }
    let file = object
        .get("map")
        .and_then(Value::as_str)
        .filter(|f| !f.is_empty())
        .ok_or_else(|| anyhow!("{WHAT}.map must name an .exr or .hdr file"))?;
    let number = |key: &str, default: f32| -> Result<f32> {
        match object.get(key) {
            None => Ok(default),
            Some(v) => v
                .as_f64()
                .map(|x| x as f32)
                .filter(|x| x.is_finite())
                .ok_or_else(|| anyhow!("{WHAT}.{key} must be a finite number, got {v}")),
        }
    };
    let intensity = number("intensity", 1.0)?;
    let rotation = number("rotation", 0.0)?;
    let map = load_environment_map(&base.join(file), intensity, rotation)?;
    Ok((Vec3::ZERO, Some(map)))
}

/// Loads `path` (a `.gltf` or `.glb`).
pub fn load(path: &Path, options: &LoadOptions) -> Result<Scene> {
    let display = path.display();
    if !path.exists() {
        bail!("scene file '{display}' does not exist");
    }
    let gltf = gltf::Gltf::open(path)
        .map_err(|e| anyhow!("'{display}' is not a readable glTF 2.0 file: {e}"))?;
    let base = path.parent().unwrap_or(Path::new("."));
    let buffers = gltf::import_buffers(&gltf.document, Some(base), gltf.blob.clone())
        .map_err(|e| anyhow!("'{display}': cannot load buffers: {e}"))?;
    let doc = &gltf.document;

    let root_extras = bundlebake_extras(&doc.as_json().extras)
        .with_context(|| format!("'{display}': root extras"))?
        .unwrap_or_default();
    let (environment, environment_map) = match root_extras.get("environment") {
        Some(v) => environment(v, base).with_context(|| format!("'{display}'"))?,
        None => (Vec3::ZERO, None),
    };

    let mut height_maps: Vec<HeightMap> = Vec::new();
    let mut height_map_of = |texture_index: usize| -> Result<usize> {
        if let Some(k) = height_maps.iter().position(|h| h.texture == texture_index) {
            return Ok(k);
        }
        let texture = doc
            .textures()
            .nth(texture_index)
            .ok_or_else(|| anyhow!("texture {texture_index} does not exist"))?;
        height_maps.push(height_map(&texture, base, &buffers)?);
        Ok(height_maps.len() - 1)
    };
    let mut materials: Vec<Material> = doc
        .materials()
        .map(|m| {
            let name = m
                .name()
                .map(str::to_string)
                .unwrap_or_else(|| format!("material {}", m.index().unwrap_or(0)));
            let base = m.pbr_metallic_roughness().base_color_factor();
            let strength = m.emissive_strength().unwrap_or(1.0);
            let emission = Vec3::from(m.emissive_factor()) * strength;
            let albedo = Vec3::new(base[0], base[1], base[2]);
            if !albedo.is_finite() || !emission.is_finite() || emission.min_element() < 0.0 {
                bail!("'{display}': material '{name}' has a non-finite or negative colour");
            }
            let tessellation = match bundlebake_extras(m.extras())
                .with_context(|| format!("'{display}': material '{name}' extras"))?
                .and_then(|e| e.get("tessellation").cloned())
            {
                Some(v) => Some(
                    tessellation::parse(&v, &mut height_map_of)
                        .with_context(|| format!("'{display}': material '{name}'"))?,
                ),
                None => None,
            };
            Ok(Material {
                name,
                albedo: albedo.clamp(Vec3::ZERO, Vec3::ONE),
                emission,
                double_sided: m.double_sided(),
                tessellation,
            })
        })
        .collect::<Result<_>>()?;
    // glTF's default material: white, not emissive, single-sided.
    let default_material = materials.len();
    materials.push(Material {
        name: "default".into(),
        albedo: Vec3::ONE,
        emission: Vec3::ZERO,
        double_sided: false,
        tessellation: None,
    });

    let scene = doc
        .default_scene()
        .or_else(|| doc.scenes().next())
        .ok_or_else(|| anyhow!("'{display}' has no scene"))?;

    let mut walk = Walk {
        display: display.to_string(),
        buffers: &buffers,
        default_material,
        instances: Vec::new(),
        lights: Vec::new(),
        cameras: Vec::new(),
        lightmap_keys: Vec::new(),
    };
    for node in scene.nodes() {
        walk.node(&node, Mat4::IDENTITY, options)?;
    }
    let mut instances = walk.instances;
    let lightmap_keys = walk.lightmap_keys;
    let lights = walk.lights;
    let cameras = walk.cameras;
    if instances.is_empty() {
        bail!("'{display}' has no triangle meshes to bake");
    }

    // Group instances into light maps: by atlas name when given, else one per node.
    let mut lightmaps: Vec<LightmapDesc> = Vec::new();
    let mut by_key: BTreeMap<String, usize> = BTreeMap::new();
    let mut res_of: Vec<(u32, String)> = Vec::new();
    let mut used_names: BTreeMap<String, usize> = BTreeMap::new();
    for (instance, key) in instances.iter_mut().zip(&lightmap_keys) {
        let idx = match by_key.get(&key.key) {
            Some(&idx) => {
                let (res, first) = &res_of[idx];
                if *res != key.res {
                    bail!(
                        "'{display}': nodes '{first}' (lightmap_res {res}) and '{}' (lightmap_res {}) share light map '{}' but ask for different resolutions",
                        instance.node, key.res, key.atlas.as_deref().unwrap_or("")
                    );
                }
                idx
            }
            None => {
                let mut name = sanitize_name(key.atlas.as_deref().unwrap_or(&instance.node));
                if name.is_empty() {
                    name = sanitize_name(&instance.mesh);
                }
                if name.is_empty() {
                    name = format!("lightmap_{}", lightmaps.len());
                }
                let count = used_names.entry(name.clone()).or_insert(0);
                *count += 1;
                if *count > 1 {
                    name = format!("{name}_{count}");
                }
                lightmaps.push(LightmapDesc {
                    name,
                    width: key.res,
                    height: key.res,
                    nodes: Vec::new(),
                    meshes: Vec::new(),
                });
                res_of.push((key.res, instance.node.clone()));
                by_key.insert(key.key.clone(), lightmaps.len() - 1);
                lightmaps.len() - 1
            }
        };
        instance.lightmap = idx;
        let lm = &mut lightmaps[idx];
        if !lm.nodes.contains(&instance.node) || !lm.meshes.contains(&instance.mesh) {
            lm.nodes.push(instance.node.clone());
            lm.meshes.push(instance.mesh.clone());
        }
    }

    let mut bounds = Aabb::empty();
    for instance in &instances {
        let b = instance_bounds(instance, materials[instance.material].tessellation.as_ref());
        bounds.extend(b.min);
        bounds.extend(b.max);
    }
    let expected = match root_extras.get("expected") {
        Some(v) => Some(expected(v, &lightmaps).with_context(|| format!("'{display}'"))?),
        None => None,
    };

    Ok(Scene {
        source: path.to_path_buf(),
        materials,
        instances,
        lightmaps,
        environment,
        environment_map,
        lights,
        height_maps,
        cameras,
        bounds,
        expected,
    })
}

/// `extras.bundlebake.expected`: the analytic E/π of every light map, as one number for all
/// maps or `{"<light map name>": number}` naming each map once. Returns one value per map.
fn expected(value: &Value, lightmaps: &[LightmapDesc]) -> Result<Vec<f32>> {
    const WHAT: &str = "extras.bundlebake.expected";
    let number = |v: &Value, what: &str| -> Result<f32> {
        v.as_f64()
            .map(|x| x as f32)
            .filter(|x| x.is_finite() && *x >= 0.0)
            .ok_or_else(|| anyhow!("{what} must be a finite non-negative number, got {v}"))
    };
    let Some(object) = value.as_object() else {
        let e = number(value, WHAT)?;
        return Ok(vec![e; lightmaps.len()]);
    };
    let names: Vec<&str> = lightmaps.iter().map(|lm| lm.name.as_str()).collect();
    if let Some(key) = object.keys().find(|k| !names.contains(&k.as_str())) {
        bail!(
            "{WHAT}: '{key}' is not a light map of this scene (light maps: {})",
            names.join(", ")
        );
    }
    names
        .iter()
        .map(|name| match object.get(*name) {
            Some(v) => number(v, &format!("{WHAT}.{name}")),
            None => bail!("{WHAT}: light map '{name}' has no value (name every light map, or give one number for all)"),
        })
        .collect()
}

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

/// Bounds of everything an instance may rasterize: its vertices, and for a tessellated
/// material as far as the surface may leave its control mesh (by the displacement, and by
/// Phong/PN bulges, which stay within a quarter of the longest edge).
pub(crate) fn instance_bounds(instance: &Instance, tessellation: Option<&Tessellation>) -> Aabb {
    let reach = tessellation.map_or(0.0, |t| tessellation_reach(instance, t));
    let mut bounds = Aabb::empty();
    for p in &instance.positions {
        bounds.extend(*p - Vec3::splat(reach));
        bounds.extend(*p + Vec3::splat(reach));
    }
    bounds
}

/// How far a tessellated instance's surface may stray from its control mesh.
fn tessellation_reach(instance: &Instance, t: &Tessellation) -> f32 {
    let longest = instance
        .indices
        .chunks_exact(3)
        .flat_map(|tri| {
            let p = [tri[0], tri[1], tri[2]].map(|i| instance.positions[i as usize]);
            [
                p[0].distance(p[1]),
                p[1].distance(p[2]),
                p[2].distance(p[0]),
            ]
        })
        .fold(0.0f32, f32::max);
    let bulge = if t.mode == TessellationMode::Flat {
        0.0
    } else {
        0.25 * longest
    };
    bulge + t.displacement.map_or(0.0, |d| d.scale.abs() + d.bias.abs())
}

/// A glTF texture's first channel as a height map in [0, 1].
fn height_map(
    texture: &gltf::Texture,
    base: &Path,
    buffers: &[gltf::buffer::Data],
) -> Result<HeightMap> {
    use gltf::image::Format;
    let index = texture.index();
    let data = gltf::image::Data::from_source(texture.source().source(), Some(base), buffers)
        .map_err(|e| anyhow!("texture {index}: cannot load its image: {e}"))?;
    let channels = match data.format {
        Format::R8 | Format::R16 => 1,
        Format::R8G8 | Format::R16G16 => 2,
        Format::R8G8B8 | Format::R16G16B16 | Format::R32G32B32FLOAT => 3,
        Format::R8G8B8A8 | Format::R16G16B16A16 | Format::R32G32B32A32FLOAT => 4,
    };
    let texels = (data.width * data.height) as usize;
    let values: Vec<f32> = match data.format {
        Format::R8 | Format::R8G8 | Format::R8G8B8 | Format::R8G8B8A8 => (0..texels)
            .map(|i| data.pixels[i * channels] as f32 / 255.0)
            .collect(),
        Format::R16 | Format::R16G16 | Format::R16G16B16 | Format::R16G16B16A16 => (0..texels)
            .map(|i| {
                let o = 2 * i * channels;
                u16::from_le_bytes([data.pixels[o], data.pixels[o + 1]]) as f32 / 65535.0
            })
            .collect(),
        Format::R32G32B32FLOAT | Format::R32G32B32A32FLOAT => (0..texels)
            .map(|i| {
                let o = 4 * i * channels;
                f32::from_le_bytes(data.pixels[o..o + 4].try_into().unwrap())
            })
            .collect(),
    };
    if values.is_empty() || values.iter().any(|v| !v.is_finite()) {
        bail!("texture {index}: the height image is empty or not finite");
    }
    Ok(HeightMap {
        texture: index,
        width: data.width,
        height: data.height,
        values,
    })
}

/// Which light map a node bakes into, before names are assigned.
struct LightmapKey {
    /// Grouping key: `atlas:<name>` or `node:<index>`.
    key: String,
    atlas: Option<String>,
    res: u32,
}

struct Walk<'a> {
    display: String,
    buffers: &'a [gltf::buffer::Data],
    default_material: usize,
    instances: Vec<Instance>,
    lights: Vec<PunctualLight>,
    cameras: Vec<Camera>,
    lightmap_keys: Vec<LightmapKey>,
}

impl Walk<'_> {
    fn node(&mut self, node: &gltf::Node, parent: Mat4, options: &LoadOptions) -> Result<()> {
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
            if let gltf::camera::Projection::Perspective(p) = camera.projection() {
                let forward = world.transform_vector3(Vec3::NEG_Z).normalize_or_zero();
                let up = world.transform_vector3(Vec3::Y).normalize_or_zero();
                if forward == Vec3::ZERO || up == Vec3::ZERO || !(p.yfov() > 0.0 && p.yfov() < 3.1)
                {
                    bail!("'{}': node '{node_name}': camera has a degenerate transform or field of view", self.display);
                }
                self.cameras.push(Camera {
                    name: camera
                        .name()
                        .map(str::to_string)
                        .unwrap_or_else(|| node_name.clone()),
                    position: world.transform_point3(Vec3::ZERO),
                    forward,
                    up,
                    yfov: p.yfov(),
                    znear: p.znear(),
                    aspect_ratio: p.aspect_ratio(),
                });
            }
        }
        if let Some(light) = node.light() {
            let light = punctual_light(&light, &node_name, world)
                .with_context(|| format!("'{}'", self.display))?;
            self.lights.push(light);
        }
        for child in node.children() {
            self.node(&child, world, options)?;
        }
        Ok(())
    }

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
        let extras = bundlebake_extras(node.extras())
            .with_context(|| format!("'{display}': node '{node_name}' extras"))?
            .unwrap_or_default();
        let atlas = match extras.get("lightmap") {
            None => None,
            Some(Value::String(s)) if !s.trim().is_empty() => Some(s.clone()),
            Some(_) => bail!("'{display}': node '{node_name}': extras.bundlebake.lightmap must be a non-empty string"),
        };
        let res = match extras.get("lightmap_res") {
            None => options.default_lightmap_res,
            Some(v) => match v.as_u64() {
                Some(r) if (1..=MAX_LIGHTMAP_RES as u64).contains(&r) => r as u32,
                _ => bail!("'{display}': node '{node_name}': extras.bundlebake.lightmap_res must be an integer in 1..={MAX_LIGHTMAP_RES}, got {v}"),
            },
        };
        let key = match &atlas {
            Some(a) => format!("atlas:{a}"),
            None => format!("node:{}", node.index()),
        };

        let normal_matrix = Mat3::from_mat4(world).inverse().transpose();
        let mirrored = Mat3::from_mat4(world).determinant() < 0.0;
        let what = |k: usize| {
            format!("'{display}': mesh '{mesh_name}' (node '{node_name}', primitive {k})")
        };

        for (k, primitive) in mesh.primitives().enumerate() {
            use gltf::mesh::Mode;
            let mode = primitive.mode();
            if !matches!(
                mode,
                Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan
            ) {
                continue; // points and lines carry no surface to light.
            }
            let reader = primitive.reader(|b| self.buffers.get(b.index()).map(|d| &d.0[..]));
            let positions: Vec<Vec3> = reader
                .read_positions()
                .ok_or_else(|| anyhow!("{} has no POSITION attribute", what(k)))?
                .map(Vec3::from)
                .collect();
            if let Some(bad) = positions.iter().position(|p| !p.is_finite()) {
                bail!(
                    "{} has a non-finite position (NaN or infinity) at vertex {bad}",
                    what(k)
                );
            }
            let uvs: Vec<Vec2> = reader
                .read_tex_coords(1)
                .ok_or_else(|| anyhow!("{} has no TEXCOORD_1: bundlebake bakes into the second UV set (light-map UVs) and does not generate them yet", what(k)))?
                .into_f32()
                .map(Vec2::from)
                .collect();
            if uvs.len() != positions.len() {
                bail!(
                    "{}: TEXCOORD_1 has {} entries for {} positions",
                    what(k),
                    uvs.len(),
                    positions.len()
                );
            }
            if let Some(bad) = uvs.iter().position(|p| !p.is_finite()) {
                bail!("{} has a non-finite TEXCOORD_1 at vertex {bad}", what(k));
            }
            let uv0: Vec<Vec2> = match reader.read_tex_coords(0) {
                Some(t) => t.into_f32().map(Vec2::from).collect(),
                None => vec![Vec2::ZERO; positions.len()],
            };
            if uv0.len() != positions.len() || uv0.iter().any(|p| !p.is_finite()) {
                bail!(
                    "{} has a TEXCOORD_0 of the wrong length or with non-finite values",
                    what(k)
                );
            }
            let raw_indices: Vec<u32> = match reader.read_indices() {
                Some(ix) => ix.into_u32().collect(),
                None => (0..positions.len() as u32).collect(),
            };
            if let Some(&bad) = raw_indices.iter().find(|&&i| i as usize >= positions.len()) {
                bail!(
                    "{}: index {bad} is out of range for {} vertices",
                    what(k),
                    positions.len()
                );
            }
            let mut indices = triangulate(mode, &raw_indices);
            if mirrored {
                for tri in indices.chunks_exact_mut(3) {
                    tri.swap(1, 2);
                }
            }
            let normals: Vec<Vec3> = match reader.read_normals() {
                Some(n) => {
                    let n: Vec<Vec3> = n.map(Vec3::from).collect();
                    if n.len() != positions.len() || n.iter().any(|v| !v.is_finite()) {
                        bail!("{} has a NORMAL attribute of the wrong length or with non-finite values", what(k));
                    }
                    n
                }
                None => Vec::new(),
            };

            let world_positions: Vec<Vec3> = positions
                .iter()
                .map(|&p| world.transform_point3(p))
                .collect();
            let world_normals = if normals.is_empty() {
                smooth_normals(&world_positions, &indices)
            } else {
                normals
                    .iter()
                    .map(|&n| (normal_matrix * n).normalize_or_zero())
                    .collect()
            };
            if let Some(bad) = world_positions.iter().position(|p| !p.is_finite()) {
                bail!(
                    "{}: vertex {bad} is not finite after the node transform",
                    what(k)
                );
            }

            let material = primitive
                .material()
                .index()
                .unwrap_or(self.default_material);
            self.instances.push(Instance {
                node: node_name.to_string(),
                mesh: mesh_name.clone(),
                positions: world_positions,
                normals: world_normals,
                lightmap_uvs: uvs,
                uv0,
                indices,
                material,
                lightmap: 0,
            });
            self.lightmap_keys.push(LightmapKey {
                key: key.clone(),
                atlas: atlas.clone(),
                res,
            });
        }
        Ok(())
    }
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

    /// Writes `builder` with root `extras.bundlebake.expected = value` and loads it.
    fn load_with_expected(tag: &str, value: Option<Value>) -> Result<Scene> {
        let dir =
            std::env::temp_dir().join(format!("bundlebake-expected-{}-{tag}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut builder = crate::scene::library::furnace(0.5, 1.0, 16);
        if let Some(v) = value {
            builder.root_extra("expected", v);
        }
        let path = dir.join("scene.gltf");
        builder.write_gltf(&path).unwrap();
        let scene = load(&path, &LoadOptions::default());
        let _ = std::fs::remove_dir_all(&dir);
        scene
    }

    #[test]
    fn expected_values_are_read_per_light_map_or_for_all() {
        let furnace = load_with_expected("default", None).unwrap();
        assert_eq!(
            furnace.expected,
            Some(vec![2.0]),
            "the furnace declares 1/(1-0.5)"
        );
        let all = load_with_expected("all", Some(serde_json::json!(3.5))).unwrap();
        assert_eq!(all.expected, Some(vec![3.5]));
        let named = load_with_expected("named", Some(serde_json::json!({"furnace": 0.25})));
        assert_eq!(named.unwrap().expected, Some(vec![0.25]));
        for (tag, bad, words) in [
            (
                "unknown",
                serde_json::json!({"floor": 1.0}),
                "'floor' is not a light map",
            ),
            (
                "missing",
                serde_json::json!({}),
                "light map 'furnace' has no value",
            ),
            ("negative", serde_json::json!(-1.0), "non-negative number"),
            (
                "string",
                serde_json::json!({"furnace": "2"}),
                "expected.furnace",
            ),
        ] {
            let message = format!("{:#}", load_with_expected(tag, Some(bad)).unwrap_err());
            assert!(
                message.contains(words) && message.contains("extras.bundlebake.expected"),
                "{tag}: {message}"
            );
        }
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
