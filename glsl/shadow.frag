#version 460
// Shadow raster, fragment stage: keeps the nearest distance per map pixel. Distances are
// positive floats, whose bit patterns order like the values, so an integer atomicMin works
// on any device without float atomics. Draws of alpha-masked materials carry their
// material + 1 in lp.info.z (0: opaque geometry) and discard what is cut away.
#include "light.glsl"
#include "cutout.glsl"

layout(location = 0) in vec3 offset;
layout(location = 1) in vec2 lightmap_uv;
layout(location = 2) in vec2 uv0;
layout(location = 3) flat in uvec2 light_face; // light sample, cube face (shadow.vert)

void main() {
    if (lp.info.z != 0u && cut_away(lp.info.z - 1u, uv0, lightmap_uv)) {
        discard;
    }
    Light light = lights[light_face.x];
    uint resolution = light.shadow.y;
    float distance_from_light;
    uint face = 0u;
    if (uint(light.axis.w) == LIGHT_DIRECTIONAL) {
        distance_from_light = max(offset.z + light.frame_u.w, 0.0);
    } else {
        distance_from_light = length(offset);
        face = light_face.y;
    }
    uvec2 pixel = uvec2(gl_FragCoord.xy);
    uint index = light.shadow.x + (face * resolution + pixel.y) * resolution + pixel.x;
    atomicMin(shadow_maps[index], floatBitsToUint(distance_from_light));
}
