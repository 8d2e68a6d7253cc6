// Bundle fragments as the line pass (lines.comp) orders them and the gather pass
// (exchange.comp) reads them: the order along a line, and when two fragments lie on one
// surface.
#ifndef FRAGMENT_GLSL
#define FRAGMENT_GLSL
#include "buffers.glsl"

// Three words: the line pass moves and compares these (in registers for short lines, in a
// private array, which lavapipe keeps in scratch memory, for long ones), so the tolerance
// is decoded from `flags` where it is needed.
struct Fragment {
    float depth; // relative to the window's depth centre, in units of its depth range
    uint texel;
    uint flags;  // FRAGMENT_* bits, tolerance code, material << FRAGMENT_MATERIAL_SHIFT
};

Fragment unpack(uvec4 node) {
    return Fragment(uintBitsToFloat(node.x), node.y, node.z);
}

// A magnitude glsl/bundle.frag stored in the FRAGMENT_CODE_BITS at `shift` of the flags.
float decode_magnitude(Fragment f, uint shift) {
    uint code = (f.flags >> shift) & ((1u << FRAGMENT_CODE_BITS) - 1u);
    return exp2(float(code) * 0.25 - 64.0);
}

// How far `depth` may be from the surface's (glsl/bundle.frag encodes it).
float tolerance(Fragment f) {
    return decode_magnitude(f, FRAGMENT_TOLERANCE_SHIFT);
}

// How much the depth changes from one bundle pixel to the next: |d/dx| + |d/dy|.
float depth_slope(Fragment f) {
    return decode_magnitude(f, FRAGMENT_SLOPE_SHIFT);
}

bool faces_camera(Fragment f) {
    return (f.flags & FRAGMENT_FACES_CAMERA) != 0u;
}

// Total order, so that coplanar fragments sort the same every time: depth; at equal depth
// the fragment facing the camera first (see the zero-thickness pass in main); then texel
// and flags.
bool before(Fragment a, Fragment b) {
    if (a.depth != b.depth) return a.depth < b.depth;
    if (faces_camera(a) != faces_camera(b)) return faces_camera(a);
    if (a.texel != b.texel) return a.texel < b.texel;
    return a.flags < b.flags;
}

// Two fragments whose depths are within both their tolerances may lie on one plane: two
// triangles rasterized on the same plane interpolate depths that differ by a few ulps. Each
// fragment's tolerance follows the magnitudes its depth was computed from (bundle.frag), not
// the scene's extent: a fixed fraction of the depth range (2^-20 once) grew past a 1 cm gap
// under a box on a 10 km ground, which then swapped with the ground and gathered from below.
bool coincide(Fragment a, Fragment b) {
    return abs(a.depth - b.depth) <= tolerance(a) + tolerance(b);
}

// Two fragments on back-to-back surfaces: their texels' normals are opposite. (A line that
// grazes a room's concave edge also meets an away-facing and then a camera-facing fragment
// within the tolerance, but on surfaces at an angle; that pair must keep its order.) A
// surface without a light map has no texel normal; opposite facings within the tolerance
// are then taken as back to back, the common case (a thin wall, an object resting on a
// floor), as its texel normals would say.
bool back_to_back(Fragment a, Fragment b) {
    if (a.texel == NO_TEXEL || b.texel == NO_TEXEL) {
        return true;
    }
    return dot(texel_normal[a.texel].xyz, texel_normal[b.texel].xyz) < -0.9;
}

// Whether the raster may have swapped `a` and `b`, successive fragments of a line that face
// opposite ways on surfaces at an angle (two faces meeting at an edge). Rasterizers decide
// coverage from vertices snapped to 2^-pc.raster.x of a pixel but interpolate depth from the
// exact ones, so a pixel centre just outside a corner can still get a fragment of both
// faces, at depths extrapolated past the edge and so in the wrong order: inside a room's
// corner (wall and floor face to face) both then gathered the sky; past a box's corner (back
// to back) each gathered the other's light instead. Depths further apart than the
// fragments' slopes times the snap distance, plus their tolerances, are in their true order;
// closer ones may be in either, and neither fragment deposits. They are few (48 of 926,280
// in a closed furnace at 64² bundles) but fall on the sliver texels a face's edge cuts from
// a chart, which get few fragments: those read up to 14 % dark. (Opposite normals make a
// thin wall, which `back_to_back` orders.)
bool order_unsure(Fragment a, Fragment b) {
    if (faces_camera(a) == faces_camera(b)) {
        return false;
    }
    float snap = exp2(-float(pc.raster.x));
    float reach = (depth_slope(a) + depth_slope(b)) * snap + tolerance(a) + tolerance(b);
    return abs(a.depth - b.depth) <= reach && !back_to_back(a, b);
}

// `neighbour` is a copy of `receiver`'s surface along the line (a duplicated face, a decal):
// same facing, coincident, and (where both have texels) the same normal; the same angle test
// as `back_to_back`, so that a line grazing a concave edge between two faces that both look
// at the camera keeps them apart. The receiver then looks past it: whichever of the twins
// sorts behind would otherwise gather from its twin's back side, nothing (21 % of the
// energy of an albedo-0.5 furnace with one doubled wall), where it should receive what the
// front one does.
bool twins(Fragment receiver, Fragment neighbour) {
    if (faces_camera(receiver) != faces_camera(neighbour) || !coincide(receiver, neighbour)) {
        return false;
    }
    if (receiver.texel == NO_TEXEL || neighbour.texel == NO_TEXEL) {
        return true;
    }
    return dot(texel_normal[receiver.texel].xyz, texel_normal[neighbour.texel].xyz) > 0.9;
}

#endif
