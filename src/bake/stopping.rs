//! When the direction loop stops ([`StopReason`]), and the bake's own estimate of its error
//! that `--target-error` stops on.
//!
//! The estimate: the accumulated directions alternate between two independently randomized
//! replicates (`sampling::directions::in_odd_half`), which make two half-bakes; per texel,
//! their difference estimates the error of their mean (for independent halves of equal
//! weight, Var(mean) = Var(half)/2 = Var(difference)/4). Each half is finished as the output
//! is (chart neighbours as a prior, holes filled), so texels that one half missed count
//! too. The RMS over texels, over the mean output (bundles + direct), is the relative RMSE
//! of the bundles' noise. The direct pass's light samples come in two independent halves too
//! ([`super::lights::emitter_halves`]), which give its noise on the same scale; it does not
//! fall with directions. The bundle halves share their lookups, so they cannot see the bias
//! of bounces that had not arrived: that part is the burn-in model's
//! ([`super::update::BurnIn::bias`]). The three add in quadrature ([`total_error`]), which
//! is what `--target-error` stops on.

use std::time::Instant;

use super::post;

/// What ended the direction loop.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum StopReason {
    /// All `--directions` ran.
    #[default]
    DirectionCount,
    /// The self-estimated error fell below `--target-error`.
    TargetError,
    /// `--time-budget` ran out.
    TimeBudget,
    /// SIGINT/SIGTERM ([`super::interrupt`]); the command line writes nothing then.
    Interrupted,
}

impl StopReason {
    /// As printed and written to the manifest.
    pub fn name(self) -> &'static str {
        match self {
            Self::DirectionCount => "direction count",
            Self::TargetError => "target error",
            Self::TimeBudget => "time budget",
            Self::Interrupted => "interrupt",
        }
    }
}

impl std::fmt::Display for StopReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Accumulated directions between self-estimated error checks under `--target-error`.
pub const ERROR_CHECK_EVERY: u32 = 64;

/// The stopping rules of one bake's direction loop.
pub struct StoppingRule {
    started: Instant,
    /// Bake seconds spent before the loop (the direct pass), which count against the budget.
    spent_before: f64,
    time_budget: Option<f64>,
    target_error: Option<f64>,
}

impl StoppingRule {
    pub fn new(time_budget: Option<f64>, target_error: Option<f64>, spent_before: f64) -> Self {
        Self {
            started: Instant::now(),
            spent_before,
            time_budget,
            target_error,
        }
    }

    /// After a direction: whether the time budget is spent, keeping `reserve` seconds of it
    /// for what runs after the loop (the lookups' bias probe).
    pub fn out_of_time_keeping(&self, reserve: f64) -> bool {
        self.time_budget
            .is_some_and(|b| self.spent_before + self.loop_seconds() >= (b - reserve).max(0.5 * b))
    }

    /// Seconds since the loop started.
    pub fn loop_seconds(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    /// Whether half the time budget is spent (the burn-in gets no more than that).
    pub fn half_budget_spent(&self) -> bool {
        self.time_budget
            .is_some_and(|b| self.spent_before + self.started.elapsed().as_secs_f64() >= 0.5 * b)
    }

    /// The error to stop below, when it is due for a check: every [`ERROR_CHECK_EVERY`]
    /// accumulated directions from twice that on, i.e. when a batch of directions took the
    /// count from `before` to `after` across such a multiple.
    pub fn error_check_due(&self, before: u32, after: u32) -> Option<f64> {
        self.target_error.filter(|_| {
            after >= 2 * ERROR_CHECK_EVERY && after / ERROR_CHECK_EVERY > before / ERROR_CHECK_EVERY
        })
    }
}

/// The whole estimated relative error: the bundle replicates' noise, the bounce bias they
/// cannot see and the direct pass's noise, in quadrature.
pub fn total_error(noise: f64, bias: f64, direct_noise: f64) -> f64 {
    noise.hypot(bias).hypot(direct_noise)
}

/// What the bundles' part (noise and bias) must fall below for the whole to reach `target`,
/// given the direct pass's fixed noise; at least half the target, so that a direct part near
/// or above it (which more directions cannot lower) does not keep the loop running for ever.
pub fn bundles_target(target: f64, direct_noise: f64) -> f64 {
    (target * target - direct_noise * direct_noise)
        .max(0.0)
        .sqrt()
        .max(0.5 * target)
}

/// The direct pass's part of the output, as the estimate needs it.
#[derive(Clone, Copy)]
pub struct DirectPart<'a> {
    /// E/π per texel (rgb).
    pub e_over_pi: &'a [[f32; 4]],
    /// Per texel, the variance of its light-sample estimate ([`super::direct::DirectLight`]).
    pub variance: Option<&'a [f32]>,
}

