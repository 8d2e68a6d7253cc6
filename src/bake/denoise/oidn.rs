//! Intel Open Image Denoise's `RTLightmap` filter (the `oidn` cargo feature).
//!
//! The `oidn` crate wraps the library's device and its general `RT` filter; the light-map
//! filter, which the crate does not wrap, is one owned handle here ([`LightmapFilter`]) over
//! the crate's raw bindings. The filter reads and writes our host arrays directly (the CPU
//! device shares system memory), so nothing is copied through OIDN buffers.

use std::ffi::CStr;

use anyhow::{anyhow, Result};
use oidn::sys;

use super::{Content, Filter};

/// The library's version, as printed and written to the manifest.
const VERSION: &str = "Open Image Denoise 2.5.1";

/// An OIDN CPU device and one `RTLightmap` filter on it.
///
/// The CPU device, not the fastest one present: a light map is small beside a frame, and the
/// same scene then denoises to the same bits on every machine our users bake on.
pub struct Oidn {
    // Field order is drop order: the filter is released before its device.
    filter: LightmapFilter,
    device: oidn::Device,
    content: Content,
}

/// An owned `OIDNFilter` of type `RTLightmap`, released on drop.
struct LightmapFilter(sys::OIDNFilter);

impl Drop for LightmapFilter {
    fn drop(&mut self) {
        // SAFETY: the handle came from oidnNewFilter and is released once, here.
        unsafe { sys::oidnReleaseFilter(self.0) }
    }
}

impl Oidn {
    /// The CPU device and the light-map filter for images of `content` (in directional
    /// mode for normalized coefficients), or why the library could not make them.
    pub fn new(content: Content) -> Result<Self> {
        let device = oidn::Device::cpu()
            .map_err(|e| anyhow!("{VERSION} could not create its CPU device: {e}"))?;
        // SAFETY: the device outlives the filter (field order of `Oidn`); the type name is a
        // NUL-terminated literal.
        let handle = unsafe { sys::oidnNewFilter(device.raw(), c"RTLightmap".as_ptr()) };
        if handle.is_null() {
            let why = device
                .get_error()
                .err()
                .map_or(String::new(), |e| format!(": {e}"));
            return Err(anyhow!("{VERSION} has no RTLightmap filter{why}"));
        }
        let filter = LightmapFilter(handle);
        if content == Content::Normalized {
            // SAFETY: a live filter handle and a NUL-terminated parameter name.
            unsafe { sys::oidnSetFilterBool(filter.0, c"directional".as_ptr(), true) }
        }
        Ok(Self {
            filter,
            device,
            content,
        })
    }

    fn set_image(&self, name: &CStr, pixels: *mut f32, width: usize, height: usize) {
        // SAFETY: `pixels` holds width × height packed float3 pixels and stays alive and
        // unmoved until the filter has executed (`Filter::filter_rgb` below).
        unsafe {
            sys::oidnSetSharedFilterImage(
                self.filter.0,
                name.as_ptr(),
                pixels.cast(),
                sys::OIDNFormat_OIDN_FORMAT_FLOAT3,
                width,
                height,
                0,
                0,
                0,
            )
        }
    }
}

impl Filter for Oidn {
    fn name(&self) -> String {
        match self.content {
            Content::Light => format!("{VERSION}, RTLightmap filter, CPU device"),
            Content::Normalized => {
                format!("{VERSION}, RTLightmap filter (directional), CPU device")
            }
        }
    }

    fn content(&self) -> Content {
        self.content
    }

    fn filter_rgb(&mut self, rgb: &mut [f32], width: usize, height: usize) -> Result<()> {
        assert_eq!(
            rgb.len(),
            3 * width * height,
            "packed RGB of {width}x{height}"
        );
        let mut output = vec![0.0f32; rgb.len()];
        self.set_image(c"color", rgb.as_mut_ptr(), width, height);
        self.set_image(c"output", output.as_mut_ptr(), width, height);
        // SAFETY: both images are set to live arrays of the right size; execution is
        // synchronous, so they are not touched after this block.
        unsafe {
            sys::oidnCommitFilter(self.filter.0);
            sys::oidnExecuteFilter(self.filter.0);
        }
        self.device
            .get_error()
            .map_err(|e| anyhow!("{VERSION} failed to denoise a {width}x{height} chart: {e}"))?;
        rgb.copy_from_slice(&output);
        Ok(())
    }
}
