//! The direction loop: bundle directions one after another, each sampled, rasterized,
//! exchanged and resolved ([`super::direction`]), until the direction count, the target
//! error or the time budget stops it ([`super::stopping`]). Returns each texel's
//! accumulated (Σ radiance, Σ count) over the directions after the burn-in.

use std::sync::Arc;

use anyhow::{bail, Result};

use super::bundle::Window;
use super::detail::Detail;
use super::direction::{DirectionPasses, DirectionWork};
use super::interrupt;
use super::lookup_bias::{self, Groups, RunSums};
use super::plan::{BakePlan, Pass};
use super::push::Push;
use super::resources::GpuBake;
use super::sampling::{directions, LineDistribution};
use super::settings::BakeSettings;
use super::stopping::{estimate_error, DirectPart, NoiseEstimate, StopReason, StoppingRule};
use super::trace::Trace;
use super::update::{self, BurnIn, BurnInCap, BurnInStep, Forgetting};
use super::BakeStats;
use crate::scene::Scene;
use crate::vk::shaders::shared;
use crate::vk::{Context, DeviceInfo};

/// How bundle directions are drawn: the stratified or random line sequence, or, with a
/// varying environment map, its importance distribution (with the weight that makes a
/// direction count like a uniform one).
struct DirectionSampler<'a> {
    settings: &'a BakeSettings,
    importance: Option<LineDistribution>,
    /// Index in the sequence of the loop's direction 0: where a shard's range starts.
    first: u32,
}

impl<'a> DirectionSampler<'a> {
    fn new(scene: &Scene, settings: &'a BakeSettings, plan: &BakePlan) -> Self {
        let importance = match &scene.environment_map {
            Some(map) if plan.runs(Pass::EnvImportance) => {
                let offset = settings
                    .env_offset
                    .unwrap_or_else(|| LineDistribution::default_offset(map));
                Some(LineDistribution::new(map, offset))
            }
            _ => None,
        };
        Self {
            settings,
            importance,
            first: settings.shard.directions(settings.directions).start,
        }
    }

    /// The loop's direction `index` and its weight: direction `first + index` of the
    /// sequence. A shard's range starts at an even index, so the loop's index parity is the
    /// sequence's and its halves are the replicates'.
    fn sample(&self, index: u32) -> (directions::Direction, f32) {
        let (sampler, seed) = (self.settings.sampler, self.settings.seed);
        let index = self.first + index;
        let mut direction = directions::direction_with(sampler, seed, index as u64);
        let Some(distribution) = &self.importance else {
            return (direction, 1.0);
        };
        let (forward, _) = distribution.sample(directions::stratified_point(seed, index as u64));
        direction.forward = forward;
        (direction, distribution.weight(forward) as f32)
    }
}

