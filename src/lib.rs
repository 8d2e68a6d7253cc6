//! bundlebake: light-map baking with global ray-bundles on Vulkan.
//!
//! Layers, each depending only on those before it: [`vk`] (Vulkan plumbing) and [`scene`]
//! (glTF, materials, light-map layout) → [`bake`] (the passes) → [`io`] (EXR, PNG, manifest)
//! → [`render`] (the runtime preview of baked maps) and [`sweep`] (accuracy against time,
//! judged by the CPU [`reference`], an independent estimator for tests and benchmarks) → the
//! command line in `main.rs`.
pub mod bake;
pub mod gpu;
pub mod io;
pub mod reference;
pub mod render;
pub mod scene;
pub mod sweep;
pub mod vk;
