//! The compute passes that follow each bundle: radiance exchange along every pixel's list
//! (`glsl/exchange.comp`) and the per-texel resolve that folds a direction into the
//! estimate and the output accumulators (`glsl/resolve.comp`).

use std::sync::Arc;

use anyhow::Result;

use crate::vk::shaders::{self, shared};
use crate::vk::{BindingLayout, ComputePipeline, Context};

pub struct ExchangePasses {
    pub exchange: ComputePipeline,
    pub resolve: ComputePipeline,
}

impl ExchangePasses {
    pub fn new(ctx: &Arc<Context>, layout: &BindingLayout) -> Result<Self> {
        Ok(Self {
            exchange: ComputePipeline::new(
                ctx,
                layout,
                shaders::EXCHANGE_COMP,
                "radiance exchange",
            )?,
            resolve: ComputePipeline::new(ctx, layout, shaders::RESOLVE_COMP, "resolve")?,
        })
    }
}

/// Workgroups to cover `items` invocations.
pub fn groups_for(items: u32) -> [u32; 3] {
    [items.div_ceil(shared::WORKGROUP_SIZE), 1, 1]
}