/// Runs the direction loop over the lookup cells of `scene`; `direct` is the direct pass's
/// part on the output's texels and `detail` how cells add into them (both for the error
/// estimate), `fixed_point_bits` the sums' fraction bits ([`update::fixed_point_bits`]).
/// Returns the cells' accumulated sums, and after them the lookups' bias probe
/// ([`super::lookup_bias`]) runs where reflected light reads lookups.
#[allow(clippy::too_many_arguments)]
pub fn run(
    ctx: &Arc<Context>,
    gpu: &mut GpuBake,
    scene: &Scene,
    settings: &BakeSettings,
    plan: &BakePlan,
    fixed_point_bits: i32,
    detail: &Detail,
    direct: Option<DirectPart>,
    stats: &mut BakeStats,
    progress: &mut dyn FnMut(u32, u32),
) -> Result<Accumulated> {
    let (center, radius) = (scene.bounds.center(), scene.bounds.radius());
    if !(radius > 0.0 && radius.is_finite()) {
        bail!("the scene's geometry has no extent (all vertices coincide)");
    }
    // A shard runs its own range of the sequence; the whole bake, all of it.
    let count = settings.shard.directions(settings.directions).len() as u32;
    let rule = StoppingRule::new(
        settings.time_budget,
        settings.target_error,
        stats.direct_seconds,
    );
    let batch = batch_size(settings, plan.windows.len());
    let mut passes = DirectionPasses::new(ctx, gpu, settings, plan.windows.len(), batch)?;
    let mut trace = Trace::new(ctx, &settings.trace_texels, gpu.scene.texel_count)?;
    let planner = Planner {
        settings,
        plan,
        rule: &rule,
        directions: count,
        sampler: DirectionSampler::new(scene, settings, plan),
        base_push: base_push(
            scene,
            gpu.scene.texel_count,
            fixed_point_bits,
            &ctx.info,
            PushFlags {
                directional: plan.runs(Pass::Directional),
                direct_light: plan.runs(Pass::DirectEmitters) || plan.runs(Pass::Punctual),
                register_lines: settings.register_lines,
            },
        ),
        scene_window: (center, radius),
    };
    // An asked burn-in still leaves one direction to accumulate.
    let asked = settings.burn_in.map(|b| b.min(count.saturating_sub(1)));
    let mut burn_in = BurnIn::new(settings.lookup_window, asked);
    let mut forgetting = Forgetting::new(fixed_point_bits, settings.bundle_res);
    let mut noise = None;

    let mut index = 0;
    while index < count {
        // Between submissions, so a signal stops the loop where no work is half-done.
        if interrupt::requested() {
            stats.stopped_by = StopReason::Interrupted;
            break;
        }
        // The batch's directions are planned before any of them runs, so the burn-in
        // decides from what the directions before the batch measured.
        let room = match burn_in.start() {
            Some(_) => passes.batch_room(),
            None => passes.batch_room().min(BURN_IN_BATCH),
        };
        if forgetting.room(settings.lookup_window) == 0 {
            let factor = forgetting.next_epoch();
            gpu.texels.scale_lookups(ctx, &mut gpu.commands, factor)?;
        }
        let room = room.min(forgetting.room(settings.lookup_window)).max(1);
        let end = batch_end(index, room, count);
        let mut works = Vec::with_capacity((end - index) as usize);
        let mut planned = Vec::with_capacity(works.capacity());
        for i in index..end {
            let (work, one) = planner.direction(i, &mut burn_in, &mut forgetting, &trace);
            works.push(work);
            planned.push(one);
        }
        let counts = passes.run_batch(ctx, gpu, &works)?;
        drop(works);
        let accumulated_before = burn_in.accumulated();
        for (k, (counts, one)) in counts.iter().zip(&planned).enumerate() {
            let i = index + k as u32;
            stats.add_direction(counts);
            if one.accumulate {
                trace.add(fixed_point_bits, one.weight)?;
            }
            let last = i + 1 == count;
            let sample = one.measure.then_some(counts.transport);
            if burn_in.after(i, sample, one.accumulate, !last) == BurnInStep::Restart {
                gpu.texels.clear_accumulation(&mut gpu.commands)?;
                trace.restart();
            }
            progress(i + 1, count);
            stats.directions = i + 1;
        }
        index = end;
        if index == count {
            break;
        }
        // A budget never ends the loop before something accumulated: past half of it the
        // burn-in is cut, so the next direction does. It keeps room for the bias probe's
        // directions, at what a direction has cost so far.
        let probe_reserve = match settings.probe_lookup_bias {
            true => {
                let probe = 2 * lookup_bias::probe_directions(burn_in.accumulated());
                f64::from(probe) * rule.loop_seconds() / f64::from(index)
            }
            false => 0.0,
        };
        if rule.out_of_time_keeping(probe_reserve) && burn_in.accumulated() > 0 {
            stats.stopped_by = StopReason::TimeBudget;
            break;
        }
        if let Some(target) = rule.error_check_due(accumulated_before, burn_in.accumulated()) {
            noise = self_estimate(ctx, gpu, detail, direct)?;
            if noise.is_some_and(|n| n.meets(target, burn_in.bias())) {
                stats.stopped_by = StopReason::TargetError;
                break;
            }
        }
    }
    stats.tiles_per_side = passes.lists.tiling.tiles_per_side;
    stats.node_capacity = passes.lists.capacity;
    // One readback of the sums serves the final estimate, the trace and the output.
    let accumulated = gpu.texels.accumulated(ctx, &mut gpu.commands)?;
    let odd = gpu.texels.odd_half(ctx, &mut gpu.commands)?;
    if burn_in.accumulated() >= 2 && stats.stopped_by != StopReason::TargetError {
        noise = texel_estimate(detail, &accumulated, &odd, direct);
    }
    record_burn_in(stats, &burn_in, noise);
    stats.traced = trace.finish(&accumulated);
    let lambda = burn_in.transport().unwrap_or(0.0);
    let probes = settings.probe_lookup_bias
        && lambda > 0.0
        && burn_in.accumulated() >= 2
        && stats.stopped_by != StopReason::Interrupted;
    if probes {
        let runs = ProbeRuns {
            passes: &mut passes,
            planner: &planner,
            first: stats.directions,
            count: lookup_bias::probe_directions(burn_in.accumulated()),
            detail,
        };
        let mean = output_mean(&detail.sums(&accumulated), &detail.covered, direct);
        probe_and_record(ctx, gpu, runs, mean, &burn_in, noise, stats)?;
    }
    Ok(Accumulated {
        all: accumulated,
        odd,
    })
}

