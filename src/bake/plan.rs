//! The bake plan: what the scene calls for, decided before any GPU work ("simulate only the
//! effects a scene calls for"). Every [`Pass`] is listed with whether it runs and why, so the
//! command line and the manifest can say what was simulated; the GPU passes then run only
//! what the plan says.

use anyhow::{bail, Result};

use super::denoise;
use super::lights;
use super::settings::{BakeSettings, Denoise, Directional};
use super::windows::{self, WindowPlan};
use crate::scene::{lightmap, tessellation};
use crate::scene::{AlphaMode, LightKind, Scene};

/// A pass or effect the bake may run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Pass {
    /// Light sampling of small emitters with shadow maps (`direct.rs`).
    DirectEmitters,
    /// KHR_lights_punctual lights through the same shadow maps.
    Punctual,
    /// The per-direction bundle raster and radiance exchange.
    Bundles,
    /// Lines leaving the scene gather the environment.
    Environment,
    /// Bundle directions drawn by the environment map (paper eq. 2).
    EnvImportance,
    /// The iterative lookup update that carries light over many bounces.
    Bounces,
    /// Materials drawn through the shared hardware tessellation stages.
    Tessellation,
    /// Extra bundle windows for light maps finer than the scene window's pixels.
    FocusWindows,
    /// Alpha-masked materials (`alphaMode: MASK`) discard their cut-away fragments.
    Cutouts,
    /// Lookups on a grid of cells finer than the light maps' texels (`detail.rs`).
    LookupCells,
    /// L1 spherical harmonics of incident radiance per texel (`directional.rs`).
    Directional,
    /// The finished light maps denoised chart by chart (`denoise/`).
    Denoise,
}

impl Pass {
    /// The name printed and written to the manifest.
    pub fn name(self) -> &'static str {
        match self {
            Self::DirectEmitters => "direct light from emitters (light sampling)",
            Self::Punctual => "punctual lights (shadow maps)",
            Self::Bundles => "bundle raster + radiance exchange",
            Self::Environment => "environment lookups",
            Self::EnvImportance => "environment importance sampling of directions",
            Self::Bounces => "multiple bounces (iterative lookup update)",
            Self::Tessellation => "tessellation stages",
            Self::FocusWindows => "focus windows (bundle pixels follow the texel size)",
            Self::Cutouts => "alpha cut-outs (alphaMode MASK)",
            Self::LookupCells => "lookup cells finer than texels",
            Self::Directional => "directional light maps (L1 spherical harmonics)",
            Self::Denoise => "denoising of the light maps",
        }
    }
}

impl std::fmt::Display for Pass {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One decision of the bake plan: a pass or effect, whether it runs, and why.
#[derive(Clone, Debug)]
pub struct PlannedPass {
    pub pass: Pass,
    pub runs: bool,
    pub why: String,
}

/// What the scene calls for, decided before any GPU work.
#[derive(Clone, Debug)]
pub struct BakePlan {
    pub passes: Vec<PlannedPass>,
    /// Per material: whether the direct pass samples its emission (else bundles carry it).
    pub sampled_materials: Vec<bool>,
    /// The windows every direction rasterizes: the scene window, then focus windows.
    pub windows: Vec<WindowPlan>,
    /// Lookup cells per texel side ([`super::detail`]); 1 where lookups are the texels.
    pub lookup_detail: u32,
    /// Share of the covered texels that lie on a chart border, where reflected light reads
    /// lookups (`None` where none does): where it is large, light that the lookups leak
    /// into gaps narrower than a texel is a bias the self-estimate does not see.
    pub chart_border_share: Option<f64>,
}

/// Most lookup cells a bake keeps (per-texel state is about 160 bytes a cell, so this is
/// about 670 MB): a bake whose texels times the asked cells per texel exceed it takes fewer
/// cells per texel.
pub const LOOKUP_CELL_BUDGET: u64 = 1 << 22;

/// Emitters, by the way their light is carried: light samples or bundles.
struct Emitters {
    /// Described as "'name' (x % of the area)".
    sampled: Vec<String>,
    large: Vec<String>,
}

impl Emitters {
    fn of(scene: &Scene, sampled_materials: &[bool]) -> Self {
        let fractions = lights::emitter_area_fractions(scene);
        let used = |m: usize| scene.instances.iter().any(|i| i.material == m);
        let names = |sampled: bool| -> Vec<String> {
            (0..scene.materials.len())
                .filter(|&m| fractions[m] > 0.0 && sampled_materials[m] == sampled && used(m))
                .map(|m| {
                    format!(
                        "'{}' ({:.1} % of the area)",
                        scene.materials[m].name,
                        100.0 * fractions[m]
                    )
                })
                .collect()
        };
        Self {
            sampled: names(true),
            large: names(false),
        }
    }
}

impl BakePlan {
    pub fn new(scene: &Scene, settings: &BakeSettings) -> Self {
        Self::with_coverage(scene, settings, lightmap::coverage(scene).ok().as_deref())
    }

