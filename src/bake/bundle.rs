//! The bundle pass: orthographic projection of the whole scene along one direction,
//! rasterized into per-pixel linked lists (paper section 2.1).
//!
//! The scene window is a square of side `2 r` around the scene's bounding sphere (radius `r`,
//! widened a little so jitter never pushes geometry out), `R × R` pixels. It can be cut into
//! `T × T` tiles (`lists::Tiling`) rasterized one after another into the same list buffers:
//! every tile uses the same viewport over the whole window and a scissor rectangle, so a
//! tiled direction produces exactly the fragments of an untiled one. Focus windows (see `windows`) are
//! smaller squares with the scene window's depth range, rasterized the same way.

use std::sync::Arc;

use anyhow::Result;
use glam::{Mat4, Vec3, Vec4};

use super::lists::ListBuffers;
use super::push::Push;
use super::sampling::Direction;
use crate::gpu::surface::{self, SurfacePipelines};
use crate::gpu::{GpuScene, SurfacePush};
use crate::vk::shaders;
use crate::vk::{BindingLayout, Commands, Context};

/// Where the bundle window sits in the world for one direction.
#[derive(Clone, Copy, Debug)]
pub struct Window {
    pub center: Vec3,
    /// Half the side of the square window, world units.
    pub radius: f32,
    /// The depth range: the scene's bounding sphere (the same as the square's for the scene
    /// window; a focus window covers less ground but the same depth).
    pub depth_center: Vec3,
    pub depth_radius: f32,
    pub u: Vec3,
    pub v: Vec3,
    pub forward: Vec3,
    /// Sub-pixel shift of the grid, in clip units.
    pub jitter_clip: [f32; 2],
}

impl Window {
    /// The window for `direction` over a scene of bounding sphere (`center`, `radius`),
    /// rasterized at `resolution` pixels.
    pub fn new(direction: &Direction, center: Vec3, radius: f32, resolution: u32) -> Self {
        Self::focused(direction, (center, radius), (center, radius), resolution)
    }

    /// A window whose square covers the sphere `focus` and whose depth range covers the
    /// sphere `scene`, both (centre, radius).
    pub fn focused(
        direction: &Direction,
        scene: (Vec3, f32),
        focus: (Vec3, f32),
        resolution: u32,
    ) -> Self {
        let (center, radius) = focus;
        let forward = direction.forward.normalize();
        // u × v = -forward: the window axes appear as (right, up) to a viewer looking along
        // `forward`, so a triangle wound counter-clockwise towards the viewer covers the
        // framebuffer clockwise, which the raster pipeline declares as front facing.
        let u0 = forward.any_orthonormal_vector();
        let v0 = u0.cross(forward);
        let (s, c) = direction.roll.sin_cos();
        let u = (u0 * c + v0 * s).normalize();
        let v = u.cross(forward).normalize();
        // Jitter moves the grid by up to half a pixel, i.e. the window by 1/R of its radius.
        let margin = (1.0 + 4.0 / resolution as f32) * 1.001;
        let radius = radius.max(f32::MIN_POSITIVE) * margin;
        let pixel_clip = 2.0 / resolution as f32;
        Self {
            center,
            radius,
            depth_center: scene.0,
            depth_radius: scene.1.max(f32::MIN_POSITIVE) * margin,
            u,
            v,
            forward,
            jitter_clip: [
                direction.jitter[0] * pixel_clip,
                direction.jitter[1] * pixel_clip,
            ],
        }
    }

    /// Side of one bundle pixel in world units.
    pub fn pixel_size(&self, resolution: u32) -> f32 {
        2.0 * self.radius / resolution as f32
    }

    /// World → clip of the bundle's orthographic projection, sub-pixel jitter included:
    /// x, y = window axes over the radius, z = depth over the depth range mapped to [0, 1].
    pub fn view_projection(&self) -> Mat4 {
        let inv_r = 1.0 / self.radius;
        let depth_scale = 1.0 / (2.0 * self.depth_radius);
        let row = |axis: Vec3, scale: f32, offset: f32, center: Vec3| {
            Vec4::new(
                axis.x * scale,
                axis.y * scale,
                axis.z * scale,
                offset - axis.dot(center) * scale,
            )
        };
        Mat4::from_cols_array_2d(&[
            row(self.u, inv_r, self.jitter_clip[0], self.center).to_array(),
            row(self.v, inv_r, self.jitter_clip[1], self.center).to_array(),
            row(self.forward, depth_scale, 0.5, self.depth_center).to_array(),
            [0.0, 0.0, 0.0, 1.0],
        ])
        .transpose()
    }

