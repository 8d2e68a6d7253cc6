//! Sampling primitives of the reference: uniform points on triangles, cosine-weighted
//! directions and the per-texel random streams (PCG32), kept apart from the estimator so
//! their distributions can be tested on their own.

use std::f64::consts::PI;

use glam::DVec3;

pub(super) fn area(p: &[DVec3; 3]) -> f64 {
    0.5 * (p[1] - p[0]).cross(p[2] - p[0]).length()
}

/// A uniformly distributed point of the triangle from two uniform numbers.
pub(super) fn uniform_in_triangle(p: &[DVec3; 3], u1: f64, u2: f64) -> DVec3 {
    let su = u1.sqrt();
    let (b1, b2) = (su * (1.0 - u2), su * u2);
    p[0] + (p[1] - p[0]) * b1 + (p[2] - p[0]) * b2
}

/// A direction about unit `n` with density cos θ / π.
pub(super) fn cosine_direction(n: DVec3, u1: f64, u2: f64) -> DVec3 {
    let (t, b) = n.any_orthonormal_pair();
    let r = u1.sqrt();
    let phi = 2.0 * PI * u2;
    let z = (1.0 - u1).sqrt(); // u1 < 1, so strictly above the plane
    (t * (r * phi.cos()) + b * (r * phi.sin()) + n * z).normalize()
}

/// PCG32 (XSH-RR): small, fast, with independent streams per texel.
pub(super) struct Rng {
    state: u64,
    inc: u64,
}

impl Rng {
    /// A stream for `key` under `seed` (both scrambled, so nearby keys are unrelated).
    pub(super) fn new(seed: u64, key: u64) -> Self {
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
    pub(super) fn f64(&mut self) -> f64 {
        let hi = u64::from(self.next_u32()) << 21;
        let lo = u64::from(self.next_u32() >> 11);
        (hi | lo) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

pub(super) fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}
