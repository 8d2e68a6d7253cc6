//! bundlebake: light-map baking with global ray-bundles on Vulkan.
//!
//! Layers, each depending only on those before it: [`vk`] (Vulkan plumbing), [`scene`]
//! (glTF, materials, light-map layout) and [`io`] (the [`io::Image`] type, EXR, PNG, JSON)
//! → [`gpu`] (the scene on the GPU, surface pipelines) → [`bake`] (the passes, the manifest)
//! → [`render`] (the runtime preview of baked maps) and [`sweep`] (accuracy against time,
//! judged by the CPU [`reference`], an independent estimator for tests and benchmarks) → the
//! command line in `main.rs` and `cli/`.
//!
//! Raw Vulkan calls are confined to [`vk`], and the denoiser's raw calls to one small module
//! (`bake::denoise::oidn`, with the `oidn` feature): the rest of the crate is safe Rust,
//! which the compiler enforces.
#![deny(unsafe_code)]

pub mod bake;
pub mod gpu;
pub mod io;
pub mod reference;
pub mod render;
pub mod scene;
pub mod sweep;
#[allow(unsafe_code)]
pub mod vk;
