//! What every GPU pass of one bake shares: the uploaded scene, the one binding set (every
//! buffer is bound once, at its number from `bindings.glsl`), the per-texel buffers and the
//! command buffer the passes record into.

use std::sync::Arc;

use anyhow::Result;

use super::plan::{BakePlan, Pass};
use super::texels::TexelBuffers;
use crate::gpu::GpuScene;
use crate::scene::lightmap::TexelGbuffer;
use crate::scene::Scene;
use crate::vk::shaders::shared;
use crate::vk::{BindingLayout, Commands, Context};

pub struct GpuBake {
    pub scene: GpuScene,
    pub layout: BindingLayout,
    pub texels: TexelBuffers,
    pub commands: Commands,
}

impl GpuBake {
    /// Uploads `scene` (the emission of the materials the plan's direct pass samples is left
    /// to it), creates and binds the per-texel buffers (with directional sums when the plan
    /// makes directional maps) and clears them.
    pub fn new(
        ctx: &Arc<Context>,
        scene: &Scene,
        gbuffer: &TexelGbuffer,
        plan: &BakePlan,
    ) -> Result<Self> {
        let directional = plan.runs(Pass::Directional);
        let mut gpu_scene = GpuScene::upload(ctx, scene, &plan.sampled_materials)?;
        let layout = BindingLayout::new(ctx, shared::BINDING_COUNT)?;
        let access = gpu_scene.texel_binder.access;
        let texels = TexelBuffers::new(ctx, gpu_scene.texel_count, gbuffer, access, directional)?;
        gpu_scene.bind(&layout)?;
        texels.bind(&layout, &mut gpu_scene.texel_binder)?;
        let mut commands = Commands::new(ctx, "bake")?;
        texels.clear(&mut commands)?;
        Ok(Self {
            scene: gpu_scene,
            layout,
            texels,
            commands,
        })
    }
}
