//! Direct light by light sampling: analytic irradiance from small sources, and what the
//! bake plan runs for it.

mod common;

use bundlebake::bake::{BakeOutput, BakeSettings, Pass};
use bundlebake::scene::builder::{
    box_faces, chart_quads, look_at_rotation, orient_quad, LightDesc, MaterialDesc, NodeDesc,
    SceneBuilder,
};
use bundlebake::scene::{library, Scene};
use glam::Vec3;

/// Floor texels within `radius` of the centre against radiance × F (RGB: the light is white).
fn small_emitter_comparison<'a>(
    scene: &Scene,
    out: &'a BakeOutput,
    radius: f32,
) -> common::Comparison<'a> {
    common::Comparison::per_texel(&out.lightmaps, |map, x, y| {
        let p = common::texel_world_position(scene, map, x, y)?;
        if map != 0 || p.y.abs() > 1e-4 || p.x.hypot(p.z) > radius {
            return None;
        }
        let expected = library::SMALL_EMITTER_RADIANCE as f64
            * library::parallel_square_form_factor(
                p.x as f64,
                p.z as f64,
                library::SMALL_EMITTER_SIDE as f64,
                library::SMALL_EMITTER_HEIGHT as f64,
            );
        Some([expected as f32; 3])
    })
}

/// The floor under a small emitter gets radiance × form factor from 64 light samples within
/// 2 %, while bundles alone, at ten times as many directions, are far noisier.
#[test]
fn small_emitter_direct_light_matches_the_form_factor() {
    let scene = common::scene(&library::small_emitter(64), "small_emitter");
    let samples = 64;
    let direct = common::bake_checked(
        &scene,
        &BakeSettings {
            light_samples: samples,
            ..common::small(1, 256)
        },
    );
    assert_eq!(direct.plan.running(), vec![Pass::DirectEmitters]);
    let direct_cmp = small_emitter_comparison(&scene, &direct, 0.8);
    let common::Deviation {
        worst: direct_worst,
        texels,
        ..
    } = direct_cmp.deviation();
    let direct_rms = direct_cmp.relative_rmse();

    let bundles = common::bake_checked(
        &scene,
        &BakeSettings {
            direct_light: false,
            ..common::small(10 * samples, 256)
        },
    );
    assert_eq!(bundles.plan.running(), vec![Pass::Bundles]);
    let bundle_cmp = small_emitter_comparison(&scene, &bundles, 0.8);
    let bundle_rms = bundle_cmp.relative_rmse();
    eprintln!(
        "small emitter, {texels} floor texels: light sampling ({samples} samples) relative RMSE {direct_rms:.4}, worst {direct_worst:.4}; bundles alone ({} directions) relative RMSE {bundle_rms:.4}, worst {:.4}",
        10 * samples,
        bundle_cmp.deviation().worst
    );
    direct_cmp.check(texels > 500, format!("{texels} texels"));
    direct_cmp.check(
        direct_worst < 0.02,
        format!("worst texel off by {direct_worst}"),
    );
    bundle_cmp.check(
        bundle_rms > 2.0 * direct_rms && bundle_rms > 0.02,
        format!("bundles alone at 10x the count: relative RMSE {bundle_rms} vs {direct_rms}"),
    );
}

const FLOOR_SIDE: f32 = 4.0;
const BOX_CENTRE: [f32; 3] = [0.8, 0.2, 0.0];
const BOX_HALF: f32 = 0.2;

/// A black 4 m floor with a black 0.4 m box on it, lit by `light` placed at `at` shining
/// towards `towards`; light map "punctual" of `res` texels.
fn punctual_scene(light: LightDesc, at: Vec3, towards: Vec3, res: u32) -> SceneBuilder {
    let floor = library::horizontal_square(FLOOR_SIDE, 0.0, Vec3::Y);
    let mut s = SceneBuilder::new();
    let black = s.material(MaterialDesc::diffuse("black", [0.0; 3]));
    let g = chart_quads(
        &[
            vec![floor],
            box_faces(Vec3::from(BOX_CENTRE), Vec3::splat(BOX_HALF)),
        ],
        res,
        library::GUTTER_TEXELS,
    )
    .unwrap();
    let floor = s.mesh(g[0].to_mesh("floor", black));
    let cube = s.mesh(g[1].to_mesh("box", black));
    s.node(NodeDesc::new("floor", Some(floor)).with_lightmap("punctual", res));
    s.node(NodeDesc::new("box", Some(cube)).with_lightmap("punctual", res));
    let up = if (towards - at).cross(Vec3::Z).length() > 1e-3 {
        Vec3::Z
    } else {
        Vec3::X
    };
    s.light(
        light,
        NodeDesc {
            translation: at.to_array(),
            rotation: look_at_rotation(at, towards, up),
            ..NodeDesc::new("lamp", None)
        },
    );
    s
}

