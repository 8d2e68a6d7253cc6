//! The bundled scenes and test fixtures, generated from code with [`super::builder`].
//!
//! One file per kind of fixture: [`cornell`] (the measured Cornell box), [`analytic`] (scenes
//! with closed-form solutions and those solutions), [`tessellated`] (surfaces for the
//! tessellation tests), [`cutout`] (an alpha-masked checker) and [`hard_cases`]. Their items are re-exported here, so callers
//! write `library::cornell_box()` whatever file it lives in.
//!
//! Units are metres. Every quad is wound counter-clockwise seen from the side its normal points
//! to, every mesh carries light-map UVs (`TEXCOORD_1`, one chart per quad, 2-texel gutters;
//! `TEXCOORD_0` is the same), and every mesh node names its light map and resolution in
//! `extras.bundlebake`. A scene without `extras.bundlebake.environment` has a black environment.
//! Each function's doc comment states the analytic expectation a bake can be checked against;
//! "E/π" is the irradiance divided by π, i.e. the radiance a white (albedo 1) Lambertian
//! surface would reflect.

use std::path::{Path, PathBuf};

use glam::Vec3;

use super::builder::{look_at_rotation, CameraDesc, NodeDesc, SceneBuilder};
use super::geometry::orient_quad;

pub mod analytic;
pub mod cornell;
pub mod cutout;
pub mod hard_cases;
pub mod tessellated;
#[cfg(test)]
mod tests;

pub use analytic::{
    furnace, occluder, occluder_form_factor, open_sky, parallel_square_form_factor, small_emitter,
    small_emitter_with, OCCLUDER_FLOOR_SIDE, OCCLUDER_HEIGHT, OCCLUDER_SIDE,
    SMALL_EMITTER_FLOOR_SIDE, SMALL_EMITTER_HEIGHT, SMALL_EMITTER_RADIANCE, SMALL_EMITTER_SIDE,
};
pub use cornell::{cornell_box, cornell_box_with, CORNELL_LIGHTMAP_RES, CORNELL_LIGHT_RADIANCE};
pub use cutout::{
    cutout, cutout_checker, cutout_open_at, CUTOUT_CELLS, CUTOUT_LAMP, CUTOUT_PLANE_HALF,
    CUTOUT_PLANE_Y,
};
pub use hard_cases::{box_over_ground, fins};
pub use tessellated::{bump_heights, displaced_ground, dome_grid, uv_sphere};

/// Gutter between light-map charts, in texels.
pub const GUTTER_TEXELS: u32 = 2;
/// Light-map resolution used by [`write_bundled`] for the small analytic scenes.
pub const BUNDLED_RES: u32 = 64;

/// A horizontal square of side `side` centred above the origin at height `y`, wound to face
/// `facing` (+y or -y).
pub fn horizontal_square(side: f32, y: f32, facing: Vec3) -> [Vec3; 4] {
    let h = 0.5 * side;
    orient_quad(
        [
            Vec3::new(-h, y, -h),
            Vec3::new(h, y, -h),
            Vec3::new(h, y, h),
            Vec3::new(-h, y, h),
        ],
        facing,
    )
}

/// Adds a perspective camera named "camera" at `eye` looking at `target` (up +y).
fn add_look_at_camera(
    s: &mut SceneBuilder,
    eye: Vec3,
    target: Vec3,
    yfov: f32,
    aspect_ratio: Option<f32>,
) {
    s.camera(
        CameraDesc {
            name: "camera".into(),
            yfov,
            aspect_ratio,
            znear: 0.01,
            zfar: None,
        },
        NodeDesc {
            translation: eye.to_array(),
            rotation: look_at_rotation(eye, target, Vec3::Y),
            ..NodeDesc::new("camera", None)
        },
    );
}

/// Writes `cornell_box.gltf`, `open_sky.gltf`, `furnace.gltf` (albedo 0.5, emission 1, so
/// E/π = 2), `occluder.gltf` and `small_emitter.gltf` (these four at [`BUNDLED_RES`]) and
/// `cutout.gltf` ([`cutout`]) into `dir` (created if missing) and returns their paths in
/// that order.
pub fn write_bundled(dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir)?;
    let scenes = [
        ("cornell_box.gltf", cornell_box()),
        ("open_sky.gltf", open_sky(BUNDLED_RES)),
        ("furnace.gltf", furnace(0.5, 1.0, BUNDLED_RES)),
        ("occluder.gltf", occluder(BUNDLED_RES)),
        ("small_emitter.gltf", small_emitter(BUNDLED_RES)),
        ("cutout.gltf", cutout()),
    ];
    let mut paths = Vec::with_capacity(scenes.len());
    for (name, scene) in scenes {
        let path = dir.join(name);
        scene.write_gltf(&path)?;
        paths.push(path);
    }
    Ok(paths)
}
