//! The iterative update (paper section 2.2) and its bias: how lookups remember past
//! directions, when the output starts accumulating, and the fixed point the per-direction
//! sums are added in.
//!
//! Bounces. Lookups read each texel's current irradiance estimate, so light keeps bouncing
//! as directions progress. The paper's estimate is the running mean over all directions so
//! far; in a closed scene its error then decays only like n^-(1-ρ) (half of the answer is
//! still missing after 1024 directions at ρ = 0.9, the bias of its eq. 1). We instead let
//! lookups read an exponential moving average over the last ≈ W directions (`lookup_window`;
//! decay 1 − 1/W a direction, whether or not the direction reached the texel:
//! [`Forgetting`]), which moves each bounce forward
//! within W directions, and start the output accumulation after a burn-in that follows the
//! scene: long enough, at the transport each direction measures, for the light gathered to
//! miss less than 0.5 % of its bounces ([`BurnIn`]). After that the window grows
//! with the accumulated directions ([`lookup_window_at`]), which takes the short window's
//! noise out of the lookups. The output itself is the plain mean over the accumulated
//! directions.
//!
//! Fixed point. Per-direction sums are added as 64-bit fixed point (two 32-bit words), so
//! their value does not depend on the order of the atomic adds: the same seed gives
//! bit-identical light maps. [`fixed_point_bits`] picks the fraction bits per scene.

use crate::scene::Scene;
use crate::vk::shaders::shared;

/// Relative shortfall of bounced light in what a direction gathers when accumulation starts.
pub const BURN_IN_TARGET_BIAS: f64 = 0.005;

/// After the burn-in, the lookup window grows by this many directions per accumulated one.
pub const LOOKUP_WINDOW_GROWTH: f32 = 0.125;

/// Directions of burn-in a scene of transport λ needs: the first direction whose gathered
/// light is short of its bounces by at most `BURN_IN_TARGET_BIAS`, under lookups averaging
/// over the last W directions. The recurrence is the furnace's, exactly (a closed scene of
/// albedo λ): L_n = (1 − λ) + λ·y_{n−1}, y the EMA of L, converged value 1; its error
/// shrinks by about 1 − (1 − λ)/W a direction, so this is ≈ W·ln(λ/ε)/(1 − λ). `None` past
/// `limit` directions.
pub fn burn_in_for(lambda: f64, window: f32, limit: u32) -> Option<u32> {
    let decay = 1.0 - 1.0 / window.max(1.0) as f64;
    let lambda = lambda.clamp(0.0, 0.9999);
    let mut model = LookupModel::default();
    for n in 0..=limit {
        if lambda * (1.0 - model.lookup()) <= BURN_IN_TARGET_BIAS {
            return Some(n);
        }
        model.step(lambda, decay);
    }
    None
}

/// The furnace recurrence of the lookups, normalized so the converged value is 1: each
/// direction gathers L = (1 − λ) + λ·y and the lookup y is the EMA of L.
#[derive(Clone, Copy, Debug, Default)]
struct LookupModel {
    sum: f64,
    weight: f64,
}

impl LookupModel {
    /// The lookup the next direction reads (0 before any).
    fn lookup(&self) -> f64 {
        match self.weight > 0.0 {
            true => self.sum / self.weight,
            false => 0.0,
        }
    }

    /// One direction at transport `lambda`, the estimate aging by `decay`.
    fn step(&mut self, lambda: f64, decay: f64) {
        let gathered = (1.0 - lambda) + lambda * self.lookup();
        self.sum = self.sum * decay + gathered;
        self.weight = self.weight * decay + 1.0;
    }
}

/// One direction's measured transport (the `MEASURE_TRANSPORT` variant of `glsl/exchange.comp`):
/// per channel, the reflected light its receivers gathered (albedo × the source's lookup)
/// and the receivers' own lookups, in the same fixed-point unit (their ratio is what counts).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TransportSample {
    pub reflected: [f64; 3],
    pub lookup: [f64; 3],
}

