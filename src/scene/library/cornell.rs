//! The Cornell box from the measured data, with one shared light-map atlas.
//!
//! The room, the two blocks and the materials are separate functions because each is a
//! different kind of data: the room's quads come straight from the published corner lists,
//! the blocks are five quads each oriented away from their centre, and the materials and
//! the camera are the usual Cornell values. There is no closed-form solution; what a bake is
//! checked against is stated on [`cornell_box`].

use glam::Vec3;
use serde_json::Value;

use super::GUTTER_TEXELS;
use crate::scene::builder::{chart_quads, orient_quad, MaterialDesc, NodeDesc, SceneBuilder};

/// Resolution of the Cornell box's single shared atlas (`lightmap: "cornell"`).
pub const CORNELL_LIGHTMAP_RES: u32 = 256;
/// Emitted radiance of the Cornell box light.
pub const CORNELL_LIGHT_RADIANCE: [f32; 3] = [17.0, 12.0, 4.0];
/// A point of the Cornell data set, given in millimetres, in metres.
/// (Converted in f64, so that 559.2 mm becomes the f32 nearest to 0.5592 m.)
fn mm(x: f32, y: f32, z: f32) -> Vec3 {
    let m = |v: f32| (f64::from(v) / 1000.0) as f32;
    Vec3::new(m(x), m(y), m(z))
}

fn quad_mm(p: [[f32; 3]; 4]) -> [Vec3; 4] {
    p.map(|[x, y, z]| mm(x, y, z))
}

/// The quads of a block (sides and top), oriented away from the block's centre.
fn block(quads: [[[f32; 3]; 4]; 5]) -> Vec<[Vec3; 4]> {
    let quads: Vec<[Vec3; 4]> = quads.into_iter().map(quad_mm).collect();
    let centre = quads.iter().flatten().copied().sum::<Vec3>() / (4.0 * quads.len() as f32);
    quads
        .into_iter()
        .map(|q| {
            let c = (q[0] + q[1] + q[2] + q[3]) / 4.0;
            orient_quad(q, c - centre)
        })
        .collect()
}

/// The Cornell box, from the measured data published by the Cornell Program of Computer
/// Graphics (millimetres converted to metres; x from the green wall at 0 to the red wall at
/// ~0.556, y up, the open side at z = 0 facing -z).
///
/// Nodes: `floor`, `ceiling`, `back_wall`, `left_wall` (red), `right_wall` (green),
/// `short_block`, `tall_block`, `light`, all sharing one light map `"cornell"` of
/// [`CORNELL_LIGHTMAP_RES`] texels, plus a `camera` node (the usual view: from
/// (0.278, 0.274, -0.8) looking +z, yfov 0.69 rad). Materials: white (0.725, 0.71, 0.68), red
/// (0.63, 0.065, 0.05), green (0.14, 0.45, 0.091); the light has albedo 0.78 and emits radiance
/// [`CORNELL_LIGHT_RADIANCE`] (17, 12, 4) downwards, 0.1 mm below the ceiling. Black
/// environment.
///
/// Analytic expectation: there is no closed form for the full solution (compare against a
/// reference renderer), but energy balance holds: the light (0.13 x 0.105 m = 0.01365 m²) emits
/// flux Φ = π·A·L = (0.729, 0.515, 0.172) W, which is either absorbed by the surfaces or
/// escapes through the open front (z = 0) into the black environment; the light (the only
/// emitter) receives no direct light. Reference images use the camera node.
/// The walls and floor are not all exactly planar/rectangular in the data set: each quad is two
/// triangles with their own flat normals, charted on the quad's plane.
pub fn cornell_box() -> SceneBuilder {
    cornell_box_with(None)
}

/// [`cornell_box`] whose two blocks use their own white material carrying
/// `block_tessellation` as its `extras.bundlebake.tessellation` (for tessellation benchmarks).
pub fn cornell_box_with(block_tessellation: Option<Value>) -> SceneBuilder {
    let room = room();
    let mut s = SceneBuilder::new();
    let white = s.material(MaterialDesc::diffuse("white", [0.725, 0.71, 0.68]));
    let red = s.material(MaterialDesc::diffuse("red", [0.63, 0.065, 0.05]));
    let green = s.material(MaterialDesc::diffuse("green", [0.14, 0.45, 0.091]));
    let lamp = s.material(MaterialDesc::emissive(
        "light",
        [0.78; 3],
        CORNELL_LIGHT_RADIANCE,
    ));
    let blocks = match block_tessellation {
        Some(t) => s.material(MaterialDesc {
            extras: Some(serde_json::json!({ "bundlebake": { "tessellation": t } })),
            ..MaterialDesc::diffuse("white blocks", [0.725, 0.71, 0.68])
        }),
        None => white,
    };

    let parts: [(&str, Vec<[Vec3; 4]>, usize); 8] = [
        ("floor", vec![room.floor], white),
        ("ceiling", vec![room.ceiling], white),
        ("back_wall", vec![room.back_wall], white),
        ("left_wall", vec![room.left_wall], red),
        ("right_wall", vec![room.right_wall], green),
        ("short_block", short_block(), blocks),
        ("tall_block", tall_block(), blocks),
        ("light", vec![room.light], lamp),
    ];
    let groups: Vec<Vec<[Vec3; 4]>> = parts.iter().map(|p| p.1.clone()).collect();
    let charted = chart_quads(&groups, CORNELL_LIGHTMAP_RES, GUTTER_TEXELS)
        .expect("the Cornell box charts fit their atlas");
    for ((name, _, material), geometry) in parts.iter().zip(&charted) {
        let mesh = s.mesh(geometry.to_mesh(*name, *material));
        s.node(NodeDesc::new(*name, Some(mesh)).with_lightmap("cornell", CORNELL_LIGHTMAP_RES));
    }
    add_camera(&mut s);
    s
}

