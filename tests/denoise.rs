//! `--denoise oidn` on the Cornell box against a converged bake: what denoising buys at 64,
//! 256 and 1024 directions, for the irradiance and the directional maps, what it must not
//! do (move a chart's mean, fill in the blocks' contact shadows), and its self-estimate. Built with the `oidn` feature only
//! (scripts/test.sh builds the suite with it).
#![cfg(feature = "oidn")]

mod common;

use bundlebake::bake::denoise;
use bundlebake::bake::directional::BASIS;
use bundlebake::bake::{BakeOutput, BakeSettings, Denoise, Directional};
use bundlebake::io::Image;
use bundlebake::scene::library;

/// With directional maps, so that their denoising is measured by the same bakes.
fn settings(directions: u32, seed: u64, denoise: Denoise) -> BakeSettings {
    BakeSettings {
        seed,
        denoise,
        directional: Directional::ShL1,
        ..common::small(directions, 128)
    }
}

/// Relative RMSE of `baked` against `reference` over the covered `texels` (RGB), relative
/// to the reference's mean over all covered texels of the map.
fn rmse_over(baked: &Image, reference: &Image, texels: &[usize], mean: f64) -> f64 {
    let squares: f64 = texels
        .iter()
        .flat_map(|&i| (0..3).map(move |k| (i, k)))
        .map(|(i, k)| {
            (f64::from(baked.rgba[4 * i + k]) - f64::from(reference.rgba[4 * i + k])).powi(2)
        })
        .sum();
    (squares / (3 * texels.len()) as f64).sqrt() / mean
}

fn mean_over(image: &Image, texels: &[usize]) -> f64 {
    let sum: f64 = texels
        .iter()
        .map(|&i| {
            (0..3)
                .map(|k| f64::from(image.rgba[4 * i + k]))
                .sum::<f64>()
        })
        .sum();
    sum / (3 * texels.len()) as f64
}

/// The texels along the blocks' contact shadows on the floor: covered texels whose 7 × 7
/// neighbourhood (3 texels each way) holds both a footprint texel (the converged value
/// under 1 % of the map's mean: the floor inside a block) and a lit one.
fn contact_band(reference: &Image, mean: f64) -> Vec<usize> {
    let (w, h) = (reference.width as i64, reference.height as i64);
    let at = |x: i64, y: i64| reference.texel(x as u32, y as u32);
    let covered = |x: i64, y: i64| x >= 0 && y >= 0 && x < w && y < h && at(x, y)[3] > 0.0;
    let dark = |x: i64, y: i64| f64::from(at(x, y)[0]) < 0.01 * mean;
    let mut band = Vec::new();
    for y in 0..h {
        for x in 0..w {
            if !covered(x, y) {
                continue;
            }
            let (mut footprint, mut lit) = (false, false);
            for dy in -3..=3 {
                for dx in -3..=3 {
                    if covered(x + dx, y + dy) {
                        let d = dark(x + dx, y + dy);
                        footprint |= d;
                        lit |= !d;
                    }
                }
            }
            if footprint && lit {
                band.push((y * w + x) as usize);
            }
        }
    }
    band
}

struct Measured {
    raw: f64,
    denoised: f64,
    estimate: f64,
    /// Per directional layer (BASIS order): relative RMSE, raw and denoised.
    directional: [(f64, f64); 4],
}

fn layers(out: &BakeOutput) -> &[Image; 4] {
    &out.directional.as_ref().expect("directional maps")[0].coefficients
}

/// The directional layers' error against `converged`'s, relative to its L0 layer's mean:
/// of a bake without denoising and of one with (the same seed, so the same raw maps).
fn directional_errors(
    raw: &BakeOutput,
    denoised: &BakeOutput,
    converged: &BakeOutput,
) -> [(f64, f64); 4] {
    let truth = layers(converged);
    let all: Vec<usize> = (0..truth[0].rgba.len() / 4)
        .filter(|&i| truth[0].rgba[4 * i + 3] > 0.0)
        .collect();
    let scale = mean_over(&truth[0], &all);
    std::array::from_fn(|k| {
        (
            rmse_over(&layers(raw)[k], &truth[k], &all, scale),
            rmse_over(&layers(denoised)[k], &truth[k], &all, scale),
        )
    })
}

