//! Files: images ([`Image`]) as EXR and PNG previews, JSON; nothing here knows about Vulkan
//! or the bake.
//!
//! Every file is written to a temporary name beside its destination and renamed into place
//! only when complete, so a failed or interrupted bake never leaves a partial file under the
//! final name; a whole set of files (a bake's `OUT`) goes through [`staging`], so it
//! replaces the earlier set completely or not at all.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result};

pub mod image;
pub mod staging;
pub use image::Image;
pub use staging::Staging;

/// Writes `path` via `path.tmp` and a rename; `write` produces the temporary file.
pub fn write_atomically(path: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    let result = write(&tmp).and_then(|()| {
        std::fs::rename(&tmp, path)
            .with_context(|| format!("renaming '{}' to '{}'", tmp.display(), path.display()))
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// `bytes` as the file `path` (a staged file: [`Staging::write`] gives its path).
pub fn write_bytes(path: &Path, bytes: &[u8]) -> Result<()> {
    std::fs::write(path, bytes).with_context(|| format!("writing '{}'", path.display()))
}

/// RGBA float32 EXR; RGB = E/π (linear), A = coverage. Row y = 0 is the top of the image,
/// as it is the top row of the light map (glTF v = 0).
///
/// The blocks are written in increasing order: the exr crate compresses them on several
/// threads, and with its default `LineOrder::Unspecified` it writes each block (and its
/// offset-table entry) as soon as its thread finishes, so the same pixels gave files that
/// differed from run to run. Same seed, same bytes.
pub fn write_exr(path: &Path, image: &Image) -> Result<()> {
    use exr::prelude::*;
    write_atomically(path, |tmp| {
        let w = image.width as usize;
        let channels = SpecificChannels::rgba(|Vec2(x, y)| {
            let i = 4 * (y * w + x);
            (
                image.rgba[i],
                image.rgba[i + 1],
                image.rgba[i + 2],
                image.rgba[i + 3],
            )
        });
        let encoding = Encoding {
            line_order: LineOrder::Increasing,
            ..Encoding::FAST_LOSSLESS
        };
        Image::from_encoded_channels((w, image.height as usize), encoding, channels)
            .write()
            .to_file(tmp)
            .with_context(|| format!("writing EXR '{}'", tmp.display()))
    })
}

/// Writes several RGBA images of one size as one EXR: each image's RGB as layer channels
/// `<name>.R`, `<name>.G`, `<name>.B` (names from `layers`), and the first image's alpha as
/// `A` (the coverage all of them share). Blocks in increasing order, like [`write_exr`].
pub fn write_exr_layers(path: &Path, layers: &[&str], images: &[self::Image]) -> Result<()> {
    use exr::prelude::*;
    let Some(first) = images.first() else {
        anyhow::bail!("no images to write to '{}'", path.display());
    };
    let (w, h) = (first.width as usize, first.height as usize);
    anyhow::ensure!(
        layers.len() == images.len()
            && images
                .iter()
                .all(|i| (i.width, i.height) == (first.width, first.height)),
        "'{}': {} layer names for {} images of one size",
        path.display(),
        layers.len(),
        images.len()
    );
    let channel = |image: &self::Image, k: usize| -> Vec<f32> {
        image.rgba.chunks_exact(4).map(|t| t[k]).collect()
    };
    let mut list: SmallVec<[AnyChannel<FlatSamples>; 4]> = SmallVec::new();
    list.push(AnyChannel::new("A", FlatSamples::F32(channel(first, 3))));
    for (name, image) in layers.iter().zip(images) {
        for (k, c) in ["R", "G", "B"].iter().enumerate() {
            let full = format!("{name}.{c}");
            list.push(AnyChannel::new(
                full.as_str(),
                FlatSamples::F32(channel(image, k)),
            ));
        }
    }
    let encoding = Encoding {
        line_order: LineOrder::Increasing,
        ..Encoding::FAST_LOSSLESS
    };
    write_atomically(path, |tmp| {
        let layer = Layer::new(
            (w, h),
            LayerAttributes::default(),
            encoding,
            AnyChannels::sort(list),
        );
        Image::from_layer(layer)
            .write()
            .to_file(tmp)
            .with_context(|| format!("writing EXR '{}'", tmp.display()))
    })
}

/// The channels of an EXR's first layer, by name.
pub struct ExrChannels {
    pub width: u32,
    pub height: u32,
    /// Name and samples, rows top first.
    pub channels: Vec<(String, Vec<f32>)>,
}

/// Reads the channels of an EXR by name (for tests and tools).
pub fn read_exr_channels(path: &Path) -> Result<ExrChannels> {
    use exr::prelude::*;
    let image = read_all_flat_layers_from_file(path)
        .with_context(|| format!("reading EXR '{}'", path.display()))?;
    let layer = image
        .layer_data
        .first()
        .ok_or_else(|| anyhow::anyhow!("'{}' has no layer", path.display()))?;
    let channels = layer
        .channel_data
        .list
        .iter()
        .map(|c| (c.name.to_string(), c.sample_data.values_as_f32().collect()))
        .collect();
    Ok(ExrChannels {
        width: layer.size.width() as u32,
        height: layer.size.height() as u32,
        channels,
    })
}

/// Reads an RGBA EXR back (for tests and tools): (width, height, rgba).
pub fn read_exr(path: &Path) -> Result<Image> {
    use exr::prelude::*;
    let image = read_first_rgba_layer_from_file(
        path,
        |resolution, _| {
            (
                resolution.width(),
                vec![0.0f32; 4 * resolution.width() * resolution.height()],
            )
        },
        |(w, pixels), pos, (r, g, b, a): (f32, f32, f32, f32)| {
            let i = 4 * (pos.y() * *w + pos.x());
            pixels[i..i + 4].copy_from_slice(&[r, g, b, a]);
        },
    )
    .with_context(|| format!("reading EXR '{}'", path.display()))?;
    let size = image.layer_data.size;
    // (`exr::prelude` has an `Image` of its own.)
    Ok(self::Image::new(
        size.width() as u32,
        size.height() as u32,
        image.layer_data.channel_data.pixels.1,
    ))
}

/// One exposure for a set of images (all light maps of a bake, or one picture): the scale
/// that maps the 99th percentile of their covered texels' luminance, pooled, to 0.8 after
/// Reinhard. Shared by all maps of a bake so their previews compare: a map twice as bright
/// gives twice the linear value before tone mapping (each map exposed on its own made a
/// map at E/π = 0.001 look as bright as one at 1).
pub fn preview_exposure(images: &[&Image]) -> f32 {
    let mut lum: Vec<f32> = images
        .iter()
        .flat_map(|image| image.rgba.chunks_exact(4))
        .filter(|t| t[3] > 0.0)
        .map(|t| 0.2126 * t[0] + 0.7152 * t[1] + 0.0722 * t[2])
        .filter(|l| l.is_finite())
        .collect();
    if lum.is_empty() {
        return 1.0;
    }
    lum.sort_by(f32::total_cmp);
    let p99 = lum[(lum.len() - 1) * 99 / 100];
    if p99 > 0.0 {
        // Reinhard x/(1+x) = 0.8 at x = 4.
        4.0 / p99
    } else {
        1.0
    }
}

fn srgb_encode(linear: f32) -> u8 {
    let c = linear.clamp(0.0, 1.0);
    let s = if c <= 0.003_130_8 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0 + 0.5) as u8
}

/// A tone-mapped sRGB preview: linear values × `exposure` (see [`preview_exposure`]), then
/// Reinhard x/(1+x) and sRGB; uncovered texels dimmed to a grey checkerboard so charts
/// stand out.
pub fn write_preview_png(path: &Path, image: &Image, exposure: f32) -> Result<()> {
    let (w, h) = (image.width as usize, image.height as usize);
    let mut rgb = Vec::with_capacity(w * h * 3);
    for y in 0..h {
        for x in 0..w {
            let t = &image.rgba[4 * (y * w + x)..4 * (y * w + x) + 4];
            if t[3] > 0.0 {
                for &c in &t[..3] {
                    let v = c * exposure;
                    rgb.push(srgb_encode(v / (1.0 + v)));
                }
            } else {
                let checker = if ((x / 8) + (y / 8)) % 2 == 0 { 40 } else { 56 };
                rgb.extend([checker; 3]);
            }
        }
    }
    write_png_rgb(path, image.width, image.height, &rgb)
}

/// An 8-bit sRGB PNG.
pub fn write_png_rgb(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<()> {
    write_atomically(path, |tmp| {
        let file =
            std::fs::File::create(tmp).with_context(|| format!("creating '{}'", tmp.display()))?;
        let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), width, height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        encoder.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
        let mut writer = encoder.write_header()?;
        writer.write_image_data(rgb)?;
        writer.finish()?;
        Ok(())
    })
}

/// Pretty JSON.
pub fn write_json(path: &Path, value: &serde_json::Value) -> Result<()> {
    write_atomically(path, |tmp| {
        let text = serde_json::to_string_pretty(value)?;
        std::fs::write(tmp, text + "\n").with_context(|| format!("writing '{}'", tmp.display()))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image() -> Image {
        Image::new(3, 2, (0..24).map(|i| i as f32 * 0.25).collect())
    }

    #[test]
    fn exr_round_trips_exactly_and_leaves_no_temporary() {
        let dir = std::env::temp_dir().join(format!("bundlebake-io-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("map.exr");
        write_exr(&path, &image()).unwrap();
        assert_eq!(read_exr(&path).unwrap(), image());
        assert!(!dir.join("map.exr.tmp").exists());
        write_preview_png(&dir.join("map.png"), &image(), 1.0).unwrap();
        let decoder = png::Decoder::new(std::fs::File::open(dir.join("map.png")).unwrap());
        let info = decoder.read_info().unwrap().info().clone();
        assert_eq!((info.width, info.height), (3, 2));
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// The exr crate compresses blocks on several threads; the file must not depend on
    /// which finishes first (it did with `LineOrder::Unspecified`: bakes in separate
    /// processes gave equal pixels but different files). Several 64² tiles of different
    /// content, written repeatedly, must give the same bytes every time.
    #[test]
    fn exr_bytes_do_not_depend_on_thread_timing() {
        let dir = std::env::temp_dir().join(format!("bundlebake-io-order-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (width, height) = (320, 256);
        let image = Image::new(
            width,
            height,
            (0..4 * width * height)
                .map(|i| ((i as u64 * 2654435761) % 1000) as f32 * (i % 7) as f32)
                .collect(),
        );
        let path = dir.join("map.exr");
        write_exr(&path, &image).unwrap();
        let first = std::fs::read(&path).unwrap();
        for attempt in 1..16 {
            write_exr(&path, &image).unwrap();
            assert!(
                std::fs::read(&path).unwrap() == first,
                "write {attempt} of the same image gave a different file"
            );
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn failed_writes_leave_nothing_behind() {
        let dir = std::env::temp_dir().join(format!("bundlebake-io-fail-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("x.json");
        let r = write_atomically(&path, |tmp| {
            std::fs::write(tmp, "partial")?;
            anyhow::bail!("simulated failure")
        });
        assert!(r.is_err());
        assert!(!path.exists() && !dir.join("x.json.tmp").exists());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn srgb_encoding_hits_the_standard_points() {
        assert_eq!(srgb_encode(0.0), 0);
        assert_eq!(srgb_encode(1.0), 255);
        assert_eq!(srgb_encode(0.18), 118); // 18% grey
    }
}
