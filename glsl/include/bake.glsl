// Push constants and buffers shared by the bundle raster and the exchange/resolve passes.
#ifndef BAKE_GLSL
#define BAKE_GLSL
#include "bindings.glsl"

// 128 bytes, mirrored by `bake::passes::Push` on the Rust side.
layout(push_constant) uniform Push {
    vec4 center_scale;   // bundle window centre (xyz), 1 / window radius (w)
    vec4 axis_u;         // window x axis (xyz), sub-pixel jitter in clip units (w)
    vec4 axis_v;         // window y axis (xyz), sub-pixel jitter in clip units (w)
    vec4 axis_forward;   // projection direction (xyz), 1 / (2 * depth radius) (w)
    uvec4 draw;          // light-map first texel, width, height, material
    uvec4 tile;          // tile width, height (pixels), counter slot, node capacity
    uvec4 pass_info;     // texel count, flags (PASS_ACCUMULATE), fixed-point bits, tile origin (x | y << 16)
    vec4 environment;    // constant environment radiance (rgb), estimate EMA decay (w)
} pc;

#define PASS_ACCUMULATE 1u

layout(std430, set = 0, binding = BINDING_HEADS) buffer Heads { uint heads[]; };
layout(std430, set = 0, binding = BINDING_NODES) buffer Nodes { uvec4 nodes[]; };
layout(std430, set = 0, binding = BINDING_COUNTERS) buffer Counters { uint counters[]; };
layout(std430, set = 0, binding = BINDING_MATERIALS) readonly buffer Materials { vec4 materials[]; };
layout(std430, set = 0, binding = BINDING_ESTIMATE) buffer Estimate { vec4 estimate[]; };
layout(std430, set = 0, binding = BINDING_DIRECTION_LO) buffer DirectionLo { uint direction_lo[]; };
layout(std430, set = 0, binding = BINDING_DIRECTION_HI) buffer DirectionHi { uint direction_hi[]; };
layout(std430, set = 0, binding = BINDING_ACCUM_SUM) buffer AccumSum { vec4 accum_sum[]; };
layout(std430, set = 0, binding = BINDING_ACCUM_COMPENSATION) buffer AccumComp { vec4 accum_comp[]; };
layout(std430, set = 0, binding = BINDING_STATUS) buffer Status { uint status[]; };

#endif
