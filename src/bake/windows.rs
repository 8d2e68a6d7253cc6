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
    texel_footprint(scene, index).map(|(size, _)| size)
}

/// An instance's texel side in world units and how many texels it covers (its UV area in
/// texels).
fn texel_footprint(scene: &Scene, index: usize) -> Option<(f32, f64)> {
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
    (world > 0.0 && uv > 0.0).then(|| ((world / uv).sqrt() as f32, uv))
}

/// What a window buys, in the error model the plan weighs windows by: a texel of side s
/// under pixels of side p gets f = min((s / p)², 1) fragments a direction that count (more
/// than one a direction share the direction, so they average its noise no further), and
/// its squared error goes as 1 / (directions · f). Summed over texels, the bake's squared
/// error is ∝ cost per direction × Σ texels / f. Every window costs about what the scene
/// window does (it rasterizes the whole scene again at the same resolution), so opening the
/// k windows that remove the most of that sum gives (1 + k)(A − ΔA₁ − … − ΔA_k); the plan
/// opens the k that makes this least. (One at a time would stop too early: forty small
/// objects far apart each need a window, and one alone does not pay for itself.)
fn inverse_fragments(texels: f64, texel_size: f32, pixel: f32) -> f64 {
    let f = (f64::from(texel_size) / f64::from(pixel)).powi(2).min(1.0);
    texels / f.max(1e-12)
}

/// The windows of a bake, and how many focus windows its instances wanted that would not
/// have paid for their cost.
#[derive(Clone, Debug)]
pub struct Windows {
    /// The scene window first (centre and radius of the scene's bounds), then any focus
    /// windows.
    pub windows: Vec<WindowPlan>,
    pub declined: usize,
}