    /// Writes the bundle direction and its importance weight into the compute passes' push
    /// constants (the raster passes get the whole window as [`Window::view_projection`]).
    pub fn apply(&self, push: &mut Push, weight: f32) {
        push.forward = [self.forward.x, self.forward.y, self.forward.z, weight];
    }
}

/// The bundle raster: the surface pipelines with `glsl/bundle.frag`, which appends every
/// fragment to its pixel's list.
pub struct BundleRaster {
    pipelines: SurfacePipelines,
    /// Highest tessellation level the draws may ask for.
    tessellation_cap: u32,
}

/// Where one raster pass of a direction writes: a tile of a window, its counter slot, and
/// the node capacity it may fill.
#[derive(Clone, Copy, Debug)]
pub struct RasterTarget {
    pub origin: [u32; 2],
    pub size: [u32; 2],
    pub slot: u32,
    pub capacity: u32,
}

impl BundleRaster {
    /// The pipelines for `resolution²` windows; the tessellated one only when some draw of
    /// `scene` needs it.
    pub fn new(
        ctx: &Arc<Context>,
        layout: &BindingLayout,
        scene: &GpuScene,
        resolution: u32,
        tessellation_cap: u32,
    ) -> Result<Self> {
        let tessellated = scene.draws.iter().any(|d| d.tessellation.is_some());
        Ok(Self {
            pipelines: raster_pipelines(ctx, layout, [resolution; 2], tessellated)?,
            tessellation_cap,
        })
    }

    /// Records the raster of `window` into the lists of `target`: clears the tile's heads,
    /// then draws every instance, those that `deposits` marks depositing in this window.
    pub fn record(
        &self,
        commands: &Commands,
        layout: &BindingLayout,
        scene: &GpuScene,
        lists: &ListBuffers,
        (window, deposits): (&Window, &[bool]),
        target: RasterTarget,
    ) {
        lists.record_clear_heads(commands, target.size);
        commands.transfer_to_shaders();
        let mut push = SurfacePush {
            view_projection: window.view_projection().to_cols_array(),
            target: [
                target.size[0],
                target.origin[0] | (target.origin[1] << 16),
                target.slot,
                target.capacity,
            ],
            ..Default::default()
        };
        surface::record_draws(
            commands,
            &self.pipelines,
            layout,
            scene,
            &mut push,
            self.tessellation_cap,
            target.origin,
            target.size,
            Some(deposits),
        );
    }
}

/// The bundle raster's pipelines: plain, and tessellated when the scene needs it (`render`'s
/// tests compare their tessellation stages with the preview's).
pub fn raster_pipelines(
    ctx: &Arc<Context>,
    layout: &BindingLayout,
    extent: [u32; 2],
    tessellated: bool,
) -> Result<SurfacePipelines> {
    SurfacePipelines::new(
        ctx,
        layout,
        "bundle raster",
        shaders::BUNDLE_FRAG,
        extent,
        tessellated,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_axes_are_orthonormal_and_left_handed_towards_the_viewer() {
        for i in 0..200 {
            let d = crate::bake::sampling::directions::direction(5, i);
            let w = Window::new(&d, Vec3::ZERO, 1.0, 256);
            assert!((w.u.length() - 1.0).abs() < 1e-5 && (w.v.length() - 1.0).abs() < 1e-5);
            assert!(w.u.dot(w.v).abs() < 1e-5 && w.u.dot(w.forward).abs() < 1e-5);
            assert!((w.u.cross(w.v) + w.forward).length() < 1e-4);
        }
    }

    #[test]
    fn view_projection_matches_the_window_axes() {
        let d = crate::bake::sampling::directions::direction(3, 11);
        let plain = Window::new(&d, Vec3::new(1.0, -2.0, 0.5), 2.0, 256);
        let focused = Window::focused(
            &d,
            (Vec3::new(1.0, -2.0, 0.5), 20.0),
            (Vec3::new(0.5, 0.5, 0.5), 2.0),
            256,
        );
        for (w, p) in [plain, focused].into_iter().flat_map(|w| {
            [
                Vec3::ZERO,
                Vec3::new(1.0, 2.0, 3.0),
                Vec3::new(-1.5, 0.2, 0.9),
            ]
            .map(|p| (w, p))
        }) {
            let clip = w.view_projection() * p.extend(1.0);
            let rel = p - w.center;
            let expect = Vec3::new(
                rel.dot(w.u) / w.radius + w.jitter_clip[0],
                rel.dot(w.v) / w.radius + w.jitter_clip[1],
                (p - w.depth_center).dot(w.forward) / (2.0 * w.depth_radius) + 0.5,
            );
            assert!(
                (clip.truncate() - expect).length() < 1e-5,
                "{clip} vs {expect}"
            );
            assert_eq!(clip.w, 1.0);
        }
    }
}
