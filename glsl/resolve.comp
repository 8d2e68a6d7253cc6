#version 460
// Resolve, one invocation per light-map texel, after all tiles of a direction exchanged.
//
// 1. Folds this direction's sums into the irradiance estimate that later lookups read: an
//    exponential moving average of radiance sums and fragment counts (decay pc.environment.w),
//    whose ratio is the cosine-weighted mean of gathered radiance, i.e. E / pi. Forgetting
//    old directions lets each bounce reach the lookups within a few directions, instead of
//    the 1/n weight the plain running mean gives it (the bias of the paper's eq. 1).
// 2. After the burn-in (PASS_ACCUMULATE), adds the sums to the output accumulators with
//    Kahan compensation, in a fixed order per texel, so long bakes keep their precision.
// Nothing happens when a tile overflowed: the host redoes the whole direction.
#include "bake.glsl"

layout(local_size_x = WORKGROUP_SIZE) in;

void main() {
    uint texel = gl_GlobalInvocationID.x;
    if (texel >= pc.pass_info.x || status[0] != 0u) {
        return;
    }
    uint count = direction_lo[4u * texel + 3u];
    if (count == 0u) {
        return;
    }
    float bits = float(int(pc.pass_info.z));
    vec3 high = vec3(direction_hi[4u * texel], direction_hi[4u * texel + 1u], direction_hi[4u * texel + 2u]);
    vec3 low = vec3(direction_lo[4u * texel], direction_lo[4u * texel + 1u], direction_lo[4u * texel + 2u]);
    vec3 sum = high * exp2(32.0 - bits) + low * exp2(-bits);
    // Importance-sampled directions count by their weight (1 for uniform ones), in the
    // radiance sums and the fragment counts alike, so the ratio stays exact for constant
    // incident radiance.
    vec4 direction_sample = vec4(sum, float(count)) * pc.forward.w;

    // Lookups stand for the light a texel sends to whoever sees it, and no line reaches the
    // part of a texel hidden inside closed geometry (a floor texel half under a block): its
    // fragments look at back faces and gather nothing. So the lookups' mean leaves them out
    // (their radiance is 0; only their count goes), where the output keeps them, as the
    // texel's mean over its whole footprint. With them in, a floor texel at a block's foot
    // lent the block's lowest row half its bounced light (5-11 % dark on the Cornell box).
    float hidden = float(direction_hi[4u * texel + 3u]);
    vec4 lookup_sample = vec4(sum, float(count) - hidden) * pc.forward.w;
    estimate[texel] = estimate[texel] * pc.environment.w + lookup_sample;

    if ((pc.pass_info.y & PASS_ACCUMULATE) != 0u) {
        vec4 s = accum_sum[texel];
        precise vec4 y = direction_sample - accum_comp[texel];
        precise vec4 t = s + y;
        precise vec4 c = (t - s) - y;
        accum_comp[texel] = c;
        accum_sum[texel] = t;
        if ((pc.pass_info.y & PASS_ODD_HALF) != 0u) {
            accum_half[texel] += direction_sample;
        }
    }
}
