//! Shared GPU test setup: one headless device with validation on; every bake asserts that
//! the validation layer stayed silent and that no Vulkan object leaked.
//!
//! Light-map comparisons go through [`Comparison`]: one definition of the relative RMSE and
//! of the per-texel deviation for every test, and on a failed check the actual, expected and
//! difference images under `target/test-output/<test name>/`, so a person can look.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::sync::Arc;

use bundlebake::bake::{bake, BakeOutput, BakeSettings};
use bundlebake::io::Image;
use bundlebake::scene::builder::SceneBuilder;
use bundlebake::scene::{load, LoadOptions, Scene};
use bundlebake::vk::{Context, ContextDesc};

/// A headless context with `VK_LAYER_KHRONOS_validation` on.
pub fn context() -> Arc<Context> {
    let ctx = Context::new(&ContextDesc {
        validation: true,
        device_filter: std::env::var("BUNDLEBAKE_TEST_DEVICE").ok(),
        ..Default::default()
    })
    .expect("creating a Vulkan context (is mesa-vulkan-drivers installed?)");
    assert!(ctx.validation_enabled(), "validation layer did not load");
    eprintln!("test device: {}", ctx.describe());
    ctx
}

/// A fresh, empty directory under the system temp dir, removed when the result is dropped.
pub fn temp_dir(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("bundlebake-test-{name}-"))
        .tempdir()
        .expect("creating a temporary directory")
}

/// Writes `builder` as glTF and loads it back through the real loader (the scene keeps no
/// file open, so the directory goes when it returns).
pub fn scene(builder: &SceneBuilder, name: &str) -> Scene {
    let dir = temp_dir(name);
    let path = dir.path().join(format!("{name}.gltf"));
    builder.write_gltf(&path).unwrap();
    load(&path, &LoadOptions::default()).unwrap()
}

/// Bakes and checks validation and leaks.
pub fn bake_checked(scene: &Scene, settings: &BakeSettings) -> BakeOutput {
    let ctx = context();
    let out = bake(&ctx, scene, settings, &mut |_, _| {}).expect("bake failed");
    let messages = ctx.validation_messages();
    assert!(
        messages.is_empty(),
        "validation messages:\n{}",
        messages.join("\n")
    );
    assert_eq!(ctx.live_objects(), 0, "Vulkan objects leaked by the bake");
    out
}

/// Small, CI-sized settings.
pub fn small(directions: u32, bundle_res: u32) -> BakeSettings {
    BakeSettings {
        directions,
        bundle_res,
        ..Default::default()
    }
}

/// Relative RMSE of `(value, expected)` pairs: RMS of `value - expected` over the mean of
/// `expected` (the bake's own error measure, `stats.estimated_rel_rmse`, and the sweep's).
/// For a constant `expected` it is the RMS of the relative errors. NaN without pairs.
pub fn relative_rmse(pairs: impl IntoIterator<Item = (f64, f64)>) -> f64 {
    let (mut squares, mut sum, mut n) = (0.0f64, 0.0f64, 0usize);
    for (value, expected) in pairs {
        squares += (value - expected).powi(2);
        sum += expected;
        n += 1;
    }
    if n == 0 || sum <= 0.0 {
        return f64::NAN;
    }
    (squares / n as f64).sqrt() / (sum / n as f64)
}

/// Light maps set against what they should be, texel by texel. Texels whose `expected` alpha
/// is 0 are not compared (uncovered, or outside the region a test checks). A failed
/// [`Comparison::check`] writes the images before it panics.
pub struct Comparison<'a> {
    /// Names the output folder: `target/test-output/<test>/`.
    pub test: String,
    pub actual: &'a [Image],
    pub expected: Vec<Image>,
}

/// Mean of the compared values, worst relative deviation |actual − expected| / expected, and
/// the number of texels compared (RGB channels each count once in the first two).
#[derive(Clone, Copy, Debug)]
pub struct Deviation {
    pub mean: f64,
    pub worst: f64,
    pub texels: usize,
}

impl<'a> Comparison<'a> {
    /// Against `expected_rgb(map, x, y)` where it is `Some`, not compared elsewhere; only
    /// texels covered in `actual` are asked about.
    pub fn per_texel(
        actual: &'a [Image],
        expected_rgb: impl Fn(usize, u32, u32) -> Option<[f32; 3]>,
    ) -> Self {
        let expected = actual
            .iter()
            .enumerate()
            .map(|(map, lm)| {
                let mut rgba = vec![0.0; lm.rgba.len()];
                for y in 0..lm.height {
                    for x in 0..lm.width {
                        if lm.texel(x, y)[3] == 0.0 {
                            continue;
                        }
                        if let Some(rgb) = expected_rgb(map, x, y) {
                            let i = 4 * (y * lm.width + x) as usize;
                            rgba[i..i + 4].copy_from_slice(&[rgb[0], rgb[1], rgb[2], 1.0]);
                        }
                    }
                }
                image(lm.width, lm.height, rgba)
            })
            .collect();
        Self {
            test: test_name(),
            actual,
            expected,
        }
    }

