#version 460
// Shadow raster, vertex stage: projects world-space vertices onto one face of a light
// sample's cube, or into a directional light's orthographic window. One instance per
// (light sample of the batch, cube face), all in one draw: lavapipe spent about 1 ms on
// each draw of a face, whatever its size. Faces outside the sample's mask (and all but the
// first of a directional light) are culled here.
#include "light.glsl"

layout(location = 0) in vec3 in_position;
layout(location = 1) in vec2 in_lightmap_uv;
layout(location = 3) in vec2 in_uv0;

// Offset from the light (cube) or from the window centre (directional), in the light frame.
layout(location = 0) out vec3 out_offset;
// Both UV sets, where cut-outs read their alpha.
layout(location = 1) out vec2 out_lightmap_uv;
layout(location = 2) out vec2 out_uv0;
// The light sample and the face this instance draws, for the fragment stage.
layout(location = 3) flat out uvec2 out_light_face;

void main() {
    uint index = lp.batch.x + gl_InstanceIndex / CUBE_FACES;
    uint face = gl_InstanceIndex % CUBE_FACES;
    Light light = lights[index];
    out_light_face = uvec2(index, face);
    vec3 d = to_light_frame(light, in_position - light.position.xyz);
    out_offset = d;
    out_lightmap_uv = in_lightmap_uv;
    out_uv0 = in_uv0;
    bool directional = uint(light.axis.w) == LIGHT_DIRECTIONAL;
    bool drawn = directional ? face == 0u : ((light.shadow.z >> face) & 1u) != 0u;
    if (!drawn) {
        // Past the right clip plane: every triangle of the instance is clipped away.
        gl_Position = vec4(2.0, 0.0, 0.5, 1.0);
    } else if (directional) {
        float radius = light.frame_u.w;
        gl_Position = vec4(d.xy / radius, d.z / (2.0 * radius) + 0.5, 1.0);
    } else {
        gl_Position = cube_clip(d, face, light.frame_u.w);
    }
}
