//! What the sweep's bakes are measured against: the scene's analytic E/π when it declares
//! one (`extras.bundlebake.expected`: exact and free), else the CPU path tracer of
//! [`crate::reference`] with its per-texel standard errors.
//!
//! The CPU reference costs far more than the bakes it judges (the Cornell box needs tens of
//! thousands of paths per texel for a sub-percent noise floor), so it is cached in the output
//! directory: `reference-<map>.exr` (RGB mean, A = covered), `reference-<map>-stderr.exr`
//! (RGB standard error, A = the texel's UV coverage) and `reference.json`, written last, with
//! the samples, seed, bounce cap and a hash of the scene as loaded. A later sweep reuses the
//! files only when all of those match. Values are stored as f32, and a fresh reference is
//! rounded the same way, so a reused reference gives the same numbers as a fresh one.
//!
//! It is traced in batches of doubling size, each from its own seed, pooled exactly (means
//! and sums of squares), so a long reference reports its progress and noise as it goes; the
//! batch plan depends only on the sample count, so results depend only on (samples, seed).

use std::path::Path;
use std::time::Instant;

use anyhow::{bail, Context as _, Result};
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::io::{self, Image};
use crate::reference::{self, ReferenceMap, ReferenceSettings};
use crate::scene::{lightmap, Scene};

/// What the bakes are compared with.
pub struct Truth {
    /// One phrase for the report: the kind of reference and how it was made.
    pub description: String,
    /// Every light map's reference, concatenated in [`Scene::lightmaps`] order into one
    /// 1-row map, so that one [`reference::compare`] pools all maps.
    pub map: ReferenceMap,
}

/// The scene's analytic E/π (one value per light map) over the texels the bake covers.
pub fn analytic(scene: &Scene, expected: &[f32]) -> Result<Truth> {
    if expected.len() != scene.lightmaps.len() {
        bail!(
            "{} expected values for {} light maps",
            expected.len(),
            scene.lightmaps.len()
        );
    }
    let coverage = lightmap::coverage(scene)?;
    let maps: Vec<ReferenceMap> = scene
        .lightmaps
        .iter()
        .zip(&coverage)
        .zip(expected)
        .map(|((lm, mask), &e)| ReferenceMap {
            width: lm.width,
            height: lm.height,
            mean: mask
                .iter()
                .map(|&c| if c { [e as f64; 3] } else { [0.0; 3] })
                .collect(),
            std_error: vec![[0.0; 3]; mask.len()],
            covered: mask.clone(),
            uv_coverage: mask.iter().map(|&c| if c { 1.0 } else { 0.0 }).collect(),
        })
        .collect();
    let values: Vec<String> = scene
        .lightmaps
        .iter()
        .zip(expected)
        .map(|(lm, e)| format!("{e} for '{}'", lm.name))
        .collect();
    Ok(Truth {
        description: format!(
            "analytic E/π from extras.bundlebake.expected ({})",
            values.join(", ")
        ),
        map: concatenate(&maps),
    })
}

/// The CPU reference, from the cache in `dir` when it matches, else traced (and cached).
pub fn cpu(scene: &Scene, settings: &ReferenceSettings, dir: &Path) -> Result<Truth> {
    if scene.has_lights() {
        bail!(
            "the CPU reference does not trace KHR_lights_punctual lights yet, and '{}' has {}; declare the answer in root extras.bundlebake.expected instead",
            scene.source.display(),
            scene.lights.len()
        );
    }
    let key = CacheKey::new(scene, settings);
    let description = format!(
        "CPU path tracer (src/reference), {} paths per texel, seed {}",
        settings.samples_per_texel, settings.seed
    );
    let maps = match load_cache(dir, scene, &key) {
        Ok(maps) => {
            eprintln!(
                "reference: reusing {} ({} paths per texel)",
                dir.join(CACHE_JSON).display(),
                settings.samples_per_texel
            );
            maps
        }
        Err(why) => {
            eprintln!("reference: tracing ({why:#})");
            let maps: Vec<ReferenceMap> = trace(scene, settings)?
                .into_iter()
                .map(round_to_f32)
                .collect();
            store_cache(dir, scene, &key, &maps)?;
            maps
        }
    };
    Ok(Truth {
        description,
        map: concatenate(&maps),
    })
}

/// Paths per texel of the first batch; every later batch doubles the total.
const FIRST_BATCH: u32 = 1024;

