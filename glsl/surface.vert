#version 460
// Vertex stage of untessellated draws, shared by the bundle raster and the preview renderer:
// world-space vertices through sp.view_projection (the bundle's orthographic window with its
// sub-pixel jitter, or a camera). Bundle depth goes out as its own varying (location 2,
// surface.glsl `bundle_depth`), linear under an orthographic projection; the tessellation
// stage writes the same, so tessellated and plain meshes sort on the same key.
#include "surface.glsl"

layout(location = 0) in vec3 in_position;
layout(location = 1) in vec2 in_lightmap_uv;
layout(location = 3) in vec2 in_uv0;

layout(location = 0) out vec2 out_lightmap_uv;
// TEXCOORD_0, where cut-outs read their alpha (glsl/include/cutout.glsl).
layout(location = 1) out vec2 out_uv0;
// Bundle depth and its rounding bound (surface.glsl `bundle_depth`), read by bundle.frag.
layout(location = 2) out vec2 out_bundle_depth;

void main() {
    gl_Position = sp.view_projection * vec4(in_position, 1.0);
    out_lightmap_uv = in_lightmap_uv;
    out_uv0 = in_uv0;
    bundle_depth(in_position, out_bundle_depth.x, out_bundle_depth.y);
}
