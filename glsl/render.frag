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
#include "normal_map.glsl"
// The engine-side reconstruction of the directional maps, used as an engine would.
#include "lightmap_sh.glsl"

layout(location = 0) in vec2 lightmap_uv;
layout(location = 1) in vec2 uv0;
// The shared vertex stages' bundle depth (surface.glsl `bundle_depth`), meaningless under a
// camera; see main for why it is read at all.
layout(location = 2) in vec2 line_depth;

// The directional maps' four layers at texel i (sp.target.z bit 1 says they are bound).
vec3 sh_texel(uint basis, uint i) {
    if (basis == 0u) return sh_l00[i].rgb;
    if (basis == 1u) return sh_l1x[i].rgb;
    if (basis == 2u) return sh_l1y[i].rgb;
    return sh_l1z[i].rgb;
}

// E/pi at world normal n from the directional maps, bilinear like the light map.
vec3 directional_lookup(vec2 uv, vec3 n) {
    uint first = sp.draw.x;
    int w = int(sp.draw.y);
    int h = int(sp.draw.z);
    vec2 p = uv * vec2(w, h) - 0.5;
    vec2 f = fract(p);
    ivec2 i = ivec2(floor(p));
    ivec2 i0 = clamp(i, ivec2(0), ivec2(w - 1, h - 1));
    ivec2 i1 = clamp(i + 1, ivec2(0), ivec2(w - 1, h - 1));
    vec3 c[4];
    for (uint b = 0u; b < 4u; ++b) {
        vec3 a = mix(sh_texel(b, first + uint(i0.y * w + i0.x)), sh_texel(b, first + uint(i0.y * w + i1.x)), f.x);
        vec3 d = mix(sh_texel(b, first + uint(i1.y * w + i0.x)), sh_texel(b, first + uint(i1.y * w + i1.x)), f.x);
        c[b] = mix(a, d, f.y);
    }
    return lightmap_sh_irradiance(c[0], c[1], c[2], c[3], n);
}

// The world point under this fragment, from the camera's matrix: the shared vertex stages
// pass no world position.
vec3 unproject(float depth) {
    vec2 ndc = 2.0 * gl_FragCoord.xy / vec2(sp.target.xy) - 1.0;
    vec4 q = inverse(sp.view_projection) * vec4(ndc, depth, 1.0);
    return q.xyz / q.w;
}

// Screen-space derivatives of the world point and of TEXCOORD_0, taken at the top of main
// (uniform control flow) for normal-mapped draws.
struct Derivatives {
    vec3 p;
    vec3 dpx;
    vec3 dpy;
    vec2 duvx;
    vec2 duvy;
};

// E/pi for a normal-mapped surface: the light map's value at the geometric normal, times
// the directional maps' ratio between the perturbed and the geometric normal (so an
// unperturbed normal reads the light map exactly; README, "Directional light maps").
vec3 normal_mapped(uint material, vec3 at_geometric_normal, Derivatives d) {
    vec3 away = unproject(0.5 * gl_FragCoord.z) - d.p; // further along the view ray (reversed Z)
    vec3 n = normalize(cross(d.dpx, d.dpy));
    if (dot(n, away) > 0.0) {
        n = -n;
    }
    vec3 t = tangent_space_normal(material, uv0, lightmap_uv);
    vec3 perturbed = perturbed_normal(t, n, d.dpx, d.dpy, d.duvx, d.duvy);
    vec3 geometric = directional_lookup(lightmap_uv, n);
    vec3 tilted = directional_lookup(lightmap_uv, perturbed);
    return at_geometric_normal * tilted / max(geometric, vec3(1e-30));
}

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
    // A normal-mapped draw under directional maps: derivatives first, while every
    // invocation of the quad runs (the condition is the draw's, the same for all).
    bool mapped = (sp.target.z & 2u) != 0u && (material_flags(material) & MATERIAL_NORMAL_MAP) != 0u;
    Derivatives d;
    if (mapped) {
        d.p = unproject(gl_FragCoord.z);
        d.dpx = dFdx(d.p);
        d.dpy = dFdy(d.p);
        d.duvx = dFdx(uv0);
        d.duvy = dFdy(uv0);
    }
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
    if ((sp.target.z & 1u) == 0u) {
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
        vec3 light = lightmap_lookup(lightmap_uv);
        if (mapped) {
            light = normal_mapped(material, light, d);
        }
        radiance = surface_albedo(material, texel) * light + emission;
    } else {
        radiance = (material_flags(material) & MATERIAL_DOUBLE_SIDED) != 0u ? emission : vec3(0.0);
    }
    render_color[index] = vec4(radiance, 1.0);
}
