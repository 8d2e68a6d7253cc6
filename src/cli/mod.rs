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
use bundlebake::scene::{self, LoadOptions, Scene};
use bundlebake::vk::{Context, ContextDesc};

/// The light-map resolution of nodes without `lightmap_res`, as every subcommand defaults it.
pub fn default_lightmap_res() -> u32 {
    LoadOptions::default().default_lightmap_res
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

pub fn load_scene(path: &Path, lightmap_res: u32) -> Result<Scene> {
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
