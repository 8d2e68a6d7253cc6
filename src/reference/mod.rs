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

use std::f64::consts::PI;
use std::sync::{Mutex, PoisonError};

use anyhow::{bail, ensure, Result};
use glam::{DVec2, DVec3};

use crate::scene::Scene;
use bvh::{Bvh, Ray};

/// Bounces after which Russian roulette may end a path.
pub const RR_START: u32 = 3;
/// Highest survival probability Russian roulette grants, so paths in lossless enclosures end.
const RR_MAX_SURVIVAL: f64 = 0.95;
/// Ray origins move this far (times the scene's size) off their surface along its normal.
const OFFSET_SCALE: f64 = 1e-9;
/// Texels per work item handed to a thread.
const CHUNK: usize = 32;
/// Rec. 709 luminance, to share emitter samples out by brightness.
const LUMINANCE: DVec3 = DVec3::new(0.2126, 0.7152, 0.0722);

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

/// A baked map against a reference, over the reference's covered texels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Comparison {
    /// `sqrt(mean over covered texels and channels of (baked - reference)²) / mean(reference)`.
    pub rel_rmse: f64,
    /// The reference's own noise on the same scale: `sqrt(mean std_error²) / mean(reference)`.
    /// A perfect bake scores about this; roughly, `rel_rmse² ≈ bake error² + this²`.
    pub reference_noise_rel_rmse: f64,
    /// Covered texels compared.
    pub texels: usize,
}

/// Compares `baked_rgb` (E/π per texel, row y = 0 first, same size as the reference) with
/// `reference` over the texels the reference covers.
pub fn compare(baked_rgb: &[[f32; 3]], reference: &ReferenceMap) -> Result<Comparison> {
    ensure!(
        baked_rgb.len() == reference.mean.len(),
        "baked map has {} texels, the reference {}x{} = {}",
        baked_rgb.len(),
        reference.width,
        reference.height,
        reference.mean.len()
    );
    let (mut sq, mut noise, mut sum, mut texels) = (0.0, 0.0, 0.0, 0usize);
    for (i, baked) in baked_rgb.iter().enumerate() {
        if !reference.covered[i] {
            continue;
        }
        texels += 1;
        for ((&b, &r), &se) in baked
            .iter()
            .zip(&reference.mean[i])
            .zip(&reference.std_error[i])
        {
            sq += (f64::from(b) - r).powi(2);
            noise += se * se;
            sum += r;
        }
    }
    if texels == 0 {
        bail!("the reference map covers no texels; nothing to compare");
    }
    let n = (3 * texels) as f64;
    let mean = sum / n;
    if mean <= 0.0 {
        bail!("the reference map is black (mean {mean}); relative errors are undefined");
    }
    Ok(Comparison {
        rel_rmse: (sq / n).sqrt() / mean,
        reference_noise_rel_rmse: (noise / n).sqrt() / mean,
        texels,
    })
}

// ---------------------------------------------------------------------------------------------
// Scene in f64
// ---------------------------------------------------------------------------------------------

/// One non-degenerate triangle, world space.
#[derive(Clone, Debug)]
struct Surface {
    p: [DVec3; 3],
    /// Geometric front normal (counter-clockwise winding).
    normal: DVec3,
    /// Light-map UVs.
    uv: [DVec2; 3],
    lightmap: usize,
    material: usize,
    /// Density per unit area with which next-event estimation picks points on this
    /// triangle (0 for non-emitters).
    emit_pdf_area: f64,
}

#[derive(Clone, Copy, Debug)]
struct Material {
    albedo: DVec3,
    emission: DVec3,
    double_sided: bool,
}

/// The scene as the path tracer sees it.
struct Tracer<'a> {
    surfaces: Vec<Surface>,
    materials: Vec<Material>,
    bvh: Bvh,
    /// Emissive surfaces and their cumulative selection probabilities (last = 1).
    emitters: Vec<u32>,
    emitter_cdf: Vec<f64>,
    offset: f64,
    max_bounces: u32,
    lighting: &'a Lighting<'a>,
}

