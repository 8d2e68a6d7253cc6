//! Light samples for the direct pass: stratified points on emissive triangles (and, from
//! the scene's punctual lights, point, spot and directional lights), in the GPU layout of
//! `struct Light` in `glsl/include/buffers.glsl`.
//!
//! Emitter sampling. A triangle is chosen with probability ∝ area × luminance of its
//! emitted radiance, and a point uniformly inside it, so a sample's pdf per unit area is
//! p = P(triangle) / area and its weight Le / (p N) = Le · area / (P(triangle) N). The N
//! points come from a Hammersley set ((j + s) / N, φ₂(j) + s') with one random shift per
//! seed: the first coordinate picks the triangle through the inverse CDF (so every
//! triangle gets its share of samples to within one), the remainder of it and the second
//! coordinate place the point, which keeps points on one quad evenly spread.

use bytemuck::{Pod, Zeroable};
use glam::{Vec2, Vec3};

use super::sampling::directions::{radical_inverse, SplitMix64};
use crate::scene::texture::{TextureImage, TextureRef};
use crate::scene::{LightKind, Scene};
use crate::vk::shaders::shared;

/// One light sample, laid out like `struct Light` (96 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct GpuLight {
    pub position: [f32; 4],
    pub axis: [f32; 4],
    pub frame_u: [f32; 4],
    pub frame_v: [f32; 4],
    pub power: [f32; 4],
    pub shadow: [u32; 4],
}

/// Faces +w, ±u, ±v: the hemisphere in front of a one-sided emitter.
pub const FRONT_HEMISPHERE_FACES: u32 = 0b01_1111;
pub const ALL_FACES: u32 = 0b11_1111;

pub fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

impl GpuLight {
    pub fn kind(&self) -> u32 {
        self.axis[3] as u32
    }

    /// Cube faces (bit mask) or 1 for a directional light's single window.
    pub fn face_mask(&self) -> u32 {
        self.shadow[2]
    }

    fn with_frame(mut self, axis: Vec3) -> Self {
        let (u, v) = axis.any_orthonormal_pair();
        self.axis[..3].copy_from_slice(&axis.to_array());
        self.frame_u[..3].copy_from_slice(&u.to_array());
        self.frame_v[..3].copy_from_slice(&v.to_array());
        self
    }
}

#[derive(Clone, Copy)]
struct EmissiveTriangle {
    corners: [Vec3; 3],
    normal: Vec3,
    area: f32,
    /// The material's emitted radiance (its factor when textured).
    emission: Vec3,
    double_sided: bool,
    /// An `emissiveTexture` and the corners' UVs it reads: a sample's radiance is the
    /// factor times the texture at its point.
    texture: Option<(TextureRef, [Vec2; 3])>,
    /// For a cut-out material: the material and the corners' TEXCOORD_0 and TEXCOORD_1,
    /// so samples on cut-away parts are dropped (they emit nothing).
    cutout: Option<(usize, [Vec2; 3], [Vec2; 3])>,
    /// The luminance the triangle is picked by (× its area): the emission's for an
    /// untextured one; for a piece of a textured one (see [`split_by_texture`]) the
    /// texture's mean over its corners and centre, kept above a floor so that no emitting
    /// point loses all its density.
    pick_luminance: f32,
}

/// Pieces of a textured emitter cover at most this many texture pixels, so the four points
/// a piece's luminance is read at see every pixel...
const SPLIT_PIXELS: f32 = 0.5;
/// ... unless that would take more than this many halvings of its sides (4⁶ pieces).
const MAX_SPLIT_DEPTH: u32 = 6;
/// A piece's picking luminance is at least this fraction of its factor's, so that pieces
/// whose sampled points happen to be dark still get samples where they emit (the estimate
/// stays unbiased; only the variance depends on how good the picking is).
const PICK_FLOOR: f32 = 1e-3;

