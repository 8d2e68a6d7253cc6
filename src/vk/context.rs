//! The shared Vulkan context: instance, adapter choice, device, queue and allocator.
//!
//! Creation follows wgpu-hal's split, one file per step: [`super::instance`] (instance and
//! validation messenger), [`super::adapter`] (physical-device choice and its
//! [`DeviceInfo`]), [`super::device`] (logical device and queue). Each step that creates a
//! Vulkan object returns an owning guard, so a failure at any later step drops what was made
//! so far, in reverse order, with no clean-up written on the error paths; [`Context`] then
//! holds the guards in its fields, whose declaration order is the teardown order.

use std::ffi::CString;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use anyhow::{anyhow, Result};
use ash::vk;
use gpu_allocator::vulkan::{Allocator, AllocatorCreateDesc};

use super::adapter::Adapter;
pub use super::adapter::DeviceInfo;
use super::device::Device;
use super::instance::Instance;

/// How to create a [`Context`].
#[derive(Clone, Debug, Default)]
pub struct ContextDesc {
    /// Enable `VK_LAYER_KHRONOS_validation` and collect its messages (see
    /// [`Context::validation_messages`]). Defaults to the `BUNDLEBAKE_VALIDATION=1` variable.
    pub validation: bool,
    /// Pick the first device whose name contains this (case-insensitive).
    pub device_filter: Option<String>,
    /// Pick the index-th usable device ([`Context::usable_devices`]'s order) instead.
    pub device_index: Option<usize>,
    /// Limits to take in place of the device's own where they are lower.
    pub limit_caps: LimitCaps,
}

/// Device limits lower than the device's own, as if it were a smaller device: with them a
/// small scene takes the paths a large scene takes on a small device (per-texel buffers
/// read by address past one storage-buffer range, dispatches split along y, tiled lists),
/// so tests can compare both paths on one device.
#[derive(Clone, Copy, Debug, Default)]
pub struct LimitCaps {
    /// Caps `maxStorageBufferRange`, bytes.
    pub storage_buffer_range: Option<u64>,
    /// Caps `maxComputeWorkGroupCount` along x and y.
    pub compute_work_groups: Option<u32>,
    /// Caps `maxPerStageDescriptorStorageBuffers`.
    pub storage_buffers_per_stage: Option<u32>,
}

impl LimitCaps {
    fn apply(&self, info: &mut DeviceInfo) {
        if let Some(range) = self.storage_buffer_range {
            info.max_storage_buffer_range = info.max_storage_buffer_range.min(range);
        }
        if let Some(groups) = self.compute_work_groups {
            info.max_compute_work_groups = info.max_compute_work_groups.min(groups.max(1));
        }
        if let Some(buffers) = self.storage_buffers_per_stage {
            info.max_storage_buffers_per_stage = info.max_storage_buffers_per_stage.min(buffers);
        }
    }
}

impl ContextDesc {
    /// Validation from `BUNDLEBAKE_VALIDATION`, device filter as given.
    pub fn from_env(device_filter: Option<String>) -> Self {
        let validation = std::env::var("BUNDLEBAKE_VALIDATION").is_ok_and(|v| v == "1");
        Self {
            validation,
            device_filter,
            device_index: None,
            limit_caps: LimitCaps::default(),
        }
    }
}

/// The Vulkan instance, device, queue and allocator, shared by all GPU objects.
///
/// Fields drop in declaration order after [`Drop::drop`] has waited for the device: the
/// allocator before the device it allocated from, the device before its instance.
pub struct Context {
    pub(crate) allocator: Mutex<Allocator>,
    pub(crate) debug_device: Option<ash::ext::debug_utils::Device>,
    pub(crate) device: Device,
    pub(crate) queue: vk::Queue,
    pub(crate) queue_family: u32,
    pub(crate) instance: Instance,
    live_objects: AtomicUsize,
    allocated_bytes: AtomicUsize,
    peak_allocated_bytes: AtomicUsize,
    pub info: DeviceInfo,
}

impl Context {
    /// The names of the devices that can run the baker, in the order
    /// [`ContextDesc::device_index`] counts them.
    pub fn usable_devices() -> Result<Vec<String>> {
        let instance = Instance::new(false)?;
        super::adapter::usable_names(instance.raw())
    }

