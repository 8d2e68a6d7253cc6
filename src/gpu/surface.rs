//! The scene's surfaces as raster passes draw them, plain or through the shared
//! tessellation stages: vertex format, pipelines and per-draw tessellation parameters.
//! The bundle raster and the preview renderer both build their pipelines here, so the
//! tessellation stages they run are one and the same SPIR-V.

use std::sync::Arc;

use anyhow::{bail, Result};

use super::push::SurfacePush;
use super::scene::{vertex_layout, GpuScene, LIGHTMAP_UV, NORMAL, POSITION, UV0};
use crate::scene::tessellation::{Tessellation, TessellationDensity};
use crate::vk::shaders;
use crate::vk::shaders::shared;
use crate::vk::{BindingLayout, Commands, Context, RasterPipeline, RasterPipelineDesc};

/// The shared stages of tessellated draws: vertex, control, evaluation. Every pipeline
/// that draws tessellated surfaces takes them from here.
pub fn tessellation_stages() -> [&'static [u32]; 3] {
    [
        shaders::TESS_SURFACE_VERT,
        shaders::TESS_SURFACE_TESC,
        shaders::TESS_SURFACE_TESE,
    ]
}

/// Highest level lavapipe is trusted with. Measured on Mesa 22.3.6 (llvmpipe), displaced
/// Phong plane, 256² bundles: levels up to 48 give the same fragments per direction as the
/// untessellated mesh (2.30e4); from about 56 on, stray fragments appear (2.4e4-4.8e4) and
/// raster time grows 30-50x. Not narrowed down further; the plan reports the cap.
pub const LAVAPIPE_LEVEL_CAP: u32 = 48;

/// Highest tessellation level the shaders may use on this device: its
/// maxTessellationGenerationLevel (at most 64), or [`LAVAPIPE_LEVEL_CAP`] on lavapipe.
pub fn level_cap(ctx: &Context) -> u32 {
    let cap = ctx.info.max_tessellation_level.clamp(1, 64);
    if ctx.info.name.contains("llvmpipe") {
        cap.min(LAVAPIPE_LEVEL_CAP)
    } else {
        cap
    }
}

/// `SurfacePush.tessellation` and `.displacement` for a draw (zeros for a plain one).
pub fn tessellation_push(t: Option<&Tessellation>, cap: u32) -> ([f32; 4], [f32; 4]) {
    let Some(t) = t else {
        return ([0.0, 0.0, 1.0, 1.0], [0.0, 0.0, -1.0, 0.0]);
    };
    let (edge, level) = match t.density {
        TessellationDensity::EdgeLength(e) => (e, 1.0),
        TessellationDensity::Level(l) => (0.0, l as f32),
    };
    let displacement = match t.displacement {
        Some(d) => [d.scale, d.bias, d.height_map as f32, t.phong_alpha],
        None => [0.0, 0.0, -1.0, t.phong_alpha],
    };
    (
        [t.mode as u32 as f32, edge, level, cap as f32],
        displacement,
    )
}

/// A pass's surface pipelines: the plain one, and the tessellated one when some draw needs it.
pub struct SurfacePipelines {
    pub plain: RasterPipeline,
    pub tessellated: Option<RasterPipeline>,
}

impl SurfacePipelines {
    pub fn new(
        ctx: &Arc<Context>,
        layout: &BindingLayout,
        name: &str,
        fragment: &[u32],
        extent: [u32; 2],
        tessellated: bool,
    ) -> Result<Self> {
        let plain = RasterPipeline::new(
            ctx,
            layout,
            &RasterPipelineDesc {
                name,
                vertex: shaders::SURFACE_VERT,
                tess_control: None,
                tess_evaluation: None,
                fragment,
                vertex_layout: vertex_layout(&[POSITION, LIGHTMAP_UV, UV0]),
                extent,
            },
        )?;
        let tessellated = if tessellated {
            if !ctx.info.tessellation {
                bail!(
                    "a material asks for tessellation, but device '{}' has no tessellation shaders",
                    ctx.info.name
                );
            }
            let [vertex, control, evaluation] = tessellation_stages();
            Some(RasterPipeline::new(
                ctx,
                layout,
                &RasterPipelineDesc {
                    name: &format!("{name} (tessellated)"),
                    vertex,
                    tess_control: Some(control),
                    tess_evaluation: Some(evaluation),
                    fragment,
                    vertex_layout: vertex_layout(&[POSITION, LIGHTMAP_UV, NORMAL, UV0]),
                    extent,
                },
            )?)
        } else {
            None
        };
        Ok(Self { plain, tessellated })
    }

    /// The pipeline for a draw.
    pub fn for_draw(&self, tessellated: bool) -> &RasterPipeline {
        match (&self.tessellated, tessellated) {
            (Some(t), true) => t,
            _ => &self.plain,
        }
    }
}

/// Records every draw of `scene` into the rectangle (`origin`, `size`): plain draws, then
/// tessellated ones (one render pass per pipeline), each with its light-map range, material
/// and tessellation parameters in `push` (whose projection and target the caller set).
/// `deposits` (per draw, the bundle raster's) marks the draws whose fragments deposit in
/// this window (`DRAW_DEPOSITS`).
#[allow(clippy::too_many_arguments)]
pub fn record_draws(
    commands: &Commands,
    pipelines: &SurfacePipelines,
    layout: &BindingLayout,
    scene: &GpuScene,
    push: &mut SurfacePush,
    cap: u32,
    origin: [u32; 2],
    size: [u32; 2],
    deposits: Option<&[bool]>,
) {
    for tessellated in [false, true] {
        let draws: Vec<_> = scene
            .draws
            .iter()
            .filter(|d| d.tessellation.is_some() == tessellated)
            .collect();
        if draws.is_empty() {
            continue;
        }
        commands.begin_raster(pipelines.for_draw(tessellated), layout, origin, size);
        commands.bind_geometry(&scene.vertices, &scene.indices);
        for draw in draws {
            let deposit = deposits.is_some_and(|d| d[draw.instance]);
            push.draw = [
                draw.lightmap_first_texel,
                draw.lightmap_width,
                draw.lightmap_height,
                draw.material | if deposit { shared::DRAW_DEPOSITS } else { 0 },
            ];
            (push.tessellation, push.displacement) =
                tessellation_push(draw.tessellation.as_ref(), cap);
            commands.draw_indexed(layout, push.bytes(), draw.first_index, draw.index_count);
        }
        commands.end_raster();
    }
}
