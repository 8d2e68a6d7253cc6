//! The push-constant block of the exchange and resolve passes (mirrors `glsl/include/bake.glsl`;
//! its flags, `PASS_*`, come from `bindings.glsl` through `vk::shaders::shared`).

use bytemuck::{Pod, Zeroable};

/// Push constants of the exchange and resolve passes, laid out exactly like `Push` in
/// `glsl/include/bake.glsl` (80 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct Push {
    /// Bundle direction (xyz), importance weight of this direction (w).
    pub forward: [f32; 4],
    /// Tile width, height, counter slot, node capacity.
    pub tile: [u32; 4],
    /// Texel count, flags (`shared::PASS_*`), fixed-point bits, the device's workgroup limit
    /// along x (`DeviceInfo::max_compute_work_groups`).
    pub pass_info: [u32; 4],
    /// Environment radiance (rgb), the weight of the direction's sums in the lookups (w).
    pub environment: [f32; 4],
    /// The rasterizer's sub-pixel precision bits (`DeviceInfo::sub_pixel_precision_bits`,
    /// x): within how much of a pixel the line pass cannot trust the order of fragments on
    /// two faces at an angle (`order_unsure` in `glsl/include/fragment.glsl`); y, z, w unused.
    pub raster: [u32; 4],
}

const _: () = assert!(std::mem::size_of::<Push>() <= crate::vk::PUSH_CONSTANT_BYTES as usize);

impl Push {
    pub fn bytes(&self) -> &[u8] {
        bytemuck::bytes_of(self)
    }
}
