//! Importance sampling of bundle line orientations from the environment map (the seed
//! paper's eq. 2).
//!
//! A bundle along ω carries lines in both orientations ±ω, so the direction density is
//! symmetric: p(ω) ∝ Le(ω) + Le(−ω) + 2·Lo, with Le the luminance of the environment and
//! Lo ≥ 0 an offset that keeps directions the map does not predict (indirect light,
//! occluded sky) sampled. p is normalised over the full sphere and p(ω) = p(−ω).
//!
//! Tabulation. p is piecewise constant per unit solid angle on the map's latitude-longitude
//! grid: rows are θ bands, columns φ sectors (in map space; the map rotation is applied to
//! sampled directions and undone for lookups). Row mass = Σ density × cell solid angle (the
//! exact 2π(cos θ_j − cos θ_{j+1})/columns, i.e. the sin θ Jacobian integrated over the
//! cell); a marginal CDF over rows and a conditional CDF over each row's columns, all in
//! f64, give a monotone inverse-CDF map from the unit square: u₀ picks the row and cos θ
//! within it (equal-area inside the cell), u₁ the column and φ. Stratified or
//! low-discrepancy points therefore stay stratified in solid angle. Memory: 8 bytes per
//! cell (67 MB for a 4096×2048 map).
//!
//! Symmetry. ω ↦ −ω maps cell (row j, column i) to (rows−1−j, i + columns/2). For an odd
//! map width that is half a texel off the grid, so the grid then has two columns per texel;
//! every cell then has a mirror cell with the same solid angle, and Le(−ω) is the texel
//! value at the mirror cell's centre. [`LineDistribution::pdf`] evaluates the canonical one
//! of ±d, so pdf(d) == pdf(−d) holds bit for bit.
//!
//! Use. Feed [`LineDistribution::sample`] the points of a low-discrepancy set shifted
//! toroidally per seed (Cranley–Patterson), e.g. (Halton₂(i) + s₀, Halton₃(i) + s₁) mod 1,
//! and not the uniform sampler's random whole-set rotation, which would move the
//! distribution off the map. Each sampled ω is one bundle (lines ±ω); scaling what that
//! direction contributes by [`LineDistribution::weight`] makes it count like a uniformly
//! drawn direction.

use std::f64::consts::{PI, TAU};

use glam::{DVec3, Vec3};

use crate::scene::environment::{row_boundary_cosines, EnvironmentMap};

/// Rec. 709 luminance of linear RGB.
fn luminance(c: Vec3) -> f64 {
    0.2126 * c.x as f64 + 0.7152 * c.y as f64 + 0.0722 * c.z as f64
}

/// Per texel, the mean luminance of the bilinear lookup over the texel's cell: the lookup
/// interpolates between texel centres, so a bright texel's light spills half a texel into
/// its neighbours' cells. Weighting cells by the texel value alone would sample that spill
/// with the neighbours' (dim) density, a rare, heavy-tailed contribution that makes
/// low-count bakes read low. Integrating the bilinear function over the cell gives the
/// weights 9/16 (the texel), 3/32 (each edge neighbour) and 1/64 (each corner), wrapping in
/// u and clamping in v like the lookup.
fn filtered_luminance(map: &EnvironmentMap) -> Vec<f64> {
    let (w, h) = (map.width as i64, map.height as i64);
    let raw: Vec<f64> = map.texels.iter().copied().map(luminance).collect();
    let at = |x: i64, y: i64| raw[(y.clamp(0, h - 1) * w + x.rem_euclid(w)) as usize];
    let mut out = Vec::with_capacity(raw.len());
    for y in 0..h {
        for x in 0..w {
            let edges = at(x - 1, y) + at(x + 1, y) + at(x, y - 1) + at(x, y + 1);
            let corners = at(x - 1, y - 1) + at(x + 1, y - 1) + at(x - 1, y + 1) + at(x + 1, y + 1);
            out.push(at(x, y) * (9.0 / 16.0) + edges * (3.0 / 32.0) + corners * (1.0 / 64.0));
        }
    }
    out
}

/// The largest f64 below 1, so that u = 1 stays inside the last CDF interval.
const ONE_MINUS_EPSILON: f64 = 1.0 - f64::EPSILON / 2.0;

