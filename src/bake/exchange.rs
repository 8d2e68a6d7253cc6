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

/// The exchange, plain and measuring the transport the burn-in follows (a variant of the
/// same stage: the measure's code slowed the plain exchange by 60 % on lavapipe even where
/// it did not run).
pub struct ExchangePass {
    plain: ComputePipeline,
    measuring: ComputePipeline,
}

impl ExchangePass {
    pub fn new(ctx: &Arc<Context>, layout: &BindingLayout) -> Result<Self> {
        Ok(Self {
            plain: ComputePipeline::new(ctx, layout, shaders::EXCHANGE_COMP, "radiance exchange")?,
            measuring: ComputePipeline::new(
                ctx,
                layout,
                shaders::EXCHANGE_COMP_MEASURE_TRANSPORT,
                "radiance exchange (measuring transport)",
            )?,
        })
    }

    /// Records the exchange over the tile the raster just filled: waits for the raster's
    /// list writes, dispatches one invocation per pixel of `push.tile`; `measure`: with the
    /// transport sums.
    pub fn record(&self, commands: &Commands, layout: &BindingLayout, push: &Push, measure: bool) {
        commands.raster_to_compute();
        let pixels = push.tile[0] * push.tile[1];
        let pipeline = if measure {
            &self.measuring
        } else {
            &self.plain
        };
        commands.dispatch(pipeline, layout, push.bytes(), workgroups_for(pixels));
    }
}
