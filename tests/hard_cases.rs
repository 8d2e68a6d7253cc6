//! Numerically hard cases: each must stay finite and within an explicit bound.

mod common;

use bundlebake::bake::BakeSettings;
use bundlebake::scene::library;

/// A 1 cm² light of radiance 1e5 half a metre above a dim floor (albedo 0.2): no NaN or Inf
/// anywhere, and the floor below within 5 % of the analytic small-source value.
#[test]
fn tiny_very_bright_emitter_stays_finite_and_accurate() {
    let side = 0.01;
    let radiance = 1e5;
    let scene = common::scene(
        &library::small_emitter_with(side, radiance, 0.2, 64),
        "tiny_bright",
    );
    let out = common::bake_checked(
        &scene,
        &BakeSettings {
            light_samples: 64,
            ..common::small(128, 256)
        },
    );
    let lm = &out.lightmaps[0];
    assert!(
        lm.rgba.iter().all(|v| v.is_finite()),
        "NaN or Inf in the light map"
    );
    let (mut worst, mut checked) = (0.0f64, 0);
    for y in 0..lm.height {
        for x in 0..lm.width {
            let Some(p) = common::texel_world_position(&scene, 0, x, y) else {
                continue;
            };
            if p.y.abs() > 1e-4 || p.x.hypot(p.z) > 0.5 {
                continue;
            }
            let expected = radiance as f64
                * library::parallel_square_form_factor(
                    p.x as f64,
                    p.z as f64,
                    side as f64,
                    library::SMALL_EMITTER_HEIGHT as f64,
                );
            let got = lm.texel(x, y)[0] as f64;
            worst = worst.max((got - expected).abs() / expected);
            checked += 1;
        }
    }
    eprintln!(
        "tiny bright emitter: {checked} floor texels within 0.5 m, worst relative error {worst:.5}"
    );
    assert!(checked > 300);
    assert!(worst < 0.05, "worst relative error {worst}");
}

/// Furnace of albedo 0.99: E/π = 100. The iterative scheme's bias goes like ρ^i, so this
/// needs the EMA lookups and a burn-in of W·ln(200)/(1−ρ) directions (W = 2: 1060).
#[test]
fn furnace_albedo_099_reaches_one_hundred() {
    let scene = common::scene(&library::furnace(0.99, 1.0, 16), "furnace099");
    let out = common::bake_checked(
        &scene,
        &BakeSettings {
            lookup_window: 2.0,
            ..common::small(2400, 64)
        },
    );
    let (mean, worst, n) = common::deviation(&out, 100.0);
    eprintln!(
        "furnace 0.99: mean {mean:.3}, worst {worst:.4}, {n} texels, burn-in {} of {} directions",
        out.stats.burn_in, out.stats.directions
    );
    assert!(out.plan.burn_in_wanted.is_none(), "burn-in was capped");
    assert!((mean - 100.0).abs() / 100.0 < 0.03, "mean {mean}");
    assert!(worst < 0.05, "worst texel {worst}");
}
