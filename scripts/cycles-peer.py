# The peer measurement: Blender Cycles bakes the same light maps as bundlebake (same glTF,
# same TEXCOORD_1 atlas, same texel convention E/pi), and each bake is compared with the CPU
# reference that `bundlebake sweep` caches, over the texels that reference covers.
#
#   blender -b -noaudio --factory-startup -P scripts/cycles-peer.py -- \
#       SCENE.gltf REFERENCE_DIR OUT_DIR SAMPLES[,SAMPLES...] [THREADS] [SUPERSAMPLING]
#
# REFERENCE_DIR is a sweep output directory (reference.json and its EXRs). Prints one line per
# bake: "cycles <map> samples N seconds S rel_rmse R" (R relative RMSE: RMS of the texel
# differences over the reference's mean, the sweep's own measure), and writes the bakes as
# OUT_DIR/<map>-<N>.exr.
#
# What makes Cycles bake what bundlebake bakes:
# - Materials are rebuilt from the glTF itself as a Diffuse BSDF of baseColorFactor plus an
#   Emission of emissiveFactor x KHR_materials_emissive_strength that emits from the front
#   face only (single-sided glTF emitters emit forward; Cycles' emission is two-sided). No
#   specular lobe (the importer's Principled BSDF has one).
# - A DIFFUSE bake with the direct and indirect passes and without the colour pass is the light
#   arriving at the surface as E/pi, which is what bundlebake's maps hold (emitters' own texels
#   included: the light they receive, not what they emit).
# - A light-map texel holds the mean over its footprint (so do the reference and bundlebake),
#   where Cycles bakes one point per pixel, the pixel's centre, and nothing where that centre
#   misses the chart. So Cycles bakes SUPERSAMPLING (default 4) times finer and each texel
#   takes the mean of the sub-pixels it baked: SAMPLES x SUPERSAMPLING² paths a texel. At the
#   light map's own resolution the point samples alone stay 9.7 % from the footprint means on
#   the Cornell box, at any sample count, and chart-border texels read 0.
# - Black world, 64 diffuse bounces, no glossy/transmission bounces, no caustics, no
#   denoising, no adaptive sampling, no light-tree clamping; the threads are fixed.
# Baking all objects into one image needs every object's active UV map to be TEXCOORD_1,
# which the glTF importer names "UVMap.001".

import json
import math
import os
import sys
import time

import bpy
import numpy

# Debian 12's Blender 3.4 glTF importer still uses `numpy.bool`, which NumPy 1.24 removed.
if not hasattr(numpy, "bool") or numpy.bool is not bool:
    numpy.bool = bool


def args():
    argv = sys.argv[sys.argv.index("--") + 1 :]
    scene, reference_dir, out_dir, samples = argv[:4]
    threads = int(argv[4]) if len(argv) > 4 else 2
    supersampling = int(argv[5]) if len(argv) > 5 else 4
    counts = [int(s) for s in samples.split(",")]
    return scene, reference_dir, out_dir, counts, threads, supersampling


def gltf_materials(path):
    """name -> (base colour RGB, emitted radiance RGB) from the glTF file itself."""
    with open(path) as f:
        doc = json.load(f)
    out = {}
    for m in doc.get("materials", []):
        pbr = m.get("pbrMetallicRoughness", {})
        base = pbr.get("baseColorFactor", [1, 1, 1, 1])[:3]
        strength = (
            m.get("extensions", {})
            .get("KHR_materials_emissive_strength", {})
            .get("emissiveStrength", 1.0)
        )
        emission = [c * strength for c in m.get("emissiveFactor", [0, 0, 0])]
        out[m.get("name", "")] = (base, emission)
    return out


def lightmap_names(path):
    """node name -> light-map name (extras.bundlebake.lightmap, else the node's own name)."""
    with open(path) as f:
        doc = json.load(f)
    names = {}
    for n in doc.get("nodes", []):
        if "mesh" not in n:
            continue
        extras = n.get("extras", {}).get("bundlebake", {})
        names[n.get("name", "")] = extras.get("lightmap", n.get("name", ""))
    return names


def rebuild_material(material, base, emission):
    material.use_nodes = True
    tree = material.node_tree
    tree.nodes.clear()
    output = tree.nodes.new("ShaderNodeOutputMaterial")
    diffuse = tree.nodes.new("ShaderNodeBsdfDiffuse")
    diffuse.inputs["Color"].default_value = (*base, 1.0)
    shader = diffuse
    if any(c > 0 for c in emission):
        peak = max(emission)
        emit = tree.nodes.new("ShaderNodeEmission")
        emit.inputs["Color"].default_value = (*[c / peak for c in emission], 1.0)
        # Front faces only: strength x (1 - backfacing).
        geometry = tree.nodes.new("ShaderNodeNewGeometry")
        front = tree.nodes.new("ShaderNodeMath")
        front.operation = "SUBTRACT"
        front.inputs[0].default_value = 1.0
        tree.links.new(geometry.outputs["Backfacing"], front.inputs[1])
        strength = tree.nodes.new("ShaderNodeMath")
        strength.operation = "MULTIPLY"
        strength.inputs[1].default_value = peak
        tree.links.new(front.outputs[0], strength.inputs[0])
        tree.links.new(strength.outputs[0], emit.inputs["Strength"])
        add = tree.nodes.new("ShaderNodeAddShader")
        tree.links.new(diffuse.outputs[0], add.inputs[0])
        tree.links.new(emit.outputs[0], add.inputs[1])
        shader = add
    tree.links.new(shader.outputs[0], output.inputs["Surface"])
    return tree


