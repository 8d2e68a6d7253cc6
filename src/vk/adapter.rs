//! Choosing a physical device (an "adapter", as wgpu-hal calls it) and describing it.
//!
//! Physical devices are not created or destroyed, so nothing here needs a guard: an
//! [`Adapter`] is plain data about the chosen device, checked once for what the baker needs
//! (Vulkan 1.2, a graphics+compute queue, `fragmentStoresAndAtomics`), so a missing feature
//! is named here rather than failing later in a pass.

use anyhow::{anyhow, Result};
use ash::vk;

/// What the rest of the crate needs to know about the chosen device.
#[derive(Clone, Debug)]
pub struct DeviceInfo {
    pub name: String,
    pub kind: String,
    pub driver: String,
    pub api_version: String,
    pub max_storage_buffer_range: u64,
    /// The largest single allocation (`maxMemoryAllocationSize`): what bounds one buffer
    /// read by address.
    pub max_memory_allocation_size: u64,
    /// Workgroups a dispatch may have along x (and along y), the lesser of the two limits.
    pub max_compute_work_groups: u32,
    /// Storage buffers one shader stage may reach (`maxPerStageDescriptorStorageBuffers`, and
    /// no more than one set may hold): the bake's one layout names all its buffers.
    pub max_storage_buffers_per_stage: u32,
    /// Shaders may read buffers by address (`bufferDeviceAddress`, enabled when present):
    /// per-texel buffers larger than one storage-buffer range are read so.
    pub buffer_device_address: bool,
    pub max_framebuffer_size: u32,
    pub max_viewport_size: u32,
    pub max_tessellation_level: u32,
    /// Sub-pixel bits of the vertex positions the rasterizer decides coverage from
    /// (`subPixelPrecisionBits`): how far a fragment may lie outside its triangle.
    pub sub_pixel_precision_bits: u32,
    pub tessellation: bool,
    /// Nanoseconds per timestamp tick, when the queue supports timestamps.
    pub timestamp_period_ns: Option<f64>,
    pub device_local_bytes: u64,
}

/// The chosen physical device, its queue family and what it supports.
pub(crate) struct Adapter {
    pub(crate) raw: vk::PhysicalDevice,
    pub(crate) queue_family: u32,
    pub(crate) props: vk::PhysicalDeviceProperties,
    pub(crate) supported: vk::PhysicalDeviceFeatures,
    /// `bufferDeviceAddress` of `VkPhysicalDeviceVulkan12Features`.
    pub(crate) buffer_device_address: bool,
    max_memory_allocation_size: u64,
}

fn device_kind_rank(kind: vk::PhysicalDeviceType) -> (u32, &'static str) {
    match kind {
        vk::PhysicalDeviceType::DISCRETE_GPU => (0, "discrete GPU"),
        vk::PhysicalDeviceType::INTEGRATED_GPU => (1, "integrated GPU"),
        vk::PhysicalDeviceType::VIRTUAL_GPU => (2, "virtual GPU"),
        vk::PhysicalDeviceType::CPU => (3, "CPU"),
        _ => (4, "other"),
    }
}

fn version_string(v: u32) -> String {
    format!(
        "{}.{}.{}",
        vk::api_version_major(v),
        vk::api_version_minor(v),
        vk::api_version_patch(v)
    )
}

