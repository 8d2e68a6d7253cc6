//! The bake's self-estimated error (two random half-bakes) against the error it really has,
//! and the stopping rules built on it.

mod common;

use bundlebake::bake::{BakeSettings, StopReason};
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
    let spread =
        common::Comparison::reference(&a.lightmaps, &b.lightmaps).relative_rmse() / 2f64.sqrt();
    for out in [&a, &b] {
        let estimated = out.stats.estimated_rel_rmse.expect("an estimate");
        eprintln!(
            "cornell, direct pass, 256², 1024 directions: estimated {estimated:.4}, seed spread {spread:.4} (ratio {:.2})",
            estimated / spread
        );
        assert!(
            estimated > 0.8 * spread && estimated < 1.25 * spread,
            "estimated {estimated}, seed spread {spread}"
        );
    }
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
