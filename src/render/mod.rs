//! The runtime preview: the scene drawn headless through a perspective camera, shaded as a
//! game would shade it with the baked light maps (albedo × E/π + emission), through the same
//! surface pipelines as the bake, so tessellated materials run the very SPIR-V the bundles
//! ran (`gpu::surface`).
//!
//! No images are needed: depth and colour live in storage buffers. The scene is drawn twice
//! with identical state; the first pass keeps each pixel's nearest depth (reversed Z, an
//! integer atomicMax), the second shades only the fragment whose depth won.

use std::sync::Arc;

use anyhow::{bail, Context as _, Result};
use glam::{Mat4, Vec3, Vec4};

use crate::gpu::surface::{self, SurfacePipelines};
use crate::gpu::{GpuScene, SurfacePush};
use crate::io::Image;
use crate::scene::{Camera, Scene};
use crate::vk::shaders::{self, shared};
use crate::vk::{BindingLayout, Buffer, BufferDesc, Commands, Context, UploadUsage};

/// Where the preview looks from.
#[derive(Clone, Copy, Debug)]
pub struct View {
    pub eye: Vec3,
    pub forward: Vec3,
    pub up: Vec3,
    pub yfov: f32,
    pub znear: f32,
}

impl View {
    pub fn from_camera(c: &Camera) -> Self {
        Self {
            eye: c.position,
            forward: c.forward,
            up: c.up,
            yfov: c.yfov,
            znear: c.znear.max(1e-6),
        }
    }

    /// A view of the whole scene: from above and in front of its bounding sphere, looking at
    /// its centre with a 45° vertical field of view, far enough that the sphere fits.
    pub fn automatic(scene: &Scene) -> Self {
        let centre = scene.bounds.center();
        let radius = scene.bounds.radius().max(1e-6);
        let yfov = 45f32.to_radians();
        let direction = Vec3::new(0.35, 0.45, 1.0).normalize();
        let distance = radius / (0.5 * yfov).sin() * 1.05;
        Self {
            eye: centre + direction * distance,
            forward: -direction,
            up: Vec3::Y,
            yfov,
            znear: (distance - radius).max(distance * 1e-3) * 0.5,
        }
    }

    /// World → clip with reversed, infinite Z (depth = znear / view depth), x to the right
    /// and y up, so that front faces show up clockwise, as in the bundle pass.
    pub fn view_projection(&self, aspect: f32) -> Mat4 {
        let f = self.forward.normalize();
        let r = f.cross(self.up).normalize();
        let t = r.cross(f);
        let fy = 1.0 / (0.5 * self.yfov).tan();
        let fx = fy / aspect;
        let row = |axis: Vec3, scale: f32| {
            Vec4::new(
                axis.x * scale,
                axis.y * scale,
                axis.z * scale,
                -axis.dot(self.eye) * scale,
            )
        };
        Mat4::from_cols(
            row(r, fx),
            row(t, fy),
            Vec4::new(0.0, 0.0, 0.0, self.znear),
            row(f, 1.0),
        )
        .transpose()
    }
}

/// The preview renderer's pipelines: the shared surface pipelines with `glsl/render.frag`.
pub fn pipelines(
    ctx: &Arc<Context>,
    layout: &BindingLayout,
    size: [u32; 2],
    tessellated: bool,
) -> Result<SurfacePipelines> {
    SurfacePipelines::new(
        ctx,
        layout,
        "preview",
        shaders::RENDER_FRAG,
        size,
        tessellated,
    )
}

