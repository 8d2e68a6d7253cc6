//! Buffers with their memory: created from a [`BufferDesc`], freed in `Drop`.

use std::sync::Arc;

use anyhow::{anyhow, bail, Context as _, Result};
use ash::vk;
use gpu_allocator::vulkan::{Allocation, AllocationCreateDesc, AllocationScheme};
use gpu_allocator::MemoryLocation;

use super::Context;

/// What a host-written buffer ([`Buffer::with_data`]) is read as.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UploadUsage {
    Vertices,
    Indices,
    Storage,
}

impl UploadUsage {
    fn to_vk(self) -> vk::BufferUsageFlags {
        match self {
            Self::Vertices => vk::BufferUsageFlags::VERTEX_BUFFER,
            Self::Indices => vk::BufferUsageFlags::INDEX_BUFFER,
            Self::Storage => vk::BufferUsageFlags::STORAGE_BUFFER,
        }
    }
}

/// What a buffer is for; plain data, built with the named constructors.
#[derive(Clone, Copy, Debug)]
pub struct BufferDesc {
    pub size: u64,
    pub usage: vk::BufferUsageFlags,
    pub location: MemoryLocation,
}

impl BufferDesc {
    /// Storage buffer the GPU reads and writes; also a fill/copy target and source.
    pub fn storage(size: u64) -> Self {
        Self {
            size,
            usage: vk::BufferUsageFlags::STORAGE_BUFFER
                | vk::BufferUsageFlags::TRANSFER_DST
                | vk::BufferUsageFlags::TRANSFER_SRC,
            location: MemoryLocation::GpuOnly,
        }
    }

    /// Written once by the host, read by the GPU (vertex, index, material data).
    pub fn upload(size: u64, usage: UploadUsage) -> Self {
        Self {
            size,
            usage: usage.to_vk(),
            location: MemoryLocation::CpuToGpu,
        }
    }

    /// Written once by the host and copied into a device-local buffer.
    pub fn staging(size: u64) -> Self {
        Self {
            size,
            usage: vk::BufferUsageFlags::TRANSFER_SRC,
            location: MemoryLocation::CpuToGpu,
        }
    }

    /// Storage buffer that compute passes also read their workgroup counts from
    /// (`Commands::dispatch_indirect`).
    pub fn indirect_storage(size: u64) -> Self {
        let storage = Self::storage(size);
        Self {
            usage: storage.usage | vk::BufferUsageFlags::INDIRECT_BUFFER,
            ..storage
        }
    }

    /// The same buffer, read by shaders through its device address instead of a binding
    /// ([`Buffer::device_address`]): it may pass `maxStorageBufferRange` and is bounded by
    /// `maxMemoryAllocationSize` only. Needs `bufferDeviceAddress`.
    pub fn addressed(self) -> Self {
        Self {
            usage: self.usage | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS,
            ..self
        }
    }

    /// Host-visible target of a copy from a device-local buffer, which the host then reads;
    /// no shader binds it, so it may be of any size one allocation holds.
    pub fn download(size: u64) -> Self {
        Self {
            size,
            usage: vk::BufferUsageFlags::TRANSFER_DST,
            location: MemoryLocation::GpuToCpu,
        }
    }

    /// Storage buffer the host reads back after each submission (counters, results).
    pub fn readback(size: u64) -> Self {
        Self {
            location: MemoryLocation::GpuToCpu,
            ..Self::storage(size)
        }
    }
}

/// A `VkBuffer` and its allocation.
pub struct Buffer {
    ctx: Arc<Context>,
    pub(crate) handle: vk::Buffer,
    allocation: Option<Allocation>,
    pub size: u64,
    pub name: String,
}

