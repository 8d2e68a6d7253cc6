//! The bake plan: for each bundled scene, exactly the passes its content calls for.

mod common;

use bundlebake::bake::{BakePlan, BakeSettings, Pass};
use bundlebake::scene::library;

fn running(
    builder: &bundlebake::scene::builder::SceneBuilder,
    name: &str,
    settings: &BakeSettings,
) -> Vec<Pass> {
    BakePlan::new(&common::scene(builder, name), settings).running()
}

#[test]
fn each_bundled_scene_runs_only_the_passes_it_needs() {
    let defaults = BakeSettings::default();
    // Emitters and reflecting walls, no environment: light sampling plus indirect bundles.
    assert_eq!(
        running(&library::cornell_box(), "plan_cornell", &defaults),
        vec![Pass::DirectEmitters, Pass::Bundles, Pass::Bounces]
    );
    // Sky only: bundles with environment lookups; a constant sky needs no importance sampling.
    // At 16² most texels lie on chart borders, so lookups take cells (the Cornell box's 7 %
    // do not).
    assert_eq!(
        running(&library::open_sky(16), "plan_open_sky", &defaults),
        vec![
            Pass::Bundles,
            Pass::Environment,
            Pass::Bounces,
            Pass::LookupCells
        ]
    );
    // Every wall emits: emitters that large are left to the bundles, not light-sampled.
    assert_eq!(
        running(&library::furnace(0.5, 1.0, 16), "plan_furnace", &defaults),
        vec![Pass::Bundles, Pass::Bounces, Pass::LookupCells]
    );
    // Black surfaces under a sky: one bounce of sky light, no burn-in, no direct pass.
    assert_eq!(
        running(&library::occluder(16), "plan_occluder", &defaults),
        vec![Pass::Bundles, Pass::Environment]
    );
    // A light over a black floor: nothing reflects, so no bundles at all.
    assert_eq!(
        running(&library::small_emitter(16), "plan_small_emitter", &defaults),
        vec![Pass::DirectEmitters]
    );
    // Without the direct pass the bundles carry the emitters themselves.
    let no_direct = BakeSettings {
        direct_light: false,
        ..BakeSettings::default()
    };
    assert_eq!(
        running(
            &library::cornell_box(),
            "plan_cornell_no_direct",
            &no_direct
        ),
        vec![Pass::Bundles, Pass::Bounces]
    );
}

/// Lookup cells run where reflected light reads lookups: by default where a quarter or more
/// of the texels lie on chart borders, the finest whose cells still get a fragment a
/// direction, else as asked, as many per texel as the cell budget holds; the plan says why
/// not otherwise.
#[test]
fn lookup_cells_follow_the_reflections_the_chart_borders_the_option_and_the_budget() {
    fn cells(
        builder: &bundlebake::scene::builder::SceneBuilder,
        name: &str,
        lookup_detail: Option<u32>,
    ) -> (u32, String) {
        let settings = BakeSettings {
            lookup_detail,
            ..BakeSettings::default()
        };
        let plan = BakePlan::new(&common::scene(builder, name), &settings);
        let why = plan.entry(Pass::LookupCells).unwrap().why.clone();
        (plan.lookup_detail, why)
    }
    // Six faces of 16² texels' worth each in a 16² map: most texels are on a border. At the
    // default bundles a 4 × 4 cell still gets thousands of fragments a direction.
    let (detail, why) = cells(&library::furnace(0.5, 1.0, 16), "cells_furnace", None);
    assert_eq!(detail, 4, "{why}");
    assert!(why.contains("on chart borders"), "{why}");
    // At 16² bundles a texel spans 4.6 pixels: 4 × 4 cells get 0.67 fragments a direction
    // (½ (4.6 / 4)²), over the half a fragment a default cell needs.
    let settings = BakeSettings {
        bundle_res: 16,
        ..BakeSettings::default()
    };
    let scene = common::scene(&library::furnace(0.5, 1.0, 16), "cells_finest");
    let plan = BakePlan::new(&scene, &settings);
    let why = &plan.entry(Pass::LookupCells).unwrap().why;
    assert_eq!(plan.lookup_detail, 4, "{why}");
    assert!(why.contains("still get 0.7 fragments a direction"), "{why}");
    // At 32² texels and 16² bundles a 2 × 2 cell would get 0.17 fragments a direction, too
    // few for its lookup.
    let coarse = BakeSettings {
        bundle_res: 16,
        ..BakeSettings::default()
    };
    let scene = common::scene(&library::furnace(0.5, 1.0, 32), "cells_coarse");
    let plan = BakePlan::new(&scene, &coarse);
    let why = &plan.entry(Pass::LookupCells).unwrap().why;
    assert_eq!(plan.lookup_detail, 1, "{why}");
    assert!(why.contains("fragments a direction"), "{why}");
    // The Cornell box's big charts: 7 % on borders, cells do not pay; asked for, they run.
    let (detail, why) = cells(&library::cornell_box(), "cells_cornell", None);
    assert_eq!(detail, 1, "{why}");
    assert!(
        why.contains("7 % of the texels lie on chart borders"),
        "{why}"
    );
    let (detail, why) = cells(&library::cornell_box(), "cells_cornell_asked", Some(2));
    assert_eq!(detail, 2, "{why}");
    let (detail, why) = cells(&library::furnace(0.5, 1.0, 16), "cells_one", Some(1));
    assert_eq!(detail, 1);
    assert!(why.contains("--lookup-detail 1"), "{why}");
    let (detail, why) = cells(&library::occluder(16), "cells_occluder", Some(2));
    assert_eq!(detail, 1);
    assert!(why.contains("no reflected light"), "{why}");
    // 1200² texels: 2 × 2 cells would pass LOOKUP_CELL_BUDGET, so the texels are the cells.
    let (detail, why) = cells(&library::open_sky(1200), "cells_budget", Some(2));
    assert_eq!(detail, 1, "{why}");
    assert!(why.contains("not 2×2"), "{why}");
    const { assert!(1200 * 1200 * 4 > bundlebake::bake::plan::LOOKUP_CELL_BUDGET) };
}

#[test]
fn a_scene_without_light_runs_nothing_and_says_why() {
    let mut dark = library::open_sky(8);
    dark.environment([0.0; 3]);
    let plan = BakePlan::new(&common::scene(&dark, "plan_dark"), &BakeSettings::default());
    assert!(plan.running().is_empty());
    let bundles = plan
        .passes
        .iter()
        .find(|p| p.pass == Pass::Bundles)
        .unwrap();
    assert!(
        bundles.why.contains("nothing emits light"),
        "{}",
        bundles.why
    );
}

/// `--focus-windows off` is said as such, not as "the pixels are fine enough".
#[test]
fn focus_windows_turned_off_say_so() {
    let settings = BakeSettings {
        focus_windows: false,
        ..BakeSettings::default()
    };
    let plan = BakePlan::new(
        &common::scene(&library::cornell_box(), "plan_focus_off"),
        &settings,
    );
    let entry = plan.entry(Pass::FocusWindows).unwrap();
    assert!(!entry.runs);
    assert_eq!(entry.why, "turned off (--focus-windows off)");
}
