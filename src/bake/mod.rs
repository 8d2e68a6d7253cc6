//! The bake, as the method reads (Tokuyoshi, Sekine, Ogaki 2011): scene → plan → texels →
//! direct light → bundle directions → post (fill and dilation) → light maps.
//!
//! - [`plan`]: which passes the scene calls for, and why.
//! - [`texels`]: each texel's surface point (the texel G-buffer) and per-texel GPU state,
//!   on a grid of [`detail`] cells finer than the output's texels.
//! - [`direct`] and [`lights`]: light sampling of small emitters and punctual lights.
//! - [`directions`], one [`direction`] at a time: the [`bundle`] raster into [`lists`], the
//!   radiance [`exchange`] along them and the [`resolve`] into the estimate, with the
//!   iterative [`update`] (bounces, burn-in, fixed point) and the [`stopping`] rules (and
//!   an [`interrupt`] by signal).
//! - [`post`]: from accumulated sums to finished light maps.
//! - [`bake`] is [`Prepared::new`] (all a bake knows before the GPU), [`gather`] (the
//!   device's part) and [`finish`] (the maps); a [`shard`] writes what it gathered, and a
//!   merge adds shards up before it finishes them.
//!
//! Estimator. For a bundle direction, a texel receives one fragment per bundle pixel that
//! lands on it, so its fragment count is proportional to |cos θ| times its area. Summing the
//! gathered radiance over fragments and dividing by the fragment count over all directions
//! is therefore the cosine-weighted mean of incident radiance over the texel's hemisphere,
//! which is E/π — with no need to know texel areas, and exact for constant incident
//! radiance (open sky, furnace).

pub mod bundle;
pub mod denoise;
pub mod detail;
pub mod direct;
mod direction;
pub mod directional;
mod directions;
mod exchange;
pub mod interrupt;
pub mod lights;
mod lists;
pub mod lookup_bias;
pub mod manifest;
pub mod plan;
pub mod post;
mod push;
pub mod resolution;
pub mod resolve;
mod resources;
pub mod sampling;
pub mod settings;
pub mod shard;
pub mod stopping;
mod texels;
pub mod trace;
pub mod update;
pub mod windows;

pub use plan::{BakePlan, Pass, PlannedPass};
pub use resolution::ResolutionChoice;
pub use sampling::Sampler;
pub use settings::{BakeSettings, Denoise, Directional};
pub use stopping::StopReason;
pub use trace::TracedTexel;

use std::sync::Arc;
use std::time::Instant;

use anyhow::Result;

use crate::io::Image;
use crate::scene::lightmap::{self, TexelGbuffer};
use crate::scene::Scene;
use crate::vk::Context;
use detail::Detail;
use direct::DirectStats;
use direction::DirectionCounts;
use resources::GpuBake;
use stopping::DirectPart;

/// Bakes every light map of `scene`. `progress(done, total)` is called after each direction.
pub fn bake(
    ctx: &Arc<Context>,
    scene: &Scene,
    settings: &BakeSettings,
    progress: &mut dyn FnMut(u32, u32),
) -> Result<BakeOutput> {
    let started = Instant::now();
    // Made first, so that a build or machine without the denoiser fails before any work.
    let mut denoisers = denoise::Denoisers::for_settings(settings)?;
    let (prepared, gathered) = bake_gathered(ctx, scene, settings, progress)?;
    let mut output = finish(scene, &prepared, gathered, denoisers.as_mut())?;
    output.stats.seconds = started.elapsed().as_secs_f64();
    Ok(output)
}

/// The part of [`bake`] before the maps are finished: what a shard writes ([`shard`]).
pub fn bake_gathered(
    ctx: &Arc<Context>,
    scene: &Scene,
    settings: &BakeSettings,
    progress: &mut dyn FnMut(u32, u32),
) -> Result<(Prepared, Gathered)> {
    settings.validate(ctx)?;
    let prepared = Prepared::new(scene, &settings.for_device(ctx))?;
    let gathered = gather(ctx, scene, &prepared, settings.shard, progress)?;
    Ok((prepared, gathered))
}

/// What a bake knows of `scene` before any GPU work, and what both its halves need (the
/// light gathered on the device, and the maps finished from it): the plan, the light maps'
/// coverage, the lookup cells and the texels' surface points. From the scene and the
/// settings alone, so a merge of shards ([`shard`]) computes the same.
pub struct Prepared {
    /// The settings as the bake runs them (the device's limits applied, and the shadow-map
    /// resolution chosen).
    pub settings: BakeSettings,
    pub plan: BakePlan,
    coverage: Vec<Vec<bool>>,
    detail: Detail,
    texel_points: TexelGbuffer,
}

