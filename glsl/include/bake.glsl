// Push constants of the exchange and resolve passes, and the buffers they share.
#ifndef BAKE_GLSL
#define BAKE_GLSL
#include "buffers.glsl"

// 64 bytes, mirrored by `bake::push::Push` on the Rust side. (The raster passes push
// `SurfacePush` instead, glsl/include/surface.glsl.)
layout(push_constant) uniform Push {
    vec4 forward;        // bundle direction (xyz), importance weight of this direction (w)
    uvec4 tile;          // tile width, height (pixels), counter slot, node capacity
    uvec4 pass_info;     // texel count, flags (PASS_*), fixed-point bits, unused
    vec4 environment;    // constant environment radiance (rgb), estimate EMA decay (w)
} pc;

#define PASS_ACCUMULATE 1u
// Lines that leave the scene look up the environment map (else the constant radiance).
#define PASS_ENVIRONMENT_MAP 4u
// This accumulated direction belongs to the odd half (self-estimated error).
#define PASS_ODD_HALF 8u

#endif