impl<'a> Tracer<'a> {
    fn new(scene: &Scene, lighting: &'a Lighting<'a>, max_bounces: u32) -> Result<Self> {
        let materials: Vec<Material> = scene
            .materials
            .iter()
            .map(|m| Material {
                albedo: m.albedo.as_dvec3(),
                emission: m.emission.as_dvec3().max(DVec3::ZERO),
                double_sided: m.double_sided,
            })
            .collect();
        let mut surfaces = Vec::with_capacity(scene.triangle_count());
        for inst in &scene.instances {
            let what = || format!("node '{}' (mesh '{}')", inst.node, inst.mesh);
            ensure!(
                inst.material < materials.len(),
                "{}: material {} of {}",
                what(),
                inst.material,
                materials.len()
            );
            ensure!(
                inst.lightmap < scene.lightmaps.len(),
                "{}: light map {} of {}",
                what(),
                inst.lightmap,
                scene.lightmaps.len()
            );
            ensure!(
                inst.lightmap_uvs.len() == inst.positions.len(),
                "{}: {} light-map uvs for {} positions",
                what(),
                inst.lightmap_uvs.len(),
                inst.positions.len()
            );
            for tri in inst.indices.chunks_exact(3) {
                if let Some(&i) = tri.iter().find(|&&i| i as usize >= inst.positions.len()) {
                    bail!(
                        "{}: index {i} past {} vertices",
                        what(),
                        inst.positions.len()
                    );
                }
                let at = |k: usize| tri[k] as usize;
                let p = [0, 1, 2].map(|k| inst.positions[at(k)].as_dvec3());
                let normal = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
                if normal == DVec3::ZERO {
                    continue; // no area: nothing to hit, light or sample
                }
                surfaces.push(Surface {
                    p,
                    normal,
                    uv: [0, 1, 2].map(|k| inst.lightmap_uvs[at(k)].as_dvec2()),
                    lightmap: inst.lightmap,
                    material: inst.material,
                    emit_pdf_area: 0.0,
                });
            }
        }

        // Emitters, weighted by area × luminance.
        let weight = |s: &Surface| area(&s.p) * materials[s.material].emission.dot(LUMINANCE);
        let total: f64 = surfaces.iter().map(weight).sum();
        let (mut emitters, mut emitter_cdf) = (Vec::new(), Vec::new());
        if total > 0.0 {
            let mut acc = 0.0;
            for (i, s) in surfaces.iter_mut().enumerate() {
                let w = weight(s);
                if w > 0.0 {
                    acc += w;
                    emitters.push(i as u32);
                    emitter_cdf.push(acc / total);
                    s.emit_pdf_area = materials[s.material].emission.dot(LUMINANCE) / total;
                }
            }
            if let Some(last) = emitter_cdf.last_mut() {
                *last = 1.0;
            }
        }

        let scale = surfaces
            .iter()
            .flat_map(|s| s.p)
            .map(|p| p.abs().max_element())
            .fold(0.0, f64::max)
            .max(1e-3);
        let bvh = Bvh::build(&surfaces.iter().map(|s| s.p).collect::<Vec<_>>());
        Ok(Self {
            surfaces,
            materials,
            bvh,
            emitters,
            emitter_cdf,
            offset: OFFSET_SCALE * scale,
            max_bounces,
            lighting,
        })
    }

    /// Radiance the surface sends towards a viewer on its front (`front`) or back side.
    fn emitted(&self, s: &Surface, front: bool) -> DVec3 {
        let m = &self.materials[s.material];
        if front || m.double_sided {
            m.emission
        } else {
            DVec3::ZERO
        }
    }

    /// One sample of E/π at `x` on a front side with normal `n`: a path with NEE and MIS.
    fn estimate(&self, x: DVec3, n: DVec3, rng: &mut Rng) -> DVec3 {
        let (mut x, mut n) = (x, n);
        let mut throughput = DVec3::ONE;
        let mut sum = DVec3::ZERO;
        let mut bounce = 0;
        loop {
            sum += throughput * self.direct(x, n, rng);
            let dir = cosine_direction(n, rng.f64(), rng.f64());
            let origin = x + n * self.offset;
            let Some(hit) = self.bvh.closest(&Ray { origin, dir }, f64::INFINITY) else {
                sum += throughput * (self.lighting.environment)(dir);
                break;
            };
            let s = &self.surfaces[hit.triangle as usize];
            let cos_y = -s.normal.dot(dir);
            let front = cos_y > 0.0;
            let emitted = self.emitted(s, front);
            if emitted != DVec3::ZERO {
                // MIS weight of the cosine-sampled direction against next-event estimation.
                let p_bsdf = n.dot(dir) / PI;
                let p_light = s.emit_pdf_area * hit.t * hit.t / cos_y.abs();
                sum += throughput
                    * emitted
                    * (p_bsdf * p_bsdf / (p_bsdf * p_bsdf + p_light * p_light));
            }
            if !front || bounce >= self.max_bounces {
                break;
            }
            throughput *= self.materials[s.material].albedo;
            bounce += 1;
            if bounce > RR_START {
                let survive = throughput.max_element().min(RR_MAX_SURVIVAL);
                if survive <= 0.0 || rng.f64() >= survive {
                    break;
                }
                throughput /= survive;
            } else if throughput == DVec3::ZERO {
                break;
            }
            x = origin + dir * hit.t;
            n = s.normal;
        }
        sum
    }