def pixels_of(image):
    """RGBA as an array [row][column][channel], rows as Blender keeps them (bottom first)."""
    width, height = image.size
    return numpy.array(image.pixels[:], dtype=numpy.float64).reshape(height, width, 4)


def read_rgba(path):
    image = bpy.data.images.load(path, check_existing=False)
    image.colorspace_settings.name = "Non-Color"
    pixels = pixels_of(image)
    bpy.data.images.remove(image)
    return pixels


def texel_means(fine, k):
    """Each texel of a k-times finer bake: the mean of the sub-pixels it baked (alpha 1)."""
    height, width = fine.shape[0] // k, fine.shape[1] // k
    blocks = fine.reshape(height, k, width, k, 4)
    baked = blocks[..., 3:4]
    weight = baked.sum(axis=(1, 3))
    total = (blocks[..., :3] * baked).sum(axis=(1, 3))
    rgb = numpy.where(weight > 0, total / numpy.maximum(weight, 1), 0.0)
    return numpy.concatenate([rgb, (weight > 0).astype(numpy.float64)], axis=2)


def relative_rmse(baked, reference):
    """Over the texels the reference covers (its alpha), the sweep's measure."""
    covered = reference[..., 3] > 0
    difference = baked[covered][:, :3] - reference[covered][:, :3]
    return math.sqrt((difference**2).mean()) / reference[covered][:, :3].mean()


def main():
    scene_path, reference_dir, out_dir, sample_counts, threads, k = args()
    os.makedirs(out_dir, exist_ok=True)
    with open(os.path.join(reference_dir, "reference.json")) as f:
        reference = json.load(f)
    materials = gltf_materials(scene_path)
    maps_of_nodes = lightmap_names(scene_path)

    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=scene_path)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.render.threads_mode = "FIXED"
    scene.render.threads = threads
    scene.cycles.use_denoising = False
    scene.cycles.use_adaptive_sampling = False
    scene.cycles.max_bounces = 64
    scene.cycles.diffuse_bounces = 64
    scene.cycles.glossy_bounces = 0
    scene.cycles.transmission_bounces = 0
    scene.cycles.transparent_max_bounces = 0
    scene.cycles.caustics_reflective = False
    scene.cycles.caustics_refractive = False
    scene.cycles.sample_clamp_direct = 0.0
    scene.cycles.sample_clamp_indirect = 0.0
    world = bpy.data.worlds.new("black")
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.0
    scene.world = world

    images = {}
    for lm in reference["lightmaps"]:
        # Alpha: a pixel the bake wrote reads 1, the cleared rest 0.
        image = bpy.data.images.new(
            lm["name"], k * lm["width"], k * lm["height"], float_buffer=True, alpha=True
        )
        image.colorspace_settings.name = "Non-Color"
        images[lm["name"]] = image

    meshes = [o for o in scene.objects if o.type == "MESH"]
    for obj in meshes:
        # The importer names its objects after the glTF nodes.
        map_name = maps_of_nodes.get(obj.name) or maps_of_nodes.get(obj.name.split(".")[0])
        image = images[map_name]
        layers = obj.data.uv_layers
        if len(layers) < 2:
            raise SystemExit(f"{obj.name}: no TEXCOORD_1")
        layers.active = layers[1]
        for slot in obj.material_slots:
            name = slot.material.name
            base, emission = materials.get(name, materials.get(name.split(".")[0]))
            tree = rebuild_material(slot.material, base, emission)
            node = tree.nodes.new("ShaderNodeTexImage")
            node.image = image
            tree.nodes.active = node

    bpy.ops.object.select_all(action="DESELECT")
    for obj in meshes:
        obj.select_set(True)
    bpy.context.view_layer.objects.active = meshes[0]

    for samples in sample_counts:
        scene.cycles.samples = samples
        start = time.perf_counter()
        bpy.ops.object.bake(
            type="DIFFUSE",
            pass_filter={"DIRECT", "INDIRECT"},
            margin=0,
            use_clear=True,
        )
        seconds = time.perf_counter() - start
        for lm in reference["lightmaps"]:
            means = texel_means(pixels_of(images[lm["name"]]), k)
            out = bpy.data.images.new(
                f"{lm['name']}-{samples}", lm["width"], lm["height"], float_buffer=True
            )
            out.colorspace_settings.name = "Non-Color"
            out.pixels[:] = means.ravel()
            out.filepath_raw = os.path.join(out_dir, f"{lm['name']}-{samples}.exr")
            out.file_format = "OPEN_EXR"
            out.save()
            ref = read_rgba(os.path.join(reference_dir, lm["mean"]))
            error = relative_rmse(means, ref)
            missed = int(((ref[..., 3] > 0) & (means[..., 3] == 0)).sum())
            print(
                f"cycles {lm['name']} samples {samples} paths_per_texel {samples * k * k} "
                f"seconds {seconds:.2f} rel_rmse {error:.5f} texels_missed {missed}",
                flush=True,
            )


main()
