//! `bundlebake sweep`: accuracy against time over a grid of bundle resolutions × direction
//! counts, to show where the time of a bake goes and what it buys.
//!
//! scene → reference ([`truth`]: the scene's analytic E/π, else the cached CPU path tracer)
//! → one bake per grid cell, all with the same seed and settings but the two swept ones →
//! relative RMSE against the reference ([`crate::reference::compare`], over the texels the
//! reference covers) → `sweep.csv`, `sweep.md` ([`report`]) and `sweep.png` ([`plot`]).
//!
//! Every option is checked, against the device too, before anything runs or is written, so a
//! bad grid fails at once and leaves no files. The three outputs are rendered in memory and
//! written at the end, each under a temporary name and renamed, so an interrupted sweep never
//! leaves a partial table (only, possibly, a complete cached reference).

pub mod plot;
pub mod report;
pub mod truth;

use std::path::{Path, PathBuf};

use anyhow::{bail, Context as _, Result};

use crate::bake::{BakeOutput, BakeSettings};
use crate::io;
use crate::reference::{self, ReferenceSettings};
use crate::scene::Scene;
use crate::vk::Context;
use report::{Row, Series};

/// The grid and everything that stays fixed across it.
#[derive(Clone, Debug)]
pub struct SweepSettings {
    /// Direction counts (burn-in included), each ≥ 1; baked in increasing order.
    pub directions: Vec<u32>,
    /// Bundle resolutions, each within the device's viewport limit; in increasing order.
    pub bundle_res: Vec<u32>,
    /// Everything else of every bake (its `directions` and `bundle_res` are replaced).
    pub bake: BakeSettings,
    /// The CPU reference, for scenes without `extras.bundlebake.expected`.
    pub reference: ReferenceSettings,
}

/// What a sweep measured and wrote.
#[derive(Clone, Debug)]
pub struct SweepReport {
    pub rows: Vec<Row>,
    /// `sweep.csv`, `sweep.md`, `sweep.png`.
    pub files: Vec<PathBuf>,
}

/// Sorted, deduplicated copy of an option's list, or an error naming the option.
fn grid_axis(values: &[u32], option: &str) -> Result<Vec<u32>> {
    if values.is_empty() {
        bail!("{option} needs at least one value (a comma-separated list)");
    }
    if values.contains(&0) {
        bail!("{option} values must be at least 1, got 0");
    }
    let mut v = values.to_vec();
    v.sort_unstable();
    v.dedup();
    Ok(v)
}

/// The bake settings of every cell, bundle resolution-major, each checked by the baker's
/// own validation against `ctx`.
pub fn cells(ctx: &Context, settings: &SweepSettings) -> Result<Vec<BakeSettings>> {
    let directions = grid_axis(&settings.directions, "--directions")?;
    let resolutions = grid_axis(&settings.bundle_res, "--bundle-res")?;
    if settings.reference.samples_per_texel < 2 {
        bail!(
            "--reference-samples must be at least 2 (the standard error needs two), got {}",
            settings.reference.samples_per_texel
        );
    }
    let mut cells = Vec::with_capacity(directions.len() * resolutions.len());
    for &bundle_res in &resolutions {
        for &d in &directions {
            let cell = BakeSettings {
                directions: d,
                bundle_res,
                ..settings.bake.clone()
            };
            cell.validate(ctx)?;
            cells.push(cell);
        }
    }
    Ok(cells)
}

