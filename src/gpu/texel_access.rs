//! How the passes reach the per-texel buffers: at their descriptor bindings, or, where one
//! such buffer would pass the device's `maxStorageBufferRange` (lavapipe: 128 MiB, so
//! 8,388,608 texels at 16 bytes), by device address.
//!
//! Why addresses and not pages of bindings: a texel's buffers are indexed by whatever texel
//! a fragment landed on, so paged bindings need non-uniform descriptor indexing, which
//! lavapipe lacks (`shaderStorageBufferArrayNonUniformIndexing`), where
//! `bufferDeviceAddress` is on lavapipe and on every Vulkan 1.3 device. One addressed buffer
//! is bounded by `maxMemoryAllocationSize` (2 GiB on lavapipe: 134M texels), so the texel
//! count is bounded by memory, not by one binding's range.
//!
//! The stages that read per-texel buffers (exchange, resolve, direct light, preview) have a
//! `TEXEL_ADDRESSES` variant that reads them through the same names
//! (`glsl/include/buffers.glsl`), by addresses in a small table at
//! `BINDING_TEXEL_ADDRESSES`. A bake takes that variant only when it must: below one range
//! both read the same memory the same way, and the bound variant keeps robust bounds.

use std::sync::Arc;

use anyhow::{bail, Result};

use crate::vk::shaders::shared;
use crate::vk::{BindingLayout, Buffer, BufferDesc, Context, DeviceInfo, UploadUsage};

/// Bytes per texel of the largest per-texel buffer (a vec4 or four words).
const TEXEL_BYTES: u64 = 16;

/// The table's slot of each per-texel binding (`TEXEL_SLOT_*` in `bindings.glsl`).
const SLOTS: [(u32, u32); shared::TEXEL_SLOT_COUNT as usize] = [
    (shared::BINDING_ESTIMATE, shared::TEXEL_SLOT_ESTIMATE),
    (
        shared::BINDING_DIRECTION_LO,
        shared::TEXEL_SLOT_DIRECTION_LO,
    ),
    (
        shared::BINDING_DIRECTION_HI,
        shared::TEXEL_SLOT_DIRECTION_HI,
    ),
    (shared::BINDING_ACCUM_SUM, shared::TEXEL_SLOT_ACCUM_SUM),
    (
        shared::BINDING_ACCUM_COMPENSATION,
        shared::TEXEL_SLOT_ACCUM_COMPENSATION,
    ),
    (shared::BINDING_ACCUM_HALF, shared::TEXEL_SLOT_ACCUM_HALF),
    (
        shared::BINDING_TEXEL_POSITION,
        shared::TEXEL_SLOT_TEXEL_POSITION,
    ),
    (
        shared::BINDING_TEXEL_NORMAL,
        shared::TEXEL_SLOT_TEXEL_NORMAL,
    ),
    (shared::BINDING_DIRECT, shared::TEXEL_SLOT_DIRECT),
    (shared::BINDING_TOUCHED, shared::TEXEL_SLOT_TOUCHED),
    (
        shared::BINDING_TEXEL_ALBEDO,
        shared::TEXEL_SLOT_TEXEL_ALBEDO,
    ),
    (
        shared::BINDING_TEXEL_EMISSION,
        shared::TEXEL_SLOT_TEXEL_EMISSION,
    ),
    (
        shared::BINDING_LIGHTMAP_TEXELS,
        shared::TEXEL_SLOT_LIGHTMAP_TEXELS,
    ),
    (shared::BINDING_SH_L00, shared::TEXEL_SLOT_SH_L00),
    (shared::BINDING_SH_L1X, shared::TEXEL_SLOT_SH_L1X),
    (shared::BINDING_SH_L1Y, shared::TEXEL_SLOT_SH_L1Y),
    (shared::BINDING_SH_L1Z, shared::TEXEL_SLOT_SH_L1Z),
];

/// How the passes of one scene on the GPU read its per-texel buffers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TexelAccess {
    /// At their bindings: every per-texel buffer fits one storage-buffer range.
    Bindings,
    /// By device address (the `TEXEL_ADDRESSES` stages).
    Addresses,
}

impl TexelAccess {
    /// The access per-texel buffers of `texels` texels need on this device, or why the
    /// device cannot hold them.
    pub fn for_texels(info: &DeviceInfo, texels: u64) -> Result<Self> {
        let bytes = texels.saturating_mul(TEXEL_BYTES);
        if bytes <= info.max_storage_buffer_range {
            return Ok(Self::Bindings);
        }
        if !info.buffer_device_address {
            bail!(
                "the light maps hold {texels} texels in all, more than the {} this device can address in one buffer (maxStorageBufferRange {} bytes), and it cannot read buffers by address (no bufferDeviceAddress); lower --lightmap-res or lightmap_res",
                info.max_storage_buffer_range / TEXEL_BYTES,
                info.max_storage_buffer_range
            );
        }
        if bytes > info.max_memory_allocation_size {
            bail!(
                "the light maps hold {texels} texels in all, more than the {} one allocation of this device holds at {TEXEL_BYTES} bytes a texel (maxMemoryAllocationSize {} bytes); lower --lightmap-res or lightmap_res",
                info.max_memory_allocation_size / TEXEL_BYTES,
                info.max_memory_allocation_size
            );
        }
        Ok(Self::Addresses)
    }

