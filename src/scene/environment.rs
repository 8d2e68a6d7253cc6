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
mod tests {
    use super::*;

    fn temp_path(name: &str) -> PathBuf {
        std::env::temp_dir().join(format!("bundlebake-env-{}-{name}", std::process::id()))
    }

    fn map(width: u32, height: u32, f: impl Fn(u32, u32) -> Vec3, rotation: f32) -> EnvironmentMap {
        EnvironmentMap::from_fn(width, height, f, rotation)
    }

    #[test]
    fn uv_and_direction_round_trip_with_rotation() {
        for rotation in [0.0f32, 30.0, -90.0, 451.0] {
            for i in 0..40 {
                for j in 1..20 {
                    let (u, v) = ((i as f32 + 0.25) / 40.0, j as f32 / 20.0);
                    let d = EnvironmentMap::direction_of(u, v, rotation);
                    assert!((d.length() - 1.0).abs() < 1e-5);
                    let back = EnvironmentMap::uv_of(d, rotation);
                    assert!(
                        (back - Vec2::new(u, v)).abs().max_element() < 1e-5,
                        "rotation {rotation}: ({u}, {v}) → {d} → {back}"
                    );
                }
            }
        }
    }

    #[test]
    fn convention_centre_looks_along_minus_z_and_rotation_is_counter_clockwise() {
        let at = |u, v, r| EnvironmentMap::direction_of(u, v, r);
        assert!(at(0.5, 0.5, 0.0).abs_diff_eq(Vec3::NEG_Z, 1e-6));
        assert!(at(0.75, 0.5, 0.0).abs_diff_eq(Vec3::X, 1e-6));
        assert!(at(0.3, 0.0, 0.0).abs_diff_eq(Vec3::Y, 1e-6));
        assert!(at(0.3, 1.0, 0.0).abs_diff_eq(Vec3::NEG_Y, 1e-6));
        // +90° about +Y (counter-clockwise from above) takes −Z to −X.
        assert!(at(0.5, 0.5, 90.0).abs_diff_eq(Vec3::NEG_X, 1e-6));
        let uv = EnvironmentMap::uv_of(Vec3::NEG_X, 90.0);
        assert!((uv - Vec2::new(0.5, 0.5)).abs().max_element() < 1e-6);
    }

    #[test]
    fn radiance_is_bilinear_wraps_in_u_and_clamps_in_v() {
        // 4×2: column values 0, 10, 20, 30; bottom row adds 100.
        let m = map(
            4,
            2,
            |x, y| Vec3::splat(x as f32 * 10.0 + y as f32 * 100.0),
            0.0,
        );
        let at = |u: f32, v: f32| m.radiance(EnvironmentMap::direction_of(u, v, 0.0)).x;
        // Texel centre.
        assert!((at(0.375, 0.25) - 10.0).abs() < 1e-3);
        // Halfway between columns 1 and 2 in the top row.
        assert!((at(0.5, 0.25) - 15.0).abs() < 1e-3);
        // Across the seam: halfway between column 3 and column 0.
        assert!((at(0.999_99, 0.25) - 15.0).abs() < 1e-2);
        assert!((at(0.0, 0.25) - 15.0).abs() < 1e-2);
        // Above the first row's centres v clamps: the zenith row is the top row.
        assert!((at(0.375, 0.01) - 10.0).abs() < 1e-3);
        // Halfway between the rows (the horizon).
        assert!((at(0.375, 0.5) - 60.0).abs() < 1e-3);
    }

    #[test]
    fn mean_radiance_weights_rows_by_solid_angle() {
        let c = map(8, 6, |_, _| Vec3::new(1.0, 2.0, 3.0), 0.0);
        assert!(c
            .mean_radiance()
            .abs_diff_eq(Vec3::new(1.0, 2.0, 3.0), 1e-6));
        // Sky above the horizon only: half the sphere.
        let sky = map(8, 6, |_, y| Vec3::splat(if y < 3 { 1.0 } else { 0.0 }), 0.0);
        assert!((sky.mean_radiance().x - 0.5).abs() < 1e-6);
        // Only the top row (θ < 30°): (1 − cos 30°) / 2.
        let cap = map(
            8,
            6,
            |_, y| Vec3::splat(if y == 0 { 1.0 } else { 0.0 }),
            0.0,
        );
        let expected = (1.0 - 30f32.to_radians().cos()) / 2.0;
        assert!((cap.mean_radiance().x - expected).abs() < 1e-6);
        assert_eq!(
            map(3, 2, |x, y| Vec3::new(x as f32, 7.0 * y as f32, 0.0), 0.0).max_radiance(),
            7.0
        );
    }

