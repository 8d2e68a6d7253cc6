//! `bundlebake bake`: the bake's options (their defaults are `BakeSettings::default`'s), the
//! plan printed before the work, and the light maps, previews and manifest written after,
//! all or nothing (`io::staging`): a failure, a bake that accumulated nothing, or SIGINT /
//! SIGTERM leave OUT as it was.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context as _, Result};
use clap::ValueEnum;

use super::{
    load_scene, open_context, report_light_units, require_light, run_bake, LightingArgs,
    LightmapArgs,
};
use bundlebake::bake::plan::CELLS_FROM_BORDER_SHARE;
use bundlebake::bake::resolution::{self, ResolutionChoice};
use bundlebake::bake::shard::Shard;
use bundlebake::bake::{
    directional, interrupt, manifest, BakePlan, BakeSettings, Denoise, Directional, Pass, Sampler,
};
use bundlebake::io;
use bundlebake::scene::gltf::baked;
use bundlebake::scene::Scene;

fn defaults() -> BakeSettings {
    BakeSettings::default()
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SamplerArg {
    Stratified,
    Random,
}

impl From<Sampler> for SamplerArg {
    fn from(sampler: Sampler) -> Self {
        match sampler {
            Sampler::Stratified => Self::Stratified,
            Sampler::Random => Self::Random,
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum DirectionalArg {
    Off,
    /// L1 spherical harmonics of incident radiance, <lightmap>.sh.exr.
    ShL1,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum DenoiseArg {
    Off,
    /// Open Image Denoise's light-map filter (a build with the `oidn` feature).
    Oidn,
}

impl From<DenoiseArg> for Denoise {
    fn from(arg: DenoiseArg) -> Self {
        match arg {
            DenoiseArg::Off => Self::Off,
            DenoiseArg::Oidn => Self::Oidn,
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Switch {
    On,
    Off,
}

impl Switch {
    fn from(on: bool) -> Self {
        if on {
            Self::On
        } else {
            Self::Off
        }
    }
}

#[derive(clap::Args, Clone)]
pub struct BakeCommand {
    /// Scene file (.gltf or .glb).
    pub(super) scene: PathBuf,
    /// Output directory for <lightmap>.exr, <lightmap>.png, manifest.json and the baked
    /// glTF (<scene>.gltf and <scene>.bin: the input with its light-map layout). Replaced
    /// as a whole: afterwards it holds this bake's files and files not ours, or is as it was.
    #[arg(short, long)]
    output: PathBuf,
    #[command(flatten)]
    pub(super) args: BakeArgs,
}

#[derive(clap::Args, Clone)]
pub struct BakeArgs {
    /// Bundle directions, burn-in included (typical 256-10000) [default: 1024; with
    /// --target-error, as many as it takes, up to 1048576, unless given].
    #[arg(long)]
    directions: Option<u32>,
    /// Bundle resolution in pixels per side (the window spans the scene's bounding sphere)
    /// [default: chosen from the light maps' texel size, 64-1024; the plan says which].
    #[arg(long)]
    bundle_res: Option<u32>,
    #[command(flatten)]
    pub(super) lightmap: LightmapArgs,
    /// Seed of the direction sequence; the same seed gives the same light maps.
    #[arg(long, default_value_t = defaults().seed)]
    seed: u64,
    /// How bundle directions are drawn.
    #[arg(long = "directions-sampler", value_enum, default_value_t = SamplerArg::from(defaults().sampler))]
    sampler: SamplerArg,
    /// Lookups average over about this many recent directions (>= 1).
    #[arg(long, default_value_t = defaults().lookup_window)]
    lookup_window: f32,
    /// Lookup cells per light-map texel side (1-4): the bake keeps its lookups on a grid this much finer than the light maps and adds the cells back into texels, so light leaks less into gaps and corners narrower than a texel (costs memory and resolve time, not fragments) [default: where a quarter or more of the texels lie on chart borders, the finest whose cells still get half a fragment a direction, else 1; the plan says which]
    #[arg(long)]
    lookup_detail: Option<u32>,
    /// Directional light maps beside the irradiance maps: sh-l1 writes <lightmap>.sh.exr, per texel the L1 spherical harmonics of incident radiance (layers L0, L1x, L1y, L1z, RGB each, world axes; README, "Directional light maps"), from the same directions and light samples
    #[arg(long, value_enum, default_value_t = DirectionalArg::Off)]
    pub(super) directional: DirectionalArg,
    /// Denoise the finished light maps: oidn runs Open Image Denoise's RTLightmap filter on each chart apart (no light crosses a gutter), and the two half-bakes apart for the self-estimate of the denoised maps; needs a build with the `oidn` feature (README, "Denoising")
    #[arg(long, value_enum, default_value_t = DenoiseArg::Off)]
    denoise: DenoiseArg,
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
    #[arg(long, value_enum, default_value_t = Switch::from(defaults().direct_light))]
    direct: Switch,
    /// Points sampled on the emitters by the direct pass.
    #[arg(long, default_value_t = defaults().light_samples)]
    light_samples: u32,
    /// Shadow-map resolution per cube face (default: from the light maps' texel size).
    #[arg(long)]
    shadow_res: Option<u32>,
    /// Draw bundle directions by the environment map (paper eq. 2) when it varies.
    #[arg(long, value_enum, default_value_t = Switch::from(defaults().env_importance))]
    env_importance: Switch,
    /// Give light maps whose texels are much finer than the bundle's pixels (a small object
    /// in a vast scene) their own bundle window each direction.
    #[arg(long, value_enum, default_value_t = Switch::from(defaults().focus_windows))]
    focus_windows: Switch,
    /// After the directions, measure the lookups' resolution bias (light leaking into gaps narrower than a lookup cell, which the two half-bakes cannot see) with up to 64 more directions (a quarter of the accumulated ones) against frozen and coarsened lookups, and count it in the self-estimate (README, "Self-estimated error")
    #[arg(long, value_enum, default_value_t = Switch::from(defaults().probe_lookup_bias))]
    lookup_bias_probe: Switch,
    /// Offset Lo in p(w) ~ Le(w) + Le(-w) + 2 Lo (default: the map's mean luminance, which
    /// keeps half the directions uniform and every weight <= 2).
    #[arg(long)]
    env_offset: Option<f32>,
    /// Stop once the self-estimated relative error (noise from two half-bakes and the bias of
    /// bounces not yet arrived) is below this fraction, e.g. 0.02; --time-budget (and
    /// --directions, when given) cap it, and a bake stopped short says "not converged", as
    /// does one whose lookups' resolution bias (measured after the directions) keeps it above.
    #[arg(long)]
    target_error: Option<f64>,
    /// Stop the direction loop after this many seconds of bake time. Without --directions
    /// the bake then runs as many directions as the budget allows.
    #[arg(long)]
    time_budget: Option<f64>,
    /// Use the first Vulkan device whose name contains this.
    #[arg(long)]
    device: Option<String>,
    /// Bake on several Vulkan devices at once: one shard of the directions per device, run side by side in this process and merged in memory (README, "Shards"). all: every usable device; or a comma-separated list of device numbers (0 = the first usable device) or name parts, a device given twice taking two shards
    #[arg(long, value_name = "all|LIST", conflicts_with_all = ["device", "shard"])]
    devices: Option<String>,
    /// Bake the i-th of N ranges of the directions (0 <= i < N), with a burn-in of its own, and write what it gathered (OUT/shards.bin and a manifest) instead of light maps; `bundlebake merge` adds the N shards into the maps one bake of all the directions writes (README, "Shards")
    #[arg(long, value_name = "i/N", value_parser = parse_shard)]
    pub(super) shard: Option<Shard>,
    #[command(flatten)]
    pub(super) lighting: LightingArgs,
}

fn parse_shard(text: &str) -> Result<Shard, String> {
    Shard::parse(text).map_err(|e| e.to_string())
}

/// Directions a bake with `--target-error` or `--time-budget` runs at most when
/// `--directions` is not given: the target or the budget ends it. A budget alone used to stop
/// at the default 1024 directions, short of the budget: a user who gives a budget wants the
/// best answer within it.
const OPEN_ENDED_MAX_DIRECTIONS: u32 = 1 << 20;

impl BakeArgs {
    /// The bake's settings for `scene`, and the chosen bundle resolution when
    /// `--bundle-res` was not given.
    pub(super) fn settings(&self, scene: &Scene) -> (BakeSettings, Option<ResolutionChoice>) {
        let (bundle_res, chosen) = match self.bundle_res {
            Some(asked) => (asked, None),
            None => {
                let choice = resolution::choose(scene);
                (choice.resolution, Some(choice))
            }
        };
        let settings = BakeSettings {
            directions: self.directions.unwrap_or(
                if self.target_error.is_some() || self.time_budget.is_some() {
                    OPEN_ENDED_MAX_DIRECTIONS
                } else {
                    defaults().directions
                },
            ),
            bundle_res,
            seed: self.seed,
            sampler: match self.sampler {
                SamplerArg::Stratified => Sampler::Stratified,
                SamplerArg::Random => Sampler::Random,
            },
            lookup_window: self.lookup_window,
            lookup_detail: self.lookup_detail,
            burn_in: self.burn_in,
            initial_node_capacity: self.node_capacity,
            max_node_capacity: self.max_node_capacity,
            direct_light: self.direct == Switch::On,
            light_samples: self.light_samples,
            shadow_res: self.shadow_res,
            env_importance: self.env_importance == Switch::On,
            focus_windows: self.focus_windows == Switch::On,
            probe_lookup_bias: self.lookup_bias_probe == Switch::On,
            env_offset: self.env_offset,
            target_error: self.target_error,
            time_budget: self.time_budget,
            directional: match self.directional {
                DirectionalArg::Off => Directional::Off,
                DirectionalArg::ShL1 => Directional::ShL1,
            },
            denoise: self.denoise.into(),
            shard: self.shard.unwrap_or(Shard::WHOLE),
            ..defaults()
        };
        (settings, chosen)
    }

    /// What the manifest says of this command line's bake on `device`.
    pub(super) fn manifest_run<'a>(
        &'a self,
        device: &'a str,
        output: &bundlebake::bake::BakeOutput,
        baked_gltf: &'a baked::BakedGltf,
        chosen: Option<&'a ResolutionChoice>,
    ) -> manifest::Run<'a> {
        manifest::Run {
            device,
            default_lightmap_res: self.lightmap.resolution(),
            texel_size: self.lightmap.texel_size,
            uv: self.lightmap.uv.unwrap_or(super::UvArg::Auto).name(),
            preview_exposure: io::preview_exposure(&output.lightmaps.iter().collect::<Vec<_>>()),
            light_units: self.lighting.light_units().describe(),
            baked_gltf: Some(baked_gltf),
            bundle_resolution_chosen: chosen.map(|c| c.why.as_str()),
        }
    }
}

impl BakeCommand {
    pub fn run(&self) -> Result<()> {
        let (scene_path, out_dir, args) = (&self.scene, &self.output, &self.args);
        let scene = load_scene(scene_path, &args.lightmap, &args.lighting)?;
        report_light_units(scene_path, &scene, &args.lighting)?;
        // Built before the GPU work, so input it cannot carry over fails early and writes nothing.
        let started = std::time::Instant::now();
        let directional = args.directional == DirectionalArg::ShL1;
        let baked_gltf = baked::baked_gltf(&scene, &baked::stem_of(scene_path), directional)?;
        let baked_seconds = started.elapsed().as_secs_f64();
        let contexts = match &args.devices {
            Some(list) => super::merge::open_contexts(list)?,
            None => vec![open_context(args.device.clone())?],
        };
        let ctx = contexts[0].clone();
        let (settings, chosen) = args.settings(&scene);
        // Every device's limits: shards on several devices run the same settings.
        let settings = contexts
            .iter()
            .fold(settings, |settings, ctx| settings.for_device(ctx));
        if let Some(choice) = &chosen {
            eprintln!("  bundle resolution {}²: {}", choice.resolution, choice.why);
        }
        let plan = BakePlan::new(&scene, &settings);
        for p in &plan.passes {
            let mark = if p.runs { "+" } else { "-" };
            eprintln!("  {mark} {}: {}", p.pass, p.why);
        }
        require_light(scene_path, &plan)?;
        report_renamed_maps(&scene);
        // From here a signal only sets a flag: the loop stops at the next direction, the
        // writer before its next file, and the staging folder goes with the error.
        ctrlc::set_handler(interrupt::request).context("installing the SIGINT/SIGTERM handler")?;
        let staging = io::Staging::new(out_dir)?;
        if args.shard.is_some() {
            return super::merge::bake_shard(staging, scene_path, out_dir, &scene, &settings, &ctx);
        }
        let output = match args.devices {
            Some(_) => super::merge::bake_on_devices(&contexts, &scene, &settings)?,
            None => run_bake(&ctx, &scene, &settings)?,
        };
        stop_if_interrupted(out_dir)?;
        require_accumulated(&output.stats, &output.plan, &settings)?;
        if let Some(why) = output.stats.not_converged(settings.target_error) {
            eprintln!("warning: {why}; raise --time-budget or --directions");
        }
        let device = contexts
            .iter()
            .map(|c| c.describe())
            .collect::<Vec<_>>()
            .join("; ");
        let run = args.manifest_run(&device, &output, &baked_gltf, chosen.as_ref());
        let merged = args
            .devices
            .as_ref()
            .map(|_| super::merge::Merged::all(contexts.len() as u32));
        write_outputs(
            staging,
            out_dir,
            &scene,
            &settings,
            &output,
            &run,
            merged.as_ref(),
        )?;
        print_summary(scene_path, out_dir, &scene, &settings, &output);
        let r = baked_gltf.rewritten;
        println!(
            "  baked glTF: {} ({} primitive(s) with generated UVs, {} mesh copies, {} image(s) embedded, {} bytes, {:.3} s)",
            out_dir.join(baked_gltf.gltf_name()).display(),
            r.primitives,
            r.mesh_copies,
            baked_gltf.embedded_images,
            baked_gltf.files.iter().map(|f| f.bytes.len()).sum::<usize>(),
            baked_seconds
        );
        Ok(())
    }
}

/// Every file of the bake, into the staging folder, then into `out_dir` in one swap
/// (`io::staging`): `out_dir` ends with this bake's complete set or as it was. `merged`:
/// a merge's account of its shards, and their records when it keeps them.
pub(super) fn write_outputs(
    mut staging: io::Staging,
    out_dir: &Path,
    scene: &bundlebake::scene::Scene,
    settings: &BakeSettings,
    output: &bundlebake::bake::BakeOutput,
    run: &manifest::Run,
    merged: Option<&super::merge::Merged>,
) -> Result<()> {
    for (desc, image) in scene.lightmaps.iter().zip(&output.lightmaps) {
        stop_if_interrupted(out_dir)?;
        staging.write(&format!("{}.exr", desc.name), |p| io::write_exr(p, image))?;
        staging.write(&format!("{}.png", desc.name), |p| {
            io::write_preview_png(p, image, run.preview_exposure)
        })?;
    }
    for (desc, map) in scene
        .lightmaps
        .iter()
        .zip(output.directional.iter().flatten())
    {
        stop_if_interrupted(out_dir)?;
        staging.write(&manifest::directional_file(&desc.name), |p| {
            io::write_exr_layers(p, &directional::BASIS, &map.coefficients)
        })?;
    }
    // The .bin before the .gltf that refers to it, the manifest last.
    for file in run.baked_gltf.iter().flat_map(|b| &b.files) {
        staging.write(&file.name, |p| io::write_bytes(p, &file.bytes))?;
    }
    let mut manifest = manifest::manifest(scene, settings, output, run);
    if let Some(merged) = merged {
        merged.write(&mut staging, &mut manifest)?;
    }
    staging.write(baked::MANIFEST, |p| io::write_json(p, &manifest))?;
    stop_if_interrupted(out_dir)?;
    // Past this point a signal waits: the swap is a few renames, and undone on failure.
    staging.commit().with_context(|| {
        format!(
            "moving the bake into '{}' (it is as it was)",
            out_dir.display()
        )
    })
}

/// Fails, and so drops the staging folder, once SIGINT or SIGTERM has been received.
pub(super) fn stop_if_interrupted(out_dir: &Path) -> Result<()> {
    if interrupt::requested() {
        bail!(
            "interrupted (SIGINT/SIGTERM): nothing written, '{}' is as it was",
            out_dir.display()
        );
    }
    Ok(())
}

/// A bake whose direction loop ended before any direction was accumulated (all burn-in)
/// has no bundle estimate: its maps would be black or direct light alone, so it is not
/// written as if it were a bake.
pub(super) fn require_accumulated(
    s: &bundlebake::bake::BakeStats,
    plan: &BakePlan,
    settings: &BakeSettings,
) -> Result<()> {
    if !plan.runs(Pass::Bundles) || s.directions > s.burn_in {
        return Ok(());
    }
    bail!(
        "no direction was accumulated: the loop stopped by {} after {} of {} directions, all of them burn-in; nothing written — raise --time-budget or --directions, or lower --burn-in",
        s.stopped_by,
        s.directions,
        settings.shard.directions(settings.directions).len(),
    )
}

/// Says which maps took another name than they asked for (the manifest records it too).
pub(super) fn report_renamed_maps(scene: &bundlebake::scene::Scene) {
    for lm in &scene.lightmaps {
        if let Some(wanted) = &lm.wanted_name {
            eprintln!(
                "warning: light map '{wanted}' of node(s) {} is written as '{}': another map has that name (names are compared ignoring case)",
                lm.nodes.iter().map(|n| format!("'{n}'")).collect::<Vec<_>>().join(", "),
                lm.name
            );
        }
    }
}

/// A relative error as the summaries print it: "1.23 %", or "n/a".
pub(super) fn percent(e: Option<f64>) -> String {
    e.map_or("n/a".to_string(), |e| format!("{:.2} %", 100.0 * e))
}

pub(super) fn print_summary(
    scene_path: &Path,
    out_dir: &Path,
    scene: &bundlebake::scene::Scene,
    settings: &BakeSettings,
    output: &bundlebake::bake::BakeOutput,
) {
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
        "  stopped by {}; self-estimated relative RMSE: {} (bundle noise {}, unconverged bounces {}, lookup resolution {}, sparse texels' prior {}, direct light samples {}; measured transport {})",
        s.stopped_by,
        percent(s.estimated_rel_rmse),
        percent(s.estimated_noise),
        percent(s.estimated_bias),
        s.estimated_lookup_bias.map_or("n/a".to_string(), |b| format!(
            "{:.2} % by a probe of {:.1} s",
            100.0 * b,
            s.lookup_probe_seconds
        )),
        percent(s.estimated_sparse_bias),
        percent(s.estimated_direct_noise),
        s.transport.map_or("n/a".to_string(), |t| format!("{t:.3}")),
    );
    if let Some(d) = &s.denoise {
        println!(
            "  denoised: {} charts by {} in {:.2} s (+{:.2} s for the two half-bakes); self-estimated relative RMSE of the denoised maps: {} (noise left {})",
            d.charts,
            d.filter,
            d.seconds,
            d.estimate_seconds,
            percent(s.denoised_rel_rmse),
            percent(d.noise),
        );
    }
    if let Some(share) = output
        .plan
        .chart_border_share
        .filter(|&share| share >= CELLS_FROM_BORDER_SHARE && s.estimated_rel_rmse.is_some())
    {
        println!(
            "  note: {:.0} % of the texels lie on chart borders; the estimate counts the light lookups leak into gaps narrower than a cell (when the probe runs), but not where a border texel's few fragments and its footprint disagree (on the 2CylinderEngine sample the error was 1.4-1.8x the estimate); smaller texels (--texel-size) lower both",
            100.0 * share
        );
    }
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
}
