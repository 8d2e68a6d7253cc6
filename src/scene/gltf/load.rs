//! glTF 2.0 (`.gltf`, `.glb`) to [`Scene`]: the loader's top level.
//!
//! The steps read in order: open the file and its buffers, read the root's
//! `extras.bundlebake` ([`super::extras`]), the materials (with their height maps), walk the
//! node tree into world-space instances ([`super::walk`]), then group instances into light
//! maps and take the bounds. Input is checked once, here, so that the GPU passes never see
//! NaNs, missing light-map UVs or out-of-range indices; every error names the file and the
//! mesh or node.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{anyhow, bail, Context as _, Result};
use glam::Vec3;

use super::extras::{bundlebake_extras, environment, environment_override, expected};
use super::options::{LoadOptions, UvMode};
use super::textures::{with_material_names, Textures};
use super::uv::{settle, NO_TEXCOORD_1};
use super::validate;
use super::walk::{LightmapKey, Walk};
use crate::scene::tessellation::{self, HeightMap, Tessellation, TessellationMode};
use crate::scene::texture::TextureImage;
use crate::scene::{
    sanitize_name, unique_stems, Aabb, AlphaMode, Cutout, Instance, LightmapDesc, Material, Scene,
    Unmapped, UnmappedReason,
};

/// `asset.generator` of a glTF file, without loading its buffers (to say which exporter
/// wrote it, e.g. [`BLENDER_GENERATOR`]).
pub fn generator(path: &Path) -> Result<Option<String>> {
    let gltf = validate::open(path)
        .map_err(|e| anyhow!("'{}' is not a readable glTF 2.0 file: {e}", path.display()))?;
    Ok(gltf.document.as_json().asset.generator.clone())
}

/// Loads `path` (a `.gltf` or `.glb`).
pub fn load(path: &Path, options: &LoadOptions) -> Result<Scene> {
    let display = path.display().to_string();
    if !path.exists() {
        bail!("scene file '{display}' does not exist");
    }
    let gltf = validate::open(path).map_err(|e| {
        let e = with_material_names(path, &e);
        anyhow!("'{display}' is not a readable glTF 2.0 file: {e}")
    })?;
    let base = path.parent().unwrap_or(Path::new("."));
    let doc = &gltf.document;
    // Before anything is read: the `gltf` crate's readers trust what these check.
    validate::named(&format!("'{display}'"), validate::asset_version(doc))?;
    validate::named(&format!("'{display}'"), validate::uris(doc))?;
    let buffers = gltf::import_buffers(doc, Some(base), gltf.blob.clone())
        .map_err(|e| anyhow!("'{display}': cannot load buffers: {e}"))?;
    validate::named(
        &format!("'{display}'"),
        validate::buffer_views(doc, &buffers),
    )?;

    let root_extras = bundlebake_extras(&doc.as_json().extras)
        .with_context(|| format!("'{display}': root extras"))?
        .unwrap_or_default();
    let (environment, environment_map) =
        match (&options.environment, root_extras.get("environment")) {
            (Some(o), _) => environment_override(o)?,
            (None, Some(v)) => environment(v, base).with_context(|| format!("'{display}'"))?,
            (None, None) => (Vec3::ZERO, None),
        };
    let (materials, height_maps, textures) = materials(doc, base, &buffers, &display)?;

    let scene = doc
        .default_scene()
        .or_else(|| doc.scenes().next())
        .ok_or_else(|| anyhow!("'{display}' has no scene"))?;
    validate::named(&format!("'{display}'"), validate::node_tree(doc, &scene))?;
    let mut walk = Walk {
        display: display.clone(),
        buffers: &buffers,
        // The last material is glTF's default one.
        default_material: materials.len() - 1,
        instances: Vec::new(),
        lights: Vec::new(),
        cameras: Vec::new(),
        lightmap_keys: Vec::new(),
        uv_problems: Vec::new(),
    };
    walk.scene(&scene, options)?;
    let Walk {
        mut instances,
        mut lightmap_keys,
        uv_problems,
        mut lights,
        cameras,
        ..
    } = walk;
    for light in &mut lights {
        light.intensity /= options.light_units.divisor();
    }
    if instances.is_empty() {
        bail!("'{display}' has no triangle meshes to bake");
    }
    let unmapped = leave_unmapped(
        &instances,
        &mut lightmap_keys,
        &uv_problems,
        &materials,
        options,
        &display,
    )?;
    let mut lightmaps = group_lightmaps(&mut instances, &lightmap_keys, &display)?;
    if lightmaps.is_empty() {
        bail!("'{display}': no mesh has a light map (every node sets lightmap: false or is an emitter without TEXCOORD_1): nothing to bake");
    }
    settle(
        &mut instances,
        &mut lightmaps,
        &lightmap_keys,
        &uv_problems,
        options,
        &display,
    )?;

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
        unmapped,
        environment,
        environment_map,
        lights,
        height_maps,
        textures: textures.into(),
        cameras,
        bounds,
        expected,
    })
}

