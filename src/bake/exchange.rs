//! The radiance exchange (Hermes et al. 2010; paper section 2.2): one invocation per bundle
//! pixel of a tile walks the pixel's list in depth order and lets each pair of successive
//! fragments gather from each other, adding to the receiving texels' per-direction sums
//! (`glsl/exchange.comp`, which explains the gather rules, the total order that makes it
//! deterministic, and zero-thickness walls).

use std::sync::Arc;

use anyhow::Result;

use super::push::Push;
use crate::gpu::workgroups_for;
use crate::vk::shaders;
use crate::vk::{BindingLayout, Commands, ComputePipeline, Context};

pub struct ExchangePass {
    pipeline: ComputePipeline,
}

impl ExchangePass {
    pub fn new(ctx: &Arc<Context>, layout: &BindingLayout) -> Result<Self> {
        Ok(Self {
            pipeline: ComputePipeline::new(
                ctx,
                layout,
                shaders::EXCHANGE_COMP,
                "radiance exchange",
            )?,
        })
    }

    /// Records the exchange over the tile the raster just filled: waits for the raster's
    /// list writes, dispatches one invocation per pixel of `push.tile`.
    pub fn record(&self, commands: &Commands, layout: &BindingLayout, push: &Push) {
        commands.raster_to_compute();
        let pixels = push.tile[0] * push.tile[1];
        commands.dispatch(&self.pipeline, layout, push.bytes(), workgroups_for(pixels));
    }
}
