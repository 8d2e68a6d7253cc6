//! Shards: one bake split over processes, machines or devices, and merged back exactly.
//!
//! Directions are independent once each process has lookups of its own, so `--shard i/N`
//! runs the i-th of N ranges of the bake's direction sequence, with a burn-in of its own,
//! and writes what it gathered before any map is finished from it: per texel the bundles'
//! sums and fragment counts, their odd replicate's part, the direct pass's light and the
//! directional sums ([`ShardRecord`], in [`SHARDS_FILE`]). A merge checks that the records
//! belong to one bake ([`check_set`]), adds them up ([`merge`]) and finishes the maps as a
//! bake does ([`super::finish`]).
//!
//! - **Ranges, not strides.** The sequence is Halton (2, 3) (`sampling::directions`): every
//!   second point of it takes one half of the first coordinate, every fourth one quarter, so
//!   the shards of a stride would each cover a band of the sphere. A contiguous range of a
//!   Halton sequence is as evenly spread as a prefix, and the ranges together are the whole
//!   bake's set. Ranges start at even indices, so each shard's halves are the replicates'.
//! - **Exact and order-independent.** Records are added in shard order, whatever order the
//!   merge was given them in; a merge that keeps its records (`merge --keep-shards`) hands
//!   all of them on, so a merge of merges adds the same values in the same order. One shard
//!   of one (`--shard 0/1`) is the plain bake: the same directions, burn-in and sums.
//! - **What each shard repeats.** The direct pass (its light samples come from the seed, so
//!   every shard computes the same light; the merge takes the first shard's) and the
//!   burn-in. The lookups' bias probe runs in each shard on its own lookups; its directions
//!   follow the shard's range in the sequence.
//! - **The merged estimate.** The replicates' noise and the sparse texels' prior come from
//!   the merged sums as in a bake; the bias of bounces not yet arrived and the lookups'
//!   resolution bias are the shards' own, weighted by the directions each accumulated (a
//!   bias does not average out).

use std::ops::Range;

use anyhow::{bail, Context as _, Result};
use serde::{Deserialize, Serialize};

use super::stopping::{self, DirectPart, StopReason};
use super::{BakeStats, Gathered, Pass, Prepared, TexelResults};

/// Most shards a bake splits into: a farm of thousands of machines, and a merge's account of
/// them stays small.
pub const MAX_SHARDS: u32 = 1 << 16;

/// The file a shard's record (or a kept merge's records) is written to.
pub const SHARDS_FILE: &str = "shards.bin";

/// Which of N ranges of the direction sequence a bake runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: u32,
    pub count: u32,
}

impl Shard {
    /// The whole bake: one shard of one.
    pub const WHOLE: Self = Self { index: 0, count: 1 };

    /// `i/N`, as `--shard` takes it.
    pub fn parse(text: &str) -> Result<Self> {
        let parsed = text.split_once('/').and_then(|(i, n)| {
            Some(Self {
                index: i.trim().parse().ok()?,
                count: n.trim().parse().ok()?,
            })
        });
        match parsed {
            Some(shard) if shard.count >= 1 && shard.index < shard.count => Ok(shard),
            _ => bail!(
                "--shard '{text}': give i/N with N at least 1 and i from 0 to N - 1 (e.g. 0/4)"
            ),
        }
    }

    /// This shard's range of a bake of `total` directions: N contiguous ranges that start at
    /// even indices and together make 0..total.
    pub fn directions(&self, total: u32) -> Range<u32> {
        let pairs = u64::from(total / 2);
        let start = |i: u32| (2 * (u64::from(i) * pairs / u64::from(self.count.max(1)))) as u32;
        let end = match self.index + 1 >= self.count {
            true => total,
            false => start(self.index + 1),
        };
        start(self.index)..end
    }

