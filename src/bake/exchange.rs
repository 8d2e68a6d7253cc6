//! The radiance exchange (Hermes et al. 2010; paper section 2.2), in three dispatches per
//! tile:
//! 1. the line pass, one invocation per bundle pixel, orders the pixel's fragments in depth
//!    and pairs each with the one it gathers from (`glsl/lines.comp`, which explains the
//!    order, zero-thickness walls and why the work is split so);
//! 2. its long-line variant, over the lines the first could not take in registers;
//! 3. the gather pass, one invocation per fragment, adds what each receiver gathers to its
//!    texel's per-direction sums (`glsl/exchange.comp`: the gather rules, and the fixed
//!    point that makes the sums deterministic).
//!
//! The later two read their workgroup counts from the tile's line work, which the line
//! pass writes (`ListBuffers::line_work`).

use std::sync::Arc;

use anyhow::Result;

use super::lists::ListBuffers;
use super::push::Push;
use crate::gpu::{workgroups_for, TexelAccess};
use crate::vk::shaders::{self, shared};
use crate::vk::{BindingLayout, Commands, ComputePipeline, Context};

/// The line passes, and the gather pass plain and measuring the transport the burn-in
/// follows, each with and without the touched-texel list (variants of the same stage: the
/// measure's code slowed the plain exchange by 60 % on lavapipe even where it did not run).
pub struct ExchangePass {
    short_lines: ComputePipeline,
    long_lines: ComputePipeline,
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
            // Short lines read the texels' normals (`order_unsure`), as bound or by address.
            short_lines: pipeline(
                shaders::LINES_COMP,
                shaders::LINES_COMP_TEXEL_ADDRESSES,
                "line pass",
            )?,
            long_lines: pipeline(
                shaders::LINES_COMP_LONG_LINES,
                shaders::LINES_COMP_LONG_LINES_TEXEL_ADDRESSES,
                "line pass (long lines)",
            )?,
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

    /// Records the exchange over the tile the raster just filled into `lists`: waits for
    /// the raster's list writes, dispatches the line pass over the pixels of `push.tile`,
    /// then the long lines and the gather pass as the line pass sized them; `measure`: with
    /// the transport sums; `touched_list`: listing the texels it deposits into, for the
    /// resolve.
    pub fn record(
        &self,
        commands: &Commands,
        layout: &BindingLayout,
        lists: &ListBuffers,
        push: &Push,
        (measure, touched_list): (bool, bool),
    ) {
        commands.raster_to_compute();
        let pixels = push.tile[0] * push.tile[1];
        let groups = workgroups_for(pixels, self.max_groups);
        commands.dispatch(&self.short_lines, layout, push.bytes(), groups);
        commands.compute_to_indirect();
        let work = &lists.line_work;
        let long_groups = 4 * u64::from(shared::LINE_WORK_LONG_GROUPS);
        commands.dispatch_indirect(&self.long_lines, layout, push.bytes(), work, long_groups);
        commands.compute_to_compute();
        let gather = &self.pipelines[measure as usize][touched_list as usize];
        let gather_groups = 4 * u64::from(shared::LINE_WORK_GATHER_GROUPS);
        commands.dispatch_indirect(gather, layout, push.bytes(), work, gather_groups);
    }
}
