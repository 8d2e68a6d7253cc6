//! `bundlebake sweep`: bakes over a grid of direction counts × bundle resolutions and charts
//! relative RMSE against time, against an analytic or a cached CPU reference.

use std::path::PathBuf;

use anyhow::Result;

use super::bake::DenoiseArg;
use super::{
    load_scene, open_context, report_light_units, require_light, run_bake, LightingArgs,
    LightmapArgs,
};
use bundlebake::bake::{BakePlan, BakeSettings};
use bundlebake::reference::ReferenceSettings;
use bundlebake::sweep;

#[derive(clap::Args, Clone)]
pub struct SweepCommand {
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
    #[command(flatten)]
    lightmap: LightmapArgs,
    /// Paths per texel of the CPU reference (scenes without extras.bundlebake.expected);
    /// its noise falls as 1/sqrt(N): the Cornell box's floor is 0.5 % at 32768 (26 min on
    /// 2 shared cores, once: it is cached in the output directory).
    #[arg(long, default_value_t = 32768)]
    reference_samples: u32,
    /// Seed of the CPU reference.
    #[arg(long, default_value_t = ReferenceSettings::default().seed)]
    reference_seed: u64,
    /// Seed of every bake.
    #[arg(long, default_value_t = BakeSettings::default().seed)]
    seed: u64,
    /// Points the direct pass samples on the emitters, in every bake.
    #[arg(long, default_value_t = BakeSettings::default().light_samples)]
    light_samples: u32,
    /// Denoise every bake too (oidn: as `bake --denoise oidn`): each bake then gives two rows, its raw maps (timed without the denoising step) and its denoised ones.
    #[arg(long, value_enum, default_value_t = DenoiseArg::Off)]
    denoise: DenoiseArg,
    #[arg(long)]
    device: Option<String>,
    #[command(flatten)]
    lighting: LightingArgs,
}

impl SweepCommand {
    pub fn run(&self) -> Result<()> {
        let settings = sweep::SweepSettings {
            directions: self.directions.clone(),
            bundle_res: self.bundle_res.clone(),
            bake: BakeSettings {
                seed: self.seed,
                light_samples: self.light_samples,
                denoise: self.denoise.into(),
                ..Default::default()
            },
            reference: ReferenceSettings {
                samples_per_texel: self.reference_samples,
                seed: self.reference_seed,
                ..Default::default()
            },
        };
        let scene = load_scene(&self.scene, &self.lightmap, &self.lighting)?;
        report_light_units(&self.scene, &scene, &self.lighting)?;
        let ctx = open_context(self.device.clone())?;
        require_light(
            &self.scene,
            &BakePlan::new(&scene, &settings.bake.for_device(&ctx)),
        )?;
        let report = sweep::run(&ctx, &scene, &settings, &self.output, &mut |s| {
            run_bake(&ctx, &scene, s)
        })?;
        println!(
            "swept '{}': {} bake(s) -> {}",
            self.scene.display(),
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
}
