//! Colour textures of materials (glTF `baseColorTexture`, `emissiveTexture`): decoded
//! images in linear light, how a material samples them, and the per-texel means the bake
//! uses.
//!
//! Why per-texel means. A light-map texel is one value for a patch of surface; the bundles
//! reflect light off it with one albedo, so the albedo it uses is the texture's mean over
//! the texel's footprint (the same footprint the texel G-buffer is built from: the
//! triangles' TEXCOORD_1 clipped to the texel square), sampled on a grid of points fine
//! enough for the texture's resolution there. The CPU reference instead samples the
//! texture at each path vertex ([`TextureRef::sample`]), so the two stay independent
//! estimates of the same scene.
//!
//! Images are sRGB-encoded (as glTF requires for both colour textures) and decoded to
//! linear once, at load; alpha is linear and kept for cut-outs (`alphaMode: MASK`, see
//! [`super::Cutout`]), sampled exactly like the colour. Filtering:
//! `magFilter` NEAREST samples the nearest image pixel, anything else bilinearly; mipmaps
//! are not needed, since footprints are averaged by sampling. Wrap modes per axis: repeat,
//! mirrored repeat, clamp to edge. `KHR_texture_transform` (offset, rotation, scale,
//! texCoord) is applied to the UVs before sampling.

use glam::{Vec2, Vec3};

use super::lightmap::{barycentric, closest_point_in_triangle, touched_texels};
use super::Scene;

/// A decoded colour image, linear RGB, row 0 at v = 0.
#[derive(Clone, Debug, PartialEq)]
pub struct TextureImage {
    /// glTF image name or `image N`, for messages.
    pub name: String,
    pub width: u32,
    pub height: u32,
    pub texels: Vec<Vec3>,
    /// Alpha per texel in [0, 1]; empty when the image has no alpha channel (opaque).
    pub alpha: Vec<f32>,
}

/// A glTF sampler wrap mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wrap {
    Repeat,
    MirroredRepeat,
    ClampToEdge,
}

/// How a material reads one of its textures.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TextureRef {
    /// Index into [`Scene::textures`].
    pub image: usize,
    /// 0: TEXCOORD_0 ([`super::Instance::uv0`]); 1: TEXCOORD_1 (the light-map UVs).
    pub tex_coord: u32,
    /// Wrap in u and v.
    pub wrap: [Wrap; 2],
    /// `magFilter` NEAREST: no bilinear interpolation.
    pub nearest: bool,
    /// `KHR_texture_transform`: offset, rotation (radians), scale.
    pub transform: Option<UvTransform>,
}

/// `KHR_texture_transform`'s affine map: uv' = offset + R(rotation) · (scale ⊙ uv).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UvTransform {
    pub offset: Vec2,
    pub rotation: f32,
    pub scale: Vec2,
}

impl UvTransform {
    /// The extension's matrix translation × rotation × scale, with its rotation
    /// `mat3(cos, sin, 0, -sin, cos, 0, 0, 0, 1)` (columns).
    pub fn apply(&self, uv: Vec2) -> Vec2 {
        let s = uv * self.scale;
        let (sin, cos) = self.rotation.sin_cos();
        self.offset + Vec2::new(cos * s.x - sin * s.y, sin * s.x + cos * s.y)
    }
}

/// One 8- or 16-bit sRGB channel value in [0, 1] to linear (IEC 61966-2-1).
pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

fn wrap(i: i64, n: u32, mode: Wrap) -> usize {
    let n = n as i64;
    (match mode {
        Wrap::Repeat => i.rem_euclid(n),
        Wrap::ClampToEdge => i.clamp(0, n - 1),
        Wrap::MirroredRepeat => {
            let k = i.rem_euclid(2 * n);
            if k < n {
                k
            } else {
                2 * n - 1 - k
            }
        }
    }) as usize
}

impl TextureRef {
    /// The texture's linear colour at the vertex UV `uv` (of set [`TextureRef::tex_coord`]).
    pub fn sample(&self, images: &[TextureImage], uv: Vec2) -> Vec3 {
        let image = &images[self.image];
        self.filtered(image, uv, |i| image.texels[i])
    }

