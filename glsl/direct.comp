#version 460
// Direct light, one invocation per light-map texel, over one batch of light samples whose
// shadow maps are ready. Adds each sample's unoccluded contribution to the texel's direct
// E / pi (BINDING_DIRECT):
//   area sample (a point on an emitter, weight = Le A / (p N)):  Le A cos_x cos_y / (p N d^2)
//   point or spot light (weight = intensity in cd):             I cos_x / d^2 * cone * range
//   directional light (weight = illuminance in lux):            E cos_x
// The texel's point comes from the texel G-buffer. The shadow test looks up from a point
// moved a fraction of a texel towards the light sample, and compares the map's nearest distance
// with the receiver's plane where the map sampled it: the distance, along the ray through
// the centre of the map pixel, to the plane through the lookup point. Comparing with the
// receiver point itself instead needs a slope-scaled bias (a tilted receiver spans more
// depth across one pixel) of a pixel or more, which lets light through a zero-thickness
// wall onto texels within that distance of it. The remaining bias (a fraction of a pixel,
// plus an optional slope term) only covers rounding and curved receivers.
// Past one storage-buffer range the per-texel buffers are read by address:
// variant: TEXEL_ADDRESSES
#include "light.glsl"
#include "dispatch.glsl"

layout(local_size_x = WORKGROUP_SIZE) in;

const float PI = 3.14159265358979;
// How far (in map pixels) the receiver's plane may stray from the lookup point along the
// pixel's ray, i.e. the steepest receiver slope the plane test follows (tan 88.6 degrees).
// At 10 (84 degrees), faces lit at grazing angles shadowed themselves: the Cornell blocks'
// sides read 1-5 % dark in direct light alone against the CPU reference, about half that at 40.
const float MAX_SLOPE = 40.0;

float stored_distance(uint index) {
    uint bits = shadow_maps[index];
    return bits == SHADOW_EMPTY ? 3.0e38 : uintBitsToFloat(bits);
}

float slope(float cos_x) {
    return min(sqrt(max(1.0 - cos_x * cos_x, 0.0)) / max(cos_x, 1e-6), MAX_SLOPE);
}

// glTF spot cone: smooth fall-off between the outer and inner cone angles.
float cone(Light light, float cos_axis) {
    float cos_outer = light.frame_v.w;
    float cos_inner = light.power.w;
    if (cos_outer <= -1.0) return 1.0;
    float t = clamp((cos_axis - cos_outer) / max(cos_inner - cos_outer, 1e-4), 0.0, 1.0);
    return t * t;
}

// KHR_lights_punctual's recommended window: no light past `range`, smooth towards it.
float range_window(Light light, float d) {
    float range = light.position.w;
    if (range <= 0.0) return 1.0;
    float x = d / range;
    float w = clamp(1.0 - x * x * x * x, 0.0, 1.0);
    return w * w;
}

