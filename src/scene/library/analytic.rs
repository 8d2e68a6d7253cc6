//! Scenes with analytic solutions: an open sky, the furnace, a square's shadow and a small
//! emitter, with the closed forms (form factors) a bake is checked against.
//!
//! Each scene and its solution sit together so that a change to one is seen next to the
//! other; the solutions are in `f64` and independent of the baker's code.

use glam::Vec3;

use super::{horizontal_square, GUTTER_TEXELS};
use crate::scene::builder::{
    box_faces, chart_quads, reverse_quad, MaterialDesc, NodeDesc, SceneBuilder,
};

/// Side of the black occluding square in [`occluder`], metres.
pub const OCCLUDER_SIDE: f32 = 1.0;
/// Height of the occluding square above the floor in [`occluder`], metres.
pub const OCCLUDER_HEIGHT: f32 = 0.5;
/// Side of the floor in [`occluder`], metres.
pub const OCCLUDER_FLOOR_SIDE: f32 = 4.0;

/// One upward-facing 1 x 1 m square `plane` at y = 0 centred on the origin, albedo 0.5, under a
/// constant white environment of radiance [1, 1, 1]; light map `"open_sky"` of `res` texels.
///
/// Analytic expectation: nothing occludes the sky, so E/π = 1 everywhere on the plane (and the
/// plane's outgoing radiance is 0.5); declared as root `extras.bundlebake.expected = 1`.
pub fn open_sky(res: u32) -> SceneBuilder {
    let plane = horizontal_square(1.0, 0.0, Vec3::Y);
    let mut s = SceneBuilder::new();
    s.environment([1.0, 1.0, 1.0]);
    s.root_extra("expected", serde_json::json!(1.0));
    let m = s.material(MaterialDesc::diffuse("grey", [0.5; 3]));
    let g = chart_quads(&[vec![plane]], res, GUTTER_TEXELS).expect("one chart fits");
    let mesh = s.mesh(g[0].to_mesh("plane", m));
    s.node(NodeDesc::new("plane", Some(mesh)).with_lightmap("open_sky", res));
    s
}

/// The furnace test: a closed 1 x 1 x 1 m cube centred on the origin (faces at ±0.5 m), its 6
/// faces wound so their normals point into the box, all of albedo `albedo` and emitting radiance
/// `emission`; one node `box`, light map `"furnace"` of `res` texels; black environment.
///
/// Analytic expectation: in the closed, uniform enclosure the radiance is the same everywhere,
/// L = emission + albedo·L, so E/π = L = emission / (1 - albedo) on every face (outgoing
/// radiance too), declared as root `extras.bundlebake.expected`. Requires `albedo < 1`.
pub fn furnace(albedo: f32, emission: f32, res: u32) -> SceneBuilder {
    let faces: Vec<[Vec3; 4]> = box_faces(Vec3::ZERO, Vec3::splat(0.5))
        .into_iter()
        .map(reverse_quad)
        .collect();
    let mut s = SceneBuilder::new();
    let expected = f64::from(emission) / (1.0 - f64::from(albedo));
    s.root_extra("expected", serde_json::json!(expected));
    let m = s.material(MaterialDesc::emissive(
        "furnace",
        [albedo; 3],
        [emission; 3],
    ));
    let g = chart_quads(&[faces], res, GUTTER_TEXELS).expect("six charts fit");
    let mesh = s.mesh(g[0].to_mesh("box", m));
    s.node(NodeDesc::new("box", Some(mesh)).with_lightmap("furnace", res));
    s
}

/// Shadow of a square: an upward-facing [`OCCLUDER_FLOOR_SIDE`] (4 m) square `floor` at y = 0
/// centred on the origin (albedo 0), and above its centre a parallel black (albedo 0, emission
/// 0) square `occluder` of side [`OCCLUDER_SIDE`] (1 m) at height [`OCCLUDER_HEIGHT`] (0.5 m),
/// facing up and marked double-sided (it must block from both sides). White environment of
/// radiance [1, 1, 1]. Both nodes share the light map `"occluder"` of `res` texels.
///
/// Analytic expectation: at a floor point (x, 0, z), E/π = 1 - F where F is the form factor
/// from the point to the square, [`occluder_form_factor`]`(x, z)` (≈ 0.5541 under the centre,
/// so E/π ≈ 0.4459 there).
pub fn occluder(res: u32) -> SceneBuilder {
    let square = |side: f32, y: f32| horizontal_square(side, y, Vec3::Y);
    let mut s = SceneBuilder::new();
    s.environment([1.0, 1.0, 1.0]);
    let black = s.material(MaterialDesc::diffuse("floor", [0.0; 3]));
    let blocker = s.material(MaterialDesc {
        double_sided: true,
        ..MaterialDesc::diffuse("occluder", [0.0; 3])
    });
    let g = chart_quads(
        &[
            vec![square(OCCLUDER_FLOOR_SIDE, 0.0)],
            vec![square(OCCLUDER_SIDE, OCCLUDER_HEIGHT)],
        ],
        res,
        GUTTER_TEXELS,
    )
    .expect("two charts fit");
    let floor = s.mesh(g[0].to_mesh("floor", black));
    let occ = s.mesh(g[1].to_mesh("occluder", blocker));
    s.node(NodeDesc::new("floor", Some(floor)).with_lightmap("occluder", res));
    s.node(NodeDesc::new("occluder", Some(occ)).with_lightmap("occluder", res));
    s
}

