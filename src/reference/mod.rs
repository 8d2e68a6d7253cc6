//! An independent CPU reference for light maps: Monte Carlo path tracing in f64.
//!
//! Tests (and a future `sweep` command) judge bakes against it, so it shares nothing with the
//! baker but the [`Scene`]: its own BVH (`bvh.rs`), its own footprints, its own sampling. It
//! is slow and simple on purpose; bakes never call it.
//!
//! **What a texel holds.** RGB = E/π: the irradiance on the texel's *front* side (the side
//! the counter-clockwise winding faces, geometric normal `normalize((p1 - p0) × (p2 - p0))`)
//! over π, averaged over the texel's covered surface, area-weighted in world space. The
//! covered surface is the part of each triangle whose TEXCOORD_1 footprint lies inside the
//! texel square. Light transport matches the baker's rules: Lambertian surfaces; a ray that
//! hits a front side sees `emission + albedo·E/π` there, one that hits a back side sees
//! `emission` if the material is double-sided and black otherwise (back sides absorb and
//! never reflect); a ray that escapes sees the environment ([`Lighting`]).
//!
//! **Footprints.** Before tracing, every triangle's UV triangle is clipped against each texel
//! square it overlaps (Sutherland–Hodgman), the clipped polygon fan-triangulated and mapped
//! to world space through the triangle's affine UV→world map. A texel's samples pick one of
//! those world-space pieces with probability ∝ its world area and a uniform point in it, so
//! sample points are exactly uniform over the covered world area: no rejection, no weights.
//! Texels that the conservative [`crate::scene::lightmap::coverage`] marks but whose
//! footprint has no area (charts touching the square only along an edge) have nothing to
//! average and are reported uncovered.
//!
//! **Estimator.** From each sample point a path: cosine-weighted directions, next-event
//! estimation at every vertex (one point on an emissive triangle picked ∝ area × luminance of
//! its emission), and emission found by the cosine-sampled ray too, the two combined by
//! multiple importance sampling with the power heuristic, so each emitter is counted once
//! whichever way it was found (this also bounds the otherwise unbounded NEE variance next to
//! emitters that meet the receiver at an edge). The environment is found only by escaping
//! rays. Russian roulette after [`RR_START`] bounces (survival = the path's largest
//! throughput channel, at most 0.95) keeps long paths unbiased and cheap, so bright
//! enclosures (the furnace at albedo 0.9) converge to the right value. Ray origins leave their
//! surface along its geometric normal by 1e-9 × the scene's size: far above f64 rounding,
//! far below any feature of a real scene (the Cornell lamp hangs 0.1 mm under the ceiling).
//!
//! **Determinism.** Every texel has its own random stream, seeded from
//! ([`ReferenceSettings::seed`], light map, texel), so results do not depend on thread count
//! or scheduling. Texels are shared out to `available_parallelism` threads in chunks.
//!
//! **Noise.** Samples are independent (not stratified), so the sample standard deviation over
//! √n is an honest standard error, which [`ReferenceMap::std_error`] reports and tests check.

mod bvh;
mod compare;
mod footprint;
mod path;
mod sampling;
#[cfg(test)]
mod tests;
mod texel;
mod tracer;

use anyhow::{ensure, Result};
use glam::DVec3;

use crate::scene::Scene;
pub use compare::{compare, Comparison};
use footprint::Footprint;
pub use path::RR_START;
use texel::estimate_map;
use tracer::Tracer;

/// How hard the reference works.
#[derive(Clone, Copy, Debug)]
pub struct ReferenceSettings {
    /// Paths per covered texel, at least 2 (the standard error needs two). Noise falls as
    /// 1/√n; typical 256–4096.
    pub samples_per_texel: u32,
    /// Reflections a path may take after leaving the texel; 0 is direct light only. A cap of
    /// n drops about albedo^(n+1) of the light in a closed scene; Russian roulette ends long
    /// paths early without bias, so large caps cost little. Typical: 1000 (effectively none).
    pub max_bounces: u32,
    /// Seed of all random streams; equal seeds give equal maps.
    pub seed: u64,
}

