// Normal textures (glTF normalTexture) for the preview, sampled as the cut-outs' alpha is
// (glsl/include/cutout.glsl: KHR_texture_transform, the sampler's wraps, nearest or
// bilinear between texel centres), and the tangent frame of a fragment from its screen-space
// derivatives (Schüler's cotangent frame), since the shared vertex stages pass no tangents.
#ifndef NORMAL_MAP_GLSL
#define NORMAL_MAP_GLSL
#include "cutout.glsl"

layout(std430, set = 0, binding = BINDING_NORMAL_MAPS) readonly buffer NormalMaps { uint normal_maps[]; };

float normal_map_word(uint i) {
    return uintBitsToFloat(normal_maps[i]);
}

vec3 normal_map_texel(uint h, int x, int y) {
    uint flags = normal_maps[h];
    int w = int(normal_maps[h + 4u]);
    int ht = int(normal_maps[h + 5u]);
    int xs = cutout_wrap(x, w, (flags >> 4) & 3u);
    int ys = cutout_wrap(y, ht, (flags >> 6) & 3u);
    uint first = normal_maps[h + 3u] + 3u * uint(ys * w + xs);
    return vec3(normal_map_word(first), normal_map_word(first + 1u), normal_map_word(first + 2u));
}

// The tangent-space normal of `material` at (uv0, uv1): 2 rgb - 1 with x, y times the
// texture's scale, normalized (glTF: +x along increasing u, +y up the image, +z out).
vec3 tangent_space_normal(uint material, vec2 uv0, vec2 uv1) {
    uint h = material * uint(CUTOUT_HEADER_WORDS);
    uint flags = normal_maps[h];
    vec2 uv = (flags & CUTOUT_TEXCOORD1) != 0u ? uv1 : uv0;
    vec2 p = transformed_texel_position(uv, vec2(normal_map_word(h + 6u), normal_map_word(h + 7u)),
        vec2(normal_map_word(h + 8u), normal_map_word(h + 9u)), normal_map_word(h + 10u),
        normal_map_word(h + 11u), vec2(float(normal_maps[h + 4u]), float(normal_maps[h + 5u])));
    vec3 rgb;
    if ((flags & CUTOUT_NEAREST) != 0u) {
        rgb = normal_map_texel(h, int(floor(p.x)), int(floor(p.y)));
    } else {
        ivec2 corner;
        vec2 f;
        bilinear_corner(p, corner, f);
        int x0 = corner.x;
        int y0 = corner.y;
        vec3 top = mix(normal_map_texel(h, x0, y0), normal_map_texel(h, x0 + 1, y0), f.x);
        vec3 bottom = mix(normal_map_texel(h, x0, y0 + 1), normal_map_texel(h, x0 + 1, y0 + 1), f.x);
        rgb = mix(top, bottom, f.y);
    }
    float scale = normal_map_word(h + 1u);
    vec3 n = (2.0 * rgb - 1.0) * vec3(scale, scale, 1.0);
    return normalize(n);
}

// World normal from tangent-space `t` on a surface of geometric normal `n` (unit, facing the
// viewer), from the screen-space derivatives of the world point (dp1, dp2) and of the
// texture coordinates (duv1, duv2; taken by the caller in uniform control flow): the
// tangent follows increasing u, the image's up is decreasing v (glTF's UVs start at the top).
vec3 perturbed_normal(vec3 t, vec3 n, vec3 dp1, vec3 dp2, vec2 duv1, vec2 duv2) {
    vec3 dp2perp = cross(dp2, n);
    vec3 dp1perp = cross(n, dp1);
    vec3 tangent = dp2perp * duv1.x + dp1perp * duv2.x;
    vec3 bitangent = dp2perp * duv1.y + dp1perp * duv2.y;
    float scale = inversesqrt(max(max(dot(tangent, tangent), dot(bitangent, bitangent)), 1e-30));
    return normalize(tangent * (scale * t.x) - bitangent * (scale * t.y) + n * t.z);
}

#endif
