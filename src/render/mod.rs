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

use crate::bake::directional::{self, DirectionalMap};
use crate::gpu::surface::{self, SurfacePipelines};
use crate::gpu::{GpuScene, SurfacePush, TexelAccess};
use crate::io::Image;
use crate::scene::{Camera, Scene};
use crate::vk::shaders::{self, shared};
use crate::vk::{BindingLayout, Buffer, BufferDesc, Commands, Context};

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

    /// The view for a scene without a camera: from inside when the scene is an enclosure
    /// (a room, a box with one open side), else from outside its bounding sphere.
    pub fn automatic(scene: &Scene) -> Self {
        Self::inside(scene).unwrap_or_else(|| Self::outside(scene))
    }

    /// A view of the whole scene: from above and in front of its bounding sphere, looking at
    /// its centre with a 45° vertical field of view, far enough that the sphere fits. Of a
    /// closed room this shows the backs of its walls, which the preview draws black.
    pub fn outside(scene: &Scene) -> Self {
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

    /// A view from inside, when the scene encloses its bounding box's centre: at least
    /// [`ENCLOSED_FRACTION`] of [`PROBE_RAYS`] rays from the centre (a Fibonacci sphere) meet
    /// the front face of a triangle first (rays that meet back faces mean the centre is
    /// inside a solid, not a room). The view then looks along a horizontal axis (±X, ±Z):
    /// where probe rays escape (an opening: the box with one open side hits 5/6 of them),
    /// in through the opening from far enough out that it fills a 45° field; in a closed
    /// room, along its longest horizontal extent from 90 % of the way back to the wall,
    /// with a 60° field. Probe counts decide, not single rays along the axes, which
    /// furniture would block.
    /// Tessellation is ignored here: the control mesh decides.
    pub fn inside(scene: &Scene) -> Option<Self> {
        let triangles = world_triangles(scene);
        if triangles.is_empty() || triangles.len() > MAX_PROBE_TRIANGLES {
            return None;
        }
        let centre = scene.bounds.center();
        let probes: Vec<(Vec3, Option<bool>)> = (0..PROBE_RAYS)
            .map(|k| {
                let d = fibonacci_direction(k, PROBE_RAYS);
                (d, first_hit(&triangles, centre, d).map(|(_, front)| front))
            })
            .collect();
        let front_hits = probes.iter().filter(|(_, h)| *h == Some(true)).count();
        if (front_hits as f32) < ENCLOSED_FRACTION * PROBE_RAYS as f32 {
            return None;
        }
        let half = 0.5 * (scene.bounds.max - scene.bounds.min);
        let escaping_behind = |forward: Vec3| {
            probes
                .iter()
                .filter(|(d, h)| h.is_none() && d.dot(-forward) > 0.7)
                .count()
        };
        let axes = [Vec3::Z, Vec3::NEG_Z, Vec3::X, Vec3::NEG_X];
        let open = axes
            .into_iter()
            .map(|f| (escaping_behind(f), f))
            .filter(|(n, _)| *n > 0)
            .max_by_key(|(n, _)| *n)
            .map(|(_, f)| f);
        let radius = scene.bounds.radius().max(1e-6);
        let along = |f: Vec3| half.dot(f.abs());
        Some(match open {
            // Through the opening, far enough back that the opening's side of the bounding
            // box fills the 45° field (the bundled Cornell box's own camera stands there).
            Some(forward) => {
                let yfov = 45f32.to_radians();
                let across = half.y.max(along(forward.cross(Vec3::Y)));
                Self {
                    eye: centre - forward * (along(forward) + across / (0.5 * yfov).tan()),
                    forward,
                    up: Vec3::Y,
                    yfov,
                    znear: radius * 1e-3,
                }
            }
            None => {
                let forward = if half.x > half.z { Vec3::X } else { Vec3::Z };
                Self {
                    eye: centre - forward * (0.9 * along(forward)),
                    forward,
                    up: Vec3::Y,
                    yfov: 60f32.to_radians(),
                    znear: radius * 1e-3,
                }
            }
        })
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

/// Rays cast from the scene's centre to tell a room from an object.
pub const PROBE_RAYS: usize = 256;
/// Fraction of [`PROBE_RAYS`] that must meet a front face for the scene to count as enclosed.
pub const ENCLOSED_FRACTION: f32 = 0.75;
/// Above this many triangles the CPU probe (rays × triangles, no BVH) is skipped and the
/// view is from outside: 256 × 10⁶ tests take about a second.
const MAX_PROBE_TRIANGLES: usize = 1_000_000;

/// Every triangle of the scene in world space.
fn world_triangles(scene: &Scene) -> Vec<[Vec3; 3]> {
    scene
        .instances
        .iter()
        .flat_map(|i| {
            i.indices
                .chunks_exact(3)
                .map(|t| [t[0], t[1], t[2]].map(|v| i.positions[v as usize]))
        })
        .collect()
}

/// Direction `k` of `n` spread evenly over the sphere (golden-angle spiral).
fn fibonacci_direction(k: usize, n: usize) -> Vec3 {
    let z = 1.0 - (2.0 * k as f32 + 1.0) / n as f32;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = k as f32 * std::f32::consts::PI * (3.0 - 5f32.sqrt());
    Vec3::new(r * phi.cos(), z, r * phi.sin())
}

/// The nearest triangle along the ray (Möller–Trumbore): its distance, and whether the ray
/// meets its front face (counter-clockwise seen from the ray's origin, as glTF winds them).
fn first_hit(triangles: &[[Vec3; 3]], origin: Vec3, d: Vec3) -> Option<(f32, bool)> {
    let mut nearest: Option<(f32, bool)> = None;
    for [a, b, c] in triangles {
        let (e1, e2) = (*b - *a, *c - *a);
        let p = d.cross(e2);
        let det = e1.dot(p);
        if det.abs() < 1e-12 {
            continue;
        }
        let s = origin - *a;
        let u = s.dot(p) / det;
        let q = s.cross(e1);
        let v = d.dot(q) / det;
        let t = e2.dot(q) / det;
        if u < 0.0 || v < 0.0 || u + v > 1.0 || t <= 1e-6 {
            continue;
        }
        if nearest.map_or(true, |(n, _)| t < n) {
            // det = e1 · (d × e2) = −d · (e1 × e2): positive when the normal faces the origin.
            nearest = Some((t, det > 0.0));
        }
    }
    nearest
}

/// The preview renderer's pipelines: the shared surface pipelines with `glsl/render.frag`.
pub fn pipelines(
    ctx: &Arc<Context>,
    layout: &BindingLayout,
    access: TexelAccess,
    size: [u32; 2],
    tessellated: bool,
) -> Result<SurfacePipelines> {
    SurfacePipelines::new(
        ctx,
        layout,
        "preview",
        access.stage(shaders::RENDER_FRAG, shaders::RENDER_FRAG_TEXEL_ADDRESSES),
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
    render_with_directional(ctx, scene, lightmaps, None, view, size)
}

/// As [`render`], with the directional maps of the bake (`--directional sh-l1`, one per light
/// map): normal-mapped materials (glTF `normalTexture`) then read E/π at their perturbed
/// normals, the light map's value times the directional maps' ratio between the perturbed
/// and the geometric normal, as README's *Directional light maps* describes for engines.
pub fn render_with_directional(
    ctx: &Arc<Context>,
    scene: &Scene,
    lightmaps: &[Image],
    directional: Option<&[DirectionalMap]>,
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
    let texels = lightmap_texels(scene, lightmaps, directional)?;

    let mut gpu_scene = GpuScene::upload(ctx, scene, &vec![false; scene.materials.len()])?;
    let access = gpu_scene.texel_binder.access;
    let layout = BindingLayout::new(ctx, shared::BINDING_COUNT)?;
    let pixels = width as u64 * height as u64;
    let depth = Buffer::new(ctx, "preview depth", BufferDesc::storage(pixels * 4))?;
    let color = Buffer::new(ctx, "preview colour", BufferDesc::storage(pixels * 16))?;
    let lightmap_texels = access.upload(ctx, "light-map texels", &texels)?;
    gpu_scene.bind(&layout)?;
    layout.bind(shared::BINDING_RENDER_DEPTH, &depth);
    layout.bind(shared::BINDING_RENDER_COLOR, &color);
    let binder = &mut gpu_scene.texel_binder;
    binder.bind(&layout, shared::BINDING_LIGHTMAP_TEXELS, &lightmap_texels)?;
    let sh = directional_layers(ctx, access, directional)?;
    for (binding, buffer) in [
        shared::BINDING_SH_L00,
        shared::BINDING_SH_L1X,
        shared::BINDING_SH_L1Y,
        shared::BINDING_SH_L1Z,
    ]
    .into_iter()
    .zip(&sh)
    {
        binder.bind(&layout, binding, buffer)?;
    }

    let tessellated = gpu_scene.draws.iter().any(|d| d.tessellation.is_some());
    let pipelines = pipelines(ctx, &layout, access, size, tessellated)?;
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
        // Bit 1: the directional maps are bound (render.frag).
        let with_directional = if directional.is_some() { 2 } else { 0 };
        push.target = [width, height, pass | with_directional, 0];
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
    let readback = Buffer::new(ctx, "preview readback", BufferDesc::download(pixels * 16))?;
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
/// Every light map's texels in scene order (the layout of `BINDING_LIGHTMAP_TEXELS`), after
/// checking the maps (and the directional maps) against the scene's sizes.
fn lightmap_texels(
    scene: &Scene,
    lightmaps: &[Image],
    directional: Option<&[DirectionalMap]>,
) -> Result<Vec<[f32; 4]>> {
    if lightmaps.len() != scene.lightmaps.len() {
        bail!(
            "{} light maps for a scene that has {}",
            lightmaps.len(),
            scene.lightmaps.len()
        );
    }
    if let Some(maps) = directional {
        let sizes_match = maps.len() == lightmaps.len()
            && maps.iter().zip(lightmaps).all(|(m, l)| {
                m.coefficients
                    .iter()
                    .all(|c| (c.width, c.height) == (l.width, l.height))
            });
        if !sizes_match {
            bail!("the directional maps do not match the light maps in number or size");
        }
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

    Ok(texels)
}

/// The directional maps' four layers, each in the light-map texels' order, as the preview
/// binds them at `BINDING_SH_*` (one-texel zeros without directional maps).
fn directional_layers(
    ctx: &Arc<Context>,
    access: TexelAccess,
    directional: Option<&[DirectionalMap]>,
) -> Result<Vec<Buffer>> {
    (0..4)
        .map(|k| {
            let texels: Vec<[f32; 4]> = match directional {
                Some(maps) => maps
                    .iter()
                    .flat_map(|m| m.coefficients[k].rgba.chunks_exact(4))
                    .map(|t| [t[0], t[1], t[2], t[3]])
                    .collect(),
                None => vec![[0.0; 4]],
            };
            access.upload(
                ctx,
                &format!("directional layer {}", directional::BASIS[k]),
                &texels,
            )
        })
        .collect()
}

/// The directional maps of a bake in `dir` (`<map>.sh.exr` of `--directional sh-l1`), when
/// every light map has one; `None` when none has; an error naming the file when only some
/// have, or one lacks a layer.
pub fn read_directional(
    scene: &Scene,
    dir: &std::path::Path,
) -> Result<Option<Vec<DirectionalMap>>> {
    let paths: Vec<_> = scene
        .lightmaps
        .iter()
        .map(|d| dir.join(crate::bake::manifest::directional_file(&d.name)))
        .collect();
    let present = paths.iter().filter(|p| p.exists()).count();
    if present == 0 {
        return Ok(None);
    }
    if present < paths.len() {
        let missing = paths.iter().find(|p| !p.exists()).expect("one is missing");
        bail!(
            "'{}' is missing while other light maps have directional maps (bake with --directional sh-l1 again)",
            missing.display()
        );
    }
    paths
        .iter()
        .map(|path| {
            let file = crate::io::read_exr_channels(path)?;
            let channel = |name: &str| -> Result<&Vec<f32>> {
                file.channels
                    .iter()
                    .find(|c| c.0 == name)
                    .map(|c| &c.1)
                    .ok_or_else(|| anyhow::anyhow!("'{}' has no channel {name}", path.display()))
            };
            let alpha = channel("A")?;
            let layer = |basis: &str| -> Result<Image> {
                let [r, g, b] = ["R", "G", "B"].map(|c| channel(&format!("{basis}.{c}")));
                let (r, g, b) = (r?, g?, b?);
                let rgba = (0..alpha.len())
                    .flat_map(|i| [r[i], g[i], b[i], alpha[i]])
                    .collect();
                Ok(Image::new(file.width, file.height, rgba))
            };
            let [l0, l1x, l1y, l1z] = directional::BASIS.map(layer);
            Ok(DirectionalMap {
                coefficients: [l0?, l1x?, l1y?, l1z?],
            })
        })
        .collect::<Result<Vec<_>>>()
        .map(Some)
}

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
