//! Shader modules, the shared descriptor/pipeline layout, compute and raster pipelines.

use std::sync::Arc;

use anyhow::{bail, Context as _, Result};
use ash::vk;

use super::{Buffer, Context};

/// Size of the push-constant block every bake pass shares (`glsl/include/bake.glsl`).
pub const PUSH_CONSTANT_BYTES: u32 = 128;

/// One descriptor set of storage buffers shared by every pass of a bake, the pipeline layout
/// built on it (with one push-constant range for all stages) and the set itself.
///
/// All passes see the same bindings, numbered in `glsl/include/bindings.glsl`; a pass simply
/// ignores the ones it does not use. That keeps binding numbers in one place.
pub struct BindingLayout {
    ctx: Arc<Context>,
    set_layout: vk::DescriptorSetLayout,
    pub(crate) pipeline_layout: vk::PipelineLayout,
    pool: vk::DescriptorPool,
    pub(crate) set: vk::DescriptorSet,
}

impl BindingLayout {
    pub fn new(ctx: &Arc<Context>, storage_buffers: u32) -> Result<Self> {
        // Past the limit lavapipe hung on the first dispatch instead of failing.
        let limit = ctx.info.max_storage_buffers_per_stage;
        if storage_buffers > limit {
            bail!(
                "the bake binds {storage_buffers} storage buffers to each shader stage; {} allows {limit} (maxPerStageDescriptorStorageBuffers)",
                ctx.info.name
            );
        }
        let bindings: Vec<_> = (0..storage_buffers)
            .map(|b| {
                vk::DescriptorSetLayoutBinding::default()
                    .binding(b)
                    .descriptor_type(vk::DescriptorType::STORAGE_BUFFER)
                    .descriptor_count(1)
                    .stage_flags(vk::ShaderStageFlags::ALL)
            })
            .collect();
        // From here `layout` owns what is made: an error below drops it, and Drop destroys
        // the handles created so far (destroying a null handle is a no-op in Vulkan).
        let mut layout = Self {
            ctx: Arc::clone(ctx),
            set_layout: vk::DescriptorSetLayout::null(),
            pipeline_layout: vk::PipelineLayout::null(),
            pool: vk::DescriptorPool::null(),
            set: vk::DescriptorSet::null(),
        };
        ctx.object_created();
        let d = &ctx.device;
        let set_info = vk::DescriptorSetLayoutCreateInfo::default().bindings(&bindings);
        // SAFETY: valid create info on a live device; the handle is owned by `layout`.
        layout.set_layout = unsafe { d.create_descriptor_set_layout(&set_info, None) }
            .context("creating the descriptor set layout")?;
        let ranges = [vk::PushConstantRange::default()
            .stage_flags(vk::ShaderStageFlags::ALL)
            .size(PUSH_CONSTANT_BYTES)];
        let layouts = [layout.set_layout];
        let layout_info = vk::PipelineLayoutCreateInfo::default()
            .set_layouts(&layouts)
            .push_constant_ranges(&ranges);
        // SAFETY: valid create info; the set layout it names is alive; owned by `layout`.
        layout.pipeline_layout = unsafe { d.create_pipeline_layout(&layout_info, None) }
            .context("creating the pipeline layout")?;
        let sizes = [vk::DescriptorPoolSize::default()
            .ty(vk::DescriptorType::STORAGE_BUFFER)
            .descriptor_count(storage_buffers.max(1))];
        let pool_info = vk::DescriptorPoolCreateInfo::default()
            .max_sets(1)
            .pool_sizes(&sizes);
        // SAFETY: valid create info; the pool is owned by `layout`.
        layout.pool = unsafe { d.create_descriptor_pool(&pool_info, None) }
            .context("creating the descriptor pool")?;
        let set_alloc = vk::DescriptorSetAllocateInfo::default()
            .descriptor_pool(layout.pool)
            .set_layouts(&layouts);
        // SAFETY: the pool was sized for exactly this one set; the pool frees it.
        layout.set = unsafe { d.allocate_descriptor_sets(&set_alloc) }
            .context("allocating the descriptor set")?[0];
        Ok(layout)
    }