    /// Refuses shards of fewer than two directions (a shard needs both halves), and more
    /// than [`MAX_SHARDS`].
    pub fn check(&self, total: u32) -> Result<()> {
        if self.count == 0 || self.index >= self.count {
            bail!("--shard {self}: i must be from 0 to N - 1");
        }
        if self.count > MAX_SHARDS {
            bail!("--shard {self}: at most {MAX_SHARDS} shards");
        }
        if self.count > 1 && total / 2 < self.count {
            bail!(
                "--shard {self}: {} shards need at least {} directions (each at least two), and --directions is {total}",
                self.count,
                2 * self.count
            );
        }
        Ok(())
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// What a shard says of itself: enough to check that shards belong to one bake, and for
/// the merge to load the scene and settings they were baked from.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ShardHeader {
    pub shard: Shard,
    /// `--directions` of the whole bake.
    pub directions: u32,
    /// The settings as the bake ran them, the shard left out ([`settings_fingerprint`]).
    pub settings: String,
    /// [`scene_hash`] of the scene and light-map layout it was baked from.
    pub scene_hash: String,
    /// Texels of all light maps (the length of every per-texel array).
    pub texels: usize,
    /// The tessellation cap the device gave the settings ([`super::BakeSettings::for_device`]),
    /// which a merge without that device takes from here.
    pub tessellation_cap: u32,
    /// The command line that baked it (after `bake`) and the folder it ran in: a merge
    /// loads the scene and settings from them.
    pub arguments: Vec<String>,
    pub working_dir: String,
    /// The scene file, as the shard's command line resolved it.
    pub scene: String,
    pub device: String,
    /// The shard's own figures (its estimate is the shard's alone).
    pub stats: BakeStats,
}

/// Directions whose light a bake's output holds.
fn accumulated(s: &BakeStats) -> u32 {
    s.directions.saturating_sub(s.burn_in)
}

/// The settings a shard's bake ran with, the shard left out: shards of one bake share it.
pub fn settings_fingerprint(settings: &super::BakeSettings) -> String {
    let mut whole = settings.clone();
    whole.shard = Shard::WHOLE;
    format!("{whole:?}")
}

/// FNV-1a over the scene file's bytes, then over every light-map texel's surface point and
/// normal and the maps' sizes: shards of one bake share it, and so does the scene a merge
/// loads (a changed `.bin`, texture-free as the layout may be, moves the points).
pub fn scene_hash(scene_file: &[u8], prepared: &Prepared) -> String {
    let mut hash = Fnv::default();
    hash.add(scene_file);
    let points = prepared.texel_points();
    for p in points.positions.iter().chain(&points.normals) {
        hash.add(bytemuck::cast_slice(p));
    }
    for &(w, h) in prepared.texels().1 {
        hash.add(&(w as u64).to_le_bytes());
        hash.add(&(h as u64).to_le_bytes());
    }
    format!("{:016x}", hash.0)
}

/// FNV-1a, 64 bits: the scene's hash and each record's checksum (a truncated or damaged
/// file is caught before its numbers are used).
struct Fnv(u64);

impl Default for Fnv {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv {
    fn add(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
}

/// One shard's bake: its header and the light it gathered per texel.
#[derive(Clone, Debug)]
pub struct ShardRecord {
    pub header: ShardHeader,
    pub results: TexelResults,
}

impl ShardRecord {
    /// What the merge adds of it.
    pub fn part(&self) -> Part<'_> {
        Part {
            index: self.header.shard.index,
            stats: &self.header.stats,
            results: &self.results,
        }
    }
}

/// One shard's part of a merge, from a file's record or from a device in this process:
/// its index, its figures and its sums.
#[derive(Clone, Copy)]
pub struct Part<'a> {
    pub index: u32,
    pub stats: &'a BakeStats,
    pub results: &'a TexelResults,
}

/// The file's first bytes and its format; a later format is refused by name.
const MAGIC: &[u8; 8] = b"BBSHARDS";
const FORMAT: u32 = 1;

/// The per-texel arrays of a record, by name in the file, each with its components a texel
/// (f64 or f32).
const ARRAYS: [(&str, usize, Width); 12] = [
    ("bundles", 4, Width::F64),
    ("odd_bundles", 4, Width::F64),
    ("direct", 4, Width::F32),
    ("direct_variance", 1, Width::F32),
    ("directional_bundles.0", 4, Width::F64),
    ("directional_bundles.1", 4, Width::F64),
    ("directional_bundles.2", 4, Width::F64),
    ("directional_bundles.3", 4, Width::F64),
    ("directional_direct.0", 4, Width::F32),
    ("directional_direct.1", 4, Width::F32),
    ("directional_direct.2", 4, Width::F32),
    ("directional_direct.3", 4, Width::F32),
];

#[derive(Clone, Copy, PartialEq, Eq)]
enum Width {
    F64,
    F32,
}

impl Width {
    fn bytes(self) -> usize {
        match self {
            Self::F64 => 8,
            Self::F32 => 4,
        }
    }
}

/// A record's arrays as they are in memory, in [`ARRAYS`] order (`None`: absent).
fn arrays_of(r: &TexelResults) -> [Option<&[u8]>; 12] {
    fn f64s(a: Option<&Vec<[f64; 4]>>) -> Option<&[u8]> {
        a.map(|v| bytemuck::cast_slice(v.as_slice()))
    }
    fn f32s(a: Option<&Vec<[f32; 4]>>) -> Option<&[u8]> {
        a.map(|v| bytemuck::cast_slice(v.as_slice()))
    }
    let db = |k: usize| f64s(r.directional_bundles.as_ref().map(|d| &d[k]));
    let dd = |k: usize| f32s(r.directional_direct.as_ref().map(|d| &d[k]));
    [
        f64s(r.bundles.as_ref()),
        f64s(r.odd_bundles.as_ref()),
        f32s(r.direct.as_ref()),
        r.direct_variance
            .as_ref()
            .map(|v| bytemuck::cast_slice::<_, u8>(v.as_slice())),
        db(0),
        db(1),
        db(2),
        db(3),
        dd(0),
        dd(1),
        dd(2),
        dd(3),
    ]
}

/// The names of the arrays a record holds.
fn present(r: &TexelResults) -> Vec<&'static str> {
    ARRAYS
        .iter()
        .zip(arrays_of(r))
        .filter(|(_, a)| a.is_some())
        .map(|((name, ..), _)| *name)
        .collect()
}

