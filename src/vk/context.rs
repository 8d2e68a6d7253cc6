//! Instance, device choice, queue and allocator.

use std::ffi::{c_void, CStr, CString};
use std::mem::ManuallyDrop;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use anyhow::{anyhow, bail, Context as _, Result};
use ash::vk;
use gpu_allocator::vulkan::{Allocator, AllocatorCreateDesc};

const VALIDATION_LAYER: &CStr = c"VK_LAYER_KHRONOS_validation";

/// How to create a [`Context`].
#[derive(Clone, Debug, Default)]
pub struct ContextDesc {
    /// Enable `VK_LAYER_KHRONOS_validation` and collect its messages (see
    /// [`Context::validation_messages`]). Defaults to the `BUNDLEBAKE_VALIDATION=1` variable.
    pub validation: bool,
    /// Pick the first device whose name contains this (case-insensitive).
    pub device_filter: Option<String>,
}

impl ContextDesc {
    /// Validation from `BUNDLEBAKE_VALIDATION`, device filter as given.
    pub fn from_env(device_filter: Option<String>) -> Self {
        let validation = std::env::var("BUNDLEBAKE_VALIDATION").is_ok_and(|v| v == "1");
        Self {
            validation,
            device_filter,
        }
    }
}

/// What the rest of the crate needs to know about the chosen device.
#[derive(Clone, Debug)]
pub struct DeviceInfo {
    pub name: String,
    pub kind: String,
    pub driver: String,
    pub api_version: String,
    pub max_storage_buffer_range: u64,
    pub max_framebuffer_size: u32,
    pub max_viewport_size: u32,
    pub max_tessellation_level: u32,
    pub tessellation: bool,
    /// Nanoseconds per timestamp tick, when the queue supports timestamps.
    pub timestamp_period_ns: Option<f64>,
    pub device_local_bytes: u64,
}

/// Messages from the validation layer, kept where the debug callback can reach them.
struct ValidationSink {
    messages: Mutex<Vec<String>>,
}

/// The Vulkan instance, device, queue and allocator, shared by all GPU objects.
pub struct Context {
    pub(crate) entry: ash::Entry,
    pub(crate) instance: ash::Instance,
    debug: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
    pub(crate) debug_device: Option<ash::ext::debug_utils::Device>,
    pub(crate) device: ash::Device,
    pub(crate) queue: vk::Queue,
    pub(crate) queue_family: u32,
    pub(crate) allocator: ManuallyDrop<Mutex<Allocator>>,
    sink: Box<ValidationSink>,
    live_objects: AtomicUsize,
    allocated_bytes: AtomicUsize,
    peak_allocated_bytes: AtomicUsize,
    pub info: DeviceInfo,
}

