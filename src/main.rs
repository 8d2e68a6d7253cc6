//! The `bundlebake` command line: `bake`, `render`, `bench`, `sweep` and `make-scenes`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::{bail, Context as _, Result};
use clap::{Parser, Subcommand, ValueEnum};

use bundlebake::bake::{self, directions::Sampler, BakeOutput, BakeSettings};
use bundlebake::scene::{self, LoadOptions, Scene};
use bundlebake::vk::{Context, ContextDesc};
use bundlebake::{io, reference::ReferenceSettings, render, scene::library, sweep};

#[derive(Parser)]
#[command(
    name = "bundlebake",
    version,
    about = "Bakes diffuse global illumination into light maps with global ray-bundles on Vulkan"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum SamplerArg {
    Stratified,
    Random,
}

#[derive(clap::Args, Clone)]
struct BakeArgs {
    /// Bundle directions, burn-in included (typical 256-10000).
    #[arg(long, default_value_t = 1024)]
    directions: u32,
    /// Bundle resolution in pixels per side (the window spans the scene's bounding sphere).
    #[arg(long, default_value_t = 1024)]
    bundle_res: u32,
    /// Light-map resolution for nodes whose extras don't set lightmap_res.
    #[arg(long, default_value_t = 256)]
    lightmap_res: u32,
    /// Seed of the direction sequence; the same seed gives the same light maps.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// How bundle directions are drawn.
    #[arg(long = "directions-sampler", value_enum, default_value_t = SamplerArg::Stratified)]
    sampler: SamplerArg,
    /// Lookups average over about this many recent directions (>= 1).
    #[arg(long, default_value_t = 8.0)]
    lookup_window: f32,
    /// Directions before output accumulation starts (default: from the largest albedo).
    #[arg(long)]
    burn_in: Option<u32>,
    /// Initial linked-list capacity in fragments (grows on overflow).
    #[arg(long)]
    node_capacity: Option<u64>,
    /// Largest linked-list capacity; beyond it directions are tiled (default: device limit).
    #[arg(long)]
    max_node_capacity: Option<u64>,
    /// Direct light from emissive surfaces: by light sampling (on) or by bundles alone (off).
    #[arg(long, value_enum, default_value_t = Switch::On)]
    direct: Switch,
    /// Points sampled on the emitters by the direct pass.
    #[arg(long, default_value_t = 256)]
    light_samples: u32,
    /// Shadow-map resolution per cube face (default: from the light maps' texel size).
    #[arg(long)]
    shadow_res: Option<u32>,
    /// Draw bundle directions by the environment map (paper eq. 2) when it varies.
    #[arg(long, value_enum, default_value_t = Switch::On)]
    env_importance: Switch,
    /// Give light maps whose texels are much finer than the bundle's pixels (a small object
    /// in a vast scene) their own bundle window each direction.
    #[arg(long, value_enum, default_value_t = Switch::On)]
    focus_windows: Switch,
    /// Offset Lo in p(w) ~ Le(w) + Le(-w) + 2 Lo (default: the map's mean luminance, which
    /// keeps half the directions uniform and every weight <= 2).
    #[arg(long)]
    env_offset: Option<f32>,
    /// Stop early once the self-estimated relative RMSE (two half-bakes) is below this
    /// fraction, e.g. 0.02; --directions is then the most it runs.
    #[arg(long)]
    target_error: Option<f64>,
    /// Stop the direction loop after this many seconds of bake time.
    #[arg(long)]
    time_budget: Option<f64>,
    /// Use the first Vulkan device whose name contains this.
    #[arg(long)]
    device: Option<String>,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Switch {
    On,
    Off,
}

#[derive(Subcommand)]
enum Command {
    /// Bake the light maps of a glTF scene.
    Bake {
        /// Scene file (.gltf or .glb).
        scene: PathBuf,
        /// Output directory for <lightmap>.exr, <lightmap>.png and manifest.json.
        #[arg(short, long)]
        output: PathBuf,
        #[command(flatten)]
        args: BakeArgs,
    },
    /// Measure time per direction, throughput and memory at several bundle resolutions.
    Bench {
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
        #[arg(long)]
        device: Option<String>,
    },
    /// Draw the scene with its baked light maps through a perspective camera (the runtime's
    /// view, through the same tessellation stages as the bake) into a tone-mapped PNG.
    Render {
        /// Scene file (.gltf or .glb).
        scene: PathBuf,
        /// Directory of a bake of this scene (its <lightmap>.exr files).
        #[arg(long)]
        lightmaps: PathBuf,
        /// glTF camera to look through (default: the first one, else an automatic view).
        #[arg(long)]
        camera: Option<String>,
        /// Image size, WIDTHxHEIGHT.
        #[arg(long, default_value = "960x720")]
        size: String,
        /// Output PNG.
        #[arg(short, long)]
        output: PathBuf,
        /// Also write the linear radiance (before tone mapping) as an EXR.
        #[arg(long)]
        exr: Option<PathBuf>,
        /// Light-map resolution the bake used for nodes without lightmap_res.
        #[arg(long, default_value_t = 256)]
        lightmap_res: u32,
        #[arg(long)]
        device: Option<String>,
    },
    /// Bake over a grid of direction counts × bundle resolutions and chart relative RMSE
    /// against time (sweep.csv, sweep.md, sweep.png).
    Sweep {
        /// Scene file (.gltf or .glb).
        scene: PathBuf,
        /// Output directory (also caches the CPU reference).
        #[arg(short, long)]
        output: PathBuf,
        /// Direction counts to bake, comma-separated.
        #[arg(long, value_delimiter = ',', default_values_t = [64u32, 256, 1024, 4096])]
        directions: Vec<u32>,
        /// Bundle resolutions to bake, comma-separated.
        #[arg(long, value_delimiter = ',', default_values_t = [256u32, 512, 1024])]
        bundle_res: Vec<u32>,
        /// Light-map resolution for nodes whose extras don't set lightmap_res.
        #[arg(long, default_value_t = 256)]
        lightmap_res: u32,
        /// Paths per texel of the CPU reference (scenes without extras.bundlebake.expected);
        /// its noise falls as 1/sqrt(N): the Cornell box's floor is 0.5 % at 32768 (26 min on
        /// 2 shared cores, once: it is cached in the output directory).
        #[arg(long, default_value_t = 32768)]
        reference_samples: u32,
        /// Seed of the CPU reference.
        #[arg(long, default_value_t = 0)]
        reference_seed: u64,
        /// Seed of every bake.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Points the direct pass samples on the emitters, in every bake.
        #[arg(long, default_value_t = 256)]
        light_samples: u32,
        #[arg(long)]
        device: Option<String>,
    },
    /// Write the bundled scenes (Cornell box and analytic test scenes) into a directory.
    MakeScenes { dir: PathBuf },
}

fn settings_from(args: &BakeArgs) -> BakeSettings {
    BakeSettings {
        directions: args.directions,
        bundle_res: args.bundle_res,
        seed: args.seed,
        sampler: match args.sampler {
            SamplerArg::Stratified => Sampler::Stratified,
            SamplerArg::Random => Sampler::Random,
        },
        lookup_window: args.lookup_window,
        burn_in: args.burn_in,
        initial_node_capacity: args.node_capacity,
        max_node_capacity: args.max_node_capacity,
        direct_light: args.direct == Switch::On,
        light_samples: args.light_samples,
        shadow_res: args.shadow_res,
        env_importance: args.env_importance == Switch::On,
        focus_windows: args.focus_windows == Switch::On,
        env_offset: args.env_offset,
        target_error: args.target_error,
        time_budget: args.time_budget,
        ..BakeSettings::default()
    }
}

fn open_context(device: Option<String>) -> Result<Arc<Context>> {
    let ctx = Context::new(&ContextDesc::from_env(device))?;
    eprintln!(
        "device: {}{}",
        ctx.describe(),
        if ctx.validation_enabled() {
            " [validation on]"
        } else {
            ""
        }
    );
    Ok(ctx)
}

fn load_scene(path: &Path, lightmap_res: u32) -> Result<Scene> {
    if lightmap_res == 0 || lightmap_res > scene::MAX_LIGHTMAP_RES {
        bail!(
            "--lightmap-res must be in 1..={}, got {lightmap_res}",
            scene::MAX_LIGHTMAP_RES
        );
    }
    scene::load(
        path,
        &LoadOptions {
            default_lightmap_res: lightmap_res,
        },
    )
}

/// Bakes with a progress bar and fails if the validation layer spoke.
fn run_bake(ctx: &Arc<Context>, scene: &Scene, settings: &BakeSettings) -> Result<BakeOutput> {
    let bar = indicatif::ProgressBar::new(settings.directions as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} directions, {elapsed} elapsed, ~{eta} left",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let output = bake::bake(ctx, scene, settings, &mut |done, _| {
        bar.set_position(done as u64)
    });
    bar.finish_and_clear();
    let output = output?;
    let messages = ctx.validation_messages();
    if !messages.is_empty() {
        bail!(
            "the Vulkan validation layer reported {} message(s); nothing was written",
            messages.len()
        );
    }
    Ok(output)
}

