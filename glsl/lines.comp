#version 460
#extension GL_EXT_control_flow_attributes : require
// Line pass of the radiance exchange, one invocation per bundle pixel of the current tile:
// orders the pixel's fragments along its line and pairs each with the fragment it gathers
// from (its source, in BINDING_LINE_WORK), for the gather pass (exchange.comp), which then runs once per
// fragment.
//
// The pixel's fragments, sorted by depth, are the successive surface points along one line
// of the bundle. Each fragment gathers from its neighbour on the side its front face looks
// at, passing over copies of its own surface (`twins`); one with nothing there takes the
// sky. Zero-thickness walls are ordered so that each side gathers from its own side (see
// the zero-thickness pass below). A fragment whose order against a neighbour the raster
// cannot vouch for (fragment.glsl, `order_unsure`: two faces at an angle, closer than the
// rasterizer's vertex snapping could move their depths) gets SOURCE_UNSURE and deposits
// nothing.
//
// Why two passes. Most lines hold a few fragments (2.1 on average on the Cornell box at 512²,
// counting only lines that hold any), and half the pixels none. Walking them per pixel
// and gathering there ran every SIMD group's gathers, loads and atomics as many times as
// its longest line (lavapipe runs the invocations of a group in lockstep and executes both
// sides of every branch, masked), so most lanes idled through the costliest part; and a
// private sort array costs lavapipe scratch memory in every invocation that declares it.
// Here a short line is sorted in registers, without branches, and the gathers run once
// per fragment, every lane busy.
//
// The plain stage takes lines of up to SHORT_LINE fragments of which no two coincide: their
// order is the exact depth order, and each fragment's source is its neighbour. It lists the
// others (longer lines, zero-thickness walls, duplicated faces) for the LONG_LINES variant,
// dispatched after it over those lines only, which keeps the general rules and the array.
//
// Both write one source per fragment, from the sorted (total) order, so the pairs do not
// depend on the order the raster appended the fragments in; the gather pass sums them in
// fixed point, so a seed gives bit-identical light maps.
// variant: TEXEL_ADDRESSES
// variant: LONG_LINES
// variant: LONG_LINES+TEXEL_ADDRESSES
#include "bake.glsl"
#include "dispatch.glsl"
#include "fragment.glsl"

layout(local_size_x = WORKGROUP_SIZE) in;

// Hands the gather pass the source of the fragment at list node `node`: list node
// `source`, or LIST_END for none.
void pair(uint node, uint source) {
    line_work[LINE_WORK_HEADER_WORDS + node] = source;
}

// Adds a line's pairs of successive fragments to the status count the bench reports.
void count_pairs(uint fragments) {
    if (fragments > 1u) {
        atomicAdd(status[1], fragments - 1u);
    }
}

#ifndef LONG_LINES
// What arrives from where nothing is in front, for receivers that face the camera (they
// look back along the bundle) and for those that face away (they look along it): the same
// for every line of the bundle, so it is looked up once per tile, for the gather pass.
void write_sky() {
    vec3 facing_camera = pc.environment.rgb;
    vec3 facing_away = pc.environment.rgb;
    if ((pc.pass_info.y & PASS_ENVIRONMENT_MAP) != 0u) {
        facing_camera = environment_map_radiance(-pc.forward.xyz);
        facing_away = environment_map_radiance(pc.forward.xyz);
    }
    for (uint c = 0u; c < 3u; ++c) {
        line_work[LINE_WORK_SKY_FACING_CAMERA + c] = floatBitsToUint(facing_camera[c]);
        line_work[LINE_WORK_SKY_FACING_AWAY + c] = floatBitsToUint(facing_away[c]);
    }
}