    /// Points `binding` at the whole of `buffer`. Call only while no submission uses the set.
    /// A buffer past one storage-buffer range is read by address instead (`TexelAccess`).
    pub fn bind(&self, binding: u32, buffer: &Buffer) {
        debug_assert!(
            buffer.fits_one_binding(),
            "buffer '{}' bound past maxStorageBufferRange",
            buffer.name
        );
        let info = [vk::DescriptorBufferInfo::default()
            .buffer(buffer.handle)
            .offset(0)
            .range(vk::WHOLE_SIZE)];
        let write = [vk::WriteDescriptorSet::default()
            .dst_set(self.set)
            .dst_binding(binding)
            .descriptor_type(vk::DescriptorType::STORAGE_BUFFER)
            .buffer_info(&info)];
        // SAFETY: the set is not in use by a pending submission (bakes wait per direction).
        unsafe { self.ctx.device.update_descriptor_sets(&write, &[]) }
    }
}

impl Drop for BindingLayout {
    fn drop(&mut self) {
        // SAFETY: pipelines using this layout hold no reference that outlives their Drop.
        unsafe {
            let d = &self.ctx.device;
            d.destroy_descriptor_pool(self.pool, None);
            d.destroy_pipeline_layout(self.pipeline_layout, None);
            d.destroy_descriptor_set_layout(self.set_layout, None);
        }
        self.ctx.object_destroyed();
    }
}

fn shader_module(ctx: &Context, spirv: &[u32], name: &str) -> Result<vk::ShaderModule> {
    // SAFETY: the words come from shaderc at build time.
    let module = unsafe {
        ctx.device
            .create_shader_module(&vk::ShaderModuleCreateInfo::default().code(spirv), None)
    }
    .with_context(|| format!("creating shader module '{name}'"))?;
    ctx.set_name(module, name);
    Ok(module)
}

/// A compute pipeline on the shared [`BindingLayout`].
pub struct ComputePipeline {
    ctx: Arc<Context>,
    pub(crate) handle: vk::Pipeline,
}

impl ComputePipeline {
    pub fn new(
        ctx: &Arc<Context>,
        layout: &BindingLayout,
        spirv: &[u32],
        name: &str,
    ) -> Result<Self> {
        let module = ShaderModules {
            ctx,
            raw: vec![shader_module(ctx, spirv, name)?],
        };
        let stage = vk::PipelineShaderStageCreateInfo::default()
            .stage(vk::ShaderStageFlags::COMPUTE)
            .module(module.raw[0])
            .name(c"main");
        let info = [vk::ComputePipelineCreateInfo::default()
            .stage(stage)
            .layout(layout.pipeline_layout)];
        // SAFETY: valid create info; the module lives until the call returns.
        let result = unsafe {
            ctx.device
                .create_compute_pipelines(vk::PipelineCache::null(), &info, None)
        };
        drop(module); // not needed once the pipeline exists (or failed)
        let handle = result
            .map_err(|(_, e)| e)
            .with_context(|| format!("creating compute pipeline '{name}'"))?[0];
        ctx.set_name(handle, name);
        ctx.object_created();
        Ok(Self {
            ctx: Arc::clone(ctx),
            handle,
        })
    }
}

impl Drop for ComputePipeline {
    fn drop(&mut self) {
        // SAFETY: no pending submission uses the pipeline.
        unsafe { self.ctx.device.destroy_pipeline(self.handle, None) };
        self.ctx.object_destroyed();
    }
}

/// The vertex attribute formats the baker's vertex layouts use (32-bit floats).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VertexFormat {
    Float2,
    Float3,
}

impl VertexFormat {
    fn to_vk(self) -> vk::Format {
        match self {
            Self::Float2 => vk::Format::R32G32_SFLOAT,
            Self::Float3 => vk::Format::R32G32B32_SFLOAT,
        }
    }
}

/// Vertex attributes as (location, format, byte offset) in one interleaved binding.
#[derive(Clone, Debug)]
pub struct VertexLayout {
    pub stride: u32,
    pub attributes: Vec<(u32, VertexFormat, u32)>,
}

/// The stages of a raster pipeline; tessellation stages are optional.
pub struct RasterPipelineDesc<'a> {
    pub name: &'a str,
    pub vertex: &'a [u32],
    pub tess_control: Option<&'a [u32]>,
    pub tess_evaluation: Option<&'a [u32]>,
    pub fragment: &'a [u32],
    pub vertex_layout: VertexLayout,
    /// Framebuffer size: the whole bundle window (tiles are scissor rectangles in it).
    pub extent: [u32; 2],
}