    /// The texture's alpha at `uv`, filtered like [`TextureRef::sample`]'s colour (1 for an
    /// image without alpha).
    pub fn sample_alpha(&self, images: &[TextureImage], uv: Vec2) -> f32 {
        let image = &images[self.image];
        if image.alpha.is_empty() {
            return 1.0;
        }
        self.filtered(image, uv, |i| image.alpha[i])
    }

    /// `fetch(texel index)` filtered at `uv` with this reference's transform, wrap and
    /// filter. The lerp is `a (1 - t) + b t`, as glam's and GLSL's `mix`.
    fn filtered<T>(&self, image: &TextureImage, uv: Vec2, fetch: impl Fn(usize) -> T) -> T
    where
        T: Copy + std::ops::Add<Output = T> + std::ops::Mul<f32, Output = T>,
    {
        let uv = self.transform.map_or(uv, |t| t.apply(uv));
        let (w, h) = (image.width, image.height);
        let at = |x: i64, y: i64| {
            fetch(wrap(y, h, self.wrap[1]) * w as usize + wrap(x, w, self.wrap[0]))
        };
        let lerp = |a: T, b: T, t: f32| a * (1.0 - t) + b * t;
        let p = uv * Vec2::new(w as f32, h as f32);
        if self.nearest {
            return at(p.x.floor() as i64, p.y.floor() as i64);
        }
        let p = p - 0.5;
        let (x0, y0) = (p.x.floor(), p.y.floor());
        let (fx, fy) = (p.x - x0, p.y - y0);
        let (x0, y0) = (x0 as i64, y0 as i64);
        let top = lerp(at(x0, y0), at(x0 + 1, y0), fx);
        let bottom = lerp(at(x0, y0 + 1), at(x0 + 1, y0 + 1), fx);
        lerp(top, bottom, fy)
    }

    /// The instance's UVs this texture reads.
    pub fn uvs<'a>(&self, instance: &'a super::Instance) -> &'a [Vec2] {
        if self.tex_coord == 1 {
            &instance.lightmap_uvs
        } else {
            &instance.uv0
        }
    }
}

/// Per texel of every light map (in [`Scene::lightmaps`] order), the albedo and emitted
/// radiance of the surface it stands for: the material's factor times the texture's mean
/// over the texel's footprint. Only texels of textured materials are meaningful; the GPU
/// reads these only for such materials (the others keep their material's factor, so
/// untextured scenes bake exactly as before).
#[derive(Clone, Debug, Default)]
pub struct TexelMaterials {
    /// vec4(albedo, 0) per texel.
    pub albedo: Vec<[f32; 4]>,
    /// vec4(emitted radiance, 0) per texel.
    pub emission: Vec<[f32; 4]>,
}

/// Sub-samples per texel side are at least this...
const MIN_SUBSAMPLES: u32 = 2;
/// ... and at most this (256 samples a texel).
const MAX_SUBSAMPLES: u32 = 16;

