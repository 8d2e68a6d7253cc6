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
// surface.glsl `bundle_depth`: x the depth, y its vertex rounding bound, both interpolated.
layout(location = 2) in vec2 line_depth;

// How far this fragment's depth may be from the surface's true depth along its line, in
// depth units: what decides whether two fragments coincide (exchange.comp). It follows the
// coordinates that produced the depth, not the scene's extent, so a box 1 cm above a 50 km
// ground stays apart from it while two faces of one plane still tie:
// - the vertex depths' rounding (`depth_error`, interpolated: inside the triangle that is
//   the same convex combination that carries the vertex errors to the fragment);
// - the interpolation's: rasterizers evaluate a varying as a plane, lavapipe as
//   a0 + x dz/dx + y dz/dy from the framebuffer's origin, whose rounding scales with those
//   terms (bounded here by the fragment's slope and pixel coordinates; a plane evaluated
//   from a vertex or a tile corner is smaller).
// DEPTH_TIE_ULPS unit roundoffs (2^-24) of their sum bound the roundings along each chain
// (one per product and per addition). Under the box 1 cm above a 50 km ground
// (tests/hard_cases.rs) the ground's tolerance is at most half the gap along any line (45°
// elevation, diagonal azimuth, code round-up included): such a gap ties only on a ground
// twice as large, where f32 depths of vertices 50 km away cannot tell it from a wall.
const float DEPTH_TIE_ULPS = 4.0;

// A positive magnitude (the tolerance, the slope) in FRAGMENT_CODE_BITS: quarter powers of
// two from 2^-64, rounded up (fragment.glsl decodes them), so the stored value is never
// smaller than computed and at most 19 % larger. Smaller ones clamp up to 2^-64, far below
// any depth's own ulp; above 2^-0.25 (a slope of most of the depth range per pixel: a
// surface seen edge-on, a vanishing share of any texel's lines) they clamp down to it.
uint magnitude_code(float value) {
    float code = ceil(4.0 * (log2(max(value, 1e-30)) + 64.0));
    return uint(clamp(code, 0.0, float((1u << FRAGMENT_CODE_BITS) - 1u)));
}

void main() {
    float depth = line_depth.x;
    float depth_error = line_depth.y;
    // Before any discard: derivatives need the whole quad.
    vec2 slope = abs(vec2(dFdx(depth), dFdy(depth)));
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
    float tolerance = DEPTH_TIE_ULPS * (1.0 / 16777216.0)
        * (depth_error + abs(depth) + dot(slope, gl_FragCoord.xy));
    // Depth along the bundle: the varying, linear in world depth for an orthographic view.
    uint flags = (material << FRAGMENT_MATERIAL_SHIFT) | (gl_FrontFacing ? FRAGMENT_FACES_CAMERA : 0u)
        | ((sp.draw.w & DRAW_DEPOSITS) != 0u ? FRAGMENT_DEPOSITS : 0u)
        | (magnitude_code(tolerance) << FRAGMENT_TOLERANCE_SHIFT)
        | (magnitude_code(slope.x + slope.y) << FRAGMENT_SLOPE_SHIFT);
    nodes[slot] = uvec4(floatBitsToUint(depth), texel_index, flags, next);
}
