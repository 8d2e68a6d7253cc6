//! Every bundled scene read back from its file: winding, charts, texel density.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use glam::Vec3;

use super::*;
use crate::scene::builder::SceneBuilder;

/// One mesh node read back from a file.
struct ReadMesh {
    node: String,
    lightmap: String,
    res: u32,
    positions: Vec<Vec3>,
    normals: Vec<Vec3>,
    uv1: Vec<[f32; 2]>,
    indices: Vec<u32>,
}

fn read_back(path: &Path) -> (gltf::Document, Vec<ReadMesh>) {
    let (doc, buffers, _) = gltf::import(path).unwrap();
    let mut out = Vec::new();
    for node in doc.nodes() {
        let Some(mesh) = node.mesh() else { continue };
        let extras: serde_json::Value =
            serde_json::from_str(node.extras().as_ref().expect("node extras").get()).unwrap();
        let bb = &extras["bundlebake"];
        for prim in mesh.primitives() {
            assert_eq!(prim.mode(), gltf::mesh::Mode::Triangles);
            let r = prim.reader(|b| Some(&buffers[b.index()]));
            out.push(ReadMesh {
                node: node.name().unwrap().to_owned(),
                lightmap: bb["lightmap"].as_str().unwrap().to_owned(),
                res: bb["lightmap_res"].as_u64().unwrap() as u32,
                positions: r.read_positions().unwrap().map(Vec3::from).collect(),
                normals: r.read_normals().unwrap().map(Vec3::from).collect(),
                uv1: r
                    .read_tex_coords(1)
                    .expect("TEXCOORD_1")
                    .into_f32()
                    .collect(),
                indices: r.read_indices().unwrap().into_u32().collect(),
            });
            assert!(r.read_tex_coords(0).is_some());
        }
    }
    (doc, out)
}

fn check_winding(meshes: &[ReadMesh]) {
    for m in meshes {
        for t in m.indices.chunks(3) {
            let p = [t[0], t[1], t[2]].map(|i| m.positions[i as usize]);
            let w = (p[1] - p[0]).cross(p[2] - p[0]);
            assert!(w.length() > 0.0, "{}: degenerate triangle", m.node);
            for &i in t {
                let n = m.normals[i as usize];
                assert!((n.length() - 1.0).abs() < 1e-5);
                assert!(
                    w.normalize().dot(n) > 0.999,
                    "{}: normal {n} disagrees with winding {w}",
                    m.node
                );
            }
        }
    }
}

/// Rasterizes texel centres per chart (charts = triangles connected through shared uvs) for
/// each atlas: no texel in two charts, at least `GUTTER_TEXELS` free texels between charts,
/// uvs inside [0, 1]. Returns the number of charts per atlas.
fn check_charts(meshes: &[ReadMesh]) -> BTreeMap<String, usize> {
    let mut atlases: BTreeMap<&str, Vec<&ReadMesh>> = BTreeMap::new();
    for m in meshes {
        atlases.entry(&m.lightmap).or_default().push(m);
    }
    let mut counts = BTreeMap::new();
    for (name, ms) in atlases {
        let res = ms[0].res;
        assert!(ms.iter().all(|m| m.res == res), "{name}: mixed resolutions");
        // Union-find over triangles sharing a uv vertex.
        let mut tris: Vec<[[f32; 2]; 3]> = Vec::new();
        for m in &ms {
            for t in m.indices.chunks(3) {
                tris.push([t[0], t[1], t[2]].map(|i| m.uv1[i as usize]));
            }
        }
        let mut parent: Vec<usize> = (0..tris.len()).collect();
        fn find(p: &mut [usize], mut i: usize) -> usize {
            while p[i] != i {
                p[i] = p[p[i]];
                i = p[i];
            }
            i
        }
        let mut first: HashMap<(u32, u32), usize> = HashMap::new();
        for (i, t) in tris.iter().enumerate() {
            for uv in t {
                assert!((0.0..=1.0).contains(&uv[0]) && (0.0..=1.0).contains(&uv[1]));
                let key = (uv[0].to_bits(), uv[1].to_bits());
                let j = *first.entry(key).or_insert(i);
                let (a, b) = (find(&mut parent, i), find(&mut parent, j));
                parent[a] = b;
            }
        }
        let n = res as usize;
        let mut owner = vec![usize::MAX; n * n];
        let mut charts = std::collections::BTreeSet::new();
        for (i, t) in tris.iter().enumerate() {
            let chart = find(&mut parent, i);
            charts.insert(chart);
            let p = t.map(|uv| [f64::from(uv[0]) * n as f64, f64::from(uv[1]) * n as f64]);
            let area = (p[1][0] - p[0][0]) * (p[2][1] - p[0][1])
                - (p[2][0] - p[0][0]) * (p[1][1] - p[0][1]);
            assert!(area.abs() > 1e-9, "{name}: degenerate uv triangle");
            let edge = |a: [f64; 2], b: [f64; 2], c: [f64; 2]| {
                ((b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1])) / area
            };
            let lo = |k: usize| p.iter().map(|q| q[k]).fold(f64::INFINITY, f64::min);
            let hi = |k: usize| p.iter().map(|q| q[k]).fold(f64::NEG_INFINITY, f64::max);
            for y in lo(1).floor() as usize..(hi(1).ceil() as usize).min(n) {
                for x in lo(0).floor() as usize..(hi(0).ceil() as usize).min(n) {
                    let c = [x as f64 + 0.5, y as f64 + 0.5];
                    let inside = edge(p[1], p[2], c) >= -1e-9
                        && edge(p[2], p[0], c) >= -1e-9
                        && edge(p[0], p[1], c) >= -1e-9;
                    if inside {
                        let o = &mut owner[y * n + x];
                        assert!(
                            *o == usize::MAX || *o == chart,
                            "{name}: texel ({x}, {y}) in two charts"
                        );
                        *o = chart;
                    }
                }
            }
        }
        let g = GUTTER_TEXELS as i64;
        for y in 0..n as i64 {
            for x in 0..n as i64 {
                let o = owner[y as usize * n + x as usize];
                if o == usize::MAX {
                    continue;
                }
                assert!(x >= g && y >= g && x < n as i64 - g && y < n as i64 - g);
                for dy in -g..=g {
                    for dx in -g..=g {
                        let (xx, yy) = (x + dx, y + dy);
                        if xx < 0 || yy < 0 || xx >= n as i64 || yy >= n as i64 {
                            continue;
                        }
                        let o2 = owner[yy as usize * n + xx as usize];
                        assert!(
                            o2 == usize::MAX || o2 == o,
                            "{name}: charts closer than {g} texels at ({x}, {y})"
                        );
                    }
                }
            }
        }
        counts.insert(name.to_owned(), charts.len());
    }
    counts
}