/// Batch sizes for `samples` paths: 1024, then as many again as are done, never leaving a
/// last batch of one (the reference needs two to estimate its noise).
fn batch_sizes(samples: u32) -> Vec<u32> {
    let mut sizes = Vec::new();
    let mut done = 0u32;
    while done < samples {
        let remaining = samples - done;
        let mut n = done.max(FIRST_BATCH).min(remaining);
        if remaining - n == 1 {
            n += 1;
        }
        sizes.push(n);
        done += n;
    }
    sizes
}

/// SplitMix64: a batch's seed from the reference seed and the batch index.
fn batch_seed(seed: u64, batch: usize) -> u64 {
    let mut z = seed.wrapping_add((batch as u64 + 1).wrapping_mul(0x9e37_79b9_7f4a_7c15));
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

fn trace(scene: &Scene, settings: &ReferenceSettings) -> Result<Vec<ReferenceMap>> {
    let started = Instant::now();
    let mut pooled: Option<(Vec<ReferenceMap>, u32)> = None;
    for (k, n) in batch_sizes(settings.samples_per_texel)
        .into_iter()
        .enumerate()
    {
        let batch = reference::reference(
            scene,
            &ReferenceSettings {
                samples_per_texel: n,
                seed: batch_seed(settings.seed, k),
                ..*settings
            },
        )?;
        let (maps, done) = match pooled.take() {
            None => (batch, n),
            Some((maps, done)) => (
                maps.iter()
                    .zip(&batch)
                    .map(|(a, b)| pool(a, done, b, n))
                    .collect(),
                done + n,
            ),
        };
        let all = concatenate(&maps);
        let noise = reference::compare(&mean_rgb(&all), &all)
            .map(|c| c.reference_noise_rel_rmse)
            .unwrap_or(f64::NAN);
        eprintln!(
            "reference: {done}/{} paths per texel over {} covered texels, noise floor {:.3} %, {:.0} s",
            settings.samples_per_texel,
            all.covered.iter().filter(|&&c| c).count(),
            100.0 * noise,
            started.elapsed().as_secs_f64()
        );
        pooled = Some((maps, done));
    }
    Ok(pooled.map(|(maps, _)| maps).unwrap_or_default())
}

/// Two independent estimates of the same map from `na` and `nb` paths as one from `na + nb`:
/// the pooled mean, and the standard error from the pooled sum of squared deviations
/// (each batch's (n − 1)·variance plus the spread between the batch means).
fn pool(a: &ReferenceMap, na: u32, b: &ReferenceMap, nb: u32) -> ReferenceMap {
    let (na, nb) = (na as f64, nb as f64);
    let n = na + nb;
    let mut mean = Vec::with_capacity(a.mean.len());
    let mut std_error = Vec::with_capacity(a.mean.len());
    for i in 0..a.mean.len() {
        let (mut m, mut se) = ([0.0; 3], [0.0; 3]);
        for c in 0..3 {
            let (ma, mb) = (a.mean[i][c], b.mean[i][c]);
            let ss_a = a.std_error[i][c].powi(2) * na * (na - 1.0);
            let ss_b = b.std_error[i][c].powi(2) * nb * (nb - 1.0);
            let delta = mb - ma;
            m[c] = ma + delta * nb / n;
            let ss = ss_a + ss_b + delta * delta * na * nb / n;
            se[c] = (ss / (n - 1.0) / n).sqrt();
        }
        mean.push(m);
        std_error.push(se);
    }
    ReferenceMap {
        mean,
        std_error,
        ..a.clone()
    }
}

/// All maps as one row, in order.
fn concatenate(maps: &[ReferenceMap]) -> ReferenceMap {
    let texels: usize = maps.iter().map(|m| m.mean.len()).sum();
    ReferenceMap {
        width: texels as u32,
        height: 1,
        mean: maps.iter().flat_map(|m| m.mean.iter().copied()).collect(),
        std_error: maps
            .iter()
            .flat_map(|m| m.std_error.iter().copied())
            .collect(),
        covered: maps
            .iter()
            .flat_map(|m| m.covered.iter().copied())
            .collect(),
        uv_coverage: maps
            .iter()
            .flat_map(|m| m.uv_coverage.iter().copied())
            .collect(),
    }
}

fn mean_rgb(map: &ReferenceMap) -> Vec<[f32; 3]> {
    map.mean.iter().map(|m| m.map(|v| v as f32)).collect()
}

/// The map as the cache stores it: every value rounded to f32.
fn round_to_f32(map: ReferenceMap) -> ReferenceMap {
    let round = |v: &[f64; 3]| v.map(|x| x as f32 as f64);
    ReferenceMap {
        mean: map.mean.iter().map(round).collect(),
        std_error: map.std_error.iter().map(round).collect(),
        uv_coverage: map.uv_coverage.iter().map(|&u| u as f32 as f64).collect(),
        ..map
    }
}

const CACHE_JSON: &str = "reference.json";

fn mean_file(name: &str) -> String {
    format!("reference-{name}.exr")
}

fn std_error_file(name: &str) -> String {
    format!("reference-{name}-stderr.exr")
}

/// What a cached reference must match to be reused; `reference.json`'s `settings`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct CacheKey {
    samples_per_texel: u32,
    seed: u64,
    max_bounces: u32,
    first_batch: u32,
    scene_hash: String,
}

