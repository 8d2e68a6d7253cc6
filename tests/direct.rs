//! Direct light by light sampling: analytic irradiance from small sources, and what the
//! bake plan runs for it.

mod common;

use bundlebake::bake::{pass, BakeOutput, BakeSettings};
use bundlebake::scene::{library, Scene};

/// Relative errors of floor texels within `radius` of the centre against radiance × F.
fn small_emitter_errors(scene: &Scene, out: &BakeOutput, radius: f32) -> Vec<f64> {
    let lm = &out.lightmaps[0];
    let desc = &scene.lightmaps[0];
    let mut errors = Vec::new();
    for y in 0..desc.height {
        for x in 0..desc.width {
            let Some(p) = common::texel_world_position(scene, 0, x, y) else {
                continue;
            };
            if p.y.abs() > 1e-4 || p.x.hypot(p.z) > radius {
                continue;
            }
            let expected = library::SMALL_EMITTER_RADIANCE as f64
                * library::parallel_square_form_factor(
                    p.x as f64,
                    p.z as f64,
                    library::SMALL_EMITTER_SIDE as f64,
                    library::SMALL_EMITTER_HEIGHT as f64,
                );
            let got = lm.texel(x, y);
            for c in &got[..3] {
                errors.push((*c as f64 - expected) / expected);
            }
        }
    }
    errors
}

fn rms(errors: &[f64]) -> f64 {
    (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt()
}

fn worst(errors: &[f64]) -> f64 {
    errors.iter().fold(0.0f64, |w, e| w.max(e.abs()))
}

/// The floor under a small emitter gets radiance × form factor from 64 light samples within
/// 2 %, while bundles alone, at ten times as many directions, are far noisier.
#[test]
fn small_emitter_direct_light_matches_the_form_factor() {
    let scene = common::scene(&library::small_emitter(64), "small_emitter");
    let samples = 64;
    let direct = common::bake_checked(
        &scene,
        &BakeSettings {
            light_samples: samples,
            ..common::small(1, 256)
        },
    );
    assert_eq!(direct.plan.running(), vec![pass::DIRECT_EMITTERS]);
    let errors = small_emitter_errors(&scene, &direct, 0.8);
    let (direct_rms, direct_worst) = (rms(&errors), worst(&errors));

    let bundles = common::bake_checked(
        &scene,
        &BakeSettings {
            direct_light: false,
            ..common::small(10 * samples, 256)
        },
    );
    assert_eq!(bundles.plan.running(), vec![pass::BUNDLES]);
    let bundle_errors = small_emitter_errors(&scene, &bundles, 0.8);
    let bundle_rms = rms(&bundle_errors);
    eprintln!(
        "small emitter, {} floor texels: light sampling ({samples} samples) rms {direct_rms:.4}, worst {direct_worst:.4}; bundles alone ({} directions) rms {bundle_rms:.4}, worst {:.4}",
        errors.len() / 3,
        10 * samples,
        worst(&bundle_errors)
    );
    assert!(errors.len() > 3 * 500, "{} texels", errors.len() / 3);
    assert!(direct_worst < 0.02, "worst texel off by {direct_worst}");
    assert!(
        bundle_rms > 2.0 * direct_rms && bundle_rms > 0.02,
        "bundles alone at 10x the count: rms {bundle_rms} vs {direct_rms}"
    );
}
