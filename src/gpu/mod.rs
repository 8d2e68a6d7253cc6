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

pub use push::SurfacePush;
pub use scene::{Draw, GpuScene};
pub use surface::SurfacePipelines;

use crate::vk::shaders::shared;

/// Workgroups of a one-dimensional compute dispatch over `items` invocations (every compute
/// stage declares `local_size_x = WORKGROUP_SIZE`).
pub fn workgroups_for(items: u32) -> [u32; 3] {
    [items.div_ceil(shared::WORKGROUP_SIZE), 1, 1]
}
