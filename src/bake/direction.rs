//! Bundle directions on the GPU: for every window and tile, the bundle raster into the
//! lists and the exchange along them, then the resolve. A batch of directions goes in one
//! submission (a small direction is otherwise bound by the submit's latency), each
//! direction's counters copied aside for the host; then the overflow check, and from the
//! first overflowed direction on, the batch again with more room (the resolve skips an
//! overflowed direction and, the flag staying up, the rest of its batch, so nothing of them
//! counts and the order of directions is kept).

use std::sync::Arc;

use anyhow::Result;

use super::bundle::{BundleRaster, RasterTarget, Window};
use super::exchange::ExchangePass;
use super::lists::{CountsHistory, ListBuffers};
use super::push::Push;
use super::resolve::{ResolvePass, ResolveScope};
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
    /// Most directions in one submission.
    batch: usize,
    history: CountsHistory,
    /// Per direction of a batch: the start; per (window, tile) slot, raster end and
    /// exchange end; resolve end.
    timestamps: Option<TimestampPool>,
    windows: usize,
    /// Which texels the resolve visits, chosen once per bake.
    resolve_scope: ResolveScope,
}

/// What one direction rasterizes: each window with the instances depositing in it.
pub struct DirectionWork<'a> {
    pub windows: Vec<(Window, &'a [bool])>,
    /// The compute passes' push constants with this direction's forward, weight, flags and
    /// lookup weight (tile and slot are filled in per pass).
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
    /// Passes for `windows` windows per direction and up to `batch` directions per
    /// submission.
    pub fn new(
        ctx: &Arc<Context>,
        gpu: &GpuBake,
        settings: &BakeSettings,
        windows: usize,
        batch: usize,
    ) -> Result<Self> {
        let lists = ListBuffers::new(ctx, settings, windows)?;
        lists.bind(&gpu.layout);
        let batch = batch.max(1);
        // A batch has untiled directions (see `batch_room`); one tiled direction needs
        // marks for all its tiles.
        let marks = (2 * shared::MAX_TILES * windows as u32 + 2)
            .max(batch as u32 * (2 * windows as u32 + 2));
        Ok(Self {
            raster: BundleRaster::new(
                ctx,
                &gpu.layout,
                &gpu.scene,
                settings.bundle_res,
                settings.tessellation_cap,
            )?,
            exchange: ExchangePass::new(ctx, &gpu.layout, gpu.scene.texel_binder.access)?,
            resolve: ResolvePass::new(ctx, &gpu.layout, gpu.scene.texel_binder.access)?,
            history: CountsHistory::new(ctx, &lists, batch)?,
            lists,
            batch,
            timestamps: TimestampPool::new(ctx, marks)?,
            windows,
            resolve_scope: settings.resolve_scope.unwrap_or_else(|| {
                ResolveScope::for_bake(
                    gpu.scene.texel_count,
                    u64::from(settings.bundle_res).pow(2) * windows as u64,
                )
            }),
        })
    }

    /// How many directions the next submission may hold: the batch while directions fit
    /// untiled, else one (a tiled direction is large enough that its submit costs nothing
    /// beside it).
    pub fn batch_room(&self) -> usize {
        match self.lists.tiling.tiles_per_side {
            1 => self.batch,
            _ => 1,
        }
    }

    /// Marks one direction uses at the current tiling.
    fn marks_per_direction(&self) -> u32 {
        last_mark(self.windows, self.lists.tiling.tile_count()) + 1
    }

    /// Runs `works` (at most [`DirectionPasses::batch_room`] directions, in order) to
    /// completion in as few submissions as the lists allow, growing or tiling them until
    /// every direction fits; returns each direction's counts.
    pub fn run_batch(
        &mut self,
        ctx: &Arc<Context>,
        gpu: &mut GpuBake,
        works: &[DirectionWork],
    ) -> Result<Vec<DirectionCounts>> {
        let mut done: Vec<DirectionCounts> = Vec::with_capacity(works.len());
        let mut retries = 0;
        while done.len() < works.len() {
            let pending = &works[done.len()..];
            let pending = &pending[..pending.len().min(self.batch_room())];
            let per_direction = self.marks_per_direction();
            gpu.commands.begin()?;
            if let Some(ts) = &self.timestamps {
                gpu.commands.reset_timestamps(ts);
            }
            let mut slots = Vec::new();
            for (k, work) in pending.iter().enumerate() {
                if k > 0 {
                    gpu.commands.full_barrier();
                }
                slots = self.record(gpu, work, k, k as u32 * per_direction);
                gpu.commands.compute_to_transfer();
                self.lists.record_copy_to(&gpu.commands, &self.history, k);
            }
            gpu.commands.submit_and_wait()?;
            let times = match &self.timestamps {
                Some(ts) => Some(ts.read_ns(pending.len() as u32 * per_direction)?),
                None => None,
            };
            let read = self.history.read()?;
            for k in 0..pending.len() {
                let counts = self.lists.counts(&read, k, &slots)?;
                if counts.overflowed {
                    // This direction and the rest of the batch were skipped: room, then
                    // again from here. What the later ones needed counts for the growth.
                    retries += 1;
                    let mut needed = counts.fragments.iter().copied().max().unwrap_or(0);
                    for j in k + 1..pending.len() {
                        let later = self.lists.counts(&read, j, &slots)?;
                        needed = needed.max(later.fragments.iter().copied().max().unwrap_or(0));
                    }
                    self.lists.grow(ctx, needed)?;
                    self.lists.bind(&gpu.layout);
                    break;
                }
                let mut result = DirectionCounts {
                    fragments: counts.fragments.iter().sum(),
                    pairs: counts.pairs,
                    retries,
                    transport: counts.transport,
                    ..Default::default()
                };
                retries = 0;
                if let Some(t) = &times {
                    let first = k * per_direction as usize;
                    let marks = &t[first..first + per_direction as usize];
                    self.read_timings(marks, &slots, &mut result);
                }
                done.push(result);
            }
        }
        Ok(done)
    }

    /// Records direction `k` of a batch, its timestamps from mark `first_mark`; returns the
    /// (window, tile) slots it used.
    fn record(
        &self,
        gpu: &mut GpuBake,
        work: &DirectionWork,
        k: usize,
        first_mark: u32,
    ) -> Vec<u32> {
        let tiling = self.lists.tiling;
        let touched_list = self.resolve_scope == ResolveScope::TouchedTexels;
        let mut push = work.push;
        let commands = &mut gpu.commands;
        gpu.texels
            .record_direction_reset(commands, self.resolve_scope);
        self.lists.record_reset(commands, k > 0);
        if let Some(ts) = &self.timestamps {
            commands.timestamp(ts, first_mark);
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
                    commands.timestamp(ts, first_mark + 1 + 2 * slot);
                }
                let variant = (work.measure_transport, touched_list);
                self.exchange
                    .record(commands, layout, &self.lists, &push, variant);
                if let Some(ts) = &self.timestamps {
                    commands.timestamp(ts, first_mark + 2 + 2 * slot);
                }
                commands.compute_to_next_raster();
            }
        }
        if let Some(trace) = work.trace {
            // Before the resolve, which may clear the sums it folds.
            trace.record(commands, &gpu.texels);
            commands.transfer_to_shaders();
        }
        self.resolve.record(
            commands,
            &gpu.layout,
            &push,
            self.resolve_scope,
            &gpu.texels,
        );
        if let Some(ts) = &self.timestamps {
            let last = last_mark(work.windows.len(), tiling.tile_count());
            commands.timestamp(ts, first_mark + last);
        }
        slots
    }

    /// Splits a direction's GPU time (its marks `t`) into raster, exchange and resolve.
    fn read_timings(&self, t: &[f64], slots: &[u32], out: &mut DirectionCounts) {
        let last = last_mark(self.windows, self.lists.tiling.tile_count());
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
    }
}

/// The resolve's end mark: after every slot's two marks.
fn last_mark(windows: usize, tiles: u32) -> u32 {
    1 + 2 * windows as u32 * tiles
}
