//! The scene's geometry, materials and light-map texel ranges, uploaded once per bake.

use std::sync::Arc;

use anyhow::{bail, Result};
use glam::{Vec2, Vec3};

use super::texel_access::{TexelAccess, TexelBinder};
use crate::scene::tessellation::Tessellation;
use crate::scene::texture::{self, TexelMaterials, TextureImage, TextureRef, UvTransform, Wrap};
use crate::scene::{Material, Scene};
use crate::vk::shaders::shared;
use crate::vk::{BindingLayout, Buffer, Context, UploadUsage, VertexFormat, VertexLayout};

/// Vertex format of the scene: position, light-map UV, normal, TEXCOORD_0, interleaved.
pub const VERTEX_FLOATS: usize = 10;

/// Shader input locations of the scene's vertex format.
pub const POSITION: u32 = 0;
pub const LIGHTMAP_UV: u32 = 1;
pub const NORMAL: u32 = 2;
pub const UV0: u32 = 3;

/// The scene's vertex format with only the attributes at `locations` (plain draws and the
/// shadow raster read position and both UV sets, the latter for cut-outs; tessellated draws
/// read everything).
pub fn vertex_layout(locations: &[u32]) -> VertexLayout {
    let all = [
        (POSITION, VertexFormat::Float3, 0),
        (LIGHTMAP_UV, VertexFormat::Float2, 12),
        (NORMAL, VertexFormat::Float3, 20),
        (UV0, VertexFormat::Float2, 32),
    ];
    VertexLayout {
        stride: (VERTEX_FLOATS * 4) as u32,
        attributes: all
            .into_iter()
            .filter(|a| locations.contains(&a.0))
            .collect(),
    }
}

/// One draw of a surface pass: an instance's index range and where its texels live.
#[derive(Clone, Copy, Debug)]
pub struct Draw {
    /// Index into the scene's instances.
    pub instance: usize,
    pub first_index: u32,
    pub index_count: u32,
    pub lightmap_first_texel: u32,
    pub lightmap_width: u32,
    pub lightmap_height: u32,
    pub material: u32,
    /// The material is cut out (`alphaMode: MASK`).
    pub cutout: bool,
    /// The material's tessellation, when it asks for one.
    pub tessellation: Option<Tessellation>,
}

pub struct GpuScene {
    pub vertices: Buffer,
    pub indices: Buffer,
    pub materials: Buffer,
    pub environment: Buffer,
    pub height_maps: Buffer,
    /// Per texel albedo and emission of textured materials (`BINDING_TEXEL_ALBEDO`,
    /// `BINDING_TEXEL_EMISSION`); one-entry dummies when nothing is textured.
    pub texel_albedo: Buffer,
    pub texel_emission: Buffer,
    /// Cut-out headers and alpha images (`BINDING_CUTOUTS`).
    pub cutouts: Buffer,
    /// Normal textures for the preview (`BINDING_NORMAL_MAPS`).
    pub normal_maps: Buffer,
    pub draws: Vec<Draw>,
    pub texel_count: u32,
    /// How the passes read this scene's per-texel buffers, and what binds them so.
    pub texel_binder: TexelBinder,
}

