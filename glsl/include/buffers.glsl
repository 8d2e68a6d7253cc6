// Every storage buffer of the bake, declared once (bindings in bindings.glsl). A pass only
// touches the ones it names; the host binds all of them.
#ifndef BUFFERS_GLSL
#define BUFFERS_GLSL
#ifdef TEXEL_ADDRESSES
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_buffer_reference_uvec2 : require
#endif
#include "bindings.glsl"

layout(std430, set = 0, binding = BINDING_HEADS) buffer Heads { uint heads[]; };
layout(std430, set = 0, binding = BINDING_NODES) buffer Nodes { uvec4 nodes[]; };
layout(std430, set = 0, binding = BINDING_COUNTERS) buffer Counters { uint counters[]; };
layout(std430, set = 0, binding = BINDING_MATERIALS) readonly buffer Materials { vec4 materials[]; };
layout(std430, set = 0, binding = BINDING_LINE_WORK) buffer LineWork { uint line_work[]; };

// The per-texel buffers: at their bindings, or (TEXEL_ADDRESSES) by address, through the
// same names, so the passes read alike either way.
#ifdef TEXEL_ADDRESSES
// Read whole vec4s through these (`vec4 t = texel_position[i]; t.w`), never one component
// (`texel_position[i].w`): llvmpipe (Mesa 22.3) drops the component of an access chain
// into a physical-storage-buffer vector and reads `.x`. tests/device_limits.rs compares
// every pass with the bound variant, which would show it.
layout(buffer_reference, std430, buffer_reference_align = 16) buffer Vec4Texels { vec4 v[]; };
layout(buffer_reference, std430, buffer_reference_align = 4) buffer UintTexels { uint v[]; };
layout(std430, set = 0, binding = BINDING_TEXEL_ADDRESSES) restrict readonly buffer TexelAddresses { uvec2 texel_addresses[]; };
#define estimate Vec4Texels(texel_addresses[TEXEL_SLOT_ESTIMATE]).v
#define direction_lo UintTexels(texel_addresses[TEXEL_SLOT_DIRECTION_LO]).v
#define direction_hi UintTexels(texel_addresses[TEXEL_SLOT_DIRECTION_HI]).v
#define accum_sum Vec4Texels(texel_addresses[TEXEL_SLOT_ACCUM_SUM]).v
#define accum_comp Vec4Texels(texel_addresses[TEXEL_SLOT_ACCUM_COMPENSATION]).v
#define accum_half Vec4Texels(texel_addresses[TEXEL_SLOT_ACCUM_HALF]).v
#define texel_position Vec4Texels(texel_addresses[TEXEL_SLOT_TEXEL_POSITION]).v
#define texel_normal Vec4Texels(texel_addresses[TEXEL_SLOT_TEXEL_NORMAL]).v
#define direct Vec4Texels(texel_addresses[TEXEL_SLOT_DIRECT]).v
#define touched UintTexels(texel_addresses[TEXEL_SLOT_TOUCHED]).v
#define texel_albedo Vec4Texels(texel_addresses[TEXEL_SLOT_TEXEL_ALBEDO]).v
#define texel_emission Vec4Texels(texel_addresses[TEXEL_SLOT_TEXEL_EMISSION]).v
#define lightmap_texels Vec4Texels(texel_addresses[TEXEL_SLOT_LIGHTMAP_TEXELS]).v
#define sh_l00 Vec4Texels(texel_addresses[TEXEL_SLOT_SH_L00]).v
#define sh_l1x Vec4Texels(texel_addresses[TEXEL_SLOT_SH_L1X]).v
#define sh_l1y Vec4Texels(texel_addresses[TEXEL_SLOT_SH_L1Y]).v
#define sh_l1z Vec4Texels(texel_addresses[TEXEL_SLOT_SH_L1Z]).v
#else
layout(std430, set = 0, binding = BINDING_ESTIMATE) buffer Estimate { vec4 estimate[]; };
layout(std430, set = 0, binding = BINDING_DIRECTION_LO) buffer DirectionLo { uint direction_lo[]; };
layout(std430, set = 0, binding = BINDING_DIRECTION_HI) buffer DirectionHi { uint direction_hi[]; };
layout(std430, set = 0, binding = BINDING_ACCUM_SUM) buffer AccumSum { vec4 accum_sum[]; };
layout(std430, set = 0, binding = BINDING_ACCUM_COMPENSATION) buffer AccumComp { vec4 accum_comp[]; };
layout(std430, set = 0, binding = BINDING_ACCUM_HALF) buffer AccumHalf { vec4 accum_half[]; };
layout(std430, set = 0, binding = BINDING_TEXEL_POSITION) readonly buffer TexelPosition { vec4 texel_position[]; };
layout(std430, set = 0, binding = BINDING_TEXEL_NORMAL) readonly buffer TexelNormal { vec4 texel_normal[]; };
layout(std430, set = 0, binding = BINDING_DIRECT) buffer Direct { vec4 direct[]; };
layout(std430, set = 0, binding = BINDING_TOUCHED) buffer Touched { uint touched[]; };
layout(std430, set = 0, binding = BINDING_TEXEL_ALBEDO) readonly buffer TexelAlbedo { vec4 texel_albedo[]; };
layout(std430, set = 0, binding = BINDING_TEXEL_EMISSION) readonly buffer TexelEmission { vec4 texel_emission[]; };
layout(std430, set = 0, binding = BINDING_LIGHTMAP_TEXELS) readonly buffer LightmapTexels { vec4 lightmap_texels[]; };
layout(std430, set = 0, binding = BINDING_SH_L00) buffer ShL00 { vec4 sh_l00[]; };
layout(std430, set = 0, binding = BINDING_SH_L1X) buffer ShL1x { vec4 sh_l1x[]; };
layout(std430, set = 0, binding = BINDING_SH_L1Y) buffer ShL1y { vec4 sh_l1y[]; };
layout(std430, set = 0, binding = BINDING_SH_L1Z) buffer ShL1z { vec4 sh_l1z[]; };
#endif

