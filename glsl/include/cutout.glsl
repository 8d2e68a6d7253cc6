// Cut-outs (glTF alphaMode MASK): whether a fragment lies on a cut-away part of its
// surface. Every raster pass that draws the scene's surfaces (bundles, shadow maps, the
// preview) discards such fragments, so cut-away parts neither occlude, reflect nor emit.
// The alpha is the base colour factor's times the baseColorTexture's, filtered exactly as
// `scene::texture::TextureRef::sample_alpha` does on the CPU (the reference's twin):
// KHR_texture_transform, then the sampler's wrap per axis, nearest or bilinear between
// texel centres.
#ifndef CUTOUT_GLSL
#define CUTOUT_GLSL
#include "buffers.glsl"

layout(std430, set = 0, binding = BINDING_CUTOUTS) readonly buffer Cutouts { uint cutouts[]; };

float cutout_word(uint i) {
    return uintBitsToFloat(cutouts[i]);
}

int cutout_wrap(int i, int n, uint mode) {
    if (mode == CUTOUT_WRAP_CLAMP) {
        return clamp(i, 0, n - 1);
    }
    if (mode == CUTOUT_WRAP_MIRRORED) {
        int k = ((i % (2 * n)) + 2 * n) % (2 * n);
        return k < n ? k : 2 * n - 1 - k;
    }
    return ((i % n) + n) % n;
}

// Where `uv` falls in an image of `size` texels after KHR_texture_transform (offset, scale,
// then rotation by its sine and cosine), in texel units: the headers of the cut-outs and of
// the normal maps (glsl/include/normal_map.glsl) keep these at words 4-11.
vec2 transformed_texel_position(vec2 uv, vec2 offset, vec2 scale, float sine, float cosine, vec2 size) {
    vec2 s = uv * scale;
    uv = offset + vec2(cosine * s.x - sine * s.y, sine * s.x + cosine * s.y);
    return uv * size;
}

// Bilinear filtering between texel centres at texel position p: the lower-left texel and the
// weights towards the next one along x and y.
void bilinear_corner(vec2 p, out ivec2 corner, out vec2 weights) {
    p -= 0.5;
    vec2 p0 = floor(p);
    weights = p - p0;
    corner = ivec2(p0);
}

// The alpha image of header `h` at integer texel (x, y), wrapped.
float cutout_texel(uint h, int x, int y) {
    uint flags = cutouts[h];
    int w = int(cutouts[h + 4u]);
    int ht = int(cutouts[h + 5u]);
    int xs = cutout_wrap(x, w, (flags >> 4) & 3u);
    int ys = cutout_wrap(y, ht, (flags >> 6) & 3u);
    return cutout_word(cutouts[h + 3u] + uint(ys * w + xs));
}

bool cut_away(uint material, vec2 uv0, vec2 uv1) {
    if ((material_flags(material) & MATERIAL_CUTOUT) == 0u) {
        return false;
    }
    uint h = material * uint(CUTOUT_HEADER_WORDS);
    uint flags = cutouts[h];
    float alpha = cutout_word(h + 2u);
    if ((flags & CUTOUT_TEXTURED) != 0u) {
        vec2 uv = (flags & CUTOUT_TEXCOORD1) != 0u ? uv1 : uv0;
        vec2 p = transformed_texel_position(uv, vec2(cutout_word(h + 6u), cutout_word(h + 7u)),
            vec2(cutout_word(h + 8u), cutout_word(h + 9u)), cutout_word(h + 10u),
            cutout_word(h + 11u), vec2(float(cutouts[h + 4u]), float(cutouts[h + 5u])));
        float texture_alpha;
        if ((flags & CUTOUT_NEAREST) != 0u) {
            texture_alpha = cutout_texel(h, int(floor(p.x)), int(floor(p.y)));
        } else {
            ivec2 corner;
            vec2 f;
            bilinear_corner(p, corner, f);
            int x0 = corner.x;
            int y0 = corner.y;
            float top = mix(cutout_texel(h, x0, y0), cutout_texel(h, x0 + 1, y0), f.x);
            float bottom = mix(cutout_texel(h, x0, y0 + 1), cutout_texel(h, x0 + 1, y0 + 1), f.x);
            texture_alpha = mix(top, bottom, f.y);
        }
        alpha *= texture_alpha;
    }
    return alpha < cutout_word(h + 1u);
}

#endif