/// The self-estimate's parts that the sums themselves give, each a relative RMSE over the
/// same texels and mean.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NoiseEstimate {
    /// The bundle replicates' noise.
    pub bundles: f64,
    /// The bias that the chart neighbours' prior gives sparse texels ([`post::NEIGHBOUR_PRIOR_FRAGMENTS`]),
    /// which both halves share: per texel w/(n + w)·(m_neighbours − m), with
    /// (m_neighbours − m)² estimated by the product of the two halves' deviations from the
    /// neighbours' mean (their noise is independent, so it does not count).
    pub sparse: f64,
    /// The direct pass's light samples' (`None` without two halves of samples).
    pub direct: Option<f64>,
}

impl NoiseEstimate {
    /// The whole estimate with the bias `bias` the sums cannot show (bounces, lookups;
    /// [`total_error`]).
    pub fn total(&self, bias: f64) -> f64 {
        total_error(
            self.bundles,
            bias.hypot(self.sparse),
            self.direct.unwrap_or(0.0),
        )
    }

    /// Whether `--target-error` `target` may stop the loop: the bundles' part (noise, the
    /// sparse texels' bias and `bias`) is below what the direct part leaves of it
    /// ([`bundles_target`]).
    pub fn meets(&self, target: f64, bias: f64) -> bool {
        let bundles = self.bundles.hypot(self.sparse).hypot(bias);
        bundles < bundles_target(target, self.direct.unwrap_or(0.0))
    }
}

/// The self-estimated noise from the accumulated sums `all` and the odd half's `odd` (per
/// texel: Σ radiance rgb, Σ count), over the texels marked `covered`, relative to the mean
/// output including the `direct` part. The texels are those of the light maps `maps`
/// (width, height) one after the other. Each half is finished as the output is
/// ([`post::bundle_values`]: chart neighbours as a prior, holes filled), so a texel that
/// only one half reached (a sliver of a chart: a few fragments in a whole bake) still
/// counts, with the difference its output would show. `None` when no texel has a value in
/// both halves.
pub fn estimate_error(
    all: &[[f64; 4]],
    odd: &[[f64; 4]],
    covered: &[bool],
    maps: &[(usize, usize)],
    direct: Option<DirectPart>,
) -> Option<NoiseEstimate> {
    let even = even_half(all, odd);
    let (mut squares, mut direct_squares, mut total, mut n) = (0.0f64, 0.0f64, 0.0f64, 0usize);
    let mut sparse_squares = 0.0f64;
    let mut offset = 0;
    for &(width, height) in maps {
        let range = offset..offset + width * height;
        offset = range.end;
        let mask = &covered[range.clone()];
        let (odd_values, _) = post::bundle_values(width, height, &odd[range.clone()], mask);
        let (even_values, _) = post::bundle_values(width, height, &even[range.clone()], mask);
        let map_all = &all[range.clone()];
        for (t, i) in range.enumerate() {
            let (Some(o), Some(e)) = (odd_values[t], even_values[t]) else {
                continue;
            };
            sparse_squares += sparse_bias_square(width, height, map_all, mask, t, odd[i], even[i]);
            let d = direct.map_or([0.0; 4], |d| d.e_over_pi[i]);
            if let Some(variance) = direct.and_then(|d| d.variance) {
                direct_squares += 3.0 * f64::from(variance[i]);
            }
            // Var(mean of both) = Var(difference) · w₁w₂/(w₁+w₂)², each half weighted by its
            // fragments and the prior's.
            let (w_odd, w_even) = (
                odd[i][3] + post::NEIGHBOUR_PRIOR_FRAGMENTS,
                even[i][3] + post::NEIGHBOUR_PRIOR_FRAGMENTS,
            );
            let share = w_odd * w_even / ((w_odd + w_even) * (w_odd + w_even));
            for k in 0..3 {
                let difference = f64::from(e[k]) - f64::from(o[k]);
                squares += share * difference * difference;
                total += (w_odd * f64::from(o[k]) + w_even * f64::from(e[k])) / (w_odd + w_even)
                    + d[k] as f64;
                n += 1;
            }
        }
    }
    let mean = total / n as f64;
    (n > 0 && total > 0.0).then(|| NoiseEstimate {
        bundles: (squares / n as f64).sqrt() / mean,
        sparse: (sparse_squares.max(0.0) / n as f64).sqrt() / mean,
        direct: direct
            .and_then(|d| d.variance)
            .map(|_| (direct_squares / n as f64).sqrt() / mean),
    })
}