impl Prepared {
    /// For `settings` already fitted to the device ([`BakeSettings::for_device`]).
    pub fn new(scene: &Scene, settings: &BakeSettings) -> Result<Self> {
        let mut settings = settings.clone();
        check_radiance(scene)?;
        // The plan weighs lookup cells by the coverage, which the output needs too: computed
        // once, its error reported after the plan's own.
        let coverage = lightmap::coverage(scene);
        let plan = BakePlan::with_coverage(scene, &settings, coverage.as_deref().ok());
        plan.check_unmapped_emitters(scene)?;
        let coverage = coverage?;
        // The plan, the shadow maps and the output follow the light maps' texels; the
        // per-texel state lives on the finer grid of lookup cells.
        let detail = Detail::new(scene, &coverage, plan.lookup_detail);
        let texel_points = texels::gbuffer(scene, settings.tessellation_cap);
        if settings.shadow_res.is_none() && plan.runs_direct() {
            settings.shadow_res = Some(direct::default_shadow_res(scene, &texel_points));
        }
        Ok(Self {
            settings,
            plan,
            coverage,
            detail,
            texel_points,
        })
    }

    /// The light maps' texels' surface points (what a shard's scene hash covers).
    pub fn texel_points(&self) -> &TexelGbuffer {
        &self.texel_points
    }

    /// Per texel of all light maps in order, whether a chart covers it; and each map's
    /// (width, height).
    pub fn texels(&self) -> (&[bool], &[(usize, usize)]) {
        (&self.detail.covered, &self.detail.maps)
    }
}

/// The light a bake gathered on the device, per texel, before the maps are finished from
/// it: what a shard writes and a merge adds up ([`shard`]).
pub struct Gathered {
    pub results: TexelResults,
    pub stats: BakeStats,
}

/// The device's part of the bake: direct light, then `shard`'s range of the bundle
/// directions, as `prepared` plans them. Devices baking shards of one bake side by side
/// share one `prepared` (it does not depend on the shard).
pub fn gather(
    ctx: &Arc<Context>,
    scene: &Scene,
    prepared: &Prepared,
    shard: shard::Shard,
    progress: &mut dyn FnMut(u32, u32),
) -> Result<Gathered> {
    let started = Instant::now();
    let settings = &BakeSettings {
        shard,
        ..prepared.settings.clone()
    };
    let plan = &prepared.plan;
    let count = settings.shard.directions(settings.directions).len() as u32;
    let mut stats = BakeStats {
        directions: count,
        tiles_per_side: 1,
        ..Default::default()
    };
    let texels = Grid {
        scene,
        gbuffer: &prepared.texel_points,
    };
    let results = match plan.needs_gpu() {
        true => light_on_gpu(
            ctx,
            texels,
            &prepared.detail,
            settings,
            plan,
            &mut stats,
            progress,
        )
        .inspect_err(|_| ctx.wait_idle())?,
        false => TexelResults::default(),
    };
    progress(count, count);
    stats.seconds = started.elapsed().as_secs_f64();
    stats.peak_device_bytes = ctx.peak_allocated_bytes() as u64;
    Ok(Gathered { results, stats })
}

/// The light maps from what was gathered (one bake's, or the sum of shards'): charts no
/// fragment reached filled, sums into finished maps, directional maps, and the denoiser
/// where one is given.
pub fn finish(
    scene: &Scene,
    prepared: &Prepared,
    gathered: Gathered,
    denoisers: Option<&mut denoise::Denoisers>,
) -> Result<BakeOutput> {
    let Gathered {
        mut results,
        mut stats,
    } = gathered;
    let coverage = &prepared.coverage;
    let far_filled = results.fill_unreached_charts(&prepared.detail, &prepared.texel_points);
    let (mut lightmaps, mut filled): (Vec<_>, Vec<_>) = results
        .finish(scene, coverage)
        .into_iter()
        .map(|f| (f.image, f.filled_texels))
        .unzip();
    for (map, count) in filled.iter_mut().zip(far_filled) {
        *map += count;
    }
    let mut directional = prepared
        .plan
        .runs(Pass::Directional)
        .then(|| results.finish_directional(scene, coverage));
    let mut raw_lightmaps = None;
    if let Some(denoisers) = denoisers {
        raw_lightmaps = Some(lightmaps.clone());
        let halves = results.finish_halves(scene, coverage);
        let report = denoisers.denoise(
            &mut lightmaps,
            directional.as_deref_mut(),
            halves,
            stats.estimated_noise,
        )?;
        stats.denoised_rel_rmse = report.noise.map(|noise| {
            stopping::total_error(
                noise,
                stats.bias(),
                stats.estimated_direct_noise.unwrap_or(0.0),
            )
        });
        stats.denoise = Some(report);
    }
    stats.filled_texels = filled;
    Ok(BakeOutput {
        lightmaps,
        raw_lightmaps,
        directional,
        plan: prepared.plan.clone(),
        stats,
    })
}

