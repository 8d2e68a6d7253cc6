// Descriptor bindings and limits shared by every bake pass and by the Rust side.
// build.rs turns each `#define NAME value` line into `vk::shaders::shared::NAME`, so these
// numbers are written once. All bindings live in descriptor set 0.
#ifndef BINDINGS_GLSL
#define BINDINGS_GLSL

// Per bundle pixel of the current tile: index of the newest list node, or LIST_END.
#define BINDING_HEADS 0
// Linked-list nodes: uvec4(depth bits, texel, material << 1 | faces_camera, next).
#define BINDING_NODES 1
// One fragment counter per tile; values above the node capacity mean overflow.
#define BINDING_COUNTERS 2
// Per material: vec4(albedo, flags: MATERIAL_* bits as a float), vec4(emitted radiance, 1
// if the direct pass samples it, else 0). A textured material's albedo or emission is
// read per texel instead (BINDING_TEXEL_ALBEDO, BINDING_TEXEL_EMISSION).
#define BINDING_MATERIALS 3
// Per texel: vec4(EMA of gathered radiance sums, EMA of the counts of fragments that did not
// look at a back face); lookups read it.
#define BINDING_ESTIMATE 4
// Per texel, this direction: uint[4] low words of fixed-point R, G, B sums and the count.
#define BINDING_DIRECTION_LO 5
// Per texel, this direction: uint[4] high words of the R, G, B sums, then the count of
// fragments that looked at a back face (hidden inside closed geometry).
#define BINDING_DIRECTION_HI 6
// Per texel: vec4(sum of gathered radiance, sum of counts) over the accumulated directions.
#define BINDING_ACCUM_SUM 7
// Per texel: Kahan compensation of BINDING_ACCUM_SUM.
#define BINDING_ACCUM_COMPENSATION 8
// uint[0]: non-zero when some tile of this direction overflowed its node buffer; [1]: the
// fragment pairs; from STATUS_TRANSPORT on, the transport measure's fixed-point sums (the
// MEASURE_TRANSPORT variant of exchange.comp).
#define BINDING_STATUS 9
// Texel G-buffer, per texel: vec4(world position, world size of the texel).
#define BINDING_TEXEL_POSITION 10
// Texel G-buffer, per texel: vec4(front-face normal, 1 if covered else 0).
#define BINDING_TEXEL_NORMAL 11
// Per texel: vec4(E / pi of direct light from light samples, 0); the exchange adds it to
// the lookups (only reflected light of emitters then travels along bundles).
#define BINDING_DIRECT 12
// Light samples of the direct pass (struct Light in light.glsl).
#define BINDING_LIGHTS 13
// Shadow maps of one batch of light samples: uint bits of the nearest distance per pixel.
#define BINDING_SHADOW_MAPS 14
// Environment map: vec4(width, height, cos, sin of its rotation), then the lat-long texels
// row by row (rgb, 0), row 0 = zenith. Bound to a one-texel dummy without a map.
#define BINDING_ENVIRONMENT 15
// Height maps for displacement: float[0] = map count, then per map k at 1 + 3k: width,
// height, first value; values row by row (row 0 = v 0). A dummy 0 without any.
#define BINDING_HEIGHT_MAPS 16
// Preview renderer: per pixel, the nearest depth's bit pattern (reversed Z: larger is nearer).
#define BINDING_RENDER_DEPTH 17
// Preview renderer: per pixel, vec4(linear radiance, 1 where a surface was drawn).
#define BINDING_RENDER_COLOR 18
// Preview renderer: every light map's texels (vec4(E / pi, coverage)), in scene order.
#define BINDING_LIGHTMAP_TEXELS 19
// Per texel: vec4(sum of gathered radiance, sum of counts) over the odd accumulated
// directions only; against the whole sum it gives two half-bakes whose spread estimates
// the bake's own error.
#define BINDING_ACCUM_HALF 20
// Per texel: vec4(albedo, 0), the material's factor times its baseColorTexture's mean over
// the texel's footprint (src/scene/texture.rs). Read only for materials with
// MATERIAL_TEXTURED_ALBEDO; a one-entry dummy when no material is textured.
#define BINDING_TEXEL_ALBEDO 21
// Per texel: vec4(emitted radiance, 0), likewise from emissiveTexture, read only for
// materials with MATERIAL_TEXTURED_EMISSION.
#define BINDING_TEXEL_EMISSION 22
// Cut-outs (alphaMode MASK), uint words: per material a header of CUTOUT_HEADER_WORDS
// (cutout.glsl lays it out), then the alpha images as floats. A one-header dummy when no
// material is cut out; read only for materials with MATERIAL_CUTOUT.
#define BINDING_CUTOUTS 23
// The texels this direction's exchange deposited into, so the resolve visits only those:
// uint[0..3] the resolve's workgroup counts (x grows as texels are added; y = z = 1),
// [3] how many texels, then their indices (each once: added when its count leaves 0).
#define BINDING_TOUCHED 24
#define TOUCHED_HEADER_WORDS 4
// Stages compiled with TEXEL_ADDRESSES read the per-texel buffers (and the preview's
// light-map texels) by device address instead of at their bindings, so one buffer may pass
// maxStorageBufferRange (lavapipe: 128 MiB, 8M texels at 16 bytes): here, per TEXEL_SLOT_*
// below, the address of that buffer as uvec2 (low, high word). See src/gpu/texel_access.rs.
#define BINDING_TEXEL_ADDRESSES 25
// Directional maps (--directional sh-l1), per texel: vec4(rgb, 0) sums towards the L1
// spherical-harmonic projection of incident radiance, one buffer per basis function
// (Y00, then Y1 along x, y and z; src/bake/directional.rs). The resolve adds each accumulated
// direction's radiance there (PASS_DIRECTIONAL); before it, the direct pass its light samples
// (LIGHT_PASS_DIRECTIONAL). One-entry dummies when the bake makes no directional maps. The
// preview binds the finished maps' layers here (render.frag, when SurfacePush.target.z has
// bit 1).
#define BINDING_SH_L00 26
#define BINDING_SH_L1X 27
#define BINDING_SH_L1Y 28
#define BINDING_SH_L1Z 29
// Normal textures (glTF normalTexture) for the preview: the cut-outs' layout
// (CUTOUT_HEADER_WORDS a material, word 1 the texture's scale), then the images, rgb floats
// as stored (2 rgb - 1 is the tangent-space normal). Read only for MATERIAL_NORMAL_MAP.
#define BINDING_NORMAL_MAPS 30
// What the line pass (lines.comp) hands on, uint words. Per tile: [0..3) the gather
// pass's workgroup counts, [3] the fragments it takes (0 after an overflow); [4..7) the
// long-line pass's workgroup counts (x grows as lines are added), [7] how many long lines;
// [8..11) the sky's radiance for receivers facing the camera, [12..15) for those facing away
// (float bits). Then, from LINE_WORK_HEADER_WORDS, per list node its source for the gather
// pass (exchange.comp): the node its fragment gathers from, LIST_END where nothing lies in
// front; then, after the node capacity (Push.tile.w), the pixels of the long lines (up to
// a tile's pixels). (One buffer, as lavapipe allows 32 storage buffers per stage.)
#define BINDING_LINE_WORK 31
#define LINE_WORK_GATHER_GROUPS 0
#define LINE_WORK_FRAGMENTS 3
#define LINE_WORK_LONG_GROUPS 4
#define LINE_WORK_LONG_LINES 7
#define LINE_WORK_SKY_FACING_CAMERA 8
#define LINE_WORK_SKY_FACING_AWAY 12
#define LINE_WORK_HEADER_WORDS 16
#define BINDING_COUNT 32
#define TEXEL_SLOT_ESTIMATE 0
#define TEXEL_SLOT_DIRECTION_LO 1
#define TEXEL_SLOT_DIRECTION_HI 2
#define TEXEL_SLOT_ACCUM_SUM 3
#define TEXEL_SLOT_ACCUM_COMPENSATION 4
#define TEXEL_SLOT_ACCUM_HALF 5
#define TEXEL_SLOT_TEXEL_POSITION 6
#define TEXEL_SLOT_TEXEL_NORMAL 7
#define TEXEL_SLOT_DIRECT 8
#define TEXEL_SLOT_TOUCHED 9
#define TEXEL_SLOT_TEXEL_ALBEDO 10
#define TEXEL_SLOT_TEXEL_EMISSION 11
#define TEXEL_SLOT_LIGHTMAP_TEXELS 12
#define TEXEL_SLOT_SH_L00 13
#define TEXEL_SLOT_SH_L1X 14
#define TEXEL_SLOT_SH_L1Y 15
#define TEXEL_SLOT_SH_L1Z 16
#define TEXEL_SLOT_COUNT 17

