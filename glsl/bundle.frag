#version 460
// Bundle raster, fragment stage: appends every fragment to its pixel's linked list
// (Yang et al. 2010). The counter keeps counting past the capacity so the host learns how
// much room the direction needed; nodes past the capacity are not written, and the
// exchange pass refuses to run on an overflowed tile (the host then retries).
#include "bake.glsl"

layout(location = 0) in vec2 lightmap_uv;
layout(location = 1) noperspective in float depth;

void main() {
    uint slot = atomicAdd(counters[pc.tile.z], 1u);
    if (slot >= pc.tile.w) {
        return;
    }
    uvec2 tile_origin = uvec2(pc.pass_info.w & 0xffffu, pc.pass_info.w >> 16);
    uvec2 pixel = uvec2(gl_FragCoord.xy) - tile_origin;
    uint pixel_index = pixel.y * pc.tile.x + pixel.x;

    uint width = pc.draw.y;
    uint height = pc.draw.z;
    uvec2 texel = uvec2(clamp(lightmap_uv * vec2(width, height), vec2(0.0), vec2(width - 1u, height - 1u)));
    uint texel_index = pc.draw.x + texel.y * width + texel.x;

    uint next = atomicExchange(heads[pixel_index], slot);
    nodes[slot] = uvec4(floatBitsToUint(depth), texel_index, (pc.draw.w << 1) | uint(gl_FrontFacing), next);
}
