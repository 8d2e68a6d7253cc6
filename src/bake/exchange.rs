//! The radiance exchange (Hermes et al. 2010; paper section 2.2): one invocation per bundle
//! pixel of a tile walks the pixel's list in depth order and lets each pair of successive
//! fragments gather from each other, adding to the receiving texels' per-direction sums
//! (`glsl/exchange.comp`, which explains the gather rules, the total order that makes it
//! deterministic, and zero-thickness walls).

use std::sync::Arc;

use anyhow::Result;

use super::push::Push;
use crate::gpu::{workgroups_for, TexelAccess};
use crate::vk::shaders;
use crate::vk::{BindingLayout, Commands, ComputePipeline, Context};

/// The exchange, plain and measuring the transport the burn-in follows, each with and
/// without the touched-texel list (variants of the same stage: the measure's code slowed the
/// plain exchange by 60 % on lavapipe even where it did not run).
pub struct ExchangePass {
    /// Indexed by [measure as usize][touched_list as usize].
    pipelines: [[ComputePipeline; 2]; 2],
    /// The device's workgroup limit along x and y (`gpu::workgroups_for`).
    max_groups: u32,
}

impl ExchangePass {
    pub fn new(ctx: &Arc<Context>, layout: &BindingLayout, access: TexelAccess) -> Result<Self> {
        let pipeline = |bound, addressed, name| {
            ComputePipeline::new(ctx, layout, access.stage(bound, addressed), name)
        };
        Ok(Self {
            pipelines: [
                [
                    pipeline(
                        shaders::EXCHANGE_COMP,
                        shaders::EXCHANGE_COMP_TEXEL_ADDRESSES,
                        "radiance exchange",
                    )?,
                    pipeline(
                        shaders::EXCHANGE_COMP_TOUCHED_LIST,
                        shaders::EXCHANGE_COMP_TOUCHED_LIST_TEXEL_ADDRESSES,
                        "radiance exchange (listing touched texels)",
                    )?,
                ],
                [
                    pipeline(
                        shaders::EXCHANGE_COMP_MEASURE_TRANSPORT,
                        shaders::EXCHANGE_COMP_MEASURE_TRANSPORT_TEXEL_ADDRESSES,
                        "radiance exchange (measuring transport)",
                    )?,
                    pipeline(
                        shaders::EXCHANGE_COMP_MEASURE_TRANSPORT_TOUCHED_LIST,
                        shaders::EXCHANGE_COMP_MEASURE_TRANSPORT_TOUCHED_LIST_TEXEL_ADDRESSES,
                        "radiance exchange (measuring transport, listing touched texels)",
                    )?,
                ],
            ],
            max_groups: ctx.info.max_compute_work_groups,
        })
    }

    /// Records the exchange over the tile the raster just filled: waits for the raster's
    /// list writes, dispatches one invocation per pixel of `push.tile`; `measure`: with the
    /// transport sums; `touched_list`: listing the texels it deposits into, for the resolve.
    pub fn record(
        &self,
        commands: &Commands,
        layout: &BindingLayout,
        push: &Push,
        measure: bool,
        touched_list: bool,
    ) {
        commands.raster_to_compute();
        let pixels = push.tile[0] * push.tile[1];
        let pipeline = &self.pipelines[measure as usize][touched_list as usize];
        let groups = workgroups_for(pixels, self.max_groups);
        commands.dispatch(pipeline, layout, push.bytes(), groups);
    }
}
