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