/// Emitters picked by the power they send, not by their factor: a textured emitter (a
/// screen, a neon sign, a window with a dark frame) is cut into pieces of under a texture
/// pixel, each picked by area × its texture's luminance, so light samples land where
/// light comes from.
fn split_by_texture(
    tri: EmissiveTriangle,
    images: &[TextureImage],
    out: &mut Vec<EmissiveTriangle>,
) {
    let Some((texture, uv)) = tri.texture else {
        out.push(tri);
        return;
    };
    let image = &images[texture.image];
    let at = |u: Vec2| texture.transform.map_or(u, |t| t.apply(u));
    let (a, b, c) = (at(uv[0]), at(uv[1]), at(uv[2]));
    let pixels = 0.5 * (b - a).perp_dot(c - a).abs() * (image.width * image.height) as f32;
    let mut depth = 0;
    while depth < MAX_SPLIT_DEPTH && pixels / 4f32.powi(depth as i32) > SPLIT_PIXELS {
        depth += 1;
    }
    split(tri, depth, images, out);
}

/// The four midpoint children of a triangle, as barycentric corners; all keep its winding.
const CHILDREN: [[[f32; 3]; 3]; 4] = [
    [[1.0, 0.0, 0.0], [0.5, 0.5, 0.0], [0.5, 0.0, 0.5]],
    [[0.5, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.5, 0.5]],
    [[0.5, 0.0, 0.5], [0.0, 0.5, 0.5], [0.0, 0.0, 1.0]],
    [[0.5, 0.5, 0.0], [0.0, 0.5, 0.5], [0.5, 0.0, 0.5]],
];

fn split(
    tri: EmissiveTriangle,
    depth: u32,
    images: &[TextureImage],
    out: &mut Vec<EmissiveTriangle>,
) {
    if depth == 0 {
        let (texture, uv) = tri.texture.expect("only textured emitters are split");
        let mean = [
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
            [1.0 / 3.0; 3],
        ]
        .iter()
        .map(|&b| luminance(texture.sample(images, blend(&uv, b))))
        .sum::<f32>()
            / 4.0;
        let floor = PICK_FLOOR * luminance(tri.emission);
        out.push(EmissiveTriangle {
            pick_luminance: (luminance(tri.emission) * mean).max(floor),
            ..tri
        });
        return;
    }
    for child in CHILDREN {
        let map = |v: &[Vec2; 3]| child.map(|b| blend(v, b));
        let piece = EmissiveTriangle {
            corners: child
                .map(|b| tri.corners[0] * b[0] + tri.corners[1] * b[1] + tri.corners[2] * b[2]),
            area: tri.area / 4.0,
            texture: tri.texture.map(|(t, uv)| (t, map(&uv))),
            cutout: tri.cutout.map(|(m, uv0, uv1)| (m, map(&uv0), map(&uv1))),
            ..tri
        };
        split(piece, depth - 1, images, out);
    }
}

fn blend(v: &[Vec2; 3], b: [f32; 3]) -> Vec2 {
    v[0] * b[0] + v[1] * b[1] + v[2] * b[2]
}

/// The scene's emissive triangles, each once: an exact duplicate (same corners, same facing,
/// e.g. a mesh instanced twice in place) is skipped, because a receiver sees only one of two
/// coincident surfaces, and sampling both would double their light.
fn emissive_triangles(scene: &Scene, sampled: &[bool]) -> Vec<EmissiveTriangle> {
    let mut out = Vec::new();
    let quantum = 1e-6 * scene.bounds.radius().max(f32::MIN_POSITIVE);
    let key = |corners: &[Vec3; 3], normal: Vec3| {
        let q = |v: Vec3| (v / quantum).round().as_ivec3().to_array();
        let mut c = corners.map(q);
        c.sort();
        (c, q(normal * quantum * 1e3))
    };
    let mut seen = std::collections::HashSet::new();
    for instance in &scene.instances {
        let material = &scene.materials[instance.material];
        if luminance(material.emission) <= 0.0 || !sampled[instance.material] {
            continue;
        }
        for tri in instance.indices.chunks_exact(3) {
            let corners = [tri[0], tri[1], tri[2]].map(|i| instance.positions[i as usize]);
            let cross = (corners[1] - corners[0]).cross(corners[2] - corners[0]);
            let area = 0.5 * cross.length();
            if !(area > 0.0 && area.is_finite()) {
                continue;
            }
            if !seen.insert(key(&corners, cross.normalize())) {
                continue;
            }
            let texture = material.emissive_texture.map(|t| {
                let uv = t.uvs(instance);
                (t, [tri[0], tri[1], tri[2]].map(|i| uv[i as usize]))
            });
            // (An instance without a light map may have no TEXCOORD_1: zeros, as on the GPU.)
            let corner_uvs = |uv: &[Vec2]| {
                [tri[0], tri[1], tri[2]].map(|i| uv.get(i as usize).copied().unwrap_or_default())
            };
            let cutout = material.cutout().map(|_| {
                let uv0 = corner_uvs(&instance.uv0);
                (instance.material, uv0, corner_uvs(&instance.lightmap_uvs))
            });
            let triangle = EmissiveTriangle {
                corners,
                normal: cross.normalize(),
                area,
                emission: material.emission,
                double_sided: material.double_sided,
                texture,
                cutout,
                pick_luminance: luminance(material.emission),
            };
            split_by_texture(triangle, &scene.textures, &mut out);
        }
    }
    out
}

