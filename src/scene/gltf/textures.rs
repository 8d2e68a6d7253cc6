//! Materials' colour textures (`baseColorTexture`, `emissiveTexture`): each image is
//! decoded once (PNG or JPEG, from a file next to the glTF, a data URI or a `.glb` buffer
//! view), converted from sRGB to linear, and shared by every material that reads it.
//!
//! Anything else is refused with the image and the material named, before anything is
//! baked: KTX2 or WebP (not decoded; a bake with the factor alone would silently look
//! wrong), a missing file, bytes that do not decode. Texture indices out of range never
//! get here: the `gltf` crate's validation rejects the document first, naming the
//! material's index and slot.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{anyhow, bail, Result};
use glam::{Vec2, Vec3};

use crate::scene::texture::{srgb_to_linear, TextureImage, TextureRef, UvTransform, Wrap};

/// How an image's 8- and 16-bit channels map to values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Encoding {
    /// Colour: sRGB to linear light.
    Srgb,
    /// Data (normal maps): v / max, as stored.
    Linear,
}

/// Decoded images so far, by glTF image index and encoding.
pub(super) struct Textures<'a> {
    pub base: &'a Path,
    pub buffers: &'a [gltf::buffer::Data],
    pub images: Vec<TextureImage>,
    by_index: BTreeMap<(usize, Encoding), usize>,
}

impl<'a> Textures<'a> {
    pub fn new(base: &'a Path, buffers: &'a [gltf::buffer::Data]) -> Self {
        Self {
            base,
            buffers,
            images: Vec::new(),
            by_index: BTreeMap::new(),
        }
    }

    /// The material's texture in slot `slot` (for messages), its image decoded as sRGB colour.
    pub fn reference(&mut self, info: &gltf::texture::Info, slot: &str) -> Result<TextureRef> {
        let transform = info.texture_transform();
        let tex_coord = transform
            .as_ref()
            .and_then(|t| t.tex_coord())
            .unwrap_or(info.tex_coord());
        let transform = transform.map(|t| UvTransform {
            offset: Vec2::from(t.offset()),
            rotation: t.rotation(),
            scale: Vec2::from(t.scale()),
        });
        self.reference_to(&info.texture(), tex_coord, transform, slot, Encoding::Srgb)
    }

    /// The material's `normalTexture`, its image decoded linear (the `gltf` crate reads no
    /// KHR_texture_transform on it, so none applies).
    pub fn normal_reference(
        &mut self,
        texture: &gltf::texture::Texture,
        tex_coord: u32,
    ) -> Result<TextureRef> {
        self.reference_to(texture, tex_coord, None, "normalTexture", Encoding::Linear)
    }

    fn reference_to(
        &mut self,
        texture: &gltf::texture::Texture,
        tex_coord: u32,
        transform: Option<UvTransform>,
        slot: &str,
        encoding: Encoding,
    ) -> Result<TextureRef> {
        let sampler = texture.sampler();
        let image = texture.source();
        let what = format!(
            "{slot}: image '{}' (texture {})",
            image
                .name()
                .map_or_else(|| format!("image {}", image.index()), str::to_string),
            texture.index()
        );
        let image = self
            .image(&image, encoding)
            .map_err(|e| anyhow!("{what}: {e:#}"))?;
        if tex_coord > 1 {
            bail!("{what}: TEXCOORD_{tex_coord} is not read (only TEXCOORD_0 and TEXCOORD_1)");
        }
        use gltf::texture::{MagFilter, WrappingMode};
        let wrap = |w: WrappingMode| match w {
            WrappingMode::Repeat => Wrap::Repeat,
            WrappingMode::MirroredRepeat => Wrap::MirroredRepeat,
            WrappingMode::ClampToEdge => Wrap::ClampToEdge,
        };
        if let Some(t) = transform {
            if !(t.offset.is_finite() && t.scale.is_finite() && t.rotation.is_finite()) {
                bail!("{what}: KHR_texture_transform has a non-finite value");
            }
        }
        Ok(TextureRef {
            image,
            tex_coord,
            wrap: [wrap(sampler.wrap_s()), wrap(sampler.wrap_t())],
            nearest: sampler.mag_filter() == Some(MagFilter::Nearest),
            transform,
        })
    }