/// Form factor from an upward-facing differential area at floor point (x, 0, z) to the
/// [`occluder`] square (side [`OCCLUDER_SIDE`], centred above the origin at height
/// [`OCCLUDER_HEIGHT`], parallel to the floor).
///
/// Superposition of the classic corner formula for a rectangle `a x b` (in units of the
/// height) parallel to the element with one corner straight above it:
/// `f(a, b) = 1/(2π) [a/√(1+a²) atan(b/√(1+a²)) + b/√(1+b²) atan(a/√(1+b²))]`, which is odd in
/// `a` and in `b`, so signed corner offsets combine as `f(x1,z1) - f(x0,z1) - f(x1,z0) + f(x0,z0)`.
pub fn occluder_form_factor(x: f64, z: f64) -> f64 {
    parallel_square_form_factor(x, z, f64::from(OCCLUDER_SIDE), f64::from(OCCLUDER_HEIGHT))
}

/// Form factor from a differential area at (x, 0, z), facing +y, to a parallel square of
/// side `side` centred above the origin at height `h`, facing it.
///
/// Superposition of the classic corner formula for a rectangle `a x b` (in units of the
/// height) parallel to the element with one corner straight above it:
/// `f(a, b) = 1/(2π) [a/√(1+a²) atan(b/√(1+a²)) + b/√(1+b²) atan(a/√(1+b²))]`, which is odd in
/// `a` and in `b`, so signed corner offsets combine as `f(x1,z1) - f(x0,z1) - f(x1,z0) + f(x0,z0)`.
pub fn parallel_square_form_factor(x: f64, z: f64, side: f64, h: f64) -> f64 {
    let half = 0.5 * side;
    let f = |a: f64, b: f64| {
        let (a, b) = (a / h, b / h);
        let (ra, rb) = ((1.0 + a * a).sqrt(), (1.0 + b * b).sqrt());
        (a / ra * (b / ra).atan() + b / rb * (a / rb).atan()) / (2.0 * std::f64::consts::PI)
    };
    let (x0, x1) = (-half - x, half - x);
    let (z0, z1) = (-half - z, half - z);
    f(x1, z1) - f(x0, z1) - f(x1, z0) + f(x0, z0)
}

/// Side of the [`small_emitter`] light (m).
pub const SMALL_EMITTER_SIDE: f32 = 0.2;
/// Height of the [`small_emitter`] light above the floor (m).
pub const SMALL_EMITTER_HEIGHT: f32 = 0.5;
/// Radiance of the [`small_emitter`] light.
pub const SMALL_EMITTER_RADIANCE: f32 = 10.0;
/// Side of the [`small_emitter`] floor (m).
pub const SMALL_EMITTER_FLOOR_SIDE: f32 = 2.0;

/// Direct light from a small source: a black (albedo 0) [`SMALL_EMITTER_FLOOR_SIDE`] square
/// `floor` at y = 0 facing up and, [`SMALL_EMITTER_HEIGHT`] above its centre, a one-sided
/// square `light` of side [`SMALL_EMITTER_SIDE`] facing down, emitting
/// [`SMALL_EMITTER_RADIANCE`] (albedo 0); black environment. The light covers about 0.16 sr
/// of the centre's hemisphere, 2.5 % of it. Both nodes share the light map `"small_emitter"`.
///
/// Analytic expectation: E/π at floor point (x, 0, z) is radiance × F, F the form factor
/// [`parallel_square_form_factor`]`(x, z, side, height)` (≈ 0.0484 at the centre); nothing
/// reflects, so that is all the light there is.
pub fn small_emitter(res: u32) -> SceneBuilder {
    small_emitter_with(SMALL_EMITTER_SIDE, SMALL_EMITTER_RADIANCE, 0.0, res)
}

/// [`small_emitter`] with another light side and radiance, and a floor of albedo
/// `floor_albedo` (a flat floor receives no light from itself, so E/π stays radiance × F).
pub fn small_emitter_with(side: f32, radiance: f32, floor_albedo: f32, res: u32) -> SceneBuilder {
    let square = horizontal_square;
    let mut s = SceneBuilder::new();
    let black = s.material(MaterialDesc::diffuse("floor", [floor_albedo; 3]));
    let light = s.material(MaterialDesc::emissive("light", [0.0; 3], [radiance; 3]));
    let g = chart_quads(
        &[
            vec![square(SMALL_EMITTER_FLOOR_SIDE, 0.0, Vec3::Y)],
            vec![square(side, SMALL_EMITTER_HEIGHT, Vec3::NEG_Y)],
        ],
        res,
        GUTTER_TEXELS,
    )
    .expect("two charts fit");
    let floor = s.mesh(g[0].to_mesh("floor", black));
    let lamp = s.mesh(g[1].to_mesh("light", light));
    s.node(NodeDesc::new("floor", Some(floor)).with_lightmap("small_emitter", res));
    s.node(NodeDesc::new("light", Some(lamp)).with_lightmap("small_emitter", res));
    s
}
