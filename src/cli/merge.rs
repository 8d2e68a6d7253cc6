//! `bake --shard i/N` and `bundlebake merge`: a bake split into shards that run anywhere
//! (processes, machines, a job scheduler's tasks) and their merge into the maps one bake of
//! all the directions writes ([`bundlebake::bake::shard`]). Both write all or nothing, as
//! `bake` does.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{bail, Context as _, Result};
use clap::Parser;

use super::bake::{
    percent, print_summary, report_renamed_maps, require_accumulated, stop_if_interrupted,
    write_outputs, BakeCommand, DirectionalArg,
};
use super::{load_scene, report_light_units, run_gathered};
use bundlebake::bake::shard::{self, Shard, ShardHeader, ShardRecord, SHARDS_FILE};
use bundlebake::bake::{denoise, interrupt, manifest, BakeSettings, Prepared};
use bundlebake::io;
use bundlebake::scene::gltf::baked;
use bundlebake::scene::Scene;
use bundlebake::vk::{Context, ContextDesc};

/// Writes a shard's bake into `staging`: its record (`shards.bin`) and a manifest that says
/// which shard of which bake it is, then swaps them into `out_dir`.
pub(super) fn bake_shard(
    mut staging: io::Staging,
    scene_path: &Path,
    out_dir: &Path,
    scene: &Scene,
    settings: &BakeSettings,
    ctx: &Arc<Context>,
) -> Result<()> {
    // What the merge replays: this command line, from this folder.
    let arguments = std::env::args_os()
        .skip(2)
        .map(|a| {
            a.into_string().map_err(|a| {
                anyhow::anyhow!("command-line argument {a:?} is not UTF-8; a shard records its command line for the merge")
            })
        })
        .collect::<Result<Vec<_>>>()?;
    let working_dir = std::env::current_dir().context("reading the working folder")?;
    let scene_file =
        std::fs::read(scene_path).with_context(|| format!("reading '{}'", scene_path.display()))?;
    let (prepared, gathered) = run_gathered(ctx, scene, settings)?;
    stop_if_interrupted(out_dir)?;
    require_accumulated(&gathered.stats, &prepared.plan, settings)?;
    if let Some(why) = gathered.stats.not_converged(settings.target_error) {
        eprintln!("warning: shard {}: {why}; the merge adds it as it is (a longer shard, more --directions, burns in further)", settings.shard);
    }
    let s = &gathered.stats;
    let range = settings.shard.directions(settings.directions);
    let header = ShardHeader {
        shard: settings.shard,
        directions: settings.directions,
        settings: shard::settings_fingerprint(settings),
        scene_hash: shard::scene_hash(&scene_file, &prepared),
        texels: prepared.texels().0.len(),
        tessellation_cap: settings.tessellation_cap,
        arguments,
        working_dir: working_dir.display().to_string(),
        scene: std::path::absolute(scene_path)
            .unwrap_or(scene_path.to_path_buf())
            .display()
            .to_string(),
        device: ctx.describe(),
        stats: s.clone(),
    };
    let record = ShardRecord {
        header,
        results: gathered.results,
    };
    let bytes = shard::encode(&[&record])?;
    staging.write(SHARDS_FILE, |p| io::write_bytes(p, &bytes))?;
    let s = &record.header.stats;
    let summary = serde_json::json!({
        "generator": manifest::GENERATOR,
        "kind": "shard",
        "shard": settings.shard.to_string(),
        "scene": record.header.scene,
        "scene_hash": record.header.scene_hash,
        "settings": record.header.settings,
        "directions": settings.directions,
        "shard_directions": [range.start, range.end],
        "directions_run": s.directions,
        "burn_in_directions": s.burn_in,
        "stopped_by": s.stopped_by,
        "estimated_relative_rmse": s.estimated_rel_rmse,
        "seconds": s.seconds,
        "device": record.header.device,
        "bytes": bytes.len(),
        "files": [SHARDS_FILE, baked::MANIFEST],
    });
    staging.write(baked::MANIFEST, |p| io::write_json(p, &summary))?;
    stop_if_interrupted(out_dir)?;
    staging.commit().with_context(|| {
        format!(
            "moving the shard into '{}' (it is as it was)",
            out_dir.display()
        )
    })?;
    println!(
        "baked shard {} of '{}': directions {}..{} of {} ({} run, {} burn-in) at {}², {:.2} s, self-estimated relative RMSE of the shard alone {}; {} bytes -> {}",
        settings.shard,
        scene_path.display(),
        range.start,
        range.end,
        settings.directions,
        s.directions,
        s.burn_in,
        settings.bundle_res,
        s.seconds,
        percent(s.estimated_rel_rmse),
        bytes.len(),
        out_dir.join(SHARDS_FILE).display()
    );
    Ok(())
}

