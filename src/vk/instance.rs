//! The Vulkan instance and, with validation on, its debug messenger.
//!
//! [`Instance`] is an owning guard: it exists from the moment `vkCreateInstance` succeeds, so
//! any later step that fails (the messenger, device choice, device creation) drops it and the
//! instance is destroyed with no hand-written clean-up on the error path.

use std::ffi::{c_void, CStr};
use std::sync::Mutex;

use anyhow::{bail, Context as _, Result};
use ash::vk;

const VALIDATION_LAYER: &CStr = c"VK_LAYER_KHRONOS_validation";

/// Messages from the validation layer, kept where the debug callback can reach them.
pub(crate) struct ValidationSink {
    pub(crate) messages: Mutex<Vec<String>>,
}

/// The debug-utils loader and the messenger that feeds the [`ValidationSink`].
struct DebugMessenger {
    loader: ash::ext::debug_utils::Instance,
    raw: vk::DebugUtilsMessengerEXT,
}

/// Owns the loader entry, the instance, the messenger and the sink the messenger writes to.
pub(crate) struct Instance {
    entry: ash::Entry,
    raw: ash::Instance,
    debug: Option<DebugMessenger>,
    /// Boxed so its address, handed to the messenger, survives moves of `Instance`.
    sink: Box<ValidationSink>,
}

unsafe extern "system" fn debug_callback(
    severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    _types: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    user: *mut c_void,
) -> vk::Bool32 {
    // SAFETY: `user` is the boxed sink owned by the Instance, which destroys the messenger
    // before dropping the box; `data` is valid for the duration of the callback.
    let (sink, data) = unsafe { (&*(user as *const ValidationSink), &*data) };
    // SAFETY: the layer passes a NUL-terminated message (or null, handled by ash).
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

/// Fails with an actionable message when the validation layer is not installed.
fn require_validation_layer(entry: &ash::Entry) -> Result<()> {
    // SAFETY: plain query on a loaded entry.
    let available = unsafe { entry.enumerate_instance_layer_properties()? };
    let found = available
        .iter()
        .any(|l| l.layer_name_as_c_str().ok() == Some(VALIDATION_LAYER));
    if !found {
        bail!("BUNDLEBAKE_VALIDATION=1 but VK_LAYER_KHRONOS_validation is not installed (Debian: vulkan-validationlayers)");
    }
    Ok(())
}

impl Instance {
    /// Loads Vulkan and creates a headless 1.2 instance, with the validation layer and a
    /// messenger collecting its warnings and errors when `validation` is set.
    pub(crate) fn new(validation: bool) -> Result<Self> {
        // SAFETY: loading the system Vulkan loader; failure is reported as an error.
        let entry = unsafe { ash::Entry::load() }
            .context("could not load the Vulkan loader (install libvulkan1 and a driver such as mesa-vulkan-drivers)")?;

        let mut layers = Vec::new();
        let mut extensions = Vec::new();
        if validation {
            require_validation_layer(&entry)?;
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
        let raw = unsafe { entry.create_instance(&create_info, None) }
            .context("vkCreateInstance failed")?;

        let mut instance = Self {
            entry,
            raw,
            debug: None,
            sink: Box::new(ValidationSink {
                messages: Mutex::new(Vec::new()),
            }),
        };
        if validation {
            // On failure `instance` is dropped here, which destroys the instance.
            instance.debug = Some(instance.create_messenger()?);
        }
        Ok(instance)
    }

    fn create_messenger(&self) -> Result<DebugMessenger> {
        let loader = ash::ext::debug_utils::Instance::new(&self.entry, &self.raw);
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
            .user_data(&*self.sink as *const ValidationSink as *mut c_void);
        // SAFETY: the sink outlives the messenger (Drop destroys the messenger first).
        let raw = unsafe { loader.create_debug_utils_messenger(&info, None) }
            .context("creating the validation debug messenger")?;
        Ok(DebugMessenger { loader, raw })
    }

    pub(crate) fn raw(&self) -> &ash::Instance {
        &self.raw
    }

    pub(crate) fn validation_enabled(&self) -> bool {
        self.debug.is_some()
    }

    pub(crate) fn sink(&self) -> &ValidationSink {
        &self.sink
    }
}

impl std::ops::Deref for Instance {
    type Target = ash::Instance;
    fn deref(&self) -> &ash::Instance {
        &self.raw
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        // SAFETY: whoever holds a device made from this instance drops it first (Context's
        // field order, or `?` unwinding the creation in reverse); the messenger goes before
        // the instance it was made from, and before the sink it points to.
        unsafe {
            if let Some(debug) = self.debug.take() {
                debug.loader.destroy_debug_utils_messenger(debug.raw, None);
            }
            self.raw.destroy_instance(None);
        }
    }
}