/// Runs the sweep of `scene` into `out_dir`. `bake` runs one bake (the command line's, with
/// its progress bar and validation-layer check).
pub fn run(
    ctx: &Context,
    scene: &Scene,
    settings: &SweepSettings,
    out_dir: &Path,
    bake: &mut dyn FnMut(&BakeSettings) -> Result<BakeOutput>,
) -> Result<SweepReport> {
    let cells = cells(ctx, settings)?;
    std::fs::create_dir_all(out_dir)
        .with_context(|| format!("creating output directory '{}'", out_dir.display()))?;

    let truth = match &scene.expected {
        Some(expected) => truth::analytic(scene, expected)?,
        None => truth::cpu(scene, &settings.reference, out_dir)?,
    };
    let own: Vec<[f32; 3]> = truth.map.mean.iter().map(|m| m.map(|v| v as f32)).collect();
    let floor = reference::compare(&own, &truth.map).context("the reference")?;
    eprintln!(
        "reference: {}; noise floor {} over {} texels",
        truth.description,
        report::format_percent(floor.reference_noise_rel_rmse),
        floor.texels
    );

    let mut rows = Vec::with_capacity(cells.len());
    for (k, cell) in cells.iter().enumerate() {
        let out = bake(cell)?;
        let s = &out.stats;
        let device_seconds = (s.raster_ns + s.exchange_ns + s.resolve_ns) * 1e-9 + s.direct_seconds;
        let row = |maps: &[crate::io::Image], denoised: bool, wall_seconds, estimate| {
            let baked: Vec<[f32; 3]> = maps
                .iter()
                .flat_map(|lm| lm.rgba.chunks_exact(4).map(|t| [t[0], t[1], t[2]]))
                .collect();
            let error = reference::compare(&baked, &truth.map)?;
            anyhow::Ok(Row {
                bundle_res: cell.bundle_res,
                directions: cell.directions,
                denoised,
                wall_seconds,
                device_seconds,
                rel_rmse: error.rel_rmse,
                noise_floor: error.reference_noise_rel_rmse,
                estimated_rel_rmse: estimate,
            })
        };
        // A denoised bake gives its raw maps' row too, timed without the denoising step.
        let mut bake_rows = Vec::new();
        match (&out.raw_lightmaps, &s.denoise) {
            (Some(raw), Some(d)) => {
                let raw_seconds = s.seconds - d.seconds - d.estimate_seconds;
                bake_rows.push(row(raw, false, raw_seconds, s.estimated_rel_rmse)?);
                bake_rows.push(row(&out.lightmaps, true, s.seconds, s.denoised_rel_rmse)?);
            }
            _ => bake_rows.push(row(&out.lightmaps, false, s.seconds, s.estimated_rel_rmse)?),
        }
        for row in &bake_rows {
            eprintln!(
                "[{}/{}] {} × {} directions (burn-in {}{}): {} s wall, {} s device, relative RMSE {} (self-estimate {})",
                k + 1,
                cells.len(),
                Series::of(row).label(),
                row.directions,
                s.burn_in,
                match (s.burn_in_cut, s.burn_in_wanted) {
                    (true, Some(w)) => format!(", cut: wants {w}"),
                    (true, None) => ", cut".to_string(),
                    _ => String::new(),
                },
                report::format_seconds(row.wall_seconds),
                report::format_seconds(row.device_seconds),
                report::format_percent(row.rel_rmse),
                row.estimated_rel_rmse
                    .map_or("n/a".into(), report::format_percent)
            );
        }
        rows.extend(bake_rows);
    }

    let header = report::Header {
        scene: scene.source.display().to_string(),
        device: ctx.describe(),
        seed: settings.bake.seed,
        light_samples: settings.bake.light_samples,
        reference: truth.description.clone(),
        noise_floor: floor.reference_noise_rel_rmse,
        texels: floor.texels,
        lightmaps: scene
            .lightmaps
            .iter()
            .map(|lm| format!("{} {}×{}", lm.name, lm.width, lm.height))
            .collect(),
    };
    let csv = report::csv(&rows);
    let markdown = report::markdown(&header, &rows);
    let image = chart(scene, &rows, floor.reference_noise_rel_rmse).render();

    let files = ["sweep.csv", "sweep.md", "sweep.png"].map(|f| out_dir.join(f));
    let write_text = |path: &Path, text: &str| {
        io::write_atomically(path, |tmp| {
            std::fs::write(tmp, text).with_context(|| format!("writing '{}'", tmp.display()))
        })
    };
    write_text(&files[0], &csv)?;
    write_text(&files[1], &markdown)?;
    io::write_png_rgb(&files[2], image.width, image.height, &image.rgb)?;
    Ok(SweepReport {
        rows,
        files: files.to_vec(),
    })
}

/// Relative RMSE against wall time, one series per bundle resolution, and the noise floor.
fn chart(scene: &Scene, rows: &[Row], noise_floor: f64) -> plot::Chart {
    let name = scene
        .source
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    plot::Chart {
        title: format!("{name}: accuracy vs time"),
        x_label: "wall time of the bake (seconds)".into(),
        y_label: "relative RMSE".into(),
        series: report::series(rows)
            .into_iter()
            .map(|series| plot::Series {
                label: format!("bundle {}", series.label()),
                points: rows
                    .iter()
                    .filter(|r| Series::of(r) == series)
                    .map(|r| (r.wall_seconds, r.rel_rmse))
                    .collect(),
            })
            .collect(),
        floor: (noise_floor > 0.0).then(|| {
            (
                noise_floor,
                format!("reference noise {}", report::format_percent(noise_floor)),
            )
        }),
    }
}
