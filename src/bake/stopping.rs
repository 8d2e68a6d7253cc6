//! When the direction loop stops ([`StopReason`]), and the bake's own estimate of its error
//! that `--target-error` stops on.
//!
//! The estimate: the accumulated directions alternate between two independently randomized
//! replicates (`sampling::directions::in_odd_half`), which make two half-bakes; per texel,
//! their difference estimates the error of their mean (for independent halves of equal
//! weight, Var(mean) = Var(half)/2 = Var(difference)/4). The RMS over texels that both
//! halves reached, over the mean output (bundles + direct), is the relative RMSE of the
//! bundles' noise; the direct pass's own (fixed-sample) error is not in it. The halves share
//! their lookups, so they cannot see the bias of bounces that had not arrived: that part is
//! the burn-in model's ([`super::update::BurnIn::bias`]), and the two add in quadrature
//! ([`total_error`]), which is what `--target-error` stops on.

use std::time::Instant;

/// What ended the direction loop.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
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

    /// After a direction: whether the time budget is spent.
    pub fn out_of_time(&self) -> bool {
        self.time_budget
            .is_some_and(|b| self.spent_before + self.started.elapsed().as_secs_f64() >= b)
    }

    /// Whether half the time budget is spent (the burn-in gets no more than that).
    pub fn half_budget_spent(&self) -> bool {
        self.time_budget
            .is_some_and(|b| self.spent_before + self.started.elapsed().as_secs_f64() >= 0.5 * b)
    }

    /// The error to stop below, when it is due for a check after `accumulated` directions.
    pub fn error_check_due(&self, accumulated: u32) -> Option<f64> {
        self.target_error.filter(|_| {
            accumulated >= 2 * ERROR_CHECK_EVERY && accumulated % ERROR_CHECK_EVERY == 0
        })
    }
}

/// The whole estimated relative error: the replicates' noise and the bounce bias they cannot
/// see, in quadrature.
pub fn total_error(noise: f64, bias: f64) -> f64 {
    noise.hypot(bias)
}

/// The self-estimated relative RMSE from the accumulated sums `all` and the odd half's
/// `odd` (per texel: Σ radiance rgb, Σ count), over the texels marked `covered`, relative to
/// the mean output including `direct` E/π. `None` when no texel was reached by both halves.
pub fn estimate_error(
    all: &[[f64; 4]],
    odd: &[[f64; 4]],
    covered: &[bool],
    direct: Option<&[[f32; 4]]>,
) -> Option<f64> {
    let (mut squares, mut total, mut n) = (0.0f64, 0.0f64, 0usize);
    for i in 0..all.len() {
        let (all, odd) = (all[i], odd[i]);
        let even: [f64; 4] = std::array::from_fn(|k| all[k] - odd[k]);
        // Uncovered texels are not in the light maps (post-processing dilates over them),
        // but a fragment on a chart border whose UV rounds across a texel boundary lands
        // in one now and then: a few fragments per bake, whose halves differ wildly.
        if !covered[i] || odd[3] <= 0.0 || even[3] <= 0.5 {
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
    (n > 0 && total > 0.0).then(|| (squares / n as f64).sqrt() / (total / n as f64))
}

#[cfg(test)]
mod tests {
    use super::*;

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
        let e = estimate_error(&all, &odd, &[true; 4], None).unwrap();
        assert!((e - delta / m).abs() < 1e-12, "{e}");
        // Direct light raises the mean the error is relative to.
        let direct = vec![[2.0f32, 2.0, 2.0, 0.0]; 4];
        let e = estimate_error(&all, &odd, &[true; 4], Some(&direct)).unwrap();
        assert!((e - delta / (m + 2.0)).abs() < 1e-12, "{e}");
    }

    #[test]
    fn uncovered_or_one_sided_texels_are_left_out() {
        let all = vec![[20.0, 20.0, 20.0, 20.0], [5.0, 5.0, 5.0, 5.0]];
        let odd = vec![[20.0, 20.0, 20.0, 20.0], [0.0; 4]];
        assert_eq!(estimate_error(&all, &odd, &[true, true], None), None);
        assert_eq!(estimate_error(&all, &all, &[false, false], None), None);
    }

    #[test]
    fn error_checks_come_every_64_directions_from_128_on() {
        let rule = StoppingRule::new(None, Some(0.01), 0.0);
        let due: Vec<u32> = (1..=300)
            .filter(|&a| rule.error_check_due(a).is_some())
            .collect();
        assert_eq!(due, vec![128, 192, 256]);
        assert!(StoppingRule::new(None, None, 0.0)
            .error_check_due(128)
            .is_none());
        assert!(StoppingRule::new(Some(1.0), None, 2.0).out_of_time());
        assert!(!StoppingRule::new(Some(100.0), None, 0.0).out_of_time());
    }
}
