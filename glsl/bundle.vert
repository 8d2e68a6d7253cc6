#version 460
// Bundle raster, vertex stage of untessellated meshes: world-space vertices through the
// bundle's orthographic projection (sp.view_projection, which also carries the sub-pixel
// jitter). Depth is left to gl_FragCoord.z, which is linear under an orthographic
// projection, so tessellated and plain meshes sort on the same key.
#include "surface.glsl"

layout(location = 0) in vec3 in_position;
layout(location = 1) in vec2 in_lightmap_uv;

layout(location = 0) out vec2 out_lightmap_uv;

void main() {
    gl_Position = sp.view_projection * vec4(in_position, 1.0);
    out_lightmap_uv = in_lightmap_uv;
}