/// Computes [`TexelMaterials`], or `None` when no material has a colour texture.
///
/// Each textured triangle lays an n × n grid of points over every texel it touches; the
/// points inside it are the texel's footprint samples, read at their interpolated UVs.
/// n is twice the image pixels per texel side there (within [`MIN_SUBSAMPLES`],
/// [`MAX_SUBSAMPLES`]), so every image pixel under a texel gets samples. A texel that only
/// touches triangles (no grid point inside any) takes the texture at the point of the
/// triangle nearest its centre, as the G-buffer does.
pub fn texel_materials(scene: &Scene) -> Option<TexelMaterials> {
    let textured = |m: usize| {
        let m = &scene.materials[m];
        m.base_color_texture.is_some() || m.emissive_texture.is_some()
    };
    if !scene.instances.iter().any(|i| textured(i.material)) {
        return None;
    }
    let total = scene.texel_count();
    // Per texel: grid-sample sums (albedo, emission, count) and touch-sample fallbacks.
    let mut sums = vec![(Vec3::ZERO, Vec3::ZERO, 0.0f32); total];
    let mut touches = vec![(Vec3::ZERO, Vec3::ZERO, 0.0f32); total];
    let mut first_texel = Vec::with_capacity(scene.lightmaps.len());
    let mut offset = 0usize;
    for lm in &scene.lightmaps {
        first_texel.push(offset);
        offset += lm.texel_count();
    }
    let images = &scene.textures;
    for instance in &scene.instances {
        if !textured(instance.material) {
            continue;
        }
        let Some(map) = instance.lightmap else {
            continue; // no light map: no texels
        };
        let material = &scene.materials[instance.material];
        let lm = &scene.lightmaps[map];
        let (w, h) = (lm.width, lm.height);
        let scale = Vec2::new(w as f32, h as f32);
        let base = first_texel[map];
        // What one point of the surface reflects and emits, from its barycentrics.
        let colour = |tri: [usize; 3], bary: [f32; 3]| -> (Vec3, Vec3) {
            let read = |t: &Option<TextureRef>, factor: Vec3| match t {
                Some(t) => {
                    let uv = t.uvs(instance);
                    let uv = uv[tri[0]] * bary[0] + uv[tri[1]] * bary[1] + uv[tri[2]] * bary[2];
                    factor * t.sample(images, uv)
                }
                None => factor,
            };
            (
                read(&material.base_color_texture, material.albedo),
                read(&material.emissive_texture, material.emission),
            )
        };
        // Cut-away points of a cut-out are not part of the texel's surface.
        let solid = |tri: [usize; 3], bary: [f32; 3]| {
            let at =
                |uv: &[Vec2]| uv[tri[0]] * bary[0] + uv[tri[1]] * bary[1] + uv[tri[2]] * bary[2];
            material.is_solid_at(images, at(&instance.uv0), at(&instance.lightmap_uvs))
        };
        for tri in instance.indices.chunks_exact(3) {
            let tri = [tri[0], tri[1], tri[2]].map(|i| i as usize);
            let uv = tri.map(|i| instance.lightmap_uvs[i] * scale);
            let uv_area = 0.5 * (uv[1] - uv[0]).perp_dot(uv[2] - uv[0]).abs();
            if uv_area < 1e-12 {
                continue;
            }
            let n = subsamples(material, images, instance, tri, uv_area);
            for (x, y) in touched_texels(uv, w, h) {
                let i = base + (y * w + x) as usize;
                let mut inside = 0u32;
                for k in 0..n * n {
                    let q = Vec2::new(
                        x as f32 + ((k % n) as f32 + 0.5) / n as f32,
                        y as f32 + ((k / n) as f32 + 0.5) / n as f32,
                    );
                    let bary = barycentric(uv, q);
                    if bary.iter().all(|&b| b >= 0.0) && solid(tri, bary) {
                        // A point on an edge two triangles share counts half in each.
                        let weight = if bary.contains(&0.0) { 0.5 } else { 1.0 };
                        let (a, e) = colour(tri, bary);
                        let s = &mut sums[i];
                        s.0 += a * weight;
                        s.1 += e * weight;
                        s.2 += weight;
                        inside += 1;
                    }
                }
                if inside == 0 {
                    let centre = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                    let (_, bary) = closest_point_in_triangle(uv, centre);
                    let (a, e) = colour(tri, bary);
                    let t = &mut touches[i];
                    t.0 += a;
                    t.1 += e;
                    t.2 += 1.0;
                }
            }
        }
    }
    let mut out = TexelMaterials {
        albedo: vec![[0.0; 4]; total],
        emission: vec![[0.0; 4]; total],
    };
    for i in 0..total {
        let (a, e, n) = if sums[i].2 > 0.0 { sums[i] } else { touches[i] };
        if n > 0.0 {
            let (a, e) = (a / n, e / n);
            out.albedo[i] = [a.x, a.y, a.z, 0.0];
            out.emission[i] = [e.x, e.y, e.z, 0.0];
        }
    }
    Some(out)
}