/// The cells' accumulated sums of a bake: all of them and the odd half's.
pub struct Accumulated {
    pub all: Vec<[f64; 4]>,
    pub odd: Vec<[f64; 4]>,
}

/// Runs the lookups' bias probe after the loop and records what it found, and its time,
/// in `stats` (`mean`: the bake's mean output, which the bias is relative to); a signal
/// during the probe stops the bake as one during the loop does.
fn probe_and_record(
    ctx: &Arc<Context>,
    gpu: &mut GpuBake,
    runs: ProbeRuns,
    mean: f64,
    burn_in: &BurnIn,
    noise: Option<NoiseEstimate>,
    stats: &mut BakeStats,
) -> Result<()> {
    let started = std::time::Instant::now();
    let lambda = burn_in.transport().unwrap_or(0.0);
    let found = probe_lookup_bias(ctx, gpu, runs, mean, lambda)?;
    stats.lookup_probe_seconds = started.elapsed().as_secs_f64();
    match found {
        Some(found) => record_lookup_bias(stats, noise, burn_in.bias(), found),
        None => stats.stopped_by = StopReason::Interrupted,
    }
    Ok(())
}

/// Runs the lookups' bias probe ([`super::lookup_bias`]) after the bake: its directions
/// (`runs`), with frozen lookups, against the bake's lookups and against them pooled over
/// blocks of 2 × 2 cells; the bias relative to `mean`, the bake's mean output. Overwrites
/// the lookups, the direct light and the output accumulators (after they were read).
/// `None` when interrupted.
fn probe_lookup_bias(
    ctx: &Arc<Context>,
    gpu: &mut GpuBake,
    mut runs: ProbeRuns,
    mean: f64,
    lambda: f64,
) -> Result<Option<f64>> {
    let Some(fine) = runs.run(ctx, gpu)? else {
        return Ok(None);
    };
    let state = gpu.texels.lookups(ctx, &mut gpu.commands)?;
    let direct_cells = match runs.planner.base_push.pass_info[1] & shared::PASS_DIRECT_LIGHT {
        0 => None,
        _ => Some(gpu.texels.direct_light(ctx, &mut gpu.commands)?),
    };
    let groups = Groups::new(&runs.detail.cell_maps(), &gpu.texels.covered, 1);
    let (pooled, pooled_direct) = groups.pool(&state, direct_cells.as_deref());
    gpu.texels.set_lookups(ctx, &mut gpu.commands, &pooled)?;
    if let Some(d) = pooled_direct {
        gpu.texels.set_direct_light(ctx, &mut gpu.commands, &d)?;
    }
    let Some(pooled) = runs.run(ctx, gpu)? else {
        return Ok(None);
    };
    Ok(Some(lookup_bias::estimate(
        &fine,
        &pooled,
        &runs.detail.covered,
        mean,
        lambda,
    )))
}

/// The probe's `count` directions from `first` on, run with the bake's passes.
struct ProbeRuns<'p, 'a> {
    passes: &'p mut DirectionPasses,
    planner: &'p Planner<'a>,
    first: u32,
    /// Directions of each run.
    count: u32,
    detail: &'p Detail,
}

impl ProbeRuns<'_, '_> {
    /// One run of the directions against the lookups as they are, from cleared output
    /// sums; its sums per output texel. `None` when interrupted.
    fn run(&mut self, ctx: &Arc<Context>, gpu: &mut GpuBake) -> Result<Option<RunSums>> {
        gpu.texels.clear_output_sums(&mut gpu.commands)?;
        let mut i = 0;
        while i < self.count {
            if interrupt::requested() {
                return Ok(None);
            }
            let room = self.passes.batch_room() as u32;
            let end = (i + room).min(self.count);
            let works: Vec<_> = (self.first + i..self.first + end)
                .map(|k| self.planner.probe_direction(k))
                .collect();
            self.passes.run_batch(ctx, gpu, &works)?;
            i = end;
        }
        let all = gpu.texels.accumulated(ctx, &mut gpu.commands)?;
        let odd = gpu.texels.odd_half(ctx, &mut gpu.commands)?;
        Ok(Some(RunSums {
            all: self.detail.sums(&all).into_owned(),
            odd: self.detail.sums(&odd).into_owned(),
        }))
    }
}