    #[test]
    fn exr_round_trip_applies_intensity_and_keeps_rotation() {
        let path = temp_path("round-trip.exr");
        let (w, h) = (6usize, 3usize);
        let value = |x: usize, y: usize| (x as f32 * 0.5, y as f32 + 0.25, (x * y) as f32);
        exr::prelude::write_rgba_file(&path, w, h, |x, y| {
            let (r, g, b) = value(x, y);
            (r, g, b, 1.0)
        })
        .unwrap();
        let m = load_environment_map(&path, 2.0, 30.0).unwrap();
        std::fs::remove_file(&path).unwrap();
        assert_eq!((m.width, m.height, m.rotation_degrees), (6, 3, 30.0));
        assert_eq!(m.source, path);
        for y in 0..h {
            for x in 0..w {
                let (r, g, b) = value(x, y);
                assert_eq!(m.texel(x, y), 2.0 * Vec3::new(r, g, b), "texel ({x}, {y})");
            }
        }
    }

    /// A Radiance file with the given scanline bytes (already encoded).
    fn hdr_file(width: u32, height: u32, scanlines: &[u8]) -> Vec<u8> {
        let mut bytes = format!(
            "#?RADIANCE\n# written by a test\nFORMAT=32-bit_rle_rgbe\nEXPOSURE=1.0\n\n-Y {height} +X {width}\n"
        )
        .into_bytes();
        bytes.extend_from_slice(scanlines);
        bytes
    }

    /// New-style RLE encoding of one scanline: runs of ≥ 3 equal bytes, literals otherwise.
    fn rle_scanline(line: &[[u8; 4]]) -> Vec<u8> {
        let w = line.len();
        let mut out = vec![2, 2, (w >> 8) as u8, (w & 0xff) as u8];
        for channel in 0..4 {
            let values: Vec<u8> = line.iter().map(|p| p[channel]).collect();
            let run_at = |i: usize| {
                let n = values[i..]
                    .iter()
                    .take(127)
                    .take_while(|&&v| v == values[i])
                    .count();
                n
            };
            let mut i = 0;
            while i < w {
                let run = run_at(i);
                if run >= 3 {
                    out.extend([128 + run as u8, values[i]]);
                    i += run;
                } else {
                    let start = i;
                    while i < w && i - start < 128 && run_at(i) < 3 {
                        i += 1;
                    }
                    out.push((i - start) as u8);
                    out.extend_from_slice(&values[start..i]);
                }
            }
        }
        out
    }

    fn test_pixels(width: usize, height: usize) -> Vec<[u8; 4]> {
        (0..width * height)
            .map(|i| {
                let (x, y) = (i % width, i / width);
                // Runs in the exponent and the blue channel, literals in red and green.
                [
                    (x * 37 + y) as u8,
                    (x * x + 3 * y) as u8,
                    (x / 5 * 50) as u8,
                    128 + (x / 7) as u8,
                ]
            })
            .collect()
    }

