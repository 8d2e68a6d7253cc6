//! Bundle directions: uniformly distributed line orientations, reproducible from a seed.
//!
//! Direction `i` depends only on `(seed, i)`, so a longer bake with the same seed starts
//! with exactly the directions of a shorter one. Each direction also carries a random roll
//! of the bundle window about its axis and a sub-pixel shift, so successive bundles do not
//! sample the scene on the same grid.
//!
//! Two samplers:
//! - [`Sampler::Stratified`] (default): the Halton sequence in bases 2 and 3 mapped to the
//!   hemisphere of line orientations by the equal-area map (z = u, φ = 2πv), toroidally
//!   shifted and then rotated as a whole by a random rotation drawn from the seed. Every
//!   prefix of the sequence is evenly spread, so a bake can stop at any count; the random
//!   shift and rotation keep the estimate unbiased over seeds.
//! - [`Sampler::Random`]: independent uniform orientations, for comparison.
//!
//! A line orientation and its opposite are the same bundle, so sampling the hemisphere
//! covers every line once.

use glam::{Quat, Vec3};

/// How bundle orientations are drawn.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Sampler {
    #[default]
    Stratified,
    Random,
}

/// Radical inverse of `i` in `base` (van der Corput).
pub(crate) fn radical_inverse(mut i: u64, base: u64) -> f64 {
    let inv = 1.0 / base as f64;
    let (mut result, mut scale) = (0.0, inv);
    while i > 0 {
        result += (i % base) as f64 * scale;
        i /= base;
        scale *= inv;
    }
    result
}

/// Uniform random rotation from three uniforms (Shoemake 1992).
fn random_rotation(rng: &mut SplitMix64) -> Quat {
    let (u1, u2, u3) = (rng.next_f64(), rng.next_f64(), rng.next_f64());
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    let (t2, t3) = (std::f64::consts::TAU * u2, std::f64::consts::TAU * u3);
    Quat::from_xyzw(
        (a * t2.sin()) as f32,
        (a * t2.cos()) as f32,
        (b * t3.sin()) as f32,
        (b * t3.cos()) as f32,
    )
    .normalize()
}

fn hemisphere(u: f64, v: f64) -> Vec3 {
    let z = u;
    let phi = std::f64::consts::TAU * v;
    let s = (1.0 - z * z).max(0.0).sqrt();
    Vec3::new((s * phi.cos()) as f32, (s * phi.sin()) as f32, z as f32).normalize()
}

/// One bundle: the projection direction and how its pixel grid is placed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Direction {
    /// Unit vector the orthographic camera looks along (the line orientation is ±this).
    pub forward: Vec3,
    /// Rotation of the window's x axis about `forward`, radians.
    pub roll: f32,
    /// Shift of the pixel grid, in pixels, each in [-0.5, 0.5).
    pub jitter: [f32; 2],
}

/// SplitMix64 (Steele, Lea, Flood 2014): tiny, fast, and good enough to drive directions.
#[derive(Clone, Debug)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1) with 53 bits.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

/// The per-seed generator of the whole set's shift and rotation (so they are shared by all
/// directions of one seed).
fn set_rng(seed: u64) -> SplitMix64 {
    SplitMix64::new(seed.wrapping_mul(0x2545_f491_4f6c_dd1d) ^ 0x5eed)
}

fn set_rotation(seed: u64) -> Quat {
    let mut rng = set_rng(seed);
    rng.next_f64();
    rng.next_f64();
    random_rotation(&mut rng)
}

/// Point `index` of the Halton (2, 3) set in the unit square, toroidally shifted per seed
/// (Cranley–Patterson): every prefix is evenly spread and each point is uniform over seeds.
/// The stratified sampler maps it to the hemisphere; environment importance sampling feeds
/// it to its inverse CDF.
pub fn stratified_point(seed: u64, index: u64) -> [f64; 2] {
    let (replicate, k) = replicate_of(seed, index);
    let mut rng = set_rng(replicate);
    let shift = (rng.next_f64(), rng.next_f64());
    [
        (radical_inverse(k, 2) + shift.0).fract(),
        (radical_inverse(k, 3) + shift.1).fract(),
    ]
}

/// Directions alternate between two independently randomized copies of the stratified set
/// (randomized quasi-Monte Carlo replicates): even indices are point k = index/2 of one,
/// odd indices point k of the other. Each half is then a complete stratified set of its own,
/// so the spread between the two half-bakes is an honest estimate of the error of the whole
/// (`bake`'s self-estimated error), which a split of one Halton set by index parity would
/// not be (its halves cover different bands). Returns the replicate's seed and k.
fn replicate_of(seed: u64, index: u64) -> (u64, u64) {
    let half = index & 1;
    (seed ^ half.wrapping_mul(0x6a09_e667_f3bc_c909), index >> 1)
}

/// Which half-bake (replicate) direction `index` belongs to.
pub fn in_odd_half(index: u64) -> bool {
    index & 1 == 1
}

