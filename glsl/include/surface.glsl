// Push constants of every raster pass that draws the scene's surfaces as the runtime sees
// them: the bundle raster (plain or tessellated) and the preview renderer. The shared
// tessellation stages (glsl/tess/) read only the first 96 bytes, so one SPIR-V serves a
// bundle's orthographic projection and a camera's perspective alike; bytes 96..127 belong
// to the fragment stage of the pass. 128 bytes, mirrored by `bake::push::SurfacePush`.
#ifndef SURFACE_GLSL
#define SURFACE_GLSL
#include "buffers.glsl"

layout(push_constant) uniform SurfacePush {
    mat4 view_projection; // world -> clip
    vec4 tessellation;    // mode (TESS_*), edge-length target (world units; <= 0: use level), fixed level, level cap
    vec4 displacement;    // height scale, height bias, height-map index (-1: none), Phong shape factor
    uvec4 draw;           // light-map first texel, width, height, material
    uvec4 target;         // bundle: tile width, tile origin (x | y << 16), counter slot, node capacity
                          // render: image width, height, pass (0 depth, 1 shade), light-map texel offset
} sp;

// Bundle depth of world point p for the vertex stages: sp.view_projection's z row without
// its + 0.5, i.e. depth relative to the window's depth centre in units of the depth range.
// gl_FragCoord.z carries the same depth offset by 0.5, which pins its precision to 2^-24 of
// the range everywhere (4 mm of a 70 km range, a 1 cm gap is 2 steps); relative to the
// centre, f32 keeps the precision of the coordinates themselves. (The row's own rounding of
// the centre is the same constant for every fragment of the window, so it cannot reorder
// them.) `error` bounds the rounding of this sum in units of the f32 epsilon: the sum of
// its terms' magnitudes. The preview's camera gets meaningless values it does not read.
void bundle_depth(vec3 p, out float depth, out float error) {
    mat4 m = sp.view_projection;
    vec3 terms = vec3(m[0][2], m[1][2], m[2][2]) * p;
    float offset = m[3][2] - 0.5;
    depth = terms.x + terms.y + terms.z + offset;
    error = abs(terms.x) + abs(terms.y) + abs(terms.z) + abs(offset);
}

#endif
