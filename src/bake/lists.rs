//! The per-pixel linked lists a bundle is rasterized into (paper section 2.1, after Yang et
//! al. 2010): a head per pixel of the current tile, one node buffer, and an atomic counter
//! per (window, tile) slot.
//!
//! Capacity. The fragment shader stops writing once its slot's counter passes the node
//! capacity but keeps counting, and the exchange then marks the direction failed in the
//! status word, so an overflow is never silent: after the submit, [`ListBuffers::overflow`]
//! reads the counters, and the direction is redone after [`ListBuffers::grow`] — with a
//! bigger node buffer while the device's `maxStorageBufferRange` allows (128 MiB on
//! lavapipe), else in twice as many scissor tiles per side. Tiles rasterize the same
//! viewport, so a tiled direction yields exactly an untiled one's fragments.
//!
//! Beside the lists, what the exchange's line pass hands on (`glsl/lines.comp`): the tile's
//! line work (workgroup counts, the sky, the lines left for the long-line pass) and each
//! node's source, the node it gathers from, for the gather pass.

use std::sync::Arc;

use anyhow::{bail, Context as _, Result};

use super::settings::BakeSettings;
use super::update::TransportSample;
use crate::vk::shaders::shared;
use crate::vk::{BindingLayout, Buffer, BufferDesc, Commands, Context};

/// How a `resolution²` window is cut into `tiles_per_side²` tiles.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Tiling {
    pub resolution: u32,
    pub tiles_per_side: u32,
}

impl Tiling {
    /// Side of a full tile in pixels (edge tiles may be smaller).
    pub fn tile_side(&self) -> u32 {
        self.resolution.div_ceil(self.tiles_per_side)
    }

    pub fn tile_count(&self) -> u32 {
        self.tiles_per_side * self.tiles_per_side
    }

    /// Origin and size of tile `index`, in pixels (empty when the tiles overhang the window).
    pub fn tile(&self, index: u32) -> ([u32; 2], [u32; 2]) {
        let side = self.tile_side();
        let (tx, ty) = (index % self.tiles_per_side, index / self.tiles_per_side);
        let origin = [tx * side, ty * side];
        let size = [
            side.min(self.resolution.saturating_sub(origin[0])),
            side.min(self.resolution.saturating_sub(origin[1])),
        ];
        (origin, size)
    }
}

/// Bytes of one list node: uvec4(depth bits, texel, flags, next).
pub const NODE_BYTES: u64 = 16;

/// Bytes of one node's source in the line work (the node it gathers from).
pub const SOURCE_BYTES: u64 = 4;

/// Per-pixel list storage for one tile of one direction, grown or tiled on overflow.
pub struct ListBuffers {
    pub heads: Buffer,
    nodes: Buffer,
    /// `BINDING_LINE_WORK`: a header, a source per node, up to a tile's pixels as long
    /// lines; sized with `nodes` and `heads`. The exchange's later passes read their workgroup
    /// counts here.
    pub line_work: Buffer,
    counters: Buffer,
    /// uint[0]: overflow flag; uint[1]: fragment pairs exchanged; then the transport sums
    /// (see `exchange.comp`).
    status: Buffer,
    pub capacity: u64,
    limit: u64,
    pub tiling: Tiling,
}

/// Where the counters and status words of each direction of a batch are copied, to be
/// read after its one submit.
pub struct CountsHistory {
    counters: Buffer,
    status: Buffer,
}

impl CountsHistory {
    /// Room for `directions` directions of `lists`.
    pub fn new(ctx: &Arc<Context>, lists: &ListBuffers, directions: usize) -> Result<Self> {
        let n = directions.max(1) as u64;
        Ok(Self {
            counters: Buffer::new(
                ctx,
                "list counters per direction",
                BufferDesc::readback(n * lists.counters.size),
            )?,
            status: Buffer::new(
                ctx,
                "bake status per direction",
                BufferDesc::readback(n * lists.status.size),
            )?,
        })
    }

    /// The words of every direction of the batch just submitted, read once.
    pub fn read(&self) -> Result<ReadHistory> {
        Ok(ReadHistory {
            counters: self.counters.read()?,
            status: self.status.read()?,
        })
    }
}

