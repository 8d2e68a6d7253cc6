//! Which windows each direction's bundle is rasterized into, so that the bundle's pixel size
//! follows the light maps' texel size rather than the scene's extent alone.
//!
//! One window over the scene's bounding sphere gives pixels of `2R / resolution`. In a vast
//! scene (a 1 km ground with a 1 m box on it) those pixels are metres wide, and a small
//! object's texels get no fragment in most directions. So light maps whose texels are much
//! finer than the scene window's pixels get a *focus window* of their own: a square around
//! their bounding sphere, at the same resolution, whose depth range still spans the whole
//! scene. Every window rasterizes every surface (what lies in front of or behind a texel
//! along a line matters wherever it is), but only the instances a window serves deposit
//! their fragments in it. Each texel thus takes its estimate from exactly one window, and the
//! ratio of gathered radiance to fragment count stays the estimator of E/π it is in the
//! single-window bake. This is the tiling of the projection window the paper's section 4
//! suggests, with tiles placed where the texels need them instead of over the whole window.

use glam::Vec3;

use crate::scene::Scene;

/// A window serves an instance when its pixels are at most this many of the instance's
/// texels wide, or no wider (in texels) than the scene window's pixels are for the bulk of
/// the scene's surface (the area-weighted median texel), whichever is coarser. The second
/// rule keeps a deliberately coarse bundle (a quick preview at a low `--bundle-res`) from
/// growing focus windows; only instances finer than the rest of the scene get them.
pub const PIXEL_TEXELS: f32 = 0.5;

/// A focus window is made only when it is at least this many times smaller than the scene
/// window; otherwise the scene window serves the instance.
pub const MIN_FOCUS_GAIN: f32 = 2.0;

/// At most this many focus windows; past it the pixel target is relaxed (doubled) until the
/// instances fit, because each window costs one more raster and exchange per direction.
pub const MAX_FOCUS_WINDOWS: usize = 32;

/// One window of every direction: a sphere its square covers, and the instances it serves.
#[derive(Clone, Debug, PartialEq)]
pub struct WindowPlan {
    pub center: Vec3,
    pub radius: f32,
    /// Per instance of the scene: whether its fragments deposit in this window.
    pub serves: Vec<bool>,
}

impl WindowPlan {
    /// The window over the scene's bounding sphere, serving every instance with a light
    /// map (those without one have no texels to deposit in; they still occlude and emit).
    pub fn scene(scene: &Scene) -> Self {
        Self {
            center: scene.bounds.center(),
            radius: scene.bounds.radius(),
            serves: scene
                .instances
                .iter()
                .map(|i| i.lightmap.is_some())
                .collect(),
        }
    }

    pub fn served(&self) -> usize {
        self.serves.iter().filter(|&&s| s).count()
    }
}

/// Mean side of an instance's light-map texels in world units: sqrt(world area / texel
/// area). `None` for instances without area in the world or the light map, or without one.
pub fn texel_size(scene: &Scene, index: usize) -> Option<f32> {
    let instance = &scene.instances[index];
    let lm = &scene.lightmaps[instance.lightmap?];
    let texels = glam::Vec2::new(lm.width as f32, lm.height as f32);
    let (mut world, mut uv) = (0.0f64, 0.0f64);
    for tri in instance.indices.chunks_exact(3) {
        let [a, b, c] = [tri[0], tri[1], tri[2]].map(|i| instance.positions[i as usize]);
        world += f64::from((b - a).cross(c - a).length()) * 0.5;
        let [ta, tb, tc] =
            [tri[0], tri[1], tri[2]].map(|i| instance.lightmap_uvs[i as usize] * texels);
        uv += f64::from((tb - ta).perp_dot(tc - ta).abs()) * 0.5;
    }
    (world > 0.0 && uv > 0.0).then(|| (world / uv).sqrt() as f32)
}

/// The windows for a bake at `resolution` pixels per window side: the scene window first
/// (centre and radius of the scene's bounds), then any focus windows.
pub fn plan(scene: &Scene, resolution: u32) -> Vec<WindowPlan> {
    let mut pixel_texels = PIXEL_TEXELS;
    loop {
        let windows = plan_with(scene, resolution, pixel_texels);
        if windows.len() <= 1 + MAX_FOCUS_WINDOWS {
            return windows;
        }
        pixel_texels *= 2.0;
    }
}

/// The texel size that half the scene's surface area has finer texels than.
pub fn area_median_texel(scene: &Scene) -> Option<f32> {
    let mut sized: Vec<(f32, f64)> = (0..scene.instances.len())
        .filter_map(|i| Some((texel_size(scene, i)?, surface_area(scene, i))))
        .collect();
    sized.sort_by(|a, b| a.0.total_cmp(&b.0));
    let half = sized.iter().map(|s| s.1).sum::<f64>() * 0.5;
    let mut area = 0.0;
    sized.into_iter().find_map(|(texel, a)| {
        area += a;
        (area >= half).then_some(texel)
    })
}

