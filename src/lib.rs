//! bundlebake: light-map baking with global ray-bundles on Vulkan.
pub mod scene;
