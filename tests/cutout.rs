//! Cut-outs (`alphaMode: MASK`): a plane whose base colour texture is a 4 × 4 checker of
//! alpha 1 and 0 hangs over a floor ([`library::cutout_checker`]). Light must pass through
//! the open cells, in the bundles (sky light, against the CPU reference, which cuts the
//! same holes), in the shadow maps (a point light, against the analytic inverse-square law
//! through the open cells) and in the preview.

mod common;

use bundlebake::bake::Pass;
use bundlebake::reference::{reference, ReferenceSettings};
use bundlebake::scene::builder::SceneBuilder;
use bundlebake::scene::library::{
    self, cutout_open_at, CUTOUT_LAMP as LAMP, CUTOUT_PLANE_Y as PLANE_Y,
};
use bundlebake::scene::AlphaMode;
use glam::Vec3;

fn checker_scene(masked: bool, sky: f32, light: Option<f32>) -> SceneBuilder {
    library::cutout_checker(masked, sky, light)
}

/// White sky through the checker: the floor against the CPU reference (which cuts the same
/// holes), and far from what an opaque plane gives.
#[test]
fn sky_light_passes_through_the_open_cells_as_in_the_reference() {
    let scene = common::scene(&checker_scene(true, 1.0, None), "cutout_sky");
    assert!(matches!(scene.materials[0].alpha_mode, AlphaMode::Mask(c) if c.cutoff == 0.5));
    let settings = ReferenceSettings {
        samples_per_texel: 2048,
        ..Default::default()
    };
    let truth = common::reference_images(&reference(&scene, &settings).unwrap());
    let opaque = common::scene(&checker_scene(false, 1.0, None), "cutout_sky_opaque");
    let opaque_truth = common::reference_images(&reference(&opaque, &settings).unwrap());
    let floor_only = [0];
    let ignored = common::Comparison::reference(&opaque_truth, &truth)
        .only_maps(&floor_only)
        .relative_rmse();

    // Measured (lavapipe, 2048 directions, 128² bundles, 2048 paths a texel, 729 texels):
    // rel. RMSE 1.42 %, worst texel 5.0 %; 2.5 % at 512 directions (noise: it halves with 4×
    // the directions). An opaque plane is 27 % off.
    let out = common::bake_checked(&scene, &common::small(2048, 128));
    assert!(out.plan.runs(Pass::Cutouts), "the plan runs no cut-outs");
    let cmp = common::Comparison::reference(&out.lightmaps, &truth).only_maps(&floor_only);
    let rmse = cmp.relative_rmse();
    let common::Deviation { worst, texels, .. } = cmp.deviation();
    eprintln!("cut-out under the sky: floor rel. RMSE {rmse:.4}, worst {worst:.4} over {texels} texels; an opaque plane differs by {ignored:.4}");
    cmp.check(texels > 500, format!("only {texels} floor texels compared"));
    cmp.check(
        ignored > 0.2,
        format!(
            "an opaque plane changes the floor by only {ignored}: the test cannot see cut-outs"
        ),
    );
    cmp.check(
        rmse < 0.02,
        format!("floor relative RMSE {rmse} against the reference (> 2%)"),
    );
}

/// E/π of the lamp at floor point `p` when nothing is in the way.
fn lamp_expectation(p: Vec3, candela: f64) -> f64 {
    let d = LAMP - p;
    let r = d.length() as f64;
    candela * (d.y as f64 / r) / (r * r) / std::f64::consts::PI
}

/// Whether the segment from floor point `p` to the lamp passes an open cell.
fn sees_lamp(p: Vec3) -> bool {
    let t = (PLANE_Y - p.y) / (LAMP.y - p.y);
    let at = p + (LAMP - p) * t;
    cutout_open_at(at.x, at.z)
}

/// A point light over the checker: its shadow is the checker scaled 2× onto the floor (the
/// central 2 × 2 cells cover it).
/// Texels whose footprint probes all see the lamp get the inverse-square value within 1 %,
/// texels whose probes are all blocked get nothing.
#[test]
fn point_light_shines_through_the_open_cells_only() {
    let candela = 10.0;
    let scene = common::scene(&checker_scene(true, 0.0, Some(candela)), "cutout_lamp");
    let out = common::bake_checked(&scene, &common::small(1, 128));
    let lm = &out.lightmaps[0];
    let (mut lit, mut shadowed, mut worst, mut darkest_shadow) = (0, 0, 0.0f64, 0.0f32);
    let margin = 0.6 / 32.0 * 2.0;
    for y in 0..lm.height {
        for x in 0..lm.width {
            let Some(p) = common::texel_world_position(&scene, 0, x, y) else {
                continue;
            };
            let probes = [
                (0.0, 0.0),
                (margin, 0.0),
                (-margin, 0.0),
                (0.0, margin),
                (0.0, -margin),
            ];
            let seen = probes
                .iter()
                .filter(|&&(dx, dz)| sees_lamp(p + Vec3::new(dx, 0.0, dz)))
                .count();
            let got = lm.texel(x, y)[0];
            if seen == probes.len() {
                let e = lamp_expectation(p, candela as f64);
                worst = worst.max((got as f64 - e).abs() / e);
                lit += 1;
            } else if seen == 0 {
                darkest_shadow = darkest_shadow.max(got);
                shadowed += 1;
            }
        }
    }
    // Measured: 288 lit texels, worst below 5e-5; 288 shadowed, all exactly 0.
    eprintln!("cut-out under a lamp: {lit} lit texels, worst {worst:.4}; {shadowed} shadowed, largest {darkest_shadow:e}");
    assert!(
        lit > 200 && shadowed > 200,
        "{lit} lit, {shadowed} shadowed texels: the checker's shadow is not where it should be"
    );
    assert!(worst < 0.01, "a lit texel is off by {worst} (> 1%)");
    assert!(
        darkest_shadow == 0.0,
        "light in the checker's shadow: {darkest_shadow}"
    );
}

