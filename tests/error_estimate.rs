//! The bake's self-estimated error (two random half-bakes) against the error it really has,
//! and the stopping rules built on it.

mod common;

use bundlebake::bake::{BakeOutput, BakeSettings, StopReason};
use bundlebake::scene::library;

/// Estimated relative RMSE within a factor of 2 of the measured one (against a converged
/// bake with another seed), on the occluder (sky light) and on the Cornell box.
#[test]
fn self_estimated_error_tracks_the_measured_error() {
    for (name, builder, converged_directions, direct) in [
        ("occluder", library::occluder(32), 8192u32, true),
        ("cornell", library::cornell_box(), 4096, false),
    ] {
        let scene = common::scene(&builder, &format!("estimate_{name}"));
        let with = |directions: u32, seed: u64| BakeSettings {
            seed,
            direct_light: direct,
            ..common::small(directions, 128)
        };
        let converged = common::bake_checked(&scene, &with(converged_directions, 99));
        for directions in [256u32, 1024] {
            let out = common::bake_checked(&scene, &with(directions, 1));
            let cmp = common::Comparison::reference(&out.lightmaps, &converged.lightmaps);
            let measured = cmp.relative_rmse();
            let estimated = out.stats.estimated_rel_rmse.expect("an estimate");
            eprintln!("{name}, {directions} directions: estimated {estimated:.4}, measured {measured:.4} (ratio {:.2})", estimated / measured);
            cmp.check(
                estimated > 0.5 * measured && estimated < 2.0 * measured,
                format!(
                    "{name}, {directions} directions: estimated {estimated}, measured {measured}"
                ),
            );
        }
    }
}

/// With the direct pass on, bundles carry only reflected light and the self-estimate must
/// still match the bake's noise, measured as the spread between two seeds (RMS difference
/// / √2), within 25 %, at a bundle resolution where some border fragments stray into gutter
/// texels (uncovered, so not part of the light map; counting them made the estimate 1.4–1.7×
/// too high here, and 2.7–3.6× at 512²).
#[test]
fn self_estimate_matches_the_seed_spread_with_the_direct_pass() {
    let scene = common::scene(&library::cornell_box(), "estimate_direct");
    let with = |seed: u64| BakeSettings {
        seed,
        ..common::small(1024, 256)
    };
    let a = common::bake_checked(&scene, &with(1));
    let b = common::bake_checked(&scene, &with(2));
    let spread = seed_spread(&a, &b);
    for out in [&a, &b] {
        let what = "cornell, direct pass, 256², 1024 directions";
        check_against_spread(what, out, spread, (0.8, 1.25));
    }
}

/// The noise of one bake from two that differ only in seed: RMS difference / √2, relative.
fn seed_spread(a: &BakeOutput, b: &BakeOutput) -> f64 {
    common::Comparison::reference(&a.lightmaps, &b.lightmaps).relative_rmse() / 2f64.sqrt()
}

/// Checks `out`'s self-estimate within `bounds` (factors) of `spread`; returns it.
fn check_against_spread(what: &str, out: &BakeOutput, spread: f64, bounds: (f64, f64)) -> f64 {
    let estimated = out.stats.estimated_rel_rmse.expect("an estimate");
    eprintln!(
        "{what}: estimated {estimated:.5}, seed spread {spread:.5} (ratio {:.2})",
        estimated / spread
    );
    assert!(
        estimated > bounds.0 * spread && estimated < bounds.1 * spread,
        "{what}: estimated {estimated}, seed spread {spread}"
    );
    estimated
}

/// The direct pass's own noise (two independent halves of its light samples) against the
/// spread between seeds, on the Cornell box with black walls, where the direct pass is the
/// whole bake (256 light samples, seeds 1-6, spread from the pairs (1, 2), (3, 4), (5, 6)).
/// One pair of halves is a noisy measure: every texel sees the same samples, so their errors
/// are one pattern, and here it read 0.75-1.9 of the spread (on a lone small emitter, whose
/// error is a single smooth field, 0.2-5). Each estimate must be within [0.4, 2.5] of the
/// spread, and their mean within [0.67, 1.5] (it was 1.16).
#[test]
fn direct_noise_estimate_tracks_the_seed_spread() {
    let mut scene = common::scene(&library::cornell_box(), "estimate_direct_noise");
    for m in &mut scene.materials {
        m.albedo = glam::Vec3::ZERO;
    }
    let bakes: Vec<_> = (1..=6u64)
        .map(|seed| {
            common::bake_checked(
                &scene,
                &BakeSettings {
                    seed,
                    ..common::small(1, 64)
                },
            )
        })
        .collect();
    let (mut estimates, mut spreads) = (0.0, 0.0);
    for pair in bakes.chunks(2) {
        let spread = seed_spread(&pair[0], &pair[1]);
        spreads += spread;
        for out in pair {
            let estimated = check_against_spread("direct light alone", out, spread, (0.4, 2.5));
            assert_eq!(out.stats.estimated_direct_noise, Some(estimated));
            estimates += estimated;
        }
    }
    let ratio = (estimates / 6.0) / (spreads / 3.0);
    eprintln!("mean estimate / mean seed spread: {ratio:.2}");
    assert!(ratio > 0.67 && ratio < 1.5, "mean ratio {ratio}");
}

