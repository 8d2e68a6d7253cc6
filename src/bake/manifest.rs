//! `manifest.json`: what was baked, from what, on which device, and how. It lives with the
//! bake it describes (`io` only writes JSON and knows nothing of the bake).
//!
//! The layout is a set of `#[derive(Serialize)]` structs borrowing from the bake, so the
//! file's shape can be read from the types (and a typo in a key is a compile error in the
//! readers that share them, not a silent `null`). Keys are written sorted, as before.

use std::path::Path;

use anyhow::{Context as _, Result};
use serde::{Deserialize, Serialize};

use super::{BakeOutput, BakeSettings};
use crate::scene::gltf::baked::{BakedGltf, MANIFEST};
use crate::scene::Scene;

pub const GENERATOR: &str = concat!("bundlebake ", env!("CARGO_PKG_VERSION"));
const CONTENTS: &str = "RGB = irradiance / pi (linear), A = 1 where geometry covers the texel";
const DIRECTIONAL_CONTENTS: &str = "L1 spherical harmonics of incident radiance, world axes: layers L0 (Y00), L1x, L1y, L1z (Y1 times the direction's x, y, z towards the light), RGB each; A as in the irradiance map; E/pi at normal n = max(0, 0.282095 L0 + 0.325735 (L1x nx + L1y ny + L1z nz))";

/// The file of a light map's directional coefficients (`--directional sh-l1`).
pub fn directional_file(lightmap: &str) -> String {
    format!("{lightmap}.sh.exr")
}

/// What the command line adds to the bake's own record: where it ran and how its inputs
/// and previews were set.
#[derive(Clone, Copy, Debug)]
pub struct Run<'a> {
    pub device: &'a str,
    /// `--lightmap-res`: the size of maps whose nodes don't set `lightmap_res`; `render`
    /// loads the scene with it.
    pub default_lightmap_res: u32,
    /// `--texel-size` of generated light-map UVs, when given.
    pub texel_size: Option<f32>,
    /// `--uv`: which light-map UVs were kept and which generated.
    pub uv: &'a str,
    /// The one scale every `<map>.png` of the bake was exposed by (linear × exposure, then
    /// Reinhard); `render` uses it too unless told otherwise.
    pub preview_exposure: f32,
    /// Units the punctual lights were read in.
    pub light_units: &'a str,
    /// The baked glTF written beside the maps.
    pub baked_gltf: Option<&'a BakedGltf>,
    /// Why the bake chose its bundle resolution, when `--bundle-res` was not given.
    pub bundle_resolution_chosen: Option<&'a str>,
}

#[derive(Serialize)]
struct Manifest<'a> {
    generator: &'static str,
    scene: String,
    lightmaps: Vec<Lightmap<'a>>,
    /// Meshes baked without a light map (they occlude and emit, reflect nothing), and why.
    not_lightmapped: Vec<NotLightmapped<'a>>,
    preview_exposure: f32,
    baked_gltf: Option<BakedGltfEntry<'a>>,
    /// Every file the bake wrote into its folder, this manifest last.
    files: Vec<String>,
    bake: Bake<'a>,
}

/// The input document written back with the bake's layout (`scene::gltf::baked`).
#[derive(Serialize)]
struct BakedGltfEntry<'a> {
    file: &'a str,
    /// The `.bin` and any copied environment map, which the `.gltf` refers to.
    resources: Vec<&'a str>,
    primitives_with_generated_uvs: usize,
    mesh_copies: usize,
    embedded_images: usize,
}

#[derive(Serialize)]
struct Lightmap<'a> {
    name: &'a str,
    /// The name the map asked for when another map had it (`name` is then `<it>_N`).
    wanted_name: Option<&'a str>,
    file: String,
    preview: String,
    nodes: &'a [String],
    meshes: &'a [String],
    resolution: [u32; 2],
    covered_texels: usize,
    filled_texels: usize,
    contents: &'static str,
    /// With `--directional sh-l1`: the file of its L1 spherical harmonics.
    #[serde(skip_serializing_if = "Option::is_none")]
    directional: Option<Directional>,
}

#[derive(Serialize)]
struct Directional {
    file: String,
    contents: &'static str,
}

#[derive(Serialize)]
struct NotLightmapped<'a> {
    node: &'a str,
    mesh: &'a str,
    reason: &'static str,
}

