//! Linked-list capacity: overflow is detected and handled (grown or tiled), never dropped;
//! deep lists take the quadratic path; results do not depend on either.

mod common;

use bundlebake::bake::BakeSettings;
use bundlebake::scene::builder::{chart_quads, orient_quad, MaterialDesc, NodeDesc, SceneBuilder};
use bundlebake::scene::library;
use glam::Vec3;

fn same_maps(a: &bundlebake::bake::BakeOutput, b: &bundlebake::bake::BakeOutput) {
    for (x, y) in a.lightmaps.iter().zip(&b.lightmaps) {
        assert_eq!(x.rgba, y.rgba, "light maps differ");
    }
}

#[test]
fn overflowing_node_buffer_gives_identical_light_maps() {
    let scene = common::scene(&library::furnace(0.5, 1.0, 16), "overflow");
    let base = common::small(96, 128);
    let ample = common::bake_checked(&scene, &base);
    assert_eq!(ample.stats.overflow_retries, 0);

    // Far too small to start with: the buffer must grow.
    let grown = common::bake_checked(
        &scene,
        &BakeSettings {
            initial_node_capacity: Some(64),
            ..base.clone()
        },
    );
    assert!(grown.stats.overflow_retries > 0, "no overflow was provoked");
    assert_eq!(grown.stats.tiles_per_side, 1);
    same_maps(&ample, &grown);

    // A ceiling below one direction's fragment count: the direction must be tiled.
    let tiled = common::bake_checked(
        &scene,
        &BakeSettings {
            initial_node_capacity: Some(64),
            max_node_capacity: Some(4096),
            ..base.clone()
        },
    );
    eprintln!(
        "ample: {} fragments; tiled: {} tiles per side, {} retries",
        ample.stats.fragments, tiled.stats.tiles_per_side, tiled.stats.overflow_retries
    );
    assert!(tiled.stats.tiles_per_side > 1, "no tiling happened");
    assert_eq!(
        tiled.stats.fragments, ample.stats.fragments,
        "fragments were lost"
    );
    same_maps(&ample, &tiled);
}

/// Directions go several to a submission (64 at 64²); a bake that reads traced texels back
/// after every direction runs them one at a time. With the burn-in fixed (so no decision
/// waits for a measurement) both give the same bits, also when lists overflow inside a
/// batch and the rest of it runs again.
#[test]
fn batched_directions_match_one_direction_per_submit() {
    let scene = common::scene(&library::furnace(0.5, 1.0, 16), "batches");
    let batched = BakeSettings {
        burn_in: Some(20),
        initial_node_capacity: Some(64),
        ..common::small(96, 64)
    };
    let one_by_one = BakeSettings {
        trace_texels: vec![0],
        ..batched.clone()
    };
    let a = common::bake_checked(&scene, &batched);
    let b = common::bake_checked(&scene, &one_by_one);
    eprintln!(
        "batched: {} retries; one by one: {} retries",
        a.stats.overflow_retries, b.stats.overflow_retries
    );
    assert!(a.stats.overflow_retries > 0, "no overflow was provoked");
    assert_eq!(a.stats.fragments, b.stats.fragments);
    assert_eq!(a.stats.directions, 96);
    same_maps(&a, &b);
}