/// Grid points per texel side for one triangle: twice the image pixels per light-map texel
/// side, from the ratio of the triangle's areas in image pixels and in texels.
fn subsamples(
    material: &super::Material,
    images: &[TextureImage],
    instance: &super::Instance,
    tri: [usize; 3],
    uv_area: f32,
) -> u32 {
    let finest = [&material.base_color_texture, &material.emissive_texture]
        .into_iter()
        .flatten()
        .map(|t| {
            let image = &images[t.image];
            let scale = t.transform.map_or(Vec2::ONE, |x| x.scale.abs());
            let size = Vec2::new(image.width as f32, image.height as f32) * scale;
            let uv = t.uvs(instance);
            let p = tri.map(|i| uv[i] * size);
            let pixels = 0.5 * (p[1] - p[0]).perp_dot(p[2] - p[0]).abs();
            (pixels / uv_area).sqrt()
        })
        .fold(0.0f32, f32::max);
    if !finest.is_finite() {
        return MAX_SUBSAMPLES;
    }
    ((2.0 * finest).ceil() as u32).clamp(MIN_SUBSAMPLES, MAX_SUBSAMPLES)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(w: u32, h: u32, values: &[f32]) -> TextureImage {
        TextureImage {
            name: "test".into(),
            width: w,
            height: h,
            texels: values.iter().map(|&v| Vec3::splat(v)).collect(),
            alpha: Vec::new(),
        }
    }

    fn reference(wrap: Wrap, nearest: bool) -> TextureRef {
        TextureRef {
            image: 0,
            tex_coord: 0,
            wrap: [wrap; 2],
            nearest,
            transform: None,
        }
    }

    #[test]
    fn srgb_decode_matches_the_standard_at_known_points() {
        assert_eq!(srgb_to_linear(0.0), 0.0);
        assert!((srgb_to_linear(1.0) - 1.0).abs() < 1e-6);
        // 188/255 → 0.5029 (the furnace test's albedo); 0.04045 is the linear segment's end.
        assert!((srgb_to_linear(188.0 / 255.0) - 0.502_886).abs() < 1e-5);
        assert!((srgb_to_linear(0.04045) - 0.04045 / 12.92).abs() < 1e-9);
    }

    #[test]
    fn nearest_and_bilinear_sampling_with_each_wrap_mode() {
        let images = [image(2, 1, &[0.0, 1.0])];
        let near = reference(Wrap::Repeat, true);
        assert_eq!(near.sample(&images, Vec2::new(0.25, 0.5)).x, 0.0);
        assert_eq!(near.sample(&images, Vec2::new(0.75, 0.5)).x, 1.0);
        assert_eq!(near.sample(&images, Vec2::new(1.25, 0.5)).x, 0.0, "repeat");
        // Bilinear: halfway between the two pixel centres.
        let lin = reference(Wrap::ClampToEdge, false);
        assert!((lin.sample(&images, Vec2::new(0.5, 0.5)).x - 0.5).abs() < 1e-6);
        assert_eq!(lin.sample(&images, Vec2::new(2.0, 0.5)).x, 1.0, "clamp");
        assert_eq!(lin.sample(&images, Vec2::new(-1.0, 0.5)).x, 0.0, "clamp");
        // Mirrored: u in [1, 2] reads the image backwards.
        let mirror = reference(Wrap::MirroredRepeat, true);
        assert_eq!(mirror.sample(&images, Vec2::new(1.25, 0.5)).x, 1.0);
        assert_eq!(mirror.sample(&images, Vec2::new(1.75, 0.5)).x, 0.0);
        // Repeat wraps bilinear taps across the edge: u = 0 is between pixel 1 and pixel 0.
        let rep = reference(Wrap::Repeat, false);
        assert!((rep.sample(&images, Vec2::new(0.0, 0.5)).x - 0.5).abs() < 1e-6);
    }

    /// Alpha is filtered like colour; a cut-out keeps a point where factor × texture alpha
    /// reaches the cutoff (glTF: `alpha >= alphaCutoff` is opaque).
    #[test]
    fn cutouts_keep_points_whose_alpha_reaches_the_cutoff() {
        use crate::scene::{AlphaMode, Cutout, Material};
        let mut images = vec![image(2, 1, &[1.0, 1.0])];
        images[0].alpha = vec![0.0, 1.0];
        let lin = reference(Wrap::ClampToEdge, false);
        assert!((lin.sample_alpha(&images, Vec2::new(0.5, 0.5)) - 0.5).abs() < 1e-6);
        let mut m = Material {
            name: "leaf".into(),
            albedo: Vec3::ONE,
            emission: Vec3::ZERO,
            double_sided: false,
            tessellation: None,
            base_color_texture: Some(reference(Wrap::ClampToEdge, true)),
            emissive_texture: None,
            normal_texture: None,
            alpha_mode: AlphaMode::Mask(Cutout {
                cutoff: 0.5,
                factor_alpha: 1.0,
            }),
        };
        let at = |m: &Material, images: &[TextureImage], u: f32| {
            m.is_solid_at(images, Vec2::new(u, 0.5), Vec2::ZERO)
        };
        assert!(!at(&m, &images, 0.25) && at(&m, &images, 0.75));
        m.alpha_mode = AlphaMode::Mask(Cutout {
            cutoff: 0.5,
            factor_alpha: 0.4,
        });
        assert!(
            !at(&m, &images, 0.75),
            "the factor's alpha multiplies the texture's"
        );
        m.alpha_mode = AlphaMode::Opaque;
        assert!(at(&m, &images, 0.25), "only MASK cuts");
        images[0].alpha.clear();
        m.alpha_mode = AlphaMode::Mask(Cutout {
            cutoff: 0.5,
            factor_alpha: 1.0,
        });
        assert!(at(&m, &images, 0.25), "an image without alpha is opaque");
    }

    /// A unit quad whose TEXCOORD_0 equals its light-map UVs over a 2 × 2 map, albedo
    /// factor 0.5 and a 4 × 4 nearest texture of values k² / 256: each texel's mean is
    /// the factor times the mean of the 2 × 2 image pixels under it.
    #[test]
    fn texel_means_average_the_image_pixels_under_each_texel() {
        use crate::scene::{Aabb, Instance, LightmapDesc, Material};
        let uv: Vec<Vec2> = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
            .map(Vec2::from)
            .to_vec();
        let texture = TextureRef {
            image: 0,
            tex_coord: 0,
            wrap: [Wrap::ClampToEdge; 2],
            nearest: true,
            transform: None,
        };
        // Squares, so no symmetry hides points counted twice on the diagonal.
        let values: Vec<f32> = (0..16).map(|v| (v * v) as f32 / 256.0).collect();
        let scene = Scene {
            source: "test".into(),
            materials: vec![Material {
                name: "checker".into(),
                albedo: Vec3::splat(0.5),
                emission: Vec3::ZERO,
                double_sided: false,
                tessellation: None,
                base_color_texture: Some(texture),
                emissive_texture: None,
                normal_texture: None,
                alpha_mode: crate::scene::AlphaMode::Opaque,
            }],
            instances: vec![Instance {
                node: "quad".into(),
                mesh: "quad".into(),
                source: None,
                positions: vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 0.0, 1.0), Vec3::Z],
                normals: vec![Vec3::Y; 4],
                lightmap_uvs: uv.clone(),
                uv0: uv,
                indices: vec![0, 2, 1, 0, 3, 2],
                material: 0,
                lightmap: Some(0),
            }],
            lightmaps: vec![LightmapDesc {
                name: "lm".into(),
                wanted_name: None,
                width: 2,
                height: 2,
                nodes: vec!["quad".into()],
                meshes: vec!["quad".into()],
                generated_uvs: None,
            }],
            unmapped: Vec::new(),
            environment: Vec3::ZERO,
            environment_map: None,
            lights: Vec::new(),
            height_maps: Vec::new(),
            textures: vec![image(4, 4, &values)].into(),
            cameras: Vec::new(),
            bounds: Aabb::empty(),
            expected: None,
        };
        let means = texel_materials(&scene).expect("a textured material");
        for (texel, (x, y)) in [(0, 0), (1, 0), (0, 1), (1, 1)].into_iter().enumerate() {
            let pixels =
                [(0, 0), (1, 0), (0, 1), (1, 1)].map(|(i, j)| values[(2 * y + j) * 4 + 2 * x + i]);
            let expected = 0.5 * pixels.iter().sum::<f32>() / 4.0;
            let got = means.albedo[texel];
            assert!(
                (got[0] - expected).abs() < 1e-6,
                "texel {texel}: {got:?}, expected {expected}"
            );
        }
    }

    #[test]
    fn texture_transform_scales_then_rotates_then_offsets() {
        let t = UvTransform {
            offset: Vec2::new(0.5, 0.0),
            rotation: std::f32::consts::FRAC_PI_2,
            scale: Vec2::new(2.0, 1.0),
        };
        // (1, 0) → scale (2, 0) → rotate by the extension's matrix (0, 2) → offset (0.5, 2).
        let q = t.apply(Vec2::new(1.0, 0.0));
        assert!((q - Vec2::new(0.5, 2.0)).length() < 1e-6, "{q}");
    }
}
