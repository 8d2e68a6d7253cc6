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
//! 0.5 % (`burn_in_for`). After that the window grows with the accumulated directions
//! (`lookup_window_at`), which takes the short window's noise out of the lookups. The output
//! itself is the plain mean over the accumulated directions.

pub mod bundle;
pub mod direct;
pub mod directions;
pub mod env_sampling;
mod exchange;
mod gpu_scene;
pub use gpu_scene::GpuScene;
pub mod lights;
pub mod post;
mod push;
pub use push::SurfacePush;
pub mod surface;
pub mod windows;

use std::sync::Arc;
use std::time::Instant;

use anyhow::{bail, Context as _, Result};

use crate::scene::lightmap::{self, TexelGbuffer};
use crate::scene::tessellation;
use crate::scene::Scene;
use crate::vk::shaders::shared;
use crate::vk::{BindingLayout, Buffer, BufferDesc, Commands, Context, TimestampPool};
use bundle::{Tiling, Window};
use direct::{DirectPass, DirectStats, ShadowBias};
use env_sampling::LineDistribution;
use exchange::{groups_for, ExchangePasses};
use push::{Push, PASS_ACCUMULATE, PASS_ENVIRONMENT_MAP, PASS_ODD_HALF};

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
    /// Light emissive surfaces by light sampling (the direct pass) instead of by bundles.
    pub direct_light: bool,
    /// Points sampled on the emitters by the direct pass.
    pub light_samples: u32,
    /// Shadow-map resolution per cube face; by default tied to the light maps' texel size.
    pub shadow_res: Option<u32>,
    pub shadow_bias: ShadowBias,
    /// Draw bundle directions by the environment map (paper eq. 2) when there is one.
    pub env_importance: bool,
    /// The offset Lo of p(ω) ∝ Le(ω) + Le(−ω) + 2 Lo; default: the map's mean luminance.
    pub env_offset: Option<f32>,
    /// Give instances whose texels are much finer than the scene window's pixels focus
    /// windows of their own (see [`windows`]).
    pub focus_windows: bool,
    /// Highest tessellation level (the device's maxTessellationGenerationLevel, at most 64;
    /// `bake` lowers it to the device's limit).
    pub tessellation_cap: u32,
    /// Stop once the self-estimated relative RMSE of the bundles' part is below this.
    pub target_error: Option<f64>,
    /// Stop the direction loop once the bake has run this many seconds.
    pub time_budget: Option<f64>,
    /// Texels whose accumulated per-direction samples are also read back each direction and
    /// summed in f64 on the host ([`BakeStats::traced`]): a check of the GPU's accumulation
    /// that costs one small copy per direction.
    pub trace_texels: Vec<u32>,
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
            direct_light: true,
            light_samples: 256,
            shadow_res: None,
            shadow_bias: ShadowBias::default(),
            env_importance: true,
            env_offset: None,
            focus_windows: true,
            tessellation_cap: 64,
            target_error: None,
            time_budget: None,
            trace_texels: Vec::new(),
        }
    }
}

/// Shadow-map resolution when none is asked for: a cube-face pixel at the scene's radius
/// as wide as the median light-map texel, in [64, 2048].
pub fn default_shadow_res(scene: &Scene, gbuffer: &TexelGbuffer) -> u32 {
    let texel = gbuffer.median_texel_size();
    if texel.is_nan() || texel <= 0.0 {
        return 256;
    }
    let wanted = 2.0 * scene.bounds.radius() / texel;
    (wanted.clamp(64.0, 2048.0) as u32)
        .next_power_of_two()
        .min(2048)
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
    /// Per material: whether the direct pass samples its emission (else bundles carry it).
    pub sampled_materials: Vec<bool>,
    /// The windows every direction rasterizes: the scene window, then focus windows.
    pub windows: Vec<windows::WindowPlan>,
}

/// Names of the bake plan's entries (what tests and the manifest refer to).
pub mod pass {
    pub const DIRECT_EMITTERS: &str = "direct light from emitters (light sampling)";
    pub const PUNCTUAL: &str = "punctual lights (shadow maps)";
    pub const BUNDLES: &str = "bundle raster + radiance exchange";
    pub const ENVIRONMENT: &str = "environment lookups";
    pub const ENV_IMPORTANCE: &str = "environment importance sampling of directions";
    pub const BOUNCES: &str = "multiple bounces (iterative lookup update)";
    pub const TESSELLATION: &str = "tessellation stages";
    pub const FOCUS_WINDOWS: &str = "focus windows (bundle pixels follow the texel size)";
}