impl GpuScene {
    /// Uploads `scene`; `sampled[m]` marks materials whose emission the direct pass samples
    /// (the exchange then leaves it out).
    pub fn upload(ctx: &Arc<Context>, scene: &Scene, sampled: &[bool]) -> Result<Self> {
        let mut lightmap_offsets = Vec::with_capacity(scene.lightmaps.len());
        let mut texel_count: u64 = 0;
        for lm in &scene.lightmaps {
            lightmap_offsets.push(texel_count as u32);
            texel_count += lm.texel_count() as u64;
        }
        // Per-texel buffers hold 16 bytes a texel: at their bindings while they fit one
        // storage-buffer range, by address past it.
        let access = TexelAccess::for_texels(&ctx.info, texel_count)?;
        if texel_count >= u64::from(shared::NO_TEXEL) {
            bail!(
                "the light maps hold {texel_count} texels in all, more than a texel index can name"
            );
        }

        // Bundle fragments keep their material above the flag and tie-tolerance bits.
        let max_materials = 1u64 << (32 - shared::FRAGMENT_MATERIAL_SHIFT);
        if scene.materials.len() as u64 > max_materials {
            bail!(
                "the scene has {} materials, more than the {max_materials} a bundle fragment can name",
                scene.materials.len()
            );
        }

        let mut vertices: Vec<f32> = Vec::new();
        let mut indices: Vec<u32> = Vec::new();
        let mut draws = Vec::new();
        for (instance_index, instance) in scene.instances.iter().enumerate() {
            let base = (vertices.len() / VERTEX_FLOATS) as u32;
            for v in 0..instance.positions.len() {
                let (p, uv, n, uv0) = (
                    instance.positions[v],
                    // Zero where the instance has no light map (and maybe no UVs).
                    instance.lightmap_uvs.get(v).copied().unwrap_or_default(),
                    instance.normals[v],
                    instance.uv0[v],
                );
                vertices
                    .extend_from_slice(&[p.x, p.y, p.z, uv.x, uv.y, n.x, n.y, n.z, uv0.x, uv0.y]);
            }
            let first_index = indices.len() as u32;
            indices.extend(instance.indices.iter().map(|&i| base + i));
            // Without a light map, a 1×1 "map" at NO_TEXEL: every fragment's texel is the
            // sentinel, which the passes read as "occludes and emits, reflects nothing".
            let (first_texel, width, height) = match instance.lightmap {
                Some(m) => {
                    let lm = &scene.lightmaps[m];
                    (lightmap_offsets[m], lm.width, lm.height)
                }
                None => (shared::NO_TEXEL, 1, 1),
            };
            draws.push(Draw {
                instance: instance_index,
                first_index,
                index_count: instance.indices.len() as u32,
                lightmap_first_texel: first_texel,
                lightmap_width: width,
                lightmap_height: height,
                material: instance.material as u32,
                cutout: scene.materials[instance.material].cutout().is_some(),
                tessellation: scene.materials[instance.material].tessellation,
            });
        }
        let materials: Vec<[f32; 4]> = scene
            .materials
            .iter()
            .zip(sampled)
            .flat_map(|(m, &sampled)| {
                let mut flags = material_flags(m);
                let emits = m.emission != Vec3::ZERO || m.emissive_texture.is_some();
                if emits && !sampled {
                    flags |= shared::MATERIAL_CARRIED_EMISSION;
                }
                [
                    [m.albedo.x, m.albedo.y, m.albedo.z, flags as f32],
                    [
                        m.emission.x,
                        m.emission.y,
                        m.emission.z,
                        if sampled { 1.0 } else { 0.0 },
                    ],
                ]
            })
            .collect();

        let texel_materials = texture::texel_materials(scene).unwrap_or_else(|| TexelMaterials {
            albedo: vec![[0.0; 4]],
            emission: vec![[0.0; 4]],
        });

        Ok(Self {
            vertices: Buffer::with_data(ctx, "scene vertices", UploadUsage::Vertices, &vertices)?,
            indices: Buffer::with_data(ctx, "scene indices", UploadUsage::Indices, &indices)?,
            materials: Buffer::with_data(ctx, "materials", UploadUsage::Storage, &materials)?,
            environment: environment_buffer(ctx, scene)?,
            height_maps: height_map_buffer(ctx, scene)?,
            texel_albedo: access.upload(ctx, "texel albedo", &texel_materials.albedo)?,
            texel_emission: access.upload(ctx, "texel emission", &texel_materials.emission)?,
            cutouts: cutout_buffer(ctx, scene)?,
            normal_maps: normal_map_buffer(ctx, scene)?,
            draws,
            texel_count: texel_count as u32,
            texel_binder: TexelBinder::new(ctx, access)?,
        })
    }

    /// The index ranges of the draws, neighbours merged where neither is cut out (or both
    /// are of the same cut-out material): (first index, index count, cut-out material + 1 or
    /// 0), what the shadow raster draws in as few calls as it can.
    pub fn geometry_ranges(&self) -> Vec<[u32; 3]> {
        let mut ranges: Vec<[u32; 3]> = Vec::new();
        for d in &self.draws {
            let key = if d.cutout { d.material + 1 } else { 0 };
            match ranges.last_mut() {
                Some(last) if last[2] == key && last[0] + last[1] == d.first_index => {
                    last[1] += d.index_count;
                }
                _ => ranges.push([d.first_index, d.index_count, key]),
            }
        }
        ranges
    }

    /// Binds what every pass that reads the scene's materials may read.
    pub fn bind(&mut self, layout: &BindingLayout) -> Result<()> {
        layout.bind(shared::BINDING_MATERIALS, &self.materials);
        layout.bind(shared::BINDING_ENVIRONMENT, &self.environment);
        layout.bind(shared::BINDING_HEIGHT_MAPS, &self.height_maps);
        layout.bind(shared::BINDING_CUTOUTS, &self.cutouts);
        layout.bind(shared::BINDING_NORMAL_MAPS, &self.normal_maps);
        self.texel_binder.bind_table(layout);
        let binder = &mut self.texel_binder;
        binder.bind(layout, shared::BINDING_TEXEL_ALBEDO, &self.texel_albedo)?;
        binder.bind(layout, shared::BINDING_TEXEL_EMISSION, &self.texel_emission)
    }
}