fn device_name(props: &vk::PhysicalDeviceProperties) -> String {
    props
        .device_name_as_c_str()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// The names of the devices that can run the baker, in the order `--devices` counts them.
pub(crate) fn usable_names(instance: &ash::Instance) -> Result<Vec<String>> {
    let (usable, _) = Adapter::usable_devices(instance)?;
    Ok(usable.iter().map(|a| device_name(&a.props)).collect())
}

impl Adapter {
    /// The device as an adapter if it can run the baker: Vulkan 1.2, fragment stores and
    /// atomics, and a queue family with graphics and compute.
    fn usable(instance: &ash::Instance, pd: vk::PhysicalDevice) -> Option<Self> {
        // SAFETY: plain queries on a physical device enumerated from this instance.
        let (props, supported, families) = unsafe {
            (
                instance.get_physical_device_properties(pd),
                instance.get_physical_device_features(pd),
                instance.get_physical_device_queue_family_properties(pd),
            )
        };
        if props.api_version < vk::API_VERSION_1_2
            || supported.fragment_stores_and_atomics == vk::FALSE
        {
            return None;
        }
        let family = families.iter().position(|f| {
            f.queue_flags
                .contains(vk::QueueFlags::GRAPHICS | vk::QueueFlags::COMPUTE)
        })?;
        let mut vulkan12 = vk::PhysicalDeviceVulkan12Features::default();
        let mut features2 = vk::PhysicalDeviceFeatures2::default().push_next(&mut vulkan12);
        let mut maintenance3 = vk::PhysicalDeviceMaintenance3Properties::default();
        let mut props2 = vk::PhysicalDeviceProperties2::default().push_next(&mut maintenance3);
        // SAFETY: the device supports Vulkan 1.2 (checked above), which has both queries.
        unsafe {
            instance.get_physical_device_features2(pd, &mut features2);
            instance.get_physical_device_properties2(pd, &mut props2);
        }
        let buffer_device_address = vulkan12.buffer_device_address == vk::TRUE;
        let max_memory_allocation_size = maintenance3.max_memory_allocation_size;
        Some(Self {
            raw: pd,
            queue_family: family as u32,
            props,
            supported,
            buffer_device_address,
            max_memory_allocation_size,
        })
    }

    /// Picks the best usable device: discrete > integrated > virtual > CPU, first of equals,
    /// among those whose name contains `filter` (case-insensitive) when one is given; with
    /// `index`, the index-th usable device instead, in the order [`usable_names`] lists them.
    pub(crate) fn choose(
        instance: &ash::Instance,
        filter: Option<&str>,
        index: Option<usize>,
    ) -> Result<Self> {
        let (usable, names) = Self::usable_devices(instance)?;
        if let Some(i) = index {
            let count = usable.len();
            return usable.into_iter().nth(i).ok_or_else(|| {
                anyhow!(
                    "no usable Vulkan device {i}: {count} usable of the devices present [{}]",
                    names.join(", ")
                )
            });
        }
        let mut candidates: Vec<Self> = usable
            .into_iter()
            .filter(|a| {
                filter.map_or(true, |f| {
                    device_name(&a.props)
                        .to_lowercase()
                        .contains(&f.to_lowercase())
                })
            })
            .collect();
        candidates.sort_by_key(|a| device_kind_rank(a.props.device_type).0);
        candidates.into_iter().next().ok_or_else(|| {
            anyhow!(
                "no usable Vulkan 1.2 device{} (needs graphics+compute and fragmentStoresAndAtomics); devices present: [{}]",
                filter
                    .map(|f| format!(" matching --device {f:?}"))
                    .unwrap_or_default(),
                names.join(", ")
            )
        })
    }

    /// The usable devices in the instance's order, and the names of all present.
    fn usable_devices(instance: &ash::Instance) -> Result<(Vec<Self>, Vec<String>)> {
        // SAFETY: plain query on a valid instance.
        let devices = unsafe { instance.enumerate_physical_devices()? };
        let mut usable = Vec::new();
        let mut names = Vec::new();
        for pd in devices {
            // SAFETY: plain query on a physical device enumerated from this instance.
            names.push(device_name(&unsafe {
                instance.get_physical_device_properties(pd)
            }));
            usable.extend(Self::usable(instance, pd));
        }
        Ok((usable, names))
    }

    pub(crate) fn tessellation(&self) -> bool {
        self.supported.tessellation_shader == vk::TRUE
    }

    /// "name version" of the driver, from `VkPhysicalDeviceDriverProperties`.
    fn driver(&self, instance: &ash::Instance) -> String {
        let mut driver_props = vk::PhysicalDeviceDriverProperties::default();
        let mut props2 = vk::PhysicalDeviceProperties2::default().push_next(&mut driver_props);
        // SAFETY: the device supports Vulkan 1.2 (checked in `usable`), which has this query.
        unsafe { instance.get_physical_device_properties2(self.raw, &mut props2) };
        let text = |s: Result<&std::ffi::CStr, _>| {
            s.map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default()
        };
        format!(
            "{} {}",
            text(driver_props.driver_name_as_c_str()),
            text(driver_props.driver_info_as_c_str())
        )
        .trim()
        .to_string()
    }

    /// Size of the largest device-local memory heap.
    fn device_local_bytes(&self, instance: &ash::Instance) -> u64 {
        // SAFETY: plain query on a valid physical device.
        let memory = unsafe { instance.get_physical_device_memory_properties(self.raw) };
        memory.memory_heaps[..memory.memory_heap_count as usize]
            .iter()
            .filter(|h| h.flags.contains(vk::MemoryHeapFlags::DEVICE_LOCAL))
            .map(|h| h.size)
            .max()
            .unwrap_or(0)
    }

    /// Nanoseconds per timestamp tick, when the chosen queue family can write timestamps.
    fn timestamp_period_ns(&self, instance: &ash::Instance) -> Option<f64> {
        // SAFETY: plain query on a valid physical device.
        let families = unsafe { instance.get_physical_device_queue_family_properties(self.raw) };
        (self.props.limits.timestamp_compute_and_graphics == vk::TRUE
            && families[self.queue_family as usize].timestamp_valid_bits > 0)
            .then_some(self.props.limits.timestamp_period as f64)
    }

    /// The limits and names the rest of the crate reads as `ctx.info`.
    pub(crate) fn info(&self, instance: &ash::Instance) -> DeviceInfo {
        let limits = &self.props.limits;
        DeviceInfo {
            name: device_name(&self.props),
            kind: device_kind_rank(self.props.device_type).1.to_string(),
            driver: self.driver(instance),
            api_version: version_string(self.props.api_version),
            max_storage_buffer_range: limits.max_storage_buffer_range as u64,
            max_memory_allocation_size: self.max_memory_allocation_size,
            max_compute_work_groups: limits.max_compute_work_group_count[0]
                .min(limits.max_compute_work_group_count[1]),
            max_storage_buffers_per_stage: limits
                .max_per_stage_descriptor_storage_buffers
                .min(limits.max_descriptor_set_storage_buffers),
            buffer_device_address: self.buffer_device_address,
            max_framebuffer_size: limits
                .max_framebuffer_width
                .min(limits.max_framebuffer_height),
            max_viewport_size: limits.max_viewport_dimensions[0]
                .min(limits.max_viewport_dimensions[1]),
            max_tessellation_level: limits.max_tessellation_generation_level,
            sub_pixel_precision_bits: limits.sub_pixel_precision_bits,
            tessellation: self.tessellation(),
            timestamp_period_ns: self.timestamp_period_ns(instance),
            device_local_bytes: self.device_local_bytes(instance),
        }
    }
}
