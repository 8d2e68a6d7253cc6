// Push constants of the exchange and resolve passes, and the buffers they share.
#ifndef BAKE_GLSL
#define BAKE_GLSL
#include "buffers.glsl"

// 80 bytes, mirrored by `bake::push::Push` on the Rust side. (The raster passes push
// `SurfacePush` instead, glsl/include/surface.glsl.)
layout(push_constant) uniform Push {
    vec4 forward;        // bundle direction (xyz), importance weight of this direction (w)
    uvec4 tile;          // tile width, height (pixels), counter slot, node capacity
    uvec4 pass_info;     // texel count, flags (PASS_* in bindings.glsl), fixed-point bits, max workgroups along x
    vec4 environment;    // constant environment radiance (rgb), estimate EMA decay (w)
    uvec4 raster;        // the rasterizer's sub-pixel precision bits (x); y, z, w unused
} pc;

#endif
