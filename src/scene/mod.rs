//! The scene as the baker sees it: world-space triangles with light-map UVs, Lambertian
//! materials, light-map layout and the environment.
//!
//! Everything here is plain data, independent of Vulkan: the loader ([`load`]) flattens a
//! glTF node hierarchy into [`Instance`]s already in world space, so that bake passes draw
//! them with one vertex format and no per-node matrices, and every later stage (coverage,
//! output naming, the manifest) works from the same description.

pub mod atlas;
pub mod builder;
pub mod charts;
pub mod environment;
pub mod geometry;
pub mod gltf;
pub mod library;
pub mod lightmap;
pub mod tessellation;
pub mod texture;
pub mod unwrap;

use std::path::PathBuf;
use std::sync::Arc;

use glam::{Vec2, Vec3};

use environment::EnvironmentMap;
use tessellation::{HeightMap, Tessellation};
use texture::{TextureImage, TextureRef};

pub use self::gltf::{
    generator, load, EnvironmentOverride, LightUnits, LoadOptions, UvMode, BLENDER_GENERATOR,
    MAX_LIGHTMAP_RES,
};

/// A Lambertian material with emission.
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    pub name: String,
    /// Diffuse reflectance per channel, in [0, 1].
    pub albedo: Vec3,
    /// Emitted radiance (glTF `emissiveFactor` × `KHR_materials_emissive_strength`).
    pub emission: Vec3,
    /// A double-sided emissive surface emits from its back face too.
    pub double_sided: bool,
    /// Hardware tessellation the material asks for (its extras).
    pub tessellation: Option<Tessellation>,
    /// `baseColorTexture`: the albedo is [`Material::albedo`] times this texture.
    pub base_color_texture: Option<TextureRef>,
    /// `emissiveTexture`: the emission is [`Material::emission`] times this texture.
    pub emissive_texture: Option<TextureRef>,
    /// `normalTexture`, decoded linear (tangent-space normals, `2 rgb - 1`), with its
    /// `scale`. The bake lights the geometric normal; the preview reads this with the
    /// directional maps (`--directional sh-l1`), as an engine would.
    pub normal_texture: Option<(TextureRef, f32)>,
    /// glTF `alphaMode`: opaque, cut out (`MASK`) or blended.
    pub alpha_mode: AlphaMode,
}

/// glTF `alphaMode`, as the bake treats it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AlphaMode {
    Opaque,
    /// `MASK`: a cut-out.
    Mask(Cutout),
    /// `BLEND`: baked as opaque (light does not pass through; the plan says so).
    Blend,
}

/// A cut-out (glTF `alphaMode: MASK`): the surface exists only where its alpha, the base
/// colour factor's alpha times the `baseColorTexture`'s, is at least `cutoff`. Cut-away
/// parts neither occlude, reflect nor emit, in the bundles, the shadow maps, the preview
/// and the CPU reference alike.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cutout {
    /// `alphaCutoff` (glTF's default 0.5).
    pub cutoff: f32,
    /// `baseColorFactor`'s alpha.
    pub factor_alpha: f32,
}

impl Material {
    /// The cut-out, for `alphaMode: MASK`.
    pub fn cutout(&self) -> Option<Cutout> {
        match self.alpha_mode {
            AlphaMode::Mask(c) => Some(c),
            _ => None,
        }
    }

    /// Whether the surface exists at a point whose TEXCOORD_0 and TEXCOORD_1 are `uv0` and
    /// `uv1` (always for materials without a cut-out).
    pub fn is_solid_at(&self, textures: &[TextureImage], uv0: Vec2, uv1: Vec2) -> bool {
        let Some(cutout) = self.cutout() else {
            return true;
        };
        let texture = self.base_color_texture.map_or(1.0, |t| {
            t.sample_alpha(textures, if t.tex_coord == 1 { uv1 } else { uv0 })
        });
        cutout.factor_alpha * texture >= cutout.cutoff
    }
}

/// One triangle primitive of one node, transformed to world space.
#[derive(Clone, Debug)]
pub struct Instance {
    pub node: String,
    pub mesh: String,
    /// Which primitive of the glTF file it was read from (`None` for scenes made in code):
    /// what the baked glTF needs to put generated light-map UVs back on the file's meshes.
    pub source: Option<SourcePrimitive>,
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    /// TEXCOORD_1: where each vertex lands in its light map (glTF v = 0 is the top row).
    pub lightmap_uvs: Vec<Vec2>,
    /// TEXCOORD_0 (zeros when absent): where height maps are read.
    pub uv0: Vec<Vec2>,
    /// Triangle list; wound counter-clockwise seen from the front (mirroring transforms are
    /// already undone by the loader).
    pub indices: Vec<u32>,
    pub material: usize,
    /// Index into [`Scene::lightmaps`]; `None` for a surface baked without a light map (it
    /// occludes and emits, and reflects nothing; [`Scene::unmapped`] says why).
    pub lightmap: Option<usize>,
}

