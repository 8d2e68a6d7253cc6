#version 460
// Resolve, after all tiles of a direction exchanged: one invocation per light-map texel,
// or, in the TOUCHED_LIST variant, per texel that this direction's exchange deposited into
// (BINDING_TOUCHED; the exchange sizes the dispatch too). Visiting every texel costs 8-10 ns
// per texel per direction on lavapipe whether or not the direction reached it, half the GPU
// time at 4M texels; the host takes the variant where texels far outnumber the bundle's
// pixels. A texel the direction missed keeps its estimate as it is, so skipping it changes
// nothing.
//
// 1. Folds this direction's sums into the irradiance estimate that later lookups read: an
//    exponential moving average of radiance sums and fragment counts, whose ratio is the
//    cosine-weighted mean of gathered radiance, i.e. E / pi. Each direction adds with a
//    weight (pc.environment.w) that grows by 1/decay a direction and old sums are never
//    scaled, so a texel forgets per direction, also over the directions that miss it
//    (src/bake/update.rs, Forgetting; the host rescales between epochs). Forgetting
//    old directions lets each bounce reach the lookups within a few directions, instead of
//    the 1/n weight the plain running mean gives it (the bias of the paper's eq. 1). Not
//    under PASS_FREEZE_LOOKUPS: the lookups' bias probe runs its directions against fixed
//    lookups (src/bake/lookup_bias.rs).
// 2. After the burn-in (PASS_ACCUMULATE), adds the sums to the output accumulators with
//    Kahan compensation, in a fixed order per texel, so long bakes keep their precision.
// 3. TOUCHED_LIST: clears the texel's sums for the next direction, also when a tile
//    overflowed (without the variant the host clears every texel's sums per direction).
// Nothing is folded when a tile overflowed: the host redoes the whole direction.
// variant: TOUCHED_LIST
// variant: TEXEL_ADDRESSES
// variant: TOUCHED_LIST+TEXEL_ADDRESSES
#include "bake.glsl"
#include "dispatch.glsl"

layout(local_size_x = WORKGROUP_SIZE) in;

// This direction's sums of `texel`: the low words of R, G, B and the fragment count.
uvec4 low_words_of(uint texel) {
    uint b = 4u * texel;
    return uvec4(direction_lo[b], direction_lo[b + 1u], direction_lo[b + 2u], direction_lo[b + 3u]);
}

// The high words of R, G, B, and the count of hidden fragments (see below).
uvec4 high_words_of(uint texel) {
    uint b = 4u * texel;
    return uvec4(direction_hi[b], direction_hi[b + 1u], direction_hi[b + 2u], direction_hi[b + 3u]);
}

// Directional maps: all of a texel's fragments this direction lie on one line direction and
// gathered from the side its surface faces, so their radiance sum `gathered` arrived from
// `from` = -forward or +forward. Lines cross a texel in proportion to |cos| to its normal,
// so the sum counts cos-weighted radiance; divided by |cos| (and times pi, the mean of 1/cos
// over those lines relative to the count the output divides by) it is the unweighted
// integral of L over the hemisphere, whose L1 projection the maps hold
// (src/bake/directional.rs). Lines within 0.06 degrees of the surface are left out: fewer
// than one in a million, and their 1/cos would dominate a texel's sums.
void add_direction_to_sh(uint texel, vec3 gathered) {
    vec3 normal = texel_normal[texel].xyz;
    float c = dot(normal, pc.forward.xyz);
    if (abs(c) < 1e-3) {
        return;
    }
    vec3 from = c < 0.0 ? -pc.forward.xyz : pc.forward.xyz;
    add_directional(texel, from, gathered * (3.14159265358979 / abs(c)));
}

// Folds `texel`'s sums of this direction into its estimate and the accumulators.
void fold(uint texel, uvec4 low_words, uvec4 high_words) {
    uint count = low_words.w;
    float bits = float(int(pc.pass_info.z));
    vec3 high = vec3(high_words.xyz);
    vec3 low = vec3(low_words.xyz);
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
    float hidden = float(high_words.w);
    vec4 lookup_sample = vec4(sum, float(count) - hidden) * pc.forward.w;
    if ((pc.pass_info.y & PASS_FREEZE_LOOKUPS) == 0u) {
        estimate[texel] += lookup_sample * pc.environment.w;
    }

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
        if ((pc.pass_info.y & PASS_DIRECTIONAL) != 0u) {
            add_direction_to_sh(texel, direction_sample.rgb);
        }
    }
}

void main() {
#ifdef TOUCHED_LIST
    // One listed texel per invocation, or several where the list outgrew the dispatch (the
    // exchange caps its workgroup count at the device's limit).
    uint stride = gl_NumWorkGroups.x * WORKGROUP_SIZE;
    for (uint slot = gl_GlobalInvocationID.x; slot < touched[3]; slot += stride) {
        uint texel = touched[TOUCHED_HEADER_WORDS + slot];
        uvec4 low_words = low_words_of(texel);
        uvec4 high_words = high_words_of(texel);
        for (uint w = 0u; w < 4u; ++w) {
            direction_lo[4u * texel + w] = 0u;
            direction_hi[4u * texel + w] = 0u;
        }
        if (status[0] == 0u) {
            fold(texel, low_words, high_words);
        }
    }
#else
    uint texel = invocation_index();
    if (texel >= pc.pass_info.x || status[0] != 0u || direction_lo[4u * texel + 3u] == 0u) {
        return;
    }
    fold(texel, low_words_of(texel), high_words_of(texel));
#endif
}
