//! Cut-outs (`alphaMode: MASK`): a plane whose base colour texture is a 4 × 4 checker of
//! alpha 1 and 0 hangs over a floor. Light must pass through the open cells, in the bundles
//! (sky light, against the CPU reference, which cuts the same holes) and in the shadow maps
//! (a point light, against the analytic inverse-square law through the open cells).

mod common;

use bundlebake::bake::Pass;
use bundlebake::reference::{reference, ReferenceSettings};
use bundlebake::scene::builder::{chart_quads, LightDesc, MaterialDesc, NodeDesc, SceneBuilder};
use bundlebake::scene::library::GUTTER_TEXELS;
use bundlebake::scene::AlphaMode;
use glam::Vec3;

/// Height of the checker plane over the floor, and of the lamp over the floor.
const PLANE_Y: f32 = 1.0;
const LAMP: Vec3 = Vec3::new(0.0, 2.0, 0.0);
/// The checker plane spans [-1, 1]² in x and z, over the whole floor; cells are 0.5 wide.
const PLANE_HALF: f32 = 1.0;
const CELLS: u32 = 4;

/// Whether the checker cell at plane point (x, z) is open (alpha 0). TEXCOORD_0 is
/// u = (x + 1) / 2, v = (z + 1) / 2, so cell (i, j) holds texture pixel (i, j); even cells are solid.
fn open_at(x: f32, z: f32) -> bool {
    let u = x / (2.0 * PLANE_HALF) + 0.5;
    let v = z / (2.0 * PLANE_HALF) + 0.5;
    if !(0.0..1.0).contains(&u) || !(0.0..1.0).contains(&v) {
        return true; // beside the plane
    }
    let (i, j) = ((u * CELLS as f32) as u32, (v * CELLS as f32) as u32);
    (i + j) % 2 == 1
}

/// Floor (2 × 2, albedo 0.5, facing up) under the checker plane (albedo sRGB 200, linear
/// 0.58, facing up, so the floor sees its black back side), each with its own light map; `masked` false gives
/// the same plane opaque. `light` adds a point light at [`LAMP`].
fn checker_scene(masked: bool, sky: f32, light: Option<f32>) -> SceneBuilder {
    let mut s = SceneBuilder::new();
    let mut rgba = Vec::new();
    for j in 0..CELLS {
        for i in 0..CELLS {
            let solid = (i + j) % 2 == 0;
            rgba.extend([200, 200, 200, if solid { 255 } else { 0 }]);
        }
    }
    let checker = s.rgba_texture(CELLS, CELLS, &rgba);
    let plane_m = s.material(MaterialDesc {
        base_color_texture: Some(checker),
        alpha_cutoff: masked.then_some(0.5),
        ..MaterialDesc::diffuse("checker", [1.0; 3])
    });
    let floor_m = s.material(MaterialDesc::diffuse("floor", [0.5; 3]));
    let quad = |y: f32, h: f32| {
        [
            Vec3::new(-h, y, h),
            Vec3::new(h, y, h),
            Vec3::new(h, y, -h),
            Vec3::new(-h, y, -h),
        ]
    };
    let floor = chart_quads(&[vec![quad(0.0, 1.0)]], 32, GUTTER_TEXELS).expect("chart fits");
    let plane =
        chart_quads(&[vec![quad(PLANE_Y, PLANE_HALF)]], 16, GUTTER_TEXELS).expect("chart fits");
    let mut plane_mesh = plane[0].to_mesh("checker", plane_m);
    plane_mesh.uv0 = Some(
        plane_mesh
            .positions
            .iter()
            .map(|p| {
                [
                    p[0] / (2.0 * PLANE_HALF) + 0.5,
                    p[2] / (2.0 * PLANE_HALF) + 0.5,
                ]
            })
            .collect(),
    );
    let floor_mesh = s.mesh(floor[0].to_mesh("floor", floor_m));
    let plane_mesh = s.mesh(plane_mesh);
    s.node(NodeDesc::new("floor", Some(floor_mesh)).with_lightmap("floor", 32));
    s.node(NodeDesc::new("checker", Some(plane_mesh)).with_lightmap("checker", 16));
    if sky > 0.0 {
        s.environment([sky; 3]);
    }
    if let Some(candela) = light {
        s.light(
            LightDesc::point("lamp", [1.0; 3], candela),
            NodeDesc {
                translation: LAMP.to_array(),
                ..NodeDesc::new("lamp", None)
            },
        );
    }
    s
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
    open_at(at.x, at.z)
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
