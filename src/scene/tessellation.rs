//! Per-material tessellation: what a material asks for (its glTF extras), the level each
//! edge gets, and a CPU evaluation of the very formulas of `glsl/tess/tessellation.glsl`.
//!
//! The CPU side exists for two reasons only: the bake plan's summary (how many triangles a
//! mesh becomes, which edges wanted more than the device allows) and tests, where a mesh
//! tessellated here (finely and uniformly) is the oracle the hardware stages are held to.
//! Bakes draw tessellated materials through the shared hardware stages.
//!
//! Schema, in a material's `extras`:
//! ```json
//! {"bundlebake": {"tessellation": {
//!     "mode": "flat" | "phong" | "pn",
//!     "edge_length": 0.05,            // world units per generated edge (or "level": 8)
//!     "phong_alpha": 0.75,            // Phong shape factor (default 0.75)
//!     "displacement": {"texture": 2, "scale": 0.1, "bias": 0.0}
//! }}}
//! ```
//! `texture` is a glTF texture index; its first channel is the height in [0, 1], read with
//! TEXCOORD_0, bilinear and wrapping (glTF's default sampler). The surface point moves along
//! the surface normal by `scale · height + bias`.

use anyhow::{bail, Result};
use glam::{Vec2, Vec3};
use serde_json::Value;

use super::Instance;

/// How a material's triangles are refined (`TESS_*` in `glsl/include/bindings.glsl`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TessellationMode {
    Flat = 0,
    Phong = 1,
    Pn = 2,
}

