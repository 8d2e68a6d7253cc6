//! The bake: scene → plan → per-direction passes (bundle raster → exchange → resolve) →
//! light maps → post (fill and dilation).
//!
//! Estimator. For a bundle direction, a texel receives one fragment per bundle pixel that
//! lands on it, so its fragment count is proportional to |cos θ| times its area. Summing the
//! gathered radiance over fragments and dividing by the fragment count over all directions
//! is therefore the cosine-weighted mean of incident radiance over the texel's hemisphere,
//! which is E/π — with no need to know texel areas, and exact for constant incident
//! radiance (open sky, furnace).
//!
//! Bounces (paper section 2.2). Lookups read each texel's current irradiance estimate, so
//! light keeps bouncing as directions progress. The paper's estimate is the running mean
//! over all directions so far; in a closed scene its error then decays only like
//! n^-(1-ρ) (half of the answer is still missing after 1024 directions at ρ = 0.9). We
//! instead let lookups read an exponential moving average over the last ≈ W directions
//! (`lookup_window`), which moves each bounce forward within W directions, and start the
//! output accumulation after a burn-in long enough for the remaining bias to fall below
//! 0.5 % (`burn_in_for`). The output itself is the plain mean over the accumulated
//! directions, so its noise is not increased by the short window.

pub mod bundle;
pub mod directions;
pub mod env_sampling;
mod exchange;
mod gpu_scene;
pub mod post;
mod push;

use std::sync::Arc;
use std::time::Instant;

use anyhow::{bail, Context as _, Result};

use crate::scene::{lightmap, Scene};
use crate::vk::shaders::shared;
use crate::vk::{BindingLayout, Buffer, BufferDesc, Commands, Context, TimestampPool};
use bundle::{Tiling, Window};
use exchange::{groups_for, ExchangePasses};
use gpu_scene::GpuScene;
use push::{Push, PASS_ACCUMULATE};

/// Bake parameters (the command line's, with its defaults).
#[derive(Clone, Debug)]
pub struct BakeSettings {
    /// Bundle directions in all, burn-in included. Typical 256–10 000.
    pub directions: u32,
    /// Bundle resolution R (pixels per side). Pixel size is 2r/R for a scene of bounding
    /// radius r; texels much smaller than a pixel get few fragments per direction.
    pub bundle_res: u32,
    pub seed: u64,
    /// How bundle orientations are drawn (stratified by default).
    pub sampler: directions::Sampler,
    /// W: lookups average over about the last W directions. 1 propagates fastest but is
    /// noisy; larger is smoother but each bounce needs ≈ W directions to arrive.
    pub lookup_window: f32,
    /// Override the burn-in (directions run before output accumulation starts).
    pub burn_in: Option<u32>,
    /// Initial node capacity of the list buffer (fragments per tile); grows on overflow.
    pub initial_node_capacity: Option<u64>,
    /// Ceiling on the node capacity; past it a direction is tiled. Defaults to what the
    /// device allows (maxStorageBufferRange / 16 bytes).
    pub max_node_capacity: Option<u64>,
}

impl Default for BakeSettings {
    fn default() -> Self {
        Self {
            directions: 1024,
            bundle_res: 1024,
            seed: 1,
            sampler: directions::Sampler::Stratified,
            lookup_window: 8.0,
            burn_in: None,
            initial_node_capacity: None,
            max_node_capacity: None,
        }
    }
}

/// Relative bias left in the lookups when accumulation starts.
pub const BURN_IN_TARGET_BIAS: f64 = 0.005;

/// Directions needed before the lookups' missing bounces fall below `BURN_IN_TARGET_BIAS`.
///
/// With lookups averaging over W directions, the error of a closed scene of albedo ρ shrinks
/// by a factor (1 - (1-ρ)/W) per direction (a furnace has exactly this recurrence), so it
/// takes W·ln(1/ε)/(1-ρ) directions to reach ε.
pub fn burn_in_for(max_albedo: f32, window: f32) -> u32 {
    if max_albedo <= 0.0 {
        return 0;
    }
    let rho = (max_albedo as f64).min(0.999_999);
    let per_direction = (1.0 - (1.0 - rho) / window.max(1.0) as f64).max(1e-12);
    (BURN_IN_TARGET_BIAS.ln() / per_direction.ln()).ceil() as u32
}