impl TransportSample {
    /// From the status words from `STATUS_TRANSPORT` on: slots of `TRANSPORT_SLOT_WORDS`, each per
    /// channel a low and a high word of the reflected sum, then of the lookup sum.
    pub fn from_status(words: &[u32]) -> Self {
        let mut sample = Self::default();
        for slot in words.chunks_exact(shared::TRANSPORT_SLOT_WORDS as usize) {
            let sum =
                |k: usize| ((u64::from(slot[2 * k + 1]) << 32) + u64::from(slot[2 * k])) as f64;
            for c in 0..3 {
                sample.reflected[c] += sum(c);
                sample.lookup[c] += sum(3 + c);
            }
        }
        sample
    }
}

/// Directions that accumulate on trust before the measured transport decides whether they
/// were burn-in: one lookup window's worth, as a single direction's measure is too noisy
/// where few texels are lit yet (a small lamp carried by bundles).
pub const TRUST_DIRECTIONS: u32 = 8;

/// Measured directions the transport is averaged over.
pub const TRANSPORT_WINDOW: f64 = 16.0;

/// The burn-in that follows the scene, and the bias of unconverged bounces it leaves.
///
/// Each direction measures the transport λ: the reflected light receivers gather over their
/// own lookups (a furnace of albedo ρ gives ρ; a convex object, whose light cannot bounce,
/// 0). The lookups' relative error then follows the furnace recurrence with ρ = λ (see
/// [`burn_in_for`]), run here alongside the bake: L = (1 − λ) + λ·y, y the EMA of L with the
/// bake's own decay, normalized so the converged y is 1. A direction gathers light whose
/// bounce part is short by λ·(1 − y): accumulation starts once that is at most
/// `BURN_IN_TARGET_BIAS`, and the output's remaining bias is the mean shortfall over the
/// accumulated directions ([`BurnIn::bias`]).
///
/// The first direction reads no lookup, so it misses every bounce: it never accumulates
/// (unless a cap says so). Where the global λ is tiny its shortfall still lands on a few
/// texels: a convex sphere under a white sky has 3 of 34,980 texels 9 % low with it, none
/// without. Directions 1 to [`TRUST_DIRECTIONS`] − 1 then accumulate on trust (one
/// direction's measure is noisy): when the λ they measure says direction 1 missed more than
/// the target (λ², reading one direction's lookups), what they added is dropped
/// ([`BurnInStep::Restart`]) and the burn-in goes on. So a scene that cannot bounce runs
/// a burn-in of one direction.
#[derive(Clone, Debug)]
pub struct BurnIn {
    window: f32,
    asked: Option<u32>,
    transport: TransportSample,
    /// The lookups' model, and how many directions it has run: those before the first
    /// known λ wait for it.
    model: LookupModel,
    modelled: u32,
    /// First accumulated direction, once accumulation started.
    start: Option<u32>,
    /// Whether the start came from a cap (half the directions or the budget) rather than
    /// from the bias falling below the target.
    cut: bool,
    /// Whether the directions on trust confirmed their start.
    confirmed: bool,
    shortfall_sum: f64,
    accumulated: u32,
}

/// What ends a burn-in before its bias target: half the time budget is spent (`time`), or
/// half the directions (`directions`, which an asked burn-in overrides).
#[derive(Clone, Copy, Debug, Default)]
pub struct BurnInCap {
    pub time: bool,
    pub directions: bool,
}

/// What the direction loop does after a direction ([`BurnIn::after`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BurnInStep {
    Continue,
    /// Drop what was accumulated: it was burn-in after all.
    Restart,
}

impl BurnIn {
    /// `asked`: `--burn-in`, which fixes the burn-in (the model still estimates the bias).
    pub fn new(window: f32, asked: Option<u32>) -> Self {
        Self {
            window,
            asked,
            transport: TransportSample::default(),
            model: LookupModel::default(),
            modelled: 0,
            start: None,
            cut: false,
            confirmed: false,
            shortfall_sum: 0.0,
            accumulated: 0,
        }
    }