/// Does the segment from `from` along `dir` (unit) for length `len` pass through the box?
fn hits_box(from: Vec3, dir: Vec3, len: f32) -> bool {
    let (lo, hi) = (
        Vec3::from(BOX_CENTRE) - BOX_HALF,
        Vec3::from(BOX_CENTRE) + BOX_HALF,
    );
    let inv = dir.recip();
    let (t0, t1) = ((lo - from) * inv, (hi - from) * inv);
    let near = t0.min(t1).max_element().max(0.0);
    let far = t0.max(t1).min_element().min(len);
    near <= far
}

/// Floor texels, split by shadow: (lit everywhere within a margin, dark everywhere within
/// it); texels on the shadow's edge or on the box are skipped. `to_light(p)` gives the unit
/// direction towards the light and its distance.
struct FloorTexels {
    lit: Vec<(glam::UVec2, Vec3)>,
    shadowed: Vec<glam::UVec2>,
}

fn classify_floor(scene: &Scene, to_light: impl Fn(Vec3) -> (Vec3, f32)) -> FloorTexels {
    let desc = &scene.lightmaps[0];
    let margin = 1.5 * FLOOR_SIDE / desc.width as f32;
    let mut out = FloorTexels {
        lit: Vec::new(),
        shadowed: Vec::new(),
    };
    for y in 0..desc.height {
        for x in 0..desc.width {
            let Some(p) = common::texel_world_position(scene, 0, x, y) else {
                continue;
            };
            if p.y.abs() > 1e-4 || p.x.abs() > 1.8 || p.z.abs() > 1.8 {
                continue;
            }
            let probes = [
                Vec3::ZERO,
                Vec3::new(margin, 0.0, 0.0),
                Vec3::new(-margin, 0.0, 0.0),
                Vec3::new(0.0, 0.0, margin),
                Vec3::new(0.0, 0.0, -margin),
            ];
            let blocked = probes
                .iter()
                .filter(|&&o| {
                    let (dir, len) = to_light(p + o);
                    hits_box(p + o, dir, len)
                })
                .count();
            let inside_box_footprint = (p.x - BOX_CENTRE[0]).abs() < BOX_HALF + margin
                && (p.z - BOX_CENTRE[2]).abs() < BOX_HALF + margin;
            if blocked == 0 && !inside_box_footprint {
                out.lit.push((glam::UVec2::new(x, y), p));
            } else if blocked == probes.len() && !inside_box_footprint {
                out.shadowed.push(glam::UVec2::new(x, y));
            }
        }
    }
    out
}

/// Checks lit texels against `expected(p)` (E/π) within `tolerance` and shadowed ones are 0.
fn check_floor(
    name: &str,
    out: &BakeOutput,
    texels: &FloorTexels,
    expected: impl Fn(Vec3) -> f64,
    tolerance: f64,
) {
    let lm = &out.lightmaps[0];
    let mut worst = 0.0f64;
    let mut checked = 0;
    for (t, p) in &texels.lit {
        let e = expected(*p);
        if e <= 0.0 {
            continue;
        }
        let got = lm.texel(t.x, t.y)[0] as f64;
        worst = worst.max((got - e).abs() / e);
        checked += 1;
    }
    let darkest_shadow = texels
        .shadowed
        .iter()
        .map(|t| lm.texel(t.x, t.y)[0])
        .fold(0.0f32, f32::max);
    eprintln!(
        "{name}: {checked} lit floor texels, worst relative error {worst:.4}; {} shadowed texels, largest value {darkest_shadow:e}",
        texels.shadowed.len()
    );
    // The same texels as images, for a failed check: lit ones against `expected`, shadowed
    // ones against 0.
    let wanted: std::collections::HashMap<(u32, u32), f32> = texels
        .lit
        .iter()
        .map(|(t, p)| ((t.x, t.y), expected(*p) as f32))
        .chain(texels.shadowed.iter().map(|t| ((t.x, t.y), 0.0)))
        .collect();
    let cmp = common::Comparison::per_texel(&out.lightmaps, |map, x, y| {
        (map == 0).then(|| wanted.get(&(x, y)).map(|&e| [e; 3]))?
    });
    cmp.check(
        checked > 1000,
        format!("{name}: only {checked} lit texels checked"),
    );
    cmp.check(
        worst < tolerance,
        format!("{name}: worst relative error {worst}"),
    );
    cmp.check(
        texels.shadowed.len() > 30,
        format!("{name}: no shadow to check"),
    );
    cmp.check(
        darkest_shadow == 0.0,
        format!("{name}: light inside the box's shadow: {darkest_shadow}"),
    );
}