    /// Against one value on every covered texel of every map.
    pub fn constant(actual: &'a [Image], value: f32) -> Self {
        Self::per_texel(actual, |_, _, _| Some([value; 3]))
    }

    /// Against a reference bake (or other maps) of the same layout, where those are covered.
    pub fn reference(actual: &'a [Image], reference: &[Image]) -> Self {
        assert_eq!(actual.len(), reference.len(), "different numbers of maps");
        Self {
            test: test_name(),
            actual,
            expected: reference.to_vec(),
        }
    }

    /// Only the maps in `maps` (indices), the others left out of every measure.
    pub fn only_maps(mut self, maps: &[usize]) -> Self {
        for (i, e) in self.expected.iter_mut().enumerate() {
            if !maps.contains(&i) {
                e.rgba.iter_mut().for_each(|v| *v = 0.0);
            }
        }
        self
    }

    /// (actual, expected) per compared channel: RGB, or red alone.
    fn pairs(&self, rgb: bool) -> impl Iterator<Item = (f64, f64)> + '_ {
        let channels = if rgb { 3 } else { 1 };
        self.actual
            .iter()
            .zip(&self.expected)
            .flat_map(|(a, e)| a.rgba.chunks_exact(4).zip(e.rgba.chunks_exact(4)))
            .filter(|(_, e)| e[3] > 0.0)
            .flat_map(move |(a, e)| (0..channels).map(move |k| (a[k] as f64, e[k] as f64)))
    }

    /// [`relative_rmse`] over the compared texels (RGB).
    pub fn relative_rmse(&self) -> f64 {
        relative_rmse(self.pairs(true))
    }

    /// [`relative_rmse`] over the compared texels, red channel only.
    pub fn relative_rmse_red(&self) -> f64 {
        relative_rmse(self.pairs(false))
    }

    /// Mean and worst relative deviation over the compared texels (RGB).
    pub fn deviation(&self) -> Deviation {
        let (mut sum, mut worst, mut n) = (0.0f64, 0.0f64, 0usize);
        for (a, e) in self.pairs(true) {
            sum += a;
            worst = worst.max(((a - e) / e).abs());
            n += 1;
        }
        Deviation {
            mean: sum / n as f64,
            worst,
            texels: n / 3,
        }
    }

    /// Panics with `message` unless `ok`, after writing the images of the comparison.
    #[track_caller]
    pub fn check(&self, ok: bool, message: impl std::fmt::Display) {
        if !ok {
            let dir = write_comparison_images(&self.test, self.actual, &self.expected);
            panic!(
                "{message}\n(actual, expected and difference images in {})",
                dir.display()
            );
        }
    }
}

fn image(width: u32, height: u32, rgba: Vec<f32>) -> Image {
    Image::new(width, height, rgba)
}

/// The running test's name (libtest names each test's thread after it).
pub fn test_name() -> String {
    let name = std::thread::current()
        .name()
        .unwrap_or("unnamed")
        .to_string();
    name.rsplit("::").next().unwrap().to_string()
}