/// Texel `t`'s part (summed over rgb) of the sparse texels' squared bias ([`NoiseEstimate::sparse`]):
/// its prior's weight squared times the product of the halves' (`odd`, `even` sums)
/// deviations from its chart neighbours' pooled mean, over the map's sums `all`. 0 where a
/// half missed the texel or it has no covered neighbour reached.
fn sparse_bias_square(
    width: usize,
    height: usize,
    all: &[[f64; 4]],
    covered: &[bool],
    t: usize,
    odd: [f64; 4],
    even: [f64; 4],
) -> f64 {
    if odd[3] <= 0.0 || even[3] <= 0.0 {
        return 0.0;
    }
    let mut pool = [0.0f64; 4];
    for j in post::neighbours(width, height, t).filter(|&j| covered[j]) {
        for k in 0..4 {
            pool[k] += all[j][k];
        }
    }
    if pool[3] <= 0.0 {
        return 0.0;
    }
    let w = post::NEIGHBOUR_PRIOR_FRAGMENTS;
    let share = w / (all[t][3] + w);
    (0..3)
        .map(|k| {
            let neighbours = pool[k] / pool[3];
            share * share * (neighbours - odd[k] / odd[3]) * (neighbours - even[k] / even[3])
        })
        .sum()
}

/// The even replicate's sums, from all of them and the odd replicate's (clamped at 0
/// against float rounding).
pub fn even_half(all: &[[f64; 4]], odd: &[[f64; 4]]) -> Vec<[f64; 4]> {
    all.iter()
        .zip(odd)
        .map(|(a, o)| std::array::from_fn(|k| (a[k] - o[k]).max(0.0)))
        .collect()
}

