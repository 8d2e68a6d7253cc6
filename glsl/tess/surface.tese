#version 460
// Tessellation evaluation stage shared by the bake and the runtime preview: evaluates the
// material's surface (flat, Phong or PN, displaced) and projects it with sp.view_projection,
// which is the bundle's orthographic window in the bake and the camera in the preview.
// Outputs the light-map UV (location 0), TEXCOORD_0 (location 1, for cut-outs) and the bundle
// depth with its rounding bound (location 2, surface.glsl `bundle_depth`), the
// interface of the plain vertex stage (glsl/surface.vert); an engine's copy would add its own varyings (the evaluated normal is
// at hand in `normal`).
#include "surface.glsl"
#include "tessellation.glsl"

// `cw`: Vulkan's default tessellation domain origin is upper-left, which reverses the
// winding the GL convention gives `ccw`; with `cw` the generated triangles keep the control
// triangle's counter-clockwise front face (tests/tessellation.rs pins it). An OpenGL port,
// or a pipeline with VK_TESSELLATION_DOMAIN_ORIGIN_LOWER_LEFT, would say `ccw` here.
layout(triangles, equal_spacing, cw) in;

layout(location = 0) in vec3 in_position[];
layout(location = 1) in vec2 in_lightmap_uv[];
layout(location = 2) in vec3 in_normal[];
layout(location = 3) in vec2 in_uv0[];

layout(location = 0) out vec2 out_lightmap_uv;
layout(location = 1) out vec2 out_uv0;
layout(location = 2) out vec2 out_bundle_depth;

void main() {
    vec3 b = gl_TessCoord;
    vec3 p[3] = vec3[3](in_position[0], in_position[1], in_position[2]);
    vec3 n[3] = vec3[3](in_normal[0], in_normal[1], in_normal[2]);
    vec2 uv0[3] = vec2[3](in_uv0[0], in_uv0[1], in_uv0[2]);
    vec3 position;
    vec3 normal;
    tess_surface(p, n, uv0, b, position, normal);
    out_uv0 = b.x * uv0[0] + b.y * uv0[1] + b.z * uv0[2];
    out_lightmap_uv = b.x * in_lightmap_uv[0] + b.y * in_lightmap_uv[1] + b.z * in_lightmap_uv[2];
    gl_Position = sp.view_projection * vec4(position, 1.0);
    bundle_depth(position, out_bundle_depth.x, out_bundle_depth.y);
}
