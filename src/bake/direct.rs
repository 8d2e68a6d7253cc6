//! The direct pass: light sampling in raster form (next-event estimation). For each batch of
//! light samples, a shadow map per sample (`glsl/shadow.*`), then one invocation per texel
//! (`glsl/direct.comp`) adds every sample's shadow-tested contribution to the texel's
//! direct E/π, which later bundle lookups include and the output adds.

use std::sync::Arc;

use anyhow::{bail, Result};
use bytemuck::{Pod, Zeroable};

use super::interrupt;
use super::lights::{self, GpuLight};
use super::plan::{BakePlan, Pass};
use super::resources::GpuBake;
use super::settings::{BakeSettings, ShadowBias};
use crate::gpu::scene::{vertex_layout, LIGHTMAP_UV, POSITION, UV0};
use crate::gpu::{workgroups_for, GpuScene, TexelAccess};
use crate::scene::lightmap::TexelGbuffer;
use crate::scene::Scene;
use crate::vk::shaders::{self, shared};
use crate::vk::{
    BindingLayout, Buffer, BufferDesc, Commands, ComputePipeline, Context, RasterPipeline,
    RasterPipelineDesc, UploadUsage,
};

/// Push constants of the shadow raster and the direct pass (`LightPush` in light.glsl).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
struct LightPush {
    batch: [u32; 4],
    info: [u32; 4],
    bias: [f32; 4],
}

/// What the direct pass gives each texel.
pub struct DirectLight {
    /// E/π (rgb; w unused).
    pub e_over_pi: Vec<[f32; 4]>,
    /// Per texel, the variance of the light samples' estimate in `e_over_pi` (mean over
    /// RGB), from the two independently randomized halves the samples come in
    /// ([`lights::emitter_halves`]); `None` without at least one sample in each half.
    /// Punctual lights are exact and add nothing to it.
    pub variance: Option<Vec<f32>>,
}

/// The bake's direct step: light samples on the small emitters and the punctual lights, as
/// the plan says, shadow-tested into every texel.
pub fn light_texels(
    ctx: &Arc<Context>,
    gpu: &mut GpuBake,
    scene: &Scene,
    gbuffer: &TexelGbuffer,
    settings: &BakeSettings,
    plan: &BakePlan,
) -> Result<(DirectLight, DirectStats)> {
    let resolution = settings
        .shadow_res
        .unwrap_or_else(|| default_shadow_res(scene, gbuffer));
    let access = gpu.scene.texel_binder.access;
    let directional = plan.runs(Pass::Directional);
    let pass = DirectPass::new(ctx, &gpu.layout, access, resolution, directional)?;
    let mut stats = DirectStats {
        resolution,
        ..Default::default()
    };
    let mut add = |gpu: &mut GpuBake, lights: &[GpuLight]| -> Result<()> {
        let (layout, commands, scene) = (&gpu.layout, &mut gpu.commands, &gpu.scene);
        stats.add(&pass.run(ctx, layout, commands, scene, lights, settings.shadow_bias)?);
        Ok(())
    };
    let mut variance = None;
    if plan.runs(Pass::DirectEmitters) {
        let [first, second] = lights::emitter_halves(
            scene,
            &plan.sampled_materials,
            settings.light_samples,
            settings.seed,
        );
        add(gpu, &first.lights)?;
        if !first.lights.is_empty() && !second.lights.is_empty() {
            let after_first = gpu.texels.direct_light(ctx, &mut gpu.commands)?;
            add(gpu, &second.lights)?;
            let after_both = gpu.texels.direct_light(ctx, &mut gpu.commands)?;
            variance = Some(halves_variance(
                &after_first,
                &after_both,
                first.share,
                second.share,
            ));
        } else {
            add(gpu, &second.lights)?;
        }
    }
    if plan.runs(Pass::Punctual) {
        add(gpu, &lights::punctual_lights(scene))?;
    }
    let e_over_pi = gpu.texels.direct_light(ctx, &mut gpu.commands)?;
    Ok((
        DirectLight {
            e_over_pi,
            variance,
        },
        stats,
    ))
}