/// A material whose emitting surfaces cover more than this fraction of the scene's surface
/// area is lit through the bundles, not sampled: large emitters (glowing walls, a furnace)
/// subtend large solid angles, which bundle directions find often and without the 1/d²
/// spikes point samples give next to them (a furnace of emitting walls at 32² texels: 256
/// light samples leave a 25 % worst texel, bundles alone 0.01 %). Small emitters (a lamp)
/// are what light sampling is for.
pub const LARGE_EMITTER_AREA_FRACTION: f64 = 0.05;

/// Per material: its emitting area as a fraction of the scene's surface area.
pub fn emitter_area_fractions(scene: &Scene) -> Vec<f64> {
    let mut area = vec![0.0f64; scene.materials.len()];
    let mut total = 0.0f64;
    for instance in &scene.instances {
        for tri in instance.indices.chunks_exact(3) {
            let p = [tri[0], tri[1], tri[2]].map(|i| instance.positions[i as usize]);
            let a = 0.5 * (p[1] - p[0]).cross(p[2] - p[0]).length() as f64;
            if a.is_finite() {
                total += a;
                area[instance.material] += a;
            }
        }
    }
    scene
        .materials
        .iter()
        .zip(area)
        .map(|(m, a)| {
            if luminance(m.emission) > 0.0 && total > 0.0 {
                a / total
            } else {
                0.0
            }
        })
        .collect()
}

/// Per material: whether the direct pass samples its emission (it emits, covers at most
/// [`LARGE_EMITTER_AREA_FRACTION`] of the scene, and light sampling is on).
pub fn sampled_materials(scene: &Scene, direct_light: bool) -> Vec<bool> {
    emitter_area_fractions(scene)
        .into_iter()
        .map(|f| direct_light && f > 0.0 && f <= LARGE_EMITTER_AREA_FRACTION)
        .collect()
}

/// Total emitted power proxy Σ area × luminance(Le), textures included (0 when nothing
/// emits).
pub fn emitter_weight(scene: &Scene) -> f64 {
    emissive_triangles(scene, &vec![true; scene.materials.len()])
        .iter()
        .map(|t| t.area as f64 * t.pick_luminance as f64)
        .sum()
}

/// One of [`emitter_halves`]: its samples, and its share of the whole estimate.
pub struct EmitterHalf {
    pub lights: Vec<GpuLight>,
    pub share: f64,
}

/// Mixes the second half's seed away from the first's.
const SECOND_HALF_SEED: u64 = 0x5ec0_4d4a_1f5e_ed00;

/// `count` light samples as two independently randomized sets of ⌈count/2⌉ and ⌊count/2⌋
/// points ([`emitter_samples`] with their own seeds), each weighted by its share of `count`:
/// together they are one estimate of the emitters' light, and their difference measures its
/// noise ([`super::direct::DirectLight::variance`]). The odd and even points of one
/// stratified set are no such pair: their difference read about 5× the set's error.
pub fn emitter_halves(scene: &Scene, sampled: &[bool], count: u32, seed: u64) -> [EmitterHalf; 2] {
    [
        (count - count / 2, seed),
        (count / 2, seed ^ SECOND_HALF_SEED),
    ]
    .map(|(n, seed)| {
        let share = f64::from(n) / f64::from(count.max(1));
        let mut lights = emitter_samples(scene, sampled, n, seed);
        for light in &mut lights {
            for c in &mut light.power[..3] {
                *c *= share as f32;
            }
        }
        EmitterHalf { lights, share }
    })
}

