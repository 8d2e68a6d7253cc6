//! The command line's subcommands, one file each, over what they share: opening the device
//! (and saying which), loading a scene with the command-line light-map resolution, and
//! baking with a progress bar that fails when the validation layer spoke.

pub mod bake;
pub mod bench;
pub mod render;
pub mod sweep;

use std::path::Path;
use std::sync::Arc;

use anyhow::{bail, Result};

use bundlebake::bake::{BakeOutput, BakeSettings};
use bundlebake::scene::{self, LoadOptions, Scene, UvMode};
use bundlebake::vk::{Context, ContextDesc};

/// How light maps are laid out: what `bake`, `render` and `sweep` share, since `render`
/// must lay out the scene as the bake did to read its maps.
#[derive(clap::Args, Clone)]
pub struct LightmapArgs {
    /// Light-map resolution for nodes whose extras don't set lightmap_res; for generated
    /// light-map UVs without --texel-size, about this many texels squared per map.
    #[arg(long, default_value_t = LoadOptions::default().default_lightmap_res)]
    pub lightmap_res: u32,
    /// World size of a texel in generated light maps, metres (typical 0.01-0.1; default: from
    /// --lightmap-res). Maps whose nodes set lightmap_res keep it.
    #[arg(long)]
    pub texel_size: Option<f32>,
    /// Light-map UVs: auto keeps valid TEXCOORD_1 and generates the missing or unusable ones
    /// (with a warning), keep makes those an error, regenerate generates all.
    #[arg(long, value_enum, default_value_t = UvArg::Auto)]
    pub uv: UvArg,
}

impl Default for LightmapArgs {
    fn default() -> Self {
        Self {
            lightmap_res: LoadOptions::default().default_lightmap_res,
            texel_size: None,
            uv: UvArg::Auto,
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum UvArg {
    Auto,
    Keep,
    Regenerate,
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

/// Loads the scene and says which light maps got generated UVs, and why.
pub fn load_scene(path: &Path, args: &LightmapArgs) -> Result<Scene> {
    let lightmap_res = args.lightmap_res;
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
            uv: match args.uv {
                UvArg::Auto => UvMode::Auto,
                UvArg::Keep => UvMode::Keep,
                UvArg::Regenerate => UvMode::Regenerate,
            },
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
    Ok(scene)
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

/// Bakes with a progress bar and fails if the validation layer spoke.
pub fn run_bake(ctx: &Arc<Context>, scene: &Scene, settings: &BakeSettings) -> Result<BakeOutput> {
    let bar = indicatif::ProgressBar::new(settings.directions as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} directions, {elapsed} elapsed, ~{eta} left",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let output = bundlebake::bake::bake(ctx, scene, settings, &mut |done, _| {
        bar.set_position(done as u64)
    });
    bar.finish_and_clear();
    let output = output?;
    check_validation(ctx)?;
    Ok(output)
}
