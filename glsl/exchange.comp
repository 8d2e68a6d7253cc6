#version 460
// Radiance exchange (Hermes et al. 2010; the seed paper's section 2.2), one invocation per
// bundle pixel of the current tile.
//
// The pixel's fragments, sorted by depth, are the successive surface points along one line
// of the bundle. Each fragment gathers from its neighbour on the side its front face looks
// at: the neighbour's outgoing radiance (emission + albedo * current irradiance estimate /
// pi, where the estimate includes the direct pass's light and emission is left out when
// the direct pass already sampled the emitters) when the neighbour's front faces back, its
// emission alone when it is double-sided,
// nothing when its back faces us; or the environment when nothing lies in front. A
// neighbour without a light map (texel NO_TEXEL) sends its emission alone. One
// traversal serves both line orientations, +w and -w.
//
// Each gathered radiance goes into the receiving texel's per-direction sum as 64-bit fixed
// point, so the total does not depend on the order in which invocations add (the lists are
// sorted with a total order, too), and the same seed gives bit-identical light maps.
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

layout(local_size_x = WORKGROUP_SIZE) in;

// Three words: the sort moves and compares these in a private array, which lavapipe keeps
// in scratch memory, so the tolerance is decoded from `flags` where it is needed.
struct Fragment {
    float depth; // relative to the window's depth centre, in units of its depth range
    uint texel;
    uint flags;  // FRAGMENT_* bits, tolerance code, material << FRAGMENT_MATERIAL_SHIFT
};

Fragment unpack(uvec4 node) {
    return Fragment(uintBitsToFloat(node.x), node.y, node.z);
}

// How far `depth` may be from the surface's (glsl/bundle.frag encodes it).
float tolerance(Fragment f) {
    uint code = (f.flags >> FRAGMENT_TOLERANCE_SHIFT) & ((1u << FRAGMENT_TOLERANCE_BITS) - 1u);
    return exp2(float(code) * 0.25 - 64.0);
}

bool faces_camera(Fragment f) {
    return (f.flags & FRAGMENT_FACES_CAMERA) != 0u;
}

// Total order, so that coplanar fragments sort the same every time: depth; at equal depth
// the fragment facing the camera first (see the zero-thickness pass in main); then texel
// and flags.
bool before(Fragment a, Fragment b) {
    if (a.depth != b.depth) return a.depth < b.depth;
    if (faces_camera(a) != faces_camera(b)) return faces_camera(a);
    if (a.texel != b.texel) return a.texel < b.texel;
    return a.flags < b.flags;
}

// Two fragments whose depths are within both their tolerances may lie on one plane: two
// triangles rasterized on the same plane interpolate depths that differ by a few ulps. Each
// fragment's tolerance follows the magnitudes its depth was computed from (bundle.frag), not
// the scene's extent: a fixed fraction of the depth range (2^-20 once) grew past a 1 cm gap
// under a box on a 10 km ground, which then swapped with the ground and gathered from below.
bool coincide(Fragment a, Fragment b) {
    return abs(a.depth - b.depth) <= tolerance(a) + tolerance(b);
}

// Two fragments on back-to-back surfaces: their texels' normals are opposite. (A line that
// grazes a room's concave edge also meets an away-facing and then a camera-facing fragment
// within the tolerance, but on surfaces at an angle; that pair must keep its order.) A
// surface without a light map has no texel normal; opposite facings within the tolerance
// are then taken as back to back, the common case (a thin wall, an object resting on a
// floor), as its texel normals would say.
bool back_to_back(Fragment a, Fragment b) {
    if (a.texel == NO_TEXEL || b.texel == NO_TEXEL) {
        return true;
    }
    return dot(texel_normal[a.texel].xyz, texel_normal[b.texel].xyz) < -0.9;
}

// `neighbour` is a copy of `receiver`'s surface along the line (a duplicated face, a decal):
// same facing, coincident, and (where both have texels) the same normal; the same angle test
// as `back_to_back`, so that a line grazing a concave edge between two faces that both look
// at the camera keeps them apart. The receiver then looks past it: whichever of the twins
// sorts behind would otherwise gather from its twin's back side, nothing (21 % of the
// energy of an albedo-0.5 furnace with one doubled wall), where it should receive what the
// front one does.
bool twins(Fragment receiver, Fragment neighbour) {
    if (faces_camera(receiver) != faces_camera(neighbour) || !coincide(receiver, neighbour)) {
        return false;
    }
    if (receiver.texel == NO_TEXEL || neighbour.texel == NO_TEXEL) {
        return true;
    }
    return dot(texel_normal[receiver.texel].xyz, texel_normal[neighbour.texel].xyz) > 0.9;
}

// E / pi at the texel as lookups see it: the bundles' running estimate plus the direct
// pass's light-sampled part (zero when no direct pass ran).
vec3 irradiance_estimate(uint texel) {
    vec4 e = estimate[texel];
    return (e.w > 0.0 ? e.xyz / e.w : vec3(0.0)) + direct[texel].rgb;
}