    /// As [`BakePlan::new`], with the light maps' `coverage` masks already computed (`None`
    /// where the coverage refuses the charts, which the bake then reports).
    pub fn with_coverage(
        scene: &Scene,
        settings: &BakeSettings,
        coverage: Option<&[Vec<bool>]>,
    ) -> Self {
        let sampled_materials = lights::sampled_materials(scene, settings.direct_light);
        let emitters = Emitters::of(scene, &sampled_materials);
        let max_albedo = scene.max_albedo();
        let direct = direct_pass(&emitters, settings);
        let punctual = punctual_pass(scene);
        let bundles = bundle_pass(scene, &emitters, direct.runs || punctual.runs);
        let runs_bundles = bundles.runs;
        let bounces = PlannedPass {
            pass: Pass::Bounces,
            runs: runs_bundles && max_albedo > 0.0,
            why: if runs_bundles && max_albedo > 0.0 {
                match settings.burn_in {
                    Some(n) => format!("largest albedo {max_albedo:.3}; burn-in {n} directions (--burn-in)"),
                    None => format!("largest albedo {max_albedo:.3}; the burn-in follows the transport each direction measures"),
                }
            } else if max_albedo > 0.0 {
                "no bundles run".into()
            } else {
                "all albedos are zero: no reflected light, no burn-in".into()
            },
        };
        let reflects = bounces.runs;
        let (windows, declined) = match runs_bundles {
            true if settings.focus_windows => {
                let planned = windows::plan(scene, settings.bundle_res);
                (planned.windows, planned.declined)
            }
            true => (vec![WindowPlan::scene(scene)], 0),
            false => (Vec::new(), 0),
        };
        let mut passes = vec![
            direct,
            punctual,
            bundles,
            environment_pass(scene, runs_bundles),
            importance_pass(scene, runs_bundles, settings.env_importance),
            bounces,
            tessellation_pass(scene, runs_bundles, settings.tessellation_cap),
            match settings.focus_windows {
                true => focus_pass(scene, &windows, declined, settings.bundle_res),
                false => PlannedPass {
                    pass: Pass::FocusWindows,
                    runs: false,
                    why: "turned off (--focus-windows off)".into(),
                },
            },
            cutout_pass(scene),
        ];
        let chart_border_share = coverage
            .filter(|_| reflects)
            .and_then(|masks| border_share(scene, masks));
        let (lookup_detail, cells) = lookup_cells_pass(scene, settings, chart_border_share);
        passes.push(cells);
        passes.push(directional_pass(scene, settings));
        passes.push(denoise_pass(scene, settings));
        Self {
            passes,
            sampled_materials,
            windows,
            lookup_detail,
            chart_border_share,
        }
    }

    pub fn runs(&self, pass: Pass) -> bool {
        self.passes.iter().any(|p| p.pass == pass && p.runs)
    }

