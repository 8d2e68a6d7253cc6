//! Bakes of scenes with analytic answers, on the test device with validation on.

mod common;

use bundlebake::scene::library;

#[test]
fn open_sky_plane_sees_the_whole_environment() {
    let scene = common::scene(&library::open_sky(32), "open_sky");
    let out = common::bake_checked(&scene, &common::small(64, 128));
    let (mean, worst, n) = common::deviation(&out, 1.0);
    eprintln!("open sky: mean {mean:.5}, worst relative deviation {worst:.5} over {n} texels");
    assert!(n > 500);
    assert!(
        (mean - 1.0).abs() < 0.01,
        "mean E/pi {mean}, expected 1 within 1%"
    );
    assert!(worst < 0.05, "a texel deviates by {worst} (> 5%)");
}

#[test]
fn furnace_half_albedo_converges_to_two() {
    let scene = common::scene(&library::furnace(0.5, 1.0, 16), "furnace05");
    let out = common::bake_checked(&scene, &common::small(256, 128));
    let (mean, worst, n) = common::deviation(&out, 2.0);
    eprintln!(
        "furnace 0.5: mean {mean:.5}, worst {worst:.5}, {n} texels, burn-in {}",
        out.stats.burn_in
    );
    assert!(
        (mean - 2.0).abs() / 2.0 < 0.01,
        "mean {mean}, expected 2 within 1%"
    );
}