/// `target/test-output/<test>/`, emptied.
pub fn test_output_dir(test: &str) -> PathBuf {
    let target = Path::new(env!("CARGO_TARGET_TMPDIR")).parent().unwrap();
    let dir = target.join("test-output").join(test);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Writes `map<i>-actual.exr`, `map<i>-expected.exr` and `map<i>-difference.exr` (actual −
/// expected, signed, zero where nothing was compared) for each map, under
/// `target/test-output/<test>/`, and returns that folder.
pub fn write_comparison_images(test: &str, actual: &[Image], expected: &[Image]) -> PathBuf {
    let dir = test_output_dir(test);
    for (i, (a, e)) in actual.iter().zip(expected).enumerate() {
        let difference: Vec<f32> = a
            .rgba
            .chunks_exact(4)
            .zip(e.rgba.chunks_exact(4))
            .flat_map(|(a, e)| {
                let d = |k: usize| if e[3] > 0.0 { a[k] - e[k] } else { 0.0 };
                [d(0), d(1), d(2), e[3]]
            })
            .collect();
        for (what, img) in [
            ("actual", a),
            ("expected", e),
            ("difference", &image(a.width, a.height, difference)),
        ] {
            let path = dir.join(format!("map{i}-{what}.exr"));
            if let Err(err) = bundlebake::io::write_exr(&path, img) {
                eprintln!("could not write {}: {err:#}", path.display());
            }
        }
    }
    dir
}

/// World position of the centre of texel (x, y) of light map `lightmap`, if a triangle's
/// light-map UVs contain it.
pub fn texel_world_position(scene: &Scene, lightmap: usize, x: u32, y: u32) -> Option<glam::Vec3> {
    let lm = &scene.lightmaps[lightmap];
    let p = glam::Vec2::new(
        (x as f32 + 0.5) / lm.width as f32,
        (y as f32 + 0.5) / lm.height as f32,
    );
    for inst in scene
        .instances
        .iter()
        .filter(|i| i.lightmap == Some(lightmap))
    {
        for tri in inst.indices.chunks_exact(3) {
            let [a, b, c] = [tri[0], tri[1], tri[2]].map(|i| inst.lightmap_uvs[i as usize]);
            let area = (b - a).perp_dot(c - a);
            if area.abs() < 1e-12 {
                continue;
            }
            let wb = (p - a).perp_dot(c - a) / area;
            let wc = (b - a).perp_dot(p - a) / area;
            let wa = 1.0 - wb - wc;
            if wa >= 0.0 && wb >= 0.0 && wc >= 0.0 {
                let [pa, pb, pc] = [tri[0], tri[1], tri[2]].map(|i| inst.positions[i as usize]);
                return Some(pa * wa + pb * wb + pc * wc);
            }
        }
    }
    None
}

/// Writes a `width` × `height` lat-long map with radiance `f(direction)` at texel centres.
pub fn write_map(path: &std::path::Path, width: u32, height: u32, f: impl Fn(glam::Vec3) -> f32) {
    let mut rgba = Vec::with_capacity((4 * width * height) as usize);
    for y in 0..height {
        for x in 0..width {
            let d = bundlebake::scene::environment::EnvironmentMap::direction_of(
                (x as f32 + 0.5) / width as f32,
                (y as f32 + 0.5) / height as f32,
                0.0,
            );
            let l = f(d);
            rgba.extend_from_slice(&[l, l, l, 1.0]);
        }
    }
    bundlebake::io::write_exr(path, &image(width, height, rgba)).unwrap();
}

/// `builder` under the map `f`, written next to the glTF and loaded through the real loader.
pub fn scene_with_map(
    mut builder: SceneBuilder,
    name: &str,
    size: (u32, u32),
    f: impl Fn(glam::Vec3) -> f32,
) -> Scene {
    let dir = temp_dir(name);
    let dir = dir.path();
    write_map(&dir.join("sky.exr"), size.0, size.1, f);
    builder.root_extra(
        "environment",
        serde_json::json!({ "map": "sky.exr", "intensity": 1.0 }),
    );
    let path = dir.join(format!("{name}.gltf"));
    builder.write_gltf(&path).unwrap();
    load(&path, &LoadOptions::default()).unwrap()
}

/// The same scene with every tessellated instance refined on the CPU (`n` × `n` per
/// triangle) and its material's tessellation removed: the oracle for the hardware stages.
pub fn refined_on_cpu(scene: &Scene, n: u32) -> Scene {
    let mut out = scene.clone();
    for instance in &mut out.instances {
        if let Some(t) = scene.materials[instance.material].tessellation {
            *instance = bundlebake::scene::tessellation::tessellate_on_cpu(
                instance,
                &t,
                &scene.height_maps,
                n,
            );
        }
    }
    for m in &mut out.materials {
        m.tessellation = None;
    }
    out
}

/// The reference's maps as images; only texels wholly inside the charts are compared (edge
/// texels' footprints differ between the two by construction).
pub fn reference_images(maps: &[bundlebake::reference::ReferenceMap]) -> Vec<Image> {
    maps.iter()
        .map(|m| {
            let rgba = (0..m.mean.len())
                .flat_map(|i| {
                    let [r, g, b] = m.mean[i].map(|v| v as f32);
                    let inside = m.covered[i] && m.uv_coverage[i] > 0.999;
                    [r, g, b, if inside { 1.0 } else { 0.0 }]
                })
                .collect();
            Image::new(m.width, m.height, rgba)
        })
        .collect()
}

/// Checks that the covered texels of `maps` (a convex scene under a white sky of radiance 1)
/// read 1: the mean within 1e-4 and every texel within 1e-3 (every line gathers exactly the
/// sky; the allowance is for other devices' rounding); returns the number of covered texels.
/// Until the line pass dropped fragments whose order vertex snapping may have swapped
/// (`order_unsure`, glsl/include/fragment.glsl), a line just past a crease or a faceted rim
/// got both faces' fragments face to face, and the two gathered each other's reflection
/// (0.5) instead of the sky: at 64 directions the box had 15 of 49,686 texels off by more
/// than 1 %, worst 5.6 %, the sphere 3 of 34,980. Now none is off at all.
pub fn check_reads_one(maps: &[Image]) -> usize {
    let cmp = Comparison::constant(maps, 1.0);
    let Deviation {
        mean,
        worst,
        texels,
    } = cmp.deviation();
    eprintln!("white sky: mean {mean:.6}, worst {worst:.2e} over {texels} texels");
    cmp.check(texels > 100, format!("only {texels} covered texels"));
    cmp.check(
        (mean - 1.0).abs() < 1e-4 && worst < 1e-3,
        format!("mean {mean}, worst texel off by {worst}"),
    );
    texels
}

/// Runs the `bundlebake` binary with `args` and the validation layer on; whether it
/// succeeded, and its stderr followed by its stdout.
pub fn run_bundlebake(args: &[&str]) -> (bool, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_bundlebake"))
        .args(args)
        .env("BUNDLEBAKE_VALIDATION", "1")
        .output()
        .expect("running bundlebake");
    let text =
        String::from_utf8_lossy(&out.stderr).into_owned() + &String::from_utf8_lossy(&out.stdout);
    (out.status.success(), text)
}