/// `--target-error` stops once the estimate is below it; `--time-budget` stops on time; the
/// statistics say which rule ended the bake. No bound on wall time (no test asserts on it: it
/// depends on the machine and its load); the time budget shows in the stop reason and in a
/// direction count between one and fewer than asked.
#[test]
fn stopping_rules_end_the_bake_and_say_why() {
    let scene = common::scene(&library::occluder(32), "stopping");
    let target = common::bake_checked(
        &scene,
        &BakeSettings {
            target_error: Some(0.004),
            ..common::small(8192, 128)
        },
    );
    let s = &target.stats;
    eprintln!(
        "target 0.4 %: stopped by {} after {} directions, estimate {:?}",
        s.stopped_by, s.directions, s.estimated_rel_rmse
    );
    assert_eq!(s.stopped_by, StopReason::TargetError);
    assert!(s.directions < 8192 && s.directions >= 128);
    assert!(s.estimated_rel_rmse.unwrap() < 0.004);

    let timed = common::bake_checked(
        &scene,
        &BakeSettings {
            time_budget: Some(0.5),
            ..common::small(100_000, 128)
        },
    );
    eprintln!(
        "budget 0.5 s: stopped by {} after {} directions in {:.2} s",
        timed.stats.stopped_by, timed.stats.directions, timed.stats.seconds
    );
    assert_eq!(timed.stats.stopped_by, StopReason::TimeBudget);
    assert!(
        timed.stats.directions >= 1 && timed.stats.directions < 100_000,
        "{} directions",
        timed.stats.directions
    );

    let full = common::bake_checked(&scene, &common::small(64, 128));
    assert_eq!(full.stats.stopped_by, StopReason::DirectionCount);
    assert_eq!(full.stats.directions, 64);
}

/// Mean E/π over the covered texels of every map.
fn mean_of(maps: &[bundlebake::io::Image]) -> f64 {
    let values: Vec<f64> = maps
        .iter()
        .flat_map(|m| {
            m.rgba
                .chunks_exact(4)
                .filter(|t| t[3] > 0.0)
                .map(|t| t[0] as f64)
        })
        .collect();
    values.iter().sum::<f64>() / values.len() as f64
}

/// A convex cube of albedo 1 under a white sky: no light it gathers comes off another
/// surface, so the measured transport is 0 and the burn-in is the one direction no lookup
/// precedes (the largest-albedo rule asked for 42 million here); every texel sees the whole
/// sky, E/π = 1.
#[test]
fn a_convex_object_burns_in_one_direction() {
    use bundlebake::scene::builder::{
        box_faces, chart_quads, MaterialDesc, NodeDesc, SceneBuilder,
    };
    let mut s = SceneBuilder::new();
    let white = s.material(MaterialDesc::diffuse("white", [1.0; 3]));
    let faces = box_faces(glam::Vec3::ZERO, glam::Vec3::splat(0.5));
    let g = chart_quads(&[faces], 16, library::GUTTER_TEXELS).unwrap();
    let mesh = s.mesh(g[0].to_mesh("cube", white));
    s.node(NodeDesc::new("cube", Some(mesh)).with_lightmap("cube", 16));
    s.environment([1.0; 3]);
    let scene = common::scene(&s, "convex_cube");
    let out = common::bake_checked(&scene, &common::small(128, 64));
    let st = &out.stats;
    eprintln!(
        "convex cube, albedo 1: burn-in {}, transport {:?}, bias {:?}",
        st.burn_in, st.transport, st.estimated_bias
    );
    assert_eq!((st.burn_in, st.burn_in_cut), (1, false));
    // Lines that graze an edge can pair fragments of two faces: a trace of transport.
    assert!(st.transport.unwrap() < 1e-3);
    assert_eq!(st.estimated_bias, Some(0.0));
    assert_eq!(st.not_converged(None), None);
    let cmp = common::Comparison::constant(&out.lightmaps, 1.0);
    let worst = cmp.deviation().worst;
    cmp.check(worst < 1e-3, format!("worst texel off by {worst}"));
}