/// A mesh of a node that bakes without a light map, and why: the plan and the manifest list
/// these, so a missing output file is never a surprise.
#[derive(Clone, Debug, PartialEq)]
pub struct Unmapped {
    pub node: String,
    pub mesh: String,
    pub reason: UnmappedReason,
}

/// Why a mesh has no light map.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UnmappedReason {
    /// Its node's `extras.bundlebake.lightmap` is `false`.
    Extras,
    /// Its material emits (untextured) and it has no `TEXCOORD_1`, and its node names no
    /// light map: an emitter's map would hold only the light it reflects, so no UVs are
    /// generated for it (`--uv regenerate` or a `lightmap` name gives it one).
    EmitterWithoutUvs,
}

impl UnmappedReason {
    /// A phrase for the plan and the manifest.
    pub fn describe(self) -> &'static str {
        match self {
            Self::Extras => "extras.bundlebake.lightmap is false",
            Self::EmitterWithoutUvs => "emitter without TEXCOORD_1 (--uv regenerate or a lightmap name in its node's extras gives it a map)",
        }
    }
}

/// An [`Instance`]'s place in its glTF file, kept through light-map UV generation.
#[derive(Clone, Debug, PartialEq)]
pub struct SourcePrimitive {
    /// Index of the node in the document's `nodes`.
    pub node: usize,
    /// Index of the node's mesh in `meshes`, and of the primitive in its `primitives`.
    pub mesh: usize,
    pub primitive: usize,
    /// The node's world transform mirrors, so the loader reversed every triangle's winding.
    pub mirrored: bool,
    /// Per instance vertex, the primitive's vertex it was made from: generated UVs split
    /// vertices at chart seams and drop unused ones, so this is not the identity then.
    pub vertices: Vec<u32>,
}

/// What kind of `KHR_lights_punctual` light, with a spot light's cone.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LightKind {
    /// Parallel light along [`PunctualLight::direction`]; intensity in lux.
    Directional,
    /// Light from a point in all directions; intensity in candela.
    Point,
    /// A point light limited to a cone about [`PunctualLight::direction`]: full inside
    /// `inner_cone`, fading to nothing at `outer_cone` (half-angles, radians).
    Spot { inner_cone: f32, outer_cone: f32 },
}

/// A `KHR_lights_punctual` light, placed in world space.
#[derive(Clone, Debug, PartialEq)]
pub struct PunctualLight {
    pub name: String,
    pub kind: LightKind,
    /// Colour × intensity: candela (point, spot) or lux (directional), per channel.
    pub intensity: Vec3,
    pub position: Vec3,
    /// Unit direction the light shines along (the node's local -Z).
    pub direction: Vec3,
    /// Distance past which a point or spot light has no effect (`None`: unlimited).
    pub range: Option<f32>,
}

/// A glTF perspective camera, placed in world space.
#[derive(Clone, Debug, PartialEq)]
pub struct Camera {
    pub name: String,
    pub position: Vec3,
    /// Unit view direction (the node's local -Z) and up (local +Y).
    pub forward: Vec3,
    pub up: Vec3,
    /// Vertical field of view, radians.
    pub yfov: f32,
    pub znear: f32,
    pub aspect_ratio: Option<f32>,
}

/// One output light map: a node's own, or an atlas shared by several nodes.
#[derive(Clone, Debug)]
pub struct LightmapDesc {
    /// File stem of the output (sanitized, at most [`MAX_STEM`] bytes before a uniqueness
    /// suffix, unique ignoring ASCII case).
    pub name: String,
    /// The stem this map asked for (sanitized and bounded), when it was taken and `name`
    /// is a renamed one; reported and written to the manifest.
    pub wanted_name: Option<String>,
    pub width: u32,
    pub height: u32,
    /// Nodes that bake into this map.
    pub nodes: Vec<String>,
    /// Their meshes, in the same order.
    pub meshes: Vec<String>,
    /// Set when the loader generated this map's light-map UVs (`None`: as authored).
    pub generated_uvs: Option<GeneratedUvs>,
}

