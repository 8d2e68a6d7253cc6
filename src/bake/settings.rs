//! What a bake is asked to do: [`BakeSettings`], the one place its defaults are written (the
//! command line takes them from here), and their check against the device before any work.

use anyhow::{bail, Result};

use super::plan::MAX_LOOKUP_DETAIL;
use super::resolve::ResolveScope;
use super::sampling::Sampler;
use super::shard::Shard;
use crate::gpu::surface;
use crate::vk::Context;

/// Bake parameters (the command line's, with its defaults).
#[derive(Clone, Debug)]
pub struct BakeSettings {
    /// Bundle directions in all, burn-in included. Typical 256–10 000.
    pub directions: u32,
    /// Bundle resolution R (pixels per side). Pixel size is 2r/R for a scene of bounding
    /// radius r; texels much smaller than a pixel get few fragments per direction. The
    /// command line, when not given one, takes [`super::resolution::choose`]'s.
    pub bundle_res: u32,
    pub seed: u64,
    /// How bundle orientations are drawn (stratified by default).
    pub sampler: Sampler,
    /// W: lookups average over about the last W directions. 1 propagates fastest but is
    /// noisy; larger is smoother but each bounce needs ≈ W directions to arrive.
    pub lookup_window: f32,
    /// Lookup cells per texel side (1–4): the per-texel state lives on a grid this much
    /// finer than the light maps, over the same charts ([`super::detail`]), so the light a
    /// texel sends on follows its parts. `None`: 2 where most texels lie on chart borders
    /// ([`super::plan::CELLS_FROM_BORDER_SHARE`]), else 1.
    /// [`super::plan::LOOKUP_CELL_BUDGET`] may lower it for a huge atlas. Traced texels
    /// ([`BakeSettings::trace_texels`]) are cells.
    pub lookup_detail: Option<u32>,
    /// Override the burn-in (directions run before output accumulation starts).
    pub burn_in: Option<u32>,
    /// Initial node capacity of the list buffer (fragments per tile); grows on overflow.
    pub initial_node_capacity: Option<u64>,
    /// Ceiling on the node capacity; past it a direction is tiled. Defaults to what the
    /// device allows (maxStorageBufferRange / 16 bytes).
    pub max_node_capacity: Option<u64>,
    /// Order short lines in registers (`glsl/lines.comp`); off, every line takes the general
    /// long-line pass, which gives the same light maps, slower (for tests).
    pub register_lines: bool,
    /// After the direction loop, measure the lookups' resolution bias (which the replicates
    /// cannot see) by the probe of [`super::lookup_bias`], and count it in the self-estimate.
    pub probe_lookup_bias: bool,
    /// Light emissive surfaces by light sampling (the direct pass) instead of by bundles.
    pub direct_light: bool,
    /// Points sampled on the emitters by the direct pass.
    pub light_samples: u32,
    /// Shadow-map resolution per cube face; by default tied to the light maps' texel size.
    pub shadow_res: Option<u32>,
    pub shadow_bias: ShadowBias,
    /// Draw bundle directions by the environment map (paper eq. 2) when there is one.
    pub env_importance: bool,
    /// The offset Lo of p(ω) ∝ Le(ω) + Le(−ω) + 2 Lo; default: the map's mean luminance.
    pub env_offset: Option<f32>,
    /// Give instances whose texels are much finer than the scene window's pixels focus
    /// windows of their own (see [`super::windows`]).
    pub focus_windows: bool,
    /// Highest tessellation level. The default, 64, is the most any Vulkan device allows;
    /// [`BakeSettings::for_device`] (which `bake` applies) lowers it to the device's limit.
    pub tessellation_cap: u32,
    /// Stop once the self-estimated relative RMSE of the bundles' part is below this.
    pub target_error: Option<f64>,
    /// Stop the direction loop once the bake has run this many seconds.
    pub time_budget: Option<f64>,
    /// Texels whose accumulated per-direction samples are also read back each direction and
    /// summed in f64 on the host ([`super::BakeStats::traced`]): a check of the GPU's
    /// accumulation that costs one small copy per direction.
    pub trace_texels: Vec<u32>,
    /// Which texels the resolve visits each direction; `None` (the default) chooses by
    /// [`ResolveScope::for_bake`]. The results are the same bit for bit either way; tests and
    /// benchmarks pin it to compare.
    pub resolve_scope: Option<ResolveScope>,
    /// Directional light maps beside the irradiance maps (`--directional`).
    pub directional: Directional,
    /// Whether the finished light maps are denoised (`--denoise`).
    pub denoise: Denoise,
    /// Which part of the direction sequence this bake runs (`--shard i/N`): its own range of
    /// `directions`, with its own burn-in ([`super::shard`]). [`Shard::WHOLE`] by default.
    pub shard: Shard,
}

