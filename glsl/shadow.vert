#version 460
// Shadow raster, vertex stage: projects world-space vertices onto one face of a light
// sample's cube, or into a directional light's orthographic window.
#include "light.glsl"

layout(location = 0) in vec3 in_position;
layout(location = 1) in vec2 in_lightmap_uv;
layout(location = 3) in vec2 in_uv0;

// Offset from the light (cube) or from the window centre (directional), in the light frame.
layout(location = 0) out vec3 out_offset;
// Both UV sets, where cut-outs read their alpha.
layout(location = 1) out vec2 out_lightmap_uv;
layout(location = 2) out vec2 out_uv0;

void main() {
    Light light = lights[lp.info.x];
    vec3 d = to_light_frame(light, in_position - light.position.xyz);
    out_offset = d;
    out_lightmap_uv = in_lightmap_uv;
    out_uv0 = in_uv0;
    if (uint(light.axis.w) == LIGHT_DIRECTIONAL) {
        float radius = light.frame_u.w;
        gl_Position = vec4(d.xy / radius, d.z / (2.0 * radius) + 0.5, 1.0);
    } else {
        gl_Position = cube_clip(d, lp.batch.w, light.frame_u.w);
    }
}
