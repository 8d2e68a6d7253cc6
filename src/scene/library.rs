//! The bundled scenes, generated from code with [`super::builder`].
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
use serde_json::Value;

use super::builder::{
    box_faces, chart_quads, look_at_rotation, orient_quad, reverse_quad, CameraDesc, MaterialDesc,
    MeshDesc, NodeDesc, SceneBuilder,
};

/// Gutter between light-map charts, in texels.
pub const GUTTER_TEXELS: u32 = 2;
/// Resolution of the Cornell box's single shared atlas (`lightmap: "cornell"`).
pub const CORNELL_LIGHTMAP_RES: u32 = 256;
/// Emitted radiance of the Cornell box light.
pub const CORNELL_LIGHT_RADIANCE: [f32; 3] = [17.0, 12.0, 4.0];
/// Light-map resolution used by [`write_bundled`] for the small analytic scenes.
pub const BUNDLED_RES: u32 = 64;
/// Side of the black occluding square in [`occluder`], metres.
pub const OCCLUDER_SIDE: f32 = 1.0;
/// Height of the occluding square above the floor in [`occluder`], metres.
pub const OCCLUDER_HEIGHT: f32 = 0.5;
/// Side of the floor in [`occluder`], metres.
pub const OCCLUDER_FLOOR_SIDE: f32 = 4.0;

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
    let short_block = block([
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
    ]);
    let tall_block = block([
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
    ]);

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
        ("floor", vec![floor], white),
        ("ceiling", vec![ceiling], white),
        ("back_wall", vec![back_wall], white),
        ("left_wall", vec![left_wall], red),
        ("right_wall", vec![right_wall], green),
        ("short_block", short_block, blocks),
        ("tall_block", tall_block, blocks),
        ("light", vec![light], lamp),
    ];
    let groups: Vec<Vec<[Vec3; 4]>> = parts.iter().map(|p| p.1.clone()).collect();
    let charted = chart_quads(&groups, CORNELL_LIGHTMAP_RES, GUTTER_TEXELS)
        .expect("the Cornell box charts fit their atlas");
    for ((name, _, material), geometry) in parts.iter().zip(&charted) {
        let mesh = s.mesh(geometry.to_mesh(*name, *material));
        s.node(NodeDesc::new(*name, Some(mesh)).with_lightmap("cornell", CORNELL_LIGHTMAP_RES));
    }

    let eye = Vec3::new(0.278, 0.274, -0.8);
    let target = Vec3::new(0.278, 0.274, 0.28);
    s.camera(
        CameraDesc {
            name: "camera".into(),
            yfov: 0.69,
            aspect_ratio: Some(1.0),
            znear: 0.01,
            zfar: None,
        },
        NodeDesc {
            translation: eye.to_array(),
            rotation: look_at_rotation(eye, target, Vec3::Y),
            ..NodeDesc::new("camera", None)
        },
    );
    s
}

/// An `n` × `n` grid over [-1, 1]² at y = 0, facing up, with normals leaning out like a dome
/// of radius `dome` (flat for infinity), light-map UVs inset in [0.05, 0.95] and TEXCOORD_0
/// over [0, 1].
pub fn dome_grid(n: u32, dome: f32, material: usize) -> MeshDesc {
    let mut mesh = MeshDesc {
        name: "ground".into(),
        positions: Vec::new(),
        normals: Some(Vec::new()),
        uv0: Some(Vec::new()),
        uv1: Some(Vec::new()),
        indices: Vec::new(),
        material,
    };
    for j in 0..=n {
        for i in 0..=n {
            let (u, v) = (i as f32 / n as f32, j as f32 / n as f32);
            let (x, z) = (2.0 * u - 1.0, 2.0 * v - 1.0);
            mesh.positions.push([x, 0.0, z]);
            let normal = Vec3::new(x / dome, 1.0, z / dome).normalize();
            mesh.normals.as_mut().unwrap().push(normal.to_array());
            mesh.uv0.as_mut().unwrap().push([u, v]);
            mesh.uv1
                .as_mut()
                .unwrap()
                .push([0.05 + 0.9 * u, 0.05 + 0.9 * v]);
        }
    }
    let at = |i: u32, j: u32| j * (n + 1) + i;
    for j in 0..n {
        for i in 0..n {
            // Counter-clockwise seen from +y.
            mesh.indices
                .extend([at(i, j), at(i, j + 1), at(i + 1, j + 1)]);
            mesh.indices
                .extend([at(i, j), at(i + 1, j + 1), at(i + 1, j)]);
        }
    }
    mesh
}