impl BakePlan {
    pub fn new(scene: &Scene, settings: &BakeSettings) -> Self {
        let environment = scene.has_environment();
        let max_albedo = scene.max_albedo();
        let fractions = lights::emitter_area_fractions(scene);
        let sampled_materials = lights::sampled_materials(scene, settings.direct_light);
        let used = |m: usize| scene.instances.iter().any(|i| i.material == m);
        let names = |sampled: bool| -> Vec<String> {
            (0..scene.materials.len())
                .filter(|&m| fractions[m] > 0.0 && sampled_materials[m] == sampled && used(m))
                .map(|m| {
                    format!(
                        "'{}' ({:.1} % of the area)",
                        scene.materials[m].name,
                        100.0 * fractions[m]
                    )
                })
                .collect()
        };
        let (sampled_names, large_names) = (names(true), names(false));
        let direct = !sampled_names.is_empty();
        let bundle_emitters = !large_names.is_empty();
        let mut passes = vec![PlannedPass {
            name: pass::DIRECT_EMITTERS,
            runs: direct,
            why: if direct {
                format!(
                    "{} light samples with shadow maps on {}",
                    settings.light_samples,
                    sampled_names.join(", ")
                )
            } else if bundle_emitters && !settings.direct_light {
                "turned off (--direct off): bundles carry the emitters' light".into()
            } else if bundle_emitters {
                format!(
                    "every emitter is large ({}; over {:.0} %): bundles find it",
                    large_names.join(", "),
                    100.0 * lights::LARGE_EMITTER_AREA_FRACTION
                )
            } else {
                "no emissive surfaces".into()
            },
        }];
        let punctual = scene.has_lights();
        passes.push(PlannedPass {
            name: pass::PUNCTUAL,
            runs: punctual,
            why: if punctual {
                format!("{} KHR_lights_punctual light(s)", scene.lights.len())
            } else {
                "no KHR_lights_punctual lights".into()
            },
        });
        // Bundles carry whatever light sampling does not: the environment, emitters when
        // the direct pass is off, and every reflection.
        let sampled = direct || punctual;
        let bundles = environment || bundle_emitters || (sampled && max_albedo > 0.0);
        passes.push(PlannedPass {
            name: pass::BUNDLES,
            runs: bundles,
            why: if environment {
                "the scene has an environment".into()
            } else if bundle_emitters {
                format!("emitters carried by bundles: {}", large_names.join(", "))
            } else if bundles {
                format!("indirect light: largest albedo {max_albedo:.3}")
            } else if sampled {
                "all albedos are zero and there is no environment: direct light is all there is"
                    .into()
            } else {
                "nothing emits light: every light map is black".into()
            },
        });
        passes.push(PlannedPass {
            name: pass::ENVIRONMENT,
            runs: bundles && environment,
            why: match &scene.environment_map {
                Some(map) if environment => format!(
                    "environment map '{}' ({}x{})",
                    map.source.display(),
                    map.width,
                    map.height
                ),
                _ if environment => format!(
                    "constant environment radiance {:?}",
                    scene.environment.to_array()
                ),
                _ => "no environment: lines that leave the scene gather nothing".into(),
            },
        });
        let varying_map = scene.environment_map.as_ref().is_some_and(|m| {
            let first = m.texels[0];
            m.texels.iter().any(|&t| t != first)
        });
        let importance = bundles && varying_map && settings.env_importance;
        passes.push(PlannedPass {
            name: pass::ENV_IMPORTANCE,
            runs: importance,
            why: if importance {
                "the environment map is not constant: directions follow Le(w) + Le(-w) + 2 Lo"
                    .into()
            } else if varying_map && bundles {
                "turned off (--env-importance off): uniform directions".into()
            } else {
                "no varying environment map: uniform stratified directions".into()
            },
        });
        let bounces = bundles && max_albedo > 0.0;
        passes.push(PlannedPass {
            name: pass::BOUNCES,
            runs: bounces,
            why: if bounces {
                format!("largest albedo {max_albedo:.3}")
            } else if max_albedo > 0.0 {
                "no bundles run".into()
            } else {
                "all albedos are zero: no reflected light, no burn-in".into()
            },
        });
        passes.push(tessellation_plan(scene, bundles, settings.tessellation_cap));
        let windows = match bundles {
            true if settings.focus_windows => windows::plan(scene, settings.bundle_res),
            true => vec![windows::WindowPlan::scene(scene)],
            false => Vec::new(),
        };
        passes.push(focus_plan(scene, &windows, settings.bundle_res));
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
            sampled_materials,
            windows,
        }
    }

    pub fn runs(&self, name: &str) -> bool {
        self.passes.iter().any(|p| p.name == name && p.runs)
    }

    /// Names of the passes that run, in order.
    pub fn running(&self) -> Vec<&'static str> {
        self.passes
            .iter()
            .filter(|p| p.runs)
            .map(|p| p.name)
            .collect()
    }
}

/// Whether any instance needs a finer bundle than the scene window gives, and which.
fn focus_plan(scene: &Scene, windows: &[windows::WindowPlan], resolution: u32) -> PlannedPass {
    let pixel = |w: &windows::WindowPlan| 2.0 * w.radius / resolution as f32;
    let Some((scene_window, focus)) = windows.split_first().filter(|(_, f)| !f.is_empty()) else {
        return PlannedPass {
            name: pass::FOCUS_WINDOWS,
            runs: false,
            why: match windows.first() {
                Some(w) => format!(
                    "the scene window's {:.3}-unit pixels are fine enough for every light map",
                    pixel(w)
                ),
                None => "no bundles run".into(),
            },
        };
    };
    let described: Vec<String> = focus
        .iter()
        .map(|w| {
            let nodes: Vec<&str> = (0..scene.instances.len())
                .filter(|&i| w.serves[i])
                .map(|i| scene.instances[i].node.as_str())
                .collect();
            let finest = (0..scene.instances.len())
                .filter(|&i| w.serves[i])
                .filter_map(|i| windows::texel_size(scene, i))
                .fold(f32::INFINITY, f32::min);
            format!(
                "'{}' (texels {finest:.3}, pixels {:.3})",
                nodes.join("', '"),
                pixel(w)
            )
        })
        .collect();
    PlannedPass {
        name: pass::FOCUS_WINDOWS,
        runs: true,
        why: format!(
            "{} window(s) for light maps finer than the scene window's {:.3}-unit pixels: {}",
            focus.len(),
            pixel(scene_window),
            described.join("; ")
        ),
    }
}

