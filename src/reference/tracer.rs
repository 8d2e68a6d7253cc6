//! The scene as the path tracer sees it: triangles in f64 with their geometric normals,
//! materials, the BVH, the emitter table next-event estimation samples from, and the ray
//! offset. Built once per reference; checks the scene's indices on the way in.

use anyhow::{bail, ensure, Result};
use glam::{DVec2, DVec3};

use super::bvh::{Bvh, Hit, Ray};
use super::sampling::area;
use super::Lighting;
use crate::scene::texture::{TextureImage, TextureRef};
use crate::scene::{Cutout, Scene};

/// Ray origins move this far (times the scene's size) off their surface along its normal.
const OFFSET_SCALE: f64 = 1e-9;
/// Rec. 709 luminance, to share emitter samples out by brightness.
const LUMINANCE: DVec3 = DVec3::new(0.2126, 0.7152, 0.0722);

/// One non-degenerate triangle, world space.
#[derive(Clone, Debug)]
pub(super) struct Surface {
    pub(super) p: [DVec3; 3],
    /// Geometric front normal (counter-clockwise winding).
    pub(super) normal: DVec3,
    /// Light-map UVs (zeros on a surface without them).
    pub(super) uv: [DVec2; 3],
    /// TEXCOORD_0, where colour textures are read (with `uv` for TEXCOORD_1).
    pub(super) uv0: [DVec2; 3],
    /// `None`: no light map; the surface occludes and emits but reflects nothing, as in
    /// the bake (it keeps no irradiance to reflect).
    pub(super) lightmap: Option<usize>,
    pub(super) material: usize,
    /// Density per unit area with which next-event estimation picks points on this
    /// triangle (0 for non-emitters).
    pub(super) emit_pdf_area: f64,
}

#[derive(Clone, Copy, Debug)]
pub(super) struct Material {
    pub(super) albedo: DVec3,
    pub(super) emission: DVec3,
    pub(super) double_sided: bool,
    /// Textures that multiply `albedo` and `emission`, read at each point's own UVs.
    pub(super) albedo_texture: Option<TextureRef>,
    pub(super) emission_texture: Option<TextureRef>,
    /// `alphaMode: MASK`: the surface is there only where its alpha reaches the cutoff.
    pub(super) cutout: Option<Cutout>,
}

/// The scene as the path tracer sees it.
pub(super) struct Tracer<'a> {
    pub(super) surfaces: Vec<Surface>,
    pub(super) materials: Vec<Material>,
    pub(super) bvh: Bvh,
    /// Emissive surfaces and their cumulative selection probabilities (last = 1).
    pub(super) emitters: Vec<u32>,
    pub(super) emitter_cdf: Vec<f64>,
    pub(super) offset: f64,
    pub(super) max_bounces: u32,
    pub(super) lighting: &'a Lighting<'a>,
    /// The scene's colour images (what [`Material`]'s textures index).
    pub(super) textures: std::sync::Arc<[TextureImage]>,
}

impl<'a> Tracer<'a> {
    pub(super) fn new(scene: &Scene, lighting: &'a Lighting<'a>, max_bounces: u32) -> Result<Self> {
        let materials: Vec<Material> = scene
            .materials
            .iter()
            .map(|m| Material {
                albedo: m.albedo.as_dvec3(),
                emission: m.emission.as_dvec3().max(DVec3::ZERO),
                double_sided: m.double_sided,
                albedo_texture: m.base_color_texture,
                emission_texture: m.emissive_texture,
                cutout: m.cutout(),
            })
            .collect();
        let mut surfaces = surfaces_of(scene, materials.len())?;
        let (emitters, emitter_cdf) = emitter_table(&mut surfaces, &materials);
        let scale = surfaces
            .iter()
            .flat_map(|s| s.p)
            .map(|p| p.abs().max_element())
            .fold(0.0, f64::max)
            .max(1e-3);
        let bvh = Bvh::build(&surfaces.iter().map(|s| s.p).collect::<Vec<_>>());
        Ok(Self {
            surfaces,
            materials,
            bvh,
            emitters,
            emitter_cdf,
            offset: OFFSET_SCALE * scale,
            max_bounces,
            lighting,
            textures: scene.textures.clone(),
        })
    }

    /// The closest surface along `ray` (cut-away parts let it through).
    pub(super) fn closest(&self, ray: &Ray) -> Option<Hit> {
        self.bvh.closest_accepted(ray, f64::INFINITY, |tri, t| {
            self.solid(&self.surfaces[tri as usize], ray.origin + ray.dir * t)
        })
    }

    /// Whether a surface blocks `ray` before `t_max` (cut-away parts do not).
    pub(super) fn occluded(&self, ray: &Ray, t_max: f64) -> bool {
        self.bvh.occluded_accepted(ray, t_max, |tri, t| {
            self.solid(&self.surfaces[tri as usize], ray.origin + ray.dir * t)
        })
    }

    /// Whether surface `s` exists at its point `x`: false on the cut-away parts of a
    /// cut-out (alpha = factor × baseColorTexture alpha below the cutoff).
    pub(super) fn solid(&self, s: &Surface, x: DVec3) -> bool {
        let m = &self.materials[s.material];
        let Some(cutout) = m.cutout else {
            return true;
        };
        let alpha = m.albedo_texture.map_or(1.0, |t| {
            let b = barycentric(&s.p, x);
            let uv = if t.tex_coord == 1 { &s.uv } else { &s.uv0 };
            let uv = uv[0] * b[0] + uv[1] * b[1] + uv[2] * b[2];
            t.sample_alpha(&self.textures, uv.as_vec2())
        });
        cutout.factor_alpha * alpha >= cutout.cutoff
    }