impl Buffer {
    pub fn new(ctx: &Arc<Context>, name: &str, desc: BufferDesc) -> Result<Self> {
        let max_range = ctx.info.max_storage_buffer_range;
        let addressed = desc
            .usage
            .contains(vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS);
        if addressed {
            if !ctx.info.buffer_device_address {
                bail!("buffer '{name}' is read by address, but this device has no bufferDeviceAddress");
            }
            let max = ctx.info.max_memory_allocation_size;
            if desc.size > max {
                bail!(
                    "buffer '{name}' needs {} bytes, more than this device's maxMemoryAllocationSize of {max} bytes",
                    desc.size
                );
            }
        } else if desc.usage.contains(vk::BufferUsageFlags::STORAGE_BUFFER) && desc.size > max_range
        {
            bail!(
                "buffer '{name}' needs {} bytes, more than this device's maxStorageBufferRange of {max_range} bytes",
                desc.size
            );
        }
        let size = desc.size.max(16);
        let info = vk::BufferCreateInfo::default()
            .size(size)
            .usage(desc.usage)
            .sharing_mode(vk::SharingMode::EXCLUSIVE);
        // SAFETY: valid create info on a live device; the handle is owned by the result.
        let handle = unsafe { ctx.device.create_buffer(&info, None) }
            .with_context(|| format!("creating buffer '{name}' of {size} bytes"))?;
        ctx.object_created();
        // From here `buffer` owns the handle: an error below drops it, which destroys the
        // buffer and frees its memory if it has any.
        let mut buffer = Self {
            ctx: Arc::clone(ctx),
            handle,
            allocation: None,
            size: desc.size,
            name: name.to_string(),
        };
        // SAFETY: plain query on the buffer just created.
        let requirements = unsafe { ctx.device.get_buffer_memory_requirements(handle) };
        let allocation = ctx
            .allocator
            .lock()
            .map_err(|_| anyhow!("allocator lock poisoned"))?
            .allocate(&AllocationCreateDesc {
                name,
                requirements,
                location: desc.location,
                linear: true,
                allocation_scheme: AllocationScheme::GpuAllocatorManaged,
            })
            .map_err(|e| anyhow!("allocating {size} bytes for buffer '{name}': {e}"))?;
        ctx.memory_allocated(requirements.size as usize);
        let allocation = buffer.allocation.insert(allocation);
        // SAFETY: memory and offset come from an allocation made for these requirements, kept
        // alive by `buffer`.
        unsafe {
            ctx.device
                .bind_buffer_memory(handle, allocation.memory(), allocation.offset())
        }
        .map_err(|e| anyhow!("binding memory of buffer '{name}': {e}"))?;
        ctx.set_name(handle, name);
        Ok(buffer)
    }

    /// Creates a host-visible buffer holding `data`.
    pub fn with_data<T: bytemuck::Pod>(
        ctx: &Arc<Context>,
        name: &str,
        usage: UploadUsage,
        data: &[T],
    ) -> Result<Self> {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        Self::with_bytes(
            ctx,
            name,
            BufferDesc::upload(bytes.len() as u64, usage),
            bytes,
        )
    }

    /// Creates a host-visible buffer of `desc` (its size is `bytes`' length) holding `bytes`.
    pub fn with_bytes(
        ctx: &Arc<Context>,
        name: &str,
        desc: BufferDesc,
        bytes: &[u8],
    ) -> Result<Self> {
        let desc = BufferDesc {
            size: bytes.len() as u64,
            ..desc
        };
        let mut buffer = Self::new(ctx, name, desc)?;
        buffer.write(0, bytes)?;
        Ok(buffer)
    }

    /// Writes bytes at `offset` through the persistent mapping (host-visible buffers only).
    pub fn write(&mut self, offset: usize, bytes: &[u8]) -> Result<()> {
        let name = self.name.clone();
        let mapped = self
            .allocation
            .as_mut()
            .and_then(|a| a.mapped_slice_mut())
            .ok_or_else(|| anyhow!("buffer '{name}' is not host-visible"))?;
        mapped
            .get_mut(offset..offset + bytes.len())
            .ok_or_else(|| anyhow!("write past the end of buffer '{name}'"))?
            .copy_from_slice(bytes);
        Ok(())
    }

    /// Reads the whole buffer as `T`s (host-visible buffers only; call after the GPU is done).
    pub fn read<T: bytemuck::Pod>(&self) -> Result<Vec<T>> {
        let mapped = self
            .allocation
            .as_ref()
            .and_then(|a| a.mapped_slice())
            .ok_or_else(|| anyhow!("buffer '{}' is not host-visible", self.name))?;
        let bytes = &mapped[..self.size as usize];
        Ok(bytemuck::pod_collect_to_vec(bytes))
    }

    pub fn handle(&self) -> vk::Buffer {
        self.handle
    }

    /// The address shaders read the buffer at (buffers made with [`BufferDesc::addressed`]).
    pub fn device_address(&self) -> vk::DeviceAddress {
        debug_assert!(self.ctx.info.buffer_device_address);
        let info = vk::BufferDeviceAddressInfo::default().buffer(self.handle);
        // SAFETY: the buffer is alive and was created with SHADER_DEVICE_ADDRESS usage on a
        // device with bufferDeviceAddress enabled (checked in `Buffer::new`).
        unsafe { self.ctx.device.get_buffer_device_address(&info) }
    }

    /// Whether shaders may read the buffer through a binding: it fits one
    /// storage-buffer range.
    pub fn fits_one_binding(&self) -> bool {
        self.size <= self.ctx.info.max_storage_buffer_range
    }
}

impl Drop for Buffer {
    fn drop(&mut self) {
        // SAFETY: owners drop buffers only after the submissions using them completed
        // (every bake submission is waited on before the next step).
        unsafe { self.ctx.device.destroy_buffer(self.handle, None) };
        if let Some(allocation) = self.allocation.take() {
            self.ctx.memory_freed(allocation.size() as usize);
            if let Ok(mut allocator) = self.ctx.allocator.lock() {
                let _ = allocator.free(allocation);
            }
        }
        self.ctx.object_destroyed();
    }
}