/// The windows for a bake at `resolution` pixels per window side.
pub fn plan(scene: &Scene, resolution: u32) -> Windows {
    let mut pixel_texels = PIXEL_TEXELS;
    loop {
        let planned = plan_with(scene, resolution, pixel_texels);
        if planned.windows.len() <= 1 + MAX_FOCUS_WINDOWS {
            return planned;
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

fn plan_with(scene: &Scene, resolution: u32, pixel_texels: f32) -> Windows {
    let n = scene.instances.len();
    let scene_radius = scene.bounds.radius();
    let scene_pixel = 2.0 * scene_radius / resolution as f32;
    let pixel_texels = match area_median_texel(scene) {
        Some(median) => pixel_texels.max(scene_pixel / median),
        None => pixel_texels,
    };
    let footprints: Vec<Option<(f32, f64)>> = (0..n).map(|i| texel_footprint(scene, i)).collect();
    // Instances the scene window's pixels are too coarse for, with their bounding sphere
    // and the largest window radius whose pixels are fine enough for them.
    let mut candidates: Vec<(usize, Vec3, f32, f32)> = (0..n)
        .filter_map(|i| {
            let (texel, _) = footprints[i]?;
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
            }
        }
        windows.push(WindowPlan {
            center,
            radius: window_radius,
            serves,
        });
    }
    // Open the windows that pay (see `inverse_fragments`), the most useful first; the scene
    // window serves every instance with a light map that no open window does.
    let under = |pixel: f32, i: usize| {
        footprints[i].map_or(0.0, |(size, texels)| inverse_fragments(texels, size, pixel))
    };
    let gain = |w: &WindowPlan| -> f64 {
        let pixel = 2.0 * w.radius / resolution as f32;
        (0..n)
            .filter(|&i| w.serves[i])
            .map(|i| under(scene_pixel, i) - under(pixel, i))
            .sum()
    };
    let total: f64 = (0..n)
        .filter(|&i| scene.instances[i].lightmap.is_some())
        .map(|i| under(scene_pixel, i))
        .sum();
    let mut ranked: Vec<(f64, WindowPlan)> = windows.into_iter().map(|w| (gain(&w), w)).collect();
    ranked.sort_by(|a, b| b.0.total_cmp(&a.0));
    let (mut best, mut best_error, mut left) = (0, total, total);
    for (k, (gain, _)) in ranked.iter().enumerate() {
        left -= gain;
        let error = (k + 2) as f64 * left.max(0.0);
        if error < best_error {
            (best, best_error) = (k + 1, error);
        }
    }
    let declined = ranked.len() - best;
    let focus: Vec<WindowPlan> = ranked.into_iter().take(best).map(|(_, w)| w).collect();
    let mut scene_window = WindowPlan::scene(scene);
    for w in &focus {
        for (scene_serves, &served) in scene_window.serves.iter_mut().zip(&w.serves) {
            *scene_serves &= !served;
        }
    }
    let mut all = vec![scene_window];
    all.extend(focus);
    Windows {
        windows: all,
        declined,
    }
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
            let windows = plan(&box_on_ground(4.0), res).windows;
            assert_eq!(windows.len(), 1, "at {res}");
            assert_eq!(windows[0].served(), 2);
        }
    }

    /// A `ground`-metre square (light map of `ground_res`²), optionally a flat `plate` of that
    /// side (light map 1024²) at its centre, and 1 m boxes (light maps 32²: 0.125 m texels)
    /// at `boxes`, under a white sky.
    fn boxes_on_ground(ground: f32, ground_res: u32, plate: Option<f32>, boxes: &[Vec3]) -> Scene {
        use crate::scene::builder::{box_faces, chart_quads, MaterialDesc, NodeDesc};
        use crate::scene::library::{horizontal_square, GUTTER_TEXELS};
        let mut s = SceneBuilder::new();
        s.environment([1.0; 3]);
        let grey = s.material(MaterialDesc::diffuse("grey", [0.5; 3]));
        let flat = |s: &mut SceneBuilder, name: &str, side: f32, height: f32, res: u32| {
            let g = chart_quads(
                &[vec![horizontal_square(side, height, Vec3::Y)]],
                res,
                GUTTER_TEXELS,
            )
            .unwrap();
            let mesh = s.mesh(g[0].to_mesh(name, grey));
            s.node(NodeDesc::new(name, Some(mesh)).with_lightmap(name, res));
        };
        flat(&mut s, "ground", ground, 0.0, ground_res);
        if let Some(side) = plate {
            flat(&mut s, "plate", side, 0.01, 1024);
        }
        for (k, &at) in boxes.iter().enumerate() {
            let name = format!("box{k}");
            let g = chart_quads(
                &[box_faces(at + Vec3::Y * 0.5, Vec3::splat(0.5))],
                32,
                GUTTER_TEXELS,
            )
            .unwrap();
            let mesh = s.mesh(g[0].to_mesh(&name, grey));
            s.node(NodeDesc::new(&name, Some(mesh)).with_lightmap(&name, 32));
        }
        load_builder(&s, "boxes_on_ground")
    }

    /// Eight boxes far apart on a 1 km ground: each needs a window of its own, and one alone
    /// does not pay for the cost it adds to every direction (its texels are an eighth of the
    /// error), but all eight do; the plan weighs every number of windows, not one at a time.
    #[test]
    fn windows_that_pay_together_are_all_opened() {
        let boxes: Vec<Vec3> = (0..8)
            .map(|k| {
                let a = k as f32 * std::f32::consts::TAU / 8.0;
                Vec3::new(a.cos(), 0.0, a.sin()) * 300.0
            })
            .collect();
        let windows = plan(&boxes_on_ground(1000.0, 32, None, &boxes), 128).windows;
        assert_eq!(windows.len(), 9, "{windows:?}");
        assert_eq!(windows[0].served(), 1);
    }

    /// A small box on a 1 km ground that also carries a 600 m plate with fine texels (1024²,
    /// 0.6 m, under 11 m pixels): the box's own window would cut only its own texels' error,
    /// about 1 % of the whole, and double every direction's cost, so the scene window serves
    /// it. Without the plate the box gets its window (as in the test above).
    #[test]
    fn a_window_that_does_not_pay_is_not_opened() {
        let at = [Vec3::new(0.0, 0.0, 450.0)];
        let planned = plan(&boxes_on_ground(1000.0, 32, Some(600.0), &at), 128);
        assert_eq!(planned.declined, 1);
        let with_plate = planned.windows;
        assert_eq!(with_plate.len(), 1, "{with_plate:?}");
        assert_eq!(with_plate[0].served(), 3);
        let without = plan(&boxes_on_ground(1000.0, 32, None, &at), 128).windows;
        assert_eq!(without.len(), 2, "{without:?}");
    }

    #[test]
    fn a_small_box_on_a_vast_ground_gets_its_own_window() {
        let scene = box_on_ground(1000.0);
        let windows = plan(&scene, 128).windows;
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