/// The resolve visits only the texels a direction reached where texels far outnumber the
/// bundle's pixels, and clears their sums itself. It must give what visiting every texel
/// gives, bit for bit: on the Cornell box (direct pass, bounces, the adaptive burn-in) at
/// 64² bundles (16 texels a pixel), with lists that overflow inside batches; and with a
/// traced texel (whose sums are copied before the resolve clears them; one direction per
/// submission, so the burn-in is fixed for that pair). By default it is chosen there and not
/// at 256².
#[test]
fn a_resolve_of_the_touched_texels_matches_one_of_every_texel() {
    use bundlebake::bake::resolve::ResolveScope;
    let scene = common::scene(&library::cornell_box(), "touched");
    assert_eq!(
        ResolveScope::for_bake(scene.texel_count() as u32, 64 * 64),
        ResolveScope::TouchedTexels
    );
    assert_eq!(
        ResolveScope::for_bake(scene.texel_count() as u32, 256 * 256),
        ResolveScope::EveryTexel
    );
    let every = BakeSettings {
        initial_node_capacity: Some(256),
        resolve_scope: Some(ResolveScope::EveryTexel),
        ..common::small(160, 64)
    };
    let touched = BakeSettings {
        resolve_scope: Some(ResolveScope::TouchedTexels),
        ..every.clone()
    };
    let a = common::bake_checked(&scene, &every);
    let b = common::bake_checked(&scene, &touched);
    eprintln!(
        "every texel: {} retries, burn-in {}; touched: {} retries, burn-in {}",
        a.stats.overflow_retries, a.stats.burn_in, b.stats.overflow_retries, b.stats.burn_in
    );
    assert!(b.stats.overflow_retries > 0, "no overflow was provoked");
    assert_eq!(a.stats.burn_in, b.stats.burn_in);
    same_maps(&a, &b);

    let fixed = |s: &BakeSettings| BakeSettings {
        burn_in: Some(40),
        ..s.clone()
    };
    let traced = BakeSettings {
        trace_texels: vec![5000, 20000],
        ..fixed(&touched)
    };
    let c = common::bake_checked(&scene, &fixed(&every));
    let d = common::bake_checked(&scene, &traced);
    assert!(d.stats.overflow_retries > 0, "no overflow was provoked");
    same_maps(&c, &d);
    for t in &d.stats.traced {
        let relative = |k: usize| (t.gpu[k] - t.host[k]).abs() / t.host[k].abs().max(1e-30);
        assert!(
            (0..4).all(|k| relative(k) < 1e-5),
            "traced texel {}: GPU {:?}, host {:?}",
            t.texel,
            t.gpu,
            t.host
        );
    }
    assert!(
        d.stats.traced.iter().all(|t| t.host[3] > 0.0),
        "a traced texel got no fragment"
    );
}

#[test]
fn same_seed_gives_bit_identical_light_maps() {
    let scene = common::scene(&library::cornell_box(), "determinism");
    let settings = BakeSettings {
        directions: 48,
        bundle_res: 128,
        ..Default::default()
    };
    let a = common::bake_checked(&scene, &settings);
    let b = common::bake_checked(&scene, &settings);
    same_maps(&a, &b);
    let c = common::bake_checked(
        &scene,
        &BakeSettings {
            seed: 2,
            ..settings
        },
    );
    assert_ne!(
        a.lightmaps[0].rgba, c.lightmaps[0].rgba,
        "the seed has no effect"
    );
}

/// The line pass orders lines of up to four fragments none of which coincide in registers
/// and sends the rest to the general long-line pass (`glsl/lines.comp`). Sending every line
/// there must give the same bits: the sorting network and the neighbour rule agree with the
/// insertion sort, zero-thickness order and twin rule. The Cornell box has both kinds: most
/// lines cross two walls or a block, while the blocks' bottoms lie on the floor (back to
/// back, zero thickness) and lines through both blocks hold six fragments.
#[test]
fn lines_in_registers_match_the_general_line_pass() {
    let scene = common::scene(&library::cornell_box(), "register_lines");
    let settings = BakeSettings {
        directions: 24,
        bundle_res: 96,
        ..Default::default()
    };
    let registers = common::bake_checked(&scene, &settings);
    let general = common::bake_checked(
        &scene,
        &BakeSettings {
            register_lines: false,
            ..settings
        },
    );
    same_maps(&registers, &general);
    assert_eq!(registers.stats.fragment_pairs, general.stats.fragment_pairs);
}