/// A batch's [`CountsHistory`] as the host read it.
pub struct ReadHistory {
    counters: Vec<u32>,
    status: Vec<u32>,
}

/// What one direction's lists held, read after its submit.
pub struct ListCounts {
    /// Fragments per used (window, tile) slot, in the order the slots were given.
    pub fragments: Vec<u64>,
    /// Pairs of successive fragments the exchange walked.
    pub pairs: u64,
    /// Whether some slot overflowed its node buffer.
    pub overflowed: bool,
    /// The transport measure's sums, when the direction measured it.
    pub transport: TransportSample,
}

impl ListBuffers {
    /// Room for `windows` windows of up to `MAX_TILES` tiles each (one counter per tile).
    pub fn new(ctx: &Arc<Context>, settings: &BakeSettings, windows: usize) -> Result<Self> {
        // The line work holds a source per node beside a header and an untiled window's long
        // lines, within one storage-buffer range too.
        let r = settings.bundle_res as u64;
        let line_work_rest = Self::line_work_bytes(r * r, 0);
        let device_limit = (ctx.info.max_storage_buffer_range / NODE_BYTES)
            .min(
                ctx.info
                    .max_storage_buffer_range
                    .saturating_sub(line_work_rest)
                    / SOURCE_BYTES,
            )
            .min(ctx.info.device_local_bytes / 4 / (NODE_BYTES + SOURCE_BYTES))
            .max(1);
        let limit = settings
            .max_node_capacity
            .unwrap_or(device_limit)
            .clamp(1, device_limit);
        let capacity = settings
            .initial_node_capacity
            .unwrap_or((r * r).max(1 << 16))
            .clamp(1, limit);
        let tiling = Tiling {
            resolution: settings.bundle_res,
            tiles_per_side: 1,
        };
        let counter_bytes = 4 * shared::MAX_TILES as u64 * windows.max(1) as u64;
        Ok(Self {
            heads: Self::heads_for(ctx, tiling)?,
            nodes: Self::nodes(ctx, capacity)?,
            line_work: Self::line_work_for(ctx, tiling, capacity)?,
            counters: Buffer::new(ctx, "list counters", BufferDesc::readback(counter_bytes))?,
            status: Buffer::new(
                ctx,
                "bake status",
                BufferDesc::readback(4 * shared::STATUS_WORDS as u64),
            )?,
            capacity,
            limit,
            tiling,
        })
    }

    fn heads_for(ctx: &Arc<Context>, tiling: Tiling) -> Result<Buffer> {
        let side = tiling.tile_side() as u64;
        Buffer::new(ctx, "list heads", BufferDesc::storage(side * side * 4))
    }

    /// Bytes of the line work for tiles of `pixels` and `capacity` nodes.
    fn line_work_bytes(pixels: u64, capacity: u64) -> u64 {
        4 * (u64::from(shared::LINE_WORK_HEADER_WORDS) + pixels) + SOURCE_BYTES * capacity
    }

    fn line_work_for(ctx: &Arc<Context>, tiling: Tiling, capacity: u64) -> Result<Buffer> {
        let side = tiling.tile_side() as u64;
        let bytes = Self::line_work_bytes(side * side, capacity);
        Buffer::new(ctx, "line work", BufferDesc::indirect_storage(bytes))
            .with_context(|| format!("creating the line work for {capacity} list nodes"))
    }

    fn nodes(ctx: &Arc<Context>, capacity: u64) -> Result<Buffer> {
        Buffer::new(
            ctx,
            "list nodes",
            BufferDesc::storage(capacity * NODE_BYTES),
        )
        .with_context(|| format!("creating a list buffer of {capacity} nodes"))
    }

    pub fn bind(&self, layout: &BindingLayout) {
        layout.bind(shared::BINDING_HEADS, &self.heads);
        layout.bind(shared::BINDING_NODES, &self.nodes);
        layout.bind(shared::BINDING_LINE_WORK, &self.line_work);
        layout.bind(shared::BINDING_COUNTERS, &self.counters);
        layout.bind(shared::BINDING_STATUS, &self.status);
    }

