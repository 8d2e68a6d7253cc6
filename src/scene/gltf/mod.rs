//! glTF 2.0 in and out.
//!
//! Reading: [`load`](load::load) opens the file with [`LoadOptions`] (`options.rs`), [`extras`] parses our own
//! `extras.bundlebake` keys, [`walk`] flattens the node tree into world-space instances.
//! Writing: [`write`] turns a [`super::builder::SceneBuilder`] into a `.gltf` or `.glb`;
//! [`baked`] writes the input document back out with the bake's light-map layout.
//! Reading and writing sit side by side but share nothing beyond the format: the loader takes
//! any glTF through the `gltf` crate and checks it, the writer only ever writes the small
//! subset the builder describes, through the typed `gltf_json` schema.

pub mod baked;
mod extras;
pub mod load;
mod options;
mod textures;
mod uv;
mod validate;
mod walk;
pub mod write;

pub use load::{generator, load};
pub use options::{
    EnvironmentOverride, LightUnits, LoadOptions, UvMode, BLENDER_GENERATOR, MAX_LIGHTMAP_RES,
};