#[derive(clap::Args, Clone)]
pub struct MergeCommand {
    /// Shard folders, each written by `bake --shard i/N` (or by a merge with --keep-shards),
    /// in any order.
    #[arg(required = true)]
    shards: Vec<PathBuf>,
    /// Output directory: the light maps, previews, manifest and baked glTF a bake of all the
    /// shards' directions writes, all or nothing.
    #[arg(short, long)]
    output: PathBuf,
    /// Merge although shards are missing: the maps then hold the others' directions, and
    /// the manifest lists the missing ones.
    #[arg(long)]
    allow_missing: bool,
    /// The scene file where it is on this machine (default: the path the shards' command
    /// line gave, from the folder it ran in); it must be the scene they were baked from.
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Also write the shards' records into OUT/shards.bin, so that OUT can be merged again
    /// (a merge of merges adds the same records in the same order, so it is bit-identical).
    #[arg(long)]
    keep_shards: bool,
}

/// A shard's command line, parsed as `bake` parsed it.
#[derive(Parser)]
#[command(no_binary_name = true)]
struct Replay {
    #[command(flatten)]
    bake: BakeCommand,
}

/// What a merge says of its shards in the manifest, and the records it keeps.
pub struct Merged {
    count: u32,
    merged: Vec<u32>,
    missing: Vec<u32>,
    kept: Option<Vec<u8>>,
}

impl Merged {
    /// Every one of `count` shards, none kept: a bake on several devices.
    pub fn all(count: u32) -> Self {
        Self {
            count,
            merged: (0..count).collect(),
            missing: Vec::new(),
            kept: None,
        }
    }

    /// `bake.shards` in the manifest, and `shards.bin` with `--keep-shards`.
    pub fn write(&self, staging: &mut io::Staging, manifest: &mut serde_json::Value) -> Result<()> {
        manifest["bake"]["shards"] = serde_json::json!({
            "count": self.count,
            "merged": self.merged,
            "missing": self.missing,
        });
        if let Some(bytes) = &self.kept {
            staging.write(SHARDS_FILE, |p| io::write_bytes(p, bytes))?;
            if let Some(files) = manifest["files"].as_array_mut() {
                files.insert(0, SHARDS_FILE.into());
            }
        }
        Ok(())
    }
}

