//! The push-constant block of the surface raster passes (the bundle raster and the preview
//! renderer), mirroring `SurfacePush` in `glsl/include/surface.glsl`: the shared
//! tessellation stages read it, so baker and runtime fill it the same way.

use bytemuck::{Pod, Zeroable};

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