// The gather pass's size: one invocation per fragment of the tile (none after an
// overflow), in rows of at most the device's workgroup limit (pc.pass_info.w).
void write_gather_dispatch(bool overflowed) {
    uint fragments = overflowed ? 0u : counters[pc.tile.z];
    uint groups = (fragments + WORKGROUP_SIZE - 1u) / WORKGROUP_SIZE;
    uint x = min(groups, pc.pass_info.w);
    line_work[LINE_WORK_GATHER_GROUPS] = x;
    line_work[LINE_WORK_GATHER_GROUPS + 1u] = x == 0u ? 0u : (groups + x - 1u) / x;
    line_work[LINE_WORK_GATHER_GROUPS + 2u] = 1u;
    line_work[LINE_WORK_FRAGMENTS] = fragments;
}

// Lists `pixel` for the LONG_LINES pass, widening its dispatch when it starts a workgroup
// (capped at the device's limit; each invocation there then takes several lines).
void list_long_line(uint pixel) {
    uint index = atomicAdd(line_work[LINE_WORK_LONG_LINES], 1u);
    line_work[LINE_WORK_HEADER_WORDS + pc.tile.w + index] = pixel;
    if (index % WORKGROUP_SIZE == 0u) {
        atomicMax(line_work[LINE_WORK_LONG_GROUPS], min(index / WORKGROUP_SIZE + 1u, pc.pass_info.w));
    }
}

// `b` (node `nb`) moves in front of `a` (node `na`) if it sorts before it; empty slots
// (node LIST_END) sort last.
void order_pair(inout Fragment a, inout uint na, inout Fragment b, inout uint nb) {
    if (nb != LIST_END && (na == LIST_END || before(b, a))) {
        Fragment f = a;
        a = b;
        b = f;
        uint n = na;
        na = nb;
        nb = n;
    }
}

// A line of up to SHORT_LINE fragments, in registers: every index below is a constant once
// the loops are unrolled. Returns false, writing nothing, for a line this cannot take.
bool pair_short_line(uint pixel) {
    Fragment s[SHORT_LINE];
    uint id[SHORT_LINE];
    uint n = 0u;
    uint node = heads[pixel];
    [[unroll]] for (uint i = 0u; i < SHORT_LINE; ++i) {
        s[i] = Fragment(0.0, 0u, 0u);
        id[i] = LIST_END;
        if (node != LIST_END) {
            uvec4 raw = nodes[node];
            s[i] = unpack(raw);
            id[i] = node;
            node = raw.w;
            n = i + 1u;
        }
    }
    if (node != LIST_END) {
        return false;
    }
    // A sorting network for four (Knuth, TAOCP 5.3.4): with a total order, the same result
    // as any other sort.
    order_pair(s[0], id[0], s[1], id[1]);
    order_pair(s[2], id[2], s[3], id[3]);
    order_pair(s[0], id[0], s[2], id[2]);
    order_pair(s[1], id[1], s[3], id[3]);
    order_pair(s[1], id[1], s[2], id[2]);
    // With no two neighbours within their tolerances, no zero-thickness reordering or twin
    // applies (both need coinciding neighbours): the exact order stands, and each
    // fragment's source is its neighbour on the side it faces.
    bool coinciding = false;
    [[unroll]] for (uint i = 0u; i + 1u < SHORT_LINE; ++i) {
        coinciding = coinciding || (i + 1u < n && coincide(s[i], s[i + 1u]));
    }
    if (coinciding) {
        return false;
    }
    // A fragment whose order against either neighbour the raster cannot vouch for
    // (`order_unsure`) deposits nothing.
    bool unsure_in_front = false;
    [[unroll]] for (uint i = 0u; i < SHORT_LINE; ++i) {
        if (i < n) {
            uint next = min(i + 1u, SHORT_LINE - 1u);
            bool unsure_behind = i + 1u < n && order_unsure(s[i], s[next]);
            bool toward_camera = faces_camera(s[i]);
            uint in_front = i == 0u ? LIST_END : id[i - 1u];
            uint behind = i + 1u < n ? id[next] : LIST_END;
            uint source = toward_camera ? in_front : behind;
            pair(id[i], unsure_in_front || unsure_behind ? SOURCE_UNSURE : source);
            unsure_in_front = unsure_behind;
        }
    }
    count_pairs(n);
    return true;
}

