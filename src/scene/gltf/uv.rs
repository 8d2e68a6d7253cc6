//! The loader's light-map UV step: which light maps keep their authored `TEXCOORD_1` and
//! which get generated charts ([`crate::scene::atlas`]), by `--uv`.
//!
//! A map is the unit of generation, not a mesh: meshes that share an atlas were laid out
//! around each other, so when one of them needs new UVs the whole atlas is charted again.
//! Authored UVs are checked here for what would bake wrong without any error later (UVs
//! outside [0, 1], triangles of one mesh on top of each other); overlap between nodes of
//! an atlas is [`crate::scene::lightmap::coverage`]'s check. Every problem of every mesh is
//! collected first and reported in one message.

use std::collections::BTreeMap;
use std::time::Instant;

use anyhow::{bail, Result};
use glam::Vec2;

use super::options::{LoadOptions, UvMode, MAX_LIGHTMAP_RES};
use super::walk::LightmapKey;
use crate::scene::atlas::{density_for_budget, Layout, MapCharts};
use crate::scene::lightmap::overlap_within;
use crate::scene::{GeneratedUvs, Instance, LightmapDesc};

/// The walk's problem for a primitive without the attribute (told apart from unusable UVs,
/// which are worth a warning when replaced).
pub(super) const NO_TEXCOORD_1: &str = "has no TEXCOORD_1";

/// Checks the authored UVs, generates where `options.uv` says so, and records it in each
/// generated map's [`LightmapDesc::generated_uvs`]. `uv_problems` are the walk's, one per
/// instance.
pub(super) fn settle(
    instances: &mut [Instance],
    lightmaps: &mut [LightmapDesc],
    keys: &[Option<LightmapKey>],
    uv_problems: &[Option<String>],
    options: &LoadOptions,
    display: &str,
) -> Result<()> {
    let (problems, unusable) = problems_by_map(instances, lightmaps, uv_problems, options);
    let all: Vec<&String> = problems.iter().flatten().collect();
    if options.uv == UvMode::Keep && !all.is_empty() {
        bail!(
            "'{display}': {} light-map UV problem(s) with --uv keep (--uv auto generates light-map UVs for these meshes instead):\n  {}",
            all.len(),
            all.iter().map(|s| s.as_str()).collect::<Vec<_>>().join("\n  ")
        );
    }

    let generate: Vec<bool> = (0..lightmaps.len())
        .map(|m| options.uv == UvMode::Regenerate || !problems[m].is_empty())
        .collect();
    let fixed: Vec<bool> = (0..lightmaps.len())
        .map(|m| {
            instances
                .iter()
                .zip(keys)
                .any(|(i, k)| i.lightmap == Some(m) && k.as_ref().is_some_and(|k| k.explicit_res))
        })
        .collect();
    let start = Instant::now();
    let charts: BTreeMap<usize, MapCharts> = (0..lightmaps.len())
        .filter(|&m| generate[m])
        .map(|m| {
            let members: Vec<usize> = (0..instances.len())
                .filter(|&i| instances[i].lightmap == Some(m))
                .collect();
            (m, MapCharts::new(instances, &members))
        })
        .collect();
    let free: Vec<&MapCharts> = charts
        .iter()
        .filter(|(m, _)| !fixed[**m])
        .map(|(_, c)| c)
        .collect();
    let density = match options.texel_size {
        Some(size) => 1.0 / f64::from(size),
        None => {
            let side = f64::from(options.default_lightmap_res);
            density_for_budget(&free, free.len() as f64 * side * side)
        }
    };

    let mut errors = Vec::new();
    for (&m, map_charts) in &charts {
        let lm = &lightmaps[m];
        let layout = if fixed[m] {
            Layout::fit(map_charts, lm.width.min(lm.height))
        } else {
            Layout::at_density(map_charts, density, MAX_LIGHTMAP_RES)
                .or_else(|| Layout::fit(map_charts, MAX_LIGHTMAP_RES))
        };
        let Some(layout) = layout else {
            errors.push(format!(
                "light map '{}': {} generated charts do not fit {}² texels with gutters (raise lightmap_res or simplify the mesh)",
                lm.name,
                map_charts.chart_count(),
                if fixed[m] { lm.width } else { MAX_LIGHTMAP_RES }
            ));
            continue;
        };
        layout.apply(map_charts, instances);
        let reasons = reasons_for(instances, m, &problems[m], options.uv);
        let lm = &mut lightmaps[m];
        lm.width = layout.res;
        lm.height = layout.res;
        lm.generated_uvs = Some(GeneratedUvs {
            reasons,
            replaced_unusable: unusable[m] && options.uv == UvMode::Auto,
            charts: map_charts.chart_count(),
            texel_size: (1.0 / layout.density) as f32,
            rect_utilisation: layout.rect_utilisation() as f32,
            chart_utilisation: layout.chart_utilisation(map_charts) as f32,
            seconds: start.elapsed().as_secs_f32(),
        });
    }
    if !errors.is_empty() {
        bail!("'{display}': {}", errors.join("; "));
    }
    Ok(())
}