/// Symmetric tabulated density of bundle line orientations over the sphere.
#[derive(Clone, Debug)]
pub struct LineDistribution {
    rows: usize,
    columns: usize,
    /// sin and cos of the map rotation about +Y.
    rotation: (f64, f64),
    /// Row boundary cosines, `rows + 1` of them, from +1 (zenith) down to −1.
    row_cos: Vec<f64>,
    /// Marginal CDF over rows, `rows + 1` entries from 0 to 1.
    marginal: Vec<f64>,
    /// Per row, the conditional CDF over its columns (`columns + 1` entries, 0 to 1).
    conditional: Vec<f64>,
}

impl LineDistribution {
    /// The density Le(ω) + Le(−ω) + 2·`offset` over `map`'s grid (see the module header).
    /// A map that is black everywhere with `offset` 0 gives the uniform distribution.
    ///
    /// Panics if `offset` is negative or not finite (validate user input before).
    pub fn new(map: &EnvironmentMap, offset: f32) -> Self {
        assert!(
            offset >= 0.0 && offset.is_finite(),
            "line distribution offset must be finite and non-negative, got {offset}"
        );
        let (w, rows) = (map.width as usize, map.height as usize);
        // Cells per texel in u: one, or two for an odd width so that mirror cells exist.
        let split = if w % 2 == 0 { 1 } else { 2 };
        let columns = w * split;
        let texel_luminance = filtered_luminance(map);
        let le = |row: usize, column: usize| texel_luminance[row * w + column / split];
        let row_cos = row_boundary_cosines(map.height);

        let mut density = vec![0.0f64; rows * columns];
        for (row, cells) in density.chunks_exact_mut(columns).enumerate() {
            for (column, cell) in cells.iter_mut().enumerate() {
                let mirror = le(rows - 1 - row, (column + columns / 2) % columns);
                *cell = le(row, column) + mirror + 2.0 * offset as f64;
            }
        }
        let row_solid_angle = |row: usize| (row_cos[row] - row_cos[row + 1]) * TAU;
        let total: f64 = density
            .chunks_exact(columns)
            .enumerate()
            .map(|(row, cells)| cells.iter().sum::<f64>() * row_solid_angle(row))
            .sum();
        if !(total > 0.0 && total.is_finite()) {
            density.fill(1.0);
        }

        let mut row_mass = Vec::with_capacity(rows);
        let mut conditional = Vec::with_capacity(rows * (columns + 1));
        for (row, cells) in density.chunks_exact(columns).enumerate() {
            let sum: f64 = cells.iter().sum();
            row_mass.push(sum * row_solid_angle(row));
            push_cdf(&mut conditional, cells, sum);
        }
        let mut marginal = Vec::with_capacity(rows + 1);
        let mass: f64 = row_mass.iter().sum();
        push_cdf(&mut marginal, &row_mass, mass);

        let (sin, cos) = (map.rotation_degrees as f64).to_radians().sin_cos();
        Self {
            rows,
            columns,
            rotation: (sin, cos),
            row_cos,
            marginal,
            conditional,
        }
    }

    /// The automatic offset Lo: the map's mean luminance over the sphere, L̄.
    ///
    /// Why: the normaliser is then Z = ∫(Le(ω) + Le(−ω)) dω + 8π·Lo = 8πL̄ + 8πL̄, so half of
    /// the probability mass is the uniform part 2Lo/Z = 1/(8π) — a defensive mixture
    /// (Hesterberg 1995) of uniform and environment-proportional sampling. Every weight
    /// (1/(4π))/p is then at most 2: light the map does not predict (indirect bounce light,
    /// sky hidden behind geometry) is sampled with at most twice the variance of uniform
    /// directions, while bright features (the sun) still receive up to half of all
    /// directions.
    pub fn default_offset(map: &EnvironmentMap) -> f32 {
        luminance(map.mean_radiance()) as f32
    }

