#version 460
// Radiance exchange (Hermes et al. 2010; the seed paper's section 2.2), gather pass: one
// invocation per fragment of the current tile, after the line pass (lines.comp) has paired
// each fragment with the one it gathers from along its line (its source, in
// BINDING_LINE_WORK).
//
// A receiver gathers its source's outgoing radiance (emission + albedo * current irradiance
// estimate / pi, where the estimate includes the direct pass's light and emission is left
// out when the direct pass already sampled the emitters) when the source's front faces
// back, its emission alone when it is double-sided, nothing when its back faces us; or the
// sky (the line pass looked it up) when nothing lies in front. A source without a light
// map (texel NO_TEXEL) sends its emission alone.
//
// Each gathered radiance goes into the receiving texel's per-direction sum as 64-bit fixed
// point, so the total does not depend on the order in which invocations add, and the same
// seed gives bit-identical light maps.
//
// The MEASURE_TRANSPORT variant also sums the transport the burn-in follows (see
// measure_transport); the plain stage leaves that code out, as its mere presence slowed the
// exchange by 60 % on lavapipe.
//
// The TOUCHED_LIST variant also lists the texels the direction deposits into, for a resolve
// that visits only those (resolve.comp); the host takes it where texels far outnumber the
// bundle's pixels, as its atomics slowed the exchange by about 10 % where most texels are
// reached anyway.
// variant: MEASURE_TRANSPORT
// variant: TOUCHED_LIST
// variant: MEASURE_TRANSPORT+TOUCHED_LIST
// variant: TEXEL_ADDRESSES
// variant: TOUCHED_LIST+TEXEL_ADDRESSES
// variant: MEASURE_TRANSPORT+TEXEL_ADDRESSES
// variant: MEASURE_TRANSPORT+TOUCHED_LIST+TEXEL_ADDRESSES
#include "bake.glsl"
#include "dispatch.glsl"
#include "fragment.glsl"

layout(local_size_x = WORKGROUP_SIZE) in;

// E / pi at the texel as lookups see it: the bundles' running estimate plus the direct
// pass's light-sampled part (zero when no direct pass ran).
vec3 irradiance_estimate(uint texel) {
    vec4 e = estimate[texel];
    vec3 bundles = e.w > 0.0 ? e.xyz / e.w : vec3(0.0);
    if ((pc.pass_info.y & PASS_DIRECT_LIGHT) != 0u) {
        return bundles + direct[texel].rgb;
    }
    return bundles;
}

// Radiance that `source` sends along the line towards `receiver`, which looks at it. (What
// `surface_emission` and `surface_albedo` give, with each word of the material loaded once:
// lavapipe loads from a storage buffer lane by lane, so each load is a loop.)
// `back_face`: the receiver sees the source's back side and it is not double-sided, i.e. it
// looks into a closed object (a floor under a block) or behind a one-sided surface.
vec3 radiance_towards(Fragment receiver, Fragment source, out bool back_face) {
    uint material = source.flags >> FRAGMENT_MATERIAL_SHIFT;
    vec4 base = materials[2u * material]; // albedo, flags
    uint flags = uint(base.w);
    // Emitters the direct pass sampled reach receivers through light sampling; the
    // emission of the others is loaded only for them (cheap where no lane has one).
    vec3 emission = vec3(0.0);
    if ((flags & MATERIAL_CARRIED_EMISSION) != 0u) {
        emission = materials[2u * material + 1u].rgb;
        if ((flags & MATERIAL_TEXTURED_EMISSION) != 0u && source.texel != NO_TEXEL) {
            emission = texel_emission[source.texel].rgb;
        }
    }
    back_face = false;
    if (faces_camera(source) != faces_camera(receiver)) {
        // A surface without a light map keeps no irradiance: it reflects nothing.
        if (source.texel == NO_TEXEL) {
            return emission;
        }
        vec3 albedo = base.rgb;
        if ((flags & MATERIAL_TEXTURED_ALBEDO) != 0u) {
            albedo = texel_albedo[source.texel].rgb;
        }
        return emission + albedo * irradiance_estimate(source.texel);
    }
    if ((flags & MATERIAL_DOUBLE_SIDED) != 0u) {
        return emission;
    }
    back_face = true;
    return vec3(0.0);
}

// `value` x `scale` as 64-bit fixed point: its (low, high) 32-bit words. The host picks the
// scale so that the largest possible sum stays below 2^63.
uvec2 fixed_point(float value, float scale) {
    float x = min(max(value, 0.0) * scale, 9.2e18);
    float high = floor(x * (1.0 / 4294967296.0));
    float low = x - high * 4294967296.0; // exact: both are multiples of x's ulp
    return uvec2(uint(min(low + 0.5, 4294967295.0)), uint(high));
}