#[derive(Serialize)]
struct Bake<'a> {
    device: &'a str,
    default_lightmap_res: u32,
    texel_size: Option<f32>,
    uv: &'a str,
    light_units: &'a str,
    directions: u32,
    burn_in_directions: u32,
    burn_in_cut: bool,
    burn_in_wanted: Option<u32>,
    measured_transport: Option<f64>,
    sampler: String,
    seed: u64,
    bundle_resolution: u32,
    bundle_resolution_chosen: Option<&'a str>,
    lookup_window: f32,
    /// Lookup cells per texel side the bake took (the plan's `lookup cells` entry says why).
    lookup_cells_per_side: u32,
    /// Share of covered texels on chart borders, where reflected light reads lookups; where
    /// it is large the self-estimate misses the lookups' leak bias (README).
    chart_border_share: Option<f64>,
    fragments: u64,
    fragment_pairs: u64,
    seconds: f64,
    overflow_retries: u32,
    tiles_per_side: u32,
    node_capacity: u64,
    gpu_ms: GpuMs,
    direct_pass: DirectPass,
    bundle_seconds: f64,
    stopped_by: &'static str,
    target_error: Option<f64>,
    time_budget_seconds: Option<f64>,
    estimated_relative_rmse: Option<f64>,
    estimated_noise: Option<f64>,
    estimated_bounce_bias: Option<f64>,
    /// The lookups' resolution bias from the probe after the directions.
    estimated_lookup_bias: Option<f64>,
    /// The bias of the chart neighbours' prior on sparse texels.
    estimated_sparse_texel_bias: Option<f64>,
    lookup_probe_seconds: f64,
    estimated_direct_noise: Option<f64>,
    /// With `--denoise`: the filter, its time and the denoised maps' self-estimate.
    denoise: Option<Denoised<'a>>,
    not_converged: Option<String>,
    environment_map: Option<EnvironmentMap>,
    punctual_lights: usize,
    peak_device_bytes: u64,
    passes: Vec<Pass<'a>>,
}

#[derive(Serialize)]
struct Denoised<'a> {
    filter: &'a str,
    charts: usize,
    seconds: f64,
    /// Denoising the two half-bakes for the estimate.
    estimate_seconds: f64,
    /// The noise the two half-bakes keep after denoising, relative to the maps' mean.
    estimated_noise: Option<f64>,
    /// That noise with the bounce bias and the (undenoised) direct noise, in quadrature.
    estimated_relative_rmse: Option<f64>,
    /// With `--directional sh-l1`: the filter of the L1 bands (L0 takes `filter`).
    directional_filter: Option<&'a str>,
}

/// Device time of the bundle passes, in milliseconds.
#[derive(Serialize)]
struct GpuMs {
    raster: f64,
    exchange: f64,
    resolve: f64,
}

#[derive(Serialize)]
struct DirectPass {
    light_samples: u32,
    shadow_map_faces: u32,
    shadow_resolution: u32,
    seconds: f64,
}

#[derive(Serialize)]
struct EnvironmentMap {
    file: String,
    resolution: [u32; 2],
    rotation_degrees: f32,
}

#[derive(Serialize)]
struct Pass<'a> {
    name: &'static str,
    runs: bool,
    why: &'a str,
}

fn bake_section<'a>(
    scene: &Scene,
    settings: &BakeSettings,
    output: &'a BakeOutput,
    run: &Run<'a>,
) -> Bake<'a> {
    let s = &output.stats;
    Bake {
        device: run.device,
        default_lightmap_res: run.default_lightmap_res,
        texel_size: run.texel_size,
        uv: run.uv,
        light_units: run.light_units,
        directions: s.directions,
        burn_in_directions: s.burn_in,
        burn_in_cut: s.burn_in_cut,
        burn_in_wanted: s.burn_in_wanted,
        measured_transport: s.transport,
        sampler: format!("{:?}", settings.sampler).to_lowercase(),
        seed: settings.seed,
        bundle_resolution: settings.bundle_res,
        bundle_resolution_chosen: run.bundle_resolution_chosen,
        lookup_window: settings.lookup_window,
        lookup_cells_per_side: output.plan.lookup_detail,
        chart_border_share: output.plan.chart_border_share,
        fragments: s.fragments,
        fragment_pairs: s.fragment_pairs,
        seconds: s.seconds,
        overflow_retries: s.overflow_retries,
        tiles_per_side: s.tiles_per_side,
        node_capacity: s.node_capacity,
        gpu_ms: GpuMs {
            raster: s.raster_ns * 1e-6,
            exchange: s.exchange_ns * 1e-6,
            resolve: s.resolve_ns * 1e-6,
        },
        direct_pass: DirectPass {
            light_samples: s.direct.lights,
            shadow_map_faces: s.direct.shadow_faces,
            shadow_resolution: s.direct.resolution,
            seconds: s.direct_seconds,
        },
        bundle_seconds: s.bundle_seconds,
        stopped_by: s.stopped_by.name(),
        target_error: settings.target_error,
        time_budget_seconds: settings.time_budget,
        estimated_relative_rmse: s.estimated_rel_rmse,
        estimated_noise: s.estimated_noise,
        estimated_bounce_bias: s.estimated_bias,
        estimated_lookup_bias: s.estimated_lookup_bias,
        estimated_sparse_texel_bias: s.estimated_sparse_bias,
        lookup_probe_seconds: s.lookup_probe_seconds,
        estimated_direct_noise: s.estimated_direct_noise,
        denoise: s.denoise.as_ref().map(|d| Denoised {
            filter: &d.filter,
            charts: d.charts,
            seconds: d.seconds,
            estimate_seconds: d.estimate_seconds,
            estimated_noise: d.noise,
            estimated_relative_rmse: s.denoised_rel_rmse,
            directional_filter: d.directional_filter.as_deref(),
        }),
        not_converged: s.not_converged(settings.target_error),
        environment_map: scene.environment_map.as_ref().map(|m| EnvironmentMap {
            file: m.source.display().to_string(),
            resolution: [m.width, m.height],
            rotation_degrees: m.rotation_degrees,
        }),
        punctual_lights: scene.lights.len(),
        peak_device_bytes: s.peak_device_bytes,
        passes: output
            .plan
            .passes
            .iter()
            .map(|p| Pass {
                name: p.pass.name(),
                runs: p.runs,
                why: &p.why,
            })
            .collect(),
    }
}