fn bake_command(scene_path: &Path, out_dir: &Path, args: &BakeArgs) -> Result<()> {
    let settings = settings_from(args);
    let scene = load_scene(scene_path, args.lightmap_res)?;
    let ctx = open_context(args.device.clone())?;
    let settings = BakeSettings {
        tessellation_cap: bake::surface::level_cap(&ctx),
        ..settings
    };
    for pass in bake::BakePlan::new(&scene, &settings).passes {
        eprintln!(
            "  {} {}: {}",
            if pass.runs { "+" } else { "-" },
            pass.name,
            pass.why
        );
    }
    let output = run_bake(&ctx, &scene, &settings)?;
    if let Some(wanted) = output.plan.burn_in_wanted {
        eprintln!(
            "warning: albedo {:.3} needs {wanted} burn-in directions for <0.5% bias; only {} of {} were used — raise --directions",
            scene.max_albedo(),
            output.stats.burn_in,
            settings.directions
        );
    }

    std::fs::create_dir_all(out_dir)
        .with_context(|| format!("creating output directory '{}'", out_dir.display()))?;
    for (desc, image) in scene.lightmaps.iter().zip(&output.lightmaps) {
        io::write_exr(&out_dir.join(format!("{}.exr", desc.name)), image)?;
        io::write_preview_png(&out_dir.join(format!("{}.png", desc.name)), image)?;
    }
    io::write_json(
        &out_dir.join("manifest.json"),
        &io::manifest(&scene, &settings, &output, &ctx.describe()),
    )?;

    let s = &output.stats;
    println!(
        "baked {} light map(s) of '{}': {} directions ({} burn-in) at {}², {} fragments, {} pairs, {:.3e} pairs/s, {:.2} s -> {}",
        scene.lightmaps.len(),
        scene_path.display(),
        s.directions,
        s.burn_in,
        settings.bundle_res,
        s.fragments,
        s.fragment_pairs,
        s.fragment_pairs as f64 / s.seconds.max(1e-9),
        s.seconds,
        out_dir.display()
    );
    println!(
        "  stopped by {}; self-estimated relative RMSE (bundles): {}",
        s.stopped_by,
        s.estimated_rel_rmse
            .map_or("n/a".to_string(), |e| format!("{:.2} %", 100.0 * e))
    );
    if s.direct.lights > 0 {
        println!(
            "  direct pass: {} light samples, {} shadow-map faces at {}², {:.2} s; bundles {:.2} s",
            s.direct.lights,
            s.direct.shadow_faces,
            s.direct.resolution,
            s.direct_seconds,
            s.bundle_seconds
        );
    }
    Ok(())
}