fn measure(out: &BakeOutput, reference: &Image, directions: u32) -> Measured {
    let raw = &out.raw_lightmaps.as_ref().expect("the raw maps")[0];
    let denoised = &out.lightmaps[0];
    let all: Vec<usize> = (0..reference.rgba.len() / 4)
        .filter(|&i| reference.rgba[4 * i + 3] > 0.0)
        .collect();
    let mean = mean_over(reference, &all);
    let measured = Measured {
        raw: rmse_over(raw, reference, &all, mean),
        denoised: rmse_over(denoised, reference, &all, mean),
        estimate: out.stats.denoised_rel_rmse.expect("a denoised estimate"),
        directional: [(0.0, 0.0); 4],
    };

    // The denoiser moves no chart's mean by 1 % (charts of 64 texels or more: a smaller one
    // is a few texels of one block face, whose mean is noise itself). Each chart is given
    // back its raw mean (`keep_chart_means`), so this checks that that is done.
    let covered: Vec<bool> = reference.rgba.chunks_exact(4).map(|t| t[3] > 0.0).collect();
    let charts = denoise::charts(
        reference.width as usize,
        reference.height as usize,
        &covered,
    );
    let mut worst_shift = 0.0f64;
    for chart in charts.iter().filter(|c| c.texels.len() >= 64) {
        let (before, after) = (
            mean_over(raw, &chart.texels),
            mean_over(denoised, &chart.texels),
        );
        worst_shift = worst_shift.max((after - before).abs() / before);
    }

    // The contact shadows: the band's error after denoising against before, and the mean
    // light the denoiser adds to the band (a blurred shadow reads brighter).
    let band = contact_band(reference, mean);
    let (band_raw, band_denoised) = (
        rmse_over(raw, reference, &band, mean),
        rmse_over(denoised, reference, &band, mean),
    );
    let band_shift = (mean_over(denoised, &band) - mean_over(raw, &band)) / mean;
    let largest = |image: &Image| {
        band.iter()
            .flat_map(|&i| (0..3).map(move |k| (i, k)))
            .map(|(i, k)| {
                (f64::from(image.rgba[4 * i + k]) - f64::from(reference.rgba[4 * i + k])).abs()
            })
            .fold(0.0f64, f64::max)
            / mean
    };
    let (largest_raw, largest_denoised) = (largest(raw), largest(denoised));
    eprintln!(
        "{directions} directions: rel. RMSE raw {:.4}, denoised {:.4} (estimate {:.4}, {:.2}x); \
         worst chart mean shift {:.4}; contact band ({} texels) RMSE raw {band_raw:.4}, denoised {band_denoised:.4}, \
         largest error raw {largest_raw:.4}, denoised {largest_denoised:.4}, mean shift {band_shift:+.4}",
        measured.raw,
        measured.denoised,
        measured.estimate,
        measured.estimate / measured.denoised,
        worst_shift,
        band.len(),
    );
    assert!(band.len() > 100, "only {} band texels", band.len());
    assert!(
        worst_shift < 0.01,
        "{directions}: a chart's mean moved by {worst_shift}"
    );
    // Measured (lavapipe, 128² bundles): the band's RMSE 0.78-0.98x and its largest error
    // 0.58-0.86x of the raw bake's, its mean moved by at most 0.09 % of the map's mean
    // (README, "Denoising").
    assert!(
        band_denoised < 1.25 * band_raw,
        "{directions}: the contact band's error rose from {band_raw} to {band_denoised}"
    );
    assert!(
        largest_denoised < 1.25 * largest_raw,
        "{directions}: the band's largest error rose from {largest_raw} to {largest_denoised}"
    );
    assert!(
        band_shift.abs() < 0.005,
        "{directions}: the contact band's mean moved by {band_shift} of the map's mean"
    );
    measured
}

