//! Tests of the environment line distribution: chi-square of samples against the pdf, its
//! normalisation and symmetry, weights, and monotone sampling.
use super::*;
use crate::bake::sampling::directions::SplitMix64;

/// ln Γ(x) for x > 0: Stirling's series after shifting x up to at least 15.
fn ln_gamma(x: f64) -> f64 {
    let (mut x, mut shift) = (x, 0.0);
    while x < 15.0 {
        shift -= x.ln();
        x += 1.0;
    }
    let inv = 1.0 / x;
    let inv2 = inv * inv;
    let series = inv * (1.0 / 12.0 - inv2 * (1.0 / 360.0 - inv2 * (1.0 / 1260.0 - inv2 / 1680.0)));
    shift + (x - 0.5) * x.ln() - x + 0.5 * TAU.ln() + series
}

/// Regularized upper incomplete gamma Q(a, x) = Γ(a, x)/Γ(a): the power series of P for
/// x < a + 1, a continued fraction (modified Lentz) for Q otherwise.
fn gamma_q(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 1.0;
    }
    let prefactor = (-x + a * x.ln() - ln_gamma(a)).exp();
    if x < a + 1.0 {
        let (mut term, mut sum, mut n) = (1.0 / a, 1.0 / a, a);
        while term > sum * 1e-16 {
            n += 1.0;
            term *= x / n;
            sum += term;
        }
        return 1.0 - sum * prefactor;
    }
    let tiny = 1e-300;
    let mut b = x + 1.0 - a;
    let mut c = 1.0 / tiny;
    let mut d = 1.0 / b;
    let mut h = d;
    for i in 1..10_000 {
        let an = -(i as f64) * (i as f64 - a);
        b += 2.0;
        d = an * d + b;
        if d.abs() < tiny {
            d = tiny;
        }
        c = b + an / c;
        if c.abs() < tiny {
            c = tiny;
        }
        d = 1.0 / d;
        let delta = d * c;
        h *= delta;
        if (delta - 1.0).abs() < 1e-15 {
            break;
        }
    }
    prefactor * h
}

