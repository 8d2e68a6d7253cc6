//! `bundlebake render`: the scene drawn with its baked light maps through a camera, as the
//! runtime would draw it, into a tone-mapped PNG (and optionally the linear EXR).

use std::path::PathBuf;

use anyhow::{bail, Result};

use super::{check_validation, load_scene, open_context, LightmapArgs};
use bundlebake::scene::Scene;
use bundlebake::{io, render};

#[derive(clap::Args, Clone)]
pub struct RenderCommand {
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
    #[command(flatten)]
    lightmap: LightmapArgs,
    #[arg(long)]
    device: Option<String>,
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

impl RenderCommand {
    pub fn run(&self) -> Result<()> {
        let size = parse_size(&self.size)?;
        let scene = load_scene(&self.scene, &self.lightmap)?;
        let view = self.view(&scene)?;
        let lightmaps = render::read_lightmaps(&scene, &self.lightmaps)?;
        let ctx = open_context(self.device.clone())?;
        let image = render::render(&ctx, &scene, &lightmaps, &view, size)?;
        check_validation(&ctx)?;
        io::write_preview_png(&self.output, &image)?;
        if let Some(exr) = &self.exr {
            io::write_exr(exr, &image)?;
        }
        println!(
            "rendered '{}' at {}x{} -> {}",
            self.scene.display(),
            size[0],
            size[1],
            self.output.display()
        );
        Ok(())
    }

    /// The named camera, else the scene's first, else a view of the whole scene.
    fn view(&self, scene: &Scene) -> Result<render::View> {
        let Some(name) = &self.camera else {
            return Ok(scene
                .cameras
                .first()
                .map(render::View::from_camera)
                .unwrap_or_else(|| render::View::automatic(scene)));
        };
        match scene.cameras.iter().find(|c| &c.name == name) {
            Some(c) => Ok(render::View::from_camera(c)),
            None => {
                let names: Vec<_> = scene.cameras.iter().map(|c| c.name.as_str()).collect();
                bail!(
                    "--camera '{name}': '{}' has no such camera (it has: {})",
                    self.scene.display(),
                    if names.is_empty() {
                        "none".to_string()
                    } else {
                        names.join(", ")
                    }
                )
            }
        }
    }
}