/// Furnaces have no noise to speak of, so their whole error is the bias of bounces that
/// have not arrived: the estimate must see it. At 1024 directions the burn-in of 0.5 and
/// 0.9 completes (their error is what the accumulated directions still miss), while 0.99
/// needs 4231 and is cut at 512, far from converged. Estimate / measured within
/// [0.67, 1.5] (the bound) against E/π = 1/(1 − ρ).
#[test]
fn the_estimate_sees_the_bias_of_unconverged_bounces() {
    for albedo in [0.5f32, 0.9, 0.99] {
        let scene = common::scene(&library::furnace(albedo, 1.0, 16), "estimate_furnace");
        let out = common::bake_checked(&scene, &common::small(1024, 64));
        let exact = 1.0 / (1.0 - albedo as f64);
        let cmp = common::Comparison::constant(&out.lightmaps, exact as f32);
        let measured = cmp.relative_rmse();
        let st = &out.stats;
        let estimated = st.estimated_rel_rmse.expect("an estimate");
        eprintln!(
            "furnace {albedo}: burn-in {} (cut {}), transport {:.4}, estimated {estimated:.5} (noise {:.2e}, bias {:.5}), measured {measured:.5}, ratio {:.3}",
            st.burn_in,
            st.burn_in_cut,
            st.transport.unwrap(),
            st.estimated_noise.unwrap(),
            st.estimated_bias.unwrap(),
            estimated / measured
        );
        assert!((st.transport.unwrap() - albedo as f64).abs() < 1e-3);
        assert_eq!(st.burn_in_cut, albedo > 0.95);
        cmp.check(
            (0.67..=1.5).contains(&(estimated / measured)),
            format!("furnace {albedo}: estimated {estimated}, measured {measured}"),
        );
    }
}

/// The case: a closed furnace of albedo 0.99 (E/π = 100) with `--target-error 0.01`
/// stopped after 640 directions claiming 0.48 % while its mean was 27.1. Now the target
/// counts the bounce bias, the burn-in runs as long as the transport needs, and only the
/// budget caps it: with room it ends within 1 % of 100, stopped by the target; with a budget
/// too small it says "not converged", and still writes what it has (not black).
#[test]
fn a_target_error_waits_for_the_bounces_and_a_short_budget_says_not_converged() {
    let scene = common::scene(&library::furnace(0.99, 1.0, 16), "target_furnace099");
    let settings = |budget: f64| BakeSettings {
        target_error: Some(0.01),
        time_budget: Some(budget),
        ..common::small(1 << 20, 64)
    };
    let out = common::bake_checked(&scene, &settings(600.0));
    let st = &out.stats;
    let mean = mean_of(&out.lightmaps);
    let wanted = bundlebake::bake::update::burn_in_for(0.99, 8.0, 1_000_000).unwrap();
    eprintln!(
        "furnace 0.99, target 1 %: {} directions, burn-in {} (model wants {wanted}), stopped by {}, estimate {:?}, mean {mean:.3}",
        st.directions, st.burn_in, st.stopped_by, st.estimated_rel_rmse
    );
    assert_eq!(st.stopped_by, StopReason::TargetError);
    assert!(!st.burn_in_cut && st.not_converged(Some(0.01)).is_none());
    assert!(
        st.burn_in.abs_diff(wanted) <= wanted / 50,
        "burn-in {}",
        st.burn_in
    );
    assert!((mean / 100.0 - 1.0).abs() < 0.01, "mean {mean}");

    let short = common::bake_checked(&scene, &settings(1.0));
    let st = &short.stats;
    let mean = mean_of(&short.lightmaps);
    let why = st.not_converged(Some(0.01));
    eprintln!(
        "furnace 0.99, 1 s budget: {} directions, burn-in {}, stopped by {}, estimate {:?}, mean {mean:.3}: {why:?}",
        st.directions, st.burn_in, st.stopped_by, st.estimated_rel_rmse
    );
    assert_eq!(st.stopped_by, StopReason::TimeBudget);
    assert!(st.burn_in_cut && st.directions > st.burn_in);
    assert!(why.is_some_and(|w| w.starts_with("not converged")));
    assert!(mean > 1.0, "mean {mean}: nothing accumulated");
    // The bias estimate still describes what was written.
    let measured = 1.0 - mean / 100.0;
    let bias = st.estimated_bias.unwrap();
    assert!(
        (0.67..=1.5).contains(&(bias / measured)),
        "bias {bias}, measured {measured}"
    );
}