impl MergeCommand {
    pub fn run(&self) -> Result<()> {
        let (mut records, mut record_bytes) = (Vec::new(), 0);
        for dir in &self.shards {
            let file = dir.join(SHARDS_FILE);
            let bytes = std::fs::read(&file).with_context(|| {
                format!(
                    "shard folder '{}' has no readable {SHARDS_FILE}: give folders that `bake --shard i/N` wrote (or a merge with --keep-shards)",
                    dir.display()
                )
            })?;
            record_bytes += bytes.len();
            let name = file.display().to_string();
            for record in shard::decode(&bytes, &name)? {
                records.push((name.clone(), record));
            }
        }
        let missing = shard::check_set(&records, self.allow_missing)?;
        let header = records[0].1.header.clone();
        let (scene_path, replay) = self.replay(&header)?;
        let args = &replay.args;
        let scene = load_scene(&scene_path, &args.lightmap, &args.lighting).with_context(|| {
            format!(
                "loading the scene the shards were baked from ('{}'; --scene gives where it is on this machine)",
                scene_path.display()
            )
        })?;
        report_light_units(&scene_path, &scene, &args.lighting)?;
        let directional = args.directional == DirectionalArg::ShL1;
        let baked_gltf = baked::baked_gltf(&scene, &baked::stem_of(&scene_path), directional)?;
        let (mut settings, chosen) = args.settings(&scene);
        settings.shard = Shard::WHOLE;
        settings.tessellation_cap = header.tessellation_cap;
        if shard::settings_fingerprint(&settings) != header.settings {
            bail!(
                "the shards' command line gives other settings here than they were baked with (another bundlebake version?): {} against {}",
                shard::settings_fingerprint(&settings),
                header.settings
            );
        }
        let mut denoisers = denoise::Denoisers::for_settings(&settings)?;
        let prepared = Prepared::new(&scene, &settings)?;
        let scene_file = std::fs::read(&scene_path)
            .with_context(|| format!("reading '{}'", scene_path.display()))?;
        let hash = shard::scene_hash(&scene_file, &prepared);
        if hash != header.scene_hash {
            bail!(
                "'{}' is not the scene the shards were baked from (its hash with the light-map layout is {hash}, the shards' {}); give that scene with --scene",
                scene_path.display(),
                header.scene_hash
            );
        }
        let texels = prepared.texels().0.len();
        if header.texels != texels {
            bail!(
                "the shards hold {} texels, and '{}' lays out {texels}: they were baked with another light-map layout",
                header.texels,
                scene_path.display()
            );
        }
        report_renamed_maps(&scene);
        ctrlc::set_handler(interrupt::request).context("installing the SIGINT/SIGTERM handler")?;
        let staging = io::Staging::new(&self.output)?;
        let started = std::time::Instant::now();
        let refs: Vec<&ShardRecord> = records.iter().map(|(_, r)| r).collect();
        let parts: Vec<_> = refs.iter().map(|r| r.part()).collect();
        let gathered = shard::merge(&prepared, &parts);
        require_accumulated(&gathered.stats, &prepared.plan, &settings)?;
        let output = bundlebake::bake::finish(&scene, &prepared, gathered, denoisers.as_mut())?;
        if !missing.is_empty() {
            eprintln!(
                "warning: merged without {} of {} shards (--allow-missing): the maps hold {} of {} directions",
                missing.len(),
                header.shard.count,
                output.stats.directions,
                settings.directions
            );
        }
        if let Some(why) = output.stats.not_converged(settings.target_error) {
            eprintln!("warning: {why}; raise --time-budget or --directions");
        }
        let mut devices: Vec<&str> = refs.iter().map(|r| r.header.device.as_str()).collect();
        devices.sort_unstable();
        devices.dedup();
        let device = devices.join("; ");
        let run = args.manifest_run(&device, &output, &baked_gltf, chosen.as_ref());
        let mut merged: Vec<u32> = refs.iter().map(|r| r.header.shard.index).collect();
        merged.sort_unstable();
        let merged = Merged {
            count: header.shard.count,
            merged,
            missing,
            kept: self.keep_shards.then(|| shard::encode(&refs)).transpose()?,
        };
        let merge_seconds = started.elapsed().as_secs_f64();
        write_outputs(
            staging,
            &self.output,
            &scene,
            &settings,
            &output,
            &run,
            Some(&merged),
        )?;
        print_summary(&scene_path, &self.output, &scene, &settings, &output);
        println!(
            "  merged {} of {} shards ({} bytes of records) in {merge_seconds:.2} s; the time above is the shards' together",
            merged.merged.len(),
            merged.count,
            record_bytes,
        );
        Ok(())
    }

    /// The scene file and bake options of the shards' command line, its relative paths taken
    /// from the folder it ran in; `--scene` overrides the scene.
    fn replay(&self, header: &ShardHeader) -> Result<(PathBuf, BakeCommand)> {
        let mut replay = Replay::try_parse_from(&header.arguments)
            .map_err(|e| {
                anyhow::anyhow!(
                    "the shards' command line ({}) does not parse as a bake's here: {}",
                    header.arguments.join(" "),
                    e.render()
                )
            })?
            .bake;
        let working_dir = PathBuf::from(&header.working_dir);
        replay.args.lighting.rebase(&working_dir);
        let scene = match &self.scene {
            Some(scene) => scene.clone(),
            None => working_dir.join(&replay.scene),
        };
        Ok((scene, replay))
    }
}