/// Per texel, the variance of a two-half estimate from the sums after the first half and
/// after both, the halves weighted `share_1` and `share_2` of the whole (summing to 1): each
/// half alone estimates h = its part / its share, and for independent halves
/// Var(whole) ≈ share₁·share₂·(h₁ − h₂)² (equal halves: (h₁ − h₂)²/4).
fn halves_variance(
    after_first: &[[f32; 4]],
    after_both: &[[f32; 4]],
    share_1: f64,
    share_2: f64,
) -> Vec<f32> {
    after_first
        .iter()
        .zip(after_both)
        .map(|(first, both)| {
            let squares: f64 = (0..3)
                .map(|k| {
                    let h1 = f64::from(first[k]) / share_1;
                    let h2 = f64::from(both[k] - first[k]) / share_2;
                    (h1 - h2).powi(2)
                })
                .sum();
            (share_1 * share_2 * squares / 3.0) as f32
        })
        .collect()
}

/// Shadow-map resolution when none is asked for: a cube-face pixel at the scene's radius
/// about as wide as the median light-map texel, the nearest power of two (in octaves) in
/// [64, 2048]. Rounding up instead doubled the Cornell box's maps to 256² (136 wanted):
/// the direct pass is fill-bound (1280 faces took 2.1, 4.5, 17 and 153 s at 64², 128², 256²
/// and 1024² on a loaded lavapipe), and 128² gave the same error at 1024 directions (1.35 %
/// against 1.32 % at 256²) in a quarter of the time.
pub fn default_shadow_res(scene: &Scene, gbuffer: &TexelGbuffer) -> u32 {
    let texel = gbuffer.median_texel_size();
    if texel.is_nan() || texel <= 0.0 {
        return 256;
    }
    let wanted = f64::from(2.0 * scene.bounds.radius() / texel);
    let octave = wanted.max(1.0).log2().round().clamp(6.0, 11.0);
    1u32 << octave as u32
}

/// Most bytes one batch's shadow maps may take (they share one storage buffer).
const SHADOW_BATCH_BYTES: u64 = 64 << 20;

pub struct DirectPass {
    raster: RasterPipeline,
    compute: ComputePipeline,
    resolution: u32,
    /// The device's workgroup limit along x and y (`gpu::workgroups_for`).
    max_groups: u32,
    /// Also add each sample to the directional sums (`LIGHT_PASS_DIRECTIONAL`).
    directional: bool,
}

/// Figures of the direct pass.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DirectStats {
    pub lights: u32,
    pub batches: u32,
    pub shadow_faces: u32,
    pub resolution: u32,
}

impl DirectStats {
    fn add(&mut self, run: &DirectStats) {
        self.lights += run.lights;
        self.batches += run.batches;
        self.shadow_faces += run.shadow_faces;
    }
}

impl DirectPass {
    pub fn new(
        ctx: &Arc<Context>,
        layout: &BindingLayout,
        access: TexelAccess,
        resolution: u32,
        directional: bool,
    ) -> Result<Self> {
        let raster = RasterPipeline::new(
            ctx,
            layout,
            &RasterPipelineDesc {
                name: "shadow raster",
                vertex: shaders::SHADOW_VERT,
                tess_control: None,
                tess_evaluation: None,
                fragment: shaders::SHADOW_FRAG,
                vertex_layout: vertex_layout(&[POSITION, LIGHTMAP_UV, UV0]),
                extent: [resolution; 2],
            },
        )?;
        let compute = ComputePipeline::new(
            ctx,
            layout,
            access.stage(shaders::DIRECT_COMP, shaders::DIRECT_COMP_TEXEL_ADDRESSES),
            "direct light",
        )?;
        Ok(Self {
            raster,
            compute,
            resolution,
            max_groups: ctx.info.max_compute_work_groups,
            directional,
        })
    }