fn label(i: &Instance) -> String {
    format!("mesh '{}' (node '{}')", i.mesh, i.node)
}

/// Per light map: the UV problems of its meshes (the walk's and the authored UVs'), and
/// whether any is about unusable UVs rather than missing ones.
fn problems_by_map(
    instances: &[Instance],
    lightmaps: &[LightmapDesc],
    uv_problems: &[Option<String>],
    options: &LoadOptions,
) -> (Vec<Vec<String>>, Vec<bool>) {
    let mut problems: Vec<Vec<String>> = vec![Vec::new(); lightmaps.len()];
    let mut unusable = vec![false; lightmaps.len()];
    let mut add = |map: usize, message: String, bad: bool| {
        if !problems[map].contains(&message) {
            problems[map].push(message);
        }
        unusable[map] |= bad;
    };
    for (instance, problem) in instances.iter().zip(uv_problems) {
        // A mesh without a light map needs no UVs, so has no UV problem.
        if let (Some(p), Some(map)) = (problem, instance.lightmap) {
            add(map, format!("{}: {p}", label(instance)), p != NO_TEXCOORD_1);
        }
    }
    if options.uv != UvMode::Regenerate {
        for (map, lm) in lightmaps.iter().enumerate() {
            for p in authored_problems(instances, map, lm) {
                add(map, p, true);
            }
        }
    }
    (problems, unusable)
}

/// Why map `m` got generated UVs: its meshes' problems, or `--uv regenerate`, and which
/// meshes only share the map with them.
fn reasons_for(instances: &[Instance], m: usize, problems: &[String], uv: UvMode) -> Vec<String> {
    let mut reasons = problems.to_vec();
    if uv == UvMode::Regenerate {
        reasons.push("--uv regenerate".into());
        return reasons;
    }
    for i in instances.iter().filter(|i| i.lightmap == Some(m)) {
        let who = label(i);
        if !reasons.iter().any(|r| r.starts_with(&who)) {
            reasons.push(format!("{who}: shares the light map with the meshes above"));
        }
    }
    reasons
}

/// What is wrong with the authored UVs of map `map`'s instances, one line per mesh.
fn authored_problems(instances: &[Instance], map: usize, lm: &LightmapDesc) -> Vec<String> {
    let mut out = Vec::new();
    let mut by_node: BTreeMap<&str, Vec<&Instance>> = BTreeMap::new();
    for i in instances
        .iter()
        .filter(|i| i.lightmap == Some(map) && !i.lightmap_uvs.is_empty())
    {
        by_node.entry(&i.node).or_default().push(i);
        let (lo, hi) = i
            .lightmap_uvs
            .iter()
            .fold((Vec2::INFINITY, Vec2::NEG_INFINITY), |(lo, hi), &uv| {
                (lo.min(uv), hi.max(uv))
            });
        const SLACK: f32 = 1e-6;
        if lo.min_element() < -SLACK || hi.max_element() > 1.0 + SLACK {
            out.push(format!(
                "mesh '{}' (node '{}'): TEXCOORD_1 leaves [0, 1] (u {:.3}..{:.3}, v {:.3}..{:.3})",
                i.mesh, i.node, lo.x, hi.x, lo.y, hi.y
            ));
        }
    }
    for (node, parts) in by_node {
        if let Some((count, [x, y])) = overlap_within(&parts, lm.width, lm.height) {
            out.push(format!(
                "mesh '{}' (node '{node}'): TEXCOORD_1 triangles overlap ({count} texel(s) of the {}x{} map '{}' claimed twice, first at texel ({x}, {y}))",
                parts[0].mesh, lm.width, lm.height, lm.name
            ));
        }
    }
    out
}