/// The devices `--devices` names: `all` usable ones, or a comma-separated list of device
/// numbers (in the order [`Context::usable_devices`] gives) and name parts; each is opened
/// and said, as `bake` says its device.
pub(super) fn open_contexts(list: &str) -> Result<Vec<Arc<Context>>> {
    let usable = Context::usable_devices()?;
    let picks: Vec<ContextDesc> = match list.trim() {
        "all" => (0..usable.len())
            .map(|i| ContextDesc {
                device_index: Some(i),
                ..ContextDesc::from_env(None)
            })
            .collect(),
        list => list
            .split(',')
            .map(str::trim)
            .map(|entry| match entry.parse::<usize>() {
                Ok(i) => ContextDesc {
                    device_index: Some(i),
                    ..ContextDesc::from_env(None)
                },
                Err(_) => ContextDesc::from_env(Some(entry.to_string())),
            })
            .collect(),
    };
    if picks.is_empty() || list.split(',').any(|e| e.trim().is_empty()) {
        bail!(
            "--devices '{list}': give all, or device numbers or name parts separated by commas (usable devices: {})",
            usable
                .iter()
                .enumerate()
                .map(|(i, n)| format!("{i} {n}"))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    picks
        .iter()
        .enumerate()
        .map(|(shard, desc)| {
            let ctx = Context::new(desc)
                .with_context(|| format!("--devices '{list}', device {}", shard + 1))?;
            eprintln!(
                "device for shard {shard}/{}: {}{}",
                picks.len(),
                ctx.describe(),
                if ctx.validation_enabled() {
                    " [validation on]"
                } else {
                    ""
                }
            );
            Ok(ctx)
        })
        .collect()
}

/// Bakes on every one of `contexts` at once, device k taking shard k of as many as there
/// are devices, each in a thread of its own; merges their sums in memory as `merge` merges
/// shard files, and finishes the maps.
pub(super) fn bake_on_devices(
    contexts: &[Arc<Context>],
    scene: &Scene,
    settings: &BakeSettings,
) -> Result<bundlebake::bake::BakeOutput> {
    let count = contexts.len() as u32;
    Shard { index: 0, count }
        .check(settings.directions)
        .context("--devices")?;
    for ctx in contexts {
        settings.validate(ctx)?;
    }
    let mut denoisers = denoise::Denoisers::for_settings(settings)?;
    let started = std::time::Instant::now();
    // One preparation for all: it depends on the scene and settings, not on the shard.
    let prepared = Prepared::new(scene, settings)?;
    let total: u32 = settings.directions;
    let progress = std::sync::Mutex::new((
        super::progress::Progress::new(total, settings.time_budget),
        vec![0u32; contexts.len()],
    ));
    let results: Vec<Result<bundlebake::bake::Gathered>> = std::thread::scope(|scope| {
        let runs: Vec<_> = contexts
            .iter()
            .enumerate()
            .map(|(k, ctx)| {
                let (prepared, progress) = (&prepared, &progress);
                let shard = Shard {
                    index: k as u32,
                    count,
                };
                scope.spawn(move || {
                    let gathered =
                        bundlebake::bake::gather(ctx, scene, prepared, shard, &mut |done, _| {
                            if let Ok(mut p) = progress.lock() {
                                p.1[k] = done;
                                let sum = p.1.iter().sum();
                                p.0.update(sum, total);
                            }
                        });
                    super::check_validation(ctx)?;
                    gathered
                })
            })
            .collect();
        runs.into_iter()
            .map(|run| {
                run.join()
                    .unwrap_or_else(|_| Err(anyhow::anyhow!("a device's shard panicked")))
            })
            .collect()
    });
    if let Ok((bar, _)) = progress.into_inner() {
        bar.finish();
    }
    let gathered = results
        .into_iter()
        .enumerate()
        .map(|(k, result)| {
            result.with_context(|| format!("shard {k}/{count} on {}", contexts[k].describe()))
        })
        .collect::<Result<Vec<_>>>()?;
    let parts: Vec<shard::Part> = gathered
        .iter()
        .enumerate()
        .map(|(k, g)| shard::Part {
            index: k as u32,
            stats: &g.stats,
            results: &g.results,
        })
        .collect();
    let merged = shard::merge(&prepared, &parts);
    let mut output = bundlebake::bake::finish(scene, &prepared, merged, denoisers.as_mut())?;
    output.stats.seconds = started.elapsed().as_secs_f64();
    Ok(output)
}