/// Refuses sources brighter than [`update::MAX_RADIANCE`], naming them, rather than baking
/// sums that overflow.
fn check_radiance(scene: &Scene) -> Result<()> {
    let limit = update::MAX_RADIANCE;
    let too_bright = |v: f32| v.is_nan() || v > limit;
    for m in &scene.materials {
        if too_bright(m.emission.max_element()) {
            anyhow::bail!(
                "material '{}' emits radiance {:e}, more than the {limit:e} a bake can sum; scale the scene's light units down",
                m.name,
                m.emission.max_element()
            );
        }
    }
    if too_bright(scene.max_environment_radiance()) {
        anyhow::bail!(
            "the environment sends radiance {:e}, more than the {limit:e} a bake can sum; lower it (--environment-intensity)",
            scene.max_environment_radiance()
        );
    }
    for light in &scene.lights {
        if too_bright(light.intensity.max_element()) {
            anyhow::bail!(
                "light '{}' has intensity {:e}, more than the {limit:e} a bake can sum",
                light.name,
                light.intensity.max_element()
            );
        }
    }
    Ok(())
}

/// A scene and the surface points of its light maps' texels (or lookup cells).
#[derive(Clone, Copy)]
struct Grid<'a> {
    scene: &'a Scene,
    gbuffer: &'a TexelGbuffer,
}

/// The GPU part of the bake: direct light on the light maps' `texels`, then the bundle
/// directions on the lookup cells ([`Detail`]), as the plan says. Results are per texel.
fn light_on_gpu(
    ctx: &Arc<Context>,
    texels: Grid,
    detail: &Detail,
    settings: &BakeSettings,
    plan: &BakePlan,
    stats: &mut BakeStats,
    progress: &mut dyn FnMut(u32, u32),
) -> Result<TexelResults> {
    let cells_scene = detail.refine(texels.scene);
    let cells_gbuffer;
    let cells = match detail.factor {
        1 => texels,
        _ => {
            cells_gbuffer = texels::gbuffer(&cells_scene, settings.tessellation_cap);
            Grid {
                scene: &cells_scene,
                gbuffer: &cells_gbuffer,
            }
        }
    };
    let directional = plan.runs(Pass::Directional);
    let mut results = TexelResults::default();
    // With cells, the direct pass runs on a bake of the texels of its own, which goes
    // before the cells' is made (one set of per-texel buffers at a time).
    let mut gpu = None;
    if plan.runs_direct() {
        let started = Instant::now();
        let mut on_texels = GpuBake::new(ctx, texels.scene, texels.gbuffer, plan)?;
        let (direct, direct_stats) = direct::light_texels(
            ctx,
            &mut on_texels,
            texels.scene,
            texels.gbuffer,
            settings,
            plan,
        )?;
        (results.direct, stats.direct) = (Some(direct.e_over_pi), direct_stats);
        results.direct_variance = direct.variance;
        if directional {
            // The light samples' part, complete; the bundles' starts from zero.
            let sums = on_texels
                .texels
                .take_directional(ctx, &mut on_texels.commands)?;
            results.directional_direct = Some(sums);
        }
        stats.direct_seconds = started.elapsed().as_secs_f64();
        if detail.factor == 1 {
            gpu = Some(on_texels);
        }
    }
    let direct = results.direct.as_deref().map(|e_over_pi| DirectPart {
        e_over_pi,
        variance: results.direct_variance.as_deref(),
    });
    if !plan.runs(Pass::Bundles) {
        // Direct light alone: its noise is the whole estimate.
        stats.estimated_direct_noise =
            direct.and_then(|d| stopping::direct_only_error(d, &detail.covered));
        stats.estimated_rel_rmse = stats.estimated_direct_noise;
        return Ok(results);
    }
    let mut gpu = match gpu {
        Some(gpu) => gpu,
        None => {
            let mut gpu = GpuBake::new(ctx, cells.scene, cells.gbuffer, plan)?;
            if let Some(d) = &results.direct {
                gpu.texels
                    .set_direct_light(ctx, &mut gpu.commands, &detail.broadcast(d))?;
            }
            gpu
        }
    };
    let started = Instant::now();
    // Cells carry their texel's direct light, so the texels' values bound the sums alike.
    let bits = update::fixed_point_bits_for(
        cells.scene,
        &plan.sampled_materials,
        results.direct.as_deref(),
        settings.bundle_res,
    );
    let sums = directions::run(
        ctx,
        &mut gpu,
        cells.scene,
        settings,
        plan,
        bits,
        detail,
        direct,
        stats,
        progress,
    )?;
    if directional {
        let per_basis = gpu.texels.directional_sums(ctx, &mut gpu.commands)?;
        results.directional_bundles = Some(per_basis.map(|cells| {
            let cells: Vec<[f64; 4]> = cells.iter().map(|c| c.map(f64::from)).collect();
            detail.sums(&cells).into_owned()
        }));
    }
    // The odd half is kept whatever the settings: a merge of shards estimates the noise
    // from it, and the denoiser's self-estimate denoises the halves.
    results.odd_bundles = Some(detail.sums(&sums.odd).into_owned());
    // With one cell per texel the sums are the texels' already (no copy).
    results.bundles = Some(match detail.factor {
        1 => sums.all,
        _ => detail.sums(&sums.all).into_owned(),
    });
    // The loop's time, per direction in `bench`, without the probe after it.
    stats.bundle_seconds = started.elapsed().as_secs_f64() - stats.lookup_probe_seconds;
    Ok(results)
}

