//! One bundle direction on the GPU: for every window and tile, the bundle raster into the
//! lists and the exchange along them, then the resolve; one submission, then the overflow
//! check, and the whole direction again with more room when a list overflowed (the resolve
//! skips an overflowed direction, so nothing of it counts).

use std::sync::Arc;

use anyhow::Result;

use super::bundle::{BundleRaster, RasterTarget, Window};
use super::exchange::ExchangePass;
use super::lists::ListBuffers;
use super::push::Push;
use super::resolve::ResolvePass;
use super::resources::GpuBake;
use super::settings::BakeSettings;
use super::trace::Trace;
use super::update::TransportSample;
use crate::vk::shaders::shared;
use crate::vk::{Context, TimestampPool};

/// The passes of a direction and the lists they share, made once per bake.
pub struct DirectionPasses {
    raster: BundleRaster,
    exchange: ExchangePass,
    resolve: ResolvePass,
    pub lists: ListBuffers,
    /// Marks: the start; per (window, tile) slot, raster end and exchange end; resolve end.
    timestamps: Option<TimestampPool>,
}

/// What one direction rasterizes: each window with the instances depositing in it.
pub struct DirectionWork<'a> {
    pub windows: Vec<(Window, &'a [bool])>,
    /// The compute passes' push constants with this direction's forward, weight, flags and
    /// decay (tile and slot are filled in per pass).
    pub push: Push,
    /// Copy the traced texels' sums after the resolve (accumulated directions only).
    pub trace: Option<&'a Trace>,
    /// Measure the transport ([`super::update::BurnIn`]).
    pub measure_transport: bool,
}

/// What one direction took.
#[derive(Clone, Copy, Debug, Default)]
pub struct DirectionCounts {
    pub fragments: u64,
    pub pairs: u64,
    /// Times the direction was redone after an overflow.
    pub retries: u32,
    /// GPU nanoseconds (0 without timestamps).
    pub raster_ns: f64,
    pub exchange_ns: f64,
    pub resolve_ns: f64,
    /// The measured transport (zero unless the push asked for it).
    pub transport: TransportSample,
}

impl DirectionPasses {
    pub fn new(
        ctx: &Arc<Context>,
        gpu: &GpuBake,
        settings: &BakeSettings,
        windows: usize,
    ) -> Result<Self> {
        let lists = ListBuffers::new(ctx, settings, windows)?;
        lists.bind(&gpu.layout);
        let marks = 2 * shared::MAX_TILES * windows as u32 + 2;
        Ok(Self {
            raster: BundleRaster::new(
                ctx,
                &gpu.layout,
                &gpu.scene,
                settings.bundle_res,
                settings.tessellation_cap,
            )?,
            exchange: ExchangePass::new(ctx, &gpu.layout)?,
            resolve: ResolvePass::new(ctx, &gpu.layout)?,
            lists,
            timestamps: TimestampPool::new(ctx, marks)?,
        })
    }

    /// Runs one direction to completion, growing or tiling the lists until it fits.
    pub fn run(
        &mut self,
        ctx: &Arc<Context>,
        gpu: &mut GpuBake,
        work: &DirectionWork,
    ) -> Result<DirectionCounts> {
        let mut retries = 0;
        loop {
            let slots = self.record(gpu, work)?;
            gpu.commands.submit_and_wait()?;
            let counts = self.lists.counts(&slots)?;
            if counts.overflowed {
                retries += 1;
                let needed = counts.fragments.iter().copied().max().unwrap_or(0);
                self.lists.grow(ctx, needed)?;
                self.lists.bind(&gpu.layout);
                continue;
            }
            let mut result = DirectionCounts {
                fragments: counts.fragments.iter().sum(),
                pairs: counts.pairs,
                retries,
                transport: counts.transport,
                ..Default::default()
            };
            self.read_timings(&slots, work.windows.len(), &mut result)?;
            return Ok(result);
        }
    }

    /// Records the whole direction; returns the (window, tile) slots it used.
    fn record(&self, gpu: &mut GpuBake, work: &DirectionWork) -> Result<Vec<u32>> {
        let tiling = self.lists.tiling;
        let mut push = work.push;
        let commands = &mut gpu.commands;
        commands.begin()?;
        gpu.texels.record_direction_reset(commands);
        self.lists.record_reset(commands);
        if let Some(ts) = &self.timestamps {
            commands.reset_timestamps(ts);
            commands.timestamp(ts, 0);
        }
        commands.transfer_to_shaders();
        // One pass per (window, tile); each has its own counter slot and timestamps.
        let mut slots = Vec::new();
        for (w, window) in work.windows.iter().enumerate() {
            for tile in 0..tiling.tile_count() {
                let (origin, size) = tiling.tile(tile);
                if size[0] == 0 || size[1] == 0 {
                    continue;
                }
                let slot = w as u32 * tiling.tile_count() + tile;
                slots.push(slot);
                let capacity = self.lists.capacity as u32;
                push.tile = [size[0], size[1], slot, capacity];
                let target = RasterTarget {
                    origin,
                    size,
                    slot,
                    capacity,
                };
                let window = (&window.0, window.1);
                let (scene, layout) = (&gpu.scene, &gpu.layout);
                self.raster
                    .record(commands, layout, scene, &self.lists, window, target);
                if let Some(ts) = &self.timestamps {
                    commands.timestamp(ts, 1 + 2 * slot);
                }
                self.exchange
                    .record(commands, layout, &push, work.measure_transport);
                if let Some(ts) = &self.timestamps {
                    commands.timestamp(ts, 2 + 2 * slot);
                }
                commands.compute_to_next_raster();
            }
        }
        self.resolve
            .record(commands, &gpu.layout, &push, gpu.scene.texel_count);
        if let Some(trace) = work.trace {
            trace.record(commands, &gpu.texels);
        }
        if let Some(ts) = &self.timestamps {
            commands.timestamp(ts, last_mark(work.windows.len(), tiling.tile_count()));
        }
        Ok(slots)
    }

    /// Splits the direction's GPU time into raster, exchange and resolve.
    fn read_timings(&self, slots: &[u32], windows: usize, out: &mut DirectionCounts) -> Result<()> {
        let Some(ts) = &self.timestamps else {
            return Ok(());
        };
        let last = last_mark(windows, self.lists.tiling.tile_count());
        let t = ts.read_ns(last + 1)?;
        // Each pass's raster runs from the previous pass's end (the start for the first) to
        // its own mark, then its exchange to the next mark.
        let mut previous_end = t[0];
        for &slot in slots {
            let (raster_end, exchange_end) = (t[1 + 2 * slot as usize], t[2 + 2 * slot as usize]);
            out.raster_ns += (raster_end - previous_end).max(0.0);
            out.exchange_ns += (exchange_end - raster_end).max(0.0);
            previous_end = exchange_end;
        }
        out.resolve_ns += (t[last as usize] - previous_end).max(0.0);
        Ok(())
    }
}

/// The resolve's end mark: after every slot's two marks.
fn last_mark(windows: usize, tiles: u32) -> u32 {
    1 + 2 * windows as u32 * tiles
}