/// The document's materials followed by glTF's default one (white, not emissive,
/// single-sided), the height maps their tessellation extras refer to and the colour images
/// their textures read ([`super::textures`]).
fn materials(
    doc: &gltf::Document,
    base: &Path,
    buffers: &[gltf::buffer::Data],
    display: &str,
) -> Result<(Vec<Material>, Vec<HeightMap>, Vec<TextureImage>)> {
    let mut textures = Textures::new(base, buffers);
    let mut height_maps: Vec<HeightMap> = Vec::new();
    let mut height_map_of = |texture_index: usize| -> Result<usize> {
        if let Some(k) = height_maps.iter().position(|h| h.texture == texture_index) {
            return Ok(k);
        }
        let texture = doc
            .textures()
            .nth(texture_index)
            .ok_or_else(|| anyhow!("texture {texture_index} does not exist"))?;
        height_maps.push(height_map(&texture, base, buffers)?);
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
            // glTF bounds the factor to [0, 1]; clamping it quietly would bake another
            // colour than the file says (and above 1 a surface would create energy).
            if base.iter().any(|c| !(0.0..=1.0).contains(c)) {
                bail!("'{display}': material '{name}': baseColorFactor {base:?} is outside [0, 1], which glTF 2.0 requires");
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
            let mut texture = |info: Option<gltf::texture::Info>, slot: &str| {
                info.map(|info| textures.reference(&info, slot))
                    .transpose()
                    .with_context(|| format!("'{display}': material '{name}'"))
            };
            let base_color_texture = texture(
                m.pbr_metallic_roughness().base_color_texture(),
                "baseColorTexture",
            )?;
            let emissive_texture = texture(m.emissive_texture(), "emissiveTexture")?;
            let normal_texture = m
                .normal_texture()
                .map(|n| {
                    let t = n.texture();
                    textures
                        .normal_reference(&t, n.tex_coord())
                        .map(|r| (r, n.scale()))
                })
                .transpose()
                .with_context(|| format!("'{display}': material '{name}'"))?;
            let alpha_mode = alpha_mode(&m, base[3])
                .with_context(|| format!("'{display}': material '{name}'"))?;
            Ok(Material {
                name,
                albedo: albedo.clamp(Vec3::ZERO, Vec3::ONE),
                emission,
                double_sided: m.double_sided(),
                tessellation,
                base_color_texture,
                emissive_texture,
                normal_texture,
                alpha_mode,
            })
        })
        .collect::<Result<_>>()?;
    materials.push(Material {
        name: "default".into(),
        albedo: Vec3::ONE,
        emission: Vec3::ZERO,
        double_sided: false,
        tessellation: None,
        base_color_texture: None,
        emissive_texture: None,
        normal_texture: None,
        alpha_mode: AlphaMode::Opaque,
    });
    Ok((materials, height_maps, textures.images))
}

/// The material's `alphaMode`, with `MASK`'s cutoff (glTF's default 0.5) and the base
/// colour factor's alpha `factor_alpha`.
fn alpha_mode(m: &gltf::Material, factor_alpha: f32) -> Result<AlphaMode> {
    Ok(match m.alpha_mode() {
        gltf::material::AlphaMode::Opaque => AlphaMode::Opaque,
        gltf::material::AlphaMode::Blend => AlphaMode::Blend,
        gltf::material::AlphaMode::Mask => {
            let cutoff = m.alpha_cutoff().unwrap_or(0.5);
            if !cutoff.is_finite() || cutoff < 0.0 || !factor_alpha.is_finite() {
                bail!("alphaCutoff {cutoff} (with baseColorFactor alpha {factor_alpha}) must be a finite number >= 0");
            }
            AlphaMode::Mask(Cutout {
                cutoff,
                factor_alpha,
            })
        }
    })
}