void main() {
    uint texel = invocation_index();
    if (texel >= lp.batch.z) {
        return;
    }
    vec4 n4 = texel_normal[texel];
    if (n4.w == 0.0) {
        return;
    }
    vec3 n = n4.xyz;
    // One load of the whole vec4 (see buffers.glsl on component reads by address).
    vec4 position = texel_position[texel];
    vec3 p = position.xyz;
    float texel_size = position.w;
    // Towards the light, not along the normal: a point moved along the normal sees past an
    // occluder's edge along grazing rays, which shifted penumbrae on walls (the Cornell box's
    // tall-block shadow read up to 40 % dark in its outer part with half a texel).
    float lift = texel_size * lp.bias.z;

    vec3 sum = vec3(0.0);
    // Directional maps: each sample's radiance integral (L dw: its E at normal incidence)
    // by the direction it arrives from, summed over the batch before one add per texel.
    bool directional = (lp.info.y & LIGHT_PASS_DIRECTIONAL) != 0u;
    vec3 sh_integral = vec3(0.0);
    vec3 sh_vector[3] = vec3[3](vec3(0.0), vec3(0.0), vec3(0.0));
    for (uint i = 0u; i < lp.batch.y; ++i) {
        Light light = lights[lp.batch.x + i];
        uint kind = uint(light.axis.w);
        uint resolution = light.shadow.y;
        if (kind == LIGHT_DIRECTIONAL) {
            float cos_x = dot(n, -light.axis.xyz);
            if (cos_x <= 0.0) continue;
            float radius = light.frame_u.w;
            vec3 lookup_point = p - light.axis.xyz * lift;
            vec3 d = to_light_frame(light, lookup_point - light.position.xyz);
            uvec2 pixel = map_pixel(d.xy / radius, resolution);
            float stored = stored_distance(light.shadow.x + pixel.y * resolution + pixel.x);
            float pixel_world = 2.0 * radius / float(resolution);
            // The receiver's plane along the pixel's centre ray (parallel to the axis).
            vec3 n_frame = to_light_frame(light, n);
            vec2 shift = pixel_center_ndc(pixel, resolution) * radius - d.xy;
            float along = -dot(n_frame.xy, shift) / min(n_frame.z, -1e-6);
            float limit = MAX_SLOPE * pixel_world;
            float receiver = d.z + radius + clamp(along, -limit, limit);
            float bias = pixel_world * (lp.bias.x + lp.bias.y * slope(cos_x));
            if (receiver > stored + bias) continue;
            sum += light.power.rgb * cos_x;
            if (directional) {
                vec3 from = -light.axis.xyz;
                sh_integral += light.power.rgb;
                for (uint k = 0u; k < 3u; ++k) sh_vector[k] += light.power.rgb * from[k];
            }
            continue;
        }

        vec3 to_light = light.position.xyz - p;
        float d2 = dot(to_light, to_light);
        float dist = sqrt(d2);
        vec3 l = to_light / max(dist, 1e-30);
        float cos_x = dot(n, l);
        if (cos_x <= 0.0) continue;
        // Clamp the 1/d^2 singularity at a quarter texel: a texel touching an emitter averages
        // over its own extent, which a point sample cannot resolve.
        float inv_d2 = 1.0 / max(d2, 0.0625 * texel_size * texel_size);
        float factor;
        if (kind == LIGHT_AREA_SAMPLE) {
            float cos_y = dot(light.axis.xyz, -l);
            if (light.shadow.w != 0u) cos_y = abs(cos_y);
            if (cos_y <= 0.0) continue;
            factor = cos_y * inv_d2;
        } else {
            factor = inv_d2 * cone(light, dot(light.axis.xyz, -l)) * range_window(light, dist);
            if (factor <= 0.0) continue;
        }

        vec3 lookup_point = p + l * min(lift, 0.5 * dist);
        vec3 d = to_light_frame(light, lookup_point - light.position.xyz);
        uint face = cube_face_of(d);
        if (((light.shadow.z >> face) & 1u) == 0u) continue;
        vec4 clip = cube_clip(d, face, light.frame_u.w);
        uvec2 pixel = map_pixel(clip.xy / clip.w, resolution);
        float stored = stored_distance(light.shadow.x + (face * resolution + pixel.y) * resolution + pixel.x);
        float lookup_distance = length(d);
        float pixel_world = lookup_distance * 2.0 / float(resolution);
        // The receiver's plane along the pixel's centre ray: t = n.(q - light) / n.ray.
        vec3 ray = normalize(cube_direction(pixel_center_ndc(pixel, resolution), face));
        float facing = dot(to_light_frame(light, n), ray);
        float plane = facing < -1e-6 ? dot(to_light_frame(light, n), d) / facing : lookup_distance;
        float limit = MAX_SLOPE * pixel_world;
        float receiver = clamp(plane, lookup_distance - limit, lookup_distance + limit);
        float bias = pixel_world * (lp.bias.x + lp.bias.y * slope(cos_x));
        if (receiver > stored + bias) continue;
        sum += light.power.rgb * cos_x * factor;
        if (directional) {
            sh_integral += light.power.rgb * factor;
            for (uint k = 0u; k < 3u; ++k) sh_vector[k] += light.power.rgb * (factor * l[k]);
        }
    }
    direct[texel] += vec4(sum / PI, 0.0);
    if (directional) {
        add_to_sh(texel, sh_integral * SH_Y00, sh_vector[0] * SH_Y1, sh_vector[1] * SH_Y1,
            sh_vector[2] * SH_Y1);
    }
}