/// How and why a light map's UVs were generated (see `scene::atlas`).
#[derive(Clone, Debug, PartialEq)]
pub struct GeneratedUvs {
    /// One line per mesh: "mesh 'a' (node 'b'): has no TEXCOORD_1", or "--uv regenerate".
    pub reasons: Vec<String>,
    /// Authored UVs were unusable and replaced (`--uv auto`): worth a warning.
    pub replaced_unusable: bool,
    pub charts: usize,
    /// World size of a texel, metres.
    pub texel_size: f32,
    /// Fraction of the map's texels inside chart rectangles, and inside the charts proper.
    pub rect_utilisation: f32,
    pub chart_utilisation: f32,
    /// Time spent charting and packing (all generated maps up to this one).
    pub seconds: f32,
}

impl LightmapDesc {
    pub fn texel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }
}

/// Axis-aligned bounds.
#[derive(Clone, Copy, Debug)]
pub struct Aabb {
    pub min: Vec3,
    pub max: Vec3,
}

impl Aabb {
    pub fn empty() -> Self {
        Self {
            min: Vec3::splat(f32::INFINITY),
            max: Vec3::splat(f32::NEG_INFINITY),
        }
    }

    pub fn extend(&mut self, p: Vec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }

    pub fn center(&self) -> Vec3 {
        (self.min + self.max) * 0.5
    }

    /// Radius of the bounding sphere around [`Aabb::center`].
    pub fn radius(&self) -> f32 {
        (self.max - self.min).length() * 0.5
    }
}

/// A loaded scene, ready to bake.
#[derive(Clone, Debug)]
pub struct Scene {
    pub source: PathBuf,
    pub materials: Vec<Material>,
    pub instances: Vec<Instance>,
    pub lightmaps: Vec<LightmapDesc>,
    /// Meshes baked without a light map (instances whose `lightmap` is `None`), each once.
    pub unmapped: Vec<Unmapped>,
    /// Constant radiance arriving from every direction where nothing is in the way (zero
    /// when an environment map is given).
    pub environment: Vec3,
    /// A lat-long environment map, which replaces the constant.
    pub environment_map: Option<EnvironmentMap>,
    /// Punctual lights (`KHR_lights_punctual`).
    pub lights: Vec<PunctualLight>,
    /// Height maps that tessellated materials displace by.
    pub height_maps: Vec<HeightMap>,
    /// Colour images that materials' textures read ([`TextureRef::image`]), linear. Shared:
    /// copies of the scene with other light-map sizes (lookup cells, `bake::detail`) or for
    /// the CPU reference do not copy the images.
    pub textures: Arc<[TextureImage]>,
    /// Perspective cameras of the glTF (for the preview renderer).
    pub cameras: Vec<Camera>,
    pub bounds: Aabb,
    /// The analytic E/π of each light map (in [`Scene::lightmaps`] order, the same for every
    /// covered texel and channel), when the file declares one in root
    /// `extras.bundlebake.expected`; what `bundlebake sweep` measures error against.
    pub expected: Option<Vec<f32>>,
}

impl Scene {
    /// Bounds of what instance `index` may rasterize, tessellation included.
    pub fn instance_bounds(&self, index: usize) -> Aabb {
        let instance = &self.instances[index];
        let tessellation = self.materials[instance.material].tessellation.as_ref();
        self::gltf::load::instance_bounds(instance, tessellation)
    }

    pub fn triangle_count(&self) -> usize {
        self.instances.iter().map(|i| i.indices.len() / 3).sum()
    }

    pub fn texel_count(&self) -> usize {
        self.lightmaps.iter().map(LightmapDesc::texel_count).sum()
    }

    /// Largest albedo of any channel of any material that is actually used on a light-mapped
    /// surface (a surface without a map keeps no light to reflect).
    pub fn max_albedo(&self) -> f32 {
        self.instances
            .iter()
            .filter(|i| i.lightmap.is_some())
            .map(|i| self.materials[i.material].albedo.max_element())
            .fold(0.0, f32::max)
    }

    /// Largest radiance any surface emits or the environment sends.
    pub fn max_emitted_radiance(&self) -> f32 {
        self.instances
            .iter()
            .map(|i| self.materials[i.material].emission.max_element())
            .fold(self.max_environment_radiance(), f32::max)
    }

    /// Largest radiance the environment (constant or map) sends.
    pub fn max_environment_radiance(&self) -> f32 {
        let map = self
            .environment_map
            .as_ref()
            .map_or(0.0, EnvironmentMap::max_radiance);
        self.environment.max_element().max(map)
    }

    pub fn has_environment(&self) -> bool {
        self.max_environment_radiance() > 0.0
    }

