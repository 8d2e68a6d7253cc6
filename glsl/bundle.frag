#version 460
// Bundle raster, fragment stage: appends every fragment to its pixel's linked list
// (Yang et al. 2010). The counter keeps counting past the capacity so the host learns how
// much room the direction needed; nodes past the capacity are not written, and the
// exchange pass refuses to run on an overflowed tile (the host then retries). The same
// stage follows the plain vertex stage and the shared tessellation stages: facing is the
// winding of the (displaced) micro-triangle as rasterized, and the cosine term comes from
// how many bundle pixels that micro-triangle covers, so the light map describes the
// tessellated surface itself. Cut-away parts of alpha-masked materials are discarded
// before they take a node.
#include "surface.glsl"
#include "cutout.glsl"

layout(location = 0) in vec2 lightmap_uv;
layout(location = 1) in vec2 uv0;

void main() {
    uint material = sp.draw.w & ~DRAW_DEPOSITS;
    if (cut_away(material, uv0, lightmap_uv)) {
        discard;
    }
    uint slot = atomicAdd(counters[sp.target.z], 1u);
    if (slot >= sp.target.w) {
        return;
    }
    uvec2 tile_origin = uvec2(sp.target.y & 0xffffu, sp.target.y >> 16);
    uvec2 pixel = uvec2(gl_FragCoord.xy) - tile_origin;
    uint pixel_index = pixel.y * sp.target.x + pixel.x;

    uint width = sp.draw.y;
    uint height = sp.draw.z;
    uvec2 texel = uvec2(clamp(lightmap_uv * vec2(width, height), vec2(0.0), vec2(width - 1u, height - 1u)));
    uint texel_index = sp.draw.x + texel.y * width + texel.x;

    uint next = atomicExchange(heads[pixel_index], slot);
    // Depth along the bundle: gl_FragCoord.z, linear in world depth for an orthographic view.
    uint flags = (material << FRAGMENT_MATERIAL_SHIFT) | (gl_FrontFacing ? FRAGMENT_FACES_CAMERA : 0u)
        | ((sp.draw.w & DRAW_DEPOSITS) != 0u ? FRAGMENT_DEPOSITS : 0u);
    nodes[slot] = uvec4(floatBitsToUint(gl_FragCoord.z), texel_index, flags, next);
}