    /// Adds the contributions of `lights` to `direct` (E/π per texel, vec4). `layout` must
    /// have the scene, texel G-buffer and `direct` bound; this binds lights and shadow maps.
    #[allow(clippy::too_many_arguments)]
    pub fn run(
        &self,
        ctx: &Arc<Context>,
        layout: &BindingLayout,
        commands: &mut Commands,
        scene: &GpuScene,
        lights: &[GpuLight],
        bias: ShadowBias,
    ) -> Result<DirectStats> {
        if lights.is_empty() {
            return Ok(DirectStats::default());
        }
        let r = self.resolution as u64;
        let map_words = shared::CUBE_FACES as u64 * r * r;
        let budget = SHADOW_BATCH_BYTES.min(ctx.info.max_storage_buffer_range);
        let per_batch = (budget / (4 * map_words)).max(1) as usize;
        if 4 * map_words > ctx.info.max_storage_buffer_range {
            bail!(
                "a {r}² shadow cube needs {} bytes, more than this device's maxStorageBufferRange; lower --shadow-res",
                4 * map_words
            );
        }
        let per_batch = per_batch.min(lights.len().max(1));
        let mut placed = lights.to_vec();
        for (i, light) in placed.iter_mut().enumerate() {
            light.shadow[0] = ((i % per_batch) as u64 * map_words) as u32;
            light.shadow[1] = self.resolution;
        }
        let light_buffer = Buffer::with_data(ctx, "light samples", UploadUsage::Storage, &placed)?;
        let shadow_maps = Buffer::new(
            ctx,
            "shadow maps",
            BufferDesc::storage(4 * map_words * per_batch as u64),
        )?;
        layout.bind(shared::BINDING_LIGHTS, &light_buffer);
        layout.bind(shared::BINDING_SHADOW_MAPS, &shadow_maps);

        let ranges = scene.geometry_ranges();
        let mut stats = DirectStats {
            lights: lights.len() as u32,
            resolution: self.resolution,
            ..Default::default()
        };
        let bias = [
            bias.constant_pixels,
            bias.slope_pixels,
            bias.light_offset_texels,
            0.0,
        ];
        for (batch, chunk) in placed.chunks(per_batch).enumerate() {
            // Between submissions, as the direction loop does: with many light samples the
            // pass alone can take hours. What it leaves is partial, and the bake says
            // `StopReason::Interrupted` as its loop stops before the first direction.
            if interrupt::requested() {
                break;
            }
            let first = (batch * per_batch) as u32;
            commands.begin()?;
            commands.fill(&shadow_maps, shared::SHADOW_EMPTY);
            commands.transfer_to_shaders();
            // Every face of every light sample of the batch in one draw per range (the
            // instances of shadow.vert), into the same map-sized viewport: the faces write
            // their own maps through the storage buffer, not the framebuffer.
            commands.begin_raster(&self.raster, layout, [0, 0], [self.resolution; 2]);
            commands.bind_geometry(&scene.vertices, &scene.indices);
            let instances = shared::CUBE_FACES * chunk.len() as u32;
            for &[first_index, count, cutout] in &ranges {
                let push = LightPush {
                    batch: [first, chunk.len() as u32, scene.texel_count, 0],
                    info: [0, 0, cutout, 0],
                    bias,
                };
                let push = bytemuck::bytes_of(&push);
                commands.draw_indexed_instanced(layout, push, first_index, count, instances);
            }
            commands.end_raster();
            stats.shadow_faces += chunk
                .iter()
                .map(|light| match light.kind() == shared::LIGHT_DIRECTIONAL {
                    true => 1,
                    false => light.face_mask().count_ones(),
                })
                .sum::<u32>();
            commands.raster_to_compute();
            let push = LightPush {
                batch: [first, chunk.len() as u32, scene.texel_count, 0],
                info: [
                    0,
                    if self.directional {
                        shared::LIGHT_PASS_DIRECTIONAL
                    } else {
                        0
                    },
                    0,
                    0,
                ],
                bias,
            };
            commands.dispatch(
                &self.compute,
                layout,
                bytemuck::bytes_of(&push),
                workgroups_for(scene.texel_count, self.max_groups),
            );
            commands.submit_and_wait()?;
            stats.batches += 1;
        }
        Ok(stats)
    }
}
