//! `bundlebake bench`: time per direction, throughput and memory at several bundle
//! resolutions (GPU timestamps split raster, exchange and resolve); optionally the direct
//! pass against bundles alone at equal time, or the cost of tessellation levels.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::Result;
use serde_json::json;

use super::{load_scene, open_context, run_bake, LightmapArgs};
use bundlebake::bake::{post, BakeSettings};
use bundlebake::gpu::surface;
use bundlebake::scene::builder::SceneBuilder;
use bundlebake::scene::{library, tessellation, Scene};
use bundlebake::vk::Context;

#[derive(clap::Args, Clone)]
pub struct BenchCommand {
    /// Scene file (default: the bundled Cornell box).
    scene: Option<PathBuf>,
    /// Bundle resolutions to measure, comma-separated.
    #[arg(long, value_delimiter = ',', default_values_t = [512u32, 1024])]
    bundle_res: Vec<u32>,
    /// Directions per measurement.
    #[arg(long, default_value_t = 32)]
    directions: u32,
    /// Also compare relative RMSE at equal bake time with and without the direct pass
    /// (bakes a 4096-direction reference first: minutes).
    #[arg(long)]
    compare_direct: bool,
    /// Instead, time directions with tessellation off and at levels 4, 16 and 64, on a
    /// displaced plane and on the Cornell box with tessellated blocks.
    #[arg(long)]
    tessellation: bool,
    /// Instead, how cost grows: time per direction and peak device memory against triangles
    /// (512 to 2M, fixed texels) and against texels (64k to 16M, fixed triangles), on a
    /// gridded dome under a white sky, with the fitted exponents.
    #[arg(long)]
    scaling: bool,
    #[arg(long)]
    device: Option<String>,
}

impl BenchCommand {
    pub fn run(&self) -> Result<()> {
        let ctx = open_context(self.device.clone())?;
        if self.tessellation {
            return bench_tessellation(&ctx, self.bundle_res[0], self.directions);
        }
        if self.scaling {
            return bench_scaling(&ctx, self.bundle_res[0], self.directions);
        }
        let scene = match &self.scene {
            Some(path) => load_scene(path, &LightmapArgs::default(), &Default::default())?,
            None => bundled_scene(&library::cornell_box(), "cornell_box")?,
        };
        println!(
            "scene '{}': {} triangles, {} texels; {} directions per row",
            scene.source.display(),
            scene.triangle_count(),
            scene.texel_count(),
            self.directions
        );
        println!("| bundle | ms/direction (wall) | raster+list ms | exchange ms | resolve ms | fragments/s (raster) | pairs/s (exchange) | pairs/s (wall) | direct pass s | peak device MiB |");
        println!("|---|---|---|---|---|---|---|---|---|---|");
        for &res in &self.bundle_res {
            bench_row(
                &ctx,
                &scene,
                res,
                self.directions,
                res == self.bundle_res[0],
            )?;
        }
        if self.compare_direct {
            compare_direct_pass(&ctx, &scene, self.bundle_res[0])?;
        }
        Ok(())
    }
}