/// A graphics pipeline that rasterizes into a render pass without attachments: fragments
/// only have side effects (linked-list construction), so there is nothing to write to.
pub struct RasterPipeline {
    ctx: Arc<Context>,
    pub(crate) render_pass: vk::RenderPass,
    pub(crate) framebuffer: vk::Framebuffer,
    pub(crate) handle: vk::Pipeline,
    pub extent: [u32; 2],
}

impl RasterPipeline {
    pub fn new(
        ctx: &Arc<Context>,
        layout: &BindingLayout,
        desc: &RasterPipelineDesc,
    ) -> Result<Self> {
        let subpass =
            [vk::SubpassDescription::default()
                .pipeline_bind_point(vk::PipelineBindPoint::GRAPHICS)];
        // SAFETY: valid create info; handle owned by the result or destroyed on error below.
        let render_pass = unsafe {
            ctx.device.create_render_pass(
                &vk::RenderPassCreateInfo::default().subpasses(&subpass),
                None,
            )
        }
        .context("creating attachment-less render pass")?;
        let mut pipeline = Self {
            ctx: Arc::clone(ctx),
            render_pass,
            framebuffer: vk::Framebuffer::null(),
            handle: vk::Pipeline::null(),
            extent: desc.extent,
        };
        ctx.object_created();
        pipeline.create_framebuffer(desc.extent)?;
        pipeline.handle = Self::create_pipeline(ctx, layout, render_pass, desc)?;
        ctx.set_name(pipeline.handle, desc.name);
        Ok(pipeline)
    }

    fn create_framebuffer(&mut self, extent: [u32; 2]) -> Result<()> {
        let info = vk::FramebufferCreateInfo::default()
            .render_pass(self.render_pass)
            .width(extent[0])
            .height(extent[1])
            .layers(1);
        // SAFETY: the old framebuffer (if any) is unused: callers resize between submissions.
        unsafe {
            if self.framebuffer != vk::Framebuffer::null() {
                self.ctx.device.destroy_framebuffer(self.framebuffer, None);
                self.framebuffer = vk::Framebuffer::null();
            }
            self.framebuffer = self
                .ctx
                .device
                .create_framebuffer(&info, None)
                .with_context(|| format!("creating {}x{} framebuffer", extent[0], extent[1]))?;
        }
        self.extent = extent;
        Ok(())
    }

    fn create_pipeline(
        ctx: &Context,
        layout: &BindingLayout,
        render_pass: vk::RenderPass,
        desc: &RasterPipelineDesc,
    ) -> Result<vk::Pipeline> {
        let stage_code = stage_code(desc);
        let mut modules = ShaderModules {
            ctx,
            raw: Vec::new(),
        };
        for (_, spirv, suffix) in &stage_code {
            let name = format!("{} {suffix}", desc.name);
            modules.raw.push(shader_module(ctx, spirv, &name)?);
        }
        let stages: Vec<_> = stage_code
            .iter()
            .zip(&modules.raw)
            .map(|((flags, _, _), &module)| {
                vk::PipelineShaderStageCreateInfo::default()
                    .stage(*flags)
                    .module(module)
                    .name(c"main")
            })
            .collect();
        // `modules` is dropped on return: the modules are not needed once the pipeline
        // exists (or failed).
        Self::create_graphics_pipeline(ctx, layout, render_pass, desc, &stages)
    }