/// The mean output (bundles + direct, over channels) of the covered texels the bundles
/// reached, which the self-estimate is relative to.
fn output_mean(sums: &[[f64; 4]], covered: &[bool], direct: Option<DirectPart>) -> f64 {
    let (mut total, mut n) = (0.0f64, 0usize);
    for (t, s) in sums.iter().enumerate() {
        if !covered[t] || s[3] <= 0.0 {
            continue;
        }
        let d = direct.map_or([0.0; 4], |d| d.e_over_pi[t]);
        for k in 0..3 {
            total += s[k] / s[3] + f64::from(d[k]);
            n += 1;
        }
    }
    match n {
        0 => 0.0,
        _ => total / n as f64,
    }
}

/// The lookups' bias in `stats`, and the whole estimate with it (in quadrature with the
/// replicates' noise, the bounce bias `bounce_bias` and the direct noise).
fn record_lookup_bias(
    stats: &mut BakeStats,
    noise: Option<NoiseEstimate>,
    bounce_bias: f64,
    found: f64,
) {
    stats.estimated_lookup_bias = Some(found);
    stats.estimated_rel_rmse = noise.map(|n| n.total(bounce_bias.hypot(found)));
}

/// What the loop decided for a direction before it ran.
struct Planned {
    accumulate: bool,
    measure: bool,
    weight: f32,
}

/// Plans directions: their orientation, windows, push constants and burn-in decisions.
struct Planner<'a> {
    settings: &'a BakeSettings,
    plan: &'a BakePlan,
    rule: &'a StoppingRule,
    /// Directions the loop runs (a shard's range).
    directions: u32,
    sampler: DirectionSampler<'a>,
    base_push: Push,
    scene_window: (glam::Vec3, f32),
}

impl<'a> Planner<'a> {
    /// Direction `i`'s windows, and the base push with its orientation and weight.
    fn oriented(&self, i: u32) -> (Vec<(Window, &'a [bool])>, Push, f32) {
        let (direction, weight) = self.sampler.sample(i);
        let windows = self
            .plan
            .windows
            .iter()
            .map(|w| {
                let focus = (w.center, w.radius);
                let res = self.settings.bundle_res;
                let window = Window::focused(&direction, self.scene_window, focus, res);
                (window, w.serves.as_slice())
            })
            .collect::<Vec<_>>();
        let mut push = self.base_push;
        windows[0].0.apply(&mut push, weight);
        (windows, push, weight)
    }

    /// Direction `i` of the lookups' bias probe: accumulated into the output's sums (in its
    /// half), with the lookups frozen, and nothing else (no directional sums, no measure).
    fn probe_direction(&self, i: u32) -> DirectionWork<'a> {
        let (windows, mut push, _) = self.oriented(i);
        let flags = &mut push.pass_info[1];
        *flags = (*flags & !shared::PASS_DIRECTIONAL)
            | shared::PASS_ACCUMULATE
            | shared::PASS_FREEZE_LOOKUPS;
        if directions::in_odd_half(i as u64) {
            *flags |= shared::PASS_ODD_HALF;
        }
        DirectionWork {
            windows,
            push,
            trace: None,
            measure_transport: false,
        }
    }

    /// Direction `i`'s work, asking `burn_in` whether it accumulates and measures.
    fn direction(
        &self,
        i: u32,
        burn_in: &mut BurnIn,
        forgetting: &mut Forgetting,
        trace: &'a Trace,
    ) -> (DirectionWork<'a>, Planned) {
        let settings = self.settings;
        // At least half the directions, and half the time budget, are left to accumulate.
        let cap = BurnInCap {
            time: self.rule.half_budget_spent(),
            directions: i >= self.directions / 2,
        };
        let accumulate = burn_in.accumulates(i, cap);
        let (windows, mut push, weight) = self.oriented(i);
        let start = burn_in.start().unwrap_or(u32::MAX);
        push.environment[3] = forgetting.weight(settings.lookup_window, i, start);
        let measure = burn_in.measures(i);
        if accumulate {
            push.pass_info[1] |= shared::PASS_ACCUMULATE;
            if directions::in_odd_half(i as u64) {
                push.pass_info[1] |= shared::PASS_ODD_HALF;
            }
        }
        let work = DirectionWork {
            windows,
            push,
            trace: accumulate.then_some(trace),
            measure_transport: measure,
        };
        let planned = Planned {
            accumulate,
            measure,
            weight,
        };
        (work, planned)
    }
}

/// Most directions per submission: as many as make about 2¹⁸ bundle pixels (a 512²
/// window, whose direction takes long enough that its submit's latency is a few per cent of
/// it), up to 64; one when traced texels are read back after every direction.
pub const BATCH_PIXELS: u64 = 1 << 18;
pub const MAX_BATCH: usize = 64;