/// The direct pass's noise over the `covered` texels, relative to its mean, for a bake that
/// is direct light alone (no bundles ran).
pub fn direct_only_error(direct: DirectPart, covered: &[bool]) -> Option<f64> {
    let variance = direct.variance?;
    let (mut squares, mut total, mut n) = (0.0f64, 0.0f64, 0usize);
    for (i, e) in direct.e_over_pi.iter().enumerate() {
        if covered[i] {
            squares += f64::from(variance[i]);
            total += e[..3].iter().map(|&c| f64::from(c)).sum::<f64>() / 3.0;
            n += 1;
        }
    }
    (n > 0 && total > 0.0).then(|| (squares / n as f64).sqrt() / (total / n as f64))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A texel of two fragments at 0 between two of 1000 at 1: the prior (4 fragments of the
    /// neighbours' mean) pulls it 4/6 of the way to 1, which both halves share. The sparse
    /// part is that pull's RMS over the three texels' channels, relative to the mean of the
    /// halves' finished values ((2 · 500/504 + 4/5) / 3), worked out by hand here.
    #[test]
    fn a_sparse_texel_pulled_by_its_neighbours_counts_as_bias() {
        let lit = |n: f64| [n, n, n, n];
        let all = vec![lit(1000.0), [0.0, 0.0, 0.0, 2.0], lit(1000.0)];
        let odd = vec![lit(500.0), [0.0, 0.0, 0.0, 1.0], lit(500.0)];
        let e = estimate_error(&all, &odd, &[true; 3], &[(3, 1)], None).unwrap();
        // The dark texel: 3 channels of (4/6)² · (1 − 0)²; the lit ones: 3 of (4/1004)².
        let squares = 3.0 * (4.0f64 / 6.0).powi(2) + 2.0 * 3.0 * (4.0f64 / 1004.0).powi(2);
        let mean = (2.0 * 500.0 / 504.0 + 0.8) / 3.0;
        let expected = (squares / 9.0).sqrt() / mean;
        assert!(
            (e.sparse - expected).abs() < 1e-6 * expected,
            "{e:?} against {expected}"
        );
        // Texels of many fragments each, equal halves: no pull, no noise.
        let flat = vec![lit(1000.0); 3];
        let e = estimate_error(&flat, &[lit(500.0); 3], &[true; 3], &[(3, 1)], None).unwrap();
        assert_eq!((e.sparse, e.bundles), (0.0, 0.0));
    }

    /// Two halves of equal weight at m − δ and m + δ: per channel the variance estimate is
    /// (n₁n₂/(n₁+n₂)²)·(2δ)² = δ², so the relative estimate is δ/m.
    #[test]
    fn equal_halves_off_by_delta_give_delta_over_mean() {
        let (m, delta) = (2.0f64, 0.1f64);
        // Each half has weight 10: odd sums (m - δ)·10, even (m + δ)·10.
        let odd = vec![
            [
                (m - delta) * 10.0,
                (m - delta) * 10.0,
                (m - delta) * 10.0,
                10.0
            ];
            4
        ];
        let all = vec![[m * 20.0, m * 20.0, m * 20.0, 20.0]; 4];
        // The halves' finished values are f32, as the light maps are.
        let e = estimate_error(&all, &odd, &[true; 4], &[(4, 1)], None).unwrap();
        assert!((e.bundles - delta / m).abs() < 1e-6, "{e:?}");
        assert_eq!(e.direct, None);
        // Direct light raises the mean the error is relative to, and its own variance
        // (0.01 per texel: a standard deviation of 0.1) is on the same scale.
        let direct = vec![[2.0f32, 2.0, 2.0, 0.0]; 4];
        let variance = vec![0.01f32; 4];
        let part = DirectPart {
            e_over_pi: &direct,
            variance: Some(&variance),
        };
        let e = estimate_error(&all, &odd, &[true; 4], &[(4, 1)], Some(part)).unwrap();
        assert!((e.bundles - delta / (m + 2.0)).abs() < 1e-6, "{e:?}");
        assert!((e.direct.unwrap() - 0.1 / (m + 2.0)).abs() < 1e-7, "{e:?}");
        let alone = direct_only_error(part, &[true; 4]).unwrap();
        assert!((alone - 0.1 / 2.0).abs() < 1e-7, "{alone}");
    }

    /// The bundles' share of the target leaves room for the direct part, but never less
    /// than half the target.
    #[test]
    fn bundles_target_leaves_room_for_the_direct_noise() {
        assert!((bundles_target(0.01, 0.0) - 0.01).abs() < 1e-15);
        assert!((bundles_target(0.05, 0.03) - 0.04).abs() < 1e-12);
        assert_eq!(bundles_target(0.01, 0.02), 0.005);
        assert!((total_error(0.03, 0.0, 0.04) - 0.05).abs() < 1e-15);
    }

    /// A texel that only one half reached counts, with the value its half-bake would show
    /// (the neighbour's); uncovered texels never count.
    #[test]
    fn one_sided_texels_count_with_their_filled_half_and_uncovered_ones_do_not() {
        // Texel 0: value 1 in both halves; texel 1: only the even half reached it.
        let odd = vec![[10.0, 10.0, 10.0, 10.0], [0.0; 4]];
        let agreeing = vec![[20.0, 20.0, 20.0, 20.0], [5.0, 5.0, 5.0, 5.0]];
        let e = estimate_error(&agreeing, &odd, &[true, true], &[(2, 1)], None).unwrap();
        assert_eq!(e.bundles, 0.0, "every half-value is 1: {e:?}");
        // Texel 1 reads 3 in the even half and 1 (its neighbour's) in the odd one.
        let differing = vec![[20.0, 20.0, 20.0, 20.0], [15.0, 15.0, 15.0, 5.0]];
        let e = estimate_error(&differing, &odd, &[true, true], &[(2, 1)], None).unwrap();
        assert!(
            e.bundles > 0.1,
            "the one-sided texel's difference is left out: {e:?}"
        );
        let none = estimate_error(&differing, &odd, &[false, false], &[(2, 1)], None);
        assert_eq!(none, None);
    }

    #[test]
    fn error_checks_come_every_64_directions_from_128_on() {
        let rule = StoppingRule::new(None, Some(0.01), 0.0);
        let due: Vec<u32> = (1..=300)
            .filter(|&a| rule.error_check_due(a - 1, a).is_some())
            .collect();
        assert_eq!(due, vec![128, 192, 256]);
        // A batch that crosses a multiple triggers the check; one that stays between does not.
        assert!(rule.error_check_due(120, 136).is_some());
        assert!(rule.error_check_due(129, 191).is_none());
        assert!(StoppingRule::new(None, None, 0.0)
            .error_check_due(127, 128)
            .is_none());
        assert!(StoppingRule::new(Some(1.0), None, 2.0).out_of_time_keeping(0.0));
        assert!(!StoppingRule::new(Some(100.0), None, 0.0).out_of_time_keeping(0.0));
    }

    /// The loop keeps `reserve` seconds of the budget for the bias probe, but never more
    /// than half of it.
    #[test]
    fn the_budget_keeps_room_for_what_follows_the_loop() {
        // 60 of 100 seconds spent: out with 45 s kept, not with 30.
        let rule = StoppingRule::new(Some(100.0), None, 60.0);
        assert!(!rule.out_of_time_keeping(30.0));
        assert!(rule.out_of_time_keeping(45.0));
        // A reserve past half the budget keeps only half: 40 s spent are inside it.
        assert!(!StoppingRule::new(Some(100.0), None, 40.0).out_of_time_keeping(90.0));
        assert!(rule.out_of_time_keeping(90.0));
    }
}