// Radiance that `source` sends along the line towards `receiver`, which looks at it. (What
// `surface_emission` and `surface_albedo` give, with each word of the material loaded once:
// lavapipe loads from a storage buffer lane by lane, so each load is a loop.)
// `back_face`: the receiver sees the source's back side and it is not double-sided, i.e. it
// looks into a closed object (a floor under a block) or behind a one-sided surface.
vec3 radiance_towards(Fragment receiver, Fragment source, out bool back_face) {
    uint material = source.flags >> FRAGMENT_MATERIAL_SHIFT;
    vec4 base = materials[2u * material];       // albedo, flags
    vec4 light = materials[2u * material + 1u]; // emission, sampled by the direct pass
    uint flags = uint(base.w);
    // Emitters the direct pass sampled (w = 1) reach receivers through light sampling.
    vec3 emission = vec3(0.0);
    if (light.w == 0.0) {
        emission = light.rgb;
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
// look back along the bundle) and for those that face away (they look along it). The same
// for every line of the bundle, so each invocation looks it up once, outside the list walk.
struct Sky {
    vec3 facing_camera;
    vec3 facing_away;
};

Sky environment_of_bundle() {
    if ((pc.pass_info.y & PASS_ENVIRONMENT_MAP) == 0u) {
        return Sky(pc.environment.rgb, pc.environment.rgb);
    }
    vec3 forward = pc.forward.xyz;
    return Sky(environment_map_radiance(-forward), environment_map_radiance(forward));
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
void flush_transport() {
    if (transport_lookup == vec3(0.0)) {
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

// Exchanges along the line of bundle pixel `pixel`; returns the fragment pairs it counted.
uint exchange_line(uint pixel, Sky sky) {
    Fragment sorted[SORTED_LIST_CAPACITY];
    uint n = 0u;
    uint node = heads[pixel];
    while (node != LIST_END && n < SORTED_LIST_CAPACITY) {
        uvec4 raw = nodes[node];
        Fragment f = unpack(raw);
        uint j = n;
        while (j > 0u && before(f, sorted[j - 1u])) {
            sorted[j] = sorted[j - 1u];
            j--;
        }
        sorted[j] = f;
        n++;
        node = raw.w;
    }

    if (node == LIST_END) {
        // A zero-thickness wall is two back-to-back faces at the same depth. Read as the two
        // sides of a thin slab, the face that looks at the camera comes first and the one
        // that looks away second, so each gathers from its own side; in the other order each
        // would gather from the other one (they face each other), and light would cross the
        // wall. After the exact sort, move each camera-facing fragment in front of
        // back-to-back away-facing ones within the tolerance; the input is the uniquely
        // sorted list, so the result is still independent of list order. (Inline: passing
        // the array to a function copies it in and out, which doubled the pass's time.)
        for (uint i = 1u; i < n; ++i) {
            uint j = i;
            while (j > 0u && faces_camera(sorted[j]) && !faces_camera(sorted[j - 1u])
                    && coincide(sorted[j], sorted[j - 1u])
                    && back_to_back(sorted[j], sorted[j - 1u])) {
                Fragment t = sorted[j];
                sorted[j] = sorted[j - 1u];
                sorted[j - 1u] = t;
                j--;
            }
        }
        // Each fragment gathers from the nearest fragment on its side that is not a twin.
        // One walk and one gather for both facings: lavapipe runs the invocations of a SIMD
        // group in lockstep, so two branches that each gather ran both gathers (and their
        // atomics) for every fragment, half of them masked off.
        for (uint i = 0u; i < n; ++i) {
            Fragment f = sorted[i];
            // Sorted positions shifted by one, so that 0 is "in front of the first" and
            // n + 1 "behind the last": the neighbour is sorted[k - 1].
            bool toward_camera = faces_camera(f);
            uint k = toward_camera ? i : i + 2u;
            while (k > 0u && k <= n && twins(f, sorted[k - 1u])) {
                k = toward_camera ? k - 1u : k + 1u;
            }
            bool has_source = k > 0u && k <= n;
            gather(f, has_source, sorted[has_source ? k - 1u : i], sky);
        }
#ifdef MEASURE_TRANSPORT
        flush_transport();
#endif
        return max(n, 1u) - 1u;
    }

    // Deep list: for each fragment, find its neighbour by scanning the whole list, passing
    // over its twins as the sorted walk does. Only exactly equal depths get the
    // zero-thickness order here (through `before`).
    uint count = 0u;
    for (uint a = heads[pixel]; a != LIST_END; a = nodes[a].w) {
        Fragment f = unpack(nodes[a]);
        bool toward_camera = faces_camera(f);
        bool found = false;
        Fragment best = f;
        for (uint b = heads[pixel]; b != LIST_END; b = nodes[b].w) {
            if (b == a) continue;
            Fragment g = unpack(nodes[b]);
            bool candidate = toward_camera ? before(g, f) : before(f, g);
            if (!candidate || twins(f, g)) continue;
            bool closer = toward_camera ? before(best, g) : before(g, best);
            if (!found || closer) {
                best = g;
                found = true;
            }
        }
        gather(f, found, best, sky);
        count++;
    }
#ifdef MEASURE_TRANSPORT
    flush_transport();
#endif
    return count - 1u;
}

void main() {
    uint pixel = invocation_index();
    if (pixel >= pc.tile.x * pc.tile.y) {
        return;
    }
    if (counters[pc.tile.z] > pc.tile.w) {
        // Some fragments of this tile were dropped: results would be wrong, so write
        // nothing and tell the host, which retries the direction with more room.
        if (pixel == 0u) {
            atomicOr(status[0], 1u);
        }
        return;
    }
    uint pairs = exchange_line(pixel, environment_of_bundle());
    if (pairs != 0u) {
        atomicAdd(status[1], pairs);
    }
}
