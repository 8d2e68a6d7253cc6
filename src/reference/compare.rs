//! How far a baked map is from a reference: relative RMSE over the covered texels, next to
//! the reference's own noise on the same scale (from its per-texel standard errors).

use anyhow::{bail, ensure, Result};

use super::ReferenceMap;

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
