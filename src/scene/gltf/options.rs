//! What the loader is told from outside the file (the command line): [`LoadOptions`] and
//! the types of its fields. Apart from `load.rs`, so that the loader's parts (`extras`,
//! `walk`, `uv`) can read the options without depending on the loader that calls them.

use glam::Vec3;

/// Largest light-map side we accept; beyond this a single map would not fit GPU limits.
pub const MAX_LIGHTMAP_RES: u32 = 8192;

/// Options that come from the command line rather than the file.
#[derive(Clone, Debug)]
pub struct LoadOptions {
    /// Light-map resolution for nodes whose extras don't set `lightmap_res`; for generated
    /// UVs without `texel_size`, the budget: about this many texels squared per map.
    pub default_lightmap_res: u32,
    /// World size of a texel in generated light maps, metres (`None`: from the budget
    /// above). Typical 0.01 to 0.1 for rooms; maps whose nodes set `lightmap_res` keep that
    /// resolution and take the finest texel that fits instead.
    pub texel_size: Option<f32>,
    /// Which light-map UVs are kept and which generated.
    pub uv: UvMode,
    /// Replaces the file's `extras.bundlebake.environment` (`--environment`).
    pub environment: Option<EnvironmentOverride>,
    /// How `KHR_lights_punctual` intensities are read (`--light-units`).
    pub light_units: LightUnits,
}

impl Default for LoadOptions {
    fn default() -> Self {
        Self {
            default_lightmap_res: 256,
            texel_size: None,
            uv: UvMode::Auto,
            environment: None,
            light_units: LightUnits::Gltf,
        }
    }
}

/// An environment given on the command line instead of in the file's extras.
#[derive(Clone, Debug, PartialEq)]
pub enum EnvironmentOverride {
    /// Constant radiance from every direction.
    Constant(Vec3),
    /// An equirectangular `.exr`/`.hdr` map (path as given, relative to the working
    /// directory), scaled by `intensity` and turned by `rotation` degrees about +Y.
    Map {
        path: std::path::PathBuf,
        intensity: f32,
        rotation: f32,
    },
}

/// Units of `KHR_lights_punctual` intensities.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum LightUnits {
    /// As the glTF spec says: candela (point, spot) and lux (directional), against emissive
    /// radiance in nits.
    #[default]
    Gltf,
    /// Undo the Blender exporter's watt-to-lumen factor so lights keep their balance with
    /// emissive surfaces as in Blender: every intensity is divided by
    /// [`BLENDER_WATTS_TO_LUMENS`].
    ///
    /// The exporter (glTF-Blender-IO, `blender/exp/gltf2_blender_gather_lights.py`,
    /// `__gather_intensity`, default "Standard" lighting mode) writes a point or spot light
    /// of P W as P / (4π) × 683 cd and a sun of S W/m² as S × 683 lx
    /// (`PBR_WATTS_TO_LUMENS = 683` in `blender/com/gltf2_blender_conversion.py`), while
    /// emission strength is written unchanged. Dividing by 683 alone gives P / (4π) W/sr
    /// and S W/m²: the 1/(4π) is the power-to-intensity step of an isotropic point, which
    /// the bake needs (it reads intensity per steradian), so it is kept. Files exported in
    /// the "Unitless" or "Raw" modes have no factor of 683 and must not use this.
    Blender,
}

/// The Blender exporter's luminous efficacy, lm/W (`PBR_WATTS_TO_LUMENS`).
pub const BLENDER_WATTS_TO_LUMENS: f32 = 683.0;

/// What `asset.generator` of files written by Blender's glTF exporter starts with.
pub const BLENDER_GENERATOR: &str = "Khronos glTF Blender I/O";

impl LightUnits {
    /// What the intensity of each light was divided by.
    pub fn divisor(self) -> f32 {
        match self {
            Self::Gltf => 1.0,
            Self::Blender => BLENDER_WATTS_TO_LUMENS,
        }
    }

    /// A phrase for the plan: which units the punctual intensities are in.
    pub fn describe(self) -> &'static str {
        match self {
            Self::Gltf => "glTF units (point/spot cd, directional lx)",
            Self::Blender => "Blender units (glTF intensity / 683: point/spot W/sr, sun W/m²)",
        }
    }
}

/// What to do with authored light-map UVs (`--uv`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum UvMode {
    /// Keep valid `TEXCOORD_1`; generate where it is missing, and (with a warning) where it
    /// is unusable.
    #[default]
    Auto,
    /// Keep `TEXCOORD_1` as authored; missing or unusable UVs are an error.
    Keep,
    /// Generate light-map UVs for every mesh.
    Regenerate,
}
