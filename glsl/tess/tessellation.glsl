// Engine-identical tessellation: the surface a material's tessellation describes, written to
// be #included by a runtime renderer's own stages as it is by the baker's.
//
// Contract
// - Per control point (3 per patch, a triangle, counter-clockwise front face): world
//   position, world normal (unit), light-map UV (TEXCOORD_1), texture UV (TEXCOORD_0).
// - Parameters, in the includer's SurfacePush block (glsl/include/surface.glsl) or any block
//   that defines the same members: `sp.tessellation` = (mode, edge-length target in world
//   units (<= 0: use the fixed level), fixed level, level cap) and `sp.displacement` =
//   (height scale, height bias, height-map index (< 0: none), Phong shape factor alpha).
// - Height lookups go through TESS_HEIGHT(index, uv), which the includer may define before
//   including this file (e.g. a sampler2D array); the default reads the baker's storage
//   buffer `height_maps` (glsl/include/bindings.glsl), bilinear, wrapping like glTF's default
//   REPEAT sampler.
// - Levels depend on world-space edge lengths only (never on a camera), so the bake and every
//   runtime view tessellate the same surface. An edge's level is a function of that edge
//   alone, so neighbouring patches agree and the surface has no cracks.
#ifndef TESS_SURFACE_GLSL
#define TESS_SURFACE_GLSL

#ifndef TESS_HEIGHT
float tess_height_texel(int offset, int w, int h, int x, int y) {
    // Wrap with float mod: GLSL leaves % undefined for negative operands.
    int xx = int(mod(float(x), float(w)));
    int yy = int(mod(float(y), float(h)));
    return height_maps[offset + yy * w + xx];
}

float tess_default_height(int index, vec2 uv) {
    int header = 1 + 3 * index;
    int w = int(height_maps[header]);
    int h = int(height_maps[header + 1]);
    int offset = int(height_maps[header + 2]);
    vec2 p = uv * vec2(w, h) - 0.5;
    vec2 f = fract(p);
    ivec2 i = ivec2(floor(p));
    float a = mix(tess_height_texel(offset, w, h, i.x, i.y), tess_height_texel(offset, w, h, i.x + 1, i.y), f.x);
    float b = mix(tess_height_texel(offset, w, h, i.x, i.y + 1), tess_height_texel(offset, w, h, i.x + 1, i.y + 1), f.x);
    return mix(a, b, f.y);
}
#define TESS_HEIGHT(index, uv) tess_default_height(index, uv)
#endif

// Level of the edge from a to b: its length over the edge-length target (or the fixed
// level), at least 1 and at most the cap (the device's maxTessellationGenerationLevel or
// less; the host reports edges that wanted more).
float tess_edge_level(vec3 a, vec3 b) {
    float target = sp.tessellation.y;
    float level = target > 0.0 ? ceil(distance(a, b) / target) : sp.tessellation.z;
    return clamp(level, 1.0, sp.tessellation.w);
}

// Phong tessellation (Boubekeur & Alexa 2008): the flat point projected onto each vertex's
// tangent plane, blended by the barycentrics, then mixed with the flat point by alpha.
vec3 tess_phong(vec3 p[3], vec3 n[3], vec3 b, float alpha) {
    vec3 flat_point = b.x * p[0] + b.y * p[1] + b.z * p[2];
    vec3 projected = vec3(0.0);
    for (int i = 0; i < 3; ++i) {
        projected += b[i] * (flat_point - dot(flat_point - p[i], n[i]) * n[i]);
    }
    return mix(flat_point, projected, alpha);
}

// PN triangles (Vlachos et al. 2001): a cubic Bezier triangle from positions and normals,
// with quadratically interpolated normals.
void tess_pn(vec3 p[3], vec3 n[3], vec3 b, out vec3 position, out vec3 normal) {
    vec3 b210 = (2.0 * p[0] + p[1] - dot(p[1] - p[0], n[0]) * n[0]) / 3.0;
    vec3 b120 = (2.0 * p[1] + p[0] - dot(p[0] - p[1], n[1]) * n[1]) / 3.0;
    vec3 b021 = (2.0 * p[1] + p[2] - dot(p[2] - p[1], n[1]) * n[1]) / 3.0;
    vec3 b012 = (2.0 * p[2] + p[1] - dot(p[1] - p[2], n[2]) * n[2]) / 3.0;
    vec3 b102 = (2.0 * p[2] + p[0] - dot(p[0] - p[2], n[2]) * n[2]) / 3.0;
    vec3 b201 = (2.0 * p[0] + p[2] - dot(p[2] - p[0], n[0]) * n[0]) / 3.0;
    vec3 e = (b210 + b120 + b021 + b012 + b102 + b201) / 6.0;
    vec3 v = (p[0] + p[1] + p[2]) / 3.0;
    vec3 b111 = e + (e - v) * 0.5;
    float u = b.x, w = b.y, t = b.z;
    position = p[0] * u * u * u + p[1] * w * w * w + p[2] * t * t * t
        + 3.0 * (b210 * u * u * w + b120 * u * w * w + b201 * u * u * t
               + b021 * w * w * t + b102 * u * t * t + b012 * w * t * t)
        + 6.0 * b111 * u * w * t;

    vec3 d01 = p[1] - p[0], d12 = p[2] - p[1], d20 = p[0] - p[2];
    float v01 = 2.0 * dot(d01, n[0] + n[1]) / max(dot(d01, d01), 1e-30);
    float v12 = 2.0 * dot(d12, n[1] + n[2]) / max(dot(d12, d12), 1e-30);
    float v20 = 2.0 * dot(d20, n[2] + n[0]) / max(dot(d20, d20), 1e-30);
    vec3 n110 = normalize(n[0] + n[1] - v01 * d01);
    vec3 n011 = normalize(n[1] + n[2] - v12 * d12);
    vec3 n101 = normalize(n[2] + n[0] - v20 * d20);
    normal = normalize(n[0] * u * u + n[1] * w * w + n[2] * t * t
        + n110 * u * w + n011 * w * t + n101 * u * t);
}

// The tessellated surface at barycentrics b: position and normal, displaced along the
// normal by scale * height(uv0) + bias when the material has a height map.
void tess_surface(vec3 p[3], vec3 n[3], vec2 uv0[3], vec3 b, out vec3 position, out vec3 normal) {
    int mode = int(sp.tessellation.x);
    vec3 smooth_normal = normalize(b.x * n[0] + b.y * n[1] + b.z * n[2]);
    if (mode == TESS_PN) {
        tess_pn(p, n, b, position, normal);
    } else if (mode == TESS_PHONG) {
        position = tess_phong(p, n, b, sp.displacement.w);
        normal = smooth_normal;
    } else {
        position = b.x * p[0] + b.y * p[1] + b.z * p[2];
        normal = smooth_normal;
    }
    int height_map = int(sp.displacement.z);
    if (height_map >= 0) {
        vec2 uv = b.x * uv0[0] + b.y * uv0[1] + b.z * uv0[2];
        position += normal * (sp.displacement.x * TESS_HEIGHT(height_map, uv) + sp.displacement.y);
    }
}

#endif