/// Which meshes go through the tessellation stages, and what they become.
fn tessellation_plan(scene: &Scene, bundles: bool, cap: u32) -> PlannedPass {
    let mut lines = Vec::new();
    let mut capped_edges = 0u64;
    for (instance, t) in scene.tessellated_instances() {
        let (triangles, capped) = tessellation::tessellated_counts(instance, t, cap);
        capped_edges += capped;
        lines.push(format!(
            "mesh '{}' (node '{}'): {:?}, {} -> {} triangles{}",
            instance.mesh,
            instance.node,
            t.mode,
            instance.indices.len() / 3,
            triangles,
            if capped > 0 {
                format!(", {capped} edges capped at level {cap}")
            } else {
                String::new()
            }
        ));
    }
    let why = if lines.is_empty() {
        "no material asks for tessellation".to_string()
    } else if !bundles {
        format!("no bundles run; would tessellate {}", lines.join("; "))
    } else {
        let mut why = lines.join("; ");
        if capped_edges > 0 {
            why.push_str(&format!(
                "; WARNING: {capped_edges} edges need a level above this device's limit {cap}, so those surfaces are coarser than their edge_length asks (the runtime has the same limit only if its device does)"
            ));
        }
        why
    };
    PlannedPass {
        name: pass::TESSELLATION,
        runs: bundles && !lines.is_empty(),
        why,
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
    /// Wall time of the direct pass (shadow maps and per-texel light sampling).
    pub direct_seconds: f64,
    /// Wall time of the bundle direction loop.
    pub bundle_seconds: f64,
    /// What ended the direction loop: "direction count", "target error" or "time budget".
    pub stopped_by: &'static str,
    /// Self-estimated relative RMSE of the light maps' bundle part (from two half-bakes),
    /// when at least two directions were accumulated.
    pub estimated_rel_rmse: Option<f64>,
    pub direct: DirectStats,
    pub peak_device_bytes: u64,
    /// Per traced texel ([`BakeSettings::trace_texels`]): its accumulated (radiance sum,
    /// count) as the GPU summed them, and as the host summed the same samples in f64.
    pub traced: Vec<TracedTexel>,
}

#[derive(Clone, Debug, Default)]
pub struct TracedTexel {
    pub texel: u32,
    pub gpu: [f64; 4],
    pub host: [f64; 4],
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
    /// Room for `windows` windows of up to `MAX_TILES` tiles each (one counter per tile).
    fn new(ctx: &Arc<Context>, settings: &BakeSettings, windows: usize) -> Result<Self> {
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
                BufferDesc::readback(4 * shared::MAX_TILES as u64 * windows.max(1) as u64),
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
    accum_half: Buffer,
    direct: Buffer,
    position: Buffer,
    normal: Buffer,
}

impl TexelBuffers {
    fn new(ctx: &Arc<Context>, texels: u32, gbuffer: &TexelGbuffer) -> Result<Self> {
        let storage = |name: &str| Buffer::new(ctx, name, BufferDesc::storage(texels as u64 * 16));
        let upload = |name: &str, data: &[[f32; 4]]| {
            Buffer::with_data(ctx, name, ash::vk::BufferUsageFlags::STORAGE_BUFFER, data)
        };
        Ok(Self {
            estimate: storage("irradiance estimate")?,
            direction_lo: storage("direction sums (low words)")?,
            direction_hi: storage("direction sums (high words)")?,
            accum_sum: storage("accumulated sums")?,
            accum_compensation: storage("accumulated sums (compensation)")?,
            accum_half: storage("accumulated sums (odd half)")?,
            direct: storage("direct light")?,
            position: upload("texel positions", &gbuffer.positions)?,
            normal: upload("texel normals", &gbuffer.normals)?,
        })
    }

    fn bind(&self, layout: &BindingLayout) {
        layout.bind(shared::BINDING_ESTIMATE, &self.estimate);
        layout.bind(shared::BINDING_DIRECTION_LO, &self.direction_lo);
        layout.bind(shared::BINDING_DIRECTION_HI, &self.direction_hi);
        layout.bind(shared::BINDING_ACCUM_SUM, &self.accum_sum);
        layout.bind(shared::BINDING_ACCUM_COMPENSATION, &self.accum_compensation);
        layout.bind(shared::BINDING_ACCUM_HALF, &self.accum_half);
        layout.bind(shared::BINDING_DIRECT, &self.direct);
        layout.bind(shared::BINDING_TEXEL_POSITION, &self.position);
        layout.bind(shared::BINDING_TEXEL_NORMAL, &self.normal);
    }
}

/// Fixed-point fraction bits for the per-direction sums: as many as keep the largest
/// possible sum (every pixel of the window on one texel, at the largest radiance any
/// lookup can return) below 2^63. `max_source` bounds what a lookup can see before
/// reflection multiplies it: emission (when bundles carry it), the environment, and
/// albedo × the largest direct E/π.
fn fixed_point_bits(max_source: f64, max_albedo: f32, resolution: u32) -> u32 {
    let rho = max_albedo.min(0.999) as f64;
    let max_radiance = (max_source / (1.0 - rho)).max(1e-30);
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
    validate(ctx, settings)?;
    let settings = &BakeSettings {
        tessellation_cap: settings.tessellation_cap.min(surface::level_cap(ctx)),
        ..settings.clone()
    };
    let started = Instant::now();
    let plan = BakePlan::new(scene, settings);
    let coverage = lightmap::coverage(scene)?;
    let gbuffer = lightmap::texel_gbuffer(&surface_scene(scene, settings.tessellation_cap));
    let mut stats = BakeStats {
        directions: settings.directions,
        burn_in: plan.burn_in,
        tiles_per_side: 1,
        stopped_by: "direction count",
        ..Default::default()
    };

    let results = if plan.runs(pass::DIRECT_EMITTERS)
        || plan.runs(pass::PUNCTUAL)
        || plan.runs(pass::BUNDLES)
    {
        let result = run_gpu(ctx, scene, &gbuffer, settings, &plan, &mut stats, progress);
        if result.is_err() {
            ctx.wait_idle();
        }
        result?
    } else {
        GpuResults::default()
    };
    progress(settings.directions, settings.directions);

    let mut lightmaps = Vec::with_capacity(scene.lightmaps.len());
    let mut offset = 0usize;
    for (lm, mask) in scene.lightmaps.iter().zip(&coverage) {
        let n = lm.texel_count();
        let range = offset..offset + n;
        lightmaps.push(post::finish(
            lm.width,
            lm.height,
            post::TexelResults {
                bundles: results.bundles.as_ref().map(|b| &b[range.clone()]),
                direct: results.direct.as_ref().map(|d| &d[range.clone()]),
            },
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

/// Triangles the CPU refinement of one tessellated instance may produce for the G-buffer.
const GBUFFER_TRIANGLE_BUDGET: f64 = 4e6;

/// The scene as per-texel passes (the texel G-buffer, hence direct light) see it: tessellated
/// instances refined on the CPU with the shared formulas, uniformly at the largest level
/// their edges get, so texels sit on the displaced surface the bundles rasterize.
fn surface_scene(scene: &Scene, cap: u32) -> std::borrow::Cow<'_, Scene> {
    if scene.tessellated_instances().next().is_none() {
        return std::borrow::Cow::Borrowed(scene);
    }
    let mut refined = scene.clone();
    for instance in &mut refined.instances {
        let Some(t) = scene.materials[instance.material].tessellation else {
            continue;
        };
        let level = instance
            .indices
            .chunks_exact(3)
            .flat_map(|tri| {
                let p = [tri[0], tri[1], tri[2]].map(|i| instance.positions[i as usize]);
                [
                    t.wanted_level(p[0], p[1]),
                    t.wanted_level(p[1], p[2]),
                    t.wanted_level(p[2], p[0]),
                ]
            })
            .fold(1.0f32, f32::max)
            .min(cap as f32);
        // Keep the CPU copy to a few million triangles; texels then sample a coarser (but
        // still displaced) version of very dense surfaces.
        let budget = (GBUFFER_TRIANGLE_BUDGET / (instance.indices.len() / 3).max(1) as f64).sqrt();
        let level = level.min(budget.max(1.0) as f32) as u32;
        *instance = tessellation::tessellate_on_cpu(instance, &t, &scene.height_maps, level.max(1));
    }
    std::borrow::Cow::Owned(refined)
}

/// Checks `settings` against the device before any work; errors name the command-line option.
pub fn validate(ctx: &Context, settings: &BakeSettings) -> Result<()> {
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
    if let Some(r) = settings.shadow_res {
        if !(16..=max_res).contains(&r) {
            bail!("--shadow-res must be in 16..={max_res}, got {r}");
        }
    }
    if let Some(offset) = settings.env_offset {
        if !(offset.is_finite() && offset >= 0.0) {
            bail!("--env-offset must be finite and non-negative, got {offset}");
        }
    }
    if let Some(e) = settings.target_error {
        if !(e > 0.0 && e.is_finite()) {
            bail!("--target-error must be a positive fraction (e.g. 0.02 for 2 %), got {e}");
        }
    }
    if let Some(t) = settings.time_budget {
        if !(t > 0.0 && t.is_finite()) {
            bail!("--time-budget must be a positive number of seconds, got {t}");
        }
    }
    if settings.light_samples == 0 {
        bail!("--light-samples must be at least 1");
    }
    if !(settings.lookup_window >= 1.0 && settings.lookup_window.is_finite()) {
        bail!(
            "--lookup-window must be at least 1, got {}",
            settings.lookup_window
        );
    }
    Ok(())
}

/// Per-texel results read back from the GPU, over all light maps in order.
#[derive(Default)]
struct GpuResults {
    /// Accumulated (Σ radiance, Σ count) when bundles ran.
    bundles: Option<Vec<[f64; 4]>>,
    /// Direct E/π when the direct pass ran.
    direct: Option<Vec<[f32; 4]>>,
}

/// What every GPU pass of a bake shares: the scene, the binding set and per-texel state.
struct GpuBake {
    scene: GpuScene,
    layout: BindingLayout,
    texels: TexelBuffers,
    commands: Commands,
    /// Per texel: covered by the light maps' charts (the G-buffer's coverage).
    covered: Vec<bool>,
}

fn run_gpu(
    ctx: &Arc<Context>,
    scene: &Scene,
    gbuffer: &TexelGbuffer,
    settings: &BakeSettings,
    plan: &BakePlan,
    stats: &mut BakeStats,
    progress: &mut dyn FnMut(u32, u32),
) -> Result<GpuResults> {
    let gpu_scene = GpuScene::upload(ctx, scene, &plan.sampled_materials)?;
    let layout = BindingLayout::new(ctx, shared::BINDING_COUNT)?;
    let texels = TexelBuffers::new(ctx, gpu_scene.texel_count, gbuffer)?;
    layout.bind(shared::BINDING_MATERIALS, &gpu_scene.materials);
    layout.bind(shared::BINDING_ENVIRONMENT, &gpu_scene.environment);
    layout.bind(shared::BINDING_HEIGHT_MAPS, &gpu_scene.height_maps);
    texels.bind(&layout);
    let mut gpu = GpuBake {
        scene: gpu_scene,
        layout,
        texels,
        commands: Commands::new(ctx, "bake")?,
        covered: (0..gbuffer.normals.len())
            .map(|i| gbuffer.is_covered(i))
            .collect(),
    };

    // Clear the per-texel state once.
    gpu.commands.begin()?;
    for b in [
        &gpu.texels.estimate,
        &gpu.texels.accum_sum,
        &gpu.texels.accum_compensation,
        &gpu.texels.accum_half,
        &gpu.texels.direct,
    ] {
        gpu.commands.fill(b, 0);
    }
    gpu.commands.submit_and_wait()?;

    let mut results = GpuResults::default();
    let mut max_direct = 0.0f32;
    if plan.runs(pass::DIRECT_EMITTERS) || plan.runs(pass::PUNCTUAL) {
        let started = Instant::now();
        let resolution = settings
            .shadow_res
            .unwrap_or_else(|| default_shadow_res(scene, gbuffer));
        let mut samples = Vec::new();
        if plan.runs(pass::DIRECT_EMITTERS) {
            samples = lights::emitter_samples(
                scene,
                &plan.sampled_materials,
                settings.light_samples,
                settings.seed,
            );
        }
        if plan.runs(pass::PUNCTUAL) {
            samples.extend(lights::punctual_lights(scene));
        }
        let pass = DirectPass::new(ctx, &gpu.layout, resolution)?;
        stats.direct = pass.run(
            ctx,
            &gpu.layout,
            &mut gpu.commands,
            &gpu.scene,
            &samples,
            settings.shadow_bias,
        )?;
        let direct: Vec<[f32; 4]> = read_back(ctx, &mut gpu.commands, &gpu.texels.direct)?;
        max_direct = direct
            .iter()
            .flat_map(|d| d[..3].iter().copied())
            .fold(0.0, f32::max);
        results.direct = Some(direct);
        stats.direct_seconds = started.elapsed().as_secs_f64();
    }
    if plan.runs(pass::BUNDLES) {
        let carried_emission = scene
            .instances
            .iter()
            .filter(|i| !plan.sampled_materials[i.material])
            .map(|i| scene.materials[i.material].emission.max_element())
            .fold(0.0f32, f32::max);
        let max_source = carried_emission
            .max(scene.max_environment_radiance())
            .max(scene.max_albedo() * max_direct) as f64;
        let bits = fixed_point_bits(max_source, scene.max_albedo(), settings.bundle_res);
        let started = Instant::now();
        results.bundles = Some(run_directions(
            ctx,
            &mut gpu,
            scene,
            settings,
            plan,
            bits,
            results.direct.as_deref(),
            stats,
            progress,
        )?);
        stats.bundle_seconds = started.elapsed().as_secs_f64();
    }
    Ok(results)
}

/// Accumulated directions between self-estimated error checks under `--target-error`.
const ERROR_CHECK_EVERY: u32 = 64;

/// The bake's own estimate of its relative RMSE: the accumulated directions of the two
/// independently randomized replicates (`directions::in_odd_half`) make two half-bakes; per
/// texel, their difference estimates the error of their mean (for independent halves of
/// equal weight, Var(mean) = Var(half)/2 = Var(difference)/4). The RMS over
/// texels that both halves reached, over the mean output (bundles + direct), is the
/// relative RMSE of the bundles' part; the direct pass's own (fixed-sample) error is not in
/// it.
fn estimate_error(
    ctx: &Arc<Context>,
    gpu: &mut GpuBake,
    direct: Option<&[[f32; 4]]>,
) -> Result<Option<f64>> {
    let sums: Vec<[f32; 4]> = read_back(ctx, &mut gpu.commands, &gpu.texels.accum_sum)?;
    let comps: Vec<[f32; 4]> = read_back(ctx, &mut gpu.commands, &gpu.texels.accum_compensation)?;
    let halves: Vec<[f32; 4]> = read_back(ctx, &mut gpu.commands, &gpu.texels.accum_half)?;
    let (mut squares, mut total, mut n) = (0.0f64, 0.0f64, 0usize);
    for i in 0..sums.len() {
        let all: [f64; 4] = std::array::from_fn(|k| sums[i][k] as f64 - comps[i][k] as f64);
        let odd: [f64; 4] = std::array::from_fn(|k| halves[i][k] as f64);
        let even: [f64; 4] = std::array::from_fn(|k| all[k] - odd[k]);
        // Uncovered texels are not in the light maps (post-processing dilates over them),
        // but a fragment on a chart border whose UV rounds across a texel boundary lands
        // in one now and then: a few fragments per bake, whose halves differ wildly.
        if !gpu.covered[i] || odd[3] <= 0.0 || even[3] <= 0.5 {
            continue;
        }
        let d = direct.map_or([0.0; 4], |d| d[i]);
        // Var(mean of all) = Var(difference) · n₁n₂/(n₁+n₂)², with the halves' weights as n.
        let share = odd[3] * even[3] / (all[3] * all[3]);
        for k in 0..3 {
            let difference = even[k] / even[3] - odd[k] / odd[3];
            squares += share * difference * difference;
            total += all[k] / all[3] + d[k] as f64;
            n += 1;
        }
    }
    Ok((n > 0 && total > 0.0).then(|| (squares / n as f64).sqrt() / (total / n as f64)))
}

/// After the burn-in, the lookup window grows by this many directions per accumulated one.
pub const LOOKUP_WINDOW_GROWTH: f32 = 0.125;

/// Lookup window of direction `index`: W through the burn-in, then growing with the
/// accumulated directions. By then every bounce is within 0.5 % of arriving, so a longer
/// memory costs little propagation, and it cuts what a short one adds: each lookup is a
/// ratio of a few directions' sums and counts, noisy and biased (a ratio's mean is not the
/// ratio of means). Cornell box at 256², against the CPU reference: 1.60 % → 1.22 % at 4096
/// directions, 1.98 % → 1.78 % at 1024, unchanged (4.2 %) at 256.
fn lookup_window_at(window: f32, index: u32, burn_in: u32) -> f32 {
    window.max(index.saturating_sub(burn_in) as f32 * LOOKUP_WINDOW_GROWTH)
}

/// The host's f64 sums of the accumulated samples of a few texels
/// ([`BakeSettings::trace_texels`]), from copies of their per-direction fixed-point sums.
struct Trace {
    texels: Vec<u32>,
    readback: Option<Buffer>,
    host: Vec<[f64; 4]>,
}

/// Bytes a traced texel's per-direction sums take in the readback: 4 low then 4 high words.
const TRACE_BYTES: u64 = 32;

impl Trace {
    fn new(ctx: &Arc<Context>, texels: &[u32], texel_count: u32) -> Result<Self> {
        if let Some(bad) = texels.iter().find(|&&t| t >= texel_count) {
            bail!("traced texel {bad} is past the light maps' {texel_count} texels");
        }
        let readback = match texels.len() {
            0 => None,
            n => Some(Buffer::new(
                ctx,
                "traced texels",
                BufferDesc::readback(n as u64 * TRACE_BYTES),
            )?),
        };
        Ok(Self {
            texels: texels.to_vec(),
            readback,
            host: vec![[0.0; 4]; texels.len()],
        })
    }

    /// After the resolve: copies the traced texels' sums of this direction.
    fn record(&self, commands: &Commands, texels: &TexelBuffers) {
        let Some(readback) = &self.readback else {
            return;
        };
        commands.compute_to_transfer();
        for (k, &t) in self.texels.iter().enumerate() {
            let at = k as u64 * TRACE_BYTES;
            let from = t as u64 * 16;
            commands.copy_range(&texels.direction_lo, from, readback, at, 16);
            commands.copy_range(&texels.direction_hi, from, readback, at + 16, 16);
        }
    }

    /// After the submit: adds this direction's samples, as the resolve weighs them.
    fn add(&mut self, fixed_point_bits: u32, weight: f32) -> Result<()> {
        let Some(readback) = &self.readback else {
            return Ok(());
        };
        let words: Vec<u32> = readback.read()?;
        let scale = (-(fixed_point_bits as f64)).exp2();
        for (k, host) in self.host.iter_mut().enumerate() {
            let (lo, hi) = (&words[8 * k..8 * k + 4], &words[8 * k + 4..8 * k + 8]);
            for c in 0..3 {
                let fixed = (u64::from(hi[c]) << 32) + u64::from(lo[c]);
                host[c] += fixed as f64 * scale * f64::from(weight);
            }
            host[3] += f64::from(lo[3]) * f64::from(weight);
        }
        Ok(())
    }
}

/// Copies a device-local buffer into a host-visible one and reads it.
fn read_back<T: bytemuck::Pod>(
    ctx: &Arc<Context>,
    commands: &mut Commands,
    buffer: &Buffer,
) -> Result<Vec<T>> {
    let readback = Buffer::new(
        ctx,
        &format!("{} readback", buffer.name),
        BufferDesc::readback(buffer.size),
    )?;
    commands.begin()?;
    commands.copy(buffer, &readback, buffer.size);
    commands.submit_and_wait()?;
    readback.read()
}

/// The direction loop. Returns, per texel, the accumulated (Σ radiance, Σ count).
#[allow(clippy::too_many_arguments)]
fn run_directions(
    ctx: &Arc<Context>,
    gpu: &mut GpuBake,
    scene: &Scene,
    settings: &BakeSettings,
    plan: &BakePlan,
    fixed_point_bits: u32,
    direct: Option<&[[f32; 4]]>,
    stats: &mut BakeStats,
    progress: &mut dyn FnMut(u32, u32),
) -> Result<Vec<[f64; 4]>> {
    let loop_started = Instant::now();
    // What the bake spent before the loop (the direct pass) counts against the budget.
    let bake_elapsed = stats.direct_seconds;
    let time_left = |elapsed: f64| settings.time_budget.map_or(true, |b| elapsed < b);
    let windows = &plan.windows;
    let mut lists = ListBuffers::new(ctx, settings, windows.len())?;
    lists.bind(&gpu.layout);
    let tessellated = gpu.scene.draws.iter().any(|d| d.tessellation.is_some());
    let raster = bundle::raster_pipelines(ctx, &gpu.layout, [settings.bundle_res; 2], tessellated)?;
    let cap = surface::level_cap(ctx).min(settings.tessellation_cap.max(1));
    let passes = ExchangePasses::new(ctx, &gpu.layout)?;
    let timestamps = TimestampPool::new(ctx, 2 * shared::MAX_TILES * windows.len() as u32 + 2)?;
    let mut trace = Trace::new(ctx, &settings.trace_texels, gpu.scene.texel_count)?;

    let center = scene.bounds.center();
    let radius = scene.bounds.radius();
    if !(radius > 0.0 && radius.is_finite()) {
        bail!("the scene's geometry has no extent (all vertices coincide)");
    }
    let mut flags = 0;
    if scene.environment_map.is_some() {
        flags |= PASS_ENVIRONMENT_MAP;
    }
    let importance = match &scene.environment_map {
        Some(map) if plan.runs(pass::ENV_IMPORTANCE) => {
            let offset = settings
                .env_offset
                .unwrap_or_else(|| LineDistribution::default_offset(map));
            Some(LineDistribution::new(map, offset))
        }
        _ => None,
    };
    let base_push = Push {
        pass_info: [gpu.scene.texel_count, flags, fixed_point_bits, 0],
        // w: the lookups' decay, set per direction (`lookup_window_at`).
        environment: [
            scene.environment.x,
            scene.environment.y,
            scene.environment.z,
            0.0,
        ],
        ..Default::default()
    };

    for index in 0..settings.directions {
        let mut direction =
            directions::direction_with(settings.sampler, settings.seed, index as u64);
        let weight = match &importance {
            Some(distribution) => {
                let u = directions::stratified_point(settings.seed, index as u64);
                let (forward, _) = distribution.sample(u);
                direction.forward = forward;
                distribution.weight(forward) as f32
            }
            None => 1.0,
        };
        let window_list: Vec<(Window, &[bool])> = windows
            .iter()
            .map(|w| {
                let window = Window::focused(
                    &direction,
                    (center, radius),
                    (w.center, w.radius),
                    settings.bundle_res,
                );
                (window, w.serves.as_slice())
            })
            .collect();
        let accumulate = index >= plan.burn_in;
        let decay = 1.0 - 1.0 / lookup_window_at(settings.lookup_window, index, plan.burn_in);
        loop {
            let tiling = lists.tiling;
            let mut push = base_push;
            window_list[0].0.apply(&mut push, weight);
            push.environment[3] = decay;
            if accumulate {
                push.pass_info[1] |= PASS_ACCUMULATE;
                if directions::in_odd_half(index as u64) {
                    push.pass_info[1] |= PASS_ODD_HALF;
                }
            }

            gpu.commands.begin()?;
            gpu.commands.fill(&gpu.texels.direction_lo, 0);
            gpu.commands.fill(&gpu.texels.direction_hi, 0);
            gpu.commands.fill(&lists.status, 0);
            gpu.commands.fill(&lists.counters, 0);
            if let Some(ts) = &timestamps {
                gpu.commands.reset_timestamps(ts);
                gpu.commands.timestamp(ts, 0);
            }
            gpu.commands.transfer_to_shaders();
            // One pass per (window, tile); each has its own counter slot and timestamps.
            let mut used_passes = Vec::new();
            for (w, (window, serves)) in window_list.iter().enumerate() {
                for tile in 0..tiling.tile_count() {
                    let (origin, size) = tiling.tile(tile);
                    if size[0] == 0 || size[1] == 0 {
                        continue;
                    }
                    let slot = w as u32 * tiling.tile_count() + tile;
                    used_passes.push((slot, size));
                    push.tile = [size[0], size[1], slot, lists.capacity as u32];
                    gpu.commands.fill_range(
                        &lists.heads,
                        size[0] as u64 * size[1] as u64 * 4,
                        shared::LIST_END,
                    );
                    gpu.commands.transfer_to_shaders();
                    let mut surface_push = SurfacePush {
                        view_projection: window.view_projection().to_cols_array(),
                        target: [
                            size[0],
                            origin[0] | (origin[1] << 16),
                            slot,
                            lists.capacity as u32,
                        ],
                        ..Default::default()
                    };
                    surface::record_draws(
                        &gpu.commands,
                        &raster,
                        &gpu.layout,
                        &gpu.scene,
                        &mut surface_push,
                        cap,
                        origin,
                        size,
                        Some(serves),
                    );
                    if let Some(ts) = &timestamps {
                        gpu.commands.timestamp(ts, 1 + 2 * slot);
                    }
                    gpu.commands.raster_to_compute();
                    gpu.commands.dispatch(
                        &passes.exchange,
                        &gpu.layout,
                        push.bytes(),
                        groups_for(size[0] * size[1]),
                    );
                    if let Some(ts) = &timestamps {
                        gpu.commands.timestamp(ts, 2 + 2 * slot);
                    }
                    gpu.commands.compute_to_next_raster();
                }
            }
            gpu.commands.compute_to_compute();
            gpu.commands.dispatch(
                &passes.resolve,
                &gpu.layout,
                push.bytes(),
                groups_for(gpu.scene.texel_count),
            );
            if accumulate {
                trace.record(&gpu.commands, &gpu.texels);
            }
            let slots = windows.len() as u32 * tiling.tile_count();
            let last_timestamp = 1 + 2 * slots;
            if let Some(ts) = &timestamps {
                gpu.commands.timestamp(ts, last_timestamp);
            }
            gpu.commands.submit_and_wait()?;

            let counters: Vec<u32> = lists.counters.read()?;
            let status: Vec<u32> = lists.status.read()?;
            let needed = used_passes
                .iter()
                .map(|&(slot, _)| counters[slot as usize] as u64)
                .max()
                .unwrap_or(0);
            if status[0] != 0 || needed > lists.capacity {
                stats.overflow_retries += 1;
                lists.grow(ctx, needed)?;
                lists.bind(&gpu.layout);
                continue;
            }
            stats.fragments += used_passes
                .iter()
                .map(|&(slot, _)| counters[slot as usize] as u64)
                .sum::<u64>();
            stats.fragment_pairs += status[1] as u64;
            if accumulate {
                trace.add(fixed_point_bits, weight)?;
            }
            if let Some(ts) = &timestamps {
                let t = ts.read_ns(last_timestamp + 1)?;
                // Each pass's raster runs from the previous pass's end (the start for the
                // first) to its own mark, then its exchange to the next mark.
                let mut previous_end = t[0];
                for &(slot, _) in &used_passes {
                    let (raster_end, exchange_end) =
                        (t[1 + 2 * slot as usize], t[2 + 2 * slot as usize]);
                    stats.raster_ns += (raster_end - previous_end).max(0.0);
                    stats.exchange_ns += (exchange_end - raster_end).max(0.0);
                    previous_end = exchange_end;
                }
                stats.resolve_ns += (t[last_timestamp as usize] - previous_end).max(0.0);
            }
            break;
        }
        progress(index + 1, settings.directions);
        stats.directions = index + 1;
        let accumulated = (index + 1).saturating_sub(plan.burn_in);
        if index + 1 < settings.directions {
            if !time_left(bake_elapsed + loop_started.elapsed().as_secs_f64()) {
                stats.stopped_by = "time budget";
                break;
            }
            if let Some(target) = settings.target_error {
                if accumulated >= 2 * ERROR_CHECK_EVERY && accumulated % ERROR_CHECK_EVERY == 0 {
                    let estimate = estimate_error(ctx, gpu, direct)?;
                    if estimate.is_some_and(|e| e < target) {
                        stats.stopped_by = "target error";
                        break;
                    }
                }
            }
        }
    }
    stats.burn_in = plan.burn_in.min(stats.directions);
    if stats.directions.saturating_sub(plan.burn_in) >= 2 {
        stats.estimated_rel_rmse = estimate_error(ctx, gpu, direct)?;
    }
    stats.tiles_per_side = lists.tiling.tiles_per_side;
    stats.node_capacity = lists.capacity;

    let sums: Vec<[f32; 4]> = read_back(ctx, &mut gpu.commands, &gpu.texels.accum_sum)?;
    let comps: Vec<[f32; 4]> = read_back(ctx, &mut gpu.commands, &gpu.texels.accum_compensation)?;
    stats.traced = trace
        .texels
        .iter()
        .zip(&trace.host)
        .map(|(&texel, &host)| TracedTexel {
            texel,
            gpu: std::array::from_fn(|k| {
                sums[texel as usize][k] as f64 - comps[texel as usize][k] as f64
            }),
            host,
        })
        .collect();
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