const LAMP: [f32; 3] = [0.0, 2.0, 0.0];

fn point_expectation(p: Vec3, candela: f64) -> f64 {
    let d = Vec3::from(LAMP) - p;
    let r = d.length() as f64;
    candela * (d.y as f64 / r) / (r * r) / std::f64::consts::PI
}

fn to_lamp(p: Vec3) -> (Vec3, f32) {
    let d = Vec3::from(LAMP) - p;
    (d.normalize(), d.length())
}

/// A point light: E/π = I cos θ / (π d²) on the floor within 1 %, zero in the box's shadow.
#[test]
fn point_light_gives_inverse_square_cosine_irradiance_and_a_sharp_shadow() {
    let candela = 25.0;
    let scene = common::scene(
        &punctual_scene(
            LightDesc::point("lamp", [1.0; 3], candela),
            Vec3::from(LAMP),
            Vec3::ZERO,
            128,
        ),
        "point_light",
    );
    let out = common::bake_checked(&scene, &common::small(1, 256));
    assert_eq!(out.plan.running(), vec![Pass::Punctual]);
    let texels = classify_floor(&scene, to_lamp);
    check_floor(
        "point light",
        &out,
        &texels,
        |p| point_expectation(p, candela as f64),
        0.01,
    );
}

/// A spot light (inner 20°, outer 30°): the point-light value inside the inner cone, exactly
/// zero outside the outer one.
#[test]
fn spot_light_is_full_inside_its_inner_cone_and_dark_outside_its_outer_cone() {
    let candela = 25.0;
    let (inner, outer) = (20f32.to_radians(), 30f32.to_radians());
    let scene = common::scene(
        &punctual_scene(
            LightDesc::spot("spot", [1.0; 3], candela, inner, outer),
            Vec3::from(LAMP),
            Vec3::ZERO,
            128,
        ),
        "spot_light",
    );
    let out = common::bake_checked(&scene, &common::small(1, 256));
    let lm = &out.lightmaps[0];
    let texels = classify_floor(&scene, to_lamp);
    let (mut inside, mut outside, mut worst, mut brightest_outside) = (0, 0, 0.0f64, 0.0f32);
    for (t, p) in &texels.lit {
        let angle = (Vec3::from(LAMP) - *p).angle_between(Vec3::Y);
        let got = lm.texel(t.x, t.y)[0];
        // A texel spans about 0.9° seen from the lamp: keep clear of the cone edges.
        if angle < inner - 0.02 {
            let e = point_expectation(*p, candela as f64);
            worst = worst.max((got as f64 - e).abs() / e);
            inside += 1;
        } else if angle > outer + 0.02 {
            brightest_outside = brightest_outside.max(got);
            outside += 1;
        }
    }
    eprintln!("spot light: {inside} texels inside the inner cone, worst relative error {worst:.4}; {outside} outside the outer cone, brightest {brightest_outside:e}");
    assert!(
        inside > 300 && outside > 1000,
        "{inside} inside, {outside} outside"
    );
    assert!(worst < 0.01, "worst relative error {worst}");
    assert_eq!(brightest_outside, 0.0);
}

/// A directional light of 3 lux from an oblique direction: E/π = 3 cos θ / π, and the box's
/// shadow is dark.
#[test]
fn directional_light_gives_cosine_irradiance_and_a_sharp_shadow() {
    let lux = 3.0;
    let direction = Vec3::new(-0.5, -1.0, 0.3).normalize();
    let scene = common::scene(
        &punctual_scene(
            LightDesc::directional("sun", [1.0; 3], lux),
            Vec3::new(0.0, 3.0, 0.0),
            Vec3::new(0.0, 3.0, 0.0) + direction,
            128,
        ),
        "directional_light",
    );
    let out = common::bake_checked(&scene, &common::small(1, 256));
    let texels = classify_floor(&scene, |_| (-direction, 100.0));
    let expected = (lux * -direction.y) as f64 / std::f64::consts::PI;
    check_floor("directional light", &out, &texels, |_| expected, 0.01);
}

