#version 460
// Tessellation control stage shared by the bake and the runtime preview: passes the control
// points on and sets view-independent levels from world-space edge lengths.
#include "surface.glsl"
#include "tessellation.glsl"

layout(vertices = 3) out;

layout(location = 0) in vec3 in_position[];
layout(location = 1) in vec2 in_lightmap_uv[];
layout(location = 2) in vec3 in_normal[];
layout(location = 3) in vec2 in_uv0[];

layout(location = 0) out vec3 out_position[];
layout(location = 1) out vec2 out_lightmap_uv[];
layout(location = 2) out vec3 out_normal[];
layout(location = 3) out vec2 out_uv0[];

void main() {
    out_position[gl_InvocationID] = in_position[gl_InvocationID];
    out_lightmap_uv[gl_InvocationID] = in_lightmap_uv[gl_InvocationID];
    out_normal[gl_InvocationID] = in_normal[gl_InvocationID];
    out_uv0[gl_InvocationID] = in_uv0[gl_InvocationID];
    if (gl_InvocationID == 0) {
        // Outer level k belongs to the edge opposite vertex k (where barycentric k is 0).
        float e0 = tess_edge_level(in_position[1], in_position[2]);
        float e1 = tess_edge_level(in_position[2], in_position[0]);
        float e2 = tess_edge_level(in_position[0], in_position[1]);
        gl_TessLevelOuter[0] = e0;
        gl_TessLevelOuter[1] = e1;
        gl_TessLevelOuter[2] = e2;
        gl_TessLevelInner[0] = max(e0, max(e1, e2));
    }
}
