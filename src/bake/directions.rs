//! Bundle directions: uniformly distributed line orientations, reproducible from a seed.
//!
//! Direction `i` depends only on `(seed, i)`, so a longer bake with the same seed starts
//! with exactly the directions of a shorter one. Each direction also carries a random roll
//! of the bundle window about its axis and a sub-pixel shift, so successive bundles do not
//! sample the scene on the same grid.

use glam::Vec3;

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

/// Direction `index` of the sequence for `seed`.
pub fn direction(seed: u64, index: u64) -> Direction {
    let mut rng = SplitMix64::new(seed ^ index.wrapping_mul(0xd1b5_4a32_d192_ed03));
    rng.next_u64();
    // Uniform on the sphere: z uniform in [-1, 1], azimuth uniform.
    let z = 1.0 - 2.0 * rng.next_f64();
    let phi = std::f64::consts::TAU * rng.next_f64();
    let s = (1.0 - z * z).max(0.0).sqrt();
    let forward = Vec3::new((s * phi.cos()) as f32, (s * phi.sin()) as f32, z as f32).normalize();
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
    }

    /// Chi-square test of uniformity on the sphere over 6 x 8 equal-area cells
    /// (z bands x azimuth sectors). 47 degrees of freedom: the 0.1% critical value is 82.7.
    #[test]
    fn directions_are_uniform_on_the_sphere() {
        const Z_BANDS: usize = 6;
        const SECTORS: usize = 8;
        let n = 48_000;
        let mut cells = [0u32; Z_BANDS * SECTORS];
        for i in 0..n {
            let d = direction(1, i).forward;
            assert!((d.length() - 1.0).abs() < 1e-5);
            let band = (((d.z + 1.0) * 0.5 * Z_BANDS as f32) as usize).min(Z_BANDS - 1);
            let phi = d.y.atan2(d.x).rem_euclid(std::f32::consts::TAU);
            let sector = ((phi / std::f32::consts::TAU * SECTORS as f32) as usize).min(SECTORS - 1);
            cells[band * SECTORS + sector] += 1;
        }
        let expected = n as f64 / cells.len() as f64;
        let chi2: f64 = cells
            .iter()
            .map(|&c| (c as f64 - expected).powi(2) / expected)
            .sum();
        assert!(
            chi2 < 82.7,
            "chi-square {chi2:.1} over {} cells",
            cells.len()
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