    fn check_decoded(m: &EnvironmentMap, pixels: &[[u8; 4]]) {
        for (i, (t, p)) in m.texels.iter().zip(pixels).enumerate() {
            let scale = 2f32.powi(p[3] as i32 - 136);
            let expected = Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32) * scale;
            assert_eq!(*t, expected, "texel {i} from {p:?}");
        }
    }

    #[test]
    fn hdr_decodes_flat_and_rle_scanlines() {
        let (w, h) = (300usize, 4usize);
        let pixels = test_pixels(w, h);
        let rle: Vec<u8> = pixels.chunks(w).flat_map(rle_scanline).collect();
        let flat: Vec<u8> = pixels.iter().flatten().copied().collect();
        assert!(rle.len() < flat.len(), "the test data should compress");
        for (name, body) in [("rle.hdr", rle), ("flat.hdr", flat)] {
            let path = temp_path(name);
            std::fs::write(&path, hdr_file(w as u32, h as u32, &body)).unwrap();
            let m = load_environment_map(&path, 1.0, 0.0).unwrap();
            std::fs::remove_file(&path).unwrap();
            assert_eq!((m.width, m.height), (w as u32, h as u32), "{name}");
            check_decoded(&m, &pixels);
        }
        // Narrow images are always flat; zero exponents are black.
        let narrow = [[10, 20, 30, 129], [255, 0, 0, 0], [1, 2, 3, 100]];
        let (_, _, texels) = decode_hdr(&hdr_file(3, 1, &narrow.concat())).unwrap();
        assert_eq!(texels[1], Vec3::ZERO);
        assert_eq!(texels[0], Vec3::new(10.0, 20.0, 30.0) / 128.0);
    }

    #[test]
    fn hdr_written_by_the_image_crate_reads_back() {
        use image::codecs::hdr::HdrEncoder;
        let (w, h) = (40usize, 3usize);
        let value =
            |x: usize, y: usize| Vec3::new(x as f32 * 0.25, 1.0 + y as f32, 100.0 / (1 + x) as f32);
        let pixels: Vec<image::Rgb<f32>> = (0..w * h)
            .map(|i| image::Rgb(value(i % w, i / w).to_array()))
            .collect();
        let mut bytes = Vec::new();
        HdrEncoder::new(&mut bytes).encode(&pixels, w, h).unwrap();
        let path = temp_path("written.hdr");
        std::fs::write(&path, bytes).unwrap();
        let m = load_environment_map(&path, 2.0, 0.0).unwrap();
        std::fs::remove_file(&path).unwrap();
        assert_eq!((m.width, m.height), (w as u32, h as u32));
        for y in 0..h {
            for x in 0..w {
                // RGBE keeps 8 bits of mantissa for the brightest channel.
                let expected = 2.0 * value(x, y);
                let error = (m.texel(x, y) - expected).abs().max_element();
                assert!(
                    error <= expected.max_element() / 128.0,
                    "texel ({x}, {y}): {} for {expected}",
                    m.texel(x, y)
                );
            }
        }
    }

    #[test]
    fn hdr_bottom_up_orientation_is_flipped() {
        let pixels = [[1, 0, 0, 129], [2, 0, 0, 129]];
        let mut bytes = b"#?RGBE\n\n+Y 2 +X 1\n".to_vec();
        bytes.extend(pixels.concat());
        let (_, _, texels) = decode_hdr(&bytes).unwrap();
        assert_eq!(texels[0].x, 2.0 / 128.0);
        assert_eq!(texels[1].x, 1.0 / 128.0);
    }

    fn load_error(name: &str, contents: Option<&[u8]>) -> String {
        let path = temp_path(name);
        if let Some(contents) = contents {
            std::fs::write(&path, contents).unwrap();
        }
        let err = load_environment_map(&path, 1.0, 0.0).unwrap_err();
        let _ = std::fs::remove_file(&path);
        let message = format!("{err:#}");
        assert!(
            message.contains(&path.display().to_string()),
            "'{message}' should name {}",
            path.display()
        );
        message
    }

    #[test]
    fn bad_files_give_errors_naming_the_path_and_the_problem() {
        assert!(load_error("missing.hdr", None).contains("does not exist"));
        assert!(load_error("map.png", Some(b"x")).contains("unknown extension"));
        assert!(load_error("garbage.hdr", Some(b"P6\n1 1\n")).contains("not a Radiance"));
        assert!(load_error("garbage.exr", Some(b"not an exr")).contains("OpenEXR"));
        assert!(load_error("empty.hdr", Some(&hdr_file(0, 4, &[]))).contains("empty"));
        let huge = load_error("huge.hdr", Some(&hdr_file(20000, 10, &[])));
        assert!(
            huge.contains("20000×10") && huge.contains("16384×8192"),
            "{huge}"
        );
        // The decoder's own words vary with the `image` version; what was being read does not.
        let truncated = load_error("truncated.hdr", Some(&hdr_file(2, 2, &[1; 12])));
        assert!(truncated.contains("reading the pixels"), "{truncated}");
        let mut overrun = vec![2, 2, 0, 8, 200, 7];
        overrun.extend([0u8; 32]);
        let overrun = load_error("overrun.hdr", Some(&hdr_file(8, 1, &overrun)));
        assert!(overrun.contains("reading the pixels"), "{overrun}");
        let xyz = b"#?RADIANCE\nFORMAT=32-bit_rle_xyze\n\n-Y 1 +X 1\n\0\0\0\0";
        let xyz = load_error("xyz.hdr", Some(xyz));
        assert!(xyz.contains("reading the header"), "{xyz}");
        let odd = b"#?RADIANCE\n\n-X 1 +Y 1\n\0\0\0\0";
        let odd = load_error("odd.hdr", Some(odd));
        assert!(odd.contains("reading the header"), "{odd}");

        for (name, value) in [("nan.exr", f32::NAN), ("negative.exr", -1.0)] {
            let path = temp_path(name);
            exr::prelude::write_rgb_file(&path, 2, 2, |x, y| {
                if (x, y) == (1, 0) {
                    (0.0, value, 0.0)
                } else {
                    (1.0, 1.0, 1.0)
                }
            })
            .unwrap();
            let message = load_error(name, None);
            let what = if value.is_nan() {
                "non-finite"
            } else {
                "negative"
            };
            assert!(
                message.contains("texel (1, 0)") && message.contains(what),
                "{message}"
            );
        }
        let zero = hdr_file(1, 1, &[0; 4]);
        let path = temp_path("intensity.hdr");
        std::fs::write(&path, zero).unwrap();
        let err = load_environment_map(&path, f32::NAN, 0.0).unwrap_err();
        let _ = std::fs::remove_file(&path);
        assert!(format!("{err:#}").contains("intensity"));
    }

    #[test]
    fn row_boundaries_are_mirror_symmetric() {
        for h in [1u32, 2, 7, 32, 1000] {
            let c = row_boundary_cosines(h);
            assert_eq!((c[0], c[h as usize]), (1.0, -1.0));
            for j in 0..=h as usize {
                assert_eq!(c[j], -c[h as usize - j]);
                assert!((c[j] - (j as f64 * std::f64::consts::PI / h as f64).cos()).abs() < 1e-15);
            }
        }
    }
}