/// A latitude-longitude sphere of `segments` × `rings` quads (triangles at the poles) around
/// `centre`, outward normals, wound counter-clockwise from outside. Its light-map chart is
/// the (φ, θ) rectangle inset in [0.05, 0.95]²; the seam duplicates vertices (same position
/// and normal), so smooth tessellation stays watertight across it.
pub fn uv_sphere(
    centre: Vec3,
    radius: f32,
    segments: u32,
    rings: u32,
    material: usize,
) -> MeshDesc {
    let mut mesh = MeshDesc {
        name: "sphere".into(),
        positions: Vec::new(),
        normals: Some(Vec::new()),
        uv0: None,
        uv1: Some(Vec::new()),
        indices: Vec::new(),
        material,
    };
    for j in 0..=rings {
        let theta = std::f32::consts::PI * j as f32 / rings as f32;
        for i in 0..=segments {
            let phi = std::f32::consts::TAU * i as f32 / segments as f32;
            let n = Vec3::new(
                theta.sin() * phi.cos(),
                theta.cos(),
                theta.sin() * phi.sin(),
            );
            mesh.positions.push((centre + n * radius).to_array());
            mesh.normals.as_mut().unwrap().push(n.to_array());
            let (u, v) = (i as f32 / segments as f32, j as f32 / rings as f32);
            mesh.uv1
                .as_mut()
                .unwrap()
                .push([0.05 + 0.9 * u, 0.05 + 0.9 * v]);
        }
    }
    let at = |i: u32, j: u32| j * (segments + 1) + i;
    for j in 0..rings {
        for i in 0..segments {
            // Seen from outside, (i, j) -> (i + 1, j) runs along +φ, (i, j + 1) down in θ.
            let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            if j > 0 {
                mesh.indices.extend([a, b, d]);
            }
            if j + 1 < rings {
                mesh.indices.extend([b, c, d]);
            }
        }
    }
    mesh
}

/// An 8-bit height map of `k` × `k` smooth bumps (a sine in u plus a cosine in v).
pub fn bump_heights(size: u32, k: f32) -> Vec<u8> {
    let mut v = Vec::with_capacity((size * size) as usize);
    for y in 0..size {
        for x in 0..size {
            let (u, w) = (x as f32 / size as f32, y as f32 / size as f32);
            let h = 0.5
                + 0.25 * (std::f32::consts::TAU * k * u).sin()
                + 0.25 * (std::f32::consts::TAU * k * w).cos();
            v.push((h.clamp(0.0, 1.0) * 255.0).round() as u8);
        }
    }
    v
}

/// A 2 x 2 m [`dome_grid`] `ground` (albedo 0.5, light map "ground" of `res` texels) with the
/// material extras `tessellation` (a `displacement` object gets the bump map's texture index
/// filled in; see [`bump_heights`]), over a black double-sided slab (so a texel gathering
/// from its back would see black), under a white sky.
pub fn displaced_ground(
    tessellation: Option<Value>,
    grid_n: u32,
    dome: f32,
    res: u32,
) -> SceneBuilder {
    let mut s = SceneBuilder::new();
    s.environment([1.0; 3]);
    let texture = s.grey_texture(64, 64, &bump_heights(64, 3.0));
    let extras = tessellation.map(|mut t| {
        if let Some(d) = t.get_mut("displacement") {
            d["texture"] = serde_json::json!(texture);
        }
        serde_json::json!({ "bundlebake": { "tessellation": t } })
    });
    let m = s.material(MaterialDesc {
        extras,
        ..MaterialDesc::diffuse("ground", [0.5; 3])
    });
    let mesh = s.mesh(dome_grid(grid_n, dome, m));
    s.node(NodeDesc::new("ground", Some(mesh)).with_lightmap("ground", res));
    let black = s.material(MaterialDesc {
        double_sided: true,
        ..MaterialDesc::diffuse("black", [0.0; 3])
    });
    let slab = horizontal_square(6.0, -0.3, Vec3::Y);
    let g = chart_quads(&[vec![slab]], 8, GUTTER_TEXELS).expect("one chart fits");
    let slab = s.mesh(g[0].to_mesh("slab", black));
    s.node(NodeDesc::new("slab", Some(slab)).with_lightmap("slab", 8));
    s
}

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