/// Renders `scene` lit by `lightmaps` (one per [`Scene::lightmaps`] entry, same sizes).
pub fn render(
    ctx: &Arc<Context>,
    scene: &Scene,
    lightmaps: &[Image],
    view: &View,
    size: [u32; 2],
) -> Result<Image> {
    let [width, height] = size;
    let max = ctx
        .info
        .max_viewport_size
        .min(ctx.info.max_framebuffer_size);
    if width == 0 || height == 0 || width > max || height > max {
        bail!("--size {width}x{height} must be between 1 and {max} per side on this device");
    }
    if lightmaps.len() != scene.lightmaps.len() {
        bail!(
            "{} light maps for a scene that has {}",
            lightmaps.len(),
            scene.lightmaps.len()
        );
    }
    let mut texels: Vec<[f32; 4]> = Vec::with_capacity(scene.texel_count());
    for (desc, image) in scene.lightmaps.iter().zip(lightmaps) {
        if (image.width, image.height) != (desc.width, desc.height) {
            bail!(
                "light map '{}' is {}x{}, but the scene bakes it at {}x{}",
                desc.name,
                image.width,
                image.height,
                desc.width,
                desc.height
            );
        }
        texels.extend(image.rgba.chunks_exact(4).map(|t| [t[0], t[1], t[2], t[3]]));
    }

    let gpu_scene = GpuScene::upload(ctx, scene, &vec![false; scene.materials.len()])?;
    let layout = BindingLayout::new(ctx, shared::BINDING_COUNT)?;
    let pixels = width as u64 * height as u64;
    let depth = Buffer::new(ctx, "preview depth", BufferDesc::storage(pixels * 4))?;
    let color = Buffer::new(ctx, "preview colour", BufferDesc::storage(pixels * 16))?;
    let lightmap_texels =
        Buffer::with_data(ctx, "light-map texels", UploadUsage::Storage, &texels)?;
    layout.bind(shared::BINDING_MATERIALS, &gpu_scene.materials);
    layout.bind(shared::BINDING_HEIGHT_MAPS, &gpu_scene.height_maps);
    layout.bind(shared::BINDING_TEXEL_ALBEDO, &gpu_scene.texel_albedo);
    layout.bind(shared::BINDING_TEXEL_EMISSION, &gpu_scene.texel_emission);
    layout.bind(shared::BINDING_RENDER_DEPTH, &depth);
    layout.bind(shared::BINDING_RENDER_COLOR, &color);
    layout.bind(shared::BINDING_LIGHTMAP_TEXELS, &lightmap_texels);

    let tessellated = gpu_scene.draws.iter().any(|d| d.tessellation.is_some());
    let pipelines = pipelines(ctx, &layout, size, tessellated)?;
    let cap = surface::level_cap(ctx);
    let mut push = SurfacePush {
        view_projection: view
            .view_projection(width as f32 / height as f32)
            .to_cols_array(),
        ..Default::default()
    };
    let mut commands = Commands::new(ctx, "preview")?;
    commands.begin()?;
    commands.fill(&depth, 0);
    commands.fill(&color, 0);
    commands.transfer_to_shaders();
    for pass in 0..2u32 {
        push.target = [width, height, pass, 0];
        surface::record_draws(
            &commands,
            &pipelines,
            &layout,
            &gpu_scene,
            &mut push,
            cap,
            [0, 0],
            size,
            None,
        );
        commands.compute_to_next_raster();
    }
    commands.submit_and_wait()?;
    let readback = Buffer::new(ctx, "preview readback", BufferDesc::readback(pixels * 16))?;
    commands.begin()?;
    commands.copy(&color, &readback, pixels * 16);
    commands.submit_and_wait()?;
    let raw: Vec<f32> = readback.read()?;
    // Framebuffer row 0 is the bottom of the view (clip y points up): flip to top-first.
    let row = 4 * width as usize;
    let mut rgba = Vec::with_capacity(raw.len());
    for y in (0..height as usize).rev() {
        rgba.extend_from_slice(&raw[y * row..(y + 1) * row]);
    }
    Ok(Image::new(width, height, rgba))
}

/// Reads a bake's light maps (`DIR/<name>.exr`) for `scene`, checking names and sizes.
pub fn read_lightmaps(scene: &Scene, dir: &std::path::Path) -> Result<Vec<Image>> {
    scene
        .lightmaps
        .iter()
        .map(|desc| {
            let path = dir.join(format!("{}.exr", desc.name));
            if !path.exists() {
                bail!(
                    "light map '{}' is missing: no '{}' (bake the scene into '{}' first)",
                    desc.name,
                    path.display(),
                    dir.display()
                );
            }
            crate::io::read_exr(&path).with_context(|| format!("light map '{}'", desc.name))
        })
        .collect()
}