    /// Index into `images` of glTF image `image` decoded as `encoding`, decoding it the
    /// first time.
    fn image(&mut self, image: &gltf::image::Image, encoding: Encoding) -> Result<usize> {
        if let Some(&k) = self.by_index.get(&(image.index(), encoding)) {
            return Ok(k);
        }
        use gltf::image::Source;
        let (mime, uri) = match image.source() {
            Source::View { mime_type, .. } => (Some(mime_type), None),
            Source::Uri { uri, mime_type } => (mime_type, Some(uri)),
        };
        let data_mime = uri
            .and_then(|u| u.strip_prefix("data:"))
            .and_then(|u| u.split([';', ',']).next());
        let extension = uri
            .filter(|u| !u.starts_with("data:"))
            .and_then(|u| u.rsplit('.').next())
            .map(str::to_ascii_lowercase);
        let format = mime.or(data_mime).map(str::to_string).or(extension);
        if let Some(f) = format.as_deref() {
            if ["image/ktx2", "ktx2", "image/webp", "webp"].contains(&f) {
                bail!("is {f}, which bundlebake does not decode (PNG and JPEG only); convert it to PNG");
            }
        }
        if let Some(uri) = uri.filter(|u| !u.starts_with("data:")) {
            let path = self.base.join(uri);
            if !path.exists() {
                bail!("file '{}' does not exist", path.display());
            }
        }
        let data = gltf::image::Data::from_source(image.source(), Some(self.base), self.buffers)
            .map_err(|e| anyhow!("cannot decode it as PNG or JPEG: {e}"))?;
        let name = image
            .name()
            .map_or_else(|| format!("image {}", image.index()), str::to_string);
        let texels = linear_rgb(&data, encoding)?;
        self.images.push(TextureImage {
            name,
            width: data.width,
            height: data.height,
            texels,
            alpha: alpha(&data),
        });
        self.by_index
            .insert((image.index(), encoding), self.images.len() - 1);
        Ok(self.images.len() - 1)
    }
}

/// The image's RGB in linear light (8- and 16-bit channels are sRGB, or as stored for
/// [`Encoding::Linear`]; grey images give grey); alpha is dropped.
fn linear_rgb(data: &gltf::image::Data, encoding: Encoding) -> Result<Vec<Vec3>> {
    use gltf::image::Format;
    let (channels, bytes) = match data.format {
        Format::R8 => (1, 1),
        Format::R8G8 => (2, 1),
        Format::R8G8B8 => (3, 1),
        Format::R8G8B8A8 => (4, 1),
        Format::R16 => (1, 2),
        Format::R16G16 => (2, 2),
        Format::R16G16B16 => (3, 2),
        Format::R16G16B16A16 => (4, 2),
        Format::R32G32B32FLOAT | Format::R32G32B32A32FLOAT => {
            bail!("is a floating-point image; colour textures must be 8- or 16-bit sRGB")
        }
    };
    let count = (data.width * data.height) as usize;
    if count == 0 || data.pixels.len() < count * channels * bytes {
        bail!("is empty or shorter than its size");
    }
    let decode = |v: f32| match encoding {
        Encoding::Srgb => srgb_to_linear(v),
        Encoding::Linear => v,
    };
    let lut: Vec<f32> = (0..256).map(|v| decode(v as f32 / 255.0)).collect();
    let channel = |texel: usize, c: usize| -> f32 {
        let o = (texel * channels + c) * bytes;
        if bytes == 1 {
            lut[data.pixels[o] as usize]
        } else {
            let v = u16::from_le_bytes([data.pixels[o], data.pixels[o + 1]]);
            decode(v as f32 / 65535.0)
        }
    };
    Ok((0..count)
        .map(|t| {
            if channels < 3 {
                Vec3::splat(channel(t, 0))
            } else {
                Vec3::new(channel(t, 0), channel(t, 1), channel(t, 2))
            }
        })
        .collect())
}

/// The image's alpha channel in [0, 1] (linear, as glTF defines it; grey-alpha images
/// decode as two channels), or nothing for an image without one. [`linear_rgb`] has
/// checked the format and the length.
fn alpha(data: &gltf::image::Data) -> Vec<f32> {
    use gltf::image::Format;
    let (channels, bytes) = match data.format {
        Format::R8G8 => (2, 1),
        Format::R8G8B8A8 => (4, 1),
        Format::R16G16 => (2, 2),
        Format::R16G16B16A16 => (4, 2),
        _ => return Vec::new(),
    };
    let count = (data.width * data.height) as usize;
    (0..count)
        .map(|t| {
            let o = (t * channels + channels - 1) * bytes;
            if bytes == 1 {
                f32::from(data.pixels[o]) / 255.0
            } else {
                f32::from(u16::from_le_bytes([data.pixels[o], data.pixels[o + 1]])) / 65535.0
            }
        })
        .collect()
}

/// `message` (the `gltf` crate's validation error for `path`) with the names of the
/// materials it points at (`materials[3]...` → material 3 is 'floor'), so an out-of-range
/// texture index names its material; `message` unchanged when the file cannot be re-read.
pub(super) fn with_material_names(path: &Path, message: &str) -> String {
    let Some(doc) = std::fs::read(path)
        .ok()
        .and_then(|bytes| gltf::Gltf::from_slice_without_validation(&bytes).ok())
    else {
        return message.to_string();
    };
    let materials = &doc.document.as_json().materials;
    let mut named: Vec<String> = Vec::new();
    for part in message.split("materials[").skip(1) {
        let Some(index) = part.split(']').next().and_then(|i| i.parse::<usize>().ok()) else {
            continue;
        };
        if let Some(name) = materials.get(index).and_then(|m| m.name.as_deref()) {
            let note = format!("material {index} is '{name}'");
            if !named.contains(&note) {
                named.push(note);
            }
        }
    }
    if named.is_empty() {
        message.to_string()
    } else {
        format!("{message} ({})", named.join(", "))
    }
}
