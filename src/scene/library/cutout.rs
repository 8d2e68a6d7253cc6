//! A cut-out (`alphaMode: MASK`) over a floor: the checker plane of `tests/cutout.rs` and of
//! the bundled `scenes/cutout.gltf`.

use glam::Vec3;

use super::GUTTER_TEXELS;
use crate::scene::builder::{chart_quads, LightDesc, MaterialDesc, NodeDesc, SceneBuilder};

/// Height of the checker plane over the floor, and the lamp's position.
pub const CUTOUT_PLANE_Y: f32 = 1.0;
pub const CUTOUT_LAMP: Vec3 = Vec3::new(0.0, 2.0, 0.0);
/// The checker plane spans [-1, 1]² in x and z, over the whole floor; its texture has
/// `CUTOUT_CELLS`² cells, 0.5 wide, solid where the cell indices' sum is even.
pub const CUTOUT_PLANE_HALF: f32 = 1.0;
pub const CUTOUT_CELLS: u32 = 4;

/// Whether the checker cell over plane point (x, z) is open (alpha 0; beside the plane
/// counts as open). TEXCOORD_0 is u = (x + 1) / 2, v = (z + 1) / 2.
pub fn cutout_open_at(x: f32, z: f32) -> bool {
    let u = x / (2.0 * CUTOUT_PLANE_HALF) + 0.5;
    let v = z / (2.0 * CUTOUT_PLANE_HALF) + 0.5;
    if !(0.0..1.0).contains(&u) || !(0.0..1.0).contains(&v) {
        return true;
    }
    let (i, j) = (
        (u * CUTOUT_CELLS as f32) as u32,
        (v * CUTOUT_CELLS as f32) as u32,
    );
    (i + j) % 2 == 1
}

/// A floor (2 × 2 m, albedo 0.5, facing up, 32² map) under the checker plane (base colour
/// sRGB 200 with the checker in its alpha, facing up, so the floor sees its black back
/// side; 16² map). `masked` false makes the same plane opaque; `sky` > 0 adds a constant
/// environment, `lamp` a point light of that many candela at [`CUTOUT_LAMP`]. The floor's
/// E/π under the lamp alone is the inverse-square law where the lamp shines through an
/// open cell and 0 elsewhere (the checker scaled 2× onto the floor).
pub fn cutout_checker(masked: bool, sky: f32, lamp: Option<f32>) -> SceneBuilder {
    let mut s = SceneBuilder::new();
    let mut rgba = Vec::new();
    for j in 0..CUTOUT_CELLS {
        for i in 0..CUTOUT_CELLS {
            let solid = (i + j) % 2 == 0;
            rgba.extend([200, 200, 200, if solid { 255 } else { 0 }]);
        }
    }
    let checker = s.rgba_texture(CUTOUT_CELLS, CUTOUT_CELLS, &rgba);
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
    let plane = chart_quads(
        &[vec![quad(CUTOUT_PLANE_Y, CUTOUT_PLANE_HALF)]],
        16,
        GUTTER_TEXELS,
    )
    .expect("chart fits");
    let mut plane_mesh = plane[0].to_mesh("checker", plane_m);
    let half = CUTOUT_PLANE_HALF;
    plane_mesh.uv0 = Some(
        plane_mesh
            .positions
            .iter()
            .map(|p| [p[0] / (2.0 * half) + 0.5, p[2] / (2.0 * half) + 0.5])
            .collect(),
    );
    let floor_mesh = s.mesh(floor[0].to_mesh("floor", floor_m));
    let plane_mesh = s.mesh(plane_mesh);
    s.node(NodeDesc::new("floor", Some(floor_mesh)).with_lightmap("floor", 32));
    s.node(NodeDesc::new("checker", Some(plane_mesh)).with_lightmap("checker", 16));
    if sky > 0.0 {
        s.environment([sky; 3]);
    }
    if let Some(candela) = lamp {
        s.light(
            LightDesc::point("lamp", [1.0; 3], candela),
            NodeDesc {
                translation: CUTOUT_LAMP.to_array(),
                ..NodeDesc::new("lamp", None)
            },
        );
    }
    s
}

/// [`cutout_checker`] as bundled: cut out, a white sky and a 10 cd lamp, and a camera
/// looking down at the floor past the plane's edge.
pub fn cutout() -> SceneBuilder {
    let mut s = cutout_checker(true, 1.0, Some(10.0));
    let (eye, target) = (Vec3::new(2.2, 1.6, 2.2), Vec3::new(0.0, 0.3, 0.0));
    super::add_look_at_camera(&mut s, eye, target, 0.9, None);
    s
}
