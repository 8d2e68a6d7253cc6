//! The push-constant block shared by all bake passes (mirrors `glsl/include/bake.glsl`).

use bytemuck::{Pod, Zeroable};

/// Push constants of the exchange and resolve passes, laid out exactly like `Push` in
/// `glsl/include/bake.glsl` (64 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct Push {
    /// Bundle direction (xyz), importance weight of this direction (w).
    pub forward: [f32; 4],
    /// Tile width, height, counter slot, node capacity.
    pub tile: [u32; 4],
    /// Texel count, flags, fixed-point bits, unused.
    pub pass_info: [u32; 4],
    /// Environment radiance (rgb), estimate decay (w).
    pub environment: [f32; 4],
}

/// `pass_info[1]`: add this direction to the output accumulators.
pub const PASS_ACCUMULATE: u32 = 1;
/// `pass_info[1]`: lines leaving the scene look up the environment map.
pub const PASS_ENVIRONMENT_MAP: u32 = 4;
/// `pass_info[1]`: this accumulated direction is in the odd half (error estimate).
pub const PASS_ODD_HALF: u32 = 8;

const _: () = assert!(std::mem::size_of::<Push>() <= crate::vk::PUSH_CONSTANT_BYTES as usize);

impl Push {
    pub fn bytes(&self) -> &[u8] {
        bytemuck::bytes_of(self)
    }
}

/// Push constants of the surface raster passes, laid out like `SurfacePush` in
/// `glsl/include/surface.glsl` (128 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct SurfacePush {
    /// World → clip, column-major.
    pub view_projection: [f32; 16],
    /// Mode, edge-length target, fixed level, level cap.
    pub tessellation: [f32; 4],
    /// Height scale, height bias, height-map index (-1: none), Phong shape factor.
    pub displacement: [f32; 4],
    /// Light-map first texel, width, height, material.
    pub draw: [u32; 4],
    /// Bundle: tile width, tile origin (x | y << 16), counter slot, node capacity.
    pub target: [u32; 4],
}

const _: () =
    assert!(std::mem::size_of::<SurfacePush>() == crate::vk::PUSH_CONSTANT_BYTES as usize);

impl SurfacePush {
    pub fn bytes(&self) -> &[u8] {
        bytemuck::bytes_of(self)
    }
}