/// Direction `index` of the stratified sequence for `seed`.
pub fn direction(seed: u64, index: u64) -> Direction {
    direction_with(Sampler::Stratified, seed, index)
}

/// Direction `index` of `sampler`'s sequence for `seed`.
pub fn direction_with(sampler: Sampler, seed: u64, index: u64) -> Direction {
    let mut rng = SplitMix64::new(seed ^ index.wrapping_mul(0xd1b5_4a32_d192_ed03));
    rng.next_u64();
    let forward = match sampler {
        Sampler::Random => hemisphere(rng.next_f64(), rng.next_f64()),
        Sampler::Stratified => {
            let [u, v] = stratified_point(seed, index);
            (set_rotation(replicate_of(seed, index).0) * hemisphere(u, v)).normalize()
        }
    };
    let roll = (std::f64::consts::TAU * rng.next_f64()) as f32;
    let jitter = [(rng.next_f64() - 0.5) as f32, (rng.next_f64() - 0.5) as f32];
    Direction {
        forward,
        roll,
        jitter,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_directions_and_prefixes_agree() {
        for i in 0..100 {
            assert_eq!(direction(7, i), direction(7, i));
        }
        assert_ne!(direction(7, 3), direction(8, 3));
        assert_ne!(direction_with(Sampler::Random, 7, 3), direction(7, 3));
    }

    /// Chi-square statistic of line orientations (folded to z >= 0) over 6 x 8 equal-area
    /// cells of the hemisphere (z bands x azimuth sectors).
    fn chi_square(sampler: Sampler, seed: u64, n: u64) -> f64 {
        const Z_BANDS: usize = 6;
        const SECTORS: usize = 8;
        let mut cells = [0u32; Z_BANDS * SECTORS];
        for i in 0..n {
            let mut d = direction_with(sampler, seed, i).forward;
            assert!((d.length() - 1.0).abs() < 1e-5);
            if d.z < 0.0 {
                d = -d;
            }
            let band = ((d.z * Z_BANDS as f32) as usize).min(Z_BANDS - 1);
            let phi = d.y.atan2(d.x).rem_euclid(std::f32::consts::TAU);
            let sector = ((phi / std::f32::consts::TAU * SECTORS as f32) as usize).min(SECTORS - 1);
            cells[band * SECTORS + sector] += 1;
        }
        let expected = n as f64 / cells.len() as f64;
        cells
            .iter()
            .map(|&c| (c as f64 - expected).powi(2) / expected)
            .sum()
    }

    /// 47 degrees of freedom: the 0.1% critical value is 82.7. The stratified set must pass
    /// for every prefix length tried.
    #[test]
    fn both_samplers_are_uniform_over_line_orientations() {
        for seed in [1, 2, 3] {
            let random = chi_square(Sampler::Random, seed, 48_000);
            assert!(random < 82.7, "random sampler: chi-square {random:.1}");
            for n in [480, 4_800, 48_000] {
                let stratified = chi_square(Sampler::Stratified, seed, n);
                assert!(
                    stratified < 82.7,
                    "stratified, {n} directions: chi-square {stratified:.1}"
                );
            }
        }
    }

    /// Cosine-weighted blocked fraction of the hemisphere above the occluder scene's centre
    /// point (a unit square at height 0.5): the stratified set must estimate it at least 4x
    /// more accurately (RMS over 16 seeds, 1024 directions) than random sampling.
    #[test]
    fn stratified_directions_estimate_a_form_factor_better_than_random() {
        let estimate = |sampler: Sampler, seed: u64, n: u64| {
            let (mut num, mut den) = (0.0f64, 0.0f64);
            for i in 0..n {
                let mut d = direction_with(sampler, seed, i).forward;
                if d.y < 0.0 {
                    d = -d;
                }
                let t = 0.5 / d.y;
                let blocked = (d.x * t).abs() <= 0.5 && (d.z * t).abs() <= 0.5;
                num += d.y as f64 * if blocked { 1.0 } else { 0.0 };
                den += d.y as f64;
            }
            num / den
        };
        let exact = 0.554_148; // 4 x the corner formula f(1, 1)
        let rms = |sampler| {
            let sq: f64 = (0..16)
                .map(|s| (estimate(sampler, s, 1024) - exact).powi(2))
                .sum();
            (sq / 16.0).sqrt()
        };
        let (random, stratified) = (rms(Sampler::Random), rms(Sampler::Stratified));
        eprintln!("form factor rms error at 1024 directions: stratified {stratified:.5}, random {random:.5}");
        assert!(
            stratified * 4.0 < random,
            "rms error: stratified {stratified:.5}, random {random:.5}"
        );
    }
    #[test]
    fn jitter_and_roll_stay_in_range() {
        for i in 0..1000 {
            let d = direction(3, i);
            assert!(d.jitter.iter().all(|j| (-0.5..0.5).contains(j)));
            assert!((0.0..std::f32::consts::TAU).contains(&d.roll));
        }
    }
}