/// `alphaMode: BLEND` bakes as opaque, and the plan says so.
#[test]
fn blended_materials_bake_opaque_and_the_plan_names_them() {
    let dir = common::temp_dir("cutout_blend");
    let path = dir.path().join("blend.gltf");
    let mut json = checker_scene(false, 1.0, None).to_gltf_json();
    json["materials"][0]["alphaMode"] = "BLEND".into();
    std::fs::write(&path, serde_json::to_vec(&json).unwrap()).unwrap();
    let scene = bundlebake::scene::load(&path, &Default::default()).unwrap();
    assert_eq!(scene.materials[0].alpha_mode, AlphaMode::Blend);
    let plan = bundlebake::bake::BakePlan::new(&scene, &common::small(16, 64));
    let entry = plan.entry(Pass::Cutouts).unwrap();
    assert!(!entry.runs);
    assert!(
        entry
            .why
            .contains("'checker' (alphaMode BLEND) bake as opaque"),
        "{}",
        entry.why
    );
}

/// The preview discards cut-away fragments too: seen from straight above (a 30° view that
/// sees the plane's central 1.07 m and, through it, the floor's central 1.6 m), half the
/// view shows the plane (albedo × its map) and half the floor through the open cells, and
/// an opaque plane covers the whole view.
#[test]
fn the_preview_sees_the_floor_through_the_open_cells() {
    use bundlebake::io::Image;
    use bundlebake::render::{self, View};
    let view = View {
        eye: Vec3::new(0.0, 3.0, 0.0),
        forward: Vec3::NEG_Y,
        up: Vec3::Z,
        yfov: 30f32.to_radians(),
        znear: 0.01,
    };
    let ctx = common::context();
    // Light maps of constant E/π: 1 on the floor (albedo 0.5), 2 on the plane (albedo sRGB
    // 200 = 0.578, its texels' mean over their solid part).
    let constant = |side: u32, value: f32| {
        Image::new(
            side,
            side,
            [value, value, value, 1.0].repeat((side * side) as usize),
        )
    };
    let maps = [constant(32, 1.0), constant(16, 2.0)];
    let plane = 2.0 * ((200.0f32 / 255.0 + 0.055) / 1.055).powf(2.4);
    let shares = |masked: bool| {
        let scene = common::scene(&checker_scene(masked, 1.0, None), "cutout_preview");
        let picture = render::render(&ctx, &scene, &maps, &view, [128, 128]).unwrap();
        let near = |p: &[f32], v: f32| (p[0] - v).abs() < 0.01 * v;
        let pixels: Vec<&[f32]> = picture
            .rgba
            .chunks_exact(4)
            .filter(|p| p[3] > 0.0)
            .collect();
        let floor = pixels.iter().filter(|p| near(p, 0.5)).count() as f64;
        let solid = pixels.iter().filter(|p| near(p, plane)).count() as f64;
        let n = 128.0 * 128.0;
        (floor / n, solid / n)
    };
    let (floor, solid) = shares(true);
    let (opaque_floor, opaque_solid) = shares(false);
    assert!(
        ctx.validation_messages().is_empty(),
        "{:?}",
        ctx.validation_messages()
    );
    eprintln!("preview from above: floor {floor:.3}, plane {solid:.3}; opaque plane: floor {opaque_floor:.3}, plane {opaque_solid:.3}");
    // By the checker's symmetry about the view's centre, exactly half is open; measured
    // 0.500 and 0.500 (the rest are pixels on cell edges), the opaque plane 1.000.
    assert!(
        (floor - 0.5).abs() < 0.03 && (solid - 0.5).abs() < 0.03,
        "floor {floor}, plane {solid}"
    );
    assert!(
        opaque_floor == 0.0 && opaque_solid > 0.99,
        "opaque: floor {opaque_floor}, plane {opaque_solid}"
    );
}