    /// Creates a headless instance and device. Devices are ranked discrete > integrated >
    /// virtual > CPU; `desc.device_filter` restricts the choice by name.
    pub fn new(desc: &ContextDesc) -> Result<Arc<Self>> {
        let instance = Instance::new(desc.validation)?;
        let adapter = Adapter::choose(
            instance.raw(),
            desc.device_filter.as_deref(),
            desc.device_index,
        )?;
        let (device, queue) = Device::new(instance.raw(), &adapter)?;
        let allocator = Allocator::new(&AllocatorCreateDesc {
            instance: instance.raw().clone(),
            device: device.raw().clone(),
            physical_device: adapter.raw,
            debug_settings: Default::default(),
            buffer_device_address: adapter.buffer_device_address,
            allocation_sizes: Default::default(),
        })
        .map_err(|e| anyhow!("creating the memory allocator: {e}"))?;
        let mut info = adapter.info(instance.raw());
        desc.limit_caps.apply(&mut info);
        let debug_device = instance
            .validation_enabled()
            .then(|| ash::ext::debug_utils::Device::new(instance.raw(), device.raw()));
        Ok(Arc::new(Self {
            allocator: Mutex::new(allocator),
            debug_device,
            info,
            device,
            queue,
            queue_family: adapter.queue_family,
            instance,
            live_objects: AtomicUsize::new(0),
            allocated_bytes: AtomicUsize::new(0),
            peak_allocated_bytes: AtomicUsize::new(0),
        }))
    }

    /// One line naming the device, for logs and the manifest.
    pub fn describe(&self) -> String {
        format!(
            "{} ({}, Vulkan {}, {})",
            self.info.name, self.info.kind, self.info.api_version, self.info.driver
        )
    }

    /// Validation messages collected so far (empty when validation is off).
    pub fn validation_messages(&self) -> Vec<String> {
        self.instance
            .sink()
            .messages
            .lock()
            .map(|m| m.clone())
            .unwrap_or_default()
    }

    pub fn validation_enabled(&self) -> bool {
        self.instance.validation_enabled()
    }

    /// Number of live wrapper objects (buffers, pipelines, …) created from this context.
    pub fn live_objects(&self) -> usize {
        self.live_objects.load(Ordering::SeqCst)
    }

    /// Highest total of buffer memory allocated at once, in bytes.
    pub fn peak_allocated_bytes(&self) -> usize {
        self.peak_allocated_bytes.load(Ordering::SeqCst)
    }

    /// Starts a new peak measurement from what is allocated now (for benchmarks).
    pub fn reset_peak_allocated_bytes(&self) {
        let now = self.allocated_bytes.load(Ordering::SeqCst);
        self.peak_allocated_bytes.store(now, Ordering::SeqCst);
    }

    pub(crate) fn object_created(&self) {
        self.live_objects.fetch_add(1, Ordering::SeqCst);
    }

    pub(crate) fn object_destroyed(&self) {
        self.live_objects.fetch_sub(1, Ordering::SeqCst);
    }

    pub(crate) fn memory_allocated(&self, bytes: usize) {
        let now = self.allocated_bytes.fetch_add(bytes, Ordering::SeqCst) + bytes;
        self.peak_allocated_bytes.fetch_max(now, Ordering::SeqCst);
    }

    pub(crate) fn memory_freed(&self, bytes: usize) {
        self.allocated_bytes.fetch_sub(bytes, Ordering::SeqCst);
    }

    /// Gives a Vulkan object a debug name, so validation messages say what they are about.
    pub(crate) fn set_name<H: vk::Handle>(&self, handle: H, name: &str) {
        if let Some(debug) = &self.debug_device {
            if let Ok(name) = CString::new(name) {
                let info = vk::DebugUtilsObjectNameInfoEXT::default()
                    .object_handle(handle)
                    .object_name(&name);
                // SAFETY: the handle belongs to this device; naming has no other effect.
                unsafe {
                    let _ = debug.set_debug_utils_object_name(&info);
                }
            }
        }
    }

    /// Waits until the device is idle (used before tearing objects down after an error).
    pub fn wait_idle(&self) {
        // SAFETY: no other thread submits to this device's queue while a bake runs.
        unsafe {
            let _ = self.device.device_wait_idle();
        }
    }
}

impl Drop for Context {
    fn drop(&mut self) {
        // SAFETY: every wrapper holds an Arc<Context>, so none is alive here and nothing
        // else can submit; the fields then drop in teardown order (see the struct).
        unsafe {
            let _ = self.device.device_wait_idle();
        }
    }
}