/// Light leaks into slots narrower than a texel: a slot wall's texel near the mouth sends on
/// its mean, the lit part included, to receivers deeper down that see only its dark part.
/// The replicates share the lookups, so they cannot see that bias; the probe after the
/// directions (`bake::lookup_bias`) must. The scene: 8 fins 0.1 m wide and 1 m deep, 0.04 m
/// apart (texels about 0.08 m), on a bright ground under a white sky, against the CPU
/// reference (its noise taken out in quadrature), fully covered texels.
/// Bound: estimate / measured within [0.67, 1.5] with the probe; without it the estimate is
/// under 0.67 of the error (the defect the probe mends).
/// Measured (lavapipe, 128² bundles, 512 directions, 512 reference paths a texel): see the
/// assertion's report.
#[test]
fn the_estimate_sees_light_leaking_into_slots_narrower_than_a_texel() {
    use bundlebake::reference::{reference, ReferenceSettings};
    let mut builder = library::fins(8, 0.1, 0.04, 32);
    builder.environment([1.0; 3]);
    let scene = common::scene(&builder, "estimate_fins");
    let maps = reference(
        &scene,
        &ReferenceSettings {
            samples_per_texel: 512,
            ..Default::default()
        },
    )
    .unwrap();
    let truth = common::reference_images(&maps);
    // The reference's own noise over the compared texels, relative to their mean.
    let (mut variance, mut total, mut n) = (0.0f64, 0.0f64, 0usize);
    for m in &maps {
        for i in 0..m.mean.len() {
            if m.covered[i] && m.uv_coverage[i] > 0.999 {
                for k in 0..3 {
                    variance += m.std_error[i][k].powi(2);
                    total += m.mean[i][k];
                    n += 1;
                }
            }
        }
    }
    let reference_noise = (variance / n as f64).sqrt() / (total / n as f64);
    let outs = [true, false].map(|probe| {
        let settings = BakeSettings {
            probe_lookup_bias: probe,
            ..common::small(512, 128)
        };
        (probe, common::bake_checked(&scene, &settings))
    });
    let mut ratios = Vec::new();
    for (probe, out) in &outs {
        let cmp = common::Comparison::reference(&out.lightmaps, &truth);
        let measured = (cmp.relative_rmse().powi(2) - reference_noise.powi(2))
            .max(0.0)
            .sqrt();
        let st = &out.stats;
        let estimated = st.estimated_rel_rmse.expect("an estimate");
        let report = format!(
            "probe {probe}: transport {:?} estimated {estimated:.4} (noise {:.4}, bounces {:.4}, lookups {:?}), measured {measured:.4} (reference noise {reference_noise:.4} removed), ratio {:.2}",
            st.transport,
            st.estimated_noise.unwrap(),
            st.estimated_bias.unwrap(),
            st.estimated_lookup_bias,
            estimated / measured
        );
        eprintln!("{report}");
        ratios.push((estimated / measured, report, cmp));
    }
    let (with, report, cmp) = &ratios[0];
    cmp.check((0.67..=1.5).contains(with), report);
    let (without, report, cmp) = &ratios[1];
    cmp.check(*without < 0.67, report);
}

/// A target that the lookups' resolution bias keeps out of reach: the loop stops once the
/// replicates' noise meets it, and the bake then says it is not converged, naming the
/// lookups' bias and what lowers it (not more directions). The fins of the test above
/// (0.85 % of lookup bias estimated; 3.4 % before the line pass dropped the pairs vertex
/// snapping may have swapped, `order_unsure`) against a target of 0.5 %.
#[test]
fn a_target_below_the_lookups_bias_is_not_converged_and_says_why() {
    let mut builder = library::fins(8, 0.1, 0.04, 32);
    builder.environment([1.0; 3]);
    let scene = common::scene(&builder, "estimate_fins_target");
    let target = 0.005;
    let settings = BakeSettings {
        target_error: Some(target),
        ..common::small(2048, 128)
    };
    let out = common::bake_checked(&scene, &settings);
    let st = &out.stats;
    let lookups = st.estimated_lookup_bias.expect("the probe ran");
    eprintln!(
        "stopped by {} after {} directions: noise {:?}, lookups {lookups:.4}, whole {:?}",
        st.stopped_by, st.directions, st.estimated_noise, st.estimated_rel_rmse
    );
    assert_eq!(st.stopped_by, StopReason::TargetError);
    assert!(lookups > target, "lookup bias {lookups}");
    let message = st.not_converged(Some(target)).expect("not converged");
    assert!(
        message.contains("lookups' resolution bias") && message.contains("--lookup-detail"),
        "{message}"
    );
}
