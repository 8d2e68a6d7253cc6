//! Environment maps: radiance arriving from infinitely far away, as a latitude-longitude
//! (equirectangular) image.
//!
//! # Direction convention
//!
//! The GPU lookup copies this exactly, so it is spelled out as code. World +Y is up. A
//! world direction `d` is first turned into map space by rotating it by −`rotation_degrees`
//! about +Y (so a map rotated by +90° moves its content +90° about +Y, counter-clockwise
//! seen from above):
//!
//! ```text
//! r = radians(rotation_degrees)
//! m = (cos r · d.x − sin r · d.z,  d.y,  sin r · d.x + cos r · d.z)
//! u = 0.5 + atan2(m.x, −m.z) / (2π)        // GLSL: atan(m.x, -m.z)
//! v = acos(clamp(m.y, −1, 1)) / π
//! ```
//!
//! Pixel column = u · width, row = v · height: row 0 is the top of the image (+Y, the
//! zenith), the centre of the image (u = 0.5) looks along −Z, u = 0.75 along +X. Texel
//! centres sit at ((i + 0.5) / width, (j + 0.5) / height). [`EnvironmentMap::radiance`]
//! filters bilinearly between texel centres, wrapping in u and clamping in v: that is what a
//! Vulkan sampler with `REPEAT` in u, `CLAMP_TO_EDGE` in v and `LINEAR` filtering does with
//! normalized coordinates (u, v). GLSL's `atan(y, x)` is undefined at x = y = 0 (straight
//! up or down), so a shader should guard that case (any u is right there).
//!
//! # Files
//!
//! OpenEXR (first layer with R, G and B; A and other channels are ignored) through the `exr`
//! crate the light-map output already uses, and Radiance `.hdr` (RGBE) through the `image`
//! crate's decoder (already built for the `gltf` crate's image import; only its `hdr`
//! codec is asked for). Every error is wrapped with the file's path and what was being read.
//! Values are checked on load (finite, non-negative), so everything downstream may assume
//! a valid map.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context as _, Result};
use glam::{Vec2, Vec3};

/// Largest accepted map width, in texels (a 16k lat-long map is 1.6 GB of `Vec3`).
pub const MAX_ENVIRONMENT_WIDTH: u32 = 16384;
/// Largest accepted map height, in texels.
pub const MAX_ENVIRONMENT_HEIGHT: u32 = 8192;

/// A latitude-longitude environment map (see the module header for the convention).
#[derive(Clone, Debug)]
pub struct EnvironmentMap {
    pub width: u32,
    pub height: u32,
    /// Linear RGB radiance, row-major, row 0 = top (+Y); the intensity is already applied.
    pub texels: Vec<Vec3>,
    /// Rotation of the map about world +Y, degrees (counter-clockwise seen from above).
    pub rotation_degrees: f32,
    /// Where the map was loaded from (for messages and the manifest).
    pub source: PathBuf,
}

/// Loads an environment map from `.exr` or `.hdr`, scales it by `intensity` and records
/// its rotation. Every error names the file.
pub fn load_environment_map(
    path: &Path,
    intensity: f32,
    rotation_degrees: f32,
) -> Result<EnvironmentMap> {
    load(path, intensity, rotation_degrees)
        .with_context(|| format!("loading environment map '{}'", path.display()))
}

fn load(path: &Path, intensity: f32, rotation_degrees: f32) -> Result<EnvironmentMap> {
    if !(intensity >= 0.0 && intensity.is_finite()) {
        bail!("the intensity must be finite and non-negative, got {intensity}");
    }
    if !rotation_degrees.is_finite() {
        bail!("the rotation must be finite, got {rotation_degrees}");
    }
    if !path.exists() {
        bail!("the file does not exist");
    }
    let extension = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let (width, height, mut texels) = match extension.as_deref() {
        Some("exr") => read_exr_rgb(path)?,
        Some("hdr") | Some("pic") | Some("rgbe") => {
            let bytes = std::fs::read(path).context("reading the file")?;
            decode_hdr(&bytes).context("decoding Radiance HDR")?
        }
        _ => bail!("unknown extension: expected .exr or .hdr"),
    };
    if intensity != 1.0 {
        for t in &mut texels {
            *t *= intensity;
        }
    }
    EnvironmentMap::from_texels(width, height, texels, rotation_degrees, path.to_path_buf())
}

fn check_size(width: u32, height: u32) -> Result<()> {
    if width == 0 || height == 0 {
        bail!("the image is empty ({width}×{height})");
    }
    if width > MAX_ENVIRONMENT_WIDTH || height > MAX_ENVIRONMENT_HEIGHT {
        bail!(
            "the image is {width}×{height}, larger than the supported \
             {MAX_ENVIRONMENT_WIDTH}×{MAX_ENVIRONMENT_HEIGHT}"
        );
    }
    Ok(())
}