/// A sun 5° above the horizon behind a 0.1 m zero-thickness wall across a black floor: the
/// wall's shadow on the floor is 0.1 / tan 5° = 1.14 m long. Every floor row across the light
/// must be dark over that length within 1.5 texels (the shadow map's pixels, 1 texel on the
/// floor at this grazing angle, and the texel grid). A shadow lookup from a point moved along
/// the normal instead of towards the light sees over the wall's top edge sooner, by the move
/// over tan 5°: half a texel gave a shadow 5.7 texels short (the Cornell box's tall-block
/// penumbra on the red wall read 18-70 % dark the same way, against the CPU reference).
#[test]
fn grazing_sun_casts_a_shadow_of_the_analytic_length() {
    const RES: u32 = 128;
    let (wall_x, wall_height, elevation) = (-1.5f32, 0.1f32, 5.0f32.to_radians());
    let mut s = SceneBuilder::new();
    let black = s.material(MaterialDesc::diffuse("black", [0.0; 3]));
    let floor = library::horizontal_square(FLOOR_SIDE, 0.0, Vec3::Y);
    let wall = orient_quad(
        [
            Vec3::new(wall_x, 0.0, -1.0),
            Vec3::new(wall_x, 0.0, 1.0),
            Vec3::new(wall_x, wall_height, 1.0),
            Vec3::new(wall_x, wall_height, -1.0),
        ],
        -Vec3::X,
    );
    let g = chart_quads(&[vec![floor], vec![wall]], RES, library::GUTTER_TEXELS).unwrap();
    let floor = s.mesh(g[0].to_mesh("floor", black));
    let wall = s.mesh(g[1].to_mesh("wall", black));
    s.node(NodeDesc::new("floor", Some(floor)).with_lightmap("sun", RES));
    s.node(NodeDesc::new("wall", Some(wall)).with_lightmap("sun", RES));
    // Light travelling along +x and down.
    let travel = Vec3::new(elevation.cos(), -elevation.sin(), 0.0);
    let at = Vec3::new(0.0, 3.0, 0.0);
    s.light(
        LightDesc::directional("sun", [1.0; 3], 1.0),
        NodeDesc {
            translation: at.to_array(),
            rotation: look_at_rotation(at, at + travel, Vec3::Z),
            ..NodeDesc::new("sun", None)
        },
    );
    let scene = common::scene(&s, "grazing_sun");
    // Fine shadow-map pixels (0.9 texel on the floor at 5°), so that what is measured is
    // where the shadow test looks from, not the map's resolution.
    let settings = BakeSettings {
        shadow_res: Some(2048),
        ..common::small(1, 64)
    };
    let out = common::bake_checked(&scene, &settings);
    let lit = elevation.sin() as f64 / std::f64::consts::PI;
    let lm = &out.lightmaps[0];
    // Floor texels behind the middle of the wall: dark where the analytic shadow covers the
    // texel's centre; those that disagree must lie within 1.5 texels of the shadow's tip,
    // and the shadow's mean length must be right within half a texel.
    let texel = bundlebake::bake::windows::texel_size(&scene, 0).unwrap();
    let tip = wall_x + wall_height / elevation.tan();
    let (mut checked, mut dark, mut expected_dark, mut worst) = (0, 0i64, 0i64, 0.0f32);
    for y in 0..RES {
        for x in 0..RES {
            let Some(p) = common::texel_world_position(&scene, 0, x, y) else {
                continue;
            };
            // Texels touching the wall's foot are left to the zero-thickness tests.
            if p.y.abs() > 1e-4 || p.z.abs() > 0.8 || p.x < wall_x + 2.0 * texel || p.x > 1.8 {
                continue;
            }
            checked += 1;
            let is_dark = (lm.texel(x, y)[0] as f64) < 0.5 * lit;
            let in_shadow = p.x < tip;
            dark += is_dark as i64;
            expected_dark += in_shadow as i64;
            if is_dark != in_shadow {
                worst = worst.max((p.x - tip).abs() / texel);
            }
        }
    }
    let rows = 1.6 / texel;
    let shift = (dark - expected_dark) as f32 / rows;
    eprintln!(
        "grazing sun: {checked} floor texels, shadow {:.2} texels long; measured {shift:+.2} texels longer on average, disagreeing texels up to {worst:.2} texels from its tip",
        (tip - wall_x) / texel
    );
    assert!(checked > 1000, "only {checked} floor texels checked");
    assert!(
        shift.abs() <= 0.5,
        "the shadow is {shift:+.2} texels longer than 0.1 / tan 5°"
    );
    assert!(
        worst <= 1.5,
        "a texel {worst:.2} texels from the shadow's tip is on the wrong side"
    );
}