/// Per-texel results read back from the GPU, over all light maps in order.
#[derive(Clone, Debug, Default)]
pub struct TexelResults {
    /// Accumulated (Σ radiance, Σ count) when bundles ran.
    pub(crate) bundles: Option<Vec<[f64; 4]>>,
    /// The odd replicate's part of `bundles` (when bundles ran): the noise estimate and
    /// the denoiser's half-bakes.
    pub(crate) odd_bundles: Option<Vec<[f64; 4]>>,
    /// Direct E/π when the direct pass ran, and per texel the variance of its light
    /// samples' estimate.
    pub(crate) direct: Option<Vec<[f32; 4]>>,
    pub(crate) direct_variance: Option<Vec<f32>>,
    /// Directional maps: per basis function (Y00, Y1 along x, y, z) the bundles' sums
    /// (rgb; their counts are `bundles`') and the direct pass's finished part.
    pub(crate) directional_bundles: Option<[Vec<[f64; 4]>; 4]>,
    pub(crate) directional_direct: Option<[Vec<[f32; 4]>; 4]>,
}

impl TexelResults {
    /// Gives the texels of charts no fragment reached the bundle sums of the nearest reached
    /// texel in space ([`post::fill_unreached_charts`]); returns how many per light map.
    fn fill_unreached_charts(&mut self, detail: &Detail, gbuffer: &TexelGbuffer) -> Vec<usize> {
        let mut per_map = vec![0; detail.maps.len()];
        let Some(sums) = &mut self.bundles else {
            return per_map;
        };
        let filled = post::fill_unreached_charts(
            sums,
            self.odd_bundles.as_deref_mut(),
            &detail.maps,
            &detail.covered,
            &gbuffer.positions,
            &gbuffer.normals,
        );
        let mut ends = detail.maps.iter().scan(0, |end, (w, h)| {
            *end += w * h;
            Some(*end)
        });
        let (mut map, mut end) = (0, ends.next().unwrap_or(0));
        for t in filled {
            while t >= end {
                (map, end) = (map + 1, ends.next().unwrap_or(usize::MAX));
            }
            per_map[map] += 1;
        }
        per_map
    }

    /// The finished light maps, one per `scene.lightmaps` entry (`coverage`: their masks).
    fn finish(&self, scene: &Scene, coverage: &[Vec<bool>]) -> Vec<post::Finished> {
        per_map(scene, coverage, |lm, mask, range| {
            let results = post::TexelResults {
                bundles: self.bundles.as_ref().map(|b| &b[range.clone()]),
                direct: self.direct.as_ref().map(|d| &d[range]),
            };
            post::finish(lm.width, lm.height, results, mask)
        })
    }