/// A bundled scene written to a temporary file and loaded as a user's would be.
fn bundled_scene(builder: &SceneBuilder, name: &str) -> Result<Scene> {
    let dir = std::env::temp_dir().join(format!("bundlebake-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let path = dir.join(format!("{name}.gltf"));
    builder.write_gltf(&path)?;
    let scene = load_scene(&path, &LightmapArgs::default(), &Default::default());
    let _ = std::fs::remove_dir_all(&dir);
    scene
}

fn bench_row(
    ctx: &Arc<Context>,
    scene: &Scene,
    res: u32,
    directions: u32,
    first: bool,
) -> Result<()> {
    let settings = BakeSettings {
        directions,
        bundle_res: res,
        burn_in: Some(0),
        // Rows time the direction loop; the bias probe after it is not theirs.
        probe_lookup_bias: false,
        ..Default::default()
    };
    ctx.reset_peak_allocated_bytes();
    let out = run_bake(ctx, scene, &settings)?;
    let s = &out.stats;
    let n = directions as f64;
    println!(
        "| {res}² | {:.1} | {:.1} | {:.1} | {:.2} | {:.3e} | {:.3e} | {:.3e} | {:.2} | {:.1} |",
        s.bundle_seconds * 1e3 / n,
        s.raster_ns * 1e-6 / n,
        s.exchange_ns * 1e-6 / n,
        s.resolve_ns * 1e-6 / n,
        s.fragments as f64 / (s.raster_ns * 1e-9).max(1e-12),
        s.fragment_pairs as f64 / (s.exchange_ns * 1e-9).max(1e-12),
        s.fragment_pairs as f64 / s.bundle_seconds.max(1e-12),
        s.direct_seconds,
        s.peak_device_bytes as f64 / (1024.0 * 1024.0)
    );
    if first && s.direct.lights > 0 {
        println!(
            "  direct pass: {} light samples, {} shadow faces at {}², {} batches, {:.2} s",
            s.direct.lights,
            s.direct.shadow_faces,
            s.direct.resolution,
            s.direct.batches,
            s.direct_seconds
        );
    }
    Ok(())
}

/// A benchmark scene at a tessellation level (None: off).
type SceneAtLevel = fn(Option<u32>) -> SceneBuilder;

/// The benchmark scenes of `bench --tessellation`.
fn tessellation_scenes() -> [(&'static str, SceneAtLevel); 2] {
    [
        ("displaced plane", |level| {
            let t = level.map(|l| json!({"mode": "phong", "level": l, "displacement": {"scale": 0.15, "bias": -0.05}}));
            library::displaced_ground(t, 4, 1.5, 64)
        }),
        ("Cornell box, tessellated blocks", |level| {
            library::cornell_box_with(level.map(|l| json!({"mode": "flat", "level": l})))
        }),
    ]
}

/// Time per direction with tessellation off and at levels 4, 16, 64 (the tessellation issue's
/// benchmark), on a displaced Phong plane and on the Cornell box with flat-tessellated blocks.
fn bench_tessellation(ctx: &Arc<Context>, bundle_res: u32, directions: u32) -> Result<()> {
    println!("{directions} directions per row at {bundle_res}² bundles");
    println!("| scene | tessellation | triangles drawn | ms/direction (wall) | raster+list ms | exchange ms | fragments/direction |");
    println!("|---|---|---|---|---|---|---|");
    let cap = surface::level_cap(ctx);
    for (name, scene_of) in tessellation_scenes() {
        for level in [None, Some(4), Some(16), Some(64)] {
            let scene = bundled_scene(&scene_of(level), "tessellation")?;
            let settings = BakeSettings {
                directions,
                bundle_res,
                burn_in: Some(0),
                probe_lookup_bias: false,
                ..Default::default()
            };
            let out = run_bake(ctx, &scene, &settings)?;
            let triangles: u64 = scene
                .instances
                .iter()
                .map(|i| match &scene.materials[i.material].tessellation {
                    Some(t) => tessellation::tessellated_counts(i, t, cap).0,
                    None => (i.indices.len() / 3) as u64,
                })
                .sum();
            let s = &out.stats;
            let n = directions as f64;
            let label = match level {
                None => "off".to_string(),
                Some(l) if l > cap => format!("level {l} (capped at {cap})"),
                Some(l) => format!("level {l}"),
            };
            println!(
                "| {name} | {label} | {triangles} | {:.1} | {:.1} | {:.1} | {:.3e} |",
                s.bundle_seconds * 1e3 / n,
                s.raster_ns * 1e-6 / n,
                s.exchange_ns * 1e-6 / n,
                s.fragments as f64 / n
            );
        }
    }
    Ok(())
}

/// Relative RMSE against a converged bake at equal bake time, with and without the direct
/// pass (the light-sampling issue's benchmark).
fn compare_direct_pass(ctx: &Arc<Context>, scene: &Scene, bundle_res: u32) -> Result<()> {
    let converged_directions = 4096;
    println!();
    println!("direct pass on vs off at equal time ({bundle_res}² bundles; converged: direct on, {converged_directions} directions, seed 99)");
    let settings = |directions: u32, direct: bool, seed: u64| BakeSettings {
        directions,
        bundle_res,
        seed,
        direct_light: direct,
        ..Default::default()
    };
    let converged = run_bake(ctx, scene, &settings(converged_directions, true, 99))?;
    let per_direction = converged.stats.bundle_seconds / converged_directions as f64;
    println!("| direct pass | directions | bake s | relative RMSE vs converged |");
    println!("|---|---|---|---|");
    for directions in [256u32, 1024] {
        let on = run_bake(ctx, scene, &settings(directions, true, 1))?;
        // Give the bundles-only bake the time the direct pass took as extra directions.
        let off_directions = (on.stats.seconds / per_direction).round().max(1.0) as u32;
        let off = run_bake(ctx, scene, &settings(off_directions, false, 1))?;
        for (name, out, n) in [("on", &on, directions), ("off", &off, off_directions)] {
            println!(
                "| {name} | {n} | {:.1} | {:.4} |",
                out.stats.seconds,
                post::relative_rmse(&out.lightmaps, &converged.lightmaps)
            );
        }
    }
    Ok(())
}

/// One series of `bench --scaling`: its name, whether its size axis is texels (else
/// triangles), and its (grid n, light-map resolution) pairs.
struct ScalingSeries {
    what: &'static str,
    by_texels: bool,
    sizes: Vec<(u32, u32)>,
}

/// One row of `bench --scaling`: what one bake of the gridded dome cost.
struct ScalingRow {
    size: f64,
    gpu_ms_per_direction: f64,
    peak_mib: f64,
}

/// The growth exponent k of `cost ∝ size^k` between the last two rows (the log-log slope
/// where fixed costs matter least), for GPU time per direction and for peak memory.
fn fitted_exponents(rows: &[ScalingRow]) -> Option<(f64, f64)> {
    let [.., a, b] = rows else {
        return None;
    };
    let span = (b.size / a.size).ln();
    (span > 0.0).then(|| {
        (
            (b.gpu_ms_per_direction / a.gpu_ms_per_direction).ln() / span,
            (b.peak_mib / a.peak_mib).ln() / span,
        )
    })
}

/// How cost grows (the speed issue's item 4): the 2 x 2 m gridded dome of
/// `library::displaced_ground` (no tessellation) under a white sky, first at a fixed 256²
/// light map with 2·n² triangles for n = 16 ... 1024, then at n = 128 with light maps of 256²
/// to 4096². Each row bakes `directions` directions at `bundle_res`² after no burn-in; a size
/// the device refuses (per-texel buffers past its storage-buffer range) prints the refusal.
/// GPU time per direction is the timestamps' raster + exchange + resolve; the wall time per
/// direction also carries the bake's per-bake host work (readbacks, the error estimate),
/// spread over the directions.
fn bench_scaling(ctx: &Arc<Context>, bundle_res: u32, directions: u32) -> Result<()> {
    println!("{directions} directions per row at {bundle_res}² bundles; gridded 2 x 2 m dome under a white sky");
    let settings = BakeSettings {
        directions,
        bundle_res,
        burn_in: Some(0),
        probe_lookup_bias: false,
        direct_light: false,
        // The rows count texels, so each texel is one lookup cell.
        lookup_detail: Some(1),
        ..Default::default()
    };
    let series = [
        ScalingSeries {
            what: "triangles (light map 256²)",
            by_texels: false,
            sizes: [16, 64, 256, 1024].map(|n| (n, 256)).to_vec(),
        },
        ScalingSeries {
            what: "texels (32k triangles)",
            by_texels: true,
            sizes: [256, 1024, 2048, 4096].map(|res| (128, res)).to_vec(),
        },
    ];
    for ScalingSeries {
        what,
        by_texels,
        sizes,
    } in series
    {
        println!();
        println!("| {what} | triangles | texels | GPU ms/direction | raster+list ms | exchange ms | resolve ms | wall ms/direction | peak device MiB |");
        println!("|---|---|---|---|---|---|---|---|---|");
        let mut rows = Vec::new();
        for (grid, res) in sizes {
            let scene = bundled_scene(&library::displaced_ground(None, grid, 0.3, res), "scaling")?;
            let (triangles, texels) = (scene.triangle_count(), scene.texel_count());
            let size = if by_texels { texels } else { triangles } as f64;
            ctx.reset_peak_allocated_bytes();
            let label = format!("{grid}² grid, {res}² map | {triangles} | {texels}");
            match run_bake(ctx, &scene, &settings) {
                Ok(out) => {
                    let s = &out.stats;
                    let n = f64::from(directions);
                    let gpu_ns = s.raster_ns + s.exchange_ns + s.resolve_ns;
                    let row = ScalingRow {
                        size,
                        gpu_ms_per_direction: gpu_ns * 1e-6 / n,
                        peak_mib: s.peak_device_bytes as f64 / (1024.0 * 1024.0),
                    };
                    println!(
                        "| {label} | {:.1} | {:.1} | {:.1} | {:.2} | {:.1} | {:.1} |",
                        row.gpu_ms_per_direction,
                        s.raster_ns * 1e-6 / n,
                        s.exchange_ns * 1e-6 / n,
                        s.resolve_ns * 1e-6 / n,
                        s.bundle_seconds * 1e3 / n,
                        row.peak_mib
                    );
                    rows.push(row);
                }
                Err(err) => println!("| {label} | refused: {err:#} | | | | | |"),
            }
        }
        if let Some((time, memory)) = fitted_exponents(&rows) {
            println!("between the last two sizes baked: GPU time per direction ∝ size^{time:.2}, peak device memory ∝ size^{memory:.2}");
        }
    }
    Ok(())
}