void main() {
    uint pixel = invocation_index();
    if (pixel >= pc.tile.x * pc.tile.y) {
        return;
    }
    bool overflowed = counters[pc.tile.z] > pc.tile.w;
    if (pixel == 0u) {
        write_gather_dispatch(overflowed);
        write_sky();
    }
    if (overflowed) {
        // Some fragments of this tile were dropped: results would be wrong, so write
        // nothing and tell the host, which retries the direction with more room.
        if (pixel == 0u) {
            atomicOr(status[0], 1u);
        }
        return;
    }
    if ((pc.pass_info.y & PASS_ALL_LINES_LONG) != 0u || !pair_short_line(pixel)) {
        list_long_line(pixel);
    }
}
#else
// A line the plain stage listed: sorted in a private array up to SORTED_LIST_CAPACITY
// fragments, walked quadratically beyond.
void pair_long_line(uint pixel) {
    Fragment sorted[SORTED_LIST_CAPACITY];
    uint sorted_node[SORTED_LIST_CAPACITY];
    uint n = 0u;
    uint node = heads[pixel];
    while (node != LIST_END && n < SORTED_LIST_CAPACITY) {
        uvec4 raw = nodes[node];
        Fragment f = unpack(raw);
        uint j = n;
        while (j > 0u && before(f, sorted[j - 1u])) {
            sorted[j] = sorted[j - 1u];
            sorted_node[j] = sorted_node[j - 1u];
            j--;
        }
        sorted[j] = f;
        sorted_node[j] = node;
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
                uint tn = sorted_node[j];
                sorted_node[j] = sorted_node[j - 1u];
                sorted_node[j - 1u] = tn;
                j--;
            }
        }
        // Each fragment gathers from the nearest fragment on its side that is not a twin.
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
            bool unsure = (i > 0u && order_unsure(sorted[i - 1u], f))
                || (i + 1u < n && order_unsure(f, sorted[i + 1u]));
            pair(sorted_node[i], unsure ? SOURCE_UNSURE : has_source ? sorted_node[k - 1u] : LIST_END);
        }
        count_pairs(n);
        return;
    }

    // Deep list: for each fragment, find its neighbour by scanning the whole list, passing
    // over its twins as the sorted walk does. Only exactly equal depths get the
    // zero-thickness order here (through `before`).
    uint count = 0u;
    for (uint a = heads[pixel]; a != LIST_END; a = nodes[a].w) {
        Fragment f = unpack(nodes[a]);
        bool toward_camera = faces_camera(f);
        uint best_node = LIST_END;
        Fragment best = f;
        // The fragment's neighbours in the sorted order, for `order_unsure`.
        uint front_node = LIST_END;
        uint back_node = LIST_END;
        Fragment front = f;
        Fragment back = f;
        for (uint b = heads[pixel]; b != LIST_END; b = nodes[b].w) {
            if (b == a) continue;
            Fragment g = unpack(nodes[b]);
            if (before(g, f)) {
                if (front_node == LIST_END || before(front, g)) {
                    front = g;
                    front_node = b;
                }
            } else if (back_node == LIST_END || before(g, back)) {
                back = g;
                back_node = b;
            }
            bool candidate = toward_camera ? before(g, f) : before(f, g);
            if (!candidate || twins(f, g)) continue;
            bool closer = toward_camera ? before(best, g) : before(g, best);
            if (best_node == LIST_END || closer) {
                best = g;
                best_node = b;
            }
        }
        bool unsure = (front_node != LIST_END && order_unsure(front, f))
            || (back_node != LIST_END && order_unsure(f, back));
        pair(a, unsure ? SOURCE_UNSURE : best_node);
        count++;
    }
    count_pairs(count);
}

void main() {
    // One listed line per invocation, or several where the list outgrew the dispatch.
    uint stride = gl_NumWorkGroups.x * WORKGROUP_SIZE;
    for (uint slot = gl_GlobalInvocationID.x; slot < line_work[LINE_WORK_LONG_LINES]; slot += stride) {
        pair_long_line(line_work[LINE_WORK_HEADER_WORDS + pc.tile.w + slot]);
    }
}
#endif