    /// The measured transport λ, when some receiver had a lookup; clamped below 1.
    pub fn transport(&self) -> Option<f64> {
        let t = &self.transport;
        (0..3)
            .filter(|&c| t.lookup[c] > 0.0)
            .map(|c| t.reflected[c] / t.lookup[c])
            .reduce(f64::max)
            .map(|l| l.clamp(0.0, 0.9999))
    }

    /// The bounce shortfall of light gathered now, relative to the converged value.
    pub fn shortfall(&self) -> f64 {
        self.transport().unwrap_or(0.0) * (1.0 - self.model.lookup()).max(0.0)
    }

    /// Before direction `index`: whether it accumulates. `cap`: what the burn-in may not run
    /// past now.
    pub fn accumulates(&mut self, index: u32, cap: BurnInCap) -> bool {
        if self.start.is_some() {
            return true;
        }
        let starts = match self.asked {
            Some(asked) if index >= asked => true,
            // An asked burn-in yields only to the time budget.
            Some(_) => {
                self.cut |= cap.time;
                cap.time
            }
            None if index == 0 => {
                self.cut |= cap.time || cap.directions;
                cap.time || cap.directions
            }
            None if index < TRUST_DIRECTIONS => true,
            None if self.shortfall() <= BURN_IN_TARGET_BIAS => true,
            None => {
                self.cut |= cap.time || cap.directions;
                cap.time || cap.directions
            }
        };
        if starts {
            self.start = Some(index);
        }
        starts
    }

    /// Whether direction `index` measures the transport: those accumulated on trust (from
    /// the second on, the first with lookups to read), then every 4th through the burn-in
    /// and every 16th after it. The measuring exchange costs up to twice the plain one on
    /// lavapipe, and the transport changes slowly.
    pub fn measures(&self, index: u32) -> bool {
        match self.start {
            _ if index < TRUST_DIRECTIONS => index >= 1,
            None => index % 4 == 1,
            Some(_) => index % 16 == 1,
        }
    }

    /// After direction `index`, which measured `sample` (when it did) and did (or not)
    /// accumulate;
    /// `may_restart`: whether more directions follow (else a start on trust stands, cut).
    pub fn after(
        &mut self,
        index: u32,
        sample: Option<TransportSample>,
        accumulated: bool,
        may_restart: bool,
    ) -> BurnInStep {
        if let Some(sample) = sample {
            let keep = 1.0 - 1.0 / TRANSPORT_WINDOW;
            for c in 0..3 {
                let t = &mut self.transport;
                t.reflected[c] = t.reflected[c] * keep + sample.reflected[c];
                t.lookup[c] = t.lookup[c] * keep + sample.lookup[c];
            }
        }
        if accumulated {
            // The shortfall of this direction's light, under the lookups it read.
            self.shortfall_sum += self.shortfall();
            self.accumulated += 1;
        }
        if let Some(lambda) = self.transport() {
            for i in self.modelled..=index {
                let start = self.start.unwrap_or(u32::MAX);
                self.model
                    .step(lambda, decay_at(self.window, i, start) as f64);
            }
            self.modelled = index + 1;
        }
        // The trusted start: direction 1 read the lookups of one direction, which held 1 − λ
        // of the converged value, so it missed λ² of its light.
        let trusted =
            self.asked.is_none() && self.start == Some(1) && index + 1 == TRUST_DIRECTIONS;
        let start_shortfall = self.transport().map_or(0.0, |l| l * l);
        self.confirmed |= trusted && start_shortfall <= BURN_IN_TARGET_BIAS;
        if trusted && start_shortfall > BURN_IN_TARGET_BIAS {
            if !may_restart {
                self.cut = true;
                return BurnInStep::Continue;
            }
            self.start = None;
            self.shortfall_sum = 0.0;
            self.accumulated = 0;
            return BurnInStep::Restart;
        }
        BurnInStep::Continue
    }