    /// The passes that run, in order.
    pub fn running(&self) -> Vec<Pass> {
        self.passes
            .iter()
            .filter(|p| p.runs)
            .map(|p| p.pass)
            .collect()
    }

    /// The decision about `pass` (every pass has one).
    pub fn entry(&self, pass: Pass) -> Option<&PlannedPass> {
        self.passes.iter().find(|p| p.pass == pass)
    }

    /// Whether any GPU pass runs at all (else every light map is black).
    pub fn needs_gpu(&self) -> bool {
        self.runs(Pass::DirectEmitters) || self.runs(Pass::Punctual) || self.runs(Pass::Bundles)
    }

    /// Whether the direct pass (emitters or punctual lights) runs.
    pub fn runs_direct(&self) -> bool {
        self.runs(Pass::DirectEmitters) || self.runs(Pass::Punctual)
    }

    /// Fails on a surface without a light map whose textured emission the bundles would
    /// have to carry (a large emitter, or `--direct off`). Light samples read the texture
    /// at their own points, so a sampled emitter needs no texels; the bundles read emission
    /// per texel, and a surface without texels has none, so anything else (the texture's
    /// mean, say) would silently bake another light than the file describes.
    pub fn check_unmapped_emitters(&self, scene: &Scene) -> Result<()> {
        let carried = scene.instances.iter().find(|i| {
            let m = &scene.materials[i.material];
            i.lightmap.is_none()
                && m.emissive_texture.is_some()
                && m.emission.max_element() > 0.0
                && !self.sampled_materials[i.material]
        });
        if let Some(i) = carried {
            bail!(
                "mesh '{}' (node '{}') has no light map, and its material '{}' has an emissiveTexture whose light the bundles would carry (a large emitter, or --direct off), but they read textured emission per texel: give the node a light map (TEXCOORD_1 or extras.bundlebake.lightmap), or let the direct pass sample it (--direct on; emitters under {:.0} % of the scene's area are sampled)",
                i.mesh,
                i.node,
                scene.materials[i.material].name,
                100.0 * lights::LARGE_EMITTER_AREA_FRACTION
            );
        }
        Ok(())
    }
}

/// Share of covered texels on a chart border (an uncovered texel among their eight
/// neighbours) from which a bake takes lookup cells unless told otherwise. Cells pay where
/// a texel's mean stands for parts the lines see apart, which is at chart borders (creases,
/// the mouths of gaps): on the 2CylinderEngine sample (95 % of texels on borders) they took
/// the error from 8.7 to 7.1 % for 7 % more time; on the Cornell box (7 %) they cost 20 %
/// more time for 1 % less error, a loss at equal time.
pub const CELLS_FROM_BORDER_SHARE: f64 = 0.25;

/// Fewest fragments a direction that a default bake's lookup cell should get on average.
/// Lookups average over about 8 directions; with fewer fragments than this a cell's lookup
/// is noise that both replicates share. (When lookups forgot only on the directions that
/// reached them, sparse cells also read dark: on the 2CylinderEngine sample at 128² bundles,
/// 0.4 fragments a cell, cells raised the error from 10.8 to 13.1 %. Forgetting per
/// direction, they lower it, 10.4 → 10.0 %.) At 256² bundles (12-unit texels, white sky,
/// 256 directions, against a 4,096-path CPU reference, its noise removed) 3 × 3 cells of 0.76
/// fragments a direction, the choice since this bound fell from 1, took the error from
/// 6.54 % (2 × 2) to 5.89 % for 6 % more time, and estimate / measured from 0.66 to 0.76.
pub const MIN_CELL_FRAGMENTS: f64 = 0.5;

/// Finest lookup cells per texel side a bake takes (`--lookup-detail` allows as many). On
/// the 2CylinderEngine sample at 512² bundles the error fell from 5.86 % at 2 × 2 cells (6.8
/// fragments a direction each) to 4.92 % at 3 × 3 (3.0; 8 % more time), as far as
/// [`LOOKUP_CELL_BUDGET`] let it go.
pub const MAX_LOOKUP_DETAIL: u32 = 4;

/// Fragments a direction that a cell of `factor × factor` per texel gets on average at the
/// scene window's pixels: (cell / pixel)² · ½, the mean |cos θ| over the sphere being ½.
fn cell_fragments(scene: &Scene, bundle_res: u32, factor: u32) -> Option<f64> {
    let texel = f64::from(windows::area_median_texel(scene)?);
    let pixel = 2.0 * f64::from(scene.bounds.radius()) / f64::from(bundle_res.max(1));
    (pixel > 0.0).then(|| 0.5 * (texel / f64::from(factor) / pixel).powi(2))
}

/// How many lookup cells per texel side: `--lookup-detail` where reflected light reads
/// lookups at all (`border_share` is then `Some`), by default where most texels lie on chart
/// borders the finest (up to [`MAX_LOOKUP_DETAIL`]) whose cells still get
/// [`MIN_CELL_FRAGMENTS`] a direction, as many as [`LOOKUP_CELL_BUDGET`] allows.
fn lookup_cells_pass(
    scene: &Scene,
    settings: &BakeSettings,
    border_share: Option<f64>,
) -> (u32, PlannedPass) {
    let texels: u64 = scene.lightmaps.iter().map(|l| l.texel_count() as u64).sum();
    let wanted = match (border_share, settings.lookup_detail) {
        (None, _) => Err("no reflected light reads lookups (or no texel is covered)".to_string()),
        (_, Some(1)) => Err("lookups are the texels (--lookup-detail 1)".to_string()),
        (_, Some(asked)) => Ok((asked, "--lookup-detail".to_string())),
        (Some(share), None) if share >= CELLS_FROM_BORDER_SHARE => {
            // The finest cells whose lookups still get their fragments: the leak's bias
            // falls with the cell's side, and the bundles' pixels bound how fine that pays.
            let finest = (2..=MAX_LOOKUP_DETAIL).rev().find_map(|factor| {
                cell_fragments(scene, settings.bundle_res, factor)
                    .filter(|&f| f >= MIN_CELL_FRAGMENTS)
                    .map(|f| (factor, f))
            });
            match (finest, cell_fragments(scene, settings.bundle_res, 2)) {
                (Some((factor, fragments)), _) => Ok((
                    factor,
                    format!(
                        "{:.0} % of the texels lie on chart borders, and cells this fine still get {fragments:.1} fragments a direction",
                        100.0 * share
                    ),
                )),
                (None, Some(f)) => Err(format!(
                    "{:.0} % of the texels lie on chart borders, but 2 × 2 cells would get {f:.2} fragments a direction, under the {MIN_CELL_FRAGMENTS} their lookups need",
                    100.0 * share
                )),
                (None, None) => Ok((
                    2,
                    format!("{:.0} % of the texels lie on chart borders", 100.0 * share),
                )),
            }
        }
        (Some(share), None) => Err(format!(
            "{:.0} % of the texels lie on chart borders, under the {:.0} % where cells pay (--lookup-detail 2 takes them)",
            100.0 * share,
            100.0 * CELLS_FROM_BORDER_SHARE
        )),
    };
    let (factor, why) = match wanted {
        Err(why) => (1, why),
        Ok((asked, reason)) => {
            let fits = (1..=asked)
                .rev()
                .find(|&f| texels * u64::from(f * f) <= LOOKUP_CELL_BUDGET)
                .unwrap_or(1);
            if fits < asked {
                (
                    fits,
                    format!(
                        "{fits}×{fits} per texel, not {asked}×{asked} ({reason}): {texels} texels would need more than {LOOKUP_CELL_BUDGET} cells"
                    ),
                )
            } else {
                (
                    asked,
                    format!(
                        "{asked}×{asked} per texel ({} cells; {reason}): light a texel sends on follows its parts, so it leaks less into gaps and corners narrower than a texel",
                        texels * u64::from(asked * asked)
                    ),
                )
            }
        }
    };
    (
        factor,
        PlannedPass {
            pass: Pass::LookupCells,
            runs: factor > 1,
            why,
        },
    )
}

/// Directional maps run when asked for and there are texels to light.
fn directional_pass(scene: &Scene, settings: &BakeSettings) -> PlannedPass {
    let asked = settings.directional == Directional::ShL1;
    let (runs, why) = match (asked, scene.lightmaps.is_empty()) {
        (false, _) => (false, "not asked for (--directional sh-l1)".to_string()),
        (true, true) => (false, "asked for, but no surface has a light map".to_string()),
        (true, false) => (
            true,
            "asked for (--directional sh-l1): each map's <name>.sh.exr holds incident radiance's L1 spherical harmonics, from the same directions and light samples".to_string(),
        ),
    };
    PlannedPass {
        pass: Pass::Directional,
        runs,
        why,
    }
}

/// Denoising runs when asked for and there are texels to light.
fn denoise_pass(scene: &Scene, settings: &BakeSettings) -> PlannedPass {
    let asked = settings.denoise == Denoise::Oidn;
    let (runs, why) = match (asked, scene.lightmaps.is_empty()) {
        (false, _) => (false, "not asked for (--denoise oidn)".to_string()),
        (true, true) => (false, "asked for, but no surface has a light map".to_string()),
        (true, false) => (
            true,
            format!(
                "asked for (--denoise oidn): Open Image Denoise's light-map filter on each chart of {} texels or more apart (smaller ones stay raw), in its bounding box and {} to {} texels of its own values dilated, so no light crosses a gutter, each chart keeping its raw mean{}; the two half-bakes are denoised apart for the self-estimate",
                denoise::MIN_CHART_TEXELS,
                denoise::CONTEXT_TEXELS.start(),
                denoise::CONTEXT_TEXELS.end(),
                match settings.directional {
                    Directional::Off => "",
                    Directional::ShL1 => "; the directional maps too (L0 as light, each L1 band over L0 in the filter's directional mode)",
                }
            ),
        ),
    };
    PlannedPass {
        pass: Pass::Denoise,
        runs,
        why,
    }
}

/// The share of covered texels with an uncovered texel among their eight neighbours, over
/// all light maps (`masks`: their coverage); `None` without covered texels.
fn border_share(scene: &Scene, masks: &[Vec<bool>]) -> Option<f64> {
    let (mut border, mut covered) = (0usize, 0usize);
    for (lm, mask) in scene.lightmaps.iter().zip(masks) {
        let (w, h) = (lm.width as i64, lm.height as i64);
        let at = |x: i64, y: i64| x >= 0 && y >= 0 && x < w && y < h && mask[(y * w + x) as usize];
        for y in 0..h {
            for x in 0..w {
                if !at(x, y) {
                    continue;
                }
                covered += 1;
                let inside = (-1..=1).all(|dy| (-1..=1).all(|dx| at(x + dx, y + dy)));
                border += usize::from(!inside);
            }
        }
    }
    (covered > 0).then(|| border as f64 / covered as f64)
}

/// Cut-outs run where a used material is `MASK`; `BLEND` materials are named, since they
/// bake as opaque.
fn cutout_pass(scene: &Scene) -> PlannedPass {
    let names = |mode: fn(&AlphaMode) -> bool| -> Vec<String> {
        (0..scene.materials.len())
            .filter(|&m| mode(&scene.materials[m].alpha_mode))
            .filter(|&m| scene.instances.iter().any(|i| i.material == m))
            .map(|m| format!("'{}'", scene.materials[m].name))
            .collect()
    };
    let masked = names(|a| matches!(a, AlphaMode::Mask(_)));
    let blended = names(|a| matches!(a, AlphaMode::Blend));
    let mut why = if masked.is_empty() {
        "no material is alpha-masked".to_string()
    } else {
        format!(
            "{}: cut-away fragments are discarded in the bundles and the shadow maps",
            masked.join(", ")
        )
    };
    if !blended.is_empty() {
        why += &format!(
            "; {} (alphaMode BLEND) bake as opaque: light does not pass through them",
            blended.join(", ")
        );
    }
    PlannedPass {
        pass: Pass::Cutouts,
        runs: !masked.is_empty(),
        why,
    }
}

fn direct_pass(emitters: &Emitters, settings: &BakeSettings) -> PlannedPass {
    let runs = !emitters.sampled.is_empty();
    let large = !emitters.large.is_empty();
    PlannedPass {
        pass: Pass::DirectEmitters,
        runs,
        why: if runs {
            format!(
                "{} light samples with shadow maps on {}",
                settings.light_samples,
                emitters.sampled.join(", ")
            )
        } else if large && !settings.direct_light {
            "turned off (--direct off): bundles carry the emitters' light".into()
        } else if large {
            format!(
                "every emitter is large ({}; over {:.0} %): bundles find it",
                emitters.large.join(", "),
                100.0 * lights::LARGE_EMITTER_AREA_FRACTION
            )
        } else {
            "no emissive surfaces".into()
        },
    }
}

fn punctual_pass(scene: &Scene) -> PlannedPass {
    let runs = scene.has_lights();
    PlannedPass {
        pass: Pass::Punctual,
        runs,
        why: if runs {
            let each: Vec<String> = scene
                .lights
                .iter()
                .map(|l| {
                    let kind = match l.kind {
                        LightKind::Directional => "directional",
                        LightKind::Point => "point",
                        LightKind::Spot { .. } => "spot",
                    };
                    let [r, g, b] = l.intensity.to_array();
                    format!("'{}' {kind} intensity [{r:.4}, {g:.4}, {b:.4}]", l.name)
                })
                .collect();
            format!(
                "{} KHR_lights_punctual light(s): {}",
                scene.lights.len(),
                each.join(", ")
            )
        } else {
            "no KHR_lights_punctual lights".into()
        },
    }
}

/// Bundles carry whatever light sampling does not: the environment, emitters when the
/// direct pass leaves them, and every reflection (`sampled`: some light is sampled).
fn bundle_pass(scene: &Scene, emitters: &Emitters, sampled: bool) -> PlannedPass {
    let environment = scene.has_environment();
    let max_albedo = scene.max_albedo();
    let bundle_emitters = !emitters.large.is_empty();
    let runs = environment || bundle_emitters || (sampled && max_albedo > 0.0);
    PlannedPass {
        pass: Pass::Bundles,
        runs,
        why: if environment {
            "the scene has an environment".into()
        } else if bundle_emitters {
            format!("emitters carried by bundles: {}", emitters.large.join(", "))
        } else if runs {
            format!("indirect light: largest albedo {max_albedo:.3}")
        } else if sampled {
            "all albedos are zero and there is no environment: direct light is all there is".into()
        } else {
            "nothing emits light: every light map is black".into()
        },
    }
}

fn environment_pass(scene: &Scene, bundles: bool) -> PlannedPass {
    let environment = scene.has_environment();
    PlannedPass {
        pass: Pass::Environment,
        runs: bundles && environment,
        why: match &scene.environment_map {
            Some(map) if environment => format!(
                "environment map '{}' ({}x{})",
                map.source.display(),
                map.width,
                map.height
            ),
            _ if environment => format!(
                "constant environment radiance {:?}",
                scene.environment.to_array()
            ),
            _ => "no environment: lines that leave the scene gather nothing".into(),
        },
    }
}

fn importance_pass(scene: &Scene, bundles: bool, asked: bool) -> PlannedPass {
    let varying_map = scene.environment_map.as_ref().is_some_and(|m| {
        let first = m.texels[0];
        m.texels.iter().any(|&t| t != first)
    });
    let runs = bundles && varying_map && asked;
    PlannedPass {
        pass: Pass::EnvImportance,
        runs,
        why: if runs {
            "the environment map is not constant: directions follow Le(w) + Le(-w) + 2 Lo".into()
        } else if varying_map && bundles {
            "turned off (--env-importance off): uniform directions".into()
        } else {
            "no varying environment map: uniform stratified directions".into()
        },
    }
}

/// Whether any instance needs a finer bundle than the scene window gives, and which.
fn focus_pass(
    scene: &Scene,
    windows: &[WindowPlan],
    declined: usize,
    resolution: u32,
) -> PlannedPass {
    let pixel = |w: &WindowPlan| 2.0 * w.radius / resolution as f32;
    // Windows the texels wanted but the error model turned down (`windows::plan`).
    let unpaid = match declined {
        0 => String::new(),
        n => format!("; {n} more would not pay for one more raster and exchange per direction"),
    };
    let Some((scene_window, focus)) = windows.split_first().filter(|(_, f)| !f.is_empty()) else {
        return PlannedPass {
            pass: Pass::FocusWindows,
            runs: false,
            why: match windows.first() {
                Some(w) if declined > 0 => format!(
                    "the scene window's {:.3}-unit pixels serve every light map{unpaid}",
                    pixel(w)
                ),
                Some(w) => format!(
                    "the scene window's {:.3}-unit pixels are fine enough for every light map",
                    pixel(w)
                ),
                None => "no bundles run".into(),
            },
        };
    };
    let described: Vec<String> = focus
        .iter()
        .map(|w| {
            let served = || (0..scene.instances.len()).filter(|&i| w.serves[i]);
            let nodes: Vec<&str> = served().map(|i| scene.instances[i].node.as_str()).collect();
            let finest = served()
                .filter_map(|i| windows::texel_size(scene, i))
                .fold(f32::INFINITY, f32::min);
            format!(
                "'{}' (texels {finest:.3}, pixels {:.3})",
                nodes.join("', '"),
                pixel(w)
            )
        })
        .collect();
    PlannedPass {
        pass: Pass::FocusWindows,
        runs: true,
        why: format!(
            "{} window(s) for light maps finer than the scene window's {:.3}-unit pixels: {}{unpaid}",
            focus.len(),
            pixel(scene_window),
            described.join("; ")
        ),
    }
}

/// Which meshes go through the tessellation stages, and what they become.
fn tessellation_pass(scene: &Scene, bundles: bool, cap: u32) -> PlannedPass {
    let mut lines = Vec::new();
    let mut capped_edges = 0u64;
    for (instance, t) in scene.tessellated_instances() {
        let (triangles, capped) = tessellation::tessellated_counts(instance, t, cap);
        capped_edges += capped;
        lines.push(format!(
            "mesh '{}' (node '{}'): {:?}, {} -> {} triangles{}",
            instance.mesh,
            instance.node,
            t.mode,
            instance.indices.len() / 3,
            triangles,
            if capped > 0 {
                format!(", {capped} edges capped at level {cap}")
            } else {
                String::new()
            }
        ));
    }
    let why = if lines.is_empty() {
        "no material asks for tessellation".to_string()
    } else if !bundles {
        format!("no bundles run; would tessellate {}", lines.join("; "))
    } else {
        let mut why = lines.join("; ");
        if capped_edges > 0 {
            why.push_str(&format!(
                "; WARNING: {capped_edges} edges need a level above this device's limit {cap}, so those surfaces are coarser than their edge_length asks (the runtime has the same limit only if its device does)"
            ));
        }
        why
    };
    PlannedPass {
        pass: Pass::Tessellation,
        runs: bundles && !lines.is_empty(),
        why,
    }
}