    /// Next-event estimate of the light arriving at `x` (normal `n`) straight from emitters,
    /// as its share of E/π, MIS-weighted against finding the same point by cosine sampling.
    fn direct(&self, x: DVec3, n: DVec3, rng: &mut Rng) -> DVec3 {
        // Punctual lights would be sampled here; `PunctualLight` has no variants yet.
        if let Some(light) = self.lighting.lights.first() {
            match *light {}
        }
        if self.emitters.is_empty() {
            return DVec3::ZERO;
        }
        let u = rng.f64();
        let k = self
            .emitter_cdf
            .partition_point(|&c| c <= u)
            .min(self.emitters.len() - 1);
        let s = &self.surfaces[self.emitters[k] as usize];
        let y = uniform_in_triangle(&s.p, rng.f64(), rng.f64());
        let to = y - x;
        let d2 = to.length_squared();
        if d2 == 0.0 {
            return DVec3::ZERO;
        }
        let dist = d2.sqrt();
        let w = to / dist;
        let cos_x = n.dot(w);
        let cos_y = -s.normal.dot(w);
        if cos_x <= 0.0 || cos_y.abs() < 1e-12 {
            return DVec3::ZERO;
        }
        let emitted = self.emitted(s, cos_y > 0.0);
        if emitted == DVec3::ZERO {
            return DVec3::ZERO;
        }
        // Shadow ray between the two offset points, stopping short of the emitter's plane.
        let origin = x + n * self.offset;
        let target = y + s.normal * (self.offset * cos_y.signum());
        let seg = target - origin;
        let len = seg.length();
        if self.bvh.occluded(
            &Ray {
                origin,
                dir: seg / len,
            },
            len,
        ) {
            return DVec3::ZERO;
        }
        let p_light = s.emit_pdf_area * d2 / cos_y.abs();
        let p_bsdf = cos_x / PI;
        // (cos_x/π) / p_light × p_light² / (p_light² + p_bsdf²)
        emitted * (p_bsdf * p_light / (p_light * p_light + p_bsdf * p_bsdf))
    }
}

fn area(p: &[DVec3; 3]) -> f64 {
    0.5 * (p[1] - p[0]).cross(p[2] - p[0]).length()
}

/// A uniformly distributed point of the triangle from two uniform numbers.
fn uniform_in_triangle(p: &[DVec3; 3], u1: f64, u2: f64) -> DVec3 {
    let su = u1.sqrt();
    let (b1, b2) = (su * (1.0 - u2), su * u2);
    p[0] + (p[1] - p[0]) * b1 + (p[2] - p[0]) * b2
}

/// A direction about unit `n` with density cos θ / π.
fn cosine_direction(n: DVec3, u1: f64, u2: f64) -> DVec3 {
    let (t, b) = n.any_orthonormal_pair();
    let r = u1.sqrt();
    let phi = 2.0 * PI * u2;
    let z = (1.0 - u1).sqrt(); // u1 < 1, so strictly above the plane
    (t * (r * phi.cos()) + b * (r * phi.sin()) + n * z).normalize()
}

// ---------------------------------------------------------------------------------------------
// Footprints
// ---------------------------------------------------------------------------------------------

/// A world-space piece of a texel's footprint: part of one surface.
#[derive(Clone, Copy, Debug)]
struct Piece {
    surface: u32,
    corners: [DVec3; 3],
    /// World area of this and the texel's earlier pieces.
    cumulative: f64,
}

/// Every texel's footprint as world-space triangles (see the module notes).
struct Footprint {
    pieces: Vec<Piece>,
    /// `pieces[ranges[t]..ranges[t + 1]]` belong to texel `t`.
    ranges: Vec<usize>,
    uv_coverage: Vec<f64>,
}

impl Footprint {
    fn build(surfaces: &[Surface], lightmap: usize, width: u32, height: u32) -> Self {
        let texels = width as usize * height as usize;
        let size = DVec2::new(f64::from(width), f64::from(height));
        let mut found: Vec<(usize, Piece)> = Vec::new();
        let mut uv_coverage = vec![0.0; texels];
        for (id, s) in surfaces.iter().enumerate() {
            if s.lightmap != lightmap {
                continue;
            }
            let t = s.uv.map(|uv| uv * size);
            let det = (t[1] - t[0]).perp_dot(t[2] - t[0]);
            if det == 0.0 || !det.is_finite() {
                continue; // no UV area: the triangle reaches no texel
            }
            let to_world = |q: DVec2| {
                let b1 = (q - t[0]).perp_dot(t[2] - t[0]) / det;
                let b2 = (t[1] - t[0]).perp_dot(q - t[0]) / det;
                s.p[0] + (s.p[1] - s.p[0]) * b1 + (s.p[2] - s.p[0]) * b2
            };
            let lo = t[0].min(t[1]).min(t[2]).floor().clamp(DVec2::ZERO, size);
            let hi = t[0].max(t[1]).max(t[2]).ceil().clamp(DVec2::ZERO, size);
            for y in lo.y as u32..hi.y as u32 {
                for x in lo.x as u32..hi.x as u32 {
                    let poly = clip_to_texel(&t, x, y);
                    let texel = y as usize * width as usize + x as usize;
                    for k in 1..poly.len().saturating_sub(1) {
                        let q = [poly[0], poly[k], poly[k + 1]];
                        let corners = q.map(to_world);
                        let a = area(&corners);
                        if a > 0.0 {
                            uv_coverage[texel] += 0.5 * (q[1] - q[0]).perp_dot(q[2] - q[0]).abs();
                            found.push((
                                texel,
                                Piece {
                                    surface: id as u32,
                                    corners,
                                    cumulative: a,
                                },
                            ));
                        }
                    }
                }
            }
        }
        found.sort_by_key(|(texel, _)| *texel); // stable: pieces keep their order
        let mut ranges = vec![0; texels + 1];
        for (texel, _) in &found {
            ranges[texel + 1] += 1;
        }
        for t in 0..texels {
            ranges[t + 1] += ranges[t];
        }
        let mut pieces: Vec<Piece> = found.into_iter().map(|(_, p)| p).collect();
        for t in 0..texels {
            let mut acc = 0.0;
            for p in &mut pieces[ranges[t]..ranges[t + 1]] {
                acc += p.cumulative;
                p.cumulative = acc;
            }
        }
        Self {
            pieces,
            ranges,
            uv_coverage,
        }
    }