/// One decision of the bake plan: a pass or effect, whether it runs, and why.
#[derive(Clone, Debug)]
pub struct PlannedPass {
    pub name: &'static str,
    pub runs: bool,
    pub why: String,
}

/// What the scene calls for, decided before any GPU work.
#[derive(Clone, Debug)]
pub struct BakePlan {
    pub passes: Vec<PlannedPass>,
    pub burn_in: u32,
    /// Burn-in the albedo would need, when more than half the directions (then capped).
    pub burn_in_wanted: Option<u32>,
}

impl BakePlan {
    pub fn new(scene: &Scene, settings: &BakeSettings) -> Self {
        let lit = scene.has_emitters() || scene.environment.max_element() > 0.0;
        let max_albedo = scene.max_albedo();
        let mut passes = vec![PlannedPass {
            name: "bundle raster + radiance exchange",
            runs: lit,
            why: if lit {
                "the scene has emitters or an environment".into()
            } else {
                "nothing emits light: every light map is black".into()
            },
        }];
        passes.push(PlannedPass {
            name: "environment lookups",
            runs: lit && scene.environment.max_element() > 0.0,
            why: if scene.environment.max_element() > 0.0 {
                format!(
                    "constant environment radiance {:?}",
                    scene.environment.to_array()
                )
            } else {
                "no environment: lines that leave the scene gather nothing".into()
            },
        });
        let bounces = lit && max_albedo > 0.0;
        passes.push(PlannedPass {
            name: "multiple bounces (iterative lookup update)",
            runs: bounces,
            why: if bounces {
                format!("largest albedo {max_albedo:.3}")
            } else {
                "all albedos are zero: direct light only, no burn-in".into()
            },
        });
        passes.push(PlannedPass {
            name: "tessellation stages",
            runs: false,
            why: "no material asks for tessellation".into(),
        });
        let wanted = if bounces {
            burn_in_for(max_albedo, settings.lookup_window)
        } else {
            0
        };
        let cap = settings.directions / 2;
        let burn_in = settings
            .burn_in
            .unwrap_or(wanted.min(cap))
            .min(settings.directions.saturating_sub(1));
        let burn_in_wanted = (settings.burn_in.is_none() && wanted > cap).then_some(wanted);
        Self {
            passes,
            burn_in,
            burn_in_wanted,
        }
    }

    pub fn runs(&self, name: &str) -> bool {
        self.passes.iter().any(|p| p.name == name && p.runs)
    }
}

/// Figures of one bake.
#[derive(Clone, Debug, Default)]
pub struct BakeStats {
    pub directions: u32,
    pub burn_in: u32,
    /// Fragments rasterized over all directions (each gathers once).
    pub fragments: u64,
    /// Pairs of successive fragments along bundle lines (the "rays" of the paper).
    pub fragment_pairs: u64,
    pub seconds: f64,
    /// Directions redone because a list buffer overflowed.
    pub overflow_retries: u32,
    pub tiles_per_side: u32,
    pub node_capacity: u64,
    /// GPU time from timestamp queries, summed over directions (0 without timestamps).
    pub raster_ns: f64,
    pub exchange_ns: f64,
    pub resolve_ns: f64,
    pub peak_device_bytes: u64,
}

/// One finished light map: RGBA f32, row y = 0 first; RGB = E/π, A = coverage.
#[derive(Clone, Debug)]
pub struct LightmapImage {
    pub width: u32,
    pub height: u32,
    pub rgba: Vec<f32>,
    pub covered_texels: usize,
    /// Covered texels no fragment reached, filled from their neighbours.
    pub filled_texels: usize,
}

impl LightmapImage {
    pub fn texel(&self, x: u32, y: u32) -> [f32; 4] {
        let i = 4 * (y * self.width + x) as usize;
        [
            self.rgba[i],
            self.rgba[i + 1],
            self.rgba[i + 2],
            self.rgba[i + 3],
        ]
    }
}