#[test]
fn denoising_the_cornell_box_lowers_its_error_and_keeps_means_and_contact_shadows() {
    let scene = common::scene(&library::cornell_box(), "denoise_cornell");
    let converged = common::bake_checked(&scene, &settings(4096, 99, Denoise::Off));
    let reference = &converged.lightmaps[0];
    for directions in [64u32, 256, 1024] {
        let out = common::bake_checked(&scene, &settings(directions, 1, Denoise::Oidn));
        let mut m = measure(&out, reference, directions);
        let raw = common::bake_checked(&scene, &settings(directions, 1, Denoise::Off));
        // Denoising comes after the bake: the raw maps are the plain bake's, bit for bit.
        assert!(out.raw_lightmaps.as_ref() == Some(&raw.lightmaps));
        m.directional = directional_errors(&raw, &out, &converged);
        // Nor does it move a directional layer's mean (by 1 % of L0's).
        let all: Vec<usize> = (0..reference.rgba.len() / 4)
            .filter(|&i| reference.rgba[4 * i + 3] > 0.0)
            .collect();
        let l0 = mean_over(&layers(&raw)[0], &all);
        for ((name, denoised), raw) in BASIS.iter().zip(layers(&out)).zip(layers(&raw)) {
            let shift = (mean_over(denoised, &all) - mean_over(raw, &all)) / l0;
            eprintln!("{directions} directions: {name} mean moved by {shift:+.4} of L0");
            assert!(
                shift.abs() < 0.01,
                "{directions}: {name} moved by {shift} of L0"
            );
        }
        for (k, (before, after)) in m.directional.iter().enumerate() {
            eprintln!(
                "{directions} directions: {} relative RMSE raw {before:.4}, denoised {after:.4}",
                BASIS[k]
            );
            assert!(
                after < before,
                "{directions}: {} rose from {before} to {after}",
                BASIS[k]
            );
        }
        assert!(
            m.denoised < m.raw,
            "{directions}: denoised {} against raw {}",
            m.denoised,
            m.raw
        );
        // The converged bake's own noise (its self-estimate) is part of what is measured
        // against it: taken out in quadrature before the estimate is judged.
        let floor = converged.stats.estimated_rel_rmse.expect("an estimate");
        let measured = (m.denoised.powi(2) - floor.powi(2)).max(0.0).sqrt();
        let ratio = m.estimate / measured;
        eprintln!("{directions} directions: reference noise {floor:.4}; denoised error without it {measured:.4}, estimate / measured {ratio:.2}");
        assert!(
            (0.5..2.0).contains(&ratio),
            "{directions}: the denoised estimate {} against the measured {measured}",
            m.estimate,
        );
    }
}

/// `bake --denoise oidn` through the command line: under an open sky the raw bake is exact
/// (E/π = 1 on every texel) and the denoiser must keep it so, within 0.3 % on every texel
/// (measured: 0.09 % at most, 0.03 % RMS); the manifest names the filter and its
/// self-estimate, the plan says why.
#[test]
fn the_cli_denoises_an_open_sky_and_says_so() {
    let dir = common::temp_dir("denoise_cli");
    let scene = dir.path().join("open_sky.gltf");
    library::open_sky(32).write_gltf(&scene).unwrap();
    let bake = |out: &std::path::Path, extra: &[&str]| {
        let output = std::process::Command::new(env!("CARGO_BIN_EXE_bundlebake"))
            .args(["bake", scene.to_str().unwrap(), "-o", out.to_str().unwrap()])
            .args(["--directions", "64", "--bundle-res", "64"])
            .args(extra)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
        assert!(output.status.success(), "{stderr}");
        (
            bundlebake::io::read_exr(&out.join("open_sky.exr")).unwrap(),
            stderr,
        )
    };
    let (denoised, stderr) = bake(&dir.path().join("denoised"), &["--denoise", "oidn"]);
    let (raw, _) = bake(&dir.path().join("raw"), &[]);
    assert!(stderr.contains("+ denoising of the light maps"), "{stderr}");
    let rms = |image: &Image| {
        let covered: Vec<f64> = image
            .rgba
            .chunks_exact(4)
            .filter(|t| t[3] > 0.0)
            .map(|t| f64::from(t[0]) - 1.0)
            .collect();
        (covered.iter().map(|e| e * e).sum::<f64>() / covered.len() as f64).sqrt()
    };
    let worst = denoised
        .rgba
        .chunks_exact(4)
        .filter(|t| t[3] > 0.0)
        .map(|t| (f64::from(t[0]) - 1.0).abs())
        .fold(0.0f64, f64::max);
    eprintln!(
        "open sky: RMS error raw {:.5}, denoised {:.5}, worst denoised texel {worst:.5}",
        rms(&raw),
        rms(&denoised)
    );
    assert!(rms(&raw) < 1e-5, "the raw open sky is off by {}", rms(&raw));
    assert!(worst < 0.003, "a denoised texel is {worst} off 1");
    let manifest: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("denoised/manifest.json")).unwrap(),
    )
    .unwrap();
    let entry = &manifest["bake"]["denoise"];
    assert!(
        entry["filter"].as_str().unwrap().contains("RTLightmap"),
        "{entry}"
    );
    assert_eq!(entry["charts"], 1);
    assert!(
        entry["estimated_relative_rmse"].as_f64().is_some(),
        "{entry}"
    );
    let raw_manifest: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("raw/manifest.json")).unwrap(),
    )
    .unwrap();
    assert!(raw_manifest["bake"]["denoise"].is_null());
}