/// Whether and how the finished light maps are denoised ([`crate::denoise`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Denoise {
    /// The raw estimate.
    #[default]
    Off,
    /// Open Image Denoise's light-map filter, chart by chart (the `oidn` cargo feature).
    Oidn,
}

/// What a bake writes beside each irradiance map (E/π).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Directional {
    /// Irradiance maps only.
    #[default]
    Off,
    /// Per texel the L1 spherical-harmonic projection of incident radiance, RGB × 4
    /// coefficients (`super::directional`).
    ShL1,
}

impl Default for BakeSettings {
    fn default() -> Self {
        Self {
            directions: 1024,
            bundle_res: 1024,
            seed: 1,
            sampler: Sampler::Stratified,
            lookup_window: 8.0,
            lookup_detail: None,
            burn_in: None,
            initial_node_capacity: None,
            max_node_capacity: None,
            register_lines: true,
            probe_lookup_bias: true,
            direct_light: true,
            light_samples: 256,
            shadow_res: None,
            shadow_bias: ShadowBias::default(),
            env_importance: true,
            env_offset: None,
            focus_windows: true,
            tessellation_cap: 64,
            target_error: None,
            time_budget: None,
            trace_texels: Vec::new(),
            resolve_scope: None,
            directional: Directional::Off,
            denoise: Denoise::Off,
            shard: Shard::WHOLE,
        }
    }
}

impl BakeSettings {
    /// These settings with the tessellation cap lowered to what `ctx` supports (the one
    /// place the device's limit is applied; see [`surface::level_cap`]).
    pub fn for_device(&self, ctx: &Context) -> Self {
        Self {
            tessellation_cap: self.tessellation_cap.clamp(1, surface::level_cap(ctx)),
            ..self.clone()
        }
    }

    /// Checks the settings against the device before any work; errors name the
    /// command-line option.
    pub fn validate(&self, ctx: &Context) -> Result<()> {
        if self.directions == 0 {
            bail!("--directions must be at least 1");
        }
        self.shard.check(self.directions)?;
        if let Some(n) = self
            .lookup_detail
            .filter(|n| !(1..=MAX_LOOKUP_DETAIL).contains(n))
        {
            bail!("--lookup-detail must be 1 to {MAX_LOOKUP_DETAIL} cells per texel side, got {n}");
        }
        if self.bundle_res < 16 {
            bail!("--bundle-res must be at least 16, got {}", self.bundle_res);
        }
        let max_res = ctx
            .info
            .max_viewport_size
            .min(ctx.info.max_framebuffer_size);
        if self.bundle_res > max_res {
            bail!(
                "--bundle-res {} exceeds this device's largest viewport ({max_res})",
                self.bundle_res
            );
        }
        if let Some(r) = self.shadow_res {
            if !(16..=max_res).contains(&r) {
                bail!("--shadow-res must be in 16..={max_res}, got {r}");
            }
        }
        self.validate_numbers()
    }

    /// The checks that need no device.
    fn validate_numbers(&self) -> Result<()> {
        if let Some(offset) = self.env_offset {
            if !(offset.is_finite() && offset >= 0.0) {
                bail!("--env-offset must be finite and non-negative, got {offset}");
            }
        }
        if let Some(e) = self.target_error {
            if !(e > 0.0 && e.is_finite()) {
                bail!("--target-error must be a positive fraction (e.g. 0.02 for 2 %), got {e}");
            }
        }
        if let Some(t) = self.time_budget {
            if !(t > 0.0 && t.is_finite()) {
                bail!("--time-budget must be a positive number of seconds, got {t}");
            }
        }
        if self.light_samples == 0 {
            bail!("--light-samples must be at least 1");
        }
        if !(self.lookup_window >= 1.0 && self.lookup_window.is_finite()) {
            bail!(
                "--lookup-window must be at least 1, got {}",
                self.lookup_window
            );
        }
        Ok(())
    }
}

/// Shadow-test margins, in shadow-map pixels and light-map texels (see direct.comp).
#[derive(Clone, Copy, Debug)]
pub struct ShadowBias {
    /// Added to the distance the map stores, in map pixels.
    pub constant_pixels: f32,
    /// Added per unit of the receiver's slope towards the light (tan θ, at most
    /// `MAX_SLOPE` in direct.comp), in map pixels.
    pub slope_pixels: f32,
    /// How far the lookup point moves from the texel towards each light, in texels.
    pub light_offset_texels: f32,
}

impl Default for ShadowBias {
    fn default() -> Self {
        Self {
            constant_pixels: 0.25,
            slope_pixels: 0.0,
            light_offset_texels: 0.5,
        }
    }
}
