// Push constants and buffers shared by the bundle raster and the exchange/resolve passes.
#ifndef BAKE_GLSL
#define BAKE_GLSL
#include "buffers.glsl"

// 128 bytes, mirrored by `bake::push::Push` on the Rust side.
layout(push_constant) uniform Push {
    vec4 center_scale;   // bundle window centre (xyz), 1 / window radius (w)
    vec4 axis_u;         // window x axis (xyz), sub-pixel jitter in clip units (w)
    vec4 axis_v;         // window y axis (xyz), sub-pixel jitter in clip units (w)
    vec4 axis_forward;   // projection direction (xyz), 1 / (2 * depth radius) (w)
    uvec4 draw;          // raster: light-map first texel, width, height, material;
                         // resolve: x = bits of this direction's importance weight
    uvec4 tile;          // tile width, height (pixels), counter slot, node capacity
    uvec4 pass_info;     // texel count, flags (PASS_ACCUMULATE), fixed-point bits, tile origin (x | y << 16)
    vec4 environment;    // constant environment radiance (rgb), estimate EMA decay (w)
} pc;

#define PASS_ACCUMULATE 1u
// Lines that leave the scene look up the environment map (else the constant radiance).
#define PASS_ENVIRONMENT_MAP 4u
// This accumulated direction belongs to the odd half (self-estimated error).
#define PASS_ODD_HALF 8u

#endif