/// Most directions per submission before accumulation starts: the burn-in decides once per
/// batch, so this bounds how many directions past its target it may run.
pub const BURN_IN_BATCH: usize = 8;

fn batch_size(settings: &BakeSettings, windows: usize) -> usize {
    if !settings.trace_texels.is_empty() {
        return 1;
    }
    let pixels = u64::from(settings.bundle_res).pow(2) * windows.max(1) as u64;
    ((BATCH_PIXELS / pixels.max(1)) as usize).clamp(1, MAX_BATCH)
}

/// Where a batch from `index` ends: after `room` directions, at the last direction, and
/// after the last direction on trust ([`update::TRUST_DIRECTIONS`]), where the burn-in may
/// drop everything accumulated so far, so that no direction of a batch runs past it.
fn batch_end(index: u32, room: usize, directions: u32) -> u32 {
    let mut end = index.saturating_add(room as u32).min(directions);
    if index < update::TRUST_DIRECTIONS {
        end = end.min(update::TRUST_DIRECTIONS);
    }
    end
}

/// The burn-in's figures and the self-estimate (`noise`: the replicates' and the direct
/// pass's) in `stats`; the estimate only once two directions accumulated.
fn record_burn_in(stats: &mut BakeStats, burn_in: &BurnIn, noise: Option<NoiseEstimate>) {
    stats.burn_in = burn_in.start().unwrap_or(stats.directions);
    stats.burn_in_cut = burn_in.was_cut();
    stats.burn_in_wanted = burn_in.was_cut().then(|| burn_in.wanted()).flatten();
    stats.transport = burn_in.transport();
    if burn_in.accumulated() >= 2 {
        let bias = burn_in.bias();
        stats.estimated_noise = noise.map(|n| n.bundles);
        stats.estimated_sparse_bias = noise.map(|n| n.sparse);
        stats.estimated_direct_noise = noise.and_then(|n| n.direct);
        stats.estimated_bias = Some(bias);
        stats.estimated_rel_rmse = noise.map(|n| n.total(bias));
    }
}

/// What the per-direction passes are told through `Push::pass_info`'s flags, besides the
/// environment map.
struct PushFlags {
    directional: bool,
    direct_light: bool,
    register_lines: bool,
}

/// The push constants every direction starts from: texel count, flags (the environment map,
/// [`PushFlags`]), fixed-point bits, the device's workgroup limit (the touched list's
/// dispatch stays within it) and sub-pixel bits, and the constant environment.
fn base_push(
    scene: &Scene,
    texel_count: u32,
    fixed_point_bits: i32,
    device: &DeviceInfo,
    passes: PushFlags,
) -> Push {
    let mut flags = match scene.environment_map {
        Some(_) => shared::PASS_ENVIRONMENT_MAP,
        None => 0,
    };
    if passes.directional {
        flags |= shared::PASS_DIRECTIONAL;
    }
    if passes.direct_light {
        flags |= shared::PASS_DIRECT_LIGHT;
    }
    if !passes.register_lines {
        flags |= shared::PASS_ALL_LINES_LONG;
    }
    let e = scene.environment;
    Push {
        // The bits travel as their two's-complement pattern; the shaders read int(z).
        pass_info: [
            texel_count,
            flags,
            fixed_point_bits as u32,
            device.max_compute_work_groups,
        ],
        // w: the weight of the direction's sums in the lookups, set per direction.
        environment: [e.x, e.y, e.z, 0.0],
        raster: [device.sub_pixel_precision_bits, 0, 0, 0],
        ..Default::default()
    }
}

/// The bake's self-estimated noise so far ([`estimate_error`]).
fn self_estimate(
    ctx: &Arc<Context>,
    gpu: &mut GpuBake,
    detail: &Detail,
    direct: Option<DirectPart>,
) -> Result<Option<NoiseEstimate>> {
    let all = gpu.texels.accumulated(ctx, &mut gpu.commands)?;
    let odd = gpu.texels.odd_half(ctx, &mut gpu.commands)?;
    Ok(texel_estimate(detail, &all, &odd, direct))
}

/// The estimate of the output's texels, from the cells' sums of all and of the odd half.
fn texel_estimate(
    detail: &Detail,
    all: &[[f64; 4]],
    odd: &[[f64; 4]],
    direct: Option<DirectPart>,
) -> Option<NoiseEstimate> {
    let (all, odd) = (detail.sums(all), detail.sums(odd));
    estimate_error(&all, &odd, &detail.covered, &detail.maps, direct)
}