    /// Radiance the surface sends from its point `x` towards a viewer on its front
    /// (`front`) or back side (nothing from cut-away parts).
    pub(super) fn emitted(&self, s: &Surface, x: DVec3, front: bool) -> DVec3 {
        let m = &self.materials[s.material];
        if !(front || m.double_sided) || !self.solid(s, x) {
            return DVec3::ZERO;
        }
        match &m.emission_texture {
            Some(t) => m.emission * self.texture_at(t, s, x),
            None => m.emission,
        }
    }

    /// Albedo of the surface at its point `x` (black without a light map, like the bake).
    pub(super) fn albedo(&self, s: &Surface, x: DVec3) -> DVec3 {
        if s.lightmap.is_none() {
            return DVec3::ZERO;
        }
        let m = &self.materials[s.material];
        match &m.albedo_texture {
            Some(t) => m.albedo * self.texture_at(t, s, x),
            None => m.albedo,
        }
    }

    /// Texture `t` read at the UVs of point `x` of surface `s`.
    fn texture_at(&self, t: &TextureRef, s: &Surface, x: DVec3) -> DVec3 {
        let b = barycentric(&s.p, x);
        let uv = if t.tex_coord == 1 { &s.uv } else { &s.uv0 };
        let uv = uv[0] * b[0] + uv[1] * b[1] + uv[2] * b[2];
        t.sample(&self.textures, uv.as_vec2()).as_dvec3()
    }
}

/// Barycentric coordinates of `x` (on or near the triangle's plane) in triangle `p`.
fn barycentric(p: &[DVec3; 3], x: DVec3) -> [f64; 3] {
    let (e1, e2, d) = (p[1] - p[0], p[2] - p[0], x - p[0]);
    let (d11, d12, d22) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
    let (d1, d2) = (d.dot(e1), d.dot(e2));
    let det = d11 * d22 - d12 * d12;
    if det <= 0.0 {
        return [1.0, 0.0, 0.0];
    }
    let b1 = (d22 * d1 - d12 * d2) / det;
    let b2 = (d11 * d2 - d12 * d1) / det;
    [1.0 - b1 - b2, b1, b2]
}

/// Every triangle of the scene with area, in world space; fails on an instance whose
/// material, light map, UV count or indices are out of range (of `materials` materials).
fn surfaces_of(scene: &Scene, materials: usize) -> Result<Vec<Surface>> {
    let mut surfaces = Vec::with_capacity(scene.triangle_count());
    for inst in &scene.instances {
        let what = || format!("node '{}' (mesh '{}')", inst.node, inst.mesh);
        ensure!(
            inst.material < materials,
            "{}: material {} of {}",
            what(),
            inst.material,
            materials
        );
        ensure!(
            inst.lightmap.map_or(true, |m| m < scene.lightmaps.len()),
            "{}: light map {:?} of {}",
            what(),
            inst.lightmap,
            scene.lightmaps.len()
        );
        ensure!(
            inst.lightmap_uvs.len() == inst.positions.len()
                || (inst.lightmap.is_none() && inst.lightmap_uvs.is_empty()),
            "{}: {} light-map uvs for {} positions",
            what(),
            inst.lightmap_uvs.len(),
            inst.positions.len()
        );
        for tri in inst.indices.chunks_exact(3) {
            if let Some(&i) = tri.iter().find(|&&i| i as usize >= inst.positions.len()) {
                bail!(
                    "{}: index {i} past {} vertices",
                    what(),
                    inst.positions.len()
                );
            }
            let at = |k: usize| tri[k] as usize;
            let p = [0, 1, 2].map(|k| inst.positions[at(k)].as_dvec3());
            let normal = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
            if normal == DVec3::ZERO {
                continue; // no area: nothing to hit, light or sample
            }
            surfaces.push(Surface {
                p,
                normal,
                uv: [0, 1, 2].map(|k| {
                    let uv = inst.lightmap_uvs.get(at(k)).copied().unwrap_or_default();
                    uv.as_dvec2()
                }),
                uv0: [0, 1, 2].map(|k| inst.uv0[at(k)].as_dvec2()),
                lightmap: inst.lightmap,
                material: inst.material,
                emit_pdf_area: 0.0,
            });
        }
    }
    Ok(surfaces)
}

/// The emissive surfaces and their cumulative selection probabilities (last = 1), and each
/// emitter's `emit_pdf_area`.
fn emitter_table(surfaces: &mut [Surface], materials: &[Material]) -> (Vec<u32>, Vec<f64>) {
    // Emitters, weighted by area × luminance.
    let weight = |s: &Surface| area(&s.p) * materials[s.material].emission.dot(LUMINANCE);
    let total: f64 = surfaces.iter().map(weight).sum();
    let (mut emitters, mut emitter_cdf) = (Vec::new(), Vec::new());
    if total > 0.0 {
        let mut acc = 0.0;
        for (i, s) in surfaces.iter_mut().enumerate() {
            let w = weight(s);
            if w > 0.0 {
                acc += w;
                emitters.push(i as u32);
                emitter_cdf.push(acc / total);
                s.emit_pdf_area = materials[s.material].emission.dot(LUMINANCE) / total;
            }
        }
        if let Some(last) = emitter_cdf.last_mut() {
            *last = 1.0;
        }
    }
    (emitters, emitter_cdf)
}
