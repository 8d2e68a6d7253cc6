//! Bakes of scenes with analytic answers, on the test device with validation on.

mod common;

use bundlebake::scene::library;

#[test]
fn open_sky_plane_sees_the_whole_environment() {
    let scene = common::scene(&library::open_sky(32), "open_sky");
    let out = common::bake_checked(&scene, &common::small(64, 128));
    let cmp = common::Comparison::constant(&out.lightmaps, 1.0);
    let common::Deviation {
        mean,
        worst,
        texels: n,
    } = cmp.deviation();
    eprintln!("open sky: mean {mean:.5}, worst relative deviation {worst:.5} over {n} texels");
    cmp.check(n > 500, format!("only {n} texels"));
    cmp.check(
        (mean - 1.0).abs() < 0.01,
        format!("mean E/pi {mean}, expected 1 within 1%"),
    );
    cmp.check(worst < 0.05, format!("a texel deviates by {worst} (> 5%)"));
}

#[test]
fn furnace_half_albedo_converges_to_two() {
    let scene = common::scene(&library::furnace(0.5, 1.0, 16), "furnace05");
    let out = common::bake_checked(&scene, &common::small(256, 128));
    let cmp = common::Comparison::constant(&out.lightmaps, 2.0);
    let common::Deviation {
        mean,
        worst,
        texels: n,
    } = cmp.deviation();
    eprintln!(
        "furnace 0.5: mean {mean:.5}, worst {worst:.2e}, {n} texels, burn-in {}",
        out.stats.burn_in
    );
    cmp.check(
        (mean - 2.0).abs() / 2.0 < 0.01,
        format!("mean {mean}, expected 2 within 1%"),
    );
    // Every texel, too: a closed furnace has no noise to speak of, only the burn-in's residual
    // bias and float rounding. Measured worst 7.4e-5, mean 6.5e-5 low (lavapipe, 256 directions, 128²
    // bundles, 24 texels); bound 1e-3 leaves room for other devices' rounding.
    cmp.check(worst < 1e-3, format!("worst texel off by {worst}"));
}

/// Albedo 0.9: E/π = 10. The paper's running-mean lookups would still be ~45% low after
/// 1024 directions; the EMA lookups with burn-in must be within 2%.
#[test]
fn furnace_high_albedo_converges_within_1024_directions() {
    let scene = common::scene(&library::furnace(0.9, 1.0, 16), "furnace09");
    let out = common::bake_checked(&scene, &common::small(1024, 64));
    let cmp = common::Comparison::constant(&out.lightmaps, 10.0);
    let common::Deviation {
        mean,
        worst,
        texels: n,
    } = cmp.deviation();
    eprintln!(
        "furnace 0.9: mean {mean:.4}, worst {worst:.4}, {n} texels, burn-in {}",
        out.stats.burn_in
    );
    cmp.check(
        (mean - 10.0).abs() / 10.0 < 0.02,
        format!("mean {mean}, expected 10 within 2%"),
    );
    cmp.check(worst < 0.03, format!("worst texel off by {worst}"));
}

/// A black square above a black floor under a white sky: E/π = 1 - F(point → square).
#[test]
fn occluder_shadow_matches_the_form_factor() {
    let scene = common::scene(&library::occluder(128), "occluder");
    let out = common::bake_checked(&scene, &common::small(2048, 256));
    // Floor texels within 0.15 m of the point under the square's centre.
    let cmp = common::Comparison::per_texel(&out.lightmaps, |map, x, y| {
        let p = common::texel_world_position(&scene, map, x, y)?;
        if map != 0 || p.y.abs() > 1e-4 || p.x.hypot(p.z) > 0.15 {
            return None;
        }
        Some([(1.0 - library::occluder_form_factor(p.x as f64, p.z as f64)) as f32; 3])
    });
    let common::Deviation {
        worst,
        texels: checked,
        ..
    } = cmp.deviation();
    eprintln!(
        "occluder: {checked} texels under the centre, worst relative error {worst:.4} (1-F = {:.4} at the centre)",
        1.0 - library::occluder_form_factor(0.0, 0.0)
    );
    cmp.check(checked >= 9, format!("only {checked} texels checked"));
    cmp.check(worst < 0.03, format!("worst relative error {worst} > 3%"));
}

/// The default scene bakes cleanly: finite, non-negative, nearly every covered texel reached.
#[test]
fn cornell_box_bakes_finite_and_covered() {
    let scene = common::scene(&library::cornell_box(), "cornell");
    let out = common::bake_checked(&scene, &common::small(64, 256));
    let lm = &out.lightmaps[0];
    assert!(lm.rgba.iter().all(|v| v.is_finite() && *v >= 0.0));
    let (covered, filled) = (lm.covered_texels(), out.stats.filled_texels[0]);
    assert!(covered > 10_000, "{covered} covered texels");
    assert!(
        (filled as f64) < 0.02 * covered as f64,
        "{filled} of {covered} covered texels got no fragment"
    );
    let brightest = lm.rgba.chunks_exact(4).map(|t| t[0]).fold(0.0f32, f32::max);
    // Nothing can receive more than a full hemisphere of the light's radiance (17 in red).
    assert!(
        brightest > 0.1 && brightest < 17.0,
        "brightest red texel {brightest}"
    );
}

/// Stratified against uniformly random bundle directions on the Cornell box: relative RMSE
/// against a converged (4096-direction) bake at 256 and 1024 directions. Stratification must
/// win at both counts.
#[test]
fn stratified_directions_beat_random_ones_on_the_cornell_box() {
    use bundlebake::bake::BakeSettings;
    use bundlebake::bake::Sampler;
    let scene = common::scene(&library::cornell_box(), "cornell_strat");
    let with = |directions: u32, sampler: Sampler, seed: u64| BakeSettings {
        sampler,
        seed,
        light_samples: 64,
        ..common::small(directions, 128)
    };
    let converged = common::bake_checked(&scene, &with(4096, Sampler::Stratified, 77));
    for directions in [256u32, 1024] {
        let error = |sampler| {
            let out = common::bake_checked(&scene, &with(directions, sampler, 3));
            common::Comparison::reference(&out.lightmaps, &converged.lightmaps).relative_rmse()
        };
        let (stratified, random) = (error(Sampler::Stratified), error(Sampler::Random));
        eprintln!(
            "cornell, {directions} directions: relative RMSE stratified {stratified:.4}, random {random:.4} (ratio {:.2})",
            random / stratified
        );
        assert!(
            random > stratified,
            "{directions} directions: random {random} vs stratified {stratified}"
        );
    }
}