layout(std430, set = 0, binding = BINDING_STATUS) buffer Status { uint status[]; };

// The material flags (MATERIAL_* bits) of material m.
uint material_flags(uint m) {
    return uint(materials[2u * m].w);
}

// Albedo of the surface texel `texel` of material `m` stands for.
vec3 surface_albedo(uint m, uint texel) {
    vec4 a = materials[2u * m];
    return (uint(a.w) & MATERIAL_TEXTURED_ALBEDO) != 0u ? texel_albedo[texel].rgb : a.rgb;
}

// Emitted radiance of the surface texel `texel` of material `m` stands for. Without a light
// map (NO_TEXEL) there are no texel means: the factor (the bake refuses textured emitters
// without a map whose emission the bundles would carry; only the preview shows this).
vec3 surface_emission(uint m, uint texel) {
    if ((material_flags(m) & MATERIAL_TEXTURED_EMISSION) != 0u && texel != NO_TEXEL) {
        return texel_emission[texel].rgb;
    }
    return materials[2u * m + 1u].rgb;
}

// Adds to texel's directional sums, per basis function (Y00, Y1 along x, y, z).
void add_to_sh(uint texel, vec3 l0, vec3 l1x, vec3 l1y, vec3 l1z) {
    sh_l00[texel] += vec4(l0, 0.0);
    sh_l1x[texel] += vec4(l1x, 0.0);
    sh_l1y[texel] += vec4(l1y, 0.0);
    sh_l1z[texel] += vec4(l1z, 0.0);
}

// Adds radiance integrated over a solid angle around `from` (a unit direction towards the
// light), `integral` = L dw, to texel's directional sums: its L1 projection.
void add_directional(uint texel, vec3 from, vec3 integral) {
    add_to_sh(texel, integral * SH_Y00, integral * (SH_Y1 * from.x),
        integral * (SH_Y1 * from.y), integral * (SH_Y1 * from.z));
}

// One light sample of the direct pass (mirrored by `bake::lights::GpuLight`).
struct Light {
    vec4 position; // xyz: world position (point-like) or shadow window centre (directional); w: range, 0 = none
    vec4 axis;     // xyz: frame w axis (emitter normal, spot axis, or direction light travels); w: kind
    vec4 frame_u;  // xyz: frame u axis; w: near distance (point-like) or window radius (directional)
    vec4 frame_v;  // xyz: frame v axis; w: cos of the outer cone angle (-1 = no cone)
    vec4 power;    // rgb: weight (see direct.comp); w: cos of the inner cone angle
    uvec4 shadow;  // x: first word of its shadow map, y: resolution, z: face mask, w: 1 = emits from both sides
};
layout(std430, set = 0, binding = BINDING_LIGHTS) readonly buffer Lights { Light lights[]; };
layout(std430, set = 0, binding = BINDING_SHADOW_MAPS) buffer ShadowMaps { uint shadow_maps[]; };
layout(std430, set = 0, binding = BINDING_ENVIRONMENT) readonly buffer EnvironmentMap { vec4 environment_map[]; };
layout(std430, set = 0, binding = BINDING_HEIGHT_MAPS) readonly buffer HeightMaps { float height_maps[]; };
layout(std430, set = 0, binding = BINDING_RENDER_DEPTH) buffer RenderDepth { uint render_depth[]; };
layout(std430, set = 0, binding = BINDING_RENDER_COLOR) buffer RenderColor { vec4 render_color[]; };

// Radiance of the environment map from world direction d (unit), bilinear between texel
// centres, wrapping in u and clamping in v; the convention of `scene::environment`:
// rotate d by -rotation about +Y, u = 0.5 + atan(m.x, -m.z) / 2pi, v = acos(m.y) / pi.
vec3 environment_map_radiance(vec3 d) {
    vec4 header = environment_map[0];
    int w = int(header.x);
    int h = int(header.y);
    float c = header.z;
    float s = header.w;
    vec3 m = vec3(c * d.x - s * d.z, d.y, s * d.x + c * d.z);
    // atan(0, 0) is undefined straight up and down, where every u is right.
    float u = (abs(m.x) + abs(m.z) > 0.0) ? 0.5 + atan(m.x, -m.z) * (0.5 / 3.14159265358979) : 0.5;
    float v = acos(clamp(m.y, -1.0, 1.0)) * (1.0 / 3.14159265358979);
    float x = u * float(w) - 0.5;
    float y = v * float(h) - 0.5;
    float x0 = floor(x);
    float y0 = floor(y);
    float fx = x - x0;
    float fy = y - y0;
    int xa = int(x0);
    int xs0 = ((xa % w) + w) % w;
    int xs1 = (((xa + 1) % w) + w) % w;
    int ys0 = clamp(int(y0), 0, h - 1);
    int ys1 = clamp(int(y0) + 1, 0, h - 1);
    vec3 top = mix(environment_map[1 + ys0 * w + xs0].rgb, environment_map[1 + ys0 * w + xs1].rgb, fx);
    vec3 bottom = mix(environment_map[1 + ys1 * w + xs0].rgb, environment_map[1 + ys1 * w + xs1].rgb, fx);
    return mix(top, bottom, fy);
}

#endif