/// (width, height, texels) of the first EXR layer that has R, G and B.
fn read_exr_rgb(path: &Path) -> Result<(u32, u32, Vec<Vec3>)> {
    use exr::prelude::*;
    // The size is checked before allocating: an oversized image allocates nothing and its
    // pixels are dropped as they are decoded, and the check below reports it.
    let fits = |w: usize, h: usize| {
        w > 0
            && h > 0
            && w <= MAX_ENVIRONMENT_WIDTH as usize
            && h <= MAX_ENVIRONMENT_HEIGHT as usize
    };
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .rgb_channels(
            move |resolution, _| {
                let (w, h) = (resolution.width(), resolution.height());
                let texels = if fits(w, h) {
                    vec![Vec3::ZERO; w * h]
                } else {
                    Vec::new()
                };
                (w, texels)
            },
            |(w, texels): &mut (usize, Vec<Vec3>), pos, (r, g, b): (f32, f32, f32)| {
                if let Some(t) = texels.get_mut(pos.y() * *w + pos.x()) {
                    *t = Vec3::new(r, g, b);
                }
            },
        )
        .first_valid_layer()
        .all_attributes()
        .from_file(path)
        .context("reading OpenEXR (an RGB layer is required)")?;
    let size = image.layer_data.size;
    let (width, height) = (
        u32::try_from(size.width()).unwrap_or(u32::MAX),
        u32::try_from(size.height()).unwrap_or(u32::MAX),
    );
    check_size(width, height)?;
    Ok((width, height, image.layer_data.channel_data.pixels.1))
}

/// Decodes a Radiance RGBE file with the `image` crate: (width, height, texels), row 0 at
/// the top.
///
/// Supported: the `-Y h +X w` (standard) and `+Y h +X w` (bottom-up) orientations, flat and
/// run-length encoded scanlines. `EXPOSURE` lines are ignored, as most renderers do. A texel
/// is its mantissa times 2^(e−136), as `image` and stb_image read it.
fn decode_hdr(bytes: &[u8]) -> Result<(u32, u32, Vec<Vec3>)> {
    use image::codecs::hdr::HdrDecoder;
    use image::ImageDecoder as _;
    if !bytes.starts_with(b"#?") {
        bail!("not a Radiance file (it does not start with '#?')");
    }
    let (bytes, bottom_up) = as_top_down(bytes);
    // Non-strict accepts any `#?` signature (`#?RADIANCE`, `#?RGBE`), checked above.
    let decoder = HdrDecoder::new_nonstrict(std::io::Cursor::new(&bytes[..]))
        .map_err(|e| anyhow!("{e}"))
        .context("reading the header")?;
    let (width, height) = decoder.dimensions();
    check_size(width, height)?;
    let mut rgb = vec![0f32; 3 * width as usize * height as usize];
    decoder
        .read_image(bytemuck::cast_slice_mut(&mut rgb))
        .map_err(|e| anyhow!("{e}"))
        .context("reading the pixels")?;
    let mut texels: Vec<Vec3> = rgb.chunks_exact(3).map(Vec3::from_slice).collect();
    if bottom_up {
        let rows: Vec<&[Vec3]> = texels.chunks_exact(width as usize).rev().collect();
        texels = rows.concat();
    }
    Ok((width, height, texels))
}

/// `image` reads only the standard top-down orientation. A bottom-up file differs from a
/// top-down one only in the resolution line (the first line after the blank line that ends
/// the header), so it is read with `+Y` turned into `-Y`, and its rows flipped afterwards.
fn as_top_down(bytes: &[u8]) -> (std::borrow::Cow<'_, [u8]>, bool) {
    let resolution = bytes
        .windows(2)
        .position(|w| w == b"\n\n")
        .map(|blank| blank + 2);
    match resolution {
        Some(at) if bytes[at..].starts_with(b"+Y ") => {
            let mut top_down = bytes.to_vec();
            top_down[at] = b'-';
            (top_down.into(), true)
        }
        _ => (bytes.into(), false),
    }
}

/// Cosines of the row boundaries θ_j = jπ/height, j = 0..=height, exactly mirror-symmetric
/// (c[height − j] = −c[j]) so that mirrored rows get bit-identical solid angles.
pub(crate) fn row_boundary_cosines(height: u32) -> Vec<f64> {
    let h = height as usize;
    let mut c = vec![0.0f64; h + 1];
    for j in 0..=h / 2 {
        let cos = (j as f64 * std::f64::consts::PI / h as f64).cos();
        c[j] = cos;
        c[h - j] = -cos;
    }
    c[0] = 1.0;
    c[h] = -1.0;
    if h % 2 == 0 {
        c[h / 2] = 0.0;
    }
    c
}

