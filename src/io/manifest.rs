//! `manifest.json`: what was baked, from what, on which device, and how.

/// The bake manifest: per light map its nodes, meshes, file and coverage; per bake the
/// device, settings, plan and figures.
pub fn manifest(
    scene: &crate::scene::Scene,
    settings: &crate::bake::BakeSettings,
    output: &crate::bake::BakeOutput,
    device: &str,
) -> serde_json::Value {
    use serde_json::json;
    let lightmaps: Vec<_> = scene
        .lightmaps
        .iter()
        .zip(&output.lightmaps)
        .map(|(desc, image)| {
            json!({
                "name": desc.name,
                "file": format!("{}.exr", desc.name),
                "preview": format!("{}.png", desc.name),
                "nodes": desc.nodes,
                "meshes": desc.meshes,
                "resolution": [desc.width, desc.height],
                "covered_texels": image.covered_texels,
                "filled_texels": image.filled_texels,
                "contents": "RGB = irradiance / pi (linear), A = 1 where geometry covers the texel",
            })
        })
        .collect();
    let s = &output.stats;
    json!({
        "generator": concat!("bundlebake ", env!("CARGO_PKG_VERSION")),
        "scene": scene.source.display().to_string(),
        "lightmaps": lightmaps,
        "bake": {
            "device": device,
            "directions": s.directions,
            "burn_in_directions": s.burn_in,
            "burn_in_wanted": output.plan.burn_in_wanted,
            "sampler": format!("{:?}", settings.sampler).to_lowercase(),
            "seed": settings.seed,
            "bundle_resolution": settings.bundle_res,
            "lookup_window": settings.lookup_window,
            "fragments": s.fragments,
            "fragment_pairs": s.fragment_pairs,
            "seconds": s.seconds,
            "overflow_retries": s.overflow_retries,
            "tiles_per_side": s.tiles_per_side,
            "node_capacity": s.node_capacity,
            "gpu_ms": {
                "raster": s.raster_ns * 1e-6,
                "exchange": s.exchange_ns * 1e-6,
                "resolve": s.resolve_ns * 1e-6,
            },
            "direct_pass": {
                "light_samples": s.direct.lights,
                "shadow_map_faces": s.direct.shadow_faces,
                "shadow_resolution": s.direct.resolution,
                "seconds": s.direct_seconds,
            },
            "bundle_seconds": s.bundle_seconds,
            "stopped_by": s.stopped_by.name(),
            "target_error": settings.target_error,
            "time_budget_seconds": settings.time_budget,
            "estimated_relative_rmse": s.estimated_rel_rmse,
            "environment_map": scene.environment_map.as_ref().map(|m| json!({
                "file": m.source.display().to_string(),
                "resolution": [m.width, m.height],
                "rotation_degrees": m.rotation_degrees,
            })),
            "punctual_lights": scene.lights.len(),
            "peak_device_bytes": s.peak_device_bytes,
            "passes": output.plan.passes.iter().map(|p| json!({
                "name": p.pass.name(), "runs": p.runs, "why": p.why,
            })).collect::<Vec<_>>(),
        },
    })
}
