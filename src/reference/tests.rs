//! The reference against closed forms (open sky, furnace, form factors), its noise against
//! its own standard errors, and its parts (footprints, clipping, sampling) on their own.

use std::f64::consts::PI;

use glam::DVec2;

use super::footprint::clip_to_texel;
use super::sampling::{area, cosine_direction, Rng};
use super::tracer::Surface;
use super::*;
use crate::scene::builder::{chart_quads, orient_quad, MaterialDesc, NodeDesc, SceneBuilder};
use crate::scene::library::{self, GUTTER_TEXELS};
use crate::scene::{lightmap, load, LoadOptions};

/// Writes `builder` as glTF and loads it back through the real loader.
fn scene(builder: &SceneBuilder, tag: &str) -> Scene {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos();
    let dir = std::env::temp_dir().join(format!(
        "bundlebake-reference-{tag}-{}-{nanos}",
        std::process::id()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{tag}.gltf"));
    builder.write_gltf(&path).unwrap();
    let scene = load(&path, &LoadOptions::default()).unwrap();
    std::fs::remove_dir_all(&dir).ok();
    scene
}

/// The seed of every test that does not vary it.
const SEED: u64 = 1;

fn settings(samples_per_texel: u32, seed: u64) -> ReferenceSettings {
    ReferenceSettings {
        samples_per_texel,
        seed,
        ..Default::default()
    }
}

/// The footprint of one map of `scene`, as the estimator builds it.
fn footprint(scene: &Scene, map: usize) -> (Footprint, Vec<Surface>) {
    let lighting = Lighting::of_scene(scene);
    let tracer = Tracer::new(scene, &lighting, 0).unwrap();
    let lm = &scene.lightmaps[map];
    let fp = Footprint::build(&tracer.surfaces, map, lm.width, lm.height);
    (fp, tracer.surfaces)
}

/// The area-weighted mean of `f` over a texel's footprint, by the centroid rule on each
/// piece cut into `n²` similar triangles (exact for linear `f`, O(h²/n²) otherwise).
fn footprint_mean(fp: &Footprint, texel: usize, f: impl Fn(DVec3) -> f64) -> f64 {
    let n = 8;
    let mut sum = 0.0;
    for piece in fp.pieces(texel) {
        let [a, b, c] = piece.corners;
        let (e1, e2) = ((b - a) / n as f64, (c - a) / n as f64);
        let piece_area = area(&piece.corners);
        let mut acc = 0.0;
        for i in 0..n {
            for j in 0..n - i {
                let p = a + e1 * i as f64 + e2 * j as f64;
                acc += f(p + (e1 + e2) / 3.0);
                if i + j + 1 < n {
                    acc += f(p + (e1 + e2) * (2.0 / 3.0));
                }
            }
        }
        sum += acc / (n * n) as f64 * piece_area;
    }
    sum / fp.area(texel)
}

fn centroid(fp: &Footprint, texel: usize) -> DVec3 {
    let mut c = DVec3::ZERO;
    for p in fp.pieces(texel) {
        c += (p.corners[0] + p.corners[1] + p.corners[2]) / 3.0 * area(&p.corners);
    }
    c / fp.area(texel)
}

/// Mean of one channel over the covered texels, its standard error (texels are
/// independent; channels of one texel are not, so they are not pooled) and the count.
fn pooled(map: &ReferenceMap, channel: usize) -> (f64, f64, usize) {
    let (mut sum, mut var, mut n) = (0.0, 0.0, 0usize);
    for i in (0..map.mean.len()).filter(|&i| map.covered[i]) {
        sum += map.mean[i][channel];
        var += map.std_error[i][channel].powi(2);
        n += 1;
    }
    let n_f = n as f64;
    (sum / n_f, var.sqrt() / n_f, n)
}

/// Deviations of per-texel estimates from their expected values, in standard errors.
#[derive(Default)]
struct Deviations {
    sum: f64,
    var: f64,
    z2: f64,
    worst: f64,
    n: usize,
}

impl Deviations {
    fn add(&mut self, estimate: f64, se: f64, expected: f64, what: impl Fn() -> String) {
        let z = (estimate - expected) / se;
        assert!(
            z.abs() < 5.0,
            "{}: {estimate} ± {se}, expected {expected} ({z:.1} standard errors)",
            what()
        );
        self.sum += estimate - expected;
        self.var += se * se;
        self.z2 += z * z;
        self.worst = self.worst.max(z.abs());
        self.n += 1;
    }

    /// The mean deviation within 3 of its standard errors (the sharp test for bias),
    /// the spread of z about 1 (errors honest, nothing locally wrong), and no texel past
    /// 5 (checked in `add`; with ~100 texels a 3-4σ texel now and then is chance).
    fn check(&self, what: &str) {
        let pooled = self.sum / self.var.sqrt();
        let rms = (self.z2 / self.n as f64).sqrt();
        eprintln!(
            "{what}: {} texels, pooled z {pooled:.2}, rms z {rms:.2}, worst |z| {:.2}",
            self.n, self.worst
        );
        assert!(
            pooled.abs() < 3.0,
            "{what}: pooled deviation {pooled:.2} standard errors"
        );
        assert!((0.7..1.3).contains(&rms), "{what}: rms z {rms:.2}");
    }
}

#[test]
fn open_sky_is_exactly_one() {
    let s = scene(&library::open_sky(16), "open_sky");
    let maps = reference(&s, &settings(8, 1)).unwrap();
    let map = &maps[0];
    let covered = map.covered.iter().filter(|&&c| c).count();
    assert!(covered > 100, "{covered} texels covered");
    for i in (0..map.mean.len()).filter(|&i| map.covered[i]) {
        for c in 0..3 {
            assert!(
                (map.mean[i][c] - 1.0).abs() < 1e-12 && map.std_error[i][c] < 1e-12,
                "texel {i}: {:?} ± {:?}",
                map.mean[i],
                map.std_error[i]
            );
        }
    }
}

fn check_furnace(albedo: f32, samples: u32, tolerance: f64) {
    let expected = 1.0 / (1.0 - f64::from(albedo));
    let s = scene(&library::furnace(albedo, 1.0, 32), "furnace");
    let map = &reference(&s, &settings(samples, SEED)).unwrap()[0];
    let (mean, se, texels) = pooled(map, 0);
    eprintln!(
        "furnace albedo {albedo}: {mean:.5} ± {se:.5} over {texels} texels (expected {expected})"
    );
    assert!(
        (mean - expected).abs() < 3.0 * se,
        "{mean} ± {se}: more than 3 standard errors from {expected}"
    );
    assert!(
        (mean - expected).abs() < tolerance * expected,
        "{mean}: more than {tolerance} from {expected}"
    );
    // And no texel far out (edges and corners included).
    for i in (0..map.mean.len()).filter(|&i| map.covered[i]) {
        let z = (map.mean[i][0] - expected) / map.std_error[i][0];
        assert!(
            z.abs() < 5.0,
            "texel {i}: {:?} ± {:?}",
            map.mean[i],
            map.std_error[i]
        );
    }
}

#[test]
fn furnace_half_albedo_is_two() {
    check_furnace(0.5, 64, 0.01);
}

#[test]
fn furnace_high_albedo_is_ten() {
    check_furnace(0.9, 128, 0.02);
}

#[test]
fn occluder_shadow_matches_form_factor() {
    let s = scene(&library::occluder(64), "occluder");
    let map = &reference(&s, &settings(256, SEED)).unwrap()[0];
    let (fp, _) = footprint(&s, 0);
    let mut dev = Deviations::default();
    for t in (0..fp.texels()).filter(|&t| map.covered[t]) {
        let c = centroid(&fp, t);
        if c.y.abs() > 1e-6 || c.x.abs() > 0.7 || c.z.abs() > 0.7 {
            continue; // the occluder itself, or floor away from the shadow
        }
        let expected = footprint_mean(&fp, t, |p| 1.0 - library::occluder_form_factor(p.x, p.z));
        dev.add(map.mean[t][1], map.std_error[t][1], expected, || {
            format!("texel {t} at {c}")
        });
    }
    assert!(dev.n > 100, "{} texels under the occluder", dev.n);
    dev.check("occluder");
}

/// Form factor from a point with normal `n` to a planar polygon, by Lambert's contour
/// integral: `1/(2π) |Σ γ_i n · (r_i × r_{i+1}) / |r_i × r_{i+1}||`.
fn polygon_form_factor(p: DVec3, n: DVec3, polygon: &[DVec3]) -> f64 {
    let mut sum = 0.0;
    for i in 0..polygon.len() {
        let a = (polygon[i] - p).normalize();
        let b = (polygon[(i + 1) % polygon.len()] - p).normalize();
        let cross = a.cross(b);
        sum += a.dot(b).clamp(-1.0, 1.0).acos() * n.dot(cross.normalize());
    }
    sum.abs() / (2.0 * PI)
}

#[test]
fn emissive_quad_matches_polygon_form_factor() {
    let radiance = [3.0f32, 2.0, 1.0];
    let (side, height) = (0.5f32, 1.0f32);
    let square = |h: f32, y: f32, towards: Vec3| {
        orient_quad(
            [
                Vec3::new(-h, y, -h),
                Vec3::new(h, y, -h),
                Vec3::new(h, y, h),
                Vec3::new(-h, y, h),
            ],
            towards,
        )
    };
    use glam::Vec3;
    let floor_quad = square(1.0, 0.0, Vec3::Y);
    let light_quad = square(0.5 * side, height, -Vec3::Y);
    let mut b = SceneBuilder::new();
    let black = b.material(MaterialDesc::diffuse("floor", [0.0; 3]));
    let lamp = b.material(MaterialDesc::emissive("lamp", [0.0; 3], radiance));
    let g = chart_quads(&[vec![floor_quad], vec![light_quad]], 32, GUTTER_TEXELS).unwrap();
    let floor = b.mesh(g[0].to_mesh("floor", black));
    let light = b.mesh(g[1].to_mesh("light", lamp));
    b.node(NodeDesc::new("floor", Some(floor)).with_lightmap("lamp", 32));
    b.node(NodeDesc::new("light", Some(light)).with_lightmap("lamp", 32));
    let s = scene(&b, "lamp");
    let map = &reference(&s, &settings(32, SEED)).unwrap()[0];
    let (fp, _) = footprint(&s, 0);
    let corners: Vec<DVec3> = light_quad.iter().map(|v| v.as_dvec3()).collect();
    let mut dev = Deviations::default();
    let mut worst_noise: f64 = 0.0;
    for t in (0..fp.texels()).filter(|&t| map.covered[t]) {
        let c = centroid(&fp, t);
        if c.y.abs() > 1e-6 || c.x.abs() > 0.6 || c.z.abs() > 0.6 {
            continue;
        }
        let f = footprint_mean(&fp, t, |p| polygon_form_factor(p, DVec3::Y, &corners));
        let expected = f * f64::from(radiance[0]);
        let (m, se) = (map.mean[t][0], map.std_error[t][0]);
        dev.add(m, se, expected, || format!("texel {t} at {c}"));
        // Uniform points on the lamp leave up to ~30 % noise per sample off-centre
        // (cos·cos/d² varies across it); cosine sampling alone would leave ~400 % where
        // F ≈ 0.05.
        worst_noise = worst_noise.max(se / expected);
        // Black surfaces: every channel carries the same paths, scaled by the radiance.
        for ch in 1..3 {
            let ratio = map.mean[t][ch] / m;
            let want = f64::from(radiance[ch]) / f64::from(radiance[0]);
            assert!(
                (ratio - want).abs() < 1e-9,
                "texel {t}: channel {ch} ratio {ratio}"
            );
        }
    }
    eprintln!("emissive quad: worst relative standard error {worst_noise:.4} (32 samples)");
    assert!(dev.n > 50, "{} floor texels under the lamp", dev.n);
    assert!(worst_noise < 0.06, "NEE noise {worst_noise}");
    dev.check("emissive quad");
}

#[test]
fn standard_error_is_honest() {
    let mut s = scene(&library::cornell_box(), "cornell_honest");
    s.lightmaps[0].width = 24;
    s.lightmaps[0].height = 24;
    let seeds = 6;
    let maps: Vec<ReferenceMap> = (0..seeds)
        .map(|seed| reference(&s, &settings(32, 100 + seed)).unwrap().remove(0))
        .collect();
    let (mut spread, mut reported, mut n) = (0.0, 0.0, 0);
    for t in (0..maps[0].mean.len()).filter(|&t| maps[0].covered[t]) {
        for c in 0..3 {
            let mean = maps.iter().map(|m| m.mean[t][c]).sum::<f64>() / seeds as f64;
            spread += maps
                .iter()
                .map(|m| (m.mean[t][c] - mean).powi(2))
                .sum::<f64>()
                / (seeds - 1) as f64;
            reported += maps.iter().map(|m| m.std_error[t][c].powi(2)).sum::<f64>() / seeds as f64;
            n += 1;
        }
    }
    let ratio = (spread / reported).sqrt();
    eprintln!("std error honesty: spread / reported = {ratio:.3} over {n} texel channels");
    assert!(n > 300);
    assert!((1.0 / 1.5..1.5).contains(&ratio), "ratio {ratio}");
}

#[test]
fn same_seed_same_map_other_seed_other_map() {
    let s = scene(&library::occluder(16), "occluder_seeds");
    let a = reference(&s, &settings(16, 5)).unwrap();
    let b = reference(&s, &settings(16, 5)).unwrap();
    let c = reference(&s, &settings(16, 6)).unwrap();
    assert_eq!(a[0].mean, b[0].mean);
    assert_eq!(a[0].std_error, b[0].std_error);
    assert_ne!(a[0].mean, c[0].mean);
}

#[test]
fn footprints_cover_exactly_the_triangles() {
    let mut s = scene(&library::cornell_box(), "cornell_footprint");
    for res in [256, 37] {
        s.lightmaps[0].width = res;
        s.lightmaps[0].height = res;
        let (fp, surfaces) = footprint(&s, 0);
        // Every triangle's world area is shared out among the texels, none lost or doubled.
        let mut per_surface = vec![0.0; surfaces.len()];
        for p in &fp.pieces {
            per_surface[p.surface as usize] += area(&p.corners);
        }
        for (i, surf) in surfaces.iter().enumerate() {
            let a = area(&surf.p);
            assert!(
                (per_surface[i] - a).abs() < 1e-9 * a,
                "res {res}, triangle {i}: {} of {a}",
                per_surface[i]
            );
        }
        // Texels with area are a subset of the baker's conservative coverage; at full
        // resolution the charts are disjoint, so no texel is more than covered.
        let mask = &lightmap::coverage(&s).unwrap()[0];
        for (t, &covered) in mask.iter().enumerate() {
            if fp.area(t) > 0.0 {
                assert!(covered, "res {res}: texel {t} has area but is not covered");
            }
            if res == 256 {
                assert!(
                    fp.uv_coverage[t] <= 1.0 + 1e-9,
                    "texel {t}: {}",
                    fp.uv_coverage[t]
                );
            }
        }
    }
}

#[test]
fn clipping_keeps_the_part_inside_the_texel() {
    let t = [
        DVec2::new(0.5, 0.5),
        DVec2::new(2.5, 0.5),
        DVec2::new(0.5, 2.5),
    ];
    let poly = clip_to_texel(&t, 0, 0);
    let area: f64 = (1..poly.len() - 1)
        .map(|k| 0.5 * (poly[k] - poly[0]).perp_dot(poly[k + 1] - poly[0]))
        .sum();
    assert!((area - 0.25).abs() < 1e-15, "{area}: {poly:?}");
    // Beyond the hypotenuse x + y = 3: texel (1, 1) keeps the corner x + y < 3.
    let poly = clip_to_texel(&t, 1, 1);
    let area: f64 = (1..poly.len() - 1)
        .map(|k| 0.5 * (poly[k] - poly[0]).perp_dot(poly[k + 1] - poly[0]))
        .sum();
    assert!((area - 0.5).abs() < 1e-15, "{area}: {poly:?}");
    assert!(clip_to_texel(&t, 2, 2).is_empty());
}

#[test]
fn cosine_directions_have_the_right_moments() {
    // E[cos θ] = 2/3 and E[cos² θ] = 1/2 for density cos θ / π; the tangent part averages out.
    let mut rng = Rng::new(9, 0);
    let n = DVec3::new(0.3, -0.5, 0.8).normalize();
    let (mut c1, mut c2, mut t) = (0.0, 0.0, DVec3::ZERO);
    let count = 200_000;
    for _ in 0..count {
        let d = cosine_direction(n, rng.f64(), rng.f64());
        let c = d.dot(n);
        assert!(c > 0.0 && (d.length() - 1.0).abs() < 1e-12);
        c1 += c;
        c2 += c * c;
        t += d - n * c;
    }
    let k = count as f64;
    assert!((c1 / k - 2.0 / 3.0).abs() < 3e-3, "{}", c1 / k);
    assert!((c2 / k - 0.5).abs() < 3e-3, "{}", c2 / k);
    assert!((t / k).length() < 5e-3, "{}", t / k);
}

#[test]
fn compare_reports_relative_error_and_noise() {
    let map = ReferenceMap {
        width: 2,
        height: 1,
        mean: vec![[1.0; 3], [3.0; 3]],
        std_error: vec![[0.1; 3], [0.1; 3]],
        covered: vec![true, true],
        uv_coverage: vec![1.0, 1.0],
    };
    let exact = compare(&[[1.0; 3], [3.0; 3]], &map).unwrap();
    assert_eq!(exact.rel_rmse, 0.0);
    assert!((exact.reference_noise_rel_rmse - 0.05).abs() < 1e-12);
    assert_eq!(exact.texels, 2);
    let off = compare(&[[1.2; 3], [2.8; 3]], &map).unwrap();
    assert!((off.rel_rmse - 0.1).abs() < 1e-6, "{off:?}");
    assert!(compare(&[[1.0; 3]], &map).is_err());
}

/// One quick throughput measurement: `cargo test --release --lib reference -- --ignored
/// --nocapture`.
#[test]
#[ignore]
fn cornell_throughput() {
    let s = scene(&library::cornell_box(), "cornell_speed");
    let samples = 32;
    let start = std::time::Instant::now();
    let map = &reference(&s, &settings(samples, 7)).unwrap()[0];
    let seconds = start.elapsed().as_secs_f64();
    let texels = map.covered.iter().filter(|&&c| c).count();
    let rate = (texels as u64 * u64::from(samples)) as f64 / seconds;
    let (mean, se, _) = pooled(map, 1);
    eprintln!(
        "cornell {}²: {texels} texels x {samples} samples in {seconds:.2} s = {rate:.0} samples·texels/s on {} threads (green E/π {mean:.4} ± {se:.4})",
        map.width,
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
}
