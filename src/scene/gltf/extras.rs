//! What bundlebake reads from glTF `extras`: `{"bundlebake": {...}}` on the root (the
//! environment, expected values), on nodes (the light map) and on materials (tessellation).
//!
//! Kept apart from the walk over the node tree because these are our own keys, not glTF:
//! each parser here checks one key and names it in its error, so a typo in a hand-edited
//! file says which key is wrong instead of failing somewhere in the bake.

use std::path::Path;

use anyhow::{anyhow, bail, Context as _, Result};
use glam::Vec3;
use serde_json::Value;

use super::options::{EnvironmentOverride, LoadOptions, MAX_LIGHTMAP_RES};
use crate::scene::environment::{load_environment_map, EnvironmentMap};
use crate::scene::LightmapDesc;

/// Our keys inside a glTF `extras` object: `{"bundlebake": {...}}`.
pub(super) fn bundlebake_extras(
    extras: &gltf::json::Extras,
) -> Result<Option<serde_json::Map<String, Value>>> {
    let Some(raw) = extras else { return Ok(None) };
    let value: Value = serde_json::from_str(raw.get()).context("extras are not valid JSON")?;
    match value.get("bundlebake") {
        None => Ok(None),
        Some(Value::Object(map)) => Ok(Some(map.clone())),
        Some(_) => bail!("extras.bundlebake must be an object"),
    }
}

fn rgb(value: &Value, what: &str) -> Result<Vec3> {
    let arr = value
        .as_array()
        .filter(|a| a.len() == 3)
        .ok_or_else(|| anyhow!("{what} must be an array [r, g, b]"))?;
    let mut out = [0.0f32; 3];
    for (o, v) in out.iter_mut().zip(arr) {
        let x = v
            .as_f64()
            .ok_or_else(|| anyhow!("{what} must hold numbers"))? as f32;
        if !x.is_finite() || x < 0.0 {
            bail!("{what} must be finite and non-negative, got {x}");
        }
        *o = x;
    }
    Ok(Vec3::from(out))
}

/// `extras.bundlebake.environment`: a constant `[r, g, b]`, or a lat-long map
/// `{"map": "sky.hdr", "intensity": 1, "rotation": 0}` (`.exr` or `.hdr`, the path relative
/// to the glTF file, rotation in degrees about +Y).
pub(super) fn environment(value: &Value, base: &Path) -> Result<(Vec3, Option<EnvironmentMap>)> {
    const WHAT: &str = "extras.bundlebake.environment";
    let Some(object) = value.as_object() else {
        return Ok((rgb(value, WHAT)?, None));
    };
    if let Some(key) = object
        .keys()
        .find(|k| !["map", "intensity", "rotation"].contains(&k.as_str()))
    {
        bail!("{WHAT}: unknown key '{key}' (expected map, intensity, rotation)");
    }
    let file = object
        .get("map")
        .and_then(Value::as_str)
        .filter(|f| !f.is_empty())
        .ok_or_else(|| anyhow!("{WHAT}.map must name an .exr or .hdr file"))?;
    let number = |key: &str, default: f32| -> Result<f32> {
        match object.get(key) {
            None => Ok(default),
            Some(v) => v
                .as_f64()
                .map(|x| x as f32)
                .filter(|x| x.is_finite())
                .ok_or_else(|| anyhow!("{WHAT}.{key} must be a finite number, got {v}")),
        }
    };
    let intensity = number("intensity", 1.0)?;
    let rotation = number("rotation", 0.0)?;
    let map = load_environment_map(&base.join(file), intensity, rotation)?;
    Ok((Vec3::ZERO, Some(map)))
}

/// The command line's `--environment`, which replaces the file's; errors name the option.
pub(super) fn environment_override(
    o: &EnvironmentOverride,
) -> Result<(Vec3, Option<EnvironmentMap>)> {
    match o {
        EnvironmentOverride::Constant(rgb) => {
            if !rgb.is_finite() || rgb.min_element() < 0.0 {
                bail!("--environment must be finite and non-negative, got {rgb}");
            }
            Ok((*rgb, None))
        }
        EnvironmentOverride::Map {
            path,
            intensity,
            rotation,
        } => {
            if !intensity.is_finite() || *intensity < 0.0 || !rotation.is_finite() {
                bail!("--environment-intensity must be finite and non-negative and --environment-rotation finite, got {intensity} and {rotation}");
            }
            let map = load_environment_map(path, *intensity, *rotation)
                .with_context(|| format!("--environment '{}'", path.display()))?;
            Ok((Vec3::ZERO, Some(map)))
        }
    }
}

/// `extras.bundlebake.expected`: the analytic E/π of every light map, as one number for all
/// maps or `{"<light map name>": number}` naming each map once. Returns one value per map.
pub(super) fn expected(value: &Value, lightmaps: &[LightmapDesc]) -> Result<Vec<f32>> {
    const WHAT: &str = "extras.bundlebake.expected";
    let number = |v: &Value, what: &str| -> Result<f32> {
        v.as_f64()
            .map(|x| x as f32)
            .filter(|x| x.is_finite() && *x >= 0.0)
            .ok_or_else(|| anyhow!("{what} must be a finite non-negative number, got {v}"))
    };
    let Some(object) = value.as_object() else {
        let e = number(value, WHAT)?;
        return Ok(vec![e; lightmaps.len()]);
    };
    let names: Vec<&str> = lightmaps.iter().map(|lm| lm.name.as_str()).collect();
    if let Some(key) = object.keys().find(|k| !names.contains(&k.as_str())) {
        bail!(
            "{WHAT}: '{key}' is not a light map of this scene (light maps: {})",
            names.join(", ")
        );
    }
    names
        .iter()
        .map(|name| match object.get(*name) {
            Some(v) => number(v, &format!("{WHAT}.{name}")),
            None => bail!("{WHAT}: light map '{name}' has no value (name every light map, or give one number for all)"),
        })
        .collect()
}

/// A node's light map from its `extras.bundlebake`: the atlas name (`lightmap`, `None` for a
/// map of its own), the resolution (`lightmap_res`, else the command line's default) and
/// whether `lightmap_res` was given; `None` when `lightmap` is `false` (no light map).
pub(super) fn node_lightmap(
    node: &gltf::Node,
    options: &LoadOptions,
) -> Result<Option<(Option<String>, u32, bool)>> {
    let extras = bundlebake_extras(node.extras())
        .context("extras")?
        .unwrap_or_default();
    let atlas = match extras.get("lightmap") {
        None => None,
        Some(Value::String(s)) if !s.trim().is_empty() => Some(s.clone()),
        Some(Value::Bool(false)) => {
            // A resolution for a map that is not there is a contradiction, not a default.
            if let Some(res) = extras.get("lightmap_res") {
                bail!("extras.bundlebake.lightmap is false (no light map) but lightmap_res is {res}: remove one of them");
            }
            return Ok(None);
        }
        Some(v) => bail!(
            "extras.bundlebake.lightmap must be an atlas name (a non-empty string) or false (no light map), got {v}"
        ),
    };
    let res = match extras.get("lightmap_res") {
        None => options.default_lightmap_res,
        Some(v) => match v.as_u64() {
            Some(r) if (1..=MAX_LIGHTMAP_RES as u64).contains(&r) => r as u32,
            _ => bail!("extras.bundlebake.lightmap_res must be an integer in 1..={MAX_LIGHTMAP_RES}, got {v}"),
        },
    };
    Ok(Some((atlas, res, extras.contains_key("lightmap_res"))))
}
