//! The resolve, after every tile of a direction exchanged (`glsl/resolve.comp`): one
//! invocation per texel, or per texel the direction deposited into ([`ResolveScope`]). It
//! folds the direction's fixed-point sums into the lookups' estimate (the EMA of
//! `update.rs`) and, after the burn-in, into the output accumulators with Kahan
//! compensation. It folds nothing when a tile overflowed, so a retried direction counts
//! once.

use std::sync::Arc;

use anyhow::Result;

use super::push::Push;
use super::texels::TexelBuffers;
use crate::gpu::{workgroups_for, TexelAccess};
use crate::vk::shaders;
use crate::vk::{BindingLayout, Commands, ComputePipeline, Context};

pub struct ResolvePass {
    every_texel: ComputePipeline,
    touched_texels: ComputePipeline,
    /// The device's workgroup limit along x and y (`gpu::workgroups_for`).
    max_groups: u32,
}

/// Which texels the resolve visits: every one, or those the exchange listed (and it then
/// clears their sums itself, where the host otherwise clears every texel's).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ResolveScope {
    EveryTexel,
    TouchedTexels,
}

impl ResolveScope {
    /// Texels per bundle pixel of a direction above which only the touched ones are visited.
    /// A direction reaches at most as many texels as it has fragments, a few per pixel. On
    /// the Cornell box (65,536 texels) the list cost 10 % of the exchange at 256² (1 texel
    /// a pixel), where most texels are reached anyway, and halved the resolve at 64² (16).
    pub const TEXELS_PER_PIXEL: u64 = 4;

    /// The scope for `texels` light-map texels and `pixels` bundle pixels a direction.
    pub fn for_bake(texels: u32, pixels: u64) -> Self {
        if u64::from(texels) > Self::TEXELS_PER_PIXEL * pixels {
            Self::TouchedTexels
        } else {
            Self::EveryTexel
        }
    }
}

impl ResolvePass {
    pub fn new(ctx: &Arc<Context>, layout: &BindingLayout, access: TexelAccess) -> Result<Self> {
        Ok(Self {
            every_texel: ComputePipeline::new(
                ctx,
                layout,
                access.stage(shaders::RESOLVE_COMP, shaders::RESOLVE_COMP_TEXEL_ADDRESSES),
                "resolve",
            )?,
            touched_texels: ComputePipeline::new(
                ctx,
                layout,
                access.stage(
                    shaders::RESOLVE_COMP_TOUCHED_LIST,
                    shaders::RESOLVE_COMP_TOUCHED_LIST_TEXEL_ADDRESSES,
                ),
                "resolve (touched texels)",
            )?,
            max_groups: ctx.info.max_compute_work_groups,
        })
    }

    /// Records the resolve after the last exchange of the direction: of all `texels`, or of
    /// those the exchanges listed in `touched`.
    pub fn record(
        &self,
        commands: &Commands,
        layout: &BindingLayout,
        push: &Push,
        scope: ResolveScope,
        texels: &TexelBuffers,
    ) {
        match scope {
            ResolveScope::EveryTexel => {
                commands.compute_to_compute();
                let groups = workgroups_for(texels.covered.len() as u32, self.max_groups);
                commands.dispatch(&self.every_texel, layout, push.bytes(), groups);
            }
            ResolveScope::TouchedTexels => {
                commands.compute_to_indirect();
                let pipeline = &self.touched_texels;
                commands.dispatch_indirect(pipeline, layout, push.bytes(), &texels.touched, 0);
            }
        }
    }
}