    /// Directions of burn-in, once accumulation started.
    pub fn start(&self) -> Option<u32> {
        self.start
    }

    /// Directions accumulated so far.
    pub fn accumulated(&self) -> u32 {
        self.accumulated
    }

    /// Whether a cap ended the burn-in before the bias reached its target (or the loop
    /// ended before the directions on trust could confirm their start).
    pub fn was_cut(&self) -> bool {
        let unconfirmed = self.asked.is_none() && self.start == Some(1) && !self.confirmed;
        self.cut || unconfirmed
    }

    /// The estimated relative bias of the accumulated output from bounces that had not
    /// arrived: the mean shortfall over the accumulated directions.
    pub fn bias(&self) -> f64 {
        match self.accumulated {
            0 => 0.0,
            n => self.shortfall_sum / n as f64,
        }
    }

    /// The burn-in the bias target needs at the measured transport (for the warning of a cut
    /// burn-in); `None` when not known or beyond 10⁸ directions.
    pub fn wanted(&self) -> Option<u32> {
        burn_in_for(self.transport()?, self.window, 100_000_000)
    }
}

/// Lookup window of direction `index`: W through the burn-in, then growing with the
/// accumulated directions. By then every bounce is within 0.5 % of arriving, so a longer
/// memory costs little propagation, and it cuts what a short one adds: each lookup is a
/// ratio of a few directions' sums and counts, noisy and biased (a ratio's mean is not the
/// ratio of means). Cornell box at 256², against the CPU reference: 1.60 % → 1.22 % at 4096
/// directions, 1.98 % → 1.78 % at 1024, unchanged (4.2 %) at 256.
pub fn lookup_window_at(window: f32, index: u32, burn_in: u32) -> f32 {
    window.max(index.saturating_sub(burn_in) as f32 * LOOKUP_WINDOW_GROWTH)
}

/// Smallest decay a direction applies ([`Forgetting`]): a window of 1 (the last direction
/// alone) would forget everything a texel knew whenever a direction misses it; at 1/16 the
/// direction before still counts for 1/16 of the last.
pub const MIN_DECAY: f64 = 1.0 / 16.0;

/// How lookups forget, per direction rather than per visit. The resolve adds each
/// direction's sums to a texel's estimate with a weight that grows by 1/decay a direction
/// (the push constant `environment.w`), and never scales the old estimate: a texel's lookup,
/// the ratio of its weighted sums, then weighs each past direction by the decays since,
/// also over the directions that missed it. Decaying only on a visit made a texel that a
/// direction reaches one time in eight remember eight times as many directions as its
/// window, among them the early ones of a field still short of its bounces: a closed
/// furnace of albedo 0.9 (64² texels, 4 × 4 lookup cells of 0.13 fragments a direction)
/// read 28 % dark after 1024 directions, 0.9 % with the decay per direction.
///
/// The weights are relative to an epoch: before they outgrow the headroom f32 estimates
/// leave at the scene's brightness ([`Forgetting::room`]), the host scales every estimate
/// down by the last weight and a new epoch starts ([`Forgetting::next_epoch`]).
#[derive(Clone, Copy, Debug)]
pub struct Forgetting {
    /// log2 of the weight the last planned direction adds with.
    log2_weight: f64,
    /// Largest log2 weight an epoch reaches.
    limit: f64,
}

impl Forgetting {
    /// For sums in `fixed_point_bits` fraction bits at `resolution` ([`fixed_point_bits`],
    /// whose 2^(63 − bits) / resolution² bounds the radiance a lookup can see). An
    /// estimate holds that radiance times a texel's fragments over its window, taken here
    /// as below 2^28, times the weight: the weights stay below 2^(100 − log2 radiance),
    /// within f32's 2^128, and at most 2^24.
    pub fn new(fixed_point_bits: i32, resolution: u32) -> Self {
        let log2_brightest =
            63.0 - f64::from(fixed_point_bits) - 2.0 * f64::from(resolution.max(1)).log2();
        Self {
            log2_weight: 0.0,
            limit: (100.0 - log2_brightest).clamp(4.0, 24.0),
        }
    }

