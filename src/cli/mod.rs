//! The command line's subcommands, one file each, over what they share: opening the device
//! (and saying which), loading a scene with the command-line light-map resolution, and
//! baking with progress on stderr, failing when the validation layer spoke.

pub mod bake;
pub mod bench;
pub mod merge;
mod progress;
pub mod render;
pub mod sweep;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{bail, Result};
use glam::Vec3;

use bundlebake::bake::{BakeOutput, BakePlan, BakeSettings, Gathered, Prepared};
use bundlebake::scene::{self, EnvironmentOverride, LightUnits, LoadOptions, Scene, UvMode};
use bundlebake::vk::{Context, ContextDesc};

/// The light-map resolution of nodes without `lightmap_res`, as every subcommand defaults it.
pub fn default_lightmap_res() -> u32 {
    LoadOptions::default().default_lightmap_res
}

/// How light maps are laid out: what `bake`, `render` and `sweep` share, since `render`
/// must lay out the scene as the bake did to read its maps (it takes them from the bake's
/// manifest, and these flags only override).
#[derive(clap::Args, Clone, Default)]
pub struct LightmapArgs {
    /// Light-map resolution for nodes whose extras don't set lightmap_res; for generated
    /// light-map UVs without --texel-size, about this many texels squared per map
    /// [default: 256].
    #[arg(long)]
    pub lightmap_res: Option<u32>,
    /// World size of a texel in generated light maps, metres (typical 0.01-0.1; default: from
    /// --lightmap-res). Maps whose nodes set lightmap_res keep it.
    #[arg(long)]
    pub texel_size: Option<f32>,
    /// Light-map UVs: auto keeps valid TEXCOORD_1 and generates the missing or unusable ones
    /// (with a warning), keep makes those an error, regenerate generates all [default: auto].
    #[arg(long, value_enum)]
    pub uv: Option<UvArg>,
}

impl LightmapArgs {
    pub fn resolution(&self) -> u32 {
        self.lightmap_res.unwrap_or_else(default_lightmap_res)
    }

    pub fn uv_mode(&self) -> UvMode {
        match self.uv.unwrap_or(UvArg::Auto) {
            UvArg::Auto => UvMode::Auto,
            UvArg::Keep => UvMode::Keep,
            UvArg::Regenerate => UvMode::Regenerate,
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq, Debug, clap::ValueEnum)]
pub enum UvArg {
    Auto,
    Keep,
    Regenerate,
}

impl UvArg {
    /// As written in the manifest and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Auto => "auto",
            Self::Keep => "keep",
            Self::Regenerate => "regenerate",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        [Self::Auto, Self::Keep, Self::Regenerate]
            .into_iter()
            .find(|u| u.name() == name)
    }
}

