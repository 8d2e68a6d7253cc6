//! The iterative update (paper section 2.2) and its bias: how lookups remember past
//! directions, when the output starts accumulating, and the fixed point the per-direction
//! sums are added in.
//!
//! Bounces. Lookups read each texel's current irradiance estimate, so light keeps bouncing
//! as directions progress. The paper's estimate is the running mean over all directions so
//! far; in a closed scene its error then decays only like n^-(1-ρ) (half of the answer is
//! still missing after 1024 directions at ρ = 0.9, the bias of its eq. 1). We instead let
//! lookups read an exponential moving average over the last ≈ W directions (`lookup_window`;
//! the decay 1 − 1/W is applied in `glsl/resolve.comp`), which moves each bounce forward
//! within W directions, and start the output accumulation after a burn-in long enough for
//! the remaining bias to fall below 0.5 % ([`burn_in_for`]). After that the window grows
//! with the accumulated directions ([`lookup_window_at`]), which takes the short window's
//! noise out of the lookups. The output itself is the plain mean over the accumulated
//! directions.
//!
//! Fixed point. Per-direction sums are added as 64-bit fixed point (two 32-bit words), so
//! their value does not depend on the order of the atomic adds: the same seed gives
//! bit-identical light maps. [`fixed_point_bits`] picks the fraction bits per scene.

use crate::scene::Scene;

/// Relative bias left in the lookups when accumulation starts.
pub const BURN_IN_TARGET_BIAS: f64 = 0.005;

/// After the burn-in, the lookup window grows by this many directions per accumulated one.
pub const LOOKUP_WINDOW_GROWTH: f32 = 0.125;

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

/// The burn-in a bake runs, and the one it would have wanted when that was capped.
///
/// `bounce_albedo` is the largest albedo when bounces run (else no burn-in is needed);
/// `asked` is `--burn-in`. Without it the burn-in is capped at half the directions, so at
/// least half of them accumulate; it always leaves one direction to accumulate.
pub fn plan_burn_in(
    bounce_albedo: Option<f32>,
    window: f32,
    directions: u32,
    asked: Option<u32>,
) -> (u32, Option<u32>) {
    let wanted = bounce_albedo.map_or(0, |albedo| burn_in_for(albedo, window));
    let cap = directions / 2;
    let burn_in = asked
        .unwrap_or(wanted.min(cap))
        .min(directions.saturating_sub(1));
    let capped = (asked.is_none() && wanted > cap).then_some(wanted);
    (burn_in, capped)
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

    #[test]
    fn burn_in_is_capped_at_half_the_directions_unless_asked() {
        let wanted = burn_in_for(0.9, 8.0);
        // ln(0.005) / ln(1 - 0.1/8) = 421.2 (the first-order W·ln(200)/(1-ρ) gives 423.9).
        assert_eq!(wanted, 422);
        assert_eq!(plan_burn_in(Some(0.9), 8.0, 400, None), (200, Some(wanted)));
        assert_eq!(plan_burn_in(Some(0.9), 8.0, 2000, None), (wanted, None));
        assert_eq!(plan_burn_in(Some(0.9), 8.0, 400, Some(300)), (300, None));
        // An asked burn-in still leaves one direction to accumulate.
        assert_eq!(plan_burn_in(Some(0.9), 8.0, 10, Some(50)), (9, None));
        assert_eq!(plan_burn_in(None, 8.0, 400, None), (0, None));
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