    fn texels(&self) -> usize {
        self.ranges.len() - 1
    }

    fn pieces(&self, texel: usize) -> &[Piece] {
        &self.pieces[self.ranges[texel]..self.ranges[texel + 1]]
    }

    /// World area of the texel's footprint.
    fn area(&self, texel: usize) -> f64 {
        self.pieces(texel).last().map_or(0.0, |p| p.cumulative)
    }

    /// A point uniformly distributed over the texel's footprint and its surface.
    fn sample(&self, texel: usize, rng: &mut Rng) -> (DVec3, u32) {
        let pieces = self.pieces(texel);
        let r = rng.f64() * self.area(texel);
        let k = pieces
            .partition_point(|p| p.cumulative <= r)
            .min(pieces.len() - 1);
        let p = &pieces[k];
        (
            uniform_in_triangle(&p.corners, rng.f64(), rng.f64()),
            p.surface,
        )
    }
}

/// The part of triangle `t` (texel units) inside the square `[x, x+1] × [y, y+1]`.
fn clip_to_texel(t: &[DVec2; 3], x: u32, y: u32) -> Vec<DVec2> {
    let (x0, y0) = (f64::from(x), f64::from(y));
    let mut poly = t.to_vec();
    for (axis, bound, keep_above) in [
        (0, x0, true),
        (0, x0 + 1.0, false),
        (1, y0, true),
        (1, y0 + 1.0, false),
    ] {
        poly = clip_half_plane(&poly, axis, bound, keep_above);
        if poly.len() < 3 {
            return Vec::new();
        }
    }
    poly
}

/// Sutherland–Hodgman against `p[axis] >= bound` (`keep_above`) or `p[axis] <= bound`.
fn clip_half_plane(poly: &[DVec2], axis: usize, bound: f64, keep_above: bool) -> Vec<DVec2> {
    let inside = |p: DVec2| {
        if keep_above {
            p[axis] >= bound
        } else {
            p[axis] <= bound
        }
    };
    let mut out = Vec::with_capacity(poly.len() + 1);
    for (i, &a) in poly.iter().enumerate() {
        let b = poly[(i + 1) % poly.len()];
        if inside(a) {
            out.push(a);
        }
        if inside(a) != inside(b) {
            let f = (bound - a[axis]) / (b[axis] - a[axis]);
            let mut q = a + (b - a) * f;
            q[axis] = bound; // exactly on the edge, whatever the rounding
            out.push(q);
        }
    }
    out
}

// ---------------------------------------------------------------------------------------------
// Per-texel estimation
// ---------------------------------------------------------------------------------------------

#[derive(Clone, Copy, Debug, Default)]
struct TexelEstimate {
    mean: [f64; 3],
    std_error: [f64; 3],
}

/// Estimates every texel of one map, in parallel.
fn estimate_map(
    tracer: &Tracer,
    footprint: &Footprint,
    lightmap: usize,
    settings: &ReferenceSettings,
) -> Vec<TexelEstimate> {
    let mut out = vec![TexelEstimate::default(); footprint.texels()];
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(out.len().div_ceil(CHUNK))
        .max(1);
    let work = Mutex::new(out.chunks_mut(CHUNK).enumerate());
    std::thread::scope(|scope| {
        for _ in 0..threads {
            scope.spawn(|| loop {
                let next = work.lock().unwrap_or_else(PoisonError::into_inner).next();
                let Some((chunk, slots)) = next else {
                    break;
                };
                for (k, slot) in slots.iter_mut().enumerate() {
                    let texel = chunk * CHUNK + k;
                    if footprint.area(texel) > 0.0 {
                        let key = ((lightmap as u64) << 32) ^ texel as u64;
                        let mut rng = Rng::new(settings.seed, key);
                        *slot = estimate_texel(tracer, footprint, texel, settings, &mut rng);
                    }
                }
            });
        }
    });
    out
}

fn estimate_texel(
    tracer: &Tracer,
    footprint: &Footprint,
    texel: usize,
    settings: &ReferenceSettings,
    rng: &mut Rng,
) -> TexelEstimate {
    // Welford's running mean and sum of squared deviations.
    let (mut mean, mut m2) = (DVec3::ZERO, DVec3::ZERO);
    let n = settings.samples_per_texel;
    for i in 1..=n {
        let (x, surface) = footprint.sample(texel, rng);
        let normal = tracer.surfaces[surface as usize].normal;
        let v = tracer.estimate(x, normal, rng);
        let delta = v - mean;
        mean += delta / f64::from(i);
        m2 += delta * (v - mean);
    }
    let n = f64::from(n);
    let std_error = (m2 / (n - 1.0) / n)
        .max(DVec3::ZERO)
        .to_array()
        .map(f64::sqrt);
    TexelEstimate {
        mean: mean.to_array(),
        std_error,
    }
}