fn parse_size(size: &str) -> Result<[u32; 2]> {
    let parsed = size
        .split_once(['x', 'X'])
        .and_then(|(w, h)| Some([w.trim().parse().ok()?, h.trim().parse().ok()?]));
    match parsed {
        Some([w, h]) if w > 0 && h > 0 => Ok([w, h]),
        _ => bail!("--size must be WIDTHxHEIGHT with positive integers, got '{size}'"),
    }
}

#[allow(clippy::too_many_arguments)]
fn render_command(
    scene_path: &Path,
    lightmap_dir: &Path,
    camera: Option<&str>,
    size: &str,
    output: &Path,
    exr: Option<&Path>,
    lightmap_res: u32,
    device: Option<String>,
) -> Result<()> {
    let size = parse_size(size)?;
    let scene = load_scene(scene_path, lightmap_res)?;
    let view = match camera {
        Some(name) => {
            let c = scene
                .cameras
                .iter()
                .find(|c| c.name == name)
                .ok_or_else(|| {
                    let names: Vec<_> = scene.cameras.iter().map(|c| c.name.as_str()).collect();
                    anyhow::anyhow!(
                        "--camera '{name}': '{}' has no such camera (it has: {})",
                        scene_path.display(),
                        if names.is_empty() {
                            "none".to_string()
                        } else {
                            names.join(", ")
                        }
                    )
                })?;
            render::View::from_camera(c)
        }
        None => scene
            .cameras
            .first()
            .map(render::View::from_camera)
            .unwrap_or_else(|| render::View::automatic(&scene)),
    };
    let lightmaps = render::read_lightmaps(&scene, lightmap_dir)?;
    let ctx = open_context(device)?;
    let picture = render::render(&ctx, &scene, &lightmaps, &view, size)?;
    let messages = ctx.validation_messages();
    if !messages.is_empty() {
        bail!(
            "the Vulkan validation layer reported {} message(s); nothing was written",
            messages.len()
        );
    }
    let image = picture.to_image();
    io::write_preview_png(output, &image)?;
    if let Some(exr) = exr {
        io::write_exr(exr, &image)?;
    }
    println!(
        "rendered '{}' at {}x{} -> {}",
        scene_path.display(),
        size[0],
        size[1],
        output.display()
    );
    Ok(())
}