    /// How many more directions at lookup window `window` fit in this epoch (the window
    /// never falls below `window`, so no direction decays faster).
    pub fn room(&self, window: f32) -> usize {
        let per_direction = -(1.0 - 1.0 / f64::from(window.max(1.0)))
            .max(MIN_DECAY)
            .log2();
        ((self.limit - self.log2_weight) / per_direction).max(0.0) as usize
    }

    /// The weight direction `index` adds its sums with, at the decay [`decay_at`] gives it.
    pub fn weight(&mut self, window: f32, index: u32, burn_in: u32) -> f32 {
        let decay = f64::from(decay_at(window, index, burn_in)).max(MIN_DECAY);
        self.log2_weight -= decay.log2();
        self.log2_weight.exp2() as f32
    }

    /// Starts a new epoch: returns the factor every estimate must be multiplied by first.
    pub fn next_epoch(&mut self) -> f32 {
        let factor = (-self.log2_weight).exp2() as f32;
        self.log2_weight = 0.0;
        factor
    }
}

/// The estimate's decay for direction `index`: what the resolve multiplies the old estimate
/// by before adding the direction's sums.
pub fn decay_at(window: f32, index: u32, burn_in: u32) -> f32 {
    1.0 - 1.0 / lookup_window_at(window, index, burn_in)
}

/// Fixed-point fraction bits for the per-direction sums: as many as keep the largest
/// possible sum (every pixel of the window on one texel, at the largest radiance any
/// lookup can return) below 2^63. `max_source` bounds what a lookup can see before
/// reflection multiplies it: emission (when bundles carry it), the environment, and
/// albedo × the largest direct E/π. Negative for very bright scenes: the sums then count in
/// units of 2^-bits, so radiance up to [`MAX_RADIANCE`] stays exact to f32 precision rather
/// than saturating at 2^63 (it did at 9.2e18 when the bits stopped at 0).
pub fn fixed_point_bits(max_source: f64, max_albedo: f32, resolution: u32) -> i32 {
    let rho = max_albedo.min(0.999) as f64;
    let max_radiance = (max_source / (1.0 - rho)).max(1e-30);
    let max_fragments = (resolution as f64).powi(2);
    let bits = 63.0 - (max_radiance * max_fragments).log2().ceil();
    bits.clamp(-90.0, 40.0) as i32
}

/// The brightest radiance a bake accepts from any source (emission, environment, direct
/// E/π). The per-texel sums over many directions are f32 (`BINDING_ACCUM_SUM`): at 1e30 a
/// texel can gather a hundred fragments a direction for ten thousand directions and stay
/// below f32's 3.4e38.
pub const MAX_RADIANCE: f32 = 1e30;

