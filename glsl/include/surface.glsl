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

#endif