/// The bytes of a shards file holding `records` (little-endian, as every device we run on).
pub fn encode(records: &[&ShardRecord]) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&FORMAT.to_le_bytes());
    out.extend_from_slice(&(records.len() as u32).to_le_bytes());
    for record in records {
        let arrays = arrays_of(&record.results);
        let names = present(&record.results);
        let header = serde_json::to_vec(&(&record.header, &names))?;
        let start = out.len();
        out.extend_from_slice(&(header.len() as u64).to_le_bytes());
        out.extend_from_slice(&header);
        for ((name, components, width), array) in ARRAYS.iter().zip(&arrays) {
            let Some(bytes) = array else { continue };
            if bytes.len() != record.header.texels * components * width.bytes() {
                bail!(
                    "shard record's '{name}' holds {} bytes, not one value a texel",
                    bytes.len()
                );
            }
            out.extend_from_slice(bytes);
        }
        let mut sum = Fnv::default();
        sum.add(&out[start..]);
        out.extend_from_slice(&sum.0.to_le_bytes());
    }
    Ok(out)
}

/// A cursor over a shards file that names it in every error.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
    file: &'a str,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8]> {
        let left = self.bytes.len() - self.at;
        if n > left {
            bail!(
                "'{}' ends early: {what} needs {n} bytes at byte {}, {left} are left (a truncated or damaged file)",
                self.file,
                self.at
            );
        }
        let slice = &self.bytes[self.at..self.at + n];
        self.at += n;
        Ok(slice)
    }

    fn u32(&mut self, what: &str) -> Result<u32> {
        Ok(u32::from_le_bytes(self.take(4, what)?.try_into()?))
    }

    fn u64(&mut self, what: &str) -> Result<u64> {
        Ok(u64::from_le_bytes(self.take(8, what)?.try_into()?))
    }
}