/// `count` stratified light samples on the emitters of the `sampled` materials (empty if
/// none emits).
pub fn emitter_samples(scene: &Scene, sampled: &[bool], count: u32, seed: u64) -> Vec<GpuLight> {
    let triangles = emissive_triangles(scene, sampled);
    if triangles.is_empty() || count == 0 {
        return Vec::new();
    }
    let weights: Vec<f64> = triangles
        .iter()
        .map(|t| t.area as f64 * t.pick_luminance as f64)
        .collect();
    let total: f64 = weights.iter().sum();
    let mut cdf = Vec::with_capacity(weights.len() + 1);
    cdf.push(0.0f64);
    for w in &weights {
        cdf.push(cdf.last().unwrap() + w / total);
    }

    let mut rng = SplitMix64::new(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ 0x11_6874);
    let shift = (rng.next_f64(), rng.next_f64());
    let n = count as f64;
    let scene_scale = scene.bounds.radius().max(f32::MIN_POSITIVE);
    (0..count)
        .filter_map(|j| {
            let u1 = ((j as f64 + shift.0) / n).min(1.0 - f64::EPSILON);
            let u2 = (radical_inverse(j as u64, 2) + shift.1).fract();
            let t = cdf.partition_point(|&c| c <= u1).clamp(1, triangles.len()) - 1;
            let probability = cdf[t + 1] - cdf[t];
            let u1 = ((u1 - cdf[t]) / probability).clamp(0.0, 1.0);
            let tri = &triangles[t];
            let a = u1.sqrt() as f32;
            let b = u2 as f32;
            let point = tri.corners[0] * (1.0 - a)
                + tri.corners[1] * (a * (1.0 - b))
                + tri.corners[2] * (a * b);
            // Lift the point off its own surface so the emitter does not shadow itself; the
            // near plane sits below the lift.
            let lift = 1e-3 * tri.area.sqrt() + 1e-6 * scene_scale;
            let at = |uv: &[Vec2; 3]| uv[0] * (1.0 - a) + uv[1] * (a * (1.0 - b)) + uv[2] * (a * b);
            if let Some((m, uv0, uv1)) = &tri.cutout {
                if !scene.materials[*m].is_solid_at(&scene.textures, at(uv0), at(uv1)) {
                    return None; // a point on a cut-away part emits nothing
                }
            }
            let emission = match &tri.texture {
                Some((t, uv)) => tri.emission * t.sample(&scene.textures, at(uv)),
                None => tri.emission,
            };
            let weight = emission * (tri.area / (probability * n) as f32);
            let mut light = GpuLight {
                position: [0.0; 4],
                axis: [0.0, 0.0, 0.0, shared::LIGHT_AREA_SAMPLE as f32],
                frame_u: [0.0, 0.0, 0.0, 0.5 * lift],
                frame_v: [0.0, 0.0, 0.0, -1.0],
                power: [weight.x, weight.y, weight.z, -1.0],
                shadow: [
                    0,
                    0,
                    if tri.double_sided {
                        ALL_FACES
                    } else {
                        FRONT_HEMISPHERE_FACES
                    },
                    tri.double_sided as u32,
                ],
            }
            .with_frame(tri.normal);
            let lifted = point + tri.normal * lift;
            light.position[..3].copy_from_slice(&lifted.to_array());
            Some(light)
        })
        .collect()
}