impl EnvironmentMap {
    /// A map from texels (row 0 at the top); checks the size and that every value is finite
    /// and non-negative, naming the first offending texel.
    pub fn from_texels(
        width: u32,
        height: u32,
        texels: Vec<Vec3>,
        rotation_degrees: f32,
        source: PathBuf,
    ) -> Result<Self> {
        check_size(width, height)?;
        if texels.len() != width as usize * height as usize {
            bail!("{} texels for a {width}×{height} image", texels.len());
        }
        if let Some(i) = texels
            .iter()
            .position(|t| !t.is_finite() || t.min_element() < 0.0)
        {
            let t = texels[i];
            let what = if t.is_finite() {
                "negative"
            } else {
                "non-finite"
            };
            bail!(
                "texel ({}, {}) has a {what} value ({}, {}, {})",
                i % width as usize,
                i / width as usize,
                t.x,
                t.y,
                t.z
            );
        }
        Ok(Self {
            width,
            height,
            texels,
            rotation_degrees,
            source,
        })
    }

    /// Map coordinates (u, v) ∈ [0, 1]² of world direction `d` (need not be normalized for
    /// u; v assumes |d| = 1).
    pub fn uv_of(d: Vec3, rotation_degrees: f32) -> Vec2 {
        let (s, c) = rotation_degrees.to_radians().sin_cos();
        let m = Vec3::new(c * d.x - s * d.z, d.y, s * d.x + c * d.z);
        Vec2::new(
            0.5 + m.x.atan2(-m.z) / std::f32::consts::TAU,
            m.y.clamp(-1.0, 1.0).acos() / std::f32::consts::PI,
        )
    }

    /// The world direction (unit) that map coordinates (u, v) look along; inverse of
    /// [`EnvironmentMap::uv_of`].
    pub fn direction_of(u: f32, v: f32, rotation_degrees: f32) -> Vec3 {
        let phi = (u - 0.5) * std::f32::consts::TAU;
        let theta = v * std::f32::consts::PI;
        let (sin_theta, cos_theta) = theta.sin_cos();
        let m = Vec3::new(sin_theta * phi.sin(), cos_theta, -sin_theta * phi.cos());
        let (s, c) = rotation_degrees.to_radians().sin_cos();
        Vec3::new(c * m.x + s * m.z, m.y, -s * m.x + c * m.z)
    }

    fn texel(&self, x: usize, y: usize) -> Vec3 {
        self.texels[y * self.width as usize + x]
    }

    /// Radiance arriving from world direction `d` (unit), bilinear between texel centres,
    /// wrapping in u and clamping in v.
    pub fn radiance(&self, d: Vec3) -> Vec3 {
        let uv = Self::uv_of(d, self.rotation_degrees);
        let (w, h) = (self.width as i64, self.height as i64);
        let x = uv.x * self.width as f32 - 0.5;
        let y = uv.y * self.height as f32 - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let (x0, y0) = (x0 as i64, y0 as i64);
        let xs = [x0.rem_euclid(w) as usize, (x0 + 1).rem_euclid(w) as usize];
        let ys = [
            y0.clamp(0, h - 1) as usize,
            (y0 + 1).clamp(0, h - 1) as usize,
        ];
        let row = |y: usize| self.texel(xs[0], y).lerp(self.texel(xs[1], y), fx);
        row(ys[0]).lerp(row(ys[1]), fy)
    }

    /// Solid-angle weighted mean radiance over the sphere: each row is weighted by its
    /// exact solid angle 2π(cos θ_j − cos θ_{j+1}), the integral of sin θ over the row.
    pub fn mean_radiance(&self) -> Vec3 {
        let c = row_boundary_cosines(self.height);
        let w = self.width as usize;
        let mut sum = [0.0f64; 3];
        for (j, row) in self.texels.chunks_exact(w).enumerate() {
            let weight = (c[j] - c[j + 1]) / (2.0 * w as f64);
            for t in row {
                for k in 0..3 {
                    sum[k] += t[k] as f64 * weight;
                }
            }
        }
        Vec3::new(sum[0] as f32, sum[1] as f32, sum[2] as f32)
    }

    /// A map whose texel (x, y) is `f(x, y)` (for tests and synthetic skies). Panics on
    /// invalid values, like a test wants.
    pub fn from_fn(
        width: u32,
        height: u32,
        f: impl Fn(u32, u32) -> Vec3,
        rotation_degrees: f32,
    ) -> Self {
        let texels = (0..height)
            .flat_map(|y| (0..width).map(move |x| (x, y)))
            .map(|(x, y)| f(x, y))
            .collect();
        Self::from_texels(width, height, texels, rotation_degrees, "synthetic".into())
            .expect("a valid synthetic map")
    }

    /// Largest channel value of any texel.
    pub fn max_radiance(&self) -> f32 {
        self.texels
            .iter()
            .map(|t| t.max_element())
            .fold(0.0, f32::max)
    }
}

#[cfg(test)]
mod tests;