/// Writes `cornell_box.gltf`, `open_sky.gltf`, `furnace.gltf` (albedo 0.5, emission 1, so
/// E/π = 2), `occluder.gltf` and `small_emitter.gltf` (the last four at [`BUNDLED_RES`])
/// into `dir` (created if missing) and returns their paths in that order.
pub fn write_bundled(dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir)?;
    let scenes = [
        ("cornell_box.gltf", cornell_box()),
        ("open_sky.gltf", open_sky(BUNDLED_RES)),
        ("furnace.gltf", furnace(0.5, 1.0, BUNDLED_RES)),
        ("occluder.gltf", occluder(BUNDLED_RES)),
        ("small_emitter.gltf", small_emitter(BUNDLED_RES)),
    ];
    let mut paths = Vec::with_capacity(scenes.len());
    for (name, scene) in scenes {
        let path = dir.join(name);
        scene.write_gltf(&path)?;
        paths.push(path);
    }
    Ok(paths)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::{BTreeMap, HashMap};

    fn temp_dir(tag: &str) -> PathBuf {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos();
        let dir = std::env::temp_dir().join(format!(
            "bundlebake-library-{tag}-{}-{nanos}",
            std::process::id()
        ));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    /// One mesh node read back from a file.
    struct ReadMesh {
        node: String,
        lightmap: String,
        res: u32,
        positions: Vec<Vec3>,
        normals: Vec<Vec3>,
        uv1: Vec<[f32; 2]>,
        indices: Vec<u32>,
    }

    fn read_back(path: &Path) -> (gltf::Document, Vec<ReadMesh>) {
        let (doc, buffers, _) = gltf::import(path).unwrap();
        let mut out = Vec::new();
        for node in doc.nodes() {
            let Some(mesh) = node.mesh() else { continue };
            let extras: serde_json::Value =
                serde_json::from_str(node.extras().as_ref().expect("node extras").get()).unwrap();
            let bb = &extras["bundlebake"];
            for prim in mesh.primitives() {
                assert_eq!(prim.mode(), gltf::mesh::Mode::Triangles);
                let r = prim.reader(|b| Some(&buffers[b.index()]));
                out.push(ReadMesh {
                    node: node.name().unwrap().to_owned(),
                    lightmap: bb["lightmap"].as_str().unwrap().to_owned(),
                    res: bb["lightmap_res"].as_u64().unwrap() as u32,
                    positions: r.read_positions().unwrap().map(Vec3::from).collect(),
                    normals: r.read_normals().unwrap().map(Vec3::from).collect(),
                    uv1: r
                        .read_tex_coords(1)
                        .expect("TEXCOORD_1")
                        .into_f32()
                        .collect(),
                    indices: r.read_indices().unwrap().into_u32().collect(),
                });
                assert!(r.read_tex_coords(0).is_some());
            }
        }
        (doc, out)
    }

    fn check_winding(meshes: &[ReadMesh]) {
        for m in meshes {
            for t in m.indices.chunks(3) {
                let p = [t[0], t[1], t[2]].map(|i| m.positions[i as usize]);
                let w = (p[1] - p[0]).cross(p[2] - p[0]);
                assert!(w.length() > 0.0, "{}: degenerate triangle", m.node);
                for &i in t {
                    let n = m.normals[i as usize];
                    assert!((n.length() - 1.0).abs() < 1e-5);
                    assert!(
                        w.normalize().dot(n) > 0.999,
                        "{}: normal {n} disagrees with winding {w}",
                        m.node
                    );
                }
            }
        }
    }

    /// Rasterizes texel centres per chart (charts = triangles connected through shared uvs) for
    /// each atlas: no texel in two charts, at least `GUTTER_TEXELS` free texels between charts,
    /// uvs inside [0, 1]. Returns the number of charts per atlas.
    fn check_charts(meshes: &[ReadMesh]) -> BTreeMap<String, usize> {
        let mut atlases: BTreeMap<&str, Vec<&ReadMesh>> = BTreeMap::new();
        for m in meshes {
            atlases.entry(&m.lightmap).or_default().push(m);
        }
        let mut counts = BTreeMap::new();
        for (name, ms) in atlases {
            let res = ms[0].res;
            assert!(ms.iter().all(|m| m.res == res), "{name}: mixed resolutions");
            // Union-find over triangles sharing a uv vertex.
            let mut tris: Vec<[[f32; 2]; 3]> = Vec::new();
            for m in &ms {
                for t in m.indices.chunks(3) {
                    tris.push([t[0], t[1], t[2]].map(|i| m.uv1[i as usize]));
                }
            }
            let mut parent: Vec<usize> = (0..tris.len()).collect();
            fn find(p: &mut [usize], mut i: usize) -> usize {
                while p[i] != i {
                    p[i] = p[p[i]];
                    i = p[i];
                }
                i
            }
            let mut first: HashMap<(u32, u32), usize> = HashMap::new();
            for (i, t) in tris.iter().enumerate() {
                for uv in t {
                    assert!((0.0..=1.0).contains(&uv[0]) && (0.0..=1.0).contains(&uv[1]));
                    let key = (uv[0].to_bits(), uv[1].to_bits());
                    let j = *first.entry(key).or_insert(i);
                    let (a, b) = (find(&mut parent, i), find(&mut parent, j));
                    parent[a] = b;
                }
            }
            let n = res as usize;
            let mut owner = vec![usize::MAX; n * n];
            let mut charts = std::collections::BTreeSet::new();
            for (i, t) in tris.iter().enumerate() {
                let chart = find(&mut parent, i);
                charts.insert(chart);
                let p = t.map(|uv| [f64::from(uv[0]) * n as f64, f64::from(uv[1]) * n as f64]);
                let area = (p[1][0] - p[0][0]) * (p[2][1] - p[0][1])
                    - (p[2][0] - p[0][0]) * (p[1][1] - p[0][1]);
                assert!(area.abs() > 1e-9, "{name}: degenerate uv triangle");
                let edge = |a: [f64; 2], b: [f64; 2], c: [f64; 2]| {
                    ((b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1])) / area
                };
                let lo = |k: usize| p.iter().map(|q| q[k]).fold(f64::INFINITY, f64::min);
                let hi = |k: usize| p.iter().map(|q| q[k]).fold(f64::NEG_INFINITY, f64::max);
                for y in lo(1).floor() as usize..(hi(1).ceil() as usize).min(n) {
                    for x in lo(0).floor() as usize..(hi(0).ceil() as usize).min(n) {
                        let c = [x as f64 + 0.5, y as f64 + 0.5];
                        let inside = edge(p[1], p[2], c) >= -1e-9
                            && edge(p[2], p[0], c) >= -1e-9
                            && edge(p[0], p[1], c) >= -1e-9;
                        if inside {
                            let o = &mut owner[y * n + x];
                            assert!(
                                *o == usize::MAX || *o == chart,
                                "{name}: texel ({x}, {y}) in two charts"
                            );
                            *o = chart;
                        }
                    }
                }
            }
            let g = GUTTER_TEXELS as i64;
            for y in 0..n as i64 {
                for x in 0..n as i64 {
                    let o = owner[y as usize * n + x as usize];
                    if o == usize::MAX {
                        continue;
                    }
                    assert!(x >= g && y >= g && x < n as i64 - g && y < n as i64 - g);
                    for dy in -g..=g {
                        for dx in -g..=g {
                            let (xx, yy) = (x + dx, y + dy);
                            if xx < 0 || yy < 0 || xx >= n as i64 || yy >= n as i64 {
                                continue;
                            }
                            let o2 = owner[yy as usize * n + xx as usize];
                            assert!(
                                o2 == usize::MAX || o2 == o,
                                "{name}: charts closer than {g} texels at ({x}, {y})"
                            );
                        }
                    }
                }
            }
            counts.insert(name.to_owned(), charts.len());
        }
        counts
    }

    /// Light-map texels per metre² is (nearly) the same for every triangle of an atlas.
    fn check_uniform_density(meshes: &[ReadMesh]) {
        let mut density = Vec::new();
        for m in meshes {
            for t in m.indices.chunks(3) {
                let p = [t[0], t[1], t[2]].map(|i| m.positions[i as usize]);
                let uv = [t[0], t[1], t[2]].map(|i| m.uv1[i as usize]);
                let world = 0.5 * (p[1] - p[0]).cross(p[2] - p[0]).length();
                let tex = 0.5
                    * ((uv[1][0] - uv[0][0]) * (uv[2][1] - uv[0][1])
                        - (uv[2][0] - uv[0][0]) * (uv[1][1] - uv[0][1]))
                        .abs()
                    * (m.res * m.res) as f32;
                density.push(tex / world);
            }
        }
        let max = density.iter().copied().fold(0.0, f32::max);
        let min = density.iter().copied().fold(f32::INFINITY, f32::min);
        assert!(max / min < 1.2, "texel density varies {min}..{max}");
    }

    fn write_both(tag: &str, scene: &SceneBuilder) -> Vec<(gltf::Document, Vec<ReadMesh>)> {
        let dir = temp_dir(tag);
        let gltf_path = dir.join(format!("{tag}.gltf"));
        let glb_path = dir.join(format!("{tag}.glb"));
        scene.write_gltf(&gltf_path).unwrap();
        scene.write_glb(&glb_path).unwrap();
        let out = vec![read_back(&gltf_path), read_back(&glb_path)];
        std::fs::remove_dir_all(&dir).ok();
        out
    }

    #[test]
    fn cornell_box_reads_back() {
        for (doc, meshes) in write_both("cornell", &cornell_box()) {
            assert_eq!(doc.nodes().count(), 9);
            assert_eq!(meshes.len(), 8);
            assert!(doc.cameras().count() == 1);
            check_winding(&meshes);
            assert_eq!(check_charts(&meshes)["cornell"], 16); // 6 room quads + 2 x 5 block quads
            check_uniform_density(&meshes);
            let by_name: HashMap<&str, &ReadMesh> =
                meshes.iter().map(|m| (m.node.as_str(), m)).collect();
            for (name, dir) in [
                ("floor", Vec3::Y),
                ("ceiling", -Vec3::Y),
                ("light", -Vec3::Y),
                ("back_wall", -Vec3::Z),
                ("left_wall", -Vec3::X),
                ("right_wall", Vec3::X),
            ] {
                for n in &by_name[name].normals {
                    assert!(n.dot(dir) > 0.99, "{name}: normal {n}");
                }
            }
            // Block normals point away from the block (sides horizontal, top up).
            for name in ["short_block", "tall_block"] {
                let m = by_name[name];
                let centre = m.positions.iter().sum::<Vec3>() / m.positions.len() as f32;
                for (p, n) in m.positions.iter().zip(&m.normals) {
                    assert!((*p - centre).dot(*n) > 0.0, "{name}: inward normal");
                }
            }
            let light = doc.materials().find(|m| m.name() == Some("light")).unwrap();
            let strength = light.emissive_strength().unwrap();
            let e = light.emissive_factor().map(|c| c * strength);
            for (a, b) in e.iter().zip(CORNELL_LIGHT_RADIANCE) {
                assert!((a - b).abs() < 1e-5);
            }
            let cam = doc.nodes().find(|n| n.camera().is_some()).unwrap();
            let (t, r, _) = cam.transform().decomposed();
            let fwd = glam::Quat::from_array(r) * -Vec3::Z;
            assert!((fwd - Vec3::Z).length() < 1e-5);
            assert!((Vec3::from(t) - Vec3::new(0.278, 0.274, -0.8)).length() < 1e-6);
        }
    }

    #[test]
    fn open_sky_reads_back() {
        for (doc, meshes) in write_both("open_sky", &open_sky(32)) {
            assert_eq!(doc.nodes().count(), 1);
            check_winding(&meshes);
            assert_eq!(check_charts(&meshes)["open_sky"], 1);
            assert!(meshes[0].normals.iter().all(|n| *n == Vec3::Y));
            let extras: serde_json::Value =
                serde_json::from_str(doc.as_json().extras.as_ref().unwrap().get()).unwrap();
            assert_eq!(
                extras["bundlebake"]["environment"],
                serde_json::json!([1.0, 1.0, 1.0])
            );
        }
    }

    #[test]
    fn furnace_reads_back() {
        for (doc, meshes) in write_both("furnace", &furnace(0.5, 1.0, 64)) {
            assert_eq!(doc.nodes().count(), 1);
            let extras: serde_json::Value =
                serde_json::from_str(doc.as_json().extras.as_ref().unwrap().get()).unwrap();
            assert!(
                extras["bundlebake"].get("environment").is_none(),
                "furnace environment is black"
            );
            assert_eq!(extras["bundlebake"]["expected"], 2.0, "E/π = 1 / (1 - 0.5)");
            check_winding(&meshes);
            assert_eq!(check_charts(&meshes)["furnace"], 6);
            check_uniform_density(&meshes);
            for (p, n) in meshes[0].positions.iter().zip(&meshes[0].normals) {
                assert!(p.dot(*n) < 0.0, "furnace normals must point inwards");
                assert!((p.abs().max_element() - 0.5).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn occluder_reads_back() {
        for (doc, meshes) in write_both("occluder", &occluder(64)) {
            assert_eq!(doc.nodes().count(), 2);
            check_winding(&meshes);
            assert_eq!(check_charts(&meshes)["occluder"], 2);
            let occ = meshes.iter().find(|m| m.node == "occluder").unwrap();
            assert!(occ
                .positions
                .iter()
                .all(|p| p.y == OCCLUDER_HEIGHT && p.x.abs() == 0.5 * OCCLUDER_SIDE));
        }
    }

    #[test]
    fn occluder_form_factor_matches_integration() {
        // Under the centre: 4 f(1, 1) = (4/π) (1/√2) atan(1/√2).
        let centre = 4.0 / std::f64::consts::PI / 2f64.sqrt() * (0.5f64.sqrt()).atan();
        assert!((occluder_form_factor(0.0, 0.0) - centre).abs() < 1e-12);
        assert!((centre - 0.5541).abs() < 1e-4);
        // Midpoint integration of cos·cos/(π r²) = h²/(π r⁴) over the square.
        let h = f64::from(OCCLUDER_HEIGHT);
        for (px, pz) in [(0.0, 0.0), (0.3, -0.2), (1.2, 0.7), (-1.9, 1.9)] {
            let n = 400;
            let d = f64::from(OCCLUDER_SIDE) / n as f64;
            let mut sum = 0.0;
            for i in 0..n {
                for j in 0..n {
                    let x = -0.5 + (i as f64 + 0.5) * d - px;
                    let z = -0.5 + (j as f64 + 0.5) * d - pz;
                    let r2 = x * x + z * z + h * h;
                    sum += h * h / (std::f64::consts::PI * r2 * r2) * d * d;
                }
            }
            let f = occluder_form_factor(px, pz);
            assert!((f - sum).abs() < 1e-5, "({px}, {pz}): {f} vs {sum}");
        }
    }

    #[test]
    fn write_bundled_writes_five_files() {
        let dir = temp_dir("bundled");
        let paths = write_bundled(&dir.join("scenes")).unwrap();
        assert_eq!(paths.len(), 5);
        for p in &paths {
            let (doc, meshes) = read_back(p);
            assert!(doc.nodes().count() >= 1);
            check_winding(&meshes);
        }
        assert!(paths[2].ends_with("furnace.gltf"));
        std::fs::remove_dir_all(&dir).ok();
    }
}
