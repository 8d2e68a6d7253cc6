//! Tests of environment-map loading, lookup and the `.hdr`/`.exr` readers.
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
