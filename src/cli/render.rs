//! `bundlebake render`: the scene drawn with its baked light maps through a camera, as the
//! runtime would draw it, into a tone-mapped PNG (and optionally the linear EXR).

use std::path::{Path, PathBuf};

use anyhow::{bail, Result};

use super::{check_validation, load_scene, open_context, LightmapArgs, UvArg};
use bundlebake::bake::manifest::{self, Recorded};
use bundlebake::scene::gltf::baked;
use bundlebake::scene::Scene;
use bundlebake::{io, render};

#[derive(clap::Args, Clone)]
pub struct RenderCommand {
    /// Scene file (.gltf or .glb).
    scene: PathBuf,
    /// Directory of a bake of this scene (its <lightmap>.exr files and manifest.json).
    /// Default for a baked glTF (a bake's <scene>.gltf): the folder it is in.
    #[arg(long)]
    lightmaps: Option<PathBuf>,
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
    /// How the bake laid out its light maps. Read from the bake's manifest.json; needed
    /// only for a bake without one (or from before the manifest recorded it), and an error
    /// when it disagrees with the manifest.
    #[command(flatten)]
    lightmap: LightmapArgs,
    /// Linear scale applied to the radiance before Reinhard tone mapping (not EV stops):
    /// the same number gives comparable pictures. Default: the bake's preview exposure
    /// from its manifest.json (so the picture matches the bake's light-map PNGs), else
    /// one from this picture's 99th percentile.
    #[arg(long, value_name = "SCALE")]
    exposure: Option<f32>,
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
        if let Some(e) = self.exposure.filter(|e| !(e.is_finite() && *e > 0.0)) {
            bail!("--exposure must be a positive linear scale, got {e}");
        }
        let baked = baked::baked_lightmaps(&self.scene)?;
        let dir = self.lightmap_dir(baked.is_some())?;
        let recorded = manifest::read(&dir)?;
        let layout = if baked.is_some() {
            // The manifest's --uv was about the bake's input, not this file.
            let uv = self.baked_uv()?;
            let mut plain = self.clone();
            plain.lightmap.uv = None;
            LightmapArgs {
                uv: Some(uv),
                ..plain.layout(&dir, recorded.as_ref())?
            }
        } else {
            self.layout(&dir, recorded.as_ref())?
        };
        let scene = load_scene(&self.scene, &layout, &Default::default())?;
        if let Some(recorded) = &recorded {
            self.check_sizes(&dir, &scene, recorded)?;
        }
        if let Some(nodes) = &baked {
            self.check_baked_names(&scene, nodes)?;
        }
        let view = self.view(&scene)?;
        let lightmaps = render::read_lightmaps(&scene, &dir)?;
        let directional = render::read_directional(&scene, &dir)?;
        if directional.is_some() {
            eprintln!("directional maps: normal-mapped materials read them (<map>.sh.exr)");
        }
        let ctx = open_context(self.device.clone())?;
        let image = render::render_with_directional(
            &ctx,
            &scene,
            &lightmaps,
            directional.as_deref(),
            &view,
            size,
        )?;
        check_validation(&ctx)?;
        let (exposure, source) = match (self.exposure, recorded.and_then(|r| r.preview_exposure)) {
            (Some(e), _) => (e, "--exposure"),
            (None, Some(e)) => (e, "the bake's preview exposure"),
            (None, None) => (
                io::preview_exposure(&[&image]),
                "this picture's 99th percentile",
            ),
        };
        eprintln!("exposure: {exposure:.4} ({source})");
        io::write_preview_png(&self.output, &image, exposure)?;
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

    /// `--lightmaps`, else the folder of a baked glTF (where its bake wrote the maps).
    fn lightmap_dir(&self, baked: bool) -> Result<PathBuf> {
        match (&self.lightmaps, baked) {
            (Some(dir), _) => Ok(dir.clone()),
            (None, true) => Ok(self.scene.parent().unwrap_or(Path::new(".")).to_path_buf()),
            (None, false) => bail!(
                "'{}' is not a baked glTF (no extras.bundlebake.{}): give the bake's folder with --lightmaps DIR, or render the <scene>.gltf a bake wrote",
                self.scene.display(),
                baked::BAKED_ROOT
            ),
        }
    }

