//! Scenes built to break a specific assumption of the baker (no closed form; each doc comment
//! says what it tests).

use glam::Vec3;

use super::{horizontal_square, GUTTER_TEXELS};
use crate::scene::builder::{box_faces, chart_quads, MaterialDesc, NodeDesc, SceneBuilder};

/// A 1 m box (albedo 0.5, light map `"box"` of 32²) `lift` above the centre of an upward
/// `ground`-metre square of albedo `ground_albedo` (light map `"ground"` of 32²); no
/// environment (set one). Its box texels are 0.125 m whatever the ground's size, which makes
/// it the test of bundle pixels following texel size (`bake::windows`).
pub fn box_over_ground(ground: f32, ground_albedo: f32, lift: f32) -> SceneBuilder {
    let mut s = SceneBuilder::new();
    let floor_material = s.material(MaterialDesc::diffuse("ground", [ground_albedo; 3]));
    let grey = s.material(MaterialDesc::diffuse("grey", [0.5; 3]));
    let floor = chart_quads(
        &[vec![horizontal_square(ground, 0.0, Vec3::Y)]],
        32,
        GUTTER_TEXELS,
    )
    .expect("one chart fits");
    let cube = chart_quads(
        &[box_faces(Vec3::new(0.0, 0.5 + lift, 0.0), Vec3::splat(0.5))],
        32,
        GUTTER_TEXELS,
    )
    .expect("six charts fit");
    let f = s.mesh(floor[0].to_mesh("ground", floor_material));
    let b = s.mesh(cube[0].to_mesh("box", grey));
    s.node(NodeDesc::new("ground", Some(f)).with_lightmap("ground", 32));
    s.node(NodeDesc::new("box", Some(b)).with_lightmap("box", 32));
    s
}

/// `count` parallel fins standing on a ground under the sky (set one): boxes `thickness` wide
/// (x), 1 m tall and 1 m long, `gap` apart, albedo 0.8, each with a light map of `res`² (one
/// chart per face), on a 3 m ground of albedo 0.8 (light map `"ground"` of `res`²). Slots
/// narrower than a texel and far deeper than wide: down a slot the walls' light falls by
/// orders of magnitude within a texel or two of the mouth, so a texel's mean there is not
/// the light of its parts. That is where lookups, which send on a texel's mean, leak light
/// into the slot (the bias `bake::lookup_bias` measures).
pub fn fins(count: usize, thickness: f32, gap: f32, res: u32) -> SceneBuilder {
    let mut s = SceneBuilder::new();
    let albedo = s.material(MaterialDesc::diffuse("fin", [0.8; 3]));
    let ground = chart_quads(
        &[vec![horizontal_square(3.0, 0.0, Vec3::Y)]],
        res,
        GUTTER_TEXELS,
    )
    .expect("one chart fits");
    let g = s.mesh(ground[0].to_mesh("ground", albedo));
    s.node(NodeDesc::new("ground", Some(g)).with_lightmap("ground", res));
    let pitch = thickness + gap;
    let first = -0.5 * pitch * (count as f32 - 1.0);
    for i in 0..count {
        let centre = Vec3::new(first + pitch * i as f32, 0.5, 0.0);
        let half = Vec3::new(0.5 * thickness, 0.5, 0.5);
        let charts =
            chart_quads(&[box_faces(centre, half)], res, GUTTER_TEXELS).expect("six charts fit");
        let name = format!("fin_{i}");
        let m = s.mesh(charts[0].to_mesh(name.clone(), albedo));
        s.node(NodeDesc::new(name.clone(), Some(m)).with_lightmap(name, res));
    }
    s
}