/// The room's quads, each facing into the box.
struct Room {
    floor: [Vec3; 4],
    ceiling: [Vec3; 4],
    back_wall: [Vec3; 4],
    /// Red, at x ≈ 0.556.
    left_wall: [Vec3; 4],
    /// Green, at x = 0.
    right_wall: [Vec3; 4],
    /// The light, 0.1 mm below the ceiling, facing down.
    light: [Vec3; 4],
}

fn room() -> Room {
    let floor = orient_quad(
        quad_mm([
            [552.8, 0.0, 0.0],
            [0.0, 0.0, 0.0],
            [0.0, 0.0, 559.2],
            [549.6, 0.0, 559.2],
        ]),
        Vec3::Y,
    );
    let ceiling = orient_quad(
        quad_mm([
            [556.0, 548.8, 0.0],
            [556.0, 548.8, 559.2],
            [0.0, 548.8, 559.2],
            [0.0, 548.8, 0.0],
        ]),
        -Vec3::Y,
    );
    let back_wall = orient_quad(
        quad_mm([
            [549.6, 0.0, 559.2],
            [0.0, 0.0, 559.2],
            [0.0, 548.8, 559.2],
            [556.0, 548.8, 559.2],
        ]),
        -Vec3::Z,
    );
    let right_wall = orient_quad(
        quad_mm([
            [0.0, 0.0, 559.2],
            [0.0, 0.0, 0.0],
            [0.0, 548.8, 0.0],
            [0.0, 548.8, 559.2],
        ]),
        Vec3::X,
    );
    let left_wall = orient_quad(
        quad_mm([
            [552.8, 0.0, 0.0],
            [549.6, 0.0, 559.2],
            [556.0, 548.8, 559.2],
            [556.0, 548.8, 0.0],
        ]),
        -Vec3::X,
    );
    let light = orient_quad(
        quad_mm([
            [343.0, 548.7, 227.0],
            [343.0, 548.7, 332.0],
            [213.0, 548.7, 332.0],
            [213.0, 548.7, 227.0],
        ]),
        -Vec3::Y,
    );
    Room {
        floor,
        ceiling,
        back_wall,
        left_wall,
        right_wall,
        light,
    }
}

fn short_block() -> Vec<[Vec3; 4]> {
    block([
        [
            [130.0, 165.0, 65.0],
            [82.0, 165.0, 225.0],
            [240.0, 165.0, 272.0],
            [290.0, 165.0, 114.0],
        ],
        [
            [290.0, 0.0, 114.0],
            [290.0, 165.0, 114.0],
            [240.0, 165.0, 272.0],
            [240.0, 0.0, 272.0],
        ],
        [
            [130.0, 0.0, 65.0],
            [130.0, 165.0, 65.0],
            [290.0, 165.0, 114.0],
            [290.0, 0.0, 114.0],
        ],
        [
            [82.0, 0.0, 225.0],
            [82.0, 165.0, 225.0],
            [130.0, 165.0, 65.0],
            [130.0, 0.0, 65.0],
        ],
        [
            [240.0, 0.0, 272.0],
            [240.0, 165.0, 272.0],
            [82.0, 165.0, 225.0],
            [82.0, 0.0, 225.0],
        ],
    ])
}

fn tall_block() -> Vec<[Vec3; 4]> {
    block([
        [
            [423.0, 330.0, 247.0],
            [265.0, 330.0, 296.0],
            [314.0, 330.0, 456.0],
            [472.0, 330.0, 406.0],
        ],
        [
            [423.0, 0.0, 247.0],
            [423.0, 330.0, 247.0],
            [472.0, 330.0, 406.0],
            [472.0, 0.0, 406.0],
        ],
        [
            [472.0, 0.0, 406.0],
            [472.0, 330.0, 406.0],
            [314.0, 330.0, 456.0],
            [314.0, 0.0, 456.0],
        ],
        [
            [314.0, 0.0, 456.0],
            [314.0, 330.0, 456.0],
            [265.0, 330.0, 296.0],
            [265.0, 0.0, 296.0],
        ],
        [
            [265.0, 0.0, 296.0],
            [265.0, 330.0, 296.0],
            [423.0, 330.0, 247.0],
            [423.0, 0.0, 247.0],
        ],
    ])
}

/// The usual view: from (0.278, 0.274, -0.8) looking +z, yfov 0.69 rad.
fn add_camera(s: &mut SceneBuilder) {
    let eye = Vec3::new(0.278, 0.274, -0.8);
    let target = Vec3::new(0.278, 0.274, 0.28);
    super::add_look_at_camera(s, eye, target, 0.69, Some(1.0));
}