fn surface_area(scene: &Scene, index: usize) -> f64 {
    let instance = &scene.instances[index];
    instance
        .indices
        .chunks_exact(3)
        .map(|tri| {
            let [a, b, c] = [tri[0], tri[1], tri[2]].map(|i| instance.positions[i as usize]);
            f64::from((b - a).cross(c - a).length()) * 0.5
        })
        .sum()
}

fn plan_with(scene: &Scene, resolution: u32, pixel_texels: f32) -> Vec<WindowPlan> {
    let n = scene.instances.len();
    let scene_radius = scene.bounds.radius();
    let scene_pixel = 2.0 * scene_radius / resolution as f32;
    let pixel_texels = match area_median_texel(scene) {
        Some(median) => pixel_texels.max(scene_pixel / median),
        None => pixel_texels,
    };
    let mut scene_window = WindowPlan::scene(scene);
    // Instances the scene window's pixels are too coarse for, with their bounding sphere
    // and the largest window radius whose pixels are fine enough for them.
    let mut candidates: Vec<(usize, Vec3, f32, f32)> = (0..n)
        .filter_map(|i| {
            let texel = texel_size(scene, i)?;
            let wanted = pixel_texels * texel * resolution as f32 * 0.5;
            let bounds = scene.instance_bounds(i);
            let radius = bounds.radius();
            let window = wanted.max(radius);
            (window * MIN_FOCUS_GAIN <= scene_radius).then_some((
                i,
                bounds.center(),
                radius,
                wanted,
            ))
        })
        .collect();
    // Finest first: each opens a window as large as it allows, which then takes every later
    // (coarser) candidate that lies entirely inside it.
    candidates.sort_by(|a, b| a.3.total_cmp(&b.3).then(a.0.cmp(&b.0)));
    let mut taken = vec![false; candidates.len()];
    let mut windows = Vec::new();
    for k in 0..candidates.len() {
        if taken[k] {
            continue;
        }
        let (_, center, radius, wanted) = candidates[k];
        let window_radius = wanted.max(radius);
        let mut serves = vec![false; n];
        for (j, &(index, c, r, w)) in candidates.iter().enumerate().skip(k) {
            if !taken[j] && w >= window_radius && c.distance(center) + r <= window_radius {
                taken[j] = true;
                serves[index] = true;
                scene_window.serves[index] = false;
            }
        }
        windows.push(WindowPlan {
            center,
            radius: window_radius,
            serves,
        });
    }
    let mut all = vec![scene_window];
    all.extend(windows);
    all
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::builder::SceneBuilder;
    use crate::scene::library;
    use crate::scene::{load, LoadOptions};

    fn load_builder(builder: &SceneBuilder, name: &str) -> Scene {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(format!("{name}.gltf"));
        builder.write_gltf(&path).unwrap();
        load(&path, &LoadOptions::default()).unwrap()
    }

    /// A 1 m box on a `ground`-metre square under a white sky.
    fn box_on_ground(ground: f32) -> Scene {
        let mut s = library::box_over_ground(ground, 0.5, 0.0);
        s.environment([1.0; 3]);
        load_builder(&s, &format!("ground{ground}"))
    }

    #[test]
    fn texel_size_is_world_side_over_texels() {
        let scene = box_on_ground(8.0);
        // The ground's single chart spans the atlas less its gutters.
        let t = texel_size(&scene, 0).unwrap();
        let lm = &scene.lightmaps[0];
        let inst = &scene.instances[0];
        let (lo, hi) = inst
            .lightmap_uvs
            .iter()
            .fold((glam::Vec2::MAX, glam::Vec2::MIN), |(lo, hi), &uv| {
                (lo.min(uv), hi.max(uv))
            });
        let texels_across = (hi.x - lo.x) * lm.width as f32;
        assert!(
            (t - 8.0 / texels_across).abs() < 1e-3 * t,
            "{t} vs {}",
            8.0 / texels_across
        );
    }

    #[test]
    fn small_scenes_keep_one_window() {
        for res in [64, 256, 1024] {
            let windows = plan(&box_on_ground(4.0), res);
            assert_eq!(windows.len(), 1, "at {res}");
            assert_eq!(windows[0].served(), 2);
        }
    }

    #[test]
    fn a_small_box_on_a_vast_ground_gets_its_own_window() {
        let scene = box_on_ground(1000.0);
        let windows = plan(&scene, 128);
        assert_eq!(windows.len(), 2, "{windows:?}");
        assert_eq!(windows[0].serves, vec![true, false]);
        assert_eq!(windows[1].serves, vec![false, true]);
        let texel = texel_size(&scene, 1).unwrap();
        // Its pixels are half a texel wide, and the window holds the whole box.
        let pixel = 2.0 * windows[1].radius / 128.0;
        assert!(
            (pixel - PIXEL_TEXELS * texel).abs() < 1e-3 * texel,
            "{pixel} vs {texel}"
        );
        assert!(windows[1].radius >= scene.instance_bounds(1).radius());
    }
}
