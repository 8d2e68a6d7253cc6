//! The resolve, one invocation per texel after every tile of a direction exchanged
//! (`glsl/resolve.comp`): folds the direction's fixed-point sums into the lookups'
//! estimate (the EMA of `update.rs`) and, after the burn-in, into the output accumulators
//! with Kahan compensation. It does nothing when a tile overflowed, so a retried direction
//! counts once.

use std::sync::Arc;

use anyhow::Result;

use super::push::Push;
use crate::gpu::workgroups_for;
use crate::vk::shaders;
use crate::vk::{BindingLayout, Commands, ComputePipeline, Context};

pub struct ResolvePass {
    pipeline: ComputePipeline,
}

impl ResolvePass {
    pub fn new(ctx: &Arc<Context>, layout: &BindingLayout) -> Result<Self> {
        Ok(Self {
            pipeline: ComputePipeline::new(ctx, layout, shaders::RESOLVE_COMP, "resolve")?,
        })
    }

    /// Records the resolve of all `texels` after the last exchange of the direction.
    pub fn record(&self, commands: &Commands, layout: &BindingLayout, push: &Push, texels: u32) {
        commands.compute_to_compute();
        commands.dispatch(&self.pipeline, layout, push.bytes(), workgroups_for(texels));
    }
}