/// [`fixed_point_bits`] for `scene` at `resolution`: what lookups can see is bounded by the
/// emission bundles carry (materials the direct pass does not sample), the environment and
/// albedo × the largest direct E/π.
pub fn fixed_point_bits_for(
    scene: &Scene,
    sampled_materials: &[bool],
    direct: Option<&[[f32; 4]]>,
    resolution: u32,
) -> i32 {
    let carried_emission = scene
        .instances
        .iter()
        .filter(|i| !sampled_materials[i.material])
        .map(|i| scene.materials[i.material].emission.max_element())
        .fold(0.0f32, f32::max);
    let max_direct = direct
        .unwrap_or(&[])
        .iter()
        .flat_map(|d| d[..3].iter().copied())
        .fold(0.0, f32::max);
    let max_source = carried_emission
        .max(scene.max_environment_radiance())
        .max(scene.max_albedo() * max_direct) as f64;
    fixed_point_bits(max_source, scene.max_albedo(), resolution)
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
    fn burn_in_brings_the_furnace_shortfall_below_target() {
        for albedo in [0.5f64, 0.9, 0.99] {
            for window in [1.0f32, 4.0, 8.0] {
                let k = burn_in_for(albedo, window, 1_000_000).unwrap();
                // Direction k reads lookups of k directions; it gathers ρ·(error) too little.
                let short = |n| albedo * furnace_lookup_error(albedo, window as f64, n);
                assert!(
                    short(k) <= BURN_IN_TARGET_BIAS && short(k - 1) > BURN_IN_TARGET_BIAS,
                    "albedo {albedo}, window {window}: burn-in {k} leaves {:.5}",
                    short(k)
                );
            }
        }
        assert_eq!(burn_in_for(0.0, 8.0, 10), Some(0));
        assert_eq!(burn_in_for(0.9999, 8.0, 1000), None);
        // The geometric rate alone gives ln(0.005/0.9) / ln(1 - 0.1/8) = 413; the EMA's weights
        // start at 0, so its first directions weigh more and it gets there sooner.
        assert_eq!(burn_in_for(0.9, 8.0, 10_000), Some(393));
    }

    /// Drives [`BurnIn`] with what the GPU measures in a furnace of albedo ρ (the lookups, and
    /// ρ × the lookups reflected) through `directions`, `capped` from `cap` on; returns the
    /// controller and the true mean shortfall of what accumulated.
    fn furnace_bake(albedo: f64, directions: u32, cap: u32, asked: Option<u32>) -> (BurnIn, f64) {
        let mut burn_in = BurnIn::new(8.0, asked);
        let (mut sum, mut weight) = (0.0f64, 0.0f64);
        let (mut shortfall, mut n) = (0.0f64, 0u32);
        for index in 0..directions {
            let capped = BurnInCap {
                directions: index >= cap,
                time: false,
            };
            let accumulate = burn_in.accumulates(index, capped);
            let y = if weight > 0.0 { sum / weight } else { 0.0 };
            let gathered = (1.0 - albedo) + albedo * y;
            let decay = decay_at(8.0, index, burn_in.start().unwrap_or(u32::MAX)) as f64;
            sum = sum * decay + gathered;
            weight = weight * decay + 1.0;
            if accumulate {
                shortfall += 1.0 - gathered;
                n += 1;
            }
            let sample = burn_in.measures(index).then_some(TransportSample {
                reflected: [albedo * y; 3],
                lookup: [y; 3],
            });
            if burn_in.after(index, sample, accumulate, true) == BurnInStep::Restart {
                (shortfall, n) = (0.0, 0);
            }
        }
        (burn_in, shortfall / n.max(1) as f64)
    }

    #[test]
    fn a_scene_that_cannot_bounce_burns_in_one_direction() {
        let (b, bias) = furnace_bake(0.0, 64, u32::MAX, None);
        assert_eq!(
            (b.start(), b.was_cut(), b.transport()),
            (Some(1), false, Some(0.0))
        );
        assert_eq!((b.bias(), bias), (0.0, 0.0));
    }

    #[test]
    fn a_furnace_runs_the_burn_in_its_albedo_needs_and_its_bias_is_known() {
        for albedo in [0.5, 0.9, 0.99] {
            let wanted = burn_in_for(albedo, 8.0, 1_000_000).unwrap();
            let (b, bias) = furnace_bake(albedo, wanted + 500, u32::MAX, None);
            assert_eq!(b.start(), Some(wanted), "albedo {albedo}");
            assert!((b.transport().unwrap() - albedo).abs() < 1e-12);
            assert!(!b.was_cut());
            assert!(bias > 0.0 && bias <= BURN_IN_TARGET_BIAS);
            assert!(
                (b.bias() / bias - 1.0).abs() < 1e-9,
                "{} vs {bias}",
                b.bias()
            );
        }
    }

    #[test]
    fn a_capped_burn_in_is_cut_and_says_its_bias() {
        let (b, bias) = furnace_bake(0.99, 1000, 500, None);
        assert_eq!(b.start(), Some(500));
        assert!(b.was_cut());
        assert_eq!(b.wanted(), burn_in_for(0.99, 8.0, 1_000_000));
        // The furnace at 0.99 after 500 directions still misses about a third of its light.
        assert!(bias > 0.1 && (b.bias() / bias - 1.0).abs() < 1e-9, "{bias}");
        // An asked burn-in is kept as asked, and its bias still estimated.
        let (b, bias) = furnace_bake(0.9, 300, u32::MAX, Some(100));
        assert_eq!((b.start(), b.was_cut()), (Some(100), false));
        assert!(bias > BURN_IN_TARGET_BIAS && (b.bias() / bias - 1.0).abs() < 1e-9);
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

    /// A texel's estimate under the per-direction weights equals the moving average that
    /// decays every direction, also for a texel reached only by some directions, across
    /// epochs; and no epoch's weight passes its limit.
    #[test]
    fn weights_forget_per_direction_across_epochs() {
        let window = 4.0f32;
        let mut forgetting = Forgetting::new(40, 256);
        let limit = forgetting.limit;
        // (sum, count) of a texel reached every third direction, both ways.
        let (mut lazy, mut direct) = ([0.0f64; 2], [0.0f64; 2]);
        let mut epochs = 0;
        for i in 0..400u32 {
            if forgetting.room(window) == 0 {
                let factor = f64::from(forgetting.next_epoch());
                lazy = lazy.map(|v| v * factor);
                epochs += 1;
            }
            let weight = f64::from(forgetting.weight(window, i, 100));
            assert!(
                weight.log2() <= limit + 1e-9,
                "weight {weight} past 2^{limit}"
            );
            let decay = f64::from(decay_at(window, i, 100));
            direct = direct.map(|v| v * decay);
            if i % 3 == 0 {
                let sample = [f64::from(i % 7), 1.0];
                for k in 0..2 {
                    lazy[k] += weight * sample[k];
                    direct[k] += sample[k];
                }
            }
            let (a, b) = (lazy[0] / lazy[1], direct[0] / direct[1]);
            assert!(
                (a - b).abs() < 1e-4 * b.abs().max(1.0),
                "direction {i}: {a} against {b}"
            );
        }
        assert!(epochs >= 2, "{epochs} epochs");
        // A window of 1 decays by MIN_DECAY, still a finite weight.
        let mut fast = Forgetting::new(40, 256);
        assert_eq!(fast.weight(1.0, 0, u32::MAX), (1.0 / MIN_DECAY) as f32);
    }

    #[test]
    fn lookup_window_grows_only_after_the_burn_in() {
        assert_eq!(lookup_window_at(8.0, 10, 100), 8.0);
        assert_eq!(lookup_window_at(8.0, 100 + 64, 100), 8.0);
        assert_eq!(lookup_window_at(8.0, 100 + 160, 100), 20.0);
        assert_eq!(decay_at(8.0, 0, 100), 0.875);
    }

    #[test]
    fn fixed_point_sums_cannot_overflow() {
        for (source, albedo, res) in [
            (1.0, 0.5, 256),
            (1e5, 0.99, 1024),
            (1e-3, 0.0, 64),
            (1e19, 0.5, 1024),
            (1e30, 0.9, 1024),
        ] {
            let bits = fixed_point_bits(source, albedo, res);
            let largest = source / (1.0 - albedo.min(0.999) as f64) * (res as f64).powi(2);
            assert!(
                largest * (bits as f64).exp2() < 2f64.powi(63),
                "{source} {albedo} {res}"
            );
            assert!(largest * (bits as f64 + 1.0).exp2() >= 2f64.powi(63) || bits == 40);
        }
    }
}
