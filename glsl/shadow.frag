#version 460
// Shadow raster, fragment stage: keeps the nearest distance per map pixel. Distances are
// positive floats, whose bit patterns order like the values, so an integer atomicMin works
// on any device without float atomics.
#include "light.glsl"

layout(location = 0) in vec3 offset;

void main() {
    Light light = lights[lp.info.x];
    uint resolution = light.shadow.y;
    float distance_from_light;
    uint face = 0u;
    if (uint(light.axis.w) == LIGHT_DIRECTIONAL) {
        distance_from_light = max(offset.z + light.frame_u.w, 0.0);
    } else {
        distance_from_light = length(offset);
        face = lp.batch.w;
    }
    uvec2 pixel = uvec2(gl_FragCoord.xy);
    uint index = light.shadow.x + (face * resolution + pixel.y) * resolution + pixel.x;
    atomicMin(shadow_maps[index], floatBitsToUint(distance_from_light));
}