/// The records of a shards file's `bytes` (`file` names it in errors).
pub fn decode(bytes: &[u8], file: &str) -> Result<Vec<ShardRecord>> {
    let mut r = Reader { bytes, at: 0, file };
    if r.take(MAGIC.len(), "the file's signature")? != MAGIC {
        bail!("'{file}' is not a bundlebake shards file (it does not start with {MAGIC:?})");
    }
    let format = r.u32("the format")?;
    if format != FORMAT {
        bail!("'{file}' is in shards format {format}; this bundlebake reads format {FORMAT}");
    }
    let count = r.u32("the record count")?;
    if count == 0 {
        bail!("'{file}' holds no shard record");
    }
    let mut records = Vec::new();
    for k in 0..count {
        let start = r.at;
        let header_len = r.u64("a record's header length")?;
        let header_len = usize::try_from(header_len).unwrap_or(usize::MAX);
        let header = r.take(header_len, "a record's header")?;
        let (header, names): (ShardHeader, Vec<String>) = serde_json::from_slice(header)
            .with_context(|| format!("'{file}': record {k}'s header is not readable"))?;
        let mut data: Vec<Option<&[u8]>> = vec![None; ARRAYS.len()];
        for name in &names {
            let Some(slot) = ARRAYS.iter().position(|(n, ..)| n == name) else {
                bail!("'{file}': record {k} holds an array '{name}' this bundlebake does not know");
            };
            let (_, components, width) = ARRAYS[slot];
            let len = header
                .texels
                .checked_mul(components * width.bytes())
                .with_context(|| format!("'{file}': record {k}'s texel count is impossible"))?;
            data[slot] = Some(r.take(len, &format!("record {k}'s '{name}'"))?);
        }
        let mut sum = Fnv::default();
        sum.add(&bytes[start..r.at]);
        if r.u64("a record's checksum")? != sum.0 {
            bail!(
                "'{file}': record {k} (shard {}) fails its checksum: the file is damaged",
                header.shard
            );
        }
        records.push(ShardRecord {
            results: results_from(&data),
            header,
        });
    }
    if r.at != bytes.len() {
        bail!(
            "'{file}' has {} bytes after its last record",
            bytes.len() - r.at
        );
    }
    Ok(records)
}

fn results_from(data: &[Option<&[u8]>]) -> TexelResults {
    let f64s = |d: Option<&[u8]>| d.map(bytemuck::pod_collect_to_vec::<u8, [f64; 4]>);
    let f32s = |d: Option<&[u8]>| d.map(bytemuck::pod_collect_to_vec::<u8, [f32; 4]>);
    let four64 = |k: usize| -> Option<[Vec<[f64; 4]>; 4]> {
        Some([
            f64s(data[k])?,
            f64s(data[k + 1])?,
            f64s(data[k + 2])?,
            f64s(data[k + 3])?,
        ])
    };
    let four32 = |k: usize| -> Option<[Vec<[f32; 4]>; 4]> {
        Some([
            f32s(data[k])?,
            f32s(data[k + 1])?,
            f32s(data[k + 2])?,
            f32s(data[k + 3])?,
        ])
    };
    TexelResults {
        bundles: f64s(data[0]),
        odd_bundles: f64s(data[1]),
        direct: f32s(data[2]),
        direct_variance: data[3].map(bytemuck::pod_collect_to_vec::<u8, f32>),
        directional_bundles: four64(4),
        directional_direct: four32(8),
    }
}

