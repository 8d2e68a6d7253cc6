// Push constants and shadow-map geometry shared by the shadow raster and the direct pass.
//
// A point-like light sample (a point on an emitter, a point or spot light) keeps a cube of
// up to six faces in its own frame (u, v, w = axis); a directional light one orthographic
// window along the direction it travels. Every map pixel holds the smallest distance
// (radial from the light, or depth along the window) of any surface rasterized into it.
#ifndef LIGHT_GLSL
#define LIGHT_GLSL
#include "buffers.glsl"

layout(push_constant) uniform LightPush {
    uvec4 batch; // first light of the batch, lights in it, texel count, -
    uvec4 info;  // -, flags, cut-out material + 1 (shadow raster; 0: opaque), -
    vec4 bias;   // constant bias in map pixels, slope bias in map pixels, offset towards the light in texels, -
} lp;

// Face f of a light's cube: its forward, right and up axes in the light's frame
// (components along u, v, w). The raster and the lookup both use exactly this table.
void cube_face(uint f, out vec3 forward, out vec3 right, out vec3 up) {
    if (f == 0u) { forward = vec3(0, 0, 1); right = vec3(1, 0, 0); up = vec3(0, 1, 0); }
    else if (f == 1u) { forward = vec3(1, 0, 0); right = vec3(0, 0, -1); up = vec3(0, 1, 0); }
    else if (f == 2u) { forward = vec3(-1, 0, 0); right = vec3(0, 0, 1); up = vec3(0, 1, 0); }
    else if (f == 3u) { forward = vec3(0, 1, 0); right = vec3(1, 0, 0); up = vec3(0, 0, -1); }
    else if (f == 4u) { forward = vec3(0, -1, 0); right = vec3(1, 0, 0); up = vec3(0, 0, 1); }
    else { forward = vec3(0, 0, -1); right = vec3(-1, 0, 0); up = vec3(0, 1, 0); }
}

// The face a direction (in the light's frame) falls on: its largest component.
uint cube_face_of(vec3 d) {
    vec3 a = abs(d);
    if (a.z >= a.x && a.z >= a.y) return d.z >= 0.0 ? 0u : 5u;
    if (a.x >= a.y) return d.x >= 0.0 ? 1u : 2u;
    return d.y >= 0.0 ? 3u : 4u;
}

vec3 to_light_frame(Light light, vec3 d) {
    return vec3(dot(d, light.frame_u.xyz), dot(d, light.frame_v.xyz), dot(d, light.axis.xyz));
}

// Clip-space position of a frame-space offset on cube face `f`: x, y over a 90 degree
// frustum, z = distance past the near plane (so only the near plane clips), w = depth.
vec4 cube_clip(vec3 d, uint f, float near) {
    vec3 forward, right, up;
    cube_face(f, forward, right, up);
    float z = dot(d, forward);
    return vec4(dot(d, right), dot(d, up), z - near, z);
}

// Map pixel of a clip position (after the divide), as the rasterizer assigns it.
uvec2 map_pixel(vec2 ndc, uint resolution) {
    vec2 p = (ndc * 0.5 + 0.5) * float(resolution);
    return uvec2(clamp(p, vec2(0.0), vec2(float(resolution) - 1.0)));
}

// Centre of a map pixel in clip coordinates (after the divide): where the rasterizer
// sampled the distance that pixel stores.
vec2 pixel_center_ndc(uvec2 pixel, uint resolution) {
    return (vec2(pixel) + 0.5) / float(resolution) * 2.0 - 1.0;
}

// Direction (in the light's frame, not normalized) through clip point `ndc` of cube face `f`.
vec3 cube_direction(vec2 ndc, uint f) {
    vec3 forward, right, up;
    cube_face(f, forward, right, up);
    return forward + right * ndc.x + up * ndc.y;
}

#endif