pub struct BakeOutput {
    pub lightmaps: Vec<LightmapImage>,
    pub plan: BakePlan,
    pub stats: BakeStats,
}

/// Per-pixel list storage for one tile of one direction, grown or tiled on overflow.
struct ListBuffers {
    heads: Buffer,
    nodes: Buffer,
    counters: Buffer,
    status: Buffer,
    capacity: u64,
    limit: u64,
    tiling: Tiling,
}

const NODE_BYTES: u64 = 16;

impl ListBuffers {
    fn new(ctx: &Arc<Context>, settings: &BakeSettings) -> Result<Self> {
        let device_limit = (ctx.info.max_storage_buffer_range / NODE_BYTES)
            .min(ctx.info.device_local_bytes / 4 / NODE_BYTES)
            .max(1);
        let limit = settings
            .max_node_capacity
            .unwrap_or(device_limit)
            .clamp(1, device_limit);
        let r = settings.bundle_res as u64;
        let capacity = settings
            .initial_node_capacity
            .unwrap_or((r * r).max(1 << 16))
            .clamp(1, limit);
        let tiling = Tiling {
            resolution: settings.bundle_res,
            tiles_per_side: 1,
        };
        Ok(Self {
            heads: Self::heads_for(ctx, tiling)?,
            nodes: Buffer::new(
                ctx,
                "list nodes",
                BufferDesc::storage(capacity * NODE_BYTES),
            )?,
            counters: Buffer::new(
                ctx,
                "list counters",
                BufferDesc::readback(4 * shared::MAX_TILES as u64),
            )?,
            status: Buffer::new(ctx, "bake status", BufferDesc::readback(16))?,
            capacity,
            limit,
            tiling,
        })
    }

    fn heads_for(ctx: &Arc<Context>, tiling: Tiling) -> Result<Buffer> {
        let side = tiling.tile_side() as u64;
        Buffer::new(ctx, "list heads", BufferDesc::storage(side * side * 4))
    }

    fn bind(&self, layout: &BindingLayout) {
        layout.bind(shared::BINDING_HEADS, &self.heads);
        layout.bind(shared::BINDING_NODES, &self.nodes);
        layout.bind(shared::BINDING_COUNTERS, &self.counters);
        layout.bind(shared::BINDING_STATUS, &self.status);
    }

    /// Makes room after a tile needed `needed` nodes: a bigger node buffer while the limit
    /// allows, else twice as many tiles per side.
    fn grow(&mut self, ctx: &Arc<Context>, needed: u64) -> Result<()> {
        if needed <= self.limit {
            let capacity = (needed + needed / 4)
                .next_power_of_two()
                .min(self.limit)
                .max(needed);
            self.nodes = Buffer::new(
                ctx,
                "list nodes",
                BufferDesc::storage(capacity * NODE_BYTES),
            )
            .with_context(|| format!("growing the list buffer to {capacity} nodes"))?;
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
            self.nodes = Buffer::new(
                ctx,
                "list nodes",
                BufferDesc::storage(self.limit * NODE_BYTES),
            )?;
            self.capacity = self.limit;
        }
        Ok(())
    }
}

/// Per-texel state of the bake (see `glsl/include/bindings.glsl` for the layouts).
struct TexelBuffers {
    estimate: Buffer,
    direction_lo: Buffer,
    direction_hi: Buffer,
    accum_sum: Buffer,
    accum_compensation: Buffer,
}

impl TexelBuffers {
    fn new(ctx: &Arc<Context>, texels: u32) -> Result<Self> {
        let storage = |name: &str| Buffer::new(ctx, name, BufferDesc::storage(texels as u64 * 16));
        Ok(Self {
            estimate: storage("irradiance estimate")?,
            direction_lo: storage("direction sums (low words)")?,
            direction_hi: storage("direction sums (high words)")?,
            accum_sum: storage("accumulated sums")?,
            accum_compensation: storage("accumulated sums (compensation)")?,
        })
    }

    fn bind(&self, layout: &BindingLayout) {
        layout.bind(shared::BINDING_ESTIMATE, &self.estimate);
        layout.bind(shared::BINDING_DIRECTION_LO, &self.direction_lo);
        layout.bind(shared::BINDING_DIRECTION_HI, &self.direction_hi);
        layout.bind(shared::BINDING_ACCUM_SUM, &self.accum_sum);
        layout.bind(shared::BINDING_ACCUM_COMPENSATION, &self.accum_compensation);
    }
}