/// Checks that `records` (each with the file it came from) are shards of one bake, none
/// twice: the same settings, scene, shard count and texels. Returns the missing shards'
/// indices (an error unless `allow_missing`).
pub fn check_set(records: &[(String, ShardRecord)], allow_missing: bool) -> Result<Vec<u32>> {
    let Some((first_file, first)) = records.first() else {
        bail!("no shard to merge");
    };
    let h = &first.header;
    h.shard
        .check(h.directions)
        .with_context(|| format!("'{first_file}' holds an impossible shard"))?;
    for (file, record) in &records[1..] {
        let o = &record.header;
        let differs = |what: &str, a: &str, b: &str| -> Result<()> {
            bail!("shard {} in '{file}' belongs to another bake than shard {} in '{first_file}': its {what} differs ({b} against {a})", o.shard, h.shard)
        };
        if o.shard.count != h.shard.count {
            differs(
                "shard count",
                &h.shard.count.to_string(),
                &o.shard.count.to_string(),
            )?;
        }
        if o.directions != h.directions {
            differs(
                "--directions",
                &h.directions.to_string(),
                &o.directions.to_string(),
            )?;
        }
        if o.scene_hash != h.scene_hash {
            differs(
                "scene (hash of its file and light-map layout)",
                &h.scene_hash,
                &o.scene_hash,
            )?;
        }
        if o.texels != h.texels {
            differs("texel count", &h.texels.to_string(), &o.texels.to_string())?;
        }
        if o.settings != h.settings {
            differs("settings", &h.settings, &o.settings)?;
        }
        let (mine, theirs) = (present(&first.results), present(&record.results));
        if mine != theirs {
            differs("set of arrays", &mine.join(", "), &theirs.join(", "))?;
        }
    }
    let mut seen: Vec<Option<&str>> = vec![None; h.shard.count as usize];
    for (file, record) in records {
        let index = record.header.shard.index as usize;
        if index >= seen.len() {
            bail!(
                "'{file}': shard {} is not one of {}",
                record.header.shard,
                h.shard.count
            );
        }
        if let Some(other) = seen[index] {
            bail!(
                "shard {} is given twice: in '{other}' and in '{file}'",
                record.header.shard
            );
        }
        seen[index] = Some(file);
    }
    let missing: Vec<u32> = (0..h.shard.count)
        .filter(|&i| seen[i as usize].is_none())
        .collect();
    if !missing.is_empty() && !allow_missing {
        let names: Vec<String> = missing
            .iter()
            .map(|i| format!("{i}/{}", h.shard.count))
            .collect();
        bail!(
            "{} of {} shards missing: {} (--allow-missing merges the others, with fewer directions)",
            missing.len(),
            h.shard.count,
            names.join(", ")
        );
    }
    Ok(missing)
}

/// Adds up `parts` (shards of one bake, [`check_set`]) in shard order: the light maps'
/// sums, and the figures of the bake ([`BakeStats`]) with the self-estimate made from the
/// merged sums. One part is returned as it is.
pub fn merge(prepared: &Prepared, parts: &[Part]) -> Gathered {
    let mut parts = parts.to_vec();
    parts.sort_by_key(|r| r.index);
    if let [only] = parts[..] {
        return Gathered {
            results: only.results.clone(),
            stats: only.stats.clone(),
        };
    }
    let first = &parts[0].results;
    let directional_bundles = (0..4)
        .map(|k| {
            sum_of(
                parts
                    .iter()
                    .map(|r| r.results.directional_bundles.as_ref().map(|d| &d[k])),
            )
        })
        .collect::<Option<Vec<_>>>()
        .and_then(|v| <[_; 4]>::try_from(v).ok());
    let results = TexelResults {
        bundles: sum_of(parts.iter().map(|r| r.results.bundles.as_ref())),
        odd_bundles: sum_of(parts.iter().map(|r| r.results.odd_bundles.as_ref())),
        // Every shard ran the same direct pass (its light samples follow the seed).
        direct: first.direct.clone(),
        direct_variance: first.direct_variance.clone(),
        directional_bundles,
        directional_direct: first.directional_direct.clone(),
    };
    let stats = merged_stats(prepared, &parts, &results);
    Gathered { results, stats }
}