    /// Records the clear of every counter and the status words, at the start of a direction.
    /// `keep_overflow`: leave the overflow flag (word 0) as it is, so that in a batch of
    /// directions an overflow makes the resolve skip every later direction of the batch
    /// too, which then run again, in order, with more room.
    pub fn record_reset(&self, commands: &Commands, keep_overflow: bool) {
        match keep_overflow {
            true => commands.fill_range(&self.status, 4, self.status.size - 4, 0),
            false => commands.fill(&self.status, 0),
        }
        commands.fill(&self.counters, 0);
    }

    /// Records copies of the counters and the status words into slot `k` of `history`.
    pub fn record_copy_to(&self, commands: &Commands, history: &CountsHistory, k: usize) {
        let (counters, status) = (self.counters.size, self.status.size);
        commands.copy_range(
            &self.counters,
            0,
            &history.counters,
            k as u64 * counters,
            counters,
        );
        commands.copy_range(&self.status, 0, &history.status, k as u64 * status, status);
    }

    /// Records the clear of the heads of a tile of `size` pixels, and of its long-line
    /// list, before its raster.
    pub fn record_clear_heads(&self, commands: &Commands, size: [u32; 2]) {
        let bytes = size[0] as u64 * size[1] as u64 * 4;
        commands.fill_range(&self.heads, 0, bytes, shared::LIST_END);
        let long = 4 * u64::from(shared::LINE_WORK_LONG_GROUPS);
        commands.clear_dispatch_list(&self.line_work, long);
    }

    /// After the submit: what direction `k` of the batch held in the slots `slots` (from
    /// the batch's `read` history), and whether it overflowed.
    pub fn counts(&self, read: &ReadHistory, k: usize, slots: &[u32]) -> Result<ListCounts> {
        fn words(all: &[u32], own: u64, k: usize) -> &[u32] {
            let per = (own / 4) as usize;
            &all[k * per..(k + 1) * per]
        }
        let counters = words(&read.counters, self.counters.size, k);
        let status = words(&read.status, self.status.size, k);
        let fragments: Vec<u64> = slots.iter().map(|&s| counters[s as usize] as u64).collect();
        let overflowed = status[0] != 0 || fragments.iter().any(|&n| n > self.capacity);
        Ok(ListCounts {
            pairs: status[1] as u64,
            overflowed,
            fragments,
            transport: TransportSample::from_status(&status[shared::STATUS_TRANSPORT as usize..]),
        })
    }

    /// Makes room after a tile needed `needed` nodes: a bigger node buffer while the limit
    /// allows, else twice as many tiles per side.
    pub fn grow(&mut self, ctx: &Arc<Context>, needed: u64) -> Result<()> {
        if needed <= self.limit {
            let capacity = (needed + needed / 4)
                .next_power_of_two()
                .min(self.limit)
                .max(needed);
            self.nodes = Self::nodes(ctx, capacity)?;
            self.line_work = Self::line_work_for(ctx, self.tiling, capacity)?;
            self.capacity = capacity;
            return Ok(());
        }
        let tiles = self.tiling.tiles_per_side * 2;
        if tiles * tiles > shared::MAX_TILES || tiles > self.tiling.resolution {
            bail!(
                "a bundle direction needs more than {} tiles of {} list nodes; lower --bundle-res",
                shared::MAX_TILES,
                self.limit
            );
        }
        self.tiling.tiles_per_side = tiles;
        self.heads = Self::heads_for(ctx, self.tiling)?;
        if self.capacity < self.limit {
            self.nodes = Self::nodes(ctx, self.limit)?;
            self.capacity = self.limit;
        }
        self.line_work = Self::line_work_for(ctx, self.tiling, self.capacity)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiles_cover_the_window_exactly_once() {
        for (res, t) in [(256, 1), (256, 3), (1000, 7), (17, 4), (5, 4)] {
            let tiling = Tiling {
                resolution: res,
                tiles_per_side: t,
            };
            let mut hits = vec![0u8; (res * res) as usize];
            for i in 0..tiling.tile_count() {
                let (o, s) = tiling.tile(i);
                for y in o[1]..o[1] + s[1] {
                    for x in o[0]..o[0] + s[0] {
                        hits[(y * res + x) as usize] += 1;
                    }
                }
            }
            assert!(hits.iter().all(|&h| h == 1), "res {res}, tiles {t}");
        }
    }
}
