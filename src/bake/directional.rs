//! Directional light maps (`--directional sh-l1`): per texel the L1 spherical-harmonic
//! projection of the radiance arriving at it, so an engine can light a normal-mapped
//! surface for any normal of the upper hemisphere, not only the geometric one.
//!
//! What a texel holds, per colour channel, with world-space directions ω towards the light
//! and real SH (Y00 = 1/(2√π), Y1 = √(3/(4π)) · (x, y, z) of ω):
//!
//!   c0 = ∫ L(ω) Y00 dω,   c1 = ∫ L(ω) Y1 (ωx, ωy, ωz) dω,
//!
//! over the hemisphere above the surface (nothing arrives from below). The irradiance map
//! beside it holds E/π = (1/π) ∫ L(ω) cos θ dω at the geometric normal.
//!
//! How the bake gets them from the samples it already takes (`glsl/resolve.comp`,
//! `glsl/direct.comp`):
//! - **Bundles.** One direction's fragments of a texel all lie on one line direction and
//!   gathered from the side the surface faces, so their radiance sum arrived from one ω.
//!   Lines cross a texel in proportion to |cos θ|, which is why the irradiance map's plain
//!   mean is cosine-weighted; the directional sums divide each direction's sum by |cos θ| and
//!   multiply by π, and the same fragment count as the irradiance map's divides them at the
//!   end. For L = 1 from everywhere above: c0 = 2π·Y00, c1 = π·Y1·n, exactly as the integrals
//!   give. Lines within 0.06° of the surface (fewer than one in 10⁶) are left out, since 1/cos
//!   would let a handful of them dominate a texel.
//! - **Light samples.** A sample's contribution L dω is its illuminance at normal incidence
//!   (`E cos θ` is what the irradiance map adds), added along the direction to the sample.
//! - **Finishing.** Each coefficient goes through the irradiance map's own finishing
//!   ([`post::finish`]): the same neighbour prior for sparse texels, hole filling and gutter
//!   dilation, with the same counts.
//!
//! The engine-side reconstruction (README, *Directional light maps*;
//! `glsl/include/lightmap_sh.glsl`): irradiance at a normal n is the cosine lobe's
//! convolution, E(n)/π = Y00·c0 + (2/3)·Y1·(c1 · n), clamped at 0 where the L1 band's
//! ringing would go negative (normals facing away from nearly all of the light).
//!
//! The self-estimated error covers the irradiance maps only.

use super::post::{self, TexelResults};
use crate::io::Image;

/// The basis functions, in the order of the GPU sums and of the file's layers: Y00, then Y1
/// along world x, y, z.
pub const BASIS: [&str; 4] = ["L0", "L1x", "L1y", "L1z"];

/// One light map's directional coefficients.
pub struct DirectionalMap {
    /// Per basis function ([`BASIS`]): RGB = the coefficient, A = 1 on covered texels (0 on
    /// gutters, which hold dilated values), as in the irradiance map.
    pub coefficients: [Image; 4],
}

/// The bundles' sums of one light map's directional coefficients.
#[derive(Clone, Copy)]
pub struct BundleSums<'a> {
    /// Per basis function (rgb).
    pub basis: [&'a [[f64; 4]]; 4],
    /// The irradiance map's sums, whose counts divide them.
    pub irradiance: &'a [[f64; 4]],
}

/// The sums of one light map's directional coefficients, per basis function.
#[derive(Clone, Copy)]
pub struct DirectionalSums<'a> {
    pub bundles: Option<BundleSums<'a>>,
    /// The direct pass's finished coefficients per basis (rgb).
    pub direct: Option<[&'a [[f32; 4]]; 4]>,
}

/// Finishes one `width × height` map's coefficients from `sums` over its `covered` texels.
pub fn finish(width: u32, height: u32, sums: DirectionalSums, covered: &[bool]) -> DirectionalMap {
    let coefficients = std::array::from_fn(|k| {
        let with_counts: Option<Vec<[f64; 4]>> = sums.bundles.map(|b| {
            b.basis[k]
                .iter()
                .zip(b.irradiance)
                .map(|(s, i)| [s[0], s[1], s[2], i[3]])
                .collect()
        });
        let results = TexelResults {
            bundles: with_counts.as_deref(),
            direct: sums.direct.map(|d| d[k]),
        };
        post::finish(width, height, results, covered).image
    });
    DirectionalMap { coefficients }
}

/// E/π at unit normal `n` from one texel's coefficients (rgb per basis, [`BASIS`] order):
/// the reconstruction an engine runs (`glsl/include/lightmap_sh.glsl`), clamped at 0.
pub fn irradiance_over_pi(coefficients: [[f32; 3]; 4], n: [f32; 3]) -> [f32; 3] {
    const Y00: f32 = 0.282_094_8;
    const Y1: f32 = 0.488_602_5;
    std::array::from_fn(|c| {
        let band1 =
            coefficients[1][c] * n[0] + coefficients[2][c] * n[1] + coefficients[3][c] * n[2];
        (Y00 * coefficients[0][c] + (2.0 / 3.0) * Y1 * band1).max(0.0)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The reconstruction of uniform radiance 1 from above a surface facing +y gives E/π = 1
    /// at its normal (the L1 band is exact there), and a normal along the surface half.
    #[test]
    fn uniform_radiance_from_above_reconstructs_its_irradiance() {
        let pi = std::f32::consts::PI;
        let y00 = 0.282_094_8;
        let y1 = 0.488_602_5;
        let c = [[2.0 * pi * y00; 3], [0.0; 3], [pi * y1; 3], [0.0; 3]];
        let up = irradiance_over_pi(c, [0.0, 1.0, 0.0]);
        let side = irradiance_over_pi(c, [1.0, 0.0, 0.0]);
        let down = irradiance_over_pi(c, [0.0, -1.0, 0.0]);
        for k in 0..3 {
            assert!((up[k] - 1.0).abs() < 1e-5, "{up:?}");
            assert!((side[k] - 0.5).abs() < 1e-5, "{side:?}");
            assert!(down[k].abs() < 1e-5, "{down:?}");
        }
    }
}
