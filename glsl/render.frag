#version 460
// Preview renderer, fragment stage: the runtime's view of the baked lighting. Drawn twice
// with identical state, so gl_FragCoord.z is bit-identical between the passes:
//   pass 0 keeps the nearest depth per pixel (reversed Z: larger is nearer) with atomicMax
//          on the bit patterns (positive floats order like their bits);
//   pass 1 shades the fragment that won: albedo x light map (E / pi, bilinear) + emission
//          on front faces; back faces are black (emission only if double-sided). Textured
//          albedo and emission are the light-map texel's footprint means (nearest texel).
//          A surface without a light map (first texel NO_TEXEL) shows its emission alone,
//          the factor of a textured one (it has no texel means).
// Past one storage-buffer range the per-texel buffers are read by address:
// variant: TEXEL_ADDRESSES
#include "surface.glsl"
#include "cutout.glsl"
// Compiled here so the engine-side include is checked with every build (not used yet).
#include "lightmap_sh.glsl"

layout(location = 0) in vec2 lightmap_uv;
layout(location = 1) in vec2 uv0;
// The shared vertex stages' bundle depth (surface.glsl `bundle_depth`), meaningless under a
// camera; see main for why it is read at all.
layout(location = 2) in vec2 line_depth;

vec3 lightmap_lookup(vec2 uv) {
    uint first = sp.draw.x;
    int w = int(sp.draw.y);
    int h = int(sp.draw.z);
    vec2 p = uv * vec2(w, h) - 0.5;
    vec2 f = fract(p);
    ivec2 i = ivec2(floor(p));
    ivec2 i0 = clamp(i, ivec2(0), ivec2(w - 1, h - 1));
    ivec2 i1 = clamp(i + 1, ivec2(0), ivec2(w - 1, h - 1));
    vec3 a = mix(lightmap_texels[first + uint(i0.y * w + i0.x)].rgb, lightmap_texels[first + uint(i0.y * w + i1.x)].rgb, f.x);
    vec3 b = mix(lightmap_texels[first + uint(i1.y * w + i0.x)].rgb, lightmap_texels[first + uint(i1.y * w + i1.x)].rgb, f.x);
    return mix(a, b, f.y);
}

void main() {
    uint width = sp.target.x;
    uvec2 pixel = uvec2(gl_FragCoord.xy);
    uint index = pixel.y * width + pixel.x;
    uint depth = floatBitsToUint(gl_FragCoord.z);
    uint material = sp.draw.w & ~DRAW_DEPOSITS;
    // Never true (y is a sum of magnitudes). Reading it keeps the shared stages' location 2
    // consumed: the optimizer drops unread inputs, and the validation layer then warns
    // about the unconsumed output on every preview pipeline. An engine's own fragment stage
    // may leave it unread (that warning is about performance only).
    if (line_depth.y < 0.0) {
        discard;
    }
    // Cut-away parts of alpha-masked materials are not there (both passes agree).
    if (cut_away(material, uv0, lightmap_uv)) {
        discard;
    }
    if (sp.target.z == 0u) {
        atomicMax(render_depth[index], depth);
        return;
    }
    if (render_depth[index] != depth) {
        return;
    }
    // Textured materials read the texel's footprint mean (the albedo the bake used).
    ivec2 size = ivec2(sp.draw.y, sp.draw.z);
    ivec2 t = clamp(ivec2(floor(lightmap_uv * vec2(size))), ivec2(0), size - 1);
    uint texel = sp.draw.x + uint(t.y * size.x + t.x);
    vec3 emission = surface_emission(material, texel);
    vec3 radiance;
    if (gl_FrontFacing && sp.draw.x == NO_TEXEL) {
        // No light map: what the bake makes of the surface, its emission alone.
        radiance = emission;
    } else if (gl_FrontFacing) {
        radiance = surface_albedo(material, texel) * lightmap_lookup(lightmap_uv) + emission;
    } else {
        radiance = (material_flags(material) & MATERIAL_DOUBLE_SIDED) != 0u ? emission : vec3(0.0);
    }
    render_color[index] = vec4(radiance, 1.0);
}
