#version 460
// Vertex stage of tessellated draws: hands world-space control points to the control stage.
#include "surface.glsl"

layout(location = 0) in vec3 in_position;
layout(location = 1) in vec2 in_lightmap_uv;
layout(location = 2) in vec3 in_normal;
layout(location = 3) in vec2 in_uv0;

layout(location = 0) out vec3 out_position;
layout(location = 1) out vec2 out_lightmap_uv;
layout(location = 2) out vec3 out_normal;
layout(location = 3) out vec2 out_uv0;

void main() {
    out_position = in_position;
    out_lightmap_uv = in_lightmap_uv;
    out_normal = in_normal;
    out_uv0 = in_uv0;
}
