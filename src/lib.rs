//! bundlebake: light-map baking with global ray-bundles on Vulkan.
//!
//! Layers, each depending only on those before it: [`vk`] (Vulkan plumbing) and [`scene`]
//! (glTF, materials, light-map layout) → [`bake`] (the passes) → [`io`] (EXR, PNG, manifest)
//! → [`render`] (the runtime preview of baked maps) → the command line in `main.rs`.
//! [`reference`] is an independent CPU estimator for tests and benchmarks.
pub mod bake;
pub mod io;
pub mod reference;
pub mod render;
pub mod scene;
pub mod vk;