/// The `MATERIAL_*` flags of `BINDING_MATERIALS`.
fn material_flags(m: &Material) -> u32 {
    let mut flags = 0;
    if m.double_sided {
        flags |= shared::MATERIAL_DOUBLE_SIDED;
    }
    if m.base_color_texture.is_some() {
        flags |= shared::MATERIAL_TEXTURED_ALBEDO;
    }
    if m.emissive_texture.is_some() {
        flags |= shared::MATERIAL_TEXTURED_EMISSION;
    }
    if m.cutout().is_some() {
        flags |= shared::MATERIAL_CUTOUT;
    }
    if m.normal_texture.is_some() {
        flags |= shared::MATERIAL_NORMAL_MAP;
    }
    flags
}

/// The cut-outs in the layout of `BINDING_CUTOUTS` (see `glsl/include/cutout.glsl`): one
/// header per material (zeros where it has none), then each alpha image that a cut-out
/// reads, once.
fn cutout_buffer(ctx: &Arc<Context>, scene: &Scene) -> Result<Buffer> {
    let mut buffer = HeadedTextures::new(scene);
    for (m, material) in scene.materials.iter().enumerate() {
        let Some(cutout) = material.cutout() else {
            continue;
        };
        let h = buffer.header(m);
        h[1] = cutout.cutoff.to_bits();
        h[2] = cutout.factor_alpha.to_bits();
        let Some(t) = material.base_color_texture else {
            continue;
        };
        let image = &scene.textures[t.image];
        if image.alpha.is_empty() {
            continue; // an opaque image: alpha 1 everywhere, the factor alone decides
        }
        buffer.sampled(m, &t, image, |image| {
            image.alpha.iter().map(|a| a.to_bits()).collect()
        });
    }
    buffer.upload(ctx, "cut-outs", "the cut-out (alphaMode MASK) textures")
}

/// A buffer of per-material texture headers (`CUTOUT_HEADER_WORDS` each, zeros where a
/// material has none) followed by the images they sample, each image once: the layout of
/// the cut-outs and of the normal maps.
struct HeadedTextures {
    words: Vec<u32>,
    /// Per scene texture, the first word of its image once added.
    image_start: Vec<Option<u32>>,
    images: Vec<u32>,
}

impl HeadedTextures {
    fn new(scene: &Scene) -> Self {
        let header = shared::CUTOUT_HEADER_WORDS as usize;
        Self {
            words: vec![0u32; header * scene.materials.len().max(1)],
            image_start: vec![None; scene.textures.len()],
            images: Vec::new(),
        }
    }

    /// Material `m`'s header words.
    fn header(&mut self, m: usize) -> &mut [u32] {
        let header = shared::CUTOUT_HEADER_WORDS as usize;
        &mut self.words[m * header..(m + 1) * header]
    }

    /// Makes material `m`'s header sample `t` (of `image`), adding the image's words
    /// (`encode`) the first time a header reads it.
    fn sampled(
        &mut self,
        m: usize,
        t: &TextureRef,
        image: &TextureImage,
        encode: impl FnOnce(&TextureImage) -> Vec<u32>,
    ) {
        let first = self.words.len() + self.images.len();
        let start = match self.image_start[t.image] {
            Some(start) => start,
            None => {
                self.images.extend(encode(image));
                *self.image_start[t.image].insert(first as u32)
            }
        };
        sampled_texture_header(self.header(m), t, image, start);
    }

    /// Uploads headers and images, refusing what would pass one storage-buffer range, with
    /// `what` named.
    fn upload(mut self, ctx: &Arc<Context>, name: &str, what: &str) -> Result<Buffer> {
        self.words.extend(self.images);
        if self.words.len() as u64 * 4 > ctx.info.max_storage_buffer_range {
            bail!(
                "{what} hold {} values, more than one storage buffer on this device addresses; use smaller textures",
                self.words.len()
            );
        }
        Buffer::with_data(ctx, name, UploadUsage::Storage, &self.words)
    }
}