impl CacheKey {
    fn new(scene: &Scene, settings: &ReferenceSettings) -> Self {
        Self {
            samples_per_texel: settings.samples_per_texel,
            seed: settings.seed,
            max_bounces: settings.max_bounces,
            first_batch: FIRST_BATCH,
            scene_hash: format!("{:016x}", scene_hash(scene)),
        }
    }
}

/// `reference.json`: the key, and per light map the files holding its mean and errors.
#[derive(Serialize)]
struct CacheFile<'a> {
    what: &'static str,
    scene: String,
    settings: &'a CacheKey,
    lightmaps: Vec<CacheEntry<'a>>,
}

#[derive(Serialize)]
struct CacheEntry<'a> {
    name: &'a str,
    width: u32,
    height: u32,
    mean: String,
    std_error: String,
}

const CACHE_WHAT: &str = "CPU reference of bundlebake sweep (RGB = E/π mean, A = covered; -stderr: RGB = standard error, A = UV coverage)";

/// The cached maps when `dir` holds a reference made with `key`; else why not.
fn load_cache(dir: &Path, scene: &Scene, key: &CacheKey) -> Result<Vec<ReferenceMap>> {
    let path = dir.join(CACHE_JSON);
    if !path.exists() {
        bail!("no cached reference in '{}'", dir.display());
    }
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading '{}'", path.display()))?;
    let json: Value = serde_json::from_str(&text)
        .with_context(|| format!("'{}' is not valid JSON", path.display()))?;
    let cached = CacheKey::deserialize(&json["settings"])
        .ok()
        .with_context(|| format!("'{}' lacks the reference's settings", path.display()))?;
    if cached != *key {
        bail!(
            "the cached reference was made with {} paths per texel, seed {}, scene hash {}; this sweep wants {}, {}, {}",
            cached.samples_per_texel,
            cached.seed,
            cached.scene_hash,
            key.samples_per_texel,
            key.seed,
            key.scene_hash
        );
    }
    scene
        .lightmaps
        .iter()
        .map(|lm| {
            let read = |file: String| -> Result<Vec<f32>> {
                let Image {
                    width: w,
                    height: h,
                    rgba,
                } = io::read_exr(&dir.join(&file))?;
                if (w, h) != (lm.width, lm.height) {
                    bail!(
                        "'{file}' is {w}x{h}, light map '{}' {}x{}",
                        lm.name,
                        lm.width,
                        lm.height
                    );
                }
                Ok(rgba)
            };
            let mean = read(mean_file(&lm.name))?;
            let std_error = read(std_error_file(&lm.name))?;
            let rgb = |t: &[f32]| [t[0] as f64, t[1] as f64, t[2] as f64];
            Ok(ReferenceMap {
                width: lm.width,
                height: lm.height,
                mean: mean.chunks_exact(4).map(rgb).collect(),
                std_error: std_error.chunks_exact(4).map(rgb).collect(),
                covered: mean.chunks_exact(4).map(|t| t[3] > 0.0).collect(),
                uv_coverage: std_error.chunks_exact(4).map(|t| t[3] as f64).collect(),
            })
        })
        .collect()
}