/// Σ of per-texel sums in the order given; `None` when any part lacks them.
fn sum_of<'a>(parts: impl Iterator<Item = Option<&'a Vec<[f64; 4]>>>) -> Option<Vec<[f64; 4]>> {
    let mut total: Option<Vec<[f64; 4]>> = None;
    for part in parts {
        let part = part?;
        match &mut total {
            None => total = Some(part.clone()),
            Some(total) => {
                for (t, p) in total.iter_mut().zip(part) {
                    for k in 0..4 {
                        t[k] += p[k];
                    }
                }
            }
        }
    }
    total
}

/// The merged bake's figures: counts and times added, the transport and the biases the
/// sums cannot show weighted by the directions each shard accumulated, and the noise
/// estimated from the merged halves.
fn merged_stats(prepared: &Prepared, parts: &[Part], results: &TexelResults) -> BakeStats {
    let shards: Vec<&BakeStats> = parts.iter().map(|p| p.stats).collect();
    let mut stats = shards[0].clone();
    for s in &shards[1..] {
        stats.directions += s.directions;
        stats.burn_in += s.burn_in;
        stats.burn_in_cut |= s.burn_in_cut;
        stats.burn_in_wanted = stats.burn_in_wanted.max(s.burn_in_wanted);
        stats.fragments += s.fragments;
        stats.fragment_pairs += s.fragment_pairs;
        stats.seconds += s.seconds;
        stats.overflow_retries += s.overflow_retries;
        stats.tiles_per_side = stats.tiles_per_side.max(s.tiles_per_side);
        stats.node_capacity = stats.node_capacity.max(s.node_capacity);
        stats.raster_ns += s.raster_ns;
        stats.exchange_ns += s.exchange_ns;
        stats.resolve_ns += s.resolve_ns;
        stats.direct_seconds += s.direct_seconds;
        stats.bundle_seconds += s.bundle_seconds;
        stats.lookup_probe_seconds += s.lookup_probe_seconds;
        stats.peak_device_bytes = stats.peak_device_bytes.max(s.peak_device_bytes);
    }
    // A shard that stopped short says why for the whole.
    stats.stopped_by = shards
        .iter()
        .map(|s| s.stopped_by)
        .find(|r| *r != StopReason::DirectionCount)
        .unwrap_or_default();
    let weighted = |value: fn(&BakeStats) -> Option<f64>| -> Option<f64> {
        let (mut sum, mut weight) = (0.0, 0.0);
        for s in &shards {
            if let Some(v) = value(s) {
                sum += v * f64::from(accumulated(s));
                weight += f64::from(accumulated(s));
            }
        }
        (weight > 0.0).then(|| sum / weight)
    };
    stats.transport = weighted(|s| s.transport);
    stats.estimated_bias = weighted(|s| s.estimated_bias);
    stats.estimated_lookup_bias = weighted(|s| s.estimated_lookup_bias);
    let (covered, maps) = prepared.texels();
    let direct = results.direct.as_deref().map(|e_over_pi| DirectPart {
        e_over_pi,
        variance: results.direct_variance.as_deref(),
    });
    if !prepared.plan.runs(Pass::Bundles) {
        stats.estimated_direct_noise = direct.and_then(|d| stopping::direct_only_error(d, covered));
        stats.estimated_rel_rmse = stats.estimated_direct_noise;
        return stats;
    }
    let noise = match (&results.bundles, &results.odd_bundles) {
        (Some(all), Some(odd)) if stats.directions >= stats.burn_in + 2 => {
            stopping::estimate_error(all, odd, covered, maps, direct)
        }
        _ => None,
    };
    stats.estimated_noise = noise.map(|n| n.bundles);
    stats.estimated_sparse_bias = noise.map(|n| n.sparse);
    stats.estimated_direct_noise = noise.and_then(|n| n.direct);
    let bias = stats
        .estimated_bias
        .unwrap_or(0.0)
        .hypot(stats.estimated_lookup_bias.unwrap_or(0.0));
    stats.estimated_rel_rmse = noise.map(|n| n.total(bias));
    stats
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_are_even_contiguous_and_cover_the_whole() {
        for total in [2u32, 3, 7, 64, 1000, 1025] {
            for count in 1..=(total / 2).min(9) {
                let mut next = 0;
                for index in 0..count {
                    let range = Shard { index, count }.directions(total);
                    assert_eq!(range.start, next, "{index}/{count} of {total}");
                    assert_eq!(range.start % 2, 0);
                    assert!(range.len() >= 2, "{index}/{count} of {total}: {range:?}");
                    next = range.end;
                }
                assert_eq!(next, total);
            }
        }
        assert_eq!(Shard::WHOLE.directions(1), 0..1);
    }

    #[test]
    fn shard_syntax_and_counts_are_checked() {
        assert_eq!(Shard::parse("2/4").unwrap(), Shard { index: 2, count: 4 });
        for bad in ["4/4", "1/0", "x/2", "3", "-1/2", ""] {
            let err = Shard::parse(bad).unwrap_err().to_string();
            assert!(err.contains("--shard"), "{bad}: {err}");
        }
        let err = Shard {
            index: 0,
            count: MAX_SHARDS + 1,
        }
        .check(u32::MAX)
        .unwrap_err()
        .to_string();
        assert!(err.contains("at most 65536 shards"), "{err}");
        let err = Shard { index: 0, count: 8 }
            .check(10)
            .unwrap_err()
            .to_string();
        assert!(err.contains("at least 16 directions"), "{err}");
        Shard { index: 7, count: 8 }.check(16).unwrap();
    }

    fn record(index: u32, count: u32, texels: usize) -> ShardRecord {
        let value = |t: usize, k: usize| (index as f64 + 1.0) * 0.1 + t as f64 + k as f64 * 1e-3;
        let sums: Vec<[f64; 4]> = (0..texels)
            .map(|t| std::array::from_fn(|k| value(t, k)))
            .collect();
        ShardRecord {
            header: ShardHeader {
                shard: Shard { index, count },
                directions: 64,
                settings: "settings".into(),
                scene_hash: "0123".into(),
                texels,
                tessellation_cap: 64,
                arguments: vec!["scene.gltf".into()],
                working_dir: "/".into(),
                scene: "/scene.gltf".into(),
                device: "test".into(),
                stats: BakeStats {
                    directions: 16,
                    burn_in: 4,
                    transport: Some(0.5 + index as f64 * 1e-3),
                    ..Default::default()
                },
            },
            results: TexelResults {
                bundles: Some(sums.clone()),
                odd_bundles: Some(sums.iter().map(|s| s.map(|v| v * 0.5)).collect()),
                direct: Some(vec![[0.25, 0.5, 0.75, 1.0]; texels]),
                direct_variance: Some(vec![1e-3; texels]),
                directional_bundles: None,
                directional_direct: None,
            },
        }
    }

    #[test]
    fn records_read_back_exactly_and_damage_is_named() {
        let records = [record(0, 2, 3), record(1, 2, 3)];
        let bytes = encode(&records.iter().collect::<Vec<_>>()).unwrap();
        let back = decode(&bytes, "s/shards.bin").unwrap();
        assert_eq!(back.len(), 2);
        for (a, b) in records.iter().zip(&back) {
            let json = |h: &ShardHeader| serde_json::to_string(h).unwrap();
            assert_eq!(json(&a.header), json(&b.header));
            assert_eq!(a.results.bundles, b.results.bundles);
            assert_eq!(a.results.odd_bundles, b.results.odd_bundles);
            assert_eq!(a.results.direct, b.results.direct);
            assert_eq!(a.results.direct_variance, b.results.direct_variance);
            assert!(b.results.directional_bundles.is_none());
        }
        // Every truncation is an error naming the file, never a panic.
        for len in [0, 7, 12, 16, 40, bytes.len() / 2, bytes.len() - 1] {
            let err = decode(&bytes[..len], "s/shards.bin")
                .unwrap_err()
                .to_string();
            assert!(err.contains("s/shards.bin"), "{len}: {err}");
        }
        // A flipped bit in the numbers fails the checksum.
        let mut damaged = bytes.clone();
        let at = damaged.len() - 20;
        damaged[at] ^= 0x10;
        let err = format!("{:#}", decode(&damaged, "s/shards.bin").unwrap_err());
        assert!(err.contains("checksum") || err.contains("header"), "{err}");
        // Any one byte changed anywhere is refused, never read as numbers or a panic.
        for at in 0..bytes.len() {
            let mut changed = bytes.clone();
            changed[at] = changed[at].wrapping_add(0x5b);
            assert!(
                decode(&changed, "f").is_err(),
                "byte {at} changed went unnoticed"
            );
        }
        let mut extra = bytes.clone();
        extra.push(0);
        assert!(decode(&extra, "f")
            .unwrap_err()
            .to_string()
            .contains("after its last record"));
    }

    /// The merge adds in shard order, whatever order it is given the records in: with sums
    /// whose f64 total depends on the order of the additions (1e16 + 1 rounds to 1e16), both
    /// orders give the same bits, the ones of adding shard 0, 1, 2, 3.
    #[test]
    fn the_merge_adds_in_shard_order_whatever_order_it_is_given() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("furnace.gltf");
        crate::scene::library::furnace(0.5, 1.0, 16)
            .write_gltf(&path)
            .unwrap();
        let scene = crate::scene::load(&path, &Default::default()).unwrap();
        let prepared = Prepared::new(&scene, &super::super::BakeSettings::default()).unwrap();
        let texels = prepared.texels().0.len();
        let parts = [1e16, 1.0, -1e16, 1.0];
        let records: Vec<ShardRecord> = (0..4)
            .map(|i| {
                let mut r = record(i, 4, texels);
                r.results.bundles = Some(vec![[parts[i as usize]; 4]; texels]);
                r
            })
            .collect();
        let bits = |order: &[usize]| {
            let parts: Vec<Part> = order.iter().map(|&k| records[k].part()).collect();
            let sums = merge(&prepared, &parts).results.bundles.unwrap();
            sums.iter()
                .flatten()
                .map(|v| v.to_bits())
                .collect::<Vec<_>>()
        };
        let in_order = ((1e16 + 1.0) + -1e16) + 1.0;
        assert_eq!(bits(&[0, 1, 2, 3])[0], f64::to_bits(in_order));
        assert_eq!(bits(&[3, 1, 0, 2]), bits(&[0, 1, 2, 3]));
        assert_ne!(
            in_order,
            ((1.0 + 1.0) + 1e16) + -1e16,
            "the parts must depend on the order"
        );
    }

    #[test]
    fn sets_are_checked_for_strangers_twins_and_gaps() {
        let named = |r: ShardRecord| (format!("dir{}", r.header.shard.index), r);
        let set = vec![named(record(0, 3, 2)), named(record(2, 3, 2))];
        let err = check_set(&set, false).unwrap_err().to_string();
        assert!(err.contains("1 of 3 shards missing: 1/3"), "{err}");
        assert_eq!(check_set(&set, true).unwrap(), vec![1]);
        let twice = vec![named(record(0, 2, 2)), named(record(0, 2, 2))];
        let err = check_set(&twice, false).unwrap_err().to_string();
        assert!(err.contains("shard 0/2 is given twice"), "{err}");
        let mut stranger = record(1, 2, 2);
        stranger.header.settings = "other".into();
        let err = check_set(&[named(record(0, 2, 2)), named(stranger)], false)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("shard 1/2 in 'dir1'") && err.contains("settings"),
            "{err}"
        );
        let mut fewer = record(1, 2, 2);
        fewer.results.direct_variance = None;
        let err = check_set(&[named(record(0, 2, 2)), named(fewer)], false)
            .unwrap_err()
            .to_string();
        assert!(err.contains("set of arrays"), "{err}");
        let mut other_scene = record(1, 2, 2);
        other_scene.header.scene_hash = "fedc".into();
        let err = check_set(&[named(record(0, 2, 2)), named(other_scene)], false)
            .unwrap_err()
            .to_string();
        assert!(err.contains("scene"), "{err}");
    }
}