/// Light-map texels per metre² is (nearly) the same for every triangle of an atlas.
fn check_uniform_density(meshes: &[ReadMesh]) {
    let mut density = Vec::new();
    for m in meshes {
        for t in m.indices.chunks(3) {
            let p = [t[0], t[1], t[2]].map(|i| m.positions[i as usize]);
            let uv = [t[0], t[1], t[2]].map(|i| m.uv1[i as usize]);
            let world = 0.5 * (p[1] - p[0]).cross(p[2] - p[0]).length();
            let tex = 0.5
                * ((uv[1][0] - uv[0][0]) * (uv[2][1] - uv[0][1])
                    - (uv[2][0] - uv[0][0]) * (uv[1][1] - uv[0][1]))
                    .abs()
                * (m.res * m.res) as f32;
            density.push(tex / world);
        }
    }
    let max = density.iter().copied().fold(0.0, f32::max);
    let min = density.iter().copied().fold(f32::INFINITY, f32::min);
    assert!(max / min < 1.2, "texel density varies {min}..{max}");
}

fn write_both(tag: &str, scene: &SceneBuilder) -> Vec<(gltf::Document, Vec<ReadMesh>)> {
    let dir = tempfile::tempdir().unwrap();
    let gltf_path = dir.path().join(format!("{tag}.gltf"));
    let glb_path = dir.path().join(format!("{tag}.glb"));
    scene.write_gltf(&gltf_path).unwrap();
    scene.write_glb(&glb_path).unwrap();
    vec![read_back(&gltf_path), read_back(&glb_path)]
}

#[test]
fn cornell_box_reads_back() {
    for (doc, meshes) in write_both("cornell", &cornell_box()) {
        assert_eq!(doc.nodes().count(), 9);
        assert_eq!(meshes.len(), 8);
        assert!(doc.cameras().count() == 1);
        check_winding(&meshes);
        assert_eq!(check_charts(&meshes)["cornell"], 16); // 6 room quads + 2 x 5 block quads
        check_uniform_density(&meshes);
        let by_name: HashMap<&str, &ReadMesh> =
            meshes.iter().map(|m| (m.node.as_str(), m)).collect();
        for (name, dir) in [
            ("floor", Vec3::Y),
            ("ceiling", -Vec3::Y),
            ("light", -Vec3::Y),
            ("back_wall", -Vec3::Z),
            ("left_wall", -Vec3::X),
            ("right_wall", Vec3::X),
        ] {
            for n in &by_name[name].normals {
                assert!(n.dot(dir) > 0.99, "{name}: normal {n}");
            }
        }
        // Block normals point away from the block (sides horizontal, top up).
        for name in ["short_block", "tall_block"] {
            let m = by_name[name];
            let centre = m.positions.iter().sum::<Vec3>() / m.positions.len() as f32;
            for (p, n) in m.positions.iter().zip(&m.normals) {
                assert!((*p - centre).dot(*n) > 0.0, "{name}: inward normal");
            }
        }
        let light = doc.materials().find(|m| m.name() == Some("light")).unwrap();
        let strength = light.emissive_strength().unwrap();
        let e = light.emissive_factor().map(|c| c * strength);
        for (a, b) in e.iter().zip(CORNELL_LIGHT_RADIANCE) {
            assert!((a - b).abs() < 1e-5);
        }
        let cam = doc.nodes().find(|n| n.camera().is_some()).unwrap();
        let (t, r, _) = cam.transform().decomposed();
        let fwd = glam::Quat::from_array(r) * -Vec3::Z;
        assert!((fwd - Vec3::Z).length() < 1e-5);
        assert!((Vec3::from(t) - Vec3::new(0.278, 0.274, -0.8)).length() < 1e-6);
    }
}