/// Writes the maps, then `reference.json` (after removing any old one, so that a crash in
/// between never leaves a JSON that vouches for other files).
fn store_cache(dir: &Path, scene: &Scene, key: &CacheKey, maps: &[ReferenceMap]) -> Result<()> {
    let json_path = dir.join(CACHE_JSON);
    if json_path.exists() {
        std::fs::remove_file(&json_path)
            .with_context(|| format!("removing the stale '{}'", json_path.display()))?;
    }
    let mut entries = Vec::new();
    for (lm, map) in scene.lightmaps.iter().zip(maps) {
        let image = |rgb: &[[f64; 3]], alpha: &dyn Fn(usize) -> f32| {
            let rgba = rgb
                .iter()
                .enumerate()
                .flat_map(|(i, v)| [v[0] as f32, v[1] as f32, v[2] as f32, alpha(i)])
                .collect();
            Image::new(map.width, map.height, rgba)
        };
        let covered = |i: usize| if map.covered[i] { 1.0 } else { 0.0 };
        let uv = |i: usize| map.uv_coverage[i] as f32;
        io::write_exr(&dir.join(mean_file(&lm.name)), &image(&map.mean, &covered))?;
        io::write_exr(
            &dir.join(std_error_file(&lm.name)),
            &image(&map.std_error, &uv),
        )?;
        entries.push(CacheEntry {
            name: &lm.name,
            width: lm.width,
            height: lm.height,
            mean: mean_file(&lm.name),
            std_error: std_error_file(&lm.name),
        });
    }
    let file = CacheFile {
        what: CACHE_WHAT,
        scene: scene.source.display().to_string(),
        settings: key,
        lightmaps: entries,
    };
    // Through a `Value`, whose maps are sorted, so the file's keys keep their order.
    io::write_json(&json_path, &serde_json::to_value(file)?)
}

/// FNV-1a.
struct Hasher(u64);

impl Hasher {
    fn bytes(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3);
        }
    }

    fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }

    fn f32s(&mut self, values: impl IntoIterator<Item = f32>) {
        for v in values {
            self.bytes(&v.to_bits().to_le_bytes());
        }
    }
}