#define LIST_END 0xffffffffu
// The source the line pass gives a fragment whose place in its line the raster cannot vouch
// for (lines.comp, `order_unsure`): it deposits nothing and counts for nothing. No node has
// this index (capacities stay far below it).
#define SOURCE_UNSURE 0xfffffffeu
// The texel of fragments of surfaces without a light map (a draw's first texel, with a 1x1
// map): they occlude and emit, but deposit nothing and keep no irradiance to reflect.
#define NO_TEXEL 0xffffffffu
// Counter slots, i.e. the most tiles one direction can be split into.
#define MAX_TILES 256
// Lines of up to SHORT_LINE fragments none of which coincide are ordered in registers by
// the line pass; the others go to its LONG_LINES variant, which sorts lists up to
// SORTED_LIST_CAPACITY long in a private array and walks longer ones quadratically.
#define SHORT_LINE 4
#define SORTED_LIST_CAPACITY 32
#define WORKGROUP_SIZE 64
// Faces of a light sample's shadow cube; the shadow raster draws this many instances a
// light sample (those outside its face mask are culled).
#define CUBE_FACES 6
// Light kinds (Light.axis.w).
#define LIGHT_AREA_SAMPLE 0
#define LIGHT_POINT 1
#define LIGHT_DIRECTIONAL 2
// Tessellation modes (SurfacePush.tessellation.x).
#define TESS_FLAT 0
#define TESS_PHONG 1
#define TESS_PN 2
// SurfacePush.draw.w of the bundle raster: the material in the low bits, and this bit when
// the draw's fragments deposit in the window being rasterized (see src/bake/windows.rs).
#define DRAW_DEPOSITS 0x80000000u
// Fragment flags of the bundle lists: faces the camera, deposits, the depth's tie tolerance
// and the depth's slope across the bundle (each FRAGMENT_CODE_BITS wide, as quarter powers
// of two; glsl/bundle.frag encodes them, fragment.glsl decodes them), material above: at
// most 2^(32 - FRAGMENT_MATERIAL_SHIFT) materials (checked on upload).
#define FRAGMENT_FACES_CAMERA 1u
#define FRAGMENT_DEPOSITS 2u
#define FRAGMENT_CODE_BITS 8
#define FRAGMENT_TOLERANCE_SHIFT 2
#define FRAGMENT_SLOPE_SHIFT 10
#define FRAGMENT_MATERIAL_SHIFT 18
// Flags of the exchange and resolve passes (Push.pass_info.y, bake.glsl; set per direction
// by src/bake/direction.rs). Add this direction to the output accumulators (after the
// burn-in):
#define PASS_ACCUMULATE 1u
// Lines that leave the scene look up the environment map (else the constant radiance).
#define PASS_ENVIRONMENT_MAP 4u
// This accumulated direction belongs to the odd half (self-estimated error).
#define PASS_ODD_HALF 8u
// Also add this accumulated direction to the directional sums (BINDING_SH_*).
#define PASS_DIRECTIONAL 16u
// The line pass sends every line to its long-line variant (tests compare the two paths).
#define PASS_ALL_LINES_LONG 32u
// A direct pass ran: lookups add its light (BINDING_DIRECT). Without one the exchange skips
// the load (lavapipe loads lane by lane, unless no lane needs it).
#define PASS_DIRECT_LIGHT 64u
// The resolve leaves the lookups as they are (src/bake/lookup_bias.rs: directions run against
// fixed, coarsened lookups).
#define PASS_FREEZE_LOOKUPS 128u
// LightPush.info.y of the direct pass: also add the light samples to the directional sums.
#define LIGHT_PASS_DIRECTIONAL 1u
// Real spherical-harmonic constants: Y00 = 1 / (2 sqrt(pi)), Y1m = sqrt(3 / (4 pi)) times
// the direction's y, z, x component (m = -1, 0, 1).
#define SH_Y00 0.28209479177387814
#define SH_Y1 0.4886025119029199
// First status word of the transport sums, in TRANSPORT_SLOTS slots of TRANSPORT_SLOT_WORDS:
// per channel R, G, B a low and a high word of the reflected light, then the same of the
// receivers' lookups.
#define STATUS_TRANSPORT 2
#define TRANSPORT_SLOTS 64
#define TRANSPORT_SLOT_WORDS 12
#define STATUS_WORDS 770
// The transport sums count in units of 2^-(fixed-point bits - this): headroom for lists this
// many times deeper than one fragment per pixel.
#define TRANSPORT_HEADROOM_BITS 16
// Material flags (the w of a material's first vec4, as a float).
#define MATERIAL_DOUBLE_SIDED 1u
#define MATERIAL_TEXTURED_ALBEDO 2u
#define MATERIAL_TEXTURED_EMISSION 4u
#define MATERIAL_CUTOUT 8u
#define MATERIAL_NORMAL_MAP 16u
// It emits, and the bundles carry its light (the direct pass does not sample it): only then
// does the exchange load the material's emission (lavapipe loads lane by lane).
#define MATERIAL_CARRIED_EMISSION 32u
// A cut-out's header (BINDING_CUTOUTS): flags, cutoff, factor alpha, first alpha word,
// width, height, transform offset (2), scale (2), sin and cos of its rotation.
#define CUTOUT_HEADER_WORDS 12
#define CUTOUT_TEXTURED 1u
#define CUTOUT_NEAREST 2u
#define CUTOUT_TEXCOORD1 4u
// Wrap modes, in flag bits 4-5 (u) and 6-7 (v).
#define CUTOUT_WRAP_REPEAT 0u
#define CUTOUT_WRAP_MIRRORED 1u
#define CUTOUT_WRAP_CLAMP 2u
// Shadow-map pixels that no surface reached.
#define SHADOW_EMPTY 0xffffffffu

#endif
