//! The logical device and its one queue.
//!
//! [`Device`] is an owning guard like [`super::instance::Instance`]: it destroys the device in
//! `Drop`, so when a later step of [`super::Context::new`] fails (the allocator), unwinding
//! the locals tears down the device and then the instance, in that order.

use anyhow::{anyhow, Result};
use ash::vk;

use super::adapter::Adapter;

/// Owns an `ash::Device`; derefs to it so call sites read `ctx.device.cmd_…`.
pub(crate) struct Device {
    raw: ash::Device,
}

impl Device {
    /// Creates the device with one queue from the adapter's family, enabling
    /// `fragmentStoresAndAtomics` (required), `tessellationShader` and `bufferDeviceAddress`
    /// (when supported).
    pub(crate) fn new(instance: &ash::Instance, adapter: &Adapter) -> Result<(Self, vk::Queue)> {
        let features = vk::PhysicalDeviceFeatures::default()
            .fragment_stores_and_atomics(true)
            .tessellation_shader(adapter.tessellation());
        let priorities = [1.0f32];
        let queue_info = [vk::DeviceQueueCreateInfo::default()
            .queue_family_index(adapter.queue_family)
            .queue_priorities(&priorities)];
        let mut vulkan12 = vk::PhysicalDeviceVulkan12Features::default()
            .buffer_device_address(adapter.buffer_device_address);
        let device_info = vk::DeviceCreateInfo::default()
            .queue_create_infos(&queue_info)
            .enabled_features(&features)
            .push_next(&mut vulkan12);
        // SAFETY: create info outlives the call; the physical device came from this instance.
        let raw = unsafe { instance.create_device(adapter.raw, &device_info, None) }
            .map_err(|e| anyhow!("vkCreateDevice failed: {e}"))?;
        // SAFETY: the queue family and index 0 were requested at device creation.
        let queue = unsafe { raw.get_device_queue(adapter.queue_family, 0) };
        Ok((Self { raw }, queue))
    }

    pub(crate) fn raw(&self) -> &ash::Device {
        &self.raw
    }
}

impl std::ops::Deref for Device {
    type Target = ash::Device;
    fn deref(&self) -> &ash::Device {
        &self.raw
    }
}

impl Drop for Device {
    fn drop(&mut self) {
        // SAFETY: every object made from the device is gone: wrappers hold an Arc<Context>,
        // and Context drops its allocator (declared before the device) and waits idle first.
        unsafe { self.raw.destroy_device(None) };
    }
}