/// Fixed-point fraction bits for the per-direction sums: as many as keep the largest
/// possible sum (every pixel of the window on one texel, at the largest radiance any
/// lookup can return) below 2^63.
fn fixed_point_bits(scene: &Scene, resolution: u32) -> u32 {
    let rho = scene.max_albedo().min(0.999) as f64;
    let max_radiance = (scene.max_emitted_radiance() as f64 / (1.0 - rho)).max(1e-30);
    let max_fragments = (resolution as f64).powi(2);
    let bits = 63.0 - (max_radiance * max_fragments).log2().ceil();
    bits.clamp(0.0, 40.0) as u32
}

/// Bakes every light map of `scene`. `progress(done, total)` is called after each direction.
pub fn bake(
    ctx: &Arc<Context>,
    scene: &Scene,
    settings: &BakeSettings,
    progress: &mut dyn FnMut(u32, u32),
) -> Result<BakeOutput> {
    if settings.directions == 0 {
        bail!("--directions must be at least 1");
    }
    if settings.bundle_res < 16 {
        bail!(
            "--bundle-res must be at least 16, got {}",
            settings.bundle_res
        );
    }
    let max_res = ctx
        .info
        .max_viewport_size
        .min(ctx.info.max_framebuffer_size);
    if settings.bundle_res > max_res {
        bail!(
            "--bundle-res {} exceeds this device's largest viewport ({max_res})",
            settings.bundle_res
        );
    }
    if !(settings.lookup_window >= 1.0 && settings.lookup_window.is_finite()) {
        bail!(
            "--lookup-window must be at least 1, got {}",
            settings.lookup_window
        );
    }

    let started = Instant::now();
    let plan = BakePlan::new(scene, settings);
    let coverage = lightmap::coverage(scene)?;
    let mut stats = BakeStats {
        directions: settings.directions,
        burn_in: plan.burn_in,
        tiles_per_side: 1,
        ..Default::default()
    };

    let texels = if plan.runs("bundle raster + radiance exchange") {
        let result = run_directions(ctx, scene, settings, &plan, &mut stats, progress);
        if result.is_err() {
            ctx.wait_idle();
        }
        result?
    } else {
        progress(settings.directions, settings.directions);
        vec![[0.0f64; 4]; scene.texel_count()]
    };

    let mut lightmaps = Vec::with_capacity(scene.lightmaps.len());
    let mut offset = 0usize;
    for (lm, mask) in scene.lightmaps.iter().zip(&coverage) {
        let n = lm.texel_count();
        lightmaps.push(post::finish(
            lm.width,
            lm.height,
            &texels[offset..offset + n],
            mask,
        ));
        offset += n;
    }
    stats.seconds = started.elapsed().as_secs_f64();
    stats.peak_device_bytes = ctx.peak_allocated_bytes() as u64;
    Ok(BakeOutput {
        lightmaps,
        plan,
        stats,
    })
}