unsafe extern "system" fn debug_callback(
    severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    _types: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    user: *mut c_void,
) -> vk::Bool32 {
    // SAFETY: `user` is the boxed sink owned by the Context, which destroys the messenger
    // before dropping the box; `data` is valid for the duration of the callback.
    let (sink, data) = unsafe { (&*(user as *const ValidationSink), &*data) };
    let text = unsafe { data.message_as_c_str() }
        .map(|m| m.to_string_lossy().into_owned())
        .unwrap_or_default();
    let level = if severity.contains(vk::DebugUtilsMessageSeverityFlagsEXT::ERROR) {
        "error"
    } else {
        "warning"
    };
    eprintln!("vulkan validation {level}: {text}");
    if let Ok(mut messages) = sink.messages.lock() {
        messages.push(format!("{level}: {text}"));
    }
    vk::FALSE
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

impl Context {
    /// Creates a headless instance and device. Devices are ranked discrete > integrated >
    /// virtual > CPU; `desc.device_filter` restricts the choice by name.
    pub fn new(desc: &ContextDesc) -> Result<std::sync::Arc<Self>> {
        // SAFETY: loading the system Vulkan loader; failure is reported as an error.
        let entry = unsafe { ash::Entry::load() }
            .context("could not load the Vulkan loader (install libvulkan1 and a driver such as mesa-vulkan-drivers)")?;

        let mut layers = Vec::new();
        let mut extensions = Vec::new();
        if desc.validation {
            // SAFETY: plain query on a loaded entry.
            let available = unsafe { entry.enumerate_instance_layer_properties()? };
            let found = available
                .iter()
                .any(|l| l.layer_name_as_c_str().ok() == Some(VALIDATION_LAYER));
            if !found {
                bail!("BUNDLEBAKE_VALIDATION=1 but VK_LAYER_KHRONOS_validation is not installed (Debian: vulkan-validationlayers)");
            }
            layers.push(VALIDATION_LAYER.as_ptr());
            extensions.push(ash::ext::debug_utils::NAME.as_ptr());
        }

        let app_name = c"bundlebake";
        let app = vk::ApplicationInfo::default()
            .application_name(app_name)
            .engine_name(app_name)
            .api_version(vk::API_VERSION_1_2);
        let create_info = vk::InstanceCreateInfo::default()
            .application_info(&app)
            .enabled_layer_names(&layers)
            .enabled_extension_names(&extensions);
        // SAFETY: create_info and the strings it points to outlive the call.
        let instance = unsafe { entry.create_instance(&create_info, None) }
            .context("vkCreateInstance failed")?;

        let sink = Box::new(ValidationSink {
            messages: Mutex::new(Vec::new()),
        });
        let debug = if desc.validation {
            let loader = ash::ext::debug_utils::Instance::new(&entry, &instance);
            let info = vk::DebugUtilsMessengerCreateInfoEXT::default()
                .message_severity(
                    vk::DebugUtilsMessageSeverityFlagsEXT::WARNING
                        | vk::DebugUtilsMessageSeverityFlagsEXT::ERROR,
                )
                .message_type(
                    vk::DebugUtilsMessageTypeFlagsEXT::GENERAL
                        | vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION
                        | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE,
                )
                .pfn_user_callback(Some(debug_callback))
                .user_data(&*sink as *const ValidationSink as *mut c_void);
            // SAFETY: the sink outlives the messenger (destroyed first in Drop).
            let messenger = unsafe { loader.create_debug_utils_messenger(&info, None)? };
            Some((loader, messenger))
        } else {
            None
        };

        match Self::pick_and_create_device(entry, instance, debug, sink, desc) {
            Ok(ctx) => Ok(std::sync::Arc::new(ctx)),
            Err(e) => Err(e),
        }
    }

    fn pick_and_create_device(
        entry: ash::Entry,
        instance: ash::Instance,
        debug: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
        sink: Box<ValidationSink>,
        desc: &ContextDesc,
    ) -> Result<Self> {
        let destroy_instance = |instance: &ash::Instance,
                                debug: &Option<(
            ash::ext::debug_utils::Instance,
            vk::DebugUtilsMessengerEXT,
        )>| {
            // SAFETY: no device was created from this instance yet.
            unsafe {
                if let Some((loader, messenger)) = debug {
                    loader.destroy_debug_utils_messenger(*messenger, None);
                }
                instance.destroy_instance(None);
            }
        };

        let chosen = (|| -> Result<(vk::PhysicalDevice, u32, vk::PhysicalDeviceProperties)> {
            // SAFETY: plain queries on a valid instance.
            let devices = unsafe { instance.enumerate_physical_devices()? };
            let mut candidates = Vec::new();
            let mut names = Vec::new();
            for pd in devices {
                let props = unsafe { instance.get_physical_device_properties(pd) };
                let name = props
                    .device_name_as_c_str()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default();
                names.push(name.clone());
                if let Some(filter) = &desc.device_filter {
                    if !name.to_lowercase().contains(&filter.to_lowercase()) {
                        continue;
                    }
                }
                if props.api_version < vk::API_VERSION_1_2 {
                    continue;
                }
                let features = unsafe { instance.get_physical_device_features(pd) };
                if features.fragment_stores_and_atomics == vk::FALSE {
                    continue;
                }
                let families = unsafe { instance.get_physical_device_queue_family_properties(pd) };
                let Some(family) = families.iter().position(|f| {
                    f.queue_flags
                        .contains(vk::QueueFlags::GRAPHICS | vk::QueueFlags::COMPUTE)
                }) else {
                    continue;
                };
                candidates.push((
                    device_kind_rank(props.device_type).0,
                    pd,
                    family as u32,
                    props,
                ));
            }
            candidates.sort_by_key(|c| c.0);
            match candidates.into_iter().next() {
                Some((_, pd, family, props)) => Ok((pd, family, props)),
                None => Err(anyhow!(
                    "no usable Vulkan 1.2 device{} (needs graphics+compute and fragmentStoresAndAtomics); devices present: [{}]",
                    desc.device_filter
                        .as_ref()
                        .map(|f| format!(" matching --device {f:?}"))
                        .unwrap_or_default(),
                    names.join(", ")
                )),
            }
        })();
        let (physical_device, queue_family, props) = match chosen {
            Ok(c) => c,
            Err(e) => {
                destroy_instance(&instance, &debug);
                return Err(e);
            }
        };

        // SAFETY: plain queries on a valid physical device.
        let supported = unsafe { instance.get_physical_device_features(physical_device) };
        let features = vk::PhysicalDeviceFeatures::default()
            .fragment_stores_and_atomics(true)
            .tessellation_shader(supported.tessellation_shader == vk::TRUE);
        let priorities = [1.0f32];
        let queue_info = [vk::DeviceQueueCreateInfo::default()
            .queue_family_index(queue_family)
            .queue_priorities(&priorities)];
        let device_info = vk::DeviceCreateInfo::default()
            .queue_create_infos(&queue_info)
            .enabled_features(&features);
        // SAFETY: create info outlives the call; the physical device came from this instance.
        let device = match unsafe { instance.create_device(physical_device, &device_info, None) } {
            Ok(d) => d,
            Err(e) => {
                destroy_instance(&instance, &debug);
                return Err(anyhow!("vkCreateDevice failed: {e}"));
            }
        };
        // SAFETY: the queue family and index were requested at device creation.
        let queue = unsafe { device.get_device_queue(queue_family, 0) };

        let allocator = match Allocator::new(&AllocatorCreateDesc {
            instance: instance.clone(),
            device: device.clone(),
            physical_device,
            debug_settings: Default::default(),
            buffer_device_address: false,
            allocation_sizes: Default::default(),
        }) {
            Ok(a) => a,
            Err(e) => {
                // SAFETY: nothing was created from the device yet.
                unsafe { device.destroy_device(None) };
                destroy_instance(&instance, &debug);
                return Err(anyhow!("creating the memory allocator: {e}"));
            }
        };

        let families =
            unsafe { instance.get_physical_device_queue_family_properties(physical_device) };
        let timestamp_period_ns = (props.limits.timestamp_compute_and_graphics == vk::TRUE
            && families[queue_family as usize].timestamp_valid_bits > 0)
            .then_some(props.limits.timestamp_period as f64);
        let memory = unsafe { instance.get_physical_device_memory_properties(physical_device) };
        let device_local_bytes = memory.memory_heaps[..memory.memory_heap_count as usize]
            .iter()
            .filter(|h| h.flags.contains(vk::MemoryHeapFlags::DEVICE_LOCAL))
            .map(|h| h.size)
            .max()
            .unwrap_or(0);
        let mut driver_props = vk::PhysicalDeviceDriverProperties::default();
        let mut props2 = vk::PhysicalDeviceProperties2::default().push_next(&mut driver_props);
        unsafe { instance.get_physical_device_properties2(physical_device, &mut props2) };
        let driver = format!(
            "{} {}",
            driver_props
                .driver_name_as_c_str()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default(),
            driver_props
                .driver_info_as_c_str()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default()
        )
        .trim()
        .to_string();

        let info = DeviceInfo {
            name: props
                .device_name_as_c_str()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
            kind: device_kind_rank(props.device_type).1.to_string(),
            driver,
            api_version: version_string(props.api_version),
            max_storage_buffer_range: props.limits.max_storage_buffer_range as u64,
            max_framebuffer_size: props
                .limits
                .max_framebuffer_width
                .min(props.limits.max_framebuffer_height),
            max_viewport_size: props.limits.max_viewport_dimensions[0]
                .min(props.limits.max_viewport_dimensions[1]),
            max_tessellation_level: props.limits.max_tessellation_generation_level,
            tessellation: supported.tessellation_shader == vk::TRUE,
            timestamp_period_ns,
            device_local_bytes,
        };

        let debug_device = debug
            .as_ref()
            .map(|_| ash::ext::debug_utils::Device::new(&instance, &device));

        Ok(Self {
            entry,
            instance,
            debug,
            debug_device,
            device,
            queue,
            queue_family,
            allocator: ManuallyDrop::new(Mutex::new(allocator)),
            sink,
            live_objects: AtomicUsize::new(0),
            allocated_bytes: AtomicUsize::new(0),
            peak_allocated_bytes: AtomicUsize::new(0),
            info,
        })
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
        self.sink
            .messages
            .lock()
            .map(|m| m.clone())
            .unwrap_or_default()
    }

    pub fn validation_enabled(&self) -> bool {
        self.debug.is_some()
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
        // SAFETY: every wrapper holds an Arc<Context>, so none is alive here; the allocator
        // goes before the device it allocated from, the messenger before the sink it points to.
        unsafe {
            let _ = self.device.device_wait_idle();
            ManuallyDrop::drop(&mut self.allocator);
            self.device.destroy_device(None);
            if let Some((loader, messenger)) = self.debug.take() {
                loader.destroy_debug_utils_messenger(messenger, None);
            }
            self.instance.destroy_instance(None);
        }
        let _ = &self.entry;
    }
}