impl Default for ReferenceSettings {
    fn default() -> Self {
        Self {
            samples_per_texel: 256,
            max_bounces: 1000,
            seed: 0,
        }
    }
}

/// The reference estimate of one light map.
#[derive(Clone, Debug)]
pub struct ReferenceMap {
    pub width: u32,
    pub height: u32,
    /// E/π per texel (RGB), row y = 0 first; zero where not covered.
    pub mean: Vec<[f64; 3]>,
    /// Standard error of [`ReferenceMap::mean`] per channel (sample standard deviation / √n).
    pub std_error: Vec<[f64; 3]>,
    /// The texel's footprint has area (see the module notes on footprints).
    pub covered: Vec<bool>,
    /// Part of the texel square the footprint covers, summed over triangles (overlapping
    /// charts can exceed 1); lets callers skip partially covered texels along chart edges.
    pub uv_coverage: Vec<f64>,
}

/// A punctual (delta) light. None exist yet: this is the slot where point and spot lights
/// go, sampled in `Tracer::direct` next to the emissive triangles. The enum has no variants,
/// so adding one makes every `match` on it fail to compile until it is handled.
#[derive(Clone, Copy, Debug)]
pub enum PunctualLight {}

/// What lights the scene besides its emissive triangles.
pub struct Lighting<'a> {
    /// Radiance arriving along unit direction `d` (pointing away from the scene) where
    /// nothing is in the way. Environment maps plug in here; only escaping rays find it (no
    /// importance sampling yet).
    pub environment: Box<dyn Fn(DVec3) -> DVec3 + Sync + 'a>,
    pub lights: Vec<PunctualLight>,
}

impl Lighting<'static> {
    /// A constant environment and no punctual lights.
    pub fn constant(radiance: DVec3) -> Self {
        Self {
            environment: Box::new(move |_| radiance),
            lights: Vec::new(),
        }
    }
}

impl<'a> Lighting<'a> {
    /// The scene's own lighting: its environment map when it has one, else its constant
    /// [`Scene::environment`]. (Punctual lights are not traced yet.)
    pub fn of_scene(scene: &'a Scene) -> Self {
        match &scene.environment_map {
            Some(map) => Self {
                environment: Box::new(move |d: DVec3| map.radiance(d.as_vec3()).as_dvec3()),
                lights: Vec::new(),
            },
            None => {
                let radiance = scene.environment.as_dvec3();
                Self {
                    environment: Box::new(move |_| radiance),
                    lights: Vec::new(),
                }
            }
        }
    }
}

/// Reference estimates of every light map of `scene` (one per [`Scene::lightmaps`] entry)
/// under the scene's own environment.
pub fn reference(scene: &Scene, settings: &ReferenceSettings) -> Result<Vec<ReferenceMap>> {
    reference_with(scene, settings, &Lighting::of_scene(scene))
}

/// [`reference`] under other lighting.
pub fn reference_with(
    scene: &Scene,
    settings: &ReferenceSettings,
    lighting: &Lighting,
) -> Result<Vec<ReferenceMap>> {
    ensure!(
        settings.samples_per_texel >= 2,
        "the reference needs at least 2 samples per texel to estimate its noise (got {})",
        settings.samples_per_texel
    );
    let tracer = Tracer::new(scene, lighting, settings.max_bounces)?;
    let mut maps = Vec::with_capacity(scene.lightmaps.len());
    for (index, lm) in scene.lightmaps.iter().enumerate() {
        let footprint = Footprint::build(&tracer.surfaces, index, lm.width, lm.height);
        let estimates = estimate_map(&tracer, &footprint, index, settings);
        maps.push(ReferenceMap {
            width: lm.width,
            height: lm.height,
            mean: estimates.iter().map(|e| e.mean).collect(),
            std_error: estimates.iter().map(|e| e.std_error).collect(),
            covered: (0..footprint.texels())
                .map(|t| footprint.area(t) > 0.0)
                .collect(),
            uv_coverage: footprint.uv_coverage.clone(),
        });
    }
    Ok(maps)
}