    /// The SPIR-V of a stage for this access: `bound`, or its `TEXEL_ADDRESSES` variant.
    pub fn stage(self, bound: &'static [u32], addressed: &'static [u32]) -> &'static [u32] {
        match self {
            Self::Bindings => bound,
            Self::Addresses => addressed,
        }
    }

    /// `desc` as a per-texel buffer of this access.
    pub fn buffer(self, desc: BufferDesc) -> BufferDesc {
        match self {
            Self::Bindings => desc,
            Self::Addresses => desc.addressed(),
        }
    }

    /// A host-written per-texel buffer of this access holding `texels` (the G-buffer,
    /// textured materials' texel means, the preview's light-map layers).
    pub fn upload(self, ctx: &Arc<Context>, name: &str, texels: &[[f32; 4]]) -> Result<Buffer> {
        let desc = self.buffer(BufferDesc::upload(0, UploadUsage::Storage));
        Buffer::with_bytes(ctx, name, desc, bytemuck::cast_slice(texels))
    }
}

/// Binds per-texel buffers the way the scene's [`TexelAccess`] reads them: at their
/// bindings, or into the address table at `BINDING_TEXEL_ADDRESSES`.
pub struct TexelBinder {
    pub access: TexelAccess,
    /// Per slot, the buffer's address as (low, high) words; host-visible, written before the
    /// submissions that read it.
    table: Buffer,
}

impl TexelBinder {
    pub fn new(ctx: &Arc<Context>, access: TexelAccess) -> Result<Self> {
        let table = Buffer::with_data(
            ctx,
            "texel buffer addresses",
            crate::vk::UploadUsage::Storage,
            &[[0u32; 2]; shared::TEXEL_SLOT_COUNT as usize],
        )?;
        Ok(Self { access, table })
    }

    /// Binds the address table itself (also where the stages read bindings: every binding
    /// of the shared layout gets a buffer).
    pub fn bind_table(&self, layout: &BindingLayout) {
        layout.bind(shared::BINDING_TEXEL_ADDRESSES, &self.table);
    }

    /// Binds `buffer` as the per-texel buffer at `binding`. Call only while no submission
    /// reads the layout's set or the table.
    pub fn bind(&mut self, layout: &BindingLayout, binding: u32, buffer: &Buffer) -> Result<()> {
        match self.access {
            TexelAccess::Bindings => layout.bind(binding, buffer),
            TexelAccess::Addresses => {
                let Some(&(_, slot)) = SLOTS.iter().find(|(b, _)| *b == binding) else {
                    bail!(
                        "binding {binding} ('{}') is not a per-texel buffer",
                        buffer.name
                    );
                };
                let address = buffer.device_address();
                let words = [address as u32, (address >> 32) as u32];
                self.table
                    .write(slot as usize * 8, bytemuck::cast_slice(&words))?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn device(range: u64, addresses: bool) -> DeviceInfo {
        DeviceInfo {
            name: String::new(),
            kind: String::new(),
            driver: String::new(),
            api_version: String::new(),
            max_storage_buffer_range: range,
            max_memory_allocation_size: 1 << 31,
            max_compute_work_groups: 65_535,
            max_storage_buffers_per_stage: 32,
            buffer_device_address: addresses,
            max_framebuffer_size: 0,
            max_viewport_size: 0,
            max_tessellation_level: 0,
            sub_pixel_precision_bits: 8,
            tessellation: false,
            timestamp_period_ns: None,
            device_local_bytes: 0,
        }
    }

    #[test]
    fn addresses_only_past_one_range_and_within_one_allocation() {
        let lavapipe = device(1 << 27, true);
        let at = |texels| TexelAccess::for_texels(&lavapipe, texels);
        assert_eq!(at(1 << 23).unwrap(), TexelAccess::Bindings);
        assert_eq!(at((1 << 23) + 1).unwrap(), TexelAccess::Addresses);
        assert_eq!(at(4096 * 4096).unwrap(), TexelAccess::Addresses);
        assert_eq!(at(1 << 27).unwrap(), TexelAccess::Addresses);
        let too_many = at((1 << 27) + 1).unwrap_err().to_string();
        assert!(too_many.contains("maxMemoryAllocationSize"), "{too_many}");
        let without = device(1 << 27, false);
        let refused = TexelAccess::for_texels(&without, 1 << 24)
            .unwrap_err()
            .to_string();
        assert!(
            refused.contains("maxStorageBufferRange") && refused.contains("bufferDeviceAddress"),
            "{refused}"
        );
        assert_eq!(
            TexelAccess::for_texels(&without, 1 << 23).unwrap(),
            TexelAccess::Bindings
        );
    }

    #[test]
    fn every_slot_is_named_once() {
        let mut slots: Vec<u32> = SLOTS.iter().map(|&(_, s)| s).collect();
        slots.sort_unstable();
        assert_eq!(slots, (0..shared::TEXEL_SLOT_COUNT).collect::<Vec<_>>());
        let mut bindings: Vec<u32> = SLOTS.iter().map(|&(b, _)| b).collect();
        bindings.sort_unstable();
        bindings.dedup();
        assert_eq!(bindings.len(), SLOTS.len());
    }
}