#[test]
fn open_sky_reads_back() {
    for (doc, meshes) in write_both("open_sky", &open_sky(32)) {
        assert_eq!(doc.nodes().count(), 1);
        check_winding(&meshes);
        assert_eq!(check_charts(&meshes)["open_sky"], 1);
        assert!(meshes[0].normals.iter().all(|n| *n == Vec3::Y));
        let extras: serde_json::Value =
            serde_json::from_str(doc.as_json().extras.as_ref().unwrap().get()).unwrap();
        assert_eq!(
            extras["bundlebake"]["environment"],
            serde_json::json!([1.0, 1.0, 1.0])
        );
    }
}

#[test]
fn furnace_reads_back() {
    for (doc, meshes) in write_both("furnace", &furnace(0.5, 1.0, 64)) {
        assert_eq!(doc.nodes().count(), 1);
        let extras: serde_json::Value =
            serde_json::from_str(doc.as_json().extras.as_ref().unwrap().get()).unwrap();
        assert!(
            extras["bundlebake"].get("environment").is_none(),
            "furnace environment is black"
        );
        assert_eq!(extras["bundlebake"]["expected"], 2.0, "E/π = 1 / (1 - 0.5)");
        check_winding(&meshes);
        assert_eq!(check_charts(&meshes)["furnace"], 6);
        check_uniform_density(&meshes);
        for (p, n) in meshes[0].positions.iter().zip(&meshes[0].normals) {
            assert!(p.dot(*n) < 0.0, "furnace normals must point inwards");
            assert!((p.abs().max_element() - 0.5).abs() < 1e-6);
        }
    }
}

#[test]
fn occluder_reads_back() {
    for (doc, meshes) in write_both("occluder", &occluder(64)) {
        assert_eq!(doc.nodes().count(), 2);
        check_winding(&meshes);
        assert_eq!(check_charts(&meshes)["occluder"], 2);
        let occ = meshes.iter().find(|m| m.node == "occluder").unwrap();
        assert!(occ
            .positions
            .iter()
            .all(|p| p.y == OCCLUDER_HEIGHT && p.x.abs() == 0.5 * OCCLUDER_SIDE));
    }
}

#[test]
fn occluder_form_factor_matches_integration() {
    // Under the centre: 4 f(1, 1) = (4/π) (1/√2) atan(1/√2).
    let centre = 4.0 / std::f64::consts::PI / 2f64.sqrt() * (0.5f64.sqrt()).atan();
    assert!((occluder_form_factor(0.0, 0.0) - centre).abs() < 1e-12);
    assert!((centre - 0.5541).abs() < 1e-4);
    // Midpoint integration of cos·cos/(π r²) = h²/(π r⁴) over the square.
    let h = f64::from(OCCLUDER_HEIGHT);
    for (px, pz) in [(0.0, 0.0), (0.3, -0.2), (1.2, 0.7), (-1.9, 1.9)] {
        let n = 400;
        let d = f64::from(OCCLUDER_SIDE) / n as f64;
        let mut sum = 0.0;
        for i in 0..n {
            for j in 0..n {
                let x = -0.5 + (i as f64 + 0.5) * d - px;
                let z = -0.5 + (j as f64 + 0.5) * d - pz;
                let r2 = x * x + z * z + h * h;
                sum += h * h / (std::f64::consts::PI * r2 * r2) * d * d;
            }
        }
        let f = occluder_form_factor(px, pz);
        assert!((f - sum).abs() < 1e-5, "({px}, {pz}): {f} vs {sum}");
    }
}

#[test]
fn write_bundled_writes_six_files() {
    let dir = tempfile::tempdir().unwrap();
    let paths = write_bundled(&dir.path().join("scenes")).unwrap();
    assert_eq!(paths.len(), 6);
    for p in &paths {
        let (doc, meshes) = read_back(p);
        assert!(doc.nodes().count() >= 1);
        check_winding(&meshes);
    }
    assert!(paths[2].ends_with("furnace.gltf"));
}