    /// A baked glTF's `TEXCOORD_1` is the layout its maps were baked with, whatever `--uv`
    /// the bake was given for its input: it is kept, never generated again.
    fn baked_uv(&self) -> Result<UvArg> {
        match self.lightmap.uv {
            None | Some(UvArg::Keep) | Some(UvArg::Auto) => Ok(UvArg::Keep),
            Some(other) => bail!(
                "--uv {}: '{}' is a baked glTF, whose TEXCOORD_1 is the layout of its light maps; drop the option",
                other.name(),
                self.scene.display()
            ),
        }
    }

    /// Each node's map in a baked glTF is the one its extras name.
    fn check_baked_names(&self, scene: &Scene, nodes: &[(String, String)]) -> Result<()> {
        for (node, map) in nodes {
            if let Some(lm) = scene.lightmaps.iter().find(|lm| lm.nodes.contains(node)) {
                if &lm.name != map {
                    bail!(
                        "'{}': node '{node}' names light map '{map}' (extras.bundlebake.{}), but lays out into '{}'; was the file edited after the bake?",
                        self.scene.display(),
                        baked::BAKED_LIGHTMAP,
                        lm.name
                    );
                }
            }
        }
        Ok(())
    }

    /// The light-map layout the bake used: the manifest's, where it records one; a flag that
    /// disagrees with it is an error (the maps were baked with the manifest's).
    fn layout(&self, dir: &Path, recorded: Option<&Recorded>) -> Result<LightmapArgs> {
        let Some(baked) = recorded.map(|r| &r.bake) else {
            return Ok(self.lightmap.clone());
        };
        let dir = dir.display();
        let disagree = |flag: String, baked: String| {
            anyhow::anyhow!(
                "{flag}: the bake in '{dir}' was made with {baked} (manifest.json); drop the option"
            )
        };
        let lightmap_res = match (self.lightmap.lightmap_res, baked.default_lightmap_res) {
            (Some(flag), Some(b)) if flag != b => {
                return Err(disagree(
                    format!("--lightmap-res {flag}"),
                    format!("--lightmap-res {b}"),
                ))
            }
            (flag, b) => flag.or(b),
        };
        // Manifests that record the resolution but no texel size were baked without one.
        let recorded_layout = baked.default_lightmap_res.is_some();
        let texel_size = match (self.lightmap.texel_size, baked.texel_size) {
            (Some(flag), b) if recorded_layout && b != Some(flag) => {
                return Err(disagree(
                    format!("--texel-size {flag}"),
                    b.map_or("no --texel-size".into(), |b| format!("--texel-size {b}")),
                ))
            }
            (flag, b) => flag.or(b),
        };
        let baked_uv = baked.uv.as_deref().and_then(UvArg::from_name);
        let uv = match (self.lightmap.uv, baked_uv) {
            (Some(flag), Some(b)) if flag != b => {
                return Err(disagree(
                    format!("--uv {}", flag.name()),
                    format!("--uv {}", b.name()),
                ))
            }
            (flag, b) => flag.or(b),
        };
        Ok(LightmapArgs {
            lightmap_res,
            texel_size,
            uv,
        })
    }

    /// Every light map of the scene must be in the manifest at the size the scene gives it.
    fn check_sizes(&self, dir: &Path, scene: &Scene, recorded: &Recorded) -> Result<()> {
        let dir = dir.display();
        for desc in &scene.lightmaps {
            let Some(baked) = recorded.lightmaps.iter().find(|m| m.name == desc.name) else {
                let names: Vec<&str> = recorded.lightmaps.iter().map(|m| m.name.as_str()).collect();
                bail!(
                    "'{}' has light map '{}', but the bake in '{dir}' has none of that name (manifest.json lists: {}); was it baked from another scene?",
                    self.scene.display(),
                    desc.name,
                    names.join(", ")
                );
            };
            if baked.resolution != [desc.width, desc.height] {
                bail!(
                    "light map '{}': the bake in '{dir}' made it {}x{} (manifest.json), but '{}' now gives it {}x{}; the scene changed since the bake (its lightmap_res extras, or --lightmap-res for a manifest that does not record it): bake it again",
                    desc.name,
                    baked.resolution[0],
                    baked.resolution[1],
                    self.scene.display(),
                    desc.width,
                    desc.height
                );
            }
        }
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