/// PCG32 (XSH-RR): small, fast, with independent streams per texel.
struct Rng {
    state: u64,
    inc: u64,
}

impl Rng {
    /// A stream for `key` under `seed` (both scrambled, so nearby keys are unrelated).
    fn new(seed: u64, key: u64) -> Self {
        let mut rng = Self {
            state: 0,
            inc: (splitmix64(key ^ 0x5851_F42D_4C95_7F2D) << 1) | 1,
        };
        rng.next_u32();
        rng.state = rng.state.wrapping_add(splitmix64(seed ^ splitmix64(key)));
        rng.next_u32();
        rng
    }

    fn next_u32(&mut self) -> u32 {
        let old = self.state;
        self.state = old
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(self.inc);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        xorshifted.rotate_right((old >> 59) as u32)
    }

    /// Uniform in [0, 1), 53 random bits.
    fn f64(&mut self) -> f64 {
        let hi = u64::from(self.next_u32()) << 21;
        let lo = u64::from(self.next_u32() >> 11);
        (hi | lo) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::builder::{chart_quads, orient_quad, MaterialDesc, NodeDesc, SceneBuilder};
    use crate::scene::library::{self, GUTTER_TEXELS};
    use crate::scene::{lightmap, load, LoadOptions};

    /// Writes `builder` as glTF and loads it back through the real loader.
    fn scene(builder: &SceneBuilder, tag: &str) -> Scene {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos();
        let dir = std::env::temp_dir().join(format!(
            "bundlebake-reference-{tag}-{}-{nanos}",
            std::process::id()
        ));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(format!("{tag}.gltf"));
        builder.write_gltf(&path).unwrap();
        let scene = load(&path, &LoadOptions::default()).unwrap();
        std::fs::remove_dir_all(&dir).ok();
        scene
    }

    /// The seed of every test that does not vary it.
    const SEED: u64 = 1;

    fn settings(samples_per_texel: u32, seed: u64) -> ReferenceSettings {
        ReferenceSettings {
            samples_per_texel,
            seed,
            ..Default::default()
        }
    }

    /// The footprint of one map of `scene`, as the estimator builds it.
    fn footprint(scene: &Scene, map: usize) -> (Footprint, Vec<Surface>) {
        let lighting = Lighting::of_scene(scene);
        let tracer = Tracer::new(scene, &lighting, 0).unwrap();
        let lm = &scene.lightmaps[map];
        let fp = Footprint::build(&tracer.surfaces, map, lm.width, lm.height);
        (fp, tracer.surfaces)
    }

    /// The area-weighted mean of `f` over a texel's footprint, by the centroid rule on each
    /// piece cut into `n²` similar triangles (exact for linear `f`, O(h²/n²) otherwise).
    fn footprint_mean(fp: &Footprint, texel: usize, f: impl Fn(DVec3) -> f64) -> f64 {
        let n = 8;
        let mut sum = 0.0;
        for piece in fp.pieces(texel) {
            let [a, b, c] = piece.corners;
            let (e1, e2) = ((b - a) / n as f64, (c - a) / n as f64);
            let piece_area = area(&piece.corners);
            let mut acc = 0.0;
            for i in 0..n {
                for j in 0..n - i {
                    let p = a + e1 * i as f64 + e2 * j as f64;
                    acc += f(p + (e1 + e2) / 3.0);
                    if i + j + 1 < n {
                        acc += f(p + (e1 + e2) * (2.0 / 3.0));
                    }
                }
            }
            sum += acc / (n * n) as f64 * piece_area;
        }
        sum / fp.area(texel)
    }

    fn centroid(fp: &Footprint, texel: usize) -> DVec3 {
        let mut c = DVec3::ZERO;
        for p in fp.pieces(texel) {
            c += (p.corners[0] + p.corners[1] + p.corners[2]) / 3.0 * area(&p.corners);
        }
        c / fp.area(texel)
    }

    /// Mean of one channel over the covered texels, its standard error (texels are
    /// independent; channels of one texel are not, so they are not pooled) and the count.
    fn pooled(map: &ReferenceMap, channel: usize) -> (f64, f64, usize) {
        let (mut sum, mut var, mut n) = (0.0, 0.0, 0usize);
        for i in (0..map.mean.len()).filter(|&i| map.covered[i]) {
            sum += map.mean[i][channel];
            var += map.std_error[i][channel].powi(2);
            n += 1;
        }
        let n_f = n as f64;
        (sum / n_f, var.sqrt() / n_f, n)
    }

    /// Deviations of per-texel estimates from their expected values, in standard errors.
    #[derive(Default)]
    struct Deviations {
        sum: f64,
        var: f64,
        z2: f64,
        worst: f64,
        n: usize,
    }

    impl Deviations {
        fn add(&mut self, estimate: f64, se: f64, expected: f64, what: impl Fn() -> String) {
            let z = (estimate - expected) / se;
            assert!(
                z.abs() < 5.0,
                "{}: {estimate} ± {se}, expected {expected} ({z:.1} standard errors)",
                what()
            );
            self.sum += estimate - expected;
            self.var += se * se;
            self.z2 += z * z;
            self.worst = self.worst.max(z.abs());
            self.n += 1;
        }

        /// The mean deviation within 3 of its standard errors (the sharp test for bias),
        /// the spread of z about 1 (errors honest, nothing locally wrong), and no texel past
        /// 5 (checked in `add`; with ~100 texels a 3-4σ texel now and then is chance).
        fn check(&self, what: &str) {
            let pooled = self.sum / self.var.sqrt();
            let rms = (self.z2 / self.n as f64).sqrt();
            eprintln!(
                "{what}: {} texels, pooled z {pooled:.2}, rms z {rms:.2}, worst |z| {:.2}",
                self.n, self.worst
            );
            assert!(
                pooled.abs() < 3.0,
                "{what}: pooled deviation {pooled:.2} standard errors"
            );
            assert!((0.7..1.3).contains(&rms), "{what}: rms z {rms:.2}");
        }
    }

    #[test]
    fn open_sky_is_exactly_one() {
        let s = scene(&library::open_sky(16), "open_sky");
        let maps = reference(&s, &settings(8, 1)).unwrap();
        let map = &maps[0];
        let covered = map.covered.iter().filter(|&&c| c).count();
        assert!(covered > 100, "{covered} texels covered");
        for i in (0..map.mean.len()).filter(|&i| map.covered[i]) {
            for c in 0..3 {
                assert!(
                    (map.mean[i][c] - 1.0).abs() < 1e-12 && map.std_error[i][c] < 1e-12,
                    "texel {i}: {:?} ± {:?}",
                    map.mean[i],
                    map.std_error[i]
                );
            }
        }
    }

    fn check_furnace(albedo: f32, samples: u32, tolerance: f64) {
        let expected = 1.0 / (1.0 - f64::from(albedo));
        let s = scene(&library::furnace(albedo, 1.0, 32), "furnace");
        let map = &reference(&s, &settings(samples, SEED)).unwrap()[0];
        let (mean, se, texels) = pooled(map, 0);
        eprintln!(
            "furnace albedo {albedo}: {mean:.5} ± {se:.5} over {texels} texels (expected {expected})"
        );
        assert!(
            (mean - expected).abs() < 3.0 * se,
            "{mean} ± {se}: more than 3 standard errors from {expected}"
        );
        assert!(
            (mean - expected).abs() < tolerance * expected,
            "{mean}: more than {tolerance} from {expected}"
        );
        // And no texel far out (edges and corners included).
        for i in (0..map.mean.len()).filter(|&i| map.covered[i]) {
            let z = (map.mean[i][0] - expected) / map.std_error[i][0];
            assert!(
                z.abs() < 5.0,
                "texel {i}: {:?} ± {:?}",
                map.mean[i],
                map.std_error[i]
            );
        }
    }

    #[test]
    fn furnace_half_albedo_is_two() {
        check_furnace(0.5, 64, 0.01);
    }

    #[test]
    fn furnace_high_albedo_is_ten() {
        check_furnace(0.9, 128, 0.02);
    }

    #[test]
    fn occluder_shadow_matches_form_factor() {
        let s = scene(&library::occluder(64), "occluder");
        let map = &reference(&s, &settings(256, SEED)).unwrap()[0];
        let (fp, _) = footprint(&s, 0);
        let mut dev = Deviations::default();
        for t in (0..fp.texels()).filter(|&t| map.covered[t]) {
            let c = centroid(&fp, t);
            if c.y.abs() > 1e-6 || c.x.abs() > 0.7 || c.z.abs() > 0.7 {
                continue; // the occluder itself, or floor away from the shadow
            }
            let expected =
                footprint_mean(&fp, t, |p| 1.0 - library::occluder_form_factor(p.x, p.z));
            dev.add(map.mean[t][1], map.std_error[t][1], expected, || {
                format!("texel {t} at {c}")
            });
        }
        assert!(dev.n > 100, "{} texels under the occluder", dev.n);
        dev.check("occluder");
    }

    /// Form factor from a point with normal `n` to a planar polygon, by Lambert's contour
    /// integral: `1/(2π) |Σ γ_i n · (r_i × r_{i+1}) / |r_i × r_{i+1}||`.
    fn polygon_form_factor(p: DVec3, n: DVec3, polygon: &[DVec3]) -> f64 {
        let mut sum = 0.0;
        for i in 0..polygon.len() {
            let a = (polygon[i] - p).normalize();
            let b = (polygon[(i + 1) % polygon.len()] - p).normalize();
            let cross = a.cross(b);
            sum += a.dot(b).clamp(-1.0, 1.0).acos() * n.dot(cross.normalize());
        }
        sum.abs() / (2.0 * PI)
    }

    #[test]
    fn emissive_quad_matches_polygon_form_factor() {
        let radiance = [3.0f32, 2.0, 1.0];
        let (side, height) = (0.5f32, 1.0f32);
        let square = |h: f32, y: f32, towards: Vec3| {
            orient_quad(
                [
                    Vec3::new(-h, y, -h),
                    Vec3::new(h, y, -h),
                    Vec3::new(h, y, h),
                    Vec3::new(-h, y, h),
                ],
                towards,
            )
        };
        use glam::Vec3;
        let floor_quad = square(1.0, 0.0, Vec3::Y);
        let light_quad = square(0.5 * side, height, -Vec3::Y);
        let mut b = SceneBuilder::new();
        let black = b.material(MaterialDesc::diffuse("floor", [0.0; 3]));
        let lamp = b.material(MaterialDesc::emissive("lamp", [0.0; 3], radiance));
        let g = chart_quads(&[vec![floor_quad], vec![light_quad]], 32, GUTTER_TEXELS).unwrap();
        let floor = b.mesh(g[0].to_mesh("floor", black));
        let light = b.mesh(g[1].to_mesh("light", lamp));
        b.node(NodeDesc::new("floor", Some(floor)).with_lightmap("lamp", 32));
        b.node(NodeDesc::new("light", Some(light)).with_lightmap("lamp", 32));
        let s = scene(&b, "lamp");
        let map = &reference(&s, &settings(32, SEED)).unwrap()[0];
        let (fp, _) = footprint(&s, 0);
        let corners: Vec<DVec3> = light_quad.iter().map(|v| v.as_dvec3()).collect();
        let mut dev = Deviations::default();
        let mut worst_noise: f64 = 0.0;
        for t in (0..fp.texels()).filter(|&t| map.covered[t]) {
            let c = centroid(&fp, t);
            if c.y.abs() > 1e-6 || c.x.abs() > 0.6 || c.z.abs() > 0.6 {
                continue;
            }
            let f = footprint_mean(&fp, t, |p| polygon_form_factor(p, DVec3::Y, &corners));
            let expected = f * f64::from(radiance[0]);
            let (m, se) = (map.mean[t][0], map.std_error[t][0]);
            dev.add(m, se, expected, || format!("texel {t} at {c}"));
            // Uniform points on the lamp leave up to ~30 % noise per sample off-centre
            // (cos·cos/d² varies across it); cosine sampling alone would leave ~400 % where
            // F ≈ 0.05.
            worst_noise = worst_noise.max(se / expected);
            // Black surfaces: every channel carries the same paths, scaled by the radiance.
            for ch in 1..3 {
                let ratio = map.mean[t][ch] / m;
                let want = f64::from(radiance[ch]) / f64::from(radiance[0]);
                assert!(
                    (ratio - want).abs() < 1e-9,
                    "texel {t}: channel {ch} ratio {ratio}"
                );
            }
        }
        eprintln!("emissive quad: worst relative standard error {worst_noise:.4} (32 samples)");
        assert!(dev.n > 50, "{} floor texels under the lamp", dev.n);
        assert!(worst_noise < 0.06, "NEE noise {worst_noise}");
        dev.check("emissive quad");
    }

    #[test]
    fn standard_error_is_honest() {
        let mut s = scene(&library::cornell_box(), "cornell_honest");
        s.lightmaps[0].width = 24;
        s.lightmaps[0].height = 24;
        let seeds = 6;
        let maps: Vec<ReferenceMap> = (0..seeds)
            .map(|seed| reference(&s, &settings(32, 100 + seed)).unwrap().remove(0))
            .collect();
        let (mut spread, mut reported, mut n) = (0.0, 0.0, 0);
        for t in (0..maps[0].mean.len()).filter(|&t| maps[0].covered[t]) {
            for c in 0..3 {
                let mean = maps.iter().map(|m| m.mean[t][c]).sum::<f64>() / seeds as f64;
                spread += maps
                    .iter()
                    .map(|m| (m.mean[t][c] - mean).powi(2))
                    .sum::<f64>()
                    / (seeds - 1) as f64;
                reported +=
                    maps.iter().map(|m| m.std_error[t][c].powi(2)).sum::<f64>() / seeds as f64;
                n += 1;
            }
        }
        let ratio = (spread / reported).sqrt();
        eprintln!("std error honesty: spread / reported = {ratio:.3} over {n} texel channels");
        assert!(n > 300);
        assert!((1.0 / 1.5..1.5).contains(&ratio), "ratio {ratio}");
    }

    #[test]
    fn same_seed_same_map_other_seed_other_map() {
        let s = scene(&library::occluder(16), "occluder_seeds");
        let a = reference(&s, &settings(16, 5)).unwrap();
        let b = reference(&s, &settings(16, 5)).unwrap();
        let c = reference(&s, &settings(16, 6)).unwrap();
        assert_eq!(a[0].mean, b[0].mean);
        assert_eq!(a[0].std_error, b[0].std_error);
        assert_ne!(a[0].mean, c[0].mean);
    }

    #[test]
    fn footprints_cover_exactly_the_triangles() {
        let mut s = scene(&library::cornell_box(), "cornell_footprint");
        for res in [256, 37] {
            s.lightmaps[0].width = res;
            s.lightmaps[0].height = res;
            let (fp, surfaces) = footprint(&s, 0);
            // Every triangle's world area is shared out among the texels, none lost or doubled.
            let mut per_surface = vec![0.0; surfaces.len()];
            for p in &fp.pieces {
                per_surface[p.surface as usize] += area(&p.corners);
            }
            for (i, surf) in surfaces.iter().enumerate() {
                let a = area(&surf.p);
                assert!(
                    (per_surface[i] - a).abs() < 1e-9 * a,
                    "res {res}, triangle {i}: {} of {a}",
                    per_surface[i]
                );
            }
            // Texels with area are a subset of the baker's conservative coverage; at full
            // resolution the charts are disjoint, so no texel is more than covered.
            let mask = &lightmap::coverage(&s).unwrap()[0];
            for (t, &covered) in mask.iter().enumerate() {
                if fp.area(t) > 0.0 {
                    assert!(covered, "res {res}: texel {t} has area but is not covered");
                }
                if res == 256 {
                    assert!(
                        fp.uv_coverage[t] <= 1.0 + 1e-9,
                        "texel {t}: {}",
                        fp.uv_coverage[t]
                    );
                }
            }
        }
    }

    #[test]
    fn clipping_keeps_the_part_inside_the_texel() {
        let t = [
            DVec2::new(0.5, 0.5),
            DVec2::new(2.5, 0.5),
            DVec2::new(0.5, 2.5),
        ];
        let poly = clip_to_texel(&t, 0, 0);
        let area: f64 = (1..poly.len() - 1)
            .map(|k| 0.5 * (poly[k] - poly[0]).perp_dot(poly[k + 1] - poly[0]))
            .sum();
        assert!((area - 0.25).abs() < 1e-15, "{area}: {poly:?}");
        // Beyond the hypotenuse x + y = 3: texel (1, 1) keeps the corner x + y < 3.
        let poly = clip_to_texel(&t, 1, 1);
        let area: f64 = (1..poly.len() - 1)
            .map(|k| 0.5 * (poly[k] - poly[0]).perp_dot(poly[k + 1] - poly[0]))
            .sum();
        assert!((area - 0.5).abs() < 1e-15, "{area}: {poly:?}");
        assert!(clip_to_texel(&t, 2, 2).is_empty());
    }

    #[test]
    fn cosine_directions_have_the_right_moments() {
        // E[cos θ] = 2/3 and E[cos² θ] = 1/2 for density cos θ / π; the tangent part averages out.
        let mut rng = Rng::new(9, 0);
        let n = DVec3::new(0.3, -0.5, 0.8).normalize();
        let (mut c1, mut c2, mut t) = (0.0, 0.0, DVec3::ZERO);
        let count = 200_000;
        for _ in 0..count {
            let d = cosine_direction(n, rng.f64(), rng.f64());
            let c = d.dot(n);
            assert!(c > 0.0 && (d.length() - 1.0).abs() < 1e-12);
            c1 += c;
            c2 += c * c;
            t += d - n * c;
        }
        let k = count as f64;
        assert!((c1 / k - 2.0 / 3.0).abs() < 3e-3, "{}", c1 / k);
        assert!((c2 / k - 0.5).abs() < 3e-3, "{}", c2 / k);
        assert!((t / k).length() < 5e-3, "{}", t / k);
    }

    #[test]
    fn compare_reports_relative_error_and_noise() {
        let map = ReferenceMap {
            width: 2,
            height: 1,
            mean: vec![[1.0; 3], [3.0; 3]],
            std_error: vec![[0.1; 3], [0.1; 3]],
            covered: vec![true, true],
            uv_coverage: vec![1.0, 1.0],
        };
        let exact = compare(&[[1.0; 3], [3.0; 3]], &map).unwrap();
        assert_eq!(exact.rel_rmse, 0.0);
        assert!((exact.reference_noise_rel_rmse - 0.05).abs() < 1e-12);
        assert_eq!(exact.texels, 2);
        let off = compare(&[[1.2; 3], [2.8; 3]], &map).unwrap();
        assert!((off.rel_rmse - 0.1).abs() < 1e-6, "{off:?}");
        assert!(compare(&[[1.0; 3]], &map).is_err());
    }

    /// One quick throughput measurement: `cargo test --release --lib reference -- --ignored
    /// --nocapture`.
    #[test]
    #[ignore]
    fn cornell_throughput() {
        let s = scene(&library::cornell_box(), "cornell_speed");
        let samples = 32;
        let start = std::time::Instant::now();
        let map = &reference(&s, &settings(samples, 7)).unwrap()[0];
        let seconds = start.elapsed().as_secs_f64();
        let texels = map.covered.iter().filter(|&&c| c).count();
        let rate = (texels as u64 * u64::from(samples)) as f64 / seconds;
        let (mean, se, _) = pooled(map, 1);
        eprintln!(
            "cornell {}²: {texels} texels x {samples} samples in {seconds:.2} s = {rate:.0} samples·texels/s on {} threads (green E/π {mean:.4} ± {se:.4})",
            map.width,
            std::thread::available_parallelism().map_or(1, |n| n.get())
        );
    }
}