/// The chi-square value exceeded with probability `alpha` at `df` degrees of freedom.
fn chi_square_critical(df: usize, alpha: f64) -> f64 {
    let p_value = |x: f64| gamma_q(df as f64 / 2.0, x / 2.0);
    let (mut lo, mut hi) = (0.0, df as f64 + 20.0 * (df as f64).sqrt() + 50.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if p_value(mid) > alpha {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

#[test]
fn chi_square_critical_values_match_tables() {
    for (df, alpha, table) in [
        (1, 0.01, 6.6349),
        (2, 0.05, 5.9915),
        (10, 0.01, 23.2093),
        (100, 0.01, 135.807),
        (1000, 0.01, 1106.97),
    ] {
        let x = chi_square_critical(df, alpha);
        assert!(
            (x - table).abs() < 1e-4 * table,
            "df {df}, alpha {alpha}: {x} vs {table}"
        );
    }
    assert!((ln_gamma(0.5) - PI.sqrt().ln()).abs() < 1e-12);
    assert!((ln_gamma(10.0) - 362_880f64.ln()).abs() < 1e-12);
}

fn map(width: u32, height: u32, f: impl Fn(u32, u32) -> Vec3, rotation: f32) -> EnvironmentMap {
    EnvironmentMap::from_fn(width, height, f, rotation)
}

/// A gradient sky, a dim ground with a gradient, a small very bright disc (the sun) and a
/// wedge of zero radiance together with its mirror image (so that with offset 0 it has
/// zero probability).
fn sun_sky_map(width: u32, height: u32, rotation: f32) -> EnvironmentMap {
    let sun = EnvironmentMap::direction_of(0.3, 0.3, 0.0);
    map(
        width,
        height,
        |x, y| {
            let (u, v) = (
                (x as f32 + 0.5) / width as f32,
                (y as f32 + 0.5) / height as f32,
            );
            let wedge = (0.6..0.72).contains(&u) || (0.1..0.22).contains(&u);
            if wedge {
                return Vec3::ZERO;
            }
            if EnvironmentMap::direction_of(u, v, 0.0).dot(sun) > 7f32.to_radians().cos() {
                return Vec3::splat(500.0);
            }
            if v < 0.5 {
                Vec3::new(0.5, 0.7, 1.0) * (0.2 + 1.6 * (0.5 - v))
            } else {
                Vec3::splat(0.05 * u)
            }
        },
        rotation,
    )
}

/// World-space spherical bin of `d`: (θ bin, φ bin) with the map's formulas, no rotation.
fn bin_of(d: Vec3, theta_bins: usize, phi_bins: usize) -> usize {
    let uv = EnvironmentMap::uv_of(d, 0.0);
    let r = ((uv.y * theta_bins as f32) as usize).min(theta_bins - 1);
    let c = ((uv.x * phi_bins as f32) as usize) % phi_bins;
    r * phi_bins + c
}

/// ∫ pdf over each world bin by an equal-area sub-grid (cos θ × φ midpoints).
fn integrate_bins(
    dist: &LineDistribution,
    (theta_bins, phi_bins): (usize, usize),
    (sub_theta, sub_phi): (usize, usize),
) -> Vec<f64> {
    let c = row_boundary_cosines(theta_bins as u32);
    let mut integrals = vec![0.0; theta_bins * phi_bins];
    for r in 0..theta_bins {
        for col in 0..phi_bins {
            let solid_angle = (c[r] - c[r + 1]) * TAU / phi_bins as f64;
            let mut sum = 0.0;
            for i in 0..sub_theta {
                let z = c[r] + (i as f64 + 0.5) / sub_theta as f64 * (c[r + 1] - c[r]);
                let v = (z.acos() / PI) as f32;
                for k in 0..sub_phi {
                    let u = (col as f64 + (k as f64 + 0.5) / sub_phi as f64) / phi_bins as f64;
                    sum += dist.pdf(EnvironmentMap::direction_of(u as f32, v, 0.0));
                }
            }
            integrals[r * phi_bins + col] = sum / (sub_theta * sub_phi) as f64 * solid_angle;
        }
    }
    integrals
}

/// Pearson's chi-square of `n` independent samples against the pdf integrated over world
/// bins; cells expecting fewer than 5 are pooled. Returns (statistic, critical value at
/// significance 0.01, degrees of freedom).
fn chi_square(
    dist: &LineDistribution,
    bins: (usize, usize),
    sub: (usize, usize),
    n: usize,
    seed: u64,
) -> (f64, f64, usize) {
    let expected: Vec<f64> = integrate_bins(dist, bins, sub)
        .iter()
        .map(|p| p * n as f64)
        .collect();
    let mut observed = vec![0u64; expected.len()];
    let mut rng = SplitMix64::new(seed);
    for _ in 0..n {
        let (d, pdf) = dist.sample([rng.next_f64(), rng.next_f64()]);
        assert!(pdf > 0.0, "sampled {d} with pdf {pdf}");
        observed[bin_of(d, bins.0, bins.1)] += 1;
    }
    let (mut statistic, mut cells) = (0.0, 0);
    let (mut pooled_expected, mut pooled_observed) = (0.0, 0u64);
    for (i, (&e, &o)) in expected.iter().zip(&observed).enumerate() {
        if e == 0.0 {
            assert_eq!(o, 0, "bin {i} has probability 0 but {o} samples");
        } else if e < 5.0 {
            pooled_expected += e;
            pooled_observed += o;
        } else {
            statistic += (o as f64 - e).powi(2) / e;
            cells += 1;
        }
    }
    if pooled_expected > 0.0 {
        statistic += (pooled_observed as f64 - pooled_expected).powi(2) / pooled_expected;
        cells += 1;
    }
    let df = cells - 1;
    (statistic, chi_square_critical(df, 0.01), df)
}

#[test]
fn samples_follow_the_pdf_chi_square() {
    // Two world bins per map cell in θ and φ, so the distribution inside a cell is
    // tested too (sampling θ instead of cos θ uniformly within a row fails here). Even
    // width, rotated by 30° = 5⅓ texels: world bins straddle map cells at a third, which
    // 6 φ sub-samples per bin integrate exactly. Offset 0 keeps the zero wedge at
    // probability 0; the default offset mixes in uniform.
    let even = sun_sky_map(64, 32, 30.0);
    for offset in [0.0, LineDistribution::default_offset(&even)] {
        let dist = LineDistribution::new(&even, offset);
        let (x, critical, df) = chi_square(&dist, (64, 128), (2, 6), 1_000_000, 1);
        eprintln!("64×32 offset {offset}: chi-square {x:.1} (df {df}), critical {critical:.1}");
        assert!(x < critical, "offset {offset}: {x} ≥ {critical} (df {df})");
    }
    // Odd width: two cells per texel; 40° is 14 of the 126 half-texels (aligned bins).
    let odd = sun_sky_map(63, 31, 40.0);
    let dist = LineDistribution::new(&odd, 0.0);
    let (x, critical, df) = chi_square(&dist, (62, 126), (2, 2), 1_000_000, 2);
    eprintln!("63×31: chi-square {x:.1} (df {df}), critical {critical:.1}");
    assert!(x < critical, "odd width: {x} ≥ {critical} (df {df})");
}

#[test]
fn pdf_integrates_to_one() {
    let dist = LineDistribution::new(&sun_sky_map(64, 32, 30.0), 0.0);
    let total: f64 = integrate_bins(&dist, (32, 64), (4, 12)).iter().sum();
    assert!((total - 1.0).abs() < 1e-6, "∫ pdf = {total}");
    // A grid that does not line up with the map, on a map without the sun (the midpoint
    // rule's error at cell edges is then small).
    let smooth = map(
        48,
        24,
        |x, y| {
            Vec3::new(
                1.0 + (x as f32 * 0.13).sin().abs(),
                1.0 + y as f32 / 24.0,
                1.0,
            )
        },
        17.0,
    );
    let dist = LineDistribution::new(&smooth, 0.3);
    let total: f64 = integrate_bins(&dist, (97, 193), (1, 1)).iter().sum();
    assert!((total - 1.0).abs() < 2e-3, "∫ pdf = {total}");
}

fn random_direction(rng: &mut SplitMix64) -> Vec3 {
    let z = 2.0 * rng.next_f64() - 1.0;
    let phi = TAU * rng.next_f64();
    let s = (1.0 - z * z).sqrt();
    DVec3::new(s * phi.cos(), s * phi.sin(), z).as_vec3()
}

#[test]
fn pdf_is_symmetric_and_matches_what_sample_returns() {
    let mut rng = SplitMix64::new(3);
    for map in [sun_sky_map(64, 32, 30.0), sun_sky_map(63, 31, -75.0)] {
        let dist = LineDistribution::new(&map, 0.01);
        for _ in 0..10_000 {
            let d = random_direction(&mut rng);
            assert_eq!(dist.pdf(d), dist.pdf(-d), "{d}");
            let (s, pdf) = dist.sample([rng.next_f64(), rng.next_f64()]);
            assert!((s.length() - 1.0).abs() < 1e-6);
            assert_eq!(pdf, dist.pdf(s));
            assert_eq!(dist.weight(s), dist.weight(-s));
        }
        for d in [Vec3::Y, Vec3::NEG_Y, Vec3::X, Vec3::NEG_Z] {
            assert_eq!(dist.pdf(d), dist.pdf(-d), "{d}");
        }
    }
}

#[test]
fn constant_map_gives_the_uniform_distribution() {
    let mut rng = SplitMix64::new(4);
    let uniform = 1.0 / (4.0 * PI);
    for (w, h, offset) in [(16, 8, 0.0), (5, 3, 2.0)] {
        let dist = LineDistribution::new(&map(w, h, |_, _| Vec3::splat(0.7), 20.0), offset);
        for _ in 0..2000 {
            let d = random_direction(&mut rng);
            assert!((dist.pdf(d) / uniform - 1.0).abs() < 1e-12, "{w}×{h}: {d}");
            assert!((dist.weight(d) - 1.0).abs() < 1e-12);
        }
    }
    // Black with no offset falls back to uniform rather than dividing by zero.
    let black = LineDistribution::new(&map(8, 4, |_, _| Vec3::ZERO, 0.0), 0.0);
    assert!((black.pdf(Vec3::X) / uniform - 1.0).abs() < 1e-12);
}

/// A 256×128 map: dim sky, black ground, one very bright texel (the sun).
fn tiny_sun_map() -> EnvironmentMap {
    map(
        256,
        128,
        |x, y| match (x, y) {
            (100, 20) => Vec3::splat(1e6),
            (_, y) if y < 64 => Vec3::new(0.1, 0.2, 0.4),
            _ => Vec3::ZERO,
        },
        10.0,
    )
}

#[test]
fn default_offset_bounds_weights_by_two() {
    let m = tiny_sun_map();
    let dist = LineDistribution::new(&m, LineDistribution::default_offset(&m));
    let (mut max_weight, mut min_weight) = (0.0f64, f64::INFINITY);
    let mut sun_directions = 0;
    let n = 200_000;
    let mut rng = SplitMix64::new(5);
    for i in 0..n {
        let d = if i % 2 == 0 {
            random_direction(&mut rng)
        } else {
            let (d, _) = dist.sample([rng.next_f64(), rng.next_f64()]);
            let uv = EnvironmentMap::uv_of(d, m.rotation_degrees);
            let (x, y) = ((uv.x * 256.0) as u32, (uv.y * 128.0) as u32);
            // The sun texel's light spills into its 8 neighbours' cells (bilinear).
            let near = |cx: u32, cy: u32| x.abs_diff(cx) <= 1 && y.abs_diff(cy) <= 1;
            if near(100, 20) || near(228, 107) {
                sun_directions += 1;
            }
            d
        };
        let w = dist.weight(d);
        max_weight = max_weight.max(w);
        min_weight = min_weight.min(w);
    }
    let sun_share = sun_directions as f64 / (n / 2) as f64;
    eprintln!("tiny sun: weights in [{min_weight:.3e}, {max_weight:.6}], sun share {sun_share:.3}");
    assert!(max_weight <= 2.0 + 1e-4, "max weight {max_weight}");
    // The sun (and its mirror) get a good part of the half that is not uniform.
    assert!(sun_share > 0.3, "sun share {sun_share}");
}

#[test]
fn mean_weight_over_samples_is_one() {
    let m = sun_sky_map(64, 32, 30.0);
    let dist = LineDistribution::new(&m, LineDistribution::default_offset(&m));
    let mut rng = SplitMix64::new(6);
    let n = 200_000;
    let mean = (0..n)
        .map(|_| dist.weight(dist.sample([rng.next_f64(), rng.next_f64()]).0))
        .sum::<f64>()
        / n as f64;
    assert!((mean - 1.0).abs() < 0.01, "mean weight {mean}");
}

#[test]
fn sampling_is_monotone_in_each_coordinate() {
    let dist = LineDistribution::new(&sun_sky_map(64, 32, 30.0), 0.0);
    let steps = 4000;
    for fixed in [0.0, 0.37, 0.999] {
        let (mut last_cos, mut last_u) = (f64::INFINITY, -1.0);
        for i in 0..=steps {
            let t = i as f64 / steps as f64;
            let (cos_theta, _) = dist.sample_map([t, fixed]);
            assert!(cos_theta <= last_cos, "cos θ rises at u₀ = {t}");
            last_cos = cos_theta;
            let (_, u) = dist.sample_map([fixed, t]);
            assert!(u >= last_u, "u falls at u₁ = {t}");
            last_u = u;
        }
    }
}