/// How finely: a world-space edge-length target, or one level for every edge. Both are
/// view-independent, so bake and runtime produce the same surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TessellationDensity {
    EdgeLength(f32),
    Level(u32),
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Displacement {
    /// Index into [`super::Scene::height_maps`].
    pub height_map: usize,
    pub scale: f32,
    pub bias: f32,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tessellation {
    pub mode: TessellationMode,
    pub density: TessellationDensity,
    pub phong_alpha: f32,
    pub displacement: Option<Displacement>,
}

/// A single-channel height map in [0, 1], row 0 at v = 0.
#[derive(Clone, Debug, PartialEq)]
pub struct HeightMap {
    /// The glTF texture it came from.
    pub texture: usize,
    pub width: u32,
    pub height: u32,
    pub values: Vec<f32>,
}

impl HeightMap {
    fn texel(&self, x: i64, y: i64) -> f32 {
        let (w, h) = (self.width as i64, self.height as i64);
        self.values[(y.rem_euclid(h) * w + x.rem_euclid(w)) as usize]
    }

    /// Bilinear between texel centres, wrapping: `tess_default_height` in the shader.
    pub fn sample(&self, uv: Vec2) -> f32 {
        let p = uv * Vec2::new(self.width as f32, self.height as f32) - 0.5;
        let f = p - p.floor();
        let (x, y) = (p.x.floor() as i64, p.y.floor() as i64);
        let a = self.texel(x, y) + (self.texel(x + 1, y) - self.texel(x, y)) * f.x;
        let b = self.texel(x, y + 1) + (self.texel(x + 1, y + 1) - self.texel(x, y + 1)) * f.x;
        a + (b - a) * f.y
    }
}

/// Parses `extras.bundlebake.tessellation`; `texture_slot` maps a glTF texture index to a
/// height-map index (registering it). Errors say which key is wrong.
pub fn parse(
    value: &Value,
    mut texture_slot: impl FnMut(usize) -> Result<usize>,
) -> Result<Tessellation> {
    const WHAT: &str = "extras.bundlebake.tessellation";
    let Some(o) = value.as_object() else {
        bail!("{WHAT} must be an object");
    };
    for key in o.keys() {
        if ![
            "mode",
            "edge_length",
            "level",
            "phong_alpha",
            "displacement",
        ]
        .contains(&key.as_str())
        {
            bail!("{WHAT}: unknown key '{key}'");
        }
    }
    let mode = match o.get("mode").and_then(Value::as_str) {
        Some("flat") => TessellationMode::Flat,
        Some("phong") => TessellationMode::Phong,
        Some("pn") => TessellationMode::Pn,
        other => bail!("{WHAT}.mode must be \"flat\", \"phong\" or \"pn\", got {other:?}"),
    };
    let density = match (o.get("edge_length"), o.get("level")) {
        (Some(e), None) => match e.as_f64() {
            Some(x) if x > 0.0 && x.is_finite() => TessellationDensity::EdgeLength(x as f32),
            _ => bail!("{WHAT}.edge_length must be a positive number, got {e}"),
        },
        (None, Some(l)) => match l.as_u64() {
            Some(x) if (1..=64).contains(&x) => TessellationDensity::Level(x as u32),
            _ => bail!("{WHAT}.level must be an integer in 1..=64, got {l}"),
        },
        (Some(_), Some(_)) => bail!("{WHAT}: give edge_length or level, not both"),
        (None, None) => bail!("{WHAT} needs edge_length (world units) or level"),
    };
    let phong_alpha = match o.get("phong_alpha") {
        None => 0.75,
        Some(v) => match v.as_f64() {
            Some(a) if (0.0..=1.0).contains(&a) => a as f32,
            _ => bail!("{WHAT}.phong_alpha must be in [0, 1], got {v}"),
        },
    };
    let displacement = match o.get("displacement") {
        None => None,
        Some(d) => {
            let number = |key: &str, default: Option<f64>| -> Result<f32> {
                match (d.get(key), default) {
                    (Some(v), _) => v
                        .as_f64()
                        .filter(|x| x.is_finite())
                        .map(|x| x as f32)
                        .ok_or_else(|| {
                            anyhow::anyhow!(
                                "{WHAT}.displacement.{key} must be a finite number, got {v}"
                            )
                        }),
                    (None, Some(x)) => Ok(x as f32),
                    (None, None) => bail!("{WHAT}.displacement needs '{key}'"),
                }
            };
            let texture = match d.get("texture").and_then(Value::as_u64) {
                Some(t) => t as usize,
                None => bail!("{WHAT}.displacement.texture must be a glTF texture index"),
            };
            Some(Displacement {
                height_map: texture_slot(texture)?,
                scale: number("scale", None)?,
                bias: number("bias", Some(0.0))?,
            })
        }
    };
    Ok(Tessellation {
        mode,
        density,
        phong_alpha,
        displacement,
    })
}

impl Tessellation {
    /// The level an edge from `a` to `b` asks for, before the cap (`tess_edge_level`).
    pub fn wanted_level(&self, a: Vec3, b: Vec3) -> f32 {
        match self.density {
            TessellationDensity::EdgeLength(target) => (a.distance(b) / target).ceil().max(1.0),
            TessellationDensity::Level(level) => level as f32,
        }
    }

    /// The surface at barycentrics `b` of a triangle: position and normal, the formulas of
    /// `tess_surface` in `glsl/tess/tessellation.glsl`.
    pub fn evaluate(
        &self,
        p: [Vec3; 3],
        n: [Vec3; 3],
        uv0: [Vec2; 3],
        b: Vec3,
        heights: &[HeightMap],
    ) -> (Vec3, Vec3) {
        let smooth = (n[0] * b.x + n[1] * b.y + n[2] * b.z).normalize();
        let (mut position, normal) = match self.mode {
            TessellationMode::Pn => pn(p, n, b),
            TessellationMode::Phong => (phong(p, n, b, self.phong_alpha), smooth),
            TessellationMode::Flat => (p[0] * b.x + p[1] * b.y + p[2] * b.z, smooth),
        };
        if let Some(d) = self.displacement {
            let uv = uv0[0] * b.x + uv0[1] * b.y + uv0[2] * b.z;
            position += normal * (d.scale * heights[d.height_map].sample(uv) + d.bias);
        }
        (position, normal)
    }
}

fn phong(p: [Vec3; 3], n: [Vec3; 3], b: Vec3, alpha: f32) -> Vec3 {
    let flat = p[0] * b.x + p[1] * b.y + p[2] * b.z;
    let projected: Vec3 = (0..3)
        .map(|i| (flat - (flat - p[i]).dot(n[i]) * n[i]) * b[i])
        .sum();
    flat.lerp(projected, alpha)
}

fn pn(p: [Vec3; 3], n: [Vec3; 3], b: Vec3) -> (Vec3, Vec3) {
    let edge = |i: usize, j: usize| (2.0 * p[i] + p[j] - (p[j] - p[i]).dot(n[i]) * n[i]) / 3.0;
    let (b210, b120, b021, b012, b102, b201) = (
        edge(0, 1),
        edge(1, 0),
        edge(1, 2),
        edge(2, 1),
        edge(2, 0),
        edge(0, 2),
    );
    let e = (b210 + b120 + b021 + b012 + b102 + b201) / 6.0;
    let v = (p[0] + p[1] + p[2]) / 3.0;
    let b111 = e + (e - v) * 0.5;
    let (u, w, t) = (b.x, b.y, b.z);
    let position = p[0] * u * u * u
        + p[1] * w * w * w
        + p[2] * t * t * t
        + 3.0
            * (b210 * u * u * w
                + b120 * u * w * w
                + b201 * u * u * t
                + b021 * w * w * t
                + b102 * u * t * t
                + b012 * w * t * t)
        + 6.0 * b111 * u * w * t;
    let mid = |i: usize, j: usize| {
        let d = p[j] - p[i];
        let vij = 2.0 * d.dot(n[i] + n[j]) / d.dot(d).max(1e-30);
        (n[i] + n[j] - vij * d).normalize()
    };
    let (n110, n011, n101) = (mid(0, 1), mid(1, 2), mid(2, 0));
    let normal =
        (n[0] * u * u + n[1] * w * w + n[2] * t * t + n110 * u * w + n011 * w * t + n101 * u * t)
            .normalize();
    (position, normal)
}

/// Triangles the hardware generates for one patch with outer levels `outer` and inner level
/// `inner` under equal spacing: the rings of the inner triangle plus the strips joining
/// them to the outer edges (counted exactly as the Vulkan/OpenGL tessellator lays them out).
pub fn patch_triangles(outer: [u32; 3], inner: u32) -> u64 {
    if inner <= 1 && outer.iter().all(|&o| o <= 1) {
        return 1;
    }
    // An inner level of 1 is rounded up to 2 when any outer level exceeds 1 (the inner
    // triangle degenerates to its centre point).
    let inner = inner.max(2) as u64;
    // Innermost: level n gives ring edges of n - 2, n - 4, ...; each ring between segments
    // a (outer) and b (inner) per side contributes a + b triangles per side.
    let mut count = 0u64;
    let mut outer_segments: Vec<u64> = outer.iter().map(|&o| o as u64).collect();
    let mut ring = inner;
    loop {
        let inner_segments = ring.saturating_sub(2);
        if ring < 2 {
            break;
        }
        for &a in &outer_segments {
            count += a + inner_segments;
        }
        if inner_segments == 0 {
            // The innermost ring collapsed to a point: its triangles are already counted
            // (a + 0 per side).
            break;
        }
        if inner_segments == 1 {
            count += 1; // the central triangle
            break;
        }
        outer_segments = vec![inner_segments; 3];
        ring = inner_segments;
    }
    count
}

/// What tessellating `instance` with `t` under `cap` generates: triangles, and how many of
/// its edges wanted a level above the cap.
pub fn tessellated_counts(instance: &Instance, t: &Tessellation, cap: u32) -> (u64, u64) {
    let mut triangles = 0u64;
    let mut capped = 0u64;
    for tri in instance.indices.chunks_exact(3) {
        let p = [tri[0], tri[1], tri[2]].map(|i| instance.positions[i as usize]);
        let mut outer = [0u32; 3];
        for (k, (a, b)) in [(1, 2), (2, 0), (0, 1)].into_iter().enumerate() {
            let wanted = t.wanted_level(p[a], p[b]);
            if wanted > cap as f32 {
                capped += 1;
            }
            outer[k] = wanted.min(cap as f32) as u32;
        }
        let inner = *outer.iter().max().unwrap();
        triangles += patch_triangles(outer, inner);
    }
    (triangles, capped)
}

/// The oracle: `instance` refined uniformly into `n²` triangles per triangle on the CPU,
/// every new vertex evaluated with [`Tessellation::evaluate`] (a plain mesh, for tests).
pub fn tessellate_on_cpu(
    instance: &Instance,
    t: &Tessellation,
    heights: &[HeightMap],
    n: u32,
) -> Instance {
    // New vertices of its own: no longer the file's primitive.
    let mut out = Instance {
        source: None,
        positions: Vec::new(),
        normals: Vec::new(),
        lightmap_uvs: Vec::new(),
        uv0: Vec::new(),
        indices: Vec::new(),
        ..instance.clone()
    };
    for tri in instance.indices.chunks_exact(3) {
        let ix = [tri[0], tri[1], tri[2]].map(|i| i as usize);
        let p = ix.map(|i| instance.positions[i]);
        let nn = ix.map(|i| instance.normals[i]);
        let uv1 = ix.map(|i| instance.lightmap_uvs[i]);
        let uv0 = ix.map(|i| instance.uv0[i]);
        let base = out.positions.len() as u32;
        // Vertices (i, j) with i + j <= n: barycentrics ((n - i - j), i, j) / n.
        let mut index_of = vec![0u32; ((n + 1) * (n + 2) / 2) as usize];
        let mut k = 0usize;
        for i in 0..=n {
            for j in 0..=(n - i) {
                let b = Vec3::new((n - i - j) as f32, i as f32, j as f32) / n as f32;
                let (pos, normal) = t.evaluate(p, nn, uv0, b, heights);
                out.positions.push(pos);
                out.normals.push(normal);
                out.lightmap_uvs
                    .push(uv1[0] * b.x + uv1[1] * b.y + uv1[2] * b.z);
                out.uv0.push(uv0[0] * b.x + uv0[1] * b.y + uv0[2] * b.z);
                index_of[k] = base + k as u32;
                k += 1;
            }
        }
        let at = |i: u32, j: u32| -> u32 {
            // Row i starts after rows 0..i, each of n + 1 - r vertices.
            let start: u32 = (0..i).map(|r| n + 1 - r).sum();
            index_of[(start + j) as usize]
        };
        for i in 0..n {
            for j in 0..(n - i) {
                out.indices.extend([at(i, j), at(i + 1, j), at(i, j + 1)]);
                if i + j + 1 < n {
                    out.indices
                        .extend([at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)]);
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn phong_tessellation() -> Tessellation {
        Tessellation {
            mode: TessellationMode::Phong,
            density: TessellationDensity::Level(4),
            phong_alpha: 0.75,
            displacement: None,
        }
    }

    #[test]
    fn flat_normals_make_phong_and_pn_flat() {
        let p = [Vec3::ZERO, Vec3::X, Vec3::Z];
        let n = [Vec3::NEG_Y; 3];
        let uv = [Vec2::ZERO; 3];
        for mode in [
            TessellationMode::Phong,
            TessellationMode::Pn,
            TessellationMode::Flat,
        ] {
            let t = Tessellation {
                mode,
                ..phong_tessellation()
            };
            let (q, normal) = t.evaluate(p, n, uv, Vec3::new(0.2, 0.3, 0.5), &[]);
            assert!(
                (q - Vec3::new(0.3, 0.0, 0.5)).length() < 1e-6,
                "{mode:?}: {q}"
            );
            assert!((normal - Vec3::NEG_Y).length() < 1e-6);
        }
    }

    #[test]
    fn corners_stay_put_and_curved_normals_bulge() {
        // A triangle whose normals lean outwards bulges towards them at its centre.
        let p = [Vec3::ZERO, Vec3::X, Vec3::Z];
        let n = [
            Vec3::new(-1.0, 1.0, -1.0).normalize(),
            Vec3::new(1.0, 1.0, -0.2).normalize(),
            Vec3::new(-0.2, 1.0, 1.0).normalize(),
        ];
        for mode in [TessellationMode::Phong, TessellationMode::Pn] {
            let t = Tessellation {
                mode,
                ..phong_tessellation()
            };
            for (k, b) in [Vec3::X, Vec3::Y, Vec3::Z].into_iter().enumerate() {
                let (q, _) = t.evaluate(p, n, [Vec2::ZERO; 3], b, &[]);
                assert!((q - p[k]).length() < 1e-6, "{mode:?} corner {k}: {q}");
            }
            let (c, _) = t.evaluate(p, n, [Vec2::ZERO; 3], Vec3::splat(1.0 / 3.0), &[]);
            assert!(c.y > 0.01, "{mode:?}: centre at {c}");
        }
    }

    #[test]
    fn height_maps_wrap_and_interpolate() {
        let map = HeightMap {
            texture: 0,
            width: 2,
            height: 1,
            values: vec![0.0, 1.0],
        };
        assert!((map.sample(Vec2::new(0.25, 0.5)) - 0.0).abs() < 1e-6);
        assert!((map.sample(Vec2::new(0.5, 0.5)) - 0.5).abs() < 1e-6);
        assert!((map.sample(Vec2::new(0.75, 0.5)) - 1.0).abs() < 1e-6);
        // Between the last and (wrapped) first texel centre.
        assert!((map.sample(Vec2::new(1.0, 0.5)) - 0.5).abs() < 1e-6);
    }

    #[test]
    fn uniform_patches_have_the_tessellators_triangle_count() {
        // Equal spacing, all levels n: concentric rings down to a centre point (even n) or a
        // centre triangle (odd n), i.e. (3n² - (n mod 2)) / 2 triangles: 1, 6, 13, 24, 37...
        for level in [1u64, 2, 3, 4, 5, 8, 16, 63, 64] {
            let expected = (3 * level * level - level % 2) / 2;
            assert_eq!(
                patch_triangles([level as u32; 3], level as u32),
                expected,
                "level {level}"
            );
        }
    }

    #[test]
    fn parse_reads_the_schema_and_names_bad_keys() {
        let ok = serde_json::json!({"mode": "phong", "edge_length": 0.05, "displacement": {"texture": 3, "scale": 0.1}});
        let t = parse(&ok, |tex| Ok(tex + 10)).unwrap();
        assert_eq!(t.mode, TessellationMode::Phong);
        assert_eq!(t.density, TessellationDensity::EdgeLength(0.05));
        assert_eq!(
            t.displacement,
            Some(Displacement {
                height_map: 13,
                scale: 0.1,
                bias: 0.0
            })
        );
        for (bad, needle) in [
            (serde_json::json!({"mode": "cubic", "level": 4}), "mode"),
            (serde_json::json!({"mode": "pn"}), "edge_length"),
            (serde_json::json!({"mode": "pn", "level": 65}), "level"),
            (
                serde_json::json!({"mode": "pn", "level": 4, "colour": 1}),
                "colour",
            ),
            (
                serde_json::json!({"mode": "pn", "level": 4, "displacement": {"scale": 1}}),
                "texture",
            ),
        ] {
            let e = parse(&bad, Ok).unwrap_err().to_string();
            assert!(e.contains(needle), "{e}");
        }
    }

    #[test]
    fn cpu_tessellation_makes_n_squared_triangles_with_the_same_corners() {
        let instance = Instance {
            node: "n".into(),
            mesh: "m".into(),
            source: None,
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::Z],
            normals: vec![Vec3::Y; 3],
            lightmap_uvs: vec![Vec2::ZERO, Vec2::X, Vec2::Y],
            uv0: vec![Vec2::ZERO; 3],
            indices: vec![0, 1, 2],
            material: 0,
            lightmap: Some(0),
        };
        let fine = tessellate_on_cpu(&instance, &phong_tessellation(), &[], 5);
        assert_eq!(fine.indices.len() / 3, 25);
        // Every generated triangle keeps the original (upward) winding.
        for tri in fine.indices.chunks_exact(3) {
            let [a, b, c] = [tri[0], tri[1], tri[2]].map(|i| fine.positions[i as usize]);
            assert!((b - a).cross(c - a).y < 0.0 || (b - a).cross(c - a).y > 0.0);
            assert_eq!(
                (b - a).cross(c - a).y.signum(),
                (Vec3::X).cross(Vec3::Z).y.signum()
            );
        }
    }
}