fn bench_command(
    scene_path: Option<PathBuf>,
    resolutions: &[u32],
    directions: u32,
    compare_direct: bool,
    device: Option<String>,
) -> Result<()> {
    let scene = match scene_path {
        Some(path) => load_scene(&path, 256)?,
        None => {
            let dir = std::env::temp_dir().join(format!("bundlebake-bench-{}", std::process::id()));
            std::fs::create_dir_all(&dir)?;
            let path = dir.join("cornell_box.gltf");
            library::cornell_box().write_gltf(&path)?;
            let scene = load_scene(&path, 256)?;
            let _ = std::fs::remove_dir_all(&dir);
            scene
        }
    };
    let ctx = open_context(device)?;
    println!(
        "scene '{}': {} triangles, {} texels; {directions} directions per row",
        scene.source.display(),
        scene.triangle_count(),
        scene.texel_count()
    );
    println!("| bundle | ms/direction (wall) | raster+list ms | exchange ms | resolve ms | fragments/s (raster) | pairs/s (exchange) | pairs/s (wall) | direct pass s | peak device MiB |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for &res in resolutions {
        let settings = BakeSettings {
            directions,
            bundle_res: res,
            burn_in: Some(0),
            ..Default::default()
        };
        ctx.reset_peak_allocated_bytes();
        let out = run_bake(&ctx, &scene, &settings)?;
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
        if res == resolutions[0] && s.direct.lights > 0 {
            println!(
                "  direct pass: {} light samples, {} shadow faces at {}², {} batches, {:.2} s",
                s.direct.lights,
                s.direct.shadow_faces,
                s.direct.resolution,
                s.direct.batches,
                s.direct_seconds
            );
        }
    }
    if compare_direct {
        compare_direct_pass(&ctx, &scene, resolutions[0])?;
    }
    Ok(())
}