    /// Instances whose material asks for tessellation.
    pub fn tessellated_instances(&self) -> impl Iterator<Item = (&Instance, &Tessellation)> {
        self.instances.iter().filter_map(|i| {
            self.materials[i.material]
                .tessellation
                .as_ref()
                .map(|t| (i, t))
        })
    }

    pub fn has_lights(&self) -> bool {
        self.lights.iter().any(|l| l.intensity.max_element() > 0.0)
    }

    pub fn has_emitters(&self) -> bool {
        self.instances
            .iter()
            .any(|i| self.materials[i.material].emission.max_element() > 0.0)
    }
}

/// Longest file stem [`sanitize_name`] gives, in bytes: with `.exr`/`.png`, a `_N` suffix
/// and a staging path around it, far from the 255-byte limit of common file systems, and
/// still long enough to read.
pub const MAX_STEM: usize = 96;

/// Makes a name safe as a file stem: letters, digits, `-`, `_` and `.` stay, the rest
/// becomes `_`; leading dots are dropped so no hidden files appear. A stem longer than
/// [`MAX_STEM`] keeps its start and ends in `_` + 8 hex digits of a hash of the whole name,
/// so a node named by 300 characters bakes (the file system refused it) and two long names
/// that share a start stay apart.
pub fn sanitize_name(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect();
    let s = s.trim_start_matches('.');
    if s.len() <= MAX_STEM {
        return s.to_string();
    }
    // All ASCII by now, so any byte index is a character boundary.
    format!("{}_{:08x}", &s[..MAX_STEM - 9], fnv1a(name.as_bytes()))
}

/// 32-bit FNV-1a: a hash fixed by its definition, so a shortened stem is the same in every
/// build and run (std's hasher promises neither).
fn fnv1a(bytes: &[u8]) -> u32 {
    bytes.iter().fold(0x811c_9dc5, |h, &b| {
        (h ^ u32::from(b)).wrapping_mul(0x0100_0193)
    })
}

/// Makes the stems `wanted` (in order) unique, ignoring ASCII case, so no two maps share a
/// file on a case-insensitive file system either (macOS, Windows): the first map that wants
/// a stem gets it; a later one gets `<stem>_2`, `_3`, …, the first that no map wants and no
/// earlier map got, so a generated suffix never takes a name a map asked for (`a`, `a`,
/// `a_2` give `a`, `a_3`, `a_2`).
pub fn unique_stems(wanted: &[String]) -> Vec<String> {
    let key = |s: &str| s.to_ascii_lowercase();
    let asked: std::collections::BTreeSet<String> = wanted.iter().map(|w| key(w)).collect();
    let mut given = std::collections::BTreeSet::new();
    wanted
        .iter()
        .map(|w| {
            let mut name = w.clone();
            let mut n = 1;
            while given.contains(&key(&name)) || (n > 1 && asked.contains(&key(&name))) {
                n += 1;
                name = format!("{w}_{n}");
            }
            given.insert(key(&name));
            name
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sanitize_keeps_safe_characters_and_drops_the_rest() {
        assert_eq!(sanitize_name("Floor.001"), "Floor.001");
        assert_eq!(sanitize_name("a/b\\c d:e"), "a_b_c_d_e");
        assert_eq!(sanitize_name("../x"), "_x");
        assert_eq!(sanitize_name(""), "");
    }

    #[test]
    fn long_names_are_shortened_with_a_hash_of_the_whole_name() {
        let (a, b) = ("x".repeat(300), format!("{}y", "x".repeat(299)));
        let (sa, sb) = (sanitize_name(&a), sanitize_name(&b));
        assert_eq!(sa.len(), MAX_STEM);
        assert_eq!(sb.len(), MAX_STEM);
        assert_ne!(sa, sb, "names that share a long start stay apart");
        assert!(sa.starts_with(&"x".repeat(MAX_STEM - 9)), "{sa}");
        assert_eq!(sanitize_name(&a), sa, "the same name gives the same stem");
        assert_eq!(sanitize_name(&"z".repeat(MAX_STEM)), "z".repeat(MAX_STEM));
    }

    #[test]
    fn unique_stems_never_take_a_name_a_map_asked_for() {
        let names = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        assert_eq!(
            unique_stems(&names(&["a", "a", "a_2"])),
            names(&["a", "a_3", "a_2"])
        );
        assert_eq!(
            unique_stems(&names(&["Floor", "floor", "FLOOR_2"])),
            names(&["Floor", "floor_3", "FLOOR_2"])
        );
        assert_eq!(
            unique_stems(&names(&["a", "a", "a"])),
            names(&["a", "a_2", "a_3"])
        );
        assert_eq!(unique_stems(&names(&["b", "c"])), names(&["b", "c"]));
    }
}
