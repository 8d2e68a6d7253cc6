#version 460
// Bundle raster, vertex stage: orthographic projection of world-space vertices along the
// bundle direction. Clip x/y are the window axes scaled to the window radius; depth is
// linear and also passed on in world units for sorting.
#include "bake.glsl"

layout(location = 0) in vec3 in_position;
layout(location = 1) in vec2 in_lightmap_uv;

layout(location = 0) out vec2 out_lightmap_uv;
layout(location = 1) noperspective out float out_depth;

void main() {
    vec3 d = in_position - pc.center_scale.xyz;
    vec2 xy = vec2(dot(d, pc.axis_u.xyz), dot(d, pc.axis_v.xyz)) * pc.center_scale.w
        + vec2(pc.axis_u.w, pc.axis_v.w);
    float z = dot(d, pc.axis_forward.xyz);
    gl_Position = vec4(xy, z * pc.axis_forward.w + 0.5, 1.0);
    out_lightmap_uv = in_lightmap_uv;
    out_depth = z;
}