    /// The fixed-function state around `stages`: vertex input from `desc.vertex_layout`,
    /// patches when tessellated, no culling, one sample, dynamic viewport and scissor.
    fn create_graphics_pipeline(
        ctx: &Context,
        layout: &BindingLayout,
        render_pass: vk::RenderPass,
        desc: &RasterPipelineDesc,
        stages: &[vk::PipelineShaderStageCreateInfo],
    ) -> Result<vk::Pipeline> {
        let tessellated = desc.tess_control.is_some() && desc.tess_evaluation.is_some();
        let binding = [vk::VertexInputBindingDescription::default()
            .binding(0)
            .stride(desc.vertex_layout.stride)
            .input_rate(vk::VertexInputRate::VERTEX)];
        let attributes: Vec<_> = desc
            .vertex_layout
            .attributes
            .iter()
            .map(|&(location, format, offset)| {
                vk::VertexInputAttributeDescription::default()
                    .location(location)
                    .binding(0)
                    .format(format.to_vk())
                    .offset(offset)
            })
            .collect();
        let vertex_input = vk::PipelineVertexInputStateCreateInfo::default()
            .vertex_binding_descriptions(&binding)
            .vertex_attribute_descriptions(&attributes);
        let input_assembly =
            vk::PipelineInputAssemblyStateCreateInfo::default().topology(if tessellated {
                vk::PrimitiveTopology::PATCH_LIST
            } else {
                vk::PrimitiveTopology::TRIANGLE_LIST
            });
        let tessellation =
            vk::PipelineTessellationStateCreateInfo::default().patch_control_points(3);
        let viewport = vk::PipelineViewportStateCreateInfo::default()
            .viewport_count(1)
            .scissor_count(1);
        // Every surface occludes from both sides: no culling. Front faces are the ones
        // wound counter-clockwise seen from their normal side; the bundle projection's
        // axes are chosen (see bake::bundle) so that this shows up as CLOCKWISE here.
        let raster = vk::PipelineRasterizationStateCreateInfo::default()
            .polygon_mode(vk::PolygonMode::FILL)
            .cull_mode(vk::CullModeFlags::NONE)
            .front_face(vk::FrontFace::CLOCKWISE)
            .line_width(1.0);
        // One sample: multisampling would duplicate list fragments along edges.
        let multisample = vk::PipelineMultisampleStateCreateInfo::default()
            .rasterization_samples(vk::SampleCountFlags::TYPE_1);
        let dynamic_states = [vk::DynamicState::VIEWPORT, vk::DynamicState::SCISSOR];
        let dynamic = vk::PipelineDynamicStateCreateInfo::default().dynamic_states(&dynamic_states);
        let mut info = vk::GraphicsPipelineCreateInfo::default()
            .stages(stages)
            .vertex_input_state(&vertex_input)
            .input_assembly_state(&input_assembly)
            .viewport_state(&viewport)
            .rasterization_state(&raster)
            .multisample_state(&multisample)
            .dynamic_state(&dynamic)
            .layout(layout.pipeline_layout)
            .render_pass(render_pass)
            .subpass(0);
        if tessellated {
            info = info.tessellation_state(&tessellation);
        }
        // SAFETY: all referenced state lives until the call returns.
        let pipelines = unsafe {
            ctx.device
                .create_graphics_pipelines(vk::PipelineCache::null(), &[info], None)
        }
        .map_err(|(_, e)| e)
        .with_context(|| format!("creating raster pipeline '{}'", desc.name))?;
        Ok(pipelines[0])
    }
}

/// The stages `desc` asks for: vertex, both tessellation stages when it has both, fragment;
/// each with the suffix of its debug name.
fn stage_code<'a>(
    desc: &RasterPipelineDesc<'a>,
) -> Vec<(vk::ShaderStageFlags, &'a [u32], &'static str)> {
    let mut stage_code = vec![(vk::ShaderStageFlags::VERTEX, desc.vertex, "vertex")];
    if let (Some(tcs), Some(tes)) = (desc.tess_control, desc.tess_evaluation) {
        stage_code.push((
            vk::ShaderStageFlags::TESSELLATION_CONTROL,
            tcs,
            "tess control",
        ));
        stage_code.push((
            vk::ShaderStageFlags::TESSELLATION_EVALUATION,
            tes,
            "tess evaluation",
        ));
    }
    stage_code.push((vk::ShaderStageFlags::FRAGMENT, desc.fragment, "fragment"));
    stage_code
}

/// Shader modules made for one pipeline, destroyed when it has been created (or failed).
struct ShaderModules<'a> {
    ctx: &'a Context,
    raw: Vec<vk::ShaderModule>,
}

impl Drop for ShaderModules<'_> {
    fn drop(&mut self) {
        for &module in &self.raw {
            // SAFETY: pipeline creation has returned, and nothing else refers to the module.
            unsafe { self.ctx.device.destroy_shader_module(module, None) };
        }
    }
}

impl Drop for RasterPipeline {
    fn drop(&mut self) {
        // SAFETY: no pending submission uses these objects.
        unsafe {
            let d = &self.ctx.device;
            if self.handle != vk::Pipeline::null() {
                d.destroy_pipeline(self.handle, None);
            }
            if self.framebuffer != vk::Framebuffer::null() {
                d.destroy_framebuffer(self.framebuffer, None);
            }
            d.destroy_render_pass(self.render_pass, None);
        }
        self.ctx.object_destroyed();
    }
}