/// Time per direction with tessellation off and at levels 4, 16, 64 (the tessellation issue's
/// benchmark), on a displaced Phong plane and on the Cornell box with flat-tessellated blocks.
fn bench_tessellation(bundle_res: u32, directions: u32, device: Option<String>) -> Result<()> {
    use serde_json::json;
    let ctx = open_context(device)?;
    let dir = std::env::temp_dir().join(format!("bundlebake-bench-tess-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    println!("{directions} directions per row at {bundle_res}² bundles");
    println!("| scene | tessellation | triangles drawn | ms/direction (wall) | raster+list ms | exchange ms | fragments/direction |");
    println!("|---|---|---|---|---|---|---|");
    let levels: [Option<u32>; 4] = [None, Some(4), Some(16), Some(64)];
    for (name, scene_of) in [
        (
            "displaced plane",
            &(|level: Option<u32>| {
                library::displaced_ground(
                    level.map(|l| json!({"mode": "phong", "level": l, "displacement": {"scale": 0.15, "bias": -0.05}})),
                    4,
                    1.5,
                    64,
                )
            }) as &dyn Fn(Option<u32>) -> scene::builder::SceneBuilder,
        ),
        (
            "Cornell box, tessellated blocks",
            &(|level: Option<u32>| {
                library::cornell_box_with(level.map(|l| json!({"mode": "flat", "level": l})))
            }),
        ),
    ] {
        for level in levels {
            let path = dir.join("scene.gltf");
            scene_of(level).write_gltf(&path)?;
            let scene = load_scene(&path, 256)?;
            let settings = BakeSettings {
                directions,
                bundle_res,
                burn_in: Some(0),
                ..Default::default()
            };
            let out = run_bake(&ctx, &scene, &settings)?;
            let cap = bake::surface::level_cap(&ctx);
            let triangles: u64 = scene
                .instances
                .iter()
                .map(|i| match &scene.materials[i.material].tessellation {
                    Some(t) => scene::tessellation::tessellated_counts(i, t, cap).0,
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
    let _ = std::fs::remove_dir_all(&dir);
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
                bake::post::relative_rmse(&out.lightmaps, &converged.lightmaps)
            );
        }
    }
    Ok(())
}

fn sweep_command(
    scene_path: &Path,
    out_dir: &Path,
    lightmap_res: u32,
    settings: &sweep::SweepSettings,
    device: Option<String>,
) -> Result<()> {
    let scene = load_scene(scene_path, lightmap_res)?;
    let ctx = open_context(device)?;
    let report = sweep::run(&ctx, &scene, settings, out_dir, &mut |s| {
        run_bake(&ctx, &scene, s)
    })?;
    println!(
        "swept '{}': {} bake(s) -> {}",
        scene_path.display(),
        report.rows.len(),
        report
            .files
            .iter()
            .map(|f| f.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Bake {
            scene,
            output,
            args,
        } => bake_command(scene, output, args),
        Command::Bench {
            scene,
            bundle_res,
            directions,
            compare_direct,
            tessellation,
            device,
        } => {
            if *tessellation {
                bench_tessellation(bundle_res[0], *directions, device.clone())
            } else {
                bench_command(
                    scene.clone(),
                    bundle_res,
                    *directions,
                    *compare_direct,
                    device.clone(),
                )
            }
        }
        Command::Render {
            scene,
            lightmaps,
            camera,
            size,
            output,
            exr,
            lightmap_res,
            device,
        } => render_command(
            scene,
            lightmaps,
            camera.as_deref(),
            size,
            output,
            exr.as_deref(),
            *lightmap_res,
            device.clone(),
        ),
        Command::Sweep {
            scene,
            output,
            directions,
            bundle_res,
            lightmap_res,
            reference_samples,
            reference_seed,
            seed,
            light_samples,
            device,
        } => {
            let settings = sweep::SweepSettings {
                directions: directions.clone(),
                bundle_res: bundle_res.clone(),
                bake: BakeSettings {
                    seed: *seed,
                    light_samples: *light_samples,
                    ..Default::default()
                },
                reference: ReferenceSettings {
                    samples_per_texel: *reference_samples,
                    seed: *reference_seed,
                    ..Default::default()
                },
            };
            sweep_command(scene, output, *lightmap_res, &settings, device.clone())
        }
        Command::MakeScenes { dir } => library::write_bundled(dir).map(|paths| {
            for p in paths {
                println!("wrote {}", p.display());
            }
        }),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
