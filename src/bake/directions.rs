//! The direction loop: bundle directions one after another, each sampled, rasterized,
//! exchanged and resolved ([`super::direction`]), until the direction count, the target
//! error or the time budget stops it ([`super::stopping`]). Returns each texel's
//! accumulated (Σ radiance, Σ count) over the directions after the burn-in.

use std::sync::Arc;

use anyhow::{bail, Result};

use super::bundle::Window;
use super::direction::{DirectionPasses, DirectionWork};
use super::interrupt;
use super::plan::{BakePlan, Pass};
use super::push::Push;
use super::resources::GpuBake;
use super::sampling::{directions, LineDistribution};
use super::settings::BakeSettings;
use super::stopping::{self, estimate_error, DirectPart, NoiseEstimate, StopReason, StoppingRule};
use super::trace::Trace;
use super::update::{self, BurnIn, BurnInCap, BurnInStep};
use super::BakeStats;
use crate::scene::Scene;
use crate::vk::shaders::shared;
use crate::vk::Context;

/// How bundle directions are drawn: the stratified or random line sequence, or, with a
/// varying environment map, its importance distribution (with the weight that makes a
/// direction count like a uniform one).
struct DirectionSampler<'a> {
    settings: &'a BakeSettings,
    importance: Option<LineDistribution>,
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
        }
    }

    /// Direction `index` and its weight.
    fn sample(&self, index: u32) -> (directions::Direction, f32) {
        let (sampler, seed) = (self.settings.sampler, self.settings.seed);
        let mut direction = directions::direction_with(sampler, seed, index as u64);
        let Some(distribution) = &self.importance else {
            return (direction, 1.0);
        };
        let (forward, _) = distribution.sample(directions::stratified_point(seed, index as u64));
        direction.forward = forward;
        (direction, distribution.weight(forward) as f32)
    }
}