    /// The two half-bakes' light maps (even and odd replicates, each with the whole direct
    /// part), finished as the output is; `None` without both halves' sums.
    fn finish_halves(&self, scene: &Scene, coverage: &[Vec<bool>]) -> Option<[Vec<Image>; 2]> {
        let (all, odd) = (self.bundles.as_ref()?, self.odd_bundles.as_ref()?);
        let even = stopping::even_half(all, odd);
        let half = |sums: &[[f64; 4]]| {
            per_map(scene, coverage, |lm, mask, range| {
                let results = post::TexelResults {
                    bundles: Some(&sums[range.clone()]),
                    direct: self.direct.as_ref().map(|d| &d[range]),
                };
                post::finish(lm.width, lm.height, results, mask).image
            })
        };
        Some([half(&even), half(odd)])
    }

    /// The finished directional maps, one per `scene.lightmaps` entry.
    fn finish_directional(
        &self,
        scene: &Scene,
        coverage: &[Vec<bool>],
    ) -> Vec<directional::DirectionalMap> {
        per_map(scene, coverage, |lm, mask, range| {
            let sums = directional::DirectionalSums {
                bundles: self
                    .directional_bundles
                    .as_ref()
                    .zip(self.bundles.as_ref())
                    .map(|(basis, irradiance)| directional::BundleSums {
                        basis: std::array::from_fn(|k| &basis[k][range.clone()]),
                        irradiance: &irradiance[range.clone()],
                    }),
                direct: self
                    .directional_direct
                    .as_ref()
                    .map(|d| std::array::from_fn(|k| &d[k][range.clone()])),
            };
            directional::finish(lm.width, lm.height, sums, mask)
        })
    }
}

/// `finish` of each light map with its coverage mask and its range of the scene's texels.
fn per_map<T>(
    scene: &Scene,
    coverage: &[Vec<bool>],
    finish: impl Fn(&crate::scene::LightmapDesc, &[bool], std::ops::Range<usize>) -> T,
) -> Vec<T> {
    let mut offset = 0usize;
    scene
        .lightmaps
        .iter()
        .zip(coverage)
        .map(|(lm, mask)| {
            let range = offset..offset + lm.texel_count();
            offset = range.end;
            finish(lm, mask, range)
        })
        .collect()
}

/// Figures of one bake. A shard's record keeps them ([`shard`]), but for what only the
/// finished maps have (denoising, filled texels) and the traced texels' check.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct BakeStats {
    pub directions: u32,
    /// Directions run before accumulation started (all of them when none accumulated).
    pub burn_in: u32,
    /// Whether half the directions or half the time budget cut the burn-in short of its
    /// bias target; then the burn-in the measured transport wanted, when known.
    pub burn_in_cut: bool,
    pub burn_in_wanted: Option<u32>,
    /// The measured transport λ (reflected light gathered over lookups) the burn-in followed.
    pub transport: Option<f64>,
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
    /// What ended the direction loop.
    pub stopped_by: StopReason,
    /// Self-estimated relative RMSE of the light maps, when at least two directions were
    /// accumulated (or only direct light was baked): the bundles' noise (two half-bakes),
    /// the bias of bounces that had not arrived (the burn-in model) and the direct pass's
    /// noise (two halves of its light samples), in quadrature ([`stopping::total_error`]).
    pub estimated_rel_rmse: Option<f64>,
    pub estimated_noise: Option<f64>,
    pub estimated_bias: Option<f64>,
    pub estimated_direct_noise: Option<f64>,
    /// The lookups' resolution bias ([`lookup_bias`]), which the replicates cannot see, when
    /// the probe ran; it is in `estimated_rel_rmse` then.
    pub estimated_lookup_bias: Option<f64>,
    /// The bias the chart neighbours' prior gives sparse texels ([`stopping::NoiseEstimate::sparse`]);
    /// in `estimated_rel_rmse`.
    pub estimated_sparse_bias: Option<f64>,
    /// Wall time of the probe (not in `bundle_seconds`).
    pub lookup_probe_seconds: f64,
    /// With `--denoise`: what the denoiser did, and the self-estimate of the denoised maps:
    /// the noise left in the two half-bakes denoised apart, with the bias and the direct
    /// noise of `estimated_rel_rmse` (undenoised: an upper bound), in quadrature.
    #[serde(skip)]
    pub denoise: Option<denoise::DenoiseReport>,
    #[serde(skip)]
    pub denoised_rel_rmse: Option<f64>,
    pub direct: DirectStats,
    /// Per light map: covered texels no fragment reached, filled from their neighbours.
    #[serde(skip)]
    pub filled_texels: Vec<usize>,
    pub peak_device_bytes: u64,
    /// Per traced texel ([`BakeSettings::trace_texels`]): its accumulated (radiance sum,
    /// count) as the GPU summed them, and as the host summed the same samples in f64.
    #[serde(skip)]
    pub traced: Vec<TracedTexel>,
}

