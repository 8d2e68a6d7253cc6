// bundlebake's directional light maps (--directional sh-l1) for an engine's own shaders:
// #include this, sample the four RGB layers of <lightmap>.sh.exr (L0, L1x, L1y, L1z; linear,
// bilinear like the irradiance map), and light a (normal-mapped) surface with its world-space
// unit normal. The coefficients are the L1 spherical-harmonic projection of the radiance
// arriving at the texel, world axes, real SH (Y00 = 0.282095, Y1 = 0.488603 times the
// direction's x, y, z towards the light); README, "Directional light maps".
//
// Irradiance is radiance convolved with the clamped cosine, whose L0 and L1 factors are pi
// and 2 pi / 3 (Ramamoorthi and Hanrahan 2001), so E(n) / pi = Y00 L0 + (2/3) Y1 (L1 . n).
// The L1 band rings: for normals facing away from nearly all of the light it goes below 0,
// which the clamp removes (a lone directional light reads E/pi = E (0.25 + 0.5 cos) / pi,
// zero past 120 degrees). At the geometric normal it is the irradiance map's value for light
// spread over the hemisphere (exact for uniform light), and not for a lone light (0.25 + 0.5
// cos instead of cos): an engine that wants the map exact at the geometric normal scales by
// irradiance_map / lightmap_sh_irradiance(..., geometric normal).
#ifndef LIGHTMAP_SH_GLSL
#define LIGHTMAP_SH_GLSL

// E / pi at unit world normal n: the same units as the irradiance map.
vec3 lightmap_sh_irradiance(vec3 l0, vec3 l1x, vec3 l1y, vec3 l1z, vec3 n) {
    vec3 band1 = l1x * n.x + l1y * n.y + l1z * n.z;
    return max(vec3(0.0), 0.28209479 * l0 + 0.32573501 * band1);
}

#endif
