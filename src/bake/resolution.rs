//! The bundle resolution of a bake that asks for none: pixels sized by the scene's light
//! maps, not a fixed count.
//!
//! A texel gets about (texel / pixel)² lines per direction. With fewer than one, texels go
//! without a fragment in some directions and each direction says less about them; with many
//! more, the extra lines of a direction share its orientation, so they add little to what one
//! direction tells a texel, while a direction's cost grows with its pixel count. Between the
//! two, the time to a given error is lowest where the scene window's pixels are about half
//! the area-median texel (four lines a texel): on the Cornell box, sweeping 128², 256² and
//! 512² (`README.md`, *Choosing the bundle resolution*), that is the 256² this rule picks.
//! Focus windows ([`super::windows`]) then serve the light maps much finer than the median.
//!
//! The rule depends on the scene alone, not on a timing probe of the device, so that a bake
//! repeats bit for bit on any machine and in CI; `--bundle-res` overrides it.

use super::windows;
use crate::scene::Scene;

/// Scene-window pixels per area-median texel the rule aims at.
pub const PIXEL_TEXELS: f32 = 0.5;

/// Range of the chosen resolution: below 64² a direction costs about as much as at 64²
/// (fixed per-pass work), and past 1024² it costs 4× per doubling for what focus windows
/// do better.
pub const MIN_RESOLUTION: u32 = 64;
pub const MAX_RESOLUTION: u32 = 1024;

/// Without light-mapped surfaces to size pixels by.
pub const FALLBACK_RESOLUTION: u32 = 256;

/// A chosen bundle resolution and the reason, as the bake prints it.
#[derive(Clone, Debug, PartialEq)]
pub struct ResolutionChoice {
    pub resolution: u32,
    pub why: String,
}

/// The bundle resolution for `scene`: the power of two nearest (in octaves) to the one
/// whose scene-window pixels are [`PIXEL_TEXELS`] of the area-median texel, within
/// [`MIN_RESOLUTION`]..=[`MAX_RESOLUTION`].
pub fn choose(scene: &Scene) -> ResolutionChoice {
    let radius = scene.bounds.radius();
    let Some(texel) = windows::area_median_texel(scene).filter(|t| *t > 0.0 && t.is_finite())
    else {
        return ResolutionChoice {
            resolution: FALLBACK_RESOLUTION,
            why: "no light-mapped surface to size the pixels by".into(),
        };
    };
    let (wanted, resolution) = resolution_for(radius, texel);
    ResolutionChoice {
        resolution,
        why: format!(
            "scene-window pixels of about {PIXEL_TEXELS} area-median texel ({texel:.3e} units) want {wanted:.0}²; the nearest power of two in {MIN_RESOLUTION}..={MAX_RESOLUTION}"
        ),
    }
}

/// The resolution whose pixels over a window of `radius` are [`PIXEL_TEXELS`] of `texel`,
/// and the power of two nearest it (in octaves) within the range.
fn resolution_for(radius: f32, texel: f32) -> (f64, u32) {
    let wanted = f64::from(2.0 * radius) / f64::from(PIXEL_TEXELS * texel);
    let octave = wanted.max(1.0).log2().round().clamp(
        f64::from(MIN_RESOLUTION.ilog2()),
        f64::from(MAX_RESOLUTION.ilog2()),
    );
    (wanted, 1u32 << octave as u32)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::library;
    use crate::scene::{load, LoadOptions};

    fn load_builder(builder: &crate::scene::builder::SceneBuilder, name: &str) -> Scene {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(format!("{name}.gltf"));
        builder.write_gltf(&path).unwrap();
        load(&path, &LoadOptions::default()).unwrap()
    }

    /// The Cornell box: texels of 0.556 m / 78 over a 0.48 m radius want 2·0.48/(0.5·0.0071)
    /// ≈ 270, whose nearest power of two is 256.
    #[test]
    fn the_cornell_box_gets_256() {
        let choice = choose(&load_builder(&library::cornell_box(), "cornell"));
        assert_eq!(choice.resolution, 256, "{}", choice.why);
    }

    /// Finer light maps want finer pixels: one octave per halving of the texel, rounded
    /// in octaves (2^8.4 → 256, 2^8.6 → 512), within the range.
    #[test]
    fn the_resolution_follows_the_texel_size() {
        let at = |res: u32| choose(&load_builder(&library::occluder(res), "occluder")).resolution;
        let (coarse, fine) = (at(32), at(64));
        assert_eq!(fine, 2 * coarse, "32² maps: {coarse}, 64² maps: {fine}");
        let texel_for = |octaves: f32| 2.0 / (PIXEL_TEXELS * octaves.exp2());
        assert_eq!(resolution_for(1.0, texel_for(8.4)).1, 256);
        assert_eq!(resolution_for(1.0, texel_for(8.6)).1, 512);
        assert_eq!(resolution_for(1.0, texel_for(20.0)).1, MAX_RESOLUTION);
        assert_eq!(resolution_for(1.0, texel_for(2.0)).1, MIN_RESOLUTION);
    }
}