/// Which meshes bake without a light map: those whose node says `lightmap: false`, and
/// untextured emitters without `TEXCOORD_1` whose node names no map (unless `--uv
/// regenerate`), whose keys this clears. An emitter's map would hold only the light it
/// reflects, usually nothing beside what it emits, so generating UVs for it is wasted; a
/// textured emitter keeps its map, because its texels are how the texture's emission
/// reaches the bundles. Fails on an unmapped mesh whose emissive texture reads the
/// `TEXCOORD_1` it lacks.
fn leave_unmapped(
    instances: &[Instance],
    keys: &mut [Option<LightmapKey>],
    uv_problems: &[Option<String>],
    materials: &[Material],
    options: &LoadOptions,
    display: &str,
) -> Result<Vec<Unmapped>> {
    let mut unmapped: Vec<Unmapped> = Vec::new();
    for ((instance, key), problem) in instances.iter().zip(keys.iter_mut()).zip(uv_problems) {
        let material = &materials[instance.material];
        let emitter_without_uvs = key.as_ref().is_some_and(|k| {
            k.atlas.is_none()
                && !k.explicit_res
                && options.uv != UvMode::Regenerate
                && problem.as_deref() == Some(NO_TEXCOORD_1)
                && material.emission.max_element() > 0.0
                && material.emissive_texture.is_none()
        });
        let reason = match key {
            None => UnmappedReason::Extras,
            Some(_) if emitter_without_uvs => UnmappedReason::EmitterWithoutUvs,
            Some(_) => continue,
        };
        *key = None;
        if material.emissive_texture.is_some_and(|t| t.tex_coord == 1)
            && instance.lightmap_uvs.is_empty()
        {
            bail!(
                "'{display}': mesh '{}' (node '{}') has no light map and no usable TEXCOORD_1, but its material '{}' reads its emissiveTexture through TEXCOORD_1",
                instance.mesh, instance.node, material.name
            );
        }
        let entry = Unmapped {
            node: instance.node.clone(),
            mesh: instance.mesh.clone(),
            reason,
        };
        if !unmapped.contains(&entry) {
            unmapped.push(entry);
        }
    }
    Ok(unmapped)
}

/// Groups instances into light maps, by atlas name when given, else one per node; names
/// each map (sanitized, made unique) and sets every instance's `lightmap` (left `None` for
/// instances without a key: no light map).
fn group_lightmaps(
    instances: &mut [Instance],
    lightmap_keys: &[Option<LightmapKey>],
    display: &str,
) -> Result<Vec<LightmapDesc>> {
    let mut lightmaps: Vec<LightmapDesc> = Vec::new();
    let mut by_key: BTreeMap<String, usize> = BTreeMap::new();
    let mut res_of: Vec<(u32, String)> = Vec::new();
    for (instance, key) in instances.iter_mut().zip(lightmap_keys) {
        let Some(key) = key else { continue };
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
                lightmaps.push(LightmapDesc {
                    name,
                    wanted_name: None,
                    width: key.res,
                    height: key.res,
                    nodes: Vec::new(),
                    meshes: Vec::new(),
                    generated_uvs: None,
                });
                res_of.push((key.res, instance.node.clone()));
                by_key.insert(key.key.clone(), lightmaps.len() - 1);
                lightmaps.len() - 1
            }
        };
        instance.lightmap = Some(idx);
        let lm = &mut lightmaps[idx];
        if !lm.nodes.contains(&instance.node) || !lm.meshes.contains(&instance.mesh) {
            lm.nodes.push(instance.node.clone());
            lm.meshes.push(instance.mesh.clone());
        }
    }
    make_names_unique(&mut lightmaps);
    Ok(lightmaps)
}

/// Gives every map its own file stem once all have asked for one (so a later map's real
/// name is known before an earlier duplicate takes a suffix), keeping what was asked for
/// where it had to change.
fn make_names_unique(lightmaps: &mut [LightmapDesc]) {
    let wanted: Vec<String> = lightmaps.iter().map(|lm| lm.name.clone()).collect();
    for (lm, name) in lightmaps.iter_mut().zip(unique_stems(&wanted)) {
        if name != lm.name {
            lm.wanted_name = Some(std::mem::replace(&mut lm.name, name));
        }
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::Value;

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
}