impl BakeStats {
    /// The estimated bias, which the replicates cannot see: of bounces that had not
    /// arrived, of the lookups' resolution and of the sparse texels' prior, in quadrature.
    pub fn bias(&self) -> f64 {
        let bounces = self.estimated_bias.unwrap_or(0.0);
        bounces
            .hypot(self.estimated_lookup_bias.unwrap_or(0.0))
            .hypot(self.estimated_sparse_bias.unwrap_or(0.0))
    }

    /// Why the bake is not converged, when it is not: its burn-in was cut short of the bias
    /// target, or it stopped before the estimated error reached `target_error`.
    pub fn not_converged(&self, target_error: Option<f64>) -> Option<String> {
        let percent = |x: f64| format!("{:.2} %", 100.0 * x);
        if self.burn_in_cut {
            return Some(format!(
                "not converged: the burn-in was cut at {} directions{} (measured transport {}); bounces that had not arrived bias it by about {}",
                self.burn_in,
                self.burn_in_wanted
                    .map_or(String::new(), |w| format!(" of the {w} it needs")),
                self.transport.map_or("n/a".into(), |t| format!("{t:.3}")),
                self.estimated_bias.map_or("n/a".into(), percent),
            ));
        }
        let target = target_error?;
        if self.estimated_rel_rmse.is_some_and(|e| e < target) {
            return None;
        }
        let direct = self.estimated_direct_noise.unwrap_or(0.0);
        let lookups = self.estimated_lookup_bias.unwrap_or(0.0);
        let lookups_stop_it = lookups >= stopping::bundles_target(target, direct)
            || (self.stopped_by == StopReason::TargetError && lookups >= direct);
        if lookups_stop_it {
            // Directions do not lower it; only finer lookups do.
            return Some(format!(
                "not converged: the lookups' resolution bias is an estimated {}, and the whole estimate {} against the target {}; more directions do not lower it: smaller texels (--texel-size) or finer lookup cells (--lookup-detail) do",
                percent(lookups),
                self.estimated_rel_rmse.map_or("n/a".into(), percent),
                percent(target)
            ));
        }
        if self.stopped_by == StopReason::TargetError {
            // The bundles reached their share; the direct pass's noise, which directions
            // do not lower, keeps the whole above the target.
            return Some(format!(
                "not converged: the direct pass's {} light samples leave an estimated {} of noise, and the whole estimate is {} against the target {}; raise --light-samples (its noise falls about as 1/sqrt(samples))",
                self.direct.lights,
                percent(direct),
                self.estimated_rel_rmse.map_or("n/a".into(), percent),
                percent(target)
            ));
        }
        Some(format!(
            "not converged: stopped by {} with the estimated error {} above the target {}",
            self.stopped_by,
            self.estimated_rel_rmse.map_or("n/a".into(), percent),
            percent(target)
        ))
    }

    fn add_direction(&mut self, counts: &DirectionCounts) {
        self.fragments += counts.fragments;
        self.fragment_pairs += counts.pairs;
        self.overflow_retries += counts.retries;
        self.raster_ns += counts.raster_ns;
        self.exchange_ns += counts.exchange_ns;
        self.resolve_ns += counts.resolve_ns;
    }
}

pub struct BakeOutput {
    /// One per light map of the scene, in its order: RGB = E/π, A = 1 on covered texels;
    /// denoised with `--denoise`.
    pub lightmaps: Vec<Image>,
    /// With `--denoise`: the light maps before denoising.
    pub raw_lightmaps: Option<Vec<Image>>,
    /// With `--directional sh-l1`, one per light map: its L1 spherical harmonics.
    pub directional: Option<Vec<directional::DirectionalMap>>,
    pub plan: BakePlan,
    pub stats: BakeStats,
}