/// The direction loop. Returns, per texel, the accumulated (Σ radiance, Σ count).
fn run_directions(
    ctx: &Arc<Context>,
    scene: &Scene,
    settings: &BakeSettings,
    plan: &BakePlan,
    stats: &mut BakeStats,
    progress: &mut dyn FnMut(u32, u32),
) -> Result<Vec<[f64; 4]>> {
    let gpu_scene = GpuScene::upload(ctx, scene)?;
    let layout = BindingLayout::new(ctx, shared::BINDING_COUNT)?;
    let texel_buffers = TexelBuffers::new(ctx, gpu_scene.texel_count)?;
    let mut lists = ListBuffers::new(ctx, settings)?;
    layout.bind(shared::BINDING_MATERIALS, &gpu_scene.materials);
    texel_buffers.bind(&layout);
    lists.bind(&layout);

    let raster = bundle::raster_pipeline(ctx, &layout, [settings.bundle_res; 2])?;
    let passes = ExchangePasses::new(ctx, &layout)?;
    let mut commands = Commands::new(ctx, "bake")?;
    let timestamps = TimestampPool::new(ctx, 2 * shared::MAX_TILES + 2)?;

    // Clear the per-texel state once.
    commands.begin()?;
    for b in [
        &texel_buffers.estimate,
        &texel_buffers.accum_sum,
        &texel_buffers.accum_compensation,
    ] {
        commands.fill(b, 0);
    }
    commands.submit_and_wait()?;

    let center = scene.bounds.center();
    let radius = scene.bounds.radius();
    if !(radius > 0.0 && radius.is_finite()) {
        bail!("the scene's geometry has no extent (all vertices coincide)");
    }
    let decay = 1.0 - 1.0 / settings.lookup_window;
    let base_push = Push {
        pass_info: [
            gpu_scene.texel_count,
            0,
            fixed_point_bits(scene, settings.bundle_res),
            0,
        ],
        environment: [
            scene.environment.x,
            scene.environment.y,
            scene.environment.z,
            decay,
        ],
        ..Default::default()
    };

    for index in 0..settings.directions {
        let direction = directions::direction_with(settings.sampler, settings.seed, index as u64);
        let window = Window::new(&direction, center, radius, settings.bundle_res);
        let accumulate = index >= plan.burn_in;
        loop {
            let tiling = lists.tiling;
            let mut push = base_push;
            window.apply(&mut push);
            if accumulate {
                push.pass_info[1] |= PASS_ACCUMULATE;
            }

            commands.begin()?;
            commands.fill(&texel_buffers.direction_lo, 0);
            commands.fill(&texel_buffers.direction_hi, 0);
            commands.fill(&lists.status, 0);
            commands.fill(&lists.counters, 0);
            if let Some(ts) = &timestamps {
                commands.reset_timestamps(ts);
                commands.timestamp(ts, 0);
            }
            commands.transfer_to_shaders();
            let mut tiles_used = 0;
            for tile in 0..tiling.tile_count() {
                let (origin, size) = tiling.tile(tile);
                if size[0] == 0 || size[1] == 0 {
                    continue;
                }
                tiles_used = tile + 1;
                push.tile = [size[0], size[1], tile, lists.capacity as u32];
                push.pass_info[3] = origin[0] | (origin[1] << 16);
                commands.fill_range(
                    &lists.heads,
                    size[0] as u64 * size[1] as u64 * 4,
                    shared::LIST_END,
                );
                commands.transfer_to_shaders();
                commands.begin_raster(&raster, &layout, origin, size);
                commands.bind_geometry(&gpu_scene.vertices, &gpu_scene.indices);
                for draw in &gpu_scene.draws {
                    push.draw = [
                        draw.lightmap_first_texel,
                        draw.lightmap_width,
                        draw.lightmap_height,
                        draw.material,
                    ];
                    commands.draw_indexed(
                        &layout,
                        push.bytes(),
                        draw.first_index,
                        draw.index_count,
                    );
                }
                commands.end_raster();
                if let Some(ts) = &timestamps {
                    commands.timestamp(ts, 1 + 2 * tile);
                }
                commands.raster_to_compute();
                commands.dispatch(
                    &passes.exchange,
                    &layout,
                    push.bytes(),
                    groups_for(size[0] * size[1]),
                );
                if let Some(ts) = &timestamps {
                    commands.timestamp(ts, 2 + 2 * tile);
                }
                commands.compute_to_next_raster();
            }
            commands.compute_to_compute();
            commands.dispatch(
                &passes.resolve,
                &layout,
                push.bytes(),
                groups_for(gpu_scene.texel_count),
            );
            let last_timestamp = 1 + 2 * tiling.tile_count();
            if let Some(ts) = &timestamps {
                commands.timestamp(ts, last_timestamp);
            }
            commands.submit_and_wait()?;

            let counters: Vec<u32> = lists.counters.read()?;
            let status: Vec<u32> = lists.status.read()?;
            let counts = &counters[..tiles_used as usize];
            let needed = counts.iter().copied().max().unwrap_or(0) as u64;
            if status[0] != 0 || needed > lists.capacity {
                stats.overflow_retries += 1;
                lists.grow(ctx, needed)?;
                lists.bind(&layout);
                continue;
            }
            stats.fragments += counts.iter().map(|&c| c as u64).sum::<u64>();
            stats.fragment_pairs += status[1] as u64;
            if let Some(ts) = &timestamps {
                let t = ts.read_ns(last_timestamp + 1)?;
                for tile in 0..tiles_used {
                    let (_, size) = tiling.tile(tile);
                    if size[0] == 0 || size[1] == 0 {
                        continue;
                    }
                    let before = if tile == 0 {
                        t[0]
                    } else {
                        t[2 * tile as usize]
                    };
                    stats.raster_ns += (t[1 + 2 * tile as usize] - before).max(0.0);
                    stats.exchange_ns +=
                        (t[2 + 2 * tile as usize] - t[1 + 2 * tile as usize]).max(0.0);
                }
                stats.resolve_ns +=
                    (t[last_timestamp as usize] - t[2 * tiles_used as usize]).max(0.0);
            }
            break;
        }
        progress(index + 1, settings.directions);
    }
    stats.tiles_per_side = lists.tiling.tiles_per_side;
    stats.node_capacity = lists.capacity;

    // Read the accumulators back through host-visible copies.
    let bytes = gpu_scene.texel_count as u64 * 16;
    let sum_readback = Buffer::new(
        ctx,
        "accumulated sums readback",
        BufferDesc::readback(bytes),
    )?;
    let comp_readback = Buffer::new(ctx, "compensation readback", BufferDesc::readback(bytes))?;
    commands.begin()?;
    commands.copy(&texel_buffers.accum_sum, &sum_readback, bytes);
    commands.copy(&texel_buffers.accum_compensation, &comp_readback, bytes);
    commands.submit_and_wait()?;
    let sums: Vec<[f32; 4]> = sum_readback.read()?;
    let comps: Vec<[f32; 4]> = comp_readback.read()?;
    Ok(sums
        .iter()
        .zip(&comps)
        .map(|(s, c)| std::array::from_fn(|k| s[k] as f64 - c[k] as f64))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The furnace recurrence the burn-in is derived from: lookups as an EMA of window W over
    /// a uniformly lit closed scene, L_n = Le + ρ·y_{n-1}, y_n = EMA(L).
    fn furnace_lookup_error(albedo: f64, window: f64, directions: u32) -> f64 {
        let exact = 1.0 / (1.0 - albedo);
        let decay = 1.0 - 1.0 / window;
        let (mut sum, mut weight) = (0.0f64, 0.0f64);
        for _ in 0..directions {
            let y = if weight > 0.0 { sum / weight } else { 0.0 };
            let gathered = 1.0 + albedo * y;
            sum = sum * decay + gathered;
            weight = weight * decay + 1.0;
        }
        (exact - sum / weight) / exact
    }

    #[test]
    fn burn_in_brings_the_furnace_lookup_bias_below_target() {
        for albedo in [0.5f32, 0.9, 0.99] {
            for window in [1.0f32, 4.0, 8.0] {
                let k = burn_in_for(albedo, window);
                let err = furnace_lookup_error(albedo as f64, window as f64, k);
                assert!(
                    err > 0.0 && err <= BURN_IN_TARGET_BIAS * 1.5,
                    "albedo {albedo}, window {window}: burn-in {k} leaves {err:.4}"
                );
            }
        }
        assert_eq!(burn_in_for(0.0, 8.0), 0);
    }

    /// The paper's running mean (window = n) is what the EMA replaces: measure its bias.
    #[test]
    fn running_mean_lookups_are_far_more_biased() {
        let (exact, albedo) = (10.0f64, 0.9f64);
        let mut mean = 0.0f64;
        for n in 1..=1024u32 {
            let gathered = 1.0 + albedo * mean;
            mean += (gathered - mean) / n as f64;
        }
        let paper_bias = (exact - mean) / exact;
        let ema_bias = furnace_lookup_error(albedo, 8.0, 1024);
        assert!(paper_bias > 0.4, "running mean bias {paper_bias}");
        assert!(ema_bias < 1e-3, "EMA bias {ema_bias}");
    }
}
