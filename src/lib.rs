//! bundlebake: light-map baking with global ray-bundles on Vulkan.
//!
//! Layers, each depending only on those before it: [`vk`] (Vulkan plumbing) and [`scene`]
//! (glTF, materials, light-map layout) → [`bake`] (the passes) → [`io`] (EXR, PNG, manifest)
//! → [`render`] (the runtime preview of baked maps) and [`sweep`] (accuracy against time,
//! judged by the CPU [`reference`], an independent estimator for tests and benchmarks) → the
//! command line in `main.rs`.
//!
//! Raw Vulkan calls are confined to [`vk`]: the rest of the crate is safe Rust, which the
//! compiler enforces.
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
