//! The per-texel driver: every covered texel gets its own random stream and
//! `samples_per_texel` paths, whose running mean and variance (Welford) give the texel's
//! estimate and standard error; texels are shared out to threads in chunks.

use std::sync::{Mutex, PoisonError};

use glam::DVec3;

use super::footprint::Footprint;
use super::sampling::Rng;
use super::tracer::Tracer;
use super::ReferenceSettings;

/// Texels per work item handed to a thread.
const CHUNK: usize = 32;

#[derive(Clone, Copy, Debug, Default)]
pub(super) struct TexelEstimate {
    pub(super) mean: [f64; 3],
    pub(super) std_error: [f64; 3],
}

/// Estimates every texel of one map, in parallel.
pub(super) fn estimate_map(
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

/// Draws in the texel's footprint until a point is on solid surface (cut-outs' cut-away
/// parts receive nothing, and the bake's texels average only what their fragments hit), so
/// points are uniform over the texel's solid area; `None` after [`SOLID_TRIES`] misses.
fn solid_sample(
    tracer: &Tracer,
    footprint: &Footprint,
    texel: usize,
    rng: &mut Rng,
) -> Option<(DVec3, u32)> {
    (0..SOLID_TRIES)
        .map(|_| footprint.sample(texel, rng))
        .find(|&(x, surface)| tracer.solid(&tracer.surfaces[surface as usize], x))
}

/// Draws per sample before a texel counts as wholly cut away.
const SOLID_TRIES: usize = 64;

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
        let Some((x, surface)) = solid_sample(tracer, footprint, texel, rng) else {
            // The texel's surface is cut away everywhere we looked: nothing receives light.
            return TexelEstimate {
                mean: [0.0; 3],
                std_error: [0.0; 3],
            };
        };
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