/// The scene's punctual lights as light samples: point and spot lights keep a shadow cube
/// (a spot light only the faces its cone reaches), a directional light one orthographic
/// window over the scene's bounding sphere (a single bundle along the light: exact
/// visibility up to its pixel size).
pub fn punctual_lights(scene: &Scene) -> Vec<GpuLight> {
    let radius = scene.bounds.radius().max(f32::MIN_POSITIVE);
    scene
        .lights
        .iter()
        .filter(|l| l.intensity.max_element() > 0.0)
        .map(|l| {
            let power = [l.intensity.x, l.intensity.y, l.intensity.z, -1.0];
            match l.kind {
                LightKind::Directional => {
                    let c = scene.bounds.center();
                    GpuLight {
                        position: [c.x, c.y, c.z, 0.0],
                        axis: [0.0, 0.0, 0.0, shared::LIGHT_DIRECTIONAL as f32],
                        frame_u: [0.0, 0.0, 0.0, radius * 1.001],
                        frame_v: [0.0, 0.0, 0.0, -1.0],
                        power,
                        shadow: [0, 0, 1, 0],
                    }
                    .with_frame(l.direction)
                }
                LightKind::Point | LightKind::Spot { .. } => {
                    let (cos_outer, cos_inner, faces) = match l.kind {
                        LightKind::Spot {
                            inner_cone,
                            outer_cone,
                        } => (
                            outer_cone.cos(),
                            inner_cone.cos(),
                            // A cone of up to 45° fits the forward face's 90° frustum.
                            if outer_cone <= std::f32::consts::FRAC_PI_4 {
                                1
                            } else {
                                FRONT_HEMISPHERE_FACES
                            },
                        ),
                        _ => (-1.0, -1.0, ALL_FACES),
                    };
                    let p = l.position;
                    GpuLight {
                        position: [p.x, p.y, p.z, l.range.unwrap_or(0.0)],
                        axis: [0.0, 0.0, 0.0, shared::LIGHT_POINT as f32],
                        frame_u: [0.0, 0.0, 0.0, 1e-5 * radius],
                        frame_v: [0.0, 0.0, 0.0, cos_outer],
                        power: [power[0], power[1], power[2], cos_inner],
                        shadow: [0, 0, faces, 0],
                    }
                    .with_frame(l.direction)
                }
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{Instance, LightmapDesc, Material};

    fn quad_scene(emission: [f32; 3], corners: [Vec3; 4]) -> Scene {
        let mut bounds = crate::scene::Aabb::empty();
        corners.iter().for_each(|&p| bounds.extend(p));
        Scene {
            source: "test".into(),
            materials: vec![Material {
                name: "light".into(),
                albedo: Vec3::ZERO,
                emission: Vec3::from(emission),
                double_sided: false,
                tessellation: None,
                base_color_texture: None,
                emissive_texture: None,
                normal_texture: None,
                alpha_mode: crate::scene::AlphaMode::Opaque,
            }],
            instances: vec![Instance {
                node: "light".into(),
                mesh: "light".into(),
                source: None,
                positions: corners.to_vec(),
                normals: vec![Vec3::Y; 4],
                lightmap_uvs: vec![glam::Vec2::ZERO; 4],
                uv0: vec![glam::Vec2::ZERO; 4],
                indices: vec![0, 1, 2, 0, 2, 3],
                material: 0,
                lightmap: Some(0),
            }],
            lightmaps: vec![LightmapDesc {
                name: "lm".into(),
                wanted_name: None,
                width: 1,
                height: 1,
                nodes: vec!["light".into()],
                meshes: vec!["light".into()],
                generated_uvs: None,
            }],
            unmapped: Vec::new(),
            environment: Vec3::ZERO,
            environment_map: None,
            lights: Vec::new(),
            height_maps: Vec::new(),
            textures: Vec::new().into(),
            cameras: Vec::new(),
            bounds,
            expected: None,
        }
    }

    #[test]
    fn emitter_samples_carry_the_whole_power_and_spread_evenly() {
        // A 2 x 1 m quad facing -y (wound clockwise seen from above), radiance (3, 2, 1).
        let corners = [
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(2.0, 1.0, 0.0),
            Vec3::new(2.0, 1.0, 1.0),
            Vec3::new(0.0, 1.0, 1.0),
        ];
        let scene = quad_scene([3.0, 2.0, 1.0], corners);
        let n = 64;
        let samples = emitter_samples(&scene, &[true], n, 9);
        assert_eq!(samples.len(), n as usize);
        // Σ weight = Le · area.
        let sum: Vec3 = samples
            .iter()
            .map(|s| Vec3::from_slice(&s.power[..3]))
            .sum();
        assert!((sum - Vec3::new(6.0, 4.0, 2.0)).length() < 1e-4, "{sum}");
        // Normal follows the winding; points lie (lifted a hair) on the quad.
        for s in &samples {
            assert!((Vec3::from_slice(&s.axis[..3]) - Vec3::NEG_Y).length() < 1e-6);
            let p = Vec3::from_slice(&s.position[..3]);
            assert!(
                (p.y - 1.0).abs() < 2e-3
                    && (0.0..=2.0).contains(&p.x)
                    && (0.0..=1.0).contains(&p.z)
            );
            assert_eq!(s.face_mask(), FRONT_HEMISPHERE_FACES);
        }
        // Stratified: the sample mean of x and z hits the quad's centroid (1, 0.5) far more
        // closely than 64 independent points would (their standard error is 0.072 and 0.036).
        let mean = samples
            .iter()
            .map(|s| Vec3::from_slice(&s.position[..3]))
            .sum::<Vec3>()
            / n as f32;
        assert!(
            (mean.x - 1.0).abs() < 0.02 && (mean.z - 0.5).abs() < 0.02,
            "{mean}"
        );
    }

    /// The 2 × 1 m quad at y = 1 (u = x / 2, v = z), emitting `factor` times a nearest,
    /// clamped emissive texture of `width` × `height` linear `texels`.
    fn textured_quad(factor: f32, width: u32, height: u32, texels: Vec<Vec3>) -> Scene {
        use crate::scene::texture::{TextureImage, TextureRef, Wrap};
        let corners = [
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(2.0, 1.0, 0.0),
            Vec3::new(2.0, 1.0, 1.0),
            Vec3::new(0.0, 1.0, 1.0),
        ];
        let mut scene = quad_scene([factor; 3], corners);
        scene.instances[0].uv0 = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
            .map(glam::Vec2::from)
            .to_vec();
        scene.textures = vec![TextureImage {
            name: "emission".into(),
            width,
            height,
            texels,
            alpha: Vec::new(),
        }]
        .into();
        scene.materials[0].emissive_texture = Some(TextureRef {
            image: 0,
            tex_coord: 0,
            wrap: [Wrap::ClampToEdge; 2],
            nearest: true,
            transform: None,
        });
        scene
    }

    /// A 2 × 1 m quad of factor 100 whose 16 × 16 emissive texture is black but for one
    /// pixel: samples are picked by the texture's power, so many land on that pixel (picked
    /// by the factor, 1 in 256 would), and together they still carry its power.
    #[test]
    fn textured_emitters_are_sampled_where_they_emit() {
        let (bright_x, bright_y) = (5usize, 9usize);
        let mut texels = vec![Vec3::ZERO; 256];
        texels[bright_y * 16 + bright_x] = Vec3::ONE;
        let scene = textured_quad(100.0, 16, 16, texels);
        let samples = emitter_samples(&scene, &[true], 64, 3);
        // u = x / 2, v = z over the quad: the pixel is x in [10/16, 12/16], z in [9/16, 10/16].
        let on_pixel = samples
            .iter()
            .filter(|s| {
                let (x, z) = (s.position[0] * 8.0, s.position[2] * 16.0);
                x.floor() as usize == bright_x && z.floor() as usize == bright_y
            })
            .count();
        let sum: f32 = samples.iter().map(|s| s.power[0]).sum();
        let exact = 100.0 * 2.0 / 256.0;
        eprintln!("{on_pixel} of 64 samples on the pixel; power {sum} against {exact}");
        // Measured: 26 of 64 on the pixel (pieces along its edges read its light at a corner
        // and take some samples beside it), power within 1.8 %.
        assert!(
            on_pixel >= 16,
            "only {on_pixel} of 64 samples on the emitting pixel"
        );
        assert!(
            (sum - exact).abs() < 0.05 * exact,
            "power {sum}, exact {exact}"
        );
    }

    #[test]
    fn samples_on_a_textured_emitter_carry_the_texture_at_their_points() {
        // The 2 x 1 m quad again, radiance factor 2, its emissive texture black for u < 1/2
        // and white beyond (nearest): samples on the black half carry nothing, and the sum
        // is the power of the white half, 2 · 1 m².
        let scene = textured_quad(2.0, 2, 1, vec![Vec3::ZERO, Vec3::ONE]);
        let samples = emitter_samples(&scene, &[true], 256, 3);
        let mut sum = Vec3::ZERO;
        for s in &samples {
            let power = Vec3::from_slice(&s.power[..3]);
            let bright = s.position[0] > 1.0;
            assert!(
                bright == (power.x > 0.0),
                "x {} power {power}",
                s.position[0]
            );
            sum += power;
        }
        // Stratified points: within one sample's weight (2 · 2 m² / 256) of the exact 2.
        assert!(
            (sum - Vec3::splat(2.0)).abs().max_element() < 4.0 / 256.0 + 1e-4,
            "{sum}"
        );
    }

    #[test]
    fn nothing_emits_no_samples() {
        let corners = [Vec3::ZERO, Vec3::X, Vec3::new(1.0, 0.0, 1.0), Vec3::Z];
        assert!(emitter_samples(&quad_scene([0.0; 3], corners), &[true], 16, 1).is_empty());
    }
}
