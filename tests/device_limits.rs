//! Bakes on a device with smaller limits than this one's (`vk::LimitCaps`): per-texel buffers
//! past one storage-buffer range, read by address, and dispatches past one row of
//! workgroups, split into rows. These are the paths a light map past 8M texels takes on
//! lavapipe (128 MiB `maxStorageBufferRange`, 65,535 workgroups a row); a small scene on
//! capped limits takes them too, so each is compared here, bit for bit, with the same bake
//! on the device's own limits.

mod common;

use std::sync::Arc;

use bundlebake::bake::resolve::ResolveScope;
use bundlebake::bake::{bake, BakeOutput, BakeSettings, Directional};
use bundlebake::gpu::TexelAccess;
use bundlebake::render::{self, View};
use bundlebake::scene::{library, Scene};
use bundlebake::vk::{Context, ContextDesc, LimitCaps};

/// A validated context whose limits are capped by `caps`.
fn capped_context(caps: LimitCaps) -> Arc<Context> {
    let ctx = Context::new(&ContextDesc {
        validation: true,
        device_filter: std::env::var("BUNDLEBAKE_TEST_DEVICE").ok(),
        limit_caps: caps,
        ..Default::default()
    })
    .expect("creating a Vulkan context");
    assert!(ctx.validation_enabled(), "validation layer did not load");
    ctx
}

fn bake_on(ctx: &Arc<Context>, scene: &Scene, settings: &BakeSettings) -> BakeOutput {
    let out = bake(ctx, scene, settings, &mut |_, _| {}).expect("bake failed");
    let messages = ctx.validation_messages();
    assert!(
        messages.is_empty(),
        "validation messages:\n{}",
        messages.join("\n")
    );
    out
}

/// Asserts the maps are bit-identical; on failure says how many values differ and by how
/// much, rather than printing them.
fn same_maps(a: &BakeOutput, b: &BakeOutput) {
    assert_eq!(a.lightmaps.len(), b.lightmaps.len());
    let directional = |out: &BakeOutput| -> Vec<bundlebake::io::Image> {
        (out.directional.iter().flatten())
            .flat_map(|m| m.coefficients.iter().cloned())
            .collect()
    };
    let (da, db) = (directional(a), directional(b));
    assert_eq!(da.len(), db.len());
    for (x, y) in a
        .lightmaps
        .iter()
        .zip(&b.lightmaps)
        .chain(da.iter().zip(&db))
    {
        let differing: Vec<(usize, f32)> = (x.rgba.iter().zip(&y.rgba).enumerate())
            .filter(|(_, (p, q))| p.to_bits() != q.to_bits())
            .map(|(i, (p, q))| (i, (p - q).abs() / p.abs().max(1e-30)))
            .collect();
        let worst = differing.iter().map(|d| d.1).fold(0.0f32, f32::max);
        assert!(
            differing.is_empty(),
            "{} of {} values differ (first at {:?}), by up to {worst:e} relative",
            differing.len(),
            x.rgba.len(),
            differing.first().map(|d| d.0)
        );
    }
}

/// The Cornell box (65,536 texels: 1 MiB per per-texel buffer) on a device whose storage
/// range stops one byte short of that and whose dispatches hold 7 workgroups a row: its
/// per-texel buffers are read by address, every dispatch (exchange, resolve, direct light)
/// is split into rows, and the touched-texel resolve takes several texels an invocation.
/// Both resolve scopes, the direct pass, overflowing lists, directional maps (their sums are
/// per-texel buffers too) and the preview agree bit for bit with the uncapped device.
#[test]
fn a_bake_past_one_storage_range_and_one_row_of_workgroups_is_bit_identical() {
    let scene = common::scene(&library::cornell_box(), "device_limits");
    let texel_bytes = scene.texel_count() as u64 * 16;
    let caps = LimitCaps {
        storage_buffer_range: Some(texel_bytes - 1),
        compute_work_groups: Some(7),
        ..Default::default()
    };
    let full = common::context();
    let small = capped_context(caps);
    let access = |ctx: &Context| TexelAccess::for_texels(&ctx.info, scene.texel_count() as u64);
    assert_eq!(access(&full).unwrap(), TexelAccess::Bindings);
    assert_eq!(access(&small).unwrap(), TexelAccess::Addresses);
    assert_eq!(small.info.max_compute_work_groups, 7);

    // 64² bundles: 64 workgroups of exchange, 1,024 of every-texel resolve. The direct
    // pass's batches of shadow maps are bounded by the storage range too, and batches of
    // other sizes add the same light in another float order: 128 samples of 16² cubes fit
    // one batch on both devices.
    let base = BakeSettings {
        shadow_res: Some(16),
        light_samples: 128,
        initial_node_capacity: Some(2048),
        ..common::small(48, 64)
    };
    for scope in [ResolveScope::EveryTexel, ResolveScope::TouchedTexels] {
        let settings = BakeSettings {
            resolve_scope: Some(scope),
            directional: Directional::ShL1,
            ..base.clone()
        };
        let a = bake_on(&full, &scene, &settings);
        let b = bake_on(&small, &scene, &settings);
        eprintln!(
            "{scope:?}: burn-in {} / {}, retries {} / {}",
            a.stats.burn_in, b.stats.burn_in, a.stats.overflow_retries, b.stats.overflow_retries
        );
        assert!(b.stats.overflow_retries > 0, "no overflow was provoked");
        assert!(
            b.stats.direct.lights > 0,
            "the Cornell box runs no direct pass"
        );
        assert!(b.directional.is_some(), "no directional maps");
        assert_eq!(a.stats.burn_in, b.stats.burn_in);
        same_maps(&a, &b);

        if scope == ResolveScope::TouchedTexels {
            let view = View::automatic(&scene);
            let shown = |ctx: &Arc<Context>| {
                render::render(ctx, &scene, &a.lightmaps, &view, [96, 96]).expect("preview")
            };
            let (p, q) = (shown(&full), shown(&small));
            assert!(p.rgba.chunks_exact(4).filter(|t| t[3] > 0.0).count() > 4000);
            assert_eq!(p.rgba, q.rgba, "previews differ");
            assert!(small.validation_messages().is_empty());
        }
    }
    assert_eq!(small.live_objects(), 0, "Vulkan objects leaked");
}

/// A device that lets a shader stage reach fewer storage buffers than the bake binds (32;
/// some mobile GPUs allow fewer) is refused with the limit named, before any GPU work:
/// past the limit lavapipe hung on the first dispatch.
#[test]
fn too_few_storage_buffers_per_stage_is_a_clear_error() {
    let scene = common::scene(&library::furnace(0.5, 1.0, 16), "storage_buffer_limit");
    let small = capped_context(LimitCaps {
        storage_buffers_per_stage: Some(31),
        ..Default::default()
    });
    let settings = BakeSettings {
        directions: 4,
        bundle_res: 32,
        ..Default::default()
    };
    let error = match bake(&small, &scene, &settings, &mut |_, _| {}) {
        Ok(_) => panic!("a bake that needs 32 storage buffers a stage ran on a device of 31"),
        Err(e) => format!("{e:#}"),
    };
    assert!(
        error.contains("maxPerStageDescriptorStorageBuffers") && error.contains("allows 31"),
        "{error}"
    );
}