/// Fills the sampling words of a texture header (`glsl/include/cutout.glsl`'s layout, shared
/// by the normal maps): flags (textured, nearest, TEXCOORD_1, wraps), the image's first word
/// `start`, its size, and KHR_texture_transform's offset, scale, sine and cosine. Words 1 and
/// 2 are the caller's.
fn sampled_texture_header(h: &mut [u32], t: &TextureRef, image: &TextureImage, start: u32) {
    let transform = t.transform.unwrap_or(UvTransform {
        offset: Vec2::ZERO,
        rotation: 0.0,
        scale: Vec2::ONE,
    });
    let (sin, cos) = transform.rotation.sin_cos();
    let wrap = |w: Wrap| match w {
        Wrap::Repeat => shared::CUTOUT_WRAP_REPEAT,
        Wrap::MirroredRepeat => shared::CUTOUT_WRAP_MIRRORED,
        Wrap::ClampToEdge => shared::CUTOUT_WRAP_CLAMP,
    };
    h[0] = shared::CUTOUT_TEXTURED
        | if t.nearest { shared::CUTOUT_NEAREST } else { 0 }
        | if t.tex_coord == 1 {
            shared::CUTOUT_TEXCOORD1
        } else {
            0
        }
        | wrap(t.wrap[0]) << 4
        | wrap(t.wrap[1]) << 6;
    h[3] = start;
    h[4] = image.width;
    h[5] = image.height;
    let floats = [
        transform.offset.x,
        transform.offset.y,
        transform.scale.x,
        transform.scale.y,
        sin,
        cos,
    ];
    for (word, f) in h[6..].iter_mut().zip(floats) {
        *word = f.to_bits();
    }
}

/// The normal maps in the layout of `BINDING_NORMAL_MAPS` (`glsl/include/normal_map.glsl`):
/// one header per material as the cut-outs' (word 1: the `scale`; zeros where it has none),
/// then each normal image that one reads, once, three floats a texel.
fn normal_map_buffer(ctx: &Arc<Context>, scene: &Scene) -> Result<Buffer> {
    let mut buffer = HeadedTextures::new(scene);
    for (m, material) in scene.materials.iter().enumerate() {
        let Some((t, scale)) = material.normal_texture else {
            continue;
        };
        buffer.header(m)[1] = scale.to_bits();
        buffer.sampled(m, &t, &scene.textures[t.image], |image| {
            let rgb = image.texels.iter().flat_map(|v| v.to_array());
            rgb.map(f32::to_bits).collect()
        });
    }
    buffer.upload(ctx, "normal maps", "the normal textures")
}

/// The height maps in the layout of `BINDING_HEIGHT_MAPS`: count, a (width, height, first
/// value) header per map, then the values.
fn height_map_buffer(ctx: &Arc<Context>, scene: &Scene) -> Result<Buffer> {
    let maps = &scene.height_maps;
    let mut data: Vec<f32> = vec![maps.len() as f32];
    let mut offset = 1 + 3 * maps.len();
    for m in maps {
        data.extend([m.width as f32, m.height as f32, offset as f32]);
        offset += m.values.len();
    }
    for m in maps {
        data.extend_from_slice(&m.values);
    }
    if (data.len() as u64) * 4 > ctx.info.max_storage_buffer_range || offset >= 1 << 24 {
        bail!("the height maps hold {offset} values, more than one storage buffer (or an f32 index) addresses; use smaller textures");
    }
    Buffer::with_data(ctx, "height maps", UploadUsage::Storage, &data)
}

/// The environment map in the layout of `BINDING_ENVIRONMENT`: a header vec4(width,
/// height, cos, sin of the rotation), then the texels. Without a map, a 1×1 black one, so
/// the binding is always valid.
fn environment_buffer(ctx: &Arc<Context>, scene: &Scene) -> Result<Buffer> {
    let mut data: Vec<[f32; 4]> = Vec::new();
    match &scene.environment_map {
        Some(map) => {
            let (sin, cos) = map.rotation_degrees.to_radians().sin_cos();
            data.reserve(map.texels.len() + 1);
            data.push([map.width as f32, map.height as f32, cos, sin]);
            data.extend(map.texels.iter().map(|t| [t.x, t.y, t.z, 0.0]));
        }
        None => data.extend([[1.0, 1.0, 1.0, 0.0], [0.0; 4]]),
    }
    let bytes = data.len() as u64 * 16;
    if bytes > ctx.info.max_storage_buffer_range {
        bail!(
            "the environment map needs {bytes} bytes on the device, more than its maxStorageBufferRange ({}); use a smaller map",
            ctx.info.max_storage_buffer_range
        );
    }
    Buffer::with_data(ctx, "environment map", UploadUsage::Storage, &data)
}