/// Opens the Vulkan device (the first matching `device`, if given) and prints which it is.
pub fn open_context(device: Option<String>) -> Result<Arc<Context>> {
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

/// Scene options shared by `bake` and `sweep`: what to light the scene with when the file
/// says nothing (or something else), and which units its punctual lights are in.
#[derive(clap::Args, Clone, Default)]
pub struct LightingArgs {
    /// Environment replacing the scene's extras.bundlebake.environment: constant radiance
    /// R,G,B (e.g. 1,1,1: an open plane then reads E/π = 1), or an equirectangular .hdr or
    /// .exr map (path relative to the working directory; centre looks along −Z, row 0 the
    /// zenith).
    #[arg(long, value_name = "R,G,B|FILE")]
    environment: Option<String>,
    /// Scale of --environment (map or constant).
    #[arg(long, value_name = "SCALE")]
    environment_intensity: Option<f32>,
    /// Rotation of an --environment map about +Y, degrees (counter-clockwise from above).
    #[arg(long, value_name = "DEGREES")]
    environment_rotation: Option<f32>,
    /// Units of KHR_lights_punctual intensities: gltf (cd, lx: the spec) or blender (divide
    /// by the 683 lm/W Blender's exporter multiplies light power by, leaving emission
    /// strengths alone; use for files of "Khronos glTF Blender I/O" in its default
    /// Standard lighting mode). Default gltf; a Blender file without it gets a warning.
    #[arg(long, value_enum, value_name = "UNITS")]
    light_units: Option<LightUnitsArg>,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LightUnitsArg {
    Gltf,
    Blender,
}

impl LightingArgs {
    fn environment(&self) -> Result<Option<EnvironmentOverride>> {
        let intensity = self.environment_intensity.unwrap_or(1.0);
        let Some(value) = &self.environment else {
            if self.environment_intensity.is_some() || self.environment_rotation.is_some() {
                bail!("--environment-intensity and --environment-rotation need --environment");
            }
            return Ok(None);
        };
        if !intensity.is_finite() || intensity < 0.0 {
            bail!("--environment-intensity must be finite and non-negative, got {intensity}");
        }
        let numbers: Vec<&str> = value.split(',').map(str::trim).collect();
        if numbers.len() == 3 {
            let rgb: Option<Vec<f32>> = numbers.iter().map(|n| n.parse().ok()).collect();
            let Some(rgb) = rgb.filter(|c| c.iter().all(|x| x.is_finite() && *x >= 0.0)) else {
                bail!("--environment '{value}': R,G,B must be three finite non-negative numbers");
            };
            if self.environment_rotation.is_some() {
                bail!("--environment-rotation turns a map; '{value}' is a constant");
            }
            return Ok(Some(EnvironmentOverride::Constant(
                Vec3::from_slice(&rgb) * intensity,
            )));
        }
        let path = PathBuf::from(value);
        if !path.is_file() {
            bail!("--environment '{value}': no such file (give R,G,B or an .hdr or .exr map)");
        }
        Ok(Some(EnvironmentOverride::Map {
            path,
            intensity,
            rotation: self.environment_rotation.unwrap_or(0.0),
        }))
    }

    /// A relative `--environment` map path resolved against `dir`, the folder the command
    /// line ran in (a merge replays a shard's command line from elsewhere).
    fn rebase(&mut self, dir: &Path) {
        let Some(value) = &self.environment else {
            return;
        };
        let numbers: Vec<&str> = value.split(',').collect();
        let constant =
            numbers.len() == 3 && numbers.iter().all(|n| n.trim().parse::<f32>().is_ok());
        if !constant && Path::new(value).is_relative() {
            self.environment = Some(dir.join(value).display().to_string());
        }
    }

    fn light_units(&self) -> LightUnits {
        match self.light_units {
            Some(LightUnitsArg::Blender) => LightUnits::Blender,
            Some(LightUnitsArg::Gltf) | None => LightUnits::Gltf,
        }
    }
}

/// Loads `path` with the command line's light-map options and lighting, and says which
/// light maps got generated UVs, and why.
pub fn load_scene(path: &Path, args: &LightmapArgs, lighting: &LightingArgs) -> Result<Scene> {
    let lightmap_res = args.resolution();
    if lightmap_res == 0 || lightmap_res > scene::MAX_LIGHTMAP_RES {
        bail!(
            "--lightmap-res must be in 1..={}, got {lightmap_res}",
            scene::MAX_LIGHTMAP_RES
        );
    }
    if let Some(t) = args.texel_size {
        if !(t.is_finite() && t > 0.0) {
            bail!("--texel-size must be a positive number of metres, got {t}");
        }
    }
    let scene = scene::load(
        path,
        &LoadOptions {
            default_lightmap_res: lightmap_res,
            texel_size: args.texel_size,
            uv: args.uv_mode(),
            environment: lighting.environment()?,
            light_units: lighting.light_units(),
        },
    )?;
    for lm in &scene.lightmaps {
        let Some(g) = &lm.generated_uvs else { continue };
        let lead = if g.replaced_unusable {
            "warning: replaced unusable light-map UVs"
        } else {
            "generated light-map UVs"
        };
        eprintln!(
            "{lead} of light map '{}': {} charts, {}x{} texels of {:.4} m, {:.0} % of the map in chart rectangles ({:.0} % in charts), {:.2} s",
            lm.name,
            g.charts,
            lm.width,
            lm.height,
            g.texel_size,
            100.0 * g.rect_utilisation,
            100.0 * g.chart_utilisation,
            g.seconds
        );
        for reason in &g.reasons {
            eprintln!("    {reason}");
        }
    }
    for u in &scene.unmapped {
        eprintln!(
            "not light-mapped: mesh '{}' (node '{}'), {}; it occludes and emits, and reflects nothing",
            u.mesh,
            u.node,
            u.reason.describe()
        );
    }
    Ok(scene)
}

/// Says which units the punctual lights of `scene` were read in, warning when Blender wrote
/// the file and `--light-units` was not given.
pub fn report_light_units(path: &Path, scene: &Scene, lighting: &LightingArgs) -> Result<()> {
    if !scene.lights.is_empty() {
        eprintln!("light units: {}", lighting.light_units().describe());
        let generator = scene::generator(path)?.unwrap_or_default();
        if lighting.light_units.is_none() && generator.starts_with(scene::BLENDER_GENERATOR) {
            eprintln!(
                "warning: '{}' was written by '{generator}', whose exporter (Standard lighting mode) multiplies light power by 683 lm/W but leaves emission strengths as they are, so its lights bake about 683x too strong next to emissive surfaces; --light-units blender bakes them as Blender shows them (--light-units gltf keeps the file's units and silences this)",
                path.display()
            );
        }
    }
    Ok(())
}

/// Fails when nothing in the scene emits light. A bake of such a scene would accumulate
/// nothing and write black maps with exit 0, which reads as success; like a bake that
/// accumulated nothing, it writes nothing and says why.
pub fn require_light(path: &Path, plan: &BakePlan) -> Result<()> {
    if plan.needs_gpu() {
        return Ok(());
    }
    bail!(
        "nothing in '{}' emits light (no emissive material, no KHR_lights_punctual light with intensity, no environment): every light map would be black, so nothing was written; light it with --environment R,G,B or --environment sky.hdr, or give it an emitter",
        path.display()
    )
}

/// Fails when the validation layer reported anything, so nothing is written.
pub fn check_validation(ctx: &Context) -> Result<()> {
    let messages = ctx.validation_messages();
    if !messages.is_empty() {
        bail!(
            "the Vulkan validation layer reported {} message(s); nothing was written",
            messages.len()
        );
    }
    Ok(())
}

/// A shard's part of a bake ([`bundlebake::bake::bake_gathered`]) with progress on stderr;
/// fails if the validation layer spoke.
pub fn run_gathered(
    ctx: &Arc<Context>,
    scene: &Scene,
    settings: &BakeSettings,
) -> Result<(Prepared, Gathered)> {
    with_progress(ctx, settings, |progress| {
        bundlebake::bake::bake_gathered(ctx, scene, settings, progress)
    })
}

/// Bakes with progress on stderr (a bar, or lines where stderr is no terminal) and fails if
/// the validation layer spoke.
pub fn run_bake(ctx: &Arc<Context>, scene: &Scene, settings: &BakeSettings) -> Result<BakeOutput> {
    with_progress(ctx, settings, |progress| {
        bundlebake::bake::bake(ctx, scene, settings, progress)
    })
}

/// Runs `bake` with progress on stderr over the directions `settings` runs (a shard's
/// range), then fails if the validation layer spoke.
fn with_progress<T>(
    ctx: &Context,
    settings: &BakeSettings,
    bake: impl FnOnce(&mut dyn FnMut(u32, u32)) -> Result<T>,
) -> Result<T> {
    let count = settings.shard.directions(settings.directions).len() as u32;
    let mut progress = progress::Progress::new(count, settings.time_budget);
    let result = bake(&mut |done, total| progress.update(done, total));
    progress.finish();
    let result = result?;
    check_validation(ctx)?;
    Ok(result)
}
