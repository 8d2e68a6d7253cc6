// Every storage buffer of the bake, declared once (bindings in bindings.glsl). A pass only
// touches the ones it names; the host binds all of them.
#ifndef BUFFERS_GLSL
#define BUFFERS_GLSL
#include "bindings.glsl"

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
layout(std430, set = 0, binding = BINDING_TEXEL_POSITION) readonly buffer TexelPosition { vec4 texel_position[]; };
layout(std430, set = 0, binding = BINDING_TEXEL_NORMAL) readonly buffer TexelNormal { vec4 texel_normal[]; };
layout(std430, set = 0, binding = BINDING_DIRECT) buffer Direct { vec4 direct[]; };

// One light sample of the direct pass (mirrored by `bake::lights::GpuLight`).
struct Light {
    vec4 position; // xyz: world position (point-like) or shadow window centre (directional); w: range, 0 = none
    vec4 axis;     // xyz: frame w axis (emitter normal, spot axis, or direction light travels); w: kind
    vec4 frame_u;  // xyz: frame u axis; w: near distance (point-like) or window radius (directional)
    vec4 frame_v;  // xyz: frame v axis; w: cos of the outer cone angle (-1 = no cone)
    vec4 power;    // rgb: weight (see direct.comp); w: cos of the inner cone angle
    uvec4 shadow;  // x: first word of its shadow map, y: resolution, z: face mask, w: 1 = emits from both sides
};
layout(std430, set = 0, binding = BINDING_LIGHTS) readonly buffer Lights { Light lights[]; };
layout(std430, set = 0, binding = BINDING_SHADOW_MAPS) buffer ShadowMaps { uint shadow_maps[]; };

#endif
