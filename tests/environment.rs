//! Environment maps: lookups where lines leave the scene, and importance sampling of the
//! bundle directions by the map (the seed paper's eq. 2).

mod common;

use bundlebake::bake::{BakeOutput, BakeSettings, Pass};
use bundlebake::scene::environment::EnvironmentMap;
use bundlebake::scene::library;
use glam::Vec3;

/// A plane under a map that is 1 above the horizon and 0 below sees E/π = 1.
#[test]
fn plane_under_an_upper_hemisphere_map_sees_one() {
    let scene = common::scene_with_map(library::open_sky(32), "half_sky", (128, 64), |d| {
        if d.y > 0.0 {
            1.0
        } else {
            0.0
        }
    });
    let out = common::bake_checked(&scene, &common::small(256, 128));
    assert!(out.plan.runs(Pass::Environment));
    assert!(out.plan.runs(Pass::EnvImportance));
    let cmp = common::Comparison::constant(&out.lightmaps, 1.0);
    let common::Deviation {
        mean,
        worst,
        texels: n,
    } = cmp.deviation();
    eprintln!("half sky map: mean E/pi {mean:.5}, worst relative deviation {worst:.5}, {n} texels");
    cmp.check((mean - 1.0).abs() < 0.01, format!("mean {mean}"));
    cmp.check(worst < 0.02, format!("worst {worst}"));
}

/// The sun: a disc of `radius_deg` at 50° elevation, radiance `radiance`, over a dim sky of
/// 0.5 above the horizon.
fn sun_and_sky(radius_deg: f32, radiance: f32) -> impl Fn(Vec3) -> f32 {
    let sun = Vec3::new(0.4, 50f32.to_radians().sin(), -0.3).normalize();
    move |d: Vec3| {
        if d.angle_between(sun) < radius_deg.to_radians() {
            radiance
        } else if d.y > 0.0 {
            0.5
        } else {
            0.0
        }
    }
}

/// Relative RMSE of `out` against `reference` (red channel).
fn rms_against(out: &BakeOutput, reference: &BakeOutput) -> f64 {
    common::Comparison::reference(&out.lightmaps, &reference.lightmaps)
        .only_maps(&[0])
        .relative_rmse_red()
}

fn directions(directions: u32, importance: bool, seed: u64) -> BakeSettings {
    BakeSettings {
        env_importance: importance,
        seed,
        ..common::small(directions, 128)
    }
}

/// A small, very bright sun (5°, radiance 400: its irradiance is about 5 × the sky's) over
/// the occluder scene: at 256 directions, importance sampling is at least 2× closer to the
/// converged (4096-direction) result than uniform directions, averaged over three seeds.
#[test]
fn sun_and_sky_importance_sampling_beats_uniform_directions() {
    let scene = common::scene_with_map(
        library::occluder(32),
        "sun_and_sky",
        (256, 128),
        sun_and_sky(5.0, 400.0),
    );
    let converged = common::bake_checked(&scene, &directions(4096, true, 101));
    let (mut importance, mut uniform) = (0.0, 0.0);
    let seeds = [1u64, 2, 3];
    for &seed in &seeds {
        let is = common::bake_checked(&scene, &directions(256, true, seed));
        let un = common::bake_checked(&scene, &directions(256, false, seed));
        importance += rms_against(&is, &converged) / seeds.len() as f64;
        uniform += rms_against(&un, &converged) / seeds.len() as f64;
    }
    eprintln!(
        "sun and sky, 256 directions: relative RMSE importance {importance:.4}, uniform {uniform:.4} (ratio {:.2})",
        uniform / importance
    );
    assert!(uniform > 2.0 * importance, "ratio {}", uniform / importance);
}

/// E/π of an upward-facing, unoccluded plane under `map`: the cosine-weighted mean of the
/// map's own (bilinear) lookup over the upper hemisphere, by midpoint quadrature — an
/// answer independent of both direction samplers.
fn plane_irradiance(map: &EnvironmentMap) -> f64 {
    let n = 1500;
    let mut sum = 0.0f64;
    for i in 0..n {
        for j in 0..n {
            // Cosine-weighted: cos θ = sqrt(u), φ = 2πv.
            let z = ((i as f64 + 0.5) / n as f64).sqrt();
            let r = (1.0 - z * z).sqrt();
            let phi = std::f64::consts::TAU * (j as f64 + 0.5) / n as f64;
            let d = Vec3::new((r * phi.cos()) as f32, z as f32, (r * phi.sin()) as f32);
            sum += map.radiance(d).x as f64;
        }
    }
    sum / (n * n) as f64
}

/// Importance-sampled and uniform directions converge to the same answer: the quadrature of
/// the map over the plane's hemisphere. The sun is wider here (15°, radiance 40) so that
/// uniform directions, too, get there within a CI-sized bake (mean of three seeds).
#[test]
fn importance_sampled_and_uniform_bakes_converge_to_the_same_light() {
    let scene = common::scene_with_map(
        library::open_sky(16),
        "wide_sun",
        (256, 128),
        sun_and_sky(15.0, 40.0),
    );
    let expected = plane_irradiance(scene.environment_map.as_ref().unwrap());
    let bake = |importance: bool, seed: u64| {
        common::bake_checked(&scene, &directions(2048, importance, seed)).lightmaps
    };
    let mean_of = |maps: &[_]| {
        common::Comparison::constant(maps, expected as f32)
            .deviation()
            .mean
    };
    let importance = bake(true, 1);
    let importance_cmp = common::Comparison::constant(&importance, expected as f32);
    let is = importance_cmp.deviation().mean;
    let uniform = [1u64, 2, 3].map(|seed| mean_of(&bake(false, seed)));
    let uniform_mean = uniform.iter().sum::<f64>() / 3.0;
    eprintln!("wide sun, 2048 directions: quadrature {expected:.4}; importance {is:.4}; uniform {uniform:?} (mean {uniform_mean:.4})");
    importance_cmp.check(
        (is - expected).abs() / expected < 0.015,
        format!("importance {is} vs {expected}"),
    );
    assert!(
        (uniform_mean - expected).abs() / expected < 0.03,
        "uniform {uniform_mean} vs {expected}"
    );
}
