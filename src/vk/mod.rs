//! Vulkan plumbing: the only module that calls `ash` directly.
//!
//! The baker is headless and compute-heavy, so the layer is small on purpose:
//! - [`Context`] owns instance, device, queue and the gpu-allocator; it is shared as an
//!   `Arc` by every object created from it, so it is destroyed last. It is made in three
//!   steps, `instance` → `adapter` (device choice) → `device`, each in its own file and each
//!   returning an owning guard, so a failure part-way tears down what was made.
//! - Each Vulkan object has an owning wrapper ([`Buffer`], [`ComputePipeline`], …) that
//!   frees its handle in `Drop`, and the context counts live wrappers so tests can assert
//!   that a bake leaks nothing.
//! - Recording goes through [`Commands`], whose barrier helpers name the hazard they cover
//!   rather than scattering raw stage and access masks.
//!
//! Synchronisation is deliberately simple: one queue, one submission per bundle direction,
//! waited on with a fence. Every submission starts with a full memory barrier, so passes in
//! successive submissions see each other's writes without per-buffer bookkeeping.

mod adapter;
mod buffer;
mod commands;
mod context;
mod device;
mod instance;
mod pipeline;

pub use buffer::{Buffer, BufferDesc, UploadUsage};
pub use commands::{Commands, TimestampPool};
pub use context::{Context, ContextDesc, DeviceInfo, LimitCaps};
pub use pipeline::{
    BindingLayout, ComputePipeline, RasterPipeline, RasterPipelineDesc, VertexFormat, VertexLayout,
    PUSH_CONSTANT_BYTES,
};

/// SPIR-V of every stage under `glsl/` and the constants of `glsl/include/bindings.glsl`.
pub mod shaders {
    include!(concat!(env!("OUT_DIR"), "/shaders.rs"));
}