/// The bake manifest: per light map its nodes, meshes, file and coverage; per bake the
/// device, settings, plan and figures.
pub fn manifest(
    scene: &Scene,
    settings: &BakeSettings,
    output: &BakeOutput,
    run: &Run,
) -> serde_json::Value {
    let lightmaps = scene
        .lightmaps
        .iter()
        .zip(&output.lightmaps)
        .zip(&output.stats.filled_texels)
        .map(|((desc, image), &filled_texels)| Lightmap {
            name: &desc.name,
            wanted_name: desc.wanted_name.as_deref(),
            file: format!("{}.exr", desc.name),
            preview: format!("{}.png", desc.name),
            nodes: &desc.nodes,
            meshes: &desc.meshes,
            resolution: [desc.width, desc.height],
            covered_texels: image.covered_texels(),
            filled_texels,
            contents: CONTENTS,
            directional: output.directional.is_some().then(|| Directional {
                file: directional_file(&desc.name),
                contents: DIRECTIONAL_CONTENTS,
            }),
        })
        .collect();
    let baked_gltf = run.baked_gltf.map(|b| BakedGltfEntry {
        file: b.gltf_name(),
        resources: b.files[..b.files.len() - 1]
            .iter()
            .map(|f| f.name.as_str())
            .collect(),
        primitives_with_generated_uvs: b.rewritten.primitives,
        mesh_copies: b.rewritten.mesh_copies,
        embedded_images: b.embedded_images,
    });
    let mut files: Vec<String> = scene
        .lightmaps
        .iter()
        .flat_map(|lm| [format!("{}.exr", lm.name), format!("{}.png", lm.name)])
        .collect();
    if output.directional.is_some() {
        files.extend(scene.lightmaps.iter().map(|lm| directional_file(&lm.name)));
    }
    files.extend(
        run.baked_gltf
            .iter()
            .flat_map(|b| b.files.iter().map(|f| f.name.clone())),
    );
    files.push(MANIFEST.into());
    let manifest = Manifest {
        generator: GENERATOR,
        scene: scene.source.display().to_string(),
        lightmaps,
        not_lightmapped: scene
            .unmapped
            .iter()
            .map(|u| NotLightmapped {
                node: &u.node,
                mesh: &u.mesh,
                reason: u.reason.describe(),
            })
            .collect(),
        preview_exposure: run.preview_exposure,
        baked_gltf,
        files,
        bake: bake_section(scene, settings, output, run),
    };
    // Plain structs of strings, numbers and options: serialising them cannot fail.
    serde_json::to_value(manifest).expect("the manifest serialises to JSON")
}

/// What `render` needs from a bake's `manifest.json`: each light map's size, and how the
/// bake was loaded and previewed (absent in manifests older than these keys).
#[derive(Clone, Debug, Deserialize)]
pub struct Recorded {
    pub lightmaps: Vec<RecordedLightmap>,
    pub preview_exposure: Option<f32>,
    pub bake: RecordedBake,
}

#[derive(Clone, Debug, Deserialize)]
pub struct RecordedLightmap {
    pub name: String,
    pub resolution: [u32; 2],
}

#[derive(Clone, Debug, Deserialize)]
pub struct RecordedBake {
    pub default_lightmap_res: Option<u32>,
    pub texel_size: Option<f32>,
    pub uv: Option<String>,
}

/// Reads `DIR/manifest.json`; `None` when the directory has none.
pub fn read(dir: &Path) -> Result<Option<Recorded>> {
    let path = dir.join("manifest.json");
    if !path.exists() {
        return Ok(None);
    }
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading '{}'", path.display()))?;
    let recorded = serde_json::from_str(&text).with_context(|| {
        format!(
            "'{}' is not a bundlebake manifest (lightmaps[].name/resolution, bake)",
            path.display()
        )
    })?;
    Ok(Some(recorded))
}
