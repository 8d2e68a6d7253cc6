//! The scene on the GPU, shared by the bake and the preview renderer: what both stand on, so
//! neither reaches into the other.
//!
//! - [`scene`]: the scene's geometry, materials, environment and height maps uploaded once,
//!   with one [`Draw`] per instance, in one interleaved vertex format.
//! - [`surface`]: the surface pipelines (plain, or through the shared tessellation stages
//!   that an engine `#include`s too) and the recording of every draw into a pass.
//! - [`push`]: the push-constant block those stages read.
//!
//! Layering: `vk` (Vulkan plumbing) → `gpu` → `bake` and `render`.

pub mod push;
pub mod scene;
pub mod surface;
pub mod texel_access;

pub use push::SurfacePush;
pub use scene::{Draw, GpuScene};
pub use surface::SurfacePipelines;
pub use texel_access::{TexelAccess, TexelBinder};

use crate::vk::shaders::shared;

/// Workgroups of a compute dispatch over `items` invocations (every compute stage declares
/// `local_size_x = WORKGROUP_SIZE`): one row, or rows of at most `max_groups` along y where
/// one row would pass the device's `maxComputeWorkGroupCount` (`DeviceInfo`); the stages
/// take their item from `invocation_index()` (`glsl/include/dispatch.glsl`).
pub fn workgroups_for(items: u32, max_groups: u32) -> [u32; 3] {
    let groups = items.div_ceil(shared::WORKGROUP_SIZE);
    let row = groups.min(max_groups.max(1));
    [row, groups.div_ceil(row.max(1)), 1]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dispatches_past_the_row_limit_split_into_rows_that_cover_every_item() {
        assert_eq!(workgroups_for(0, 65_535), [0, 0, 1]);
        assert_eq!(workgroups_for(64 * 65_535, 65_535), [65_535, 1, 1]);
        let split = workgroups_for(64 * 65_535 + 1, 65_535);
        assert_eq!(split, [65_535, 2, 1]);
        for (items, max) in [(16_777_280u32, 65_535), (1000, 3), (65, 1)] {
            let [x, y, _] = workgroups_for(items, max);
            assert!(x <= max, "{items} over {max}: {x} x {y}");
            assert!(u64::from(x) * u64::from(y) * 64 >= u64::from(items));
            assert!(u64::from(x) * u64::from(y.saturating_sub(1)) * 64 < u64::from(items));
        }
    }
}