    /// The world direction for the point `u` of the unit square, and its pdf per unit solid
    /// angle. Monotone in each coordinate (see the module header), so feed it stratified or
    /// low-discrepancy points directly.
    pub fn sample(&self, u: [f64; 2]) -> (Vec3, f64) {
        let (cos_theta, u_map) = self.sample_map(u);
        let sin_theta = (1.0 - cos_theta * cos_theta).max(0.0).sqrt();
        let phi = (u_map - 0.5) * TAU;
        let m = DVec3::new(sin_theta * phi.sin(), cos_theta, -sin_theta * phi.cos());
        let (s, c) = self.rotation;
        let d = DVec3::new(c * m.x + s * m.z, m.y, -s * m.x + c * m.z).as_vec3();
        (d, self.pdf(d))
    }

    /// (cos θ, u) in map space for the point `u`: the monotone inverse-CDF map.
    fn sample_map(&self, u: [f64; 2]) -> (f64, f64) {
        let u0 = u[0].clamp(0.0, ONE_MINUS_EPSILON);
        let u1 = u[1].clamp(0.0, ONE_MINUS_EPSILON);
        let (row, t) = invert_cdf(&self.marginal, u0);
        let cos_theta = self.row_cos[row] + t * (self.row_cos[row + 1] - self.row_cos[row]);
        let (column, s) = invert_cdf(self.row_cdf(row), u1);
        (cos_theta, (column as f64 + s) / self.columns as f64)
    }

    fn row_cdf(&self, row: usize) -> &[f64] {
        let n = self.columns + 1;
        &self.conditional[row * n..(row + 1) * n]
    }

    /// Probability density per unit solid angle of world direction `d` (any length > 0).
    pub fn pdf(&self, d: Vec3) -> f64 {
        let d = d.as_dvec3().normalize();
        // The canonical one of ±d, so that pdf(d) and pdf(−d) read the same cell.
        let flip = d.y < 0.0 || (d.y == 0.0 && (d.x < 0.0 || (d.x == 0.0 && d.z < 0.0)));
        let d = if flip { -d } else { d };
        let (s, c) = self.rotation;
        let m = DVec3::new(c * d.x - s * d.z, d.y, s * d.x + c * d.z);
        let v = m.y.clamp(-1.0, 1.0).acos() / PI;
        let u = 0.5 + m.x.atan2(-m.z) / TAU;
        let row = ((v * self.rows as f64) as usize).min(self.rows - 1);
        let column = ((u * self.columns as f64) as usize) % self.columns;
        let cdf = self.row_cdf(row);
        let mass = (self.marginal[row + 1] - self.marginal[row]) * (cdf[column + 1] - cdf[column]);
        let solid_angle = (self.row_cos[row] - self.row_cos[row + 1]) * TAU / self.columns as f64;
        mass / solid_angle
    }

    /// (1/(4π)) / pdf(d): the factor that makes an importance-sampled direction count like a
    /// uniformly drawn one (its mean over the distribution is 1). Infinite where pdf is 0,
    /// which sampled directions never are.
    pub fn weight(&self, d: Vec3) -> f64 {
        1.0 / (4.0 * PI * self.pdf(d))
    }
}

/// Appends the CDF of `values` (with sum `sum`): `values.len() + 1` entries from 0 to exactly
/// 1. All-zero values get a uniform CDF (such a row is never chosen).
fn push_cdf(out: &mut Vec<f64>, values: &[f64], sum: f64) {
    out.push(0.0);
    if sum > 0.0 {
        let mut prefix = 0.0;
        for &v in &values[..values.len() - 1] {
            prefix += v;
            out.push((prefix / sum).min(1.0));
        }
    } else {
        let n = values.len();
        out.extend((1..n).map(|i| i as f64 / n as f64));
    }
    out.push(1.0);
}

/// For u ∈ [0, 1): the interval i with cdf[i] ≤ u < cdf[i + 1] (never an empty one) and the
/// position t ∈ [0, 1) of u inside it.
fn invert_cdf(cdf: &[f64], u: f64) -> (usize, f64) {
    let i = cdf[1..].partition_point(|&c| c <= u).min(cdf.len() - 2);
    let width = cdf[i + 1] - cdf[i];
    let t = if width > 0.0 {
        ((u - cdf[i]) / width).clamp(0.0, ONE_MINUS_EPSILON)
    } else {
        0.0
    };
    (i, t)
}

#[cfg(test)]
mod tests;