/// 40 stacked black planes under a white sky: every pixel's list is longer than the sorted
/// capacity (32), so the quadratic walk runs. Only the top plane sees the sky (E/π = 1); every
/// other plane looks at the back of the one above (E/π = 0), apart from the sky it sees
/// sideways through the 1 cm gaps: from texels within 0.5 m of the centre, at most elevations
/// below 0.01/0.5 rad, i.e. E/π < 0.02² = 4e-4.
#[test]
fn deep_lists_find_the_right_neighbours() {
    const LAYERS: usize = 40;
    let mut s = SceneBuilder::new();
    s.environment([1.0, 1.0, 1.0]);
    let black = s.material(MaterialDesc::diffuse("black", [0.0; 3]));
    let quads: Vec<Vec<[Vec3; 4]>> = (0..LAYERS)
        .map(|k| {
            let y = k as f32 * 0.01;
            vec![orient_quad(
                [
                    Vec3::new(-1.0, y, -1.0),
                    Vec3::new(1.0, y, -1.0),
                    Vec3::new(1.0, y, 1.0),
                    Vec3::new(-1.0, y, 1.0),
                ],
                Vec3::Y,
            )]
        })
        .collect();
    for (k, group) in quads.iter().enumerate() {
        let charts = chart_quads(std::slice::from_ref(group), 16, 2).unwrap();
        let mesh = s.mesh(charts[0].to_mesh(format!("layer{k}"), black));
        s.node(
            NodeDesc::new(format!("layer{k}"), Some(mesh)).with_lightmap(format!("layer{k}"), 16),
        );
    }
    let scene = common::scene(&s, "deep");
    let out = common::bake_checked(&scene, &common::small(16, 64));
    for (k, lm) in out.lightmaps.iter().enumerate() {
        let name = &scene.lightmaps[k].name;
        let layer: usize = name.trim_start_matches("layer").parse().unwrap();
        let expected = if layer == LAYERS - 1 { 1.0 } else { 0.0 };
        let mut checked = 0;
        for y in 0..lm.height {
            for x in 0..lm.width {
                let Some(p) = common::texel_world_position(&scene, k, x, y) else {
                    continue;
                };
                if p.x.abs() > 0.5 || p.z.abs() > 0.5 {
                    continue;
                }
                let got = lm.texel(x, y)[0];
                assert!(
                    (got - expected).abs() < 4e-4,
                    "layer {layer}, texel ({x}, {y}): E/pi {got}, expected {expected}"
                );
                checked += 1;
            }
        }
        assert!(checked > 4, "layer {layer}: only {checked} texels checked");
    }
}

/// 40 coincident copies of one upward square (each its own light map, like a stack of decals)
/// under a white sky: every list is deep, so the quadratic walk runs, and every copy must
/// look past the others to the sky (E/π = 1 at every texel of every copy; exchange.comp
/// `twins`). Without that, only the copy that sorts last along each line saw the sky and the
/// rest gathered from a twin's back (nothing): with that skip removed from the deep walk
/// the worst copy reads 0. Every gathered radiance is exactly 1, so the
/// bound is the fixed-point sums' rounding, 1e-4 with room (measured: 0 at every texel).
#[test]
fn deep_lists_look_past_coincident_copies() {
    const COPIES: usize = 40;
    let mut s = SceneBuilder::new();
    s.environment([1.0, 1.0, 1.0]);
    let grey = s.material(MaterialDesc::diffuse("grey", [0.5; 3]));
    let square = orient_quad(
        [
            Vec3::new(-1.0, 0.0, -1.0),
            Vec3::new(1.0, 0.0, -1.0),
            Vec3::new(1.0, 0.0, 1.0),
            Vec3::new(-1.0, 0.0, 1.0),
        ],
        Vec3::Y,
    );
    for k in 0..COPIES {
        let charts = chart_quads(&[vec![square]], 16, 2).unwrap();
        let mesh = s.mesh(charts[0].to_mesh(format!("copy{k}"), grey));
        s.node(NodeDesc::new(format!("copy{k}"), Some(mesh)).with_lightmap(format!("copy{k}"), 16));
    }
    let scene = common::scene(&s, "deep_copies");
    let out = common::bake_checked(&scene, &common::small(16, 64));
    let mut worst = 0.0f32;
    for (k, lm) in out.lightmaps.iter().enumerate() {
        let mut checked = 0;
        for t in lm.rgba.chunks_exact(4).filter(|t| t[3] > 0.0) {
            worst = worst.max((t[0] - 1.0).abs());
            checked += 1;
        }
        assert!(checked > 4, "copy {k}: only {checked} texels checked");
    }
    eprintln!("{COPIES} coincident copies: worst |E/pi - 1| {worst:.2e}");
    assert!(worst < 1e-4, "a copy reads {worst} off the sky's 1");
}
