//! glTF 2.0 in and out: [`write`] turns a [`super::builder::SceneBuilder`] into a file.
//!
//! Reading and writing sit side by side but share nothing beyond the format: the loader
//! reads any glTF through the `gltf` crate and checks it, the writer only ever writes the
//! small subset the builder describes, through the typed `gltf_json` schema.

pub mod write;