/// Runs the direction loop; `direct` is the direct pass's part (for the error estimate) and
/// `fixed_point_bits` the sums' fraction bits ([`update::fixed_point_bits`]).
#[allow(clippy::too_many_arguments)]
pub fn run(
    ctx: &Arc<Context>,
    gpu: &mut GpuBake,
    scene: &Scene,
    settings: &BakeSettings,
    plan: &BakePlan,
    fixed_point_bits: i32,
    direct: Option<DirectPart>,
    stats: &mut BakeStats,
    progress: &mut dyn FnMut(u32, u32),
) -> Result<Vec<[f64; 4]>> {
    let (center, radius) = (scene.bounds.center(), scene.bounds.radius());
    if !(radius > 0.0 && radius.is_finite()) {
        bail!("the scene's geometry has no extent (all vertices coincide)");
    }
    let rule = StoppingRule::new(
        settings.time_budget,
        settings.target_error,
        stats.direct_seconds,
    );
    let mut passes = DirectionPasses::new(ctx, gpu, settings, plan.windows.len())?;
    let mut trace = Trace::new(ctx, &settings.trace_texels, gpu.scene.texel_count)?;
    let sampler = DirectionSampler::new(scene, settings, plan);
    let base_push = base_push(scene, gpu.scene.texel_count, fixed_point_bits);
    // An asked burn-in still leaves one direction to accumulate.
    let asked = settings
        .burn_in
        .map(|b| b.min(settings.directions.saturating_sub(1)));
    let mut burn_in = BurnIn::new(settings.lookup_window, asked);
    let mut noise = None;

    for index in 0..settings.directions {
        // Between directions, so a signal stops the loop where no work is half-done.
        if interrupt::requested() {
            stats.stopped_by = StopReason::Interrupted;
            break;
        }
        let (direction, weight) = sampler.sample(index);
        // At least half the directions, and half the time budget, are left to accumulate.
        let cap = BurnInCap {
            time: rule.half_budget_spent(),
            directions: index >= settings.directions / 2,
        };
        let accumulate = burn_in.accumulates(index, cap);
        let windows = plan
            .windows
            .iter()
            .map(|w| {
                let focus = (w.center, w.radius);
                let window =
                    Window::focused(&direction, (center, radius), focus, settings.bundle_res);
                (window, w.serves.as_slice())
            })
            .collect::<Vec<_>>();
        let mut push = base_push;
        windows[0].0.apply(&mut push, weight);
        let start = burn_in.start().unwrap_or(u32::MAX);
        push.environment[3] = update::decay_at(settings.lookup_window, index, start);
        let measure = burn_in.measures(index);
        if accumulate {
            push.pass_info[1] |= shared::PASS_ACCUMULATE;
            if directions::in_odd_half(index as u64) {
                push.pass_info[1] |= shared::PASS_ODD_HALF;
            }
        }
        let work = DirectionWork {
            windows,
            push,
            trace: accumulate.then_some(&trace),
            measure_transport: measure,
        };
        let counts = passes.run(ctx, gpu, &work)?;
        stats.add_direction(&counts);
        if accumulate {
            trace.add(fixed_point_bits, weight)?;
        }
        let last = index + 1 == settings.directions;
        let sample = measure.then_some(counts.transport);
        if burn_in.after(index, sample, accumulate, !last) == BurnInStep::Restart {
            gpu.texels.clear_accumulation(&mut gpu.commands)?;
            trace.restart();
        }
        progress(index + 1, settings.directions);
        stats.directions = index + 1;
        if last {
            break;
        }
        // A budget never ends the loop before something accumulated: past half of it the
        // burn-in is cut, so the next direction does.
        if rule.out_of_time() && burn_in.accumulated() > 0 {
            stats.stopped_by = StopReason::TimeBudget;
            break;
        }
        if let Some(target) = rule.error_check_due(burn_in.accumulated()) {
            noise = self_estimate(ctx, gpu, direct)?;
            if noise.is_some_and(|n| {
                let direct_noise = n.direct.unwrap_or(0.0);
                n.bundles.hypot(burn_in.bias()) < stopping::bundles_target(target, direct_noise)
            }) {
                stats.stopped_by = StopReason::TargetError;
                break;
            }
        }
    }
    stats.tiles_per_side = passes.lists.tiling.tiles_per_side;
    stats.node_capacity = passes.lists.capacity;
    // One readback of the sums serves the final estimate, the trace and the output.
    let accumulated = gpu.texels.accumulated(ctx, &mut gpu.commands)?;
    if burn_in.accumulated() >= 2 && stats.stopped_by != StopReason::TargetError {
        let odd = gpu.texels.odd_half(ctx, &mut gpu.commands)?;
        noise = estimate_error(&accumulated, &odd, &gpu.texels.covered, direct);
    }
    record_burn_in(stats, &burn_in, noise);
    stats.traced = trace.finish(&accumulated);
    Ok(accumulated)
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
        stats.estimated_direct_noise = noise.and_then(|n| n.direct);
        stats.estimated_bias = Some(bias);
        stats.estimated_rel_rmse =
            noise.map(|n| stopping::total_error(n.bundles, bias, n.direct.unwrap_or(0.0)));
    }
}

/// The push constants every direction starts from: texel count, flags, fixed-point bits
/// and the constant environment.
fn base_push(scene: &Scene, texel_count: u32, fixed_point_bits: i32) -> Push {
    let flags = match scene.environment_map {
        Some(_) => shared::PASS_ENVIRONMENT_MAP,
        None => 0,
    };
    let e = scene.environment;
    Push {
        // The bits travel as their two's-complement pattern; the shaders read int(z).
        pass_info: [texel_count, flags, fixed_point_bits as u32, 0],
        // w: the lookups' decay, set per direction.
        environment: [e.x, e.y, e.z, 0.0],
        ..Default::default()
    }
}

/// The bake's self-estimated noise so far ([`estimate_error`]).
fn self_estimate(
    ctx: &Arc<Context>,
    gpu: &mut GpuBake,
    direct: Option<DirectPart>,
) -> Result<Option<NoiseEstimate>> {
    let all = gpu.texels.accumulated(ctx, &mut gpu.commands)?;
    let odd = gpu.texels.odd_half(ctx, &mut gpu.commands)?;
    Ok(estimate_error(&all, &odd, &gpu.texels.covered, direct))
}