// Adds `radiance` to the texel's fixed-point sum for this direction, and counts the fragment;
// one that looks at a back face is counted a second time, as hidden (see resolve.comp).
void deposit(uint texel, vec3 radiance, bool hidden) {
    float scale = exp2(float(int(pc.pass_info.z))); // signed: bright scenes count coarser
    for (uint c = 0u; c < 3u; ++c) {
        uvec2 words = fixed_point(radiance[c], scale);
        uint high_bits = words.y;
        if (words.x != 0u) { // a black channel (a back face, a dark sky) adds nothing
            uint old = atomicAdd(direction_lo[4u * texel + c], words.x);
            if (old + words.x < old) {
                high_bits += 1u; // carry out of the low word
            }
        }
        if (high_bits != 0u) {
            atomicAdd(direction_hi[4u * texel + c], high_bits);
        }
    }
#ifdef TOUCHED_LIST
    if (atomicAdd(direction_lo[4u * texel + 3u], 1u) == 0u) {
        // The texel's first fragment this direction: list it for the resolve, and widen
        // the resolve's dispatch when it starts a new workgroup.
        uint index = atomicAdd(touched[3], 1u);
        touched[TOUCHED_HEADER_WORDS + index] = texel;
        // Past the device's workgroup limit (pc.pass_info.w) each invocation of the
        // resolve takes several texels instead.
        if (index % WORKGROUP_SIZE == 0u) {
            atomicMax(touched[0], min(index / WORKGROUP_SIZE + 1u, pc.pass_info.w));
        }
    }
#else
    atomicAdd(direction_lo[4u * texel + 3u], 1u);
#endif
    if (hidden) {
        atomicAdd(direction_hi[4u * texel + 3u], 1u);
    }
}

// What arrives from where nothing is in front, for receivers that face the camera (they
// look back along the bundle) and for those that face away (they look along it), as the
// line pass looked it up for the whole bundle.
struct Sky {
    vec3 facing_camera;
    vec3 facing_away;
};

Sky sky_of_bundle() {
    vec3 facing_camera, facing_away;
    for (uint c = 0u; c < 3u; ++c) {
        facing_camera[c] = uintBitsToFloat(line_work[LINE_WORK_SKY_FACING_CAMERA + c]);
        facing_away[c] = uintBitsToFloat(line_work[LINE_WORK_SKY_FACING_AWAY + c]);
    }
    return Sky(facing_camera, facing_away);
}

#ifdef MEASURE_TRANSPORT
// The measured transport: over this direction's receivers, the reflected light they gather
// (albedo x the source's lookup) against their own lookups. In a closed furnace of albedo
// rho the ratio is rho; where no gathered light comes off a lit surface (a convex object
// under the sky) it is 0: the rate at which bounces still change the lookups, which the
// host's burn-in follows (src/bake/update.rs). Summed per invocation, then into slots.
vec3 transport_reflected = vec3(0.0);
vec3 transport_lookup = vec3(0.0);

void measure_transport(Fragment receiver, bool has_source, Fragment source) {
    transport_lookup += irradiance_estimate(receiver.texel);
    if (has_source && source.texel != NO_TEXEL && faces_camera(source) != faces_camera(receiver)) {
        uint material = source.flags >> FRAGMENT_MATERIAL_SHIFT;
        transport_reflected += surface_albedo(material, source.texel) * irradiance_estimate(source.texel);
    }
}

// Adds `value` to the 64-bit fixed-point status sum at words (low, low + 1), as deposit does.
void add_to_status(uint low_word, float value) {
    uvec2 words = fixed_point(value, exp2(float(int(pc.pass_info.z) - TRANSPORT_HEADROOM_BITS)));
    uint high_bits = words.y;
    uint old = atomicAdd(status[low_word], words.x);
    if (old + words.x < old) {
        high_bits += 1u;
    }
    if (high_bits != 0u) {
        atomicAdd(status[low_word + 1u], high_bits);
    }
}

// Adds this invocation's transport sums to one of TRANSPORT_SLOTS copies (by workgroup),
// which the host adds up: no workgroup reduction and its barriers, and little contention
// on one address.
// A receiver whose own lookup is still 0 (its texel not reached yet) may gather reflected
// light all the same, which counts.
void flush_transport() {
    if (transport_lookup == vec3(0.0) && transport_reflected == vec3(0.0)) {
        return;
    }
    uint slot = STATUS_TRANSPORT + TRANSPORT_SLOT_WORDS * (gl_WorkGroupID.x % TRANSPORT_SLOTS);
    for (uint c = 0u; c < 3u; ++c) {
        add_to_status(slot + 2u * c, transport_reflected[c]);
        add_to_status(slot + 6u + 2u * c, transport_lookup[c]);
    }
}
#endif

// Only fragments of the instances this window serves deposit; the others are here as
// sources and occluders (their texels take their estimate from another window, or they have
// none: the host never marks those depositing, and NO_TEXEL guards the writes regardless).
void gather(Fragment receiver, bool has_source, Fragment source, Sky sky) {
    if ((receiver.flags & FRAGMENT_DEPOSITS) == 0u || receiver.texel == NO_TEXEL) {
        return;
    }
    vec3 radiance;
    bool hidden = false;
    if (has_source) {
        radiance = radiance_towards(receiver, source, hidden);
    } else {
        radiance = faces_camera(receiver) ? sky.facing_camera : sky.facing_away;
    }
    deposit(receiver.texel, radiance, hidden);
#ifdef MEASURE_TRANSPORT
    measure_transport(receiver, has_source, source);
#endif
}

void main() {
    uint index = invocation_index();
    if (index >= line_work[LINE_WORK_FRAGMENTS]) {
        return;
    }
    Fragment receiver = unpack(nodes[index]);
    uint source_node = line_work[LINE_WORK_HEADER_WORDS + index];
    if (source_node == SOURCE_UNSURE) {
        return; // the line pass could not place it in its line (fragment.glsl, order_unsure)
    }
    bool has_source = source_node != LIST_END;
    Fragment source = unpack(nodes[has_source ? source_node : index]);
    gather(receiver, has_source, source, sky_of_bundle());
#ifdef MEASURE_TRANSPORT
    flush_transport();
#endif
}