/// A hash of everything in the loaded scene that the CPU reference reads: geometry, light-map
/// UVs and layout, materials and the environment (so `--lightmap-res` and edits to the file or
/// its environment map count, and its path does not).
pub fn scene_hash(scene: &Scene) -> u64 {
    let mut h = Hasher(0xcbf2_9ce4_8422_2325);
    h.u64(scene.lightmaps.len() as u64);
    for lm in &scene.lightmaps {
        h.bytes(lm.name.as_bytes());
        h.u64(((lm.width as u64) << 32) | lm.height as u64);
    }
    h.u64(scene.materials.len() as u64);
    for m in &scene.materials {
        h.f32s(m.albedo.to_array().into_iter().chain(m.emission.to_array()));
        h.u64(m.double_sided as u64);
        // Textures only where there are some, so untextured scenes keep their cached hashes.
        if m.base_color_texture.is_some() || m.emissive_texture.is_some() {
            h.bytes(format!("{:?}", (m.base_color_texture, m.emissive_texture)).as_bytes());
        }
    }
    for t in scene.textures.iter() {
        h.u64(((t.width as u64) << 32) | t.height as u64);
        h.f32s(t.texels.iter().flat_map(|c| c.to_array()));
    }
    h.u64(scene.instances.len() as u64);
    for inst in &scene.instances {
        // A missing map hashes as u32::MAX, so mapped scenes keep the hash (and cache) they had.
        let map = inst.lightmap.map_or(u32::MAX as u64, |m| m as u64);
        h.u64(((inst.material as u64) << 32) | map);
        h.u64(inst.positions.len() as u64);
        h.f32s(inst.positions.iter().flat_map(|p| p.to_array()));
        h.f32s(inst.lightmap_uvs.iter().flat_map(|p| p.to_array()));
        let m = &scene.materials[inst.material];
        if m.base_color_texture.is_some() || m.emissive_texture.is_some() {
            h.f32s(inst.uv0.iter().flat_map(|p| p.to_array()));
        }
        h.u64(inst.indices.len() as u64);
        for &i in &inst.indices {
            h.bytes(&i.to_le_bytes());
        }
    }
    h.f32s(scene.environment.to_array());
    if let Some(map) = &scene.environment_map {
        h.u64(((map.width as u64) << 32) | map.height as u64);
        h.f32s([map.rotation_degrees]);
        h.f32s(map.texels.iter().flat_map(|t| t.to_array()));
    }
    h.0
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A map of `n` texels whose channel values are the given samples' mean and std error.
    fn estimate(samples: &[[f64; 3]]) -> ReferenceMap {
        let n = samples.len() as f64;
        let mean: [f64; 3] = std::array::from_fn(|c| samples.iter().map(|s| s[c]).sum::<f64>() / n);
        let se: [f64; 3] = std::array::from_fn(|c| {
            let ss: f64 = samples.iter().map(|s| (s[c] - mean[c]).powi(2)).sum();
            (ss / (n - 1.0) / n).sqrt()
        });
        ReferenceMap {
            width: 1,
            height: 1,
            mean: vec![mean],
            std_error: vec![se],
            covered: vec![true],
            uv_coverage: vec![1.0],
        }
    }

    #[test]
    fn pooling_batches_equals_one_estimate_from_all_samples() {
        let samples: Vec<[f64; 3]> = (0..37)
            .map(|i| {
                let x = i as f64;
                [(x * 0.37).sin() + 1.0, (x * 1.3).cos().powi(2), x * 0.01]
            })
            .collect();
        let (a, b) = samples.split_at(12);
        let pooled = pool(&estimate(a), 12, &estimate(b), 25);
        let direct = estimate(&samples);
        for c in 0..3 {
            assert!(
                (pooled.mean[0][c] - direct.mean[0][c]).abs() < 1e-12,
                "mean {c}"
            );
            assert!(
                (pooled.std_error[0][c] - direct.std_error[0][c]).abs() < 1e-12,
                "std error {c}: {} vs {}",
                pooled.std_error[0][c],
                direct.std_error[0][c]
            );
        }
    }

    #[test]
    fn batches_double_and_never_leave_a_single_sample() {
        assert_eq!(batch_sizes(2), vec![2]);
        assert_eq!(batch_sizes(1000), vec![1000]);
        assert_eq!(batch_sizes(1025), vec![1025]);
        assert_eq!(batch_sizes(4096), vec![1024, 1024, 2048]);
        assert_eq!(batch_sizes(5000), vec![1024, 1024, 2048, 904]);
        assert_eq!(batch_sizes(4097), vec![1024, 1024, 2049]);
        for n in 2..3000 {
            let sizes = batch_sizes(n);
            assert_eq!(sizes.iter().sum::<u32>(), n);
            assert!(sizes.iter().all(|&s| s >= 2), "{n}: {sizes:?}");
        }
        assert_ne!(batch_seed(0, 0), batch_seed(0, 1));
        assert_ne!(batch_seed(0, 1), batch_seed(1, 1));
    }

    #[test]
    fn the_cache_key_round_trips_and_the_hash_sees_the_layout() {
        let key = CacheKey {
            samples_per_texel: 4096,
            seed: u64::MAX,
            max_bounces: 1000,
            first_batch: FIRST_BATCH,
            scene_hash: "00ff".into(),
        };
        let json = serde_json::to_value(&key).unwrap();
        assert_eq!(CacheKey::deserialize(&json).ok(), Some(key));

        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.gltf");
        crate::scene::library::furnace(0.5, 1.0, 16)
            .write_gltf(&path)
            .unwrap();
        let load = || crate::scene::load(&path, &Default::default()).unwrap();
        let a = load();
        assert_eq!(scene_hash(&a), scene_hash(&load()), "deterministic");
        let mut b = load();
        b.lightmaps[0].width = 32;
        assert_ne!(scene_hash(&a), scene_hash(&b));
        let mut c = load();
        c.materials[0].albedo.x = 0.25;
        assert_ne!(scene_hash(&a), scene_hash(&c));
        let mut d = load();
        d.source = "elsewhere.gltf".into();
        assert_eq!(scene_hash(&a), scene_hash(&d), "the path does not matter");
    }

    #[test]
    fn a_stored_reference_reads_back_only_under_its_own_key() {
        let scratch = tempfile::tempdir().unwrap();
        let dir = scratch.path().to_path_buf();
        let path = dir.join("s.gltf");
        crate::scene::library::open_sky(8)
            .write_gltf(&path)
            .unwrap();
        let scene = crate::scene::load(&path, &Default::default()).unwrap();
        let settings = ReferenceSettings {
            samples_per_texel: 4,
            ..Default::default()
        };
        let key = CacheKey::new(&scene, &settings);
        assert!(load_cache(&dir, &scene, &key).is_err(), "empty directory");
        let maps: Vec<ReferenceMap> = reference::reference(&scene, &settings)
            .unwrap()
            .into_iter()
            .map(round_to_f32)
            .collect();
        store_cache(&dir, &scene, &key, &maps).unwrap();
        let back = load_cache(&dir, &scene, &key).unwrap();
        assert_eq!(back[0].mean, maps[0].mean);
        assert_eq!(back[0].std_error, maps[0].std_error);
        assert_eq!(back[0].covered, maps[0].covered);
        assert_eq!(back[0].uv_coverage, maps[0].uv_coverage);
        let other = CacheKey {
            samples_per_texel: 8,
            ..key
        };
        let why = format!("{:#}", load_cache(&dir, &scene, &other).unwrap_err());
        assert!(why.contains("4 paths per texel"), "{why}");
    }
}
