//! Command recording, submission and the few barriers the bake needs.

use std::sync::Arc;

use anyhow::{Context as _, Result};
use ash::vk;

use super::{BindingLayout, Buffer, ComputePipeline, Context, RasterPipeline};

/// One command pool, one primary command buffer and a fence: record, submit, wait.
pub struct Commands {
    ctx: Arc<Context>,
    pool: vk::CommandPool,
    cmd: vk::CommandBuffer,
    fence: vk::Fence,
}

/// A memory dependency between two groups of pipeline stages.
#[derive(Clone, Copy)]
struct Hazard {
    src_stage: vk::PipelineStageFlags,
    src_access: vk::AccessFlags,
    dst_stage: vk::PipelineStageFlags,
    dst_access: vk::AccessFlags,
}

const SHADER_RW: vk::AccessFlags = vk::AccessFlags::from_raw(
    vk::AccessFlags::SHADER_READ.as_raw() | vk::AccessFlags::SHADER_WRITE.as_raw(),
);

impl Commands {
    pub fn new(ctx: &Arc<Context>, name: &str) -> Result<Self> {
        let pool_info = vk::CommandPoolCreateInfo::default()
            .queue_family_index(ctx.queue_family)
            .flags(vk::CommandPoolCreateFlags::TRANSIENT);
        // SAFETY: valid create info on a live device; the pool is owned by `commands` below.
        let pool = unsafe { ctx.device.create_command_pool(&pool_info, None) }
            .context("creating command pool")?;
        ctx.object_created();
        // From here `commands` owns what is made: an error below drops it, destroying the pool
        // (which frees its command buffer) and the fence if there is one (a null fence is a
        // no-op to destroy).
        let mut commands = Self {
            ctx: Arc::clone(ctx),
            pool,
            cmd: vk::CommandBuffer::null(),
            fence: vk::Fence::null(),
        };
        let alloc = vk::CommandBufferAllocateInfo::default()
            .command_pool(pool)
            .level(vk::CommandBufferLevel::PRIMARY)
            .command_buffer_count(1);
        // SAFETY: the pool is alive; it owns and frees the buffer.
        commands.cmd = unsafe { ctx.device.allocate_command_buffers(&alloc) }
            .context("allocating command buffer")?[0];
        // SAFETY: valid create info; the fence is owned by `commands`.
        commands.fence = unsafe {
            ctx.device
                .create_fence(&vk::FenceCreateInfo::default(), None)
        }
        .context("creating fence")?;
        ctx.set_name(pool, name);
        ctx.set_name(commands.cmd, name);
        Ok(commands)
    }

    /// Starts recording. Opens with a full memory barrier so this submission sees every
    /// write of the previous one (see the module header).
    pub fn begin(&mut self) -> Result<()> {
        // SAFETY: the previous submission was waited on in `submit_and_wait`.
        unsafe {
            self.ctx
                .device
                .reset_command_pool(self.pool, vk::CommandPoolResetFlags::empty())?;
            self.ctx.device.begin_command_buffer(
                self.cmd,
                &vk::CommandBufferBeginInfo::default()
                    .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT),
            )?;
        }
        self.full_barrier();
        Ok(())
    }

    /// Ends recording, submits, and blocks until the GPU is done. Makes results host-visible.
    pub fn submit_and_wait(&mut self) -> Result<()> {
        self.barrier(Hazard {
            src_stage: vk::PipelineStageFlags::ALL_COMMANDS,
            src_access: vk::AccessFlags::MEMORY_WRITE,
            dst_stage: vk::PipelineStageFlags::HOST,
            dst_access: vk::AccessFlags::HOST_READ,
        });
        let cmds = [self.cmd];
        let submit = [vk::SubmitInfo::default().command_buffers(&cmds)];
        // SAFETY: the command buffer is fully recorded; the fence is unsignalled.
        unsafe {
            self.ctx.device.end_command_buffer(self.cmd)?;
            self.ctx
                .device
                .queue_submit(self.ctx.queue, &submit, self.fence)
                .context("vkQueueSubmit failed")?;
            self.ctx
                .device
                .wait_for_fences(&[self.fence], true, u64::MAX)
                .context("waiting for the GPU (device lost?)")?;
            self.ctx.device.reset_fences(&[self.fence])?;
        }
        Ok(())
    }

    fn barrier(&self, h: Hazard) {
        let barrier = [vk::MemoryBarrier::default()
            .src_access_mask(h.src_access)
            .dst_access_mask(h.dst_access)];
        // SAFETY: recording state; a global memory barrier has no handles to validate.
        unsafe {
            self.ctx.device.cmd_pipeline_barrier(
                self.cmd,
                h.src_stage,
                h.dst_stage,
                vk::DependencyFlags::empty(),
                &barrier,
                &[],
                &[],
            )
        }
    }

    /// Fills/copies done, shaders (fragment or compute) may now read and write the buffers.
    pub fn transfer_to_shaders(&self) {
        self.barrier(Hazard {
            src_stage: vk::PipelineStageFlags::TRANSFER,
            src_access: vk::AccessFlags::TRANSFER_WRITE,
            dst_stage: vk::PipelineStageFlags::FRAGMENT_SHADER
                | vk::PipelineStageFlags::COMPUTE_SHADER,
            dst_access: SHADER_RW,
        });
    }

    /// The bundle raster wrote linked lists; the exchange compute pass reads them.
    pub fn raster_to_compute(&self) {
        self.barrier(Hazard {
            src_stage: vk::PipelineStageFlags::FRAGMENT_SHADER,
            src_access: vk::AccessFlags::SHADER_WRITE,
            dst_stage: vk::PipelineStageFlags::COMPUTE_SHADER,
            dst_access: SHADER_RW,
        });
    }

    /// A compute pass wrote what a later compute pass reads.
    pub fn compute_to_compute(&self) {
        self.barrier(Hazard {
            src_stage: vk::PipelineStageFlags::COMPUTE_SHADER,
            src_access: vk::AccessFlags::SHADER_WRITE,
            dst_stage: vk::PipelineStageFlags::COMPUTE_SHADER,
            dst_access: SHADER_RW,
        });
    }

    /// A compute pass wrote what a later compute pass reads, its workgroup counts included
    /// (`dispatch_indirect`).
    pub fn compute_to_indirect(&self) {
        self.barrier(Hazard {
            src_stage: vk::PipelineStageFlags::COMPUTE_SHADER,
            src_access: vk::AccessFlags::SHADER_WRITE,
            dst_stage: vk::PipelineStageFlags::DRAW_INDIRECT
                | vk::PipelineStageFlags::COMPUTE_SHADER,
            dst_access: vk::AccessFlags::INDIRECT_COMMAND_READ | SHADER_RW,
        });
    }

    /// A compute pass wrote what a copy then reads.
    pub fn compute_to_transfer(&self) {
        self.barrier(Hazard {
            src_stage: vk::PipelineStageFlags::COMPUTE_SHADER,
            src_access: vk::AccessFlags::SHADER_WRITE,
            dst_stage: vk::PipelineStageFlags::TRANSFER,
            dst_access: vk::AccessFlags::TRANSFER_READ,
        });
    }

    /// Compute reads of the lists end before the next tile clears and rebuilds them.
    pub fn compute_to_next_raster(&self) {
        self.barrier(Hazard {
            src_stage: vk::PipelineStageFlags::COMPUTE_SHADER,
            src_access: SHADER_RW,
            dst_stage: vk::PipelineStageFlags::TRANSFER | vk::PipelineStageFlags::FRAGMENT_SHADER,
            dst_access: vk::AccessFlags::TRANSFER_WRITE | SHADER_RW,
        });
    }

    /// Fills `buffer` with a repeated 32-bit word.
    pub fn fill(&self, buffer: &Buffer, value: u32) {
        // SAFETY: recording state; whole-size fill of a buffer created with TRANSFER_DST.
        unsafe {
            self.ctx
                .device
                .cmd_fill_buffer(self.cmd, buffer.handle, 0, vk::WHOLE_SIZE, value)
        }
    }

    /// Fills `bytes` of `buffer` from `offset` (both multiples of 4; clamped to the buffer).
    pub fn fill_range(&self, buffer: &Buffer, offset: u64, bytes: u64, value: u32) {
        let offset = offset.min(buffer.size.saturating_sub(4));
        // SAFETY: as `fill`; the range lies within the buffer.
        unsafe {
            self.ctx.device.cmd_fill_buffer(
                self.cmd,
                buffer.handle,
                offset,
                bytes.min(buffer.size - offset).max(4),
                value,
            )
        }
    }

    /// Resets the four words at `offset` of a list that a shader grows and a later pass is
    /// dispatched over (`dispatch_indirect`): workgroup counts (0, 1, 1), then 0 entries.
    pub fn clear_dispatch_list(&self, buffer: &Buffer, offset: u64) {
        self.fill_range(buffer, offset, 4, 0);
        self.fill_range(buffer, offset + 4, 8, 1);
        self.fill_range(buffer, offset + 12, 4, 0);
    }

    /// Everything recorded so far ends before anything recorded next begins (between two
    /// directions of one submission).
    pub fn full_barrier(&self) {
        self.barrier(Hazard {
            src_stage: vk::PipelineStageFlags::ALL_COMMANDS,
            src_access: vk::AccessFlags::MEMORY_WRITE,
            dst_stage: vk::PipelineStageFlags::ALL_COMMANDS,
            dst_access: vk::AccessFlags::MEMORY_READ | vk::AccessFlags::MEMORY_WRITE,
        });
    }

    pub fn copy(&self, src: &Buffer, dst: &Buffer, bytes: u64) {
        let region = [vk::BufferCopy::default().size(bytes)];
        // SAFETY: recording state; both buffers are at least `bytes` long.
        unsafe {
            self.ctx
                .device
                .cmd_copy_buffer(self.cmd, src.handle, dst.handle, &region)
        }
    }

    /// Copies `bytes` from `src` at `src_offset` to `dst` at `dst_offset`.
    pub fn copy_range(
        &self,
        src: &Buffer,
        src_offset: u64,
        dst: &Buffer,
        dst_offset: u64,
        bytes: u64,
    ) {
        let region = [vk::BufferCopy::default()
            .src_offset(src_offset)
            .dst_offset(dst_offset)
            .size(bytes)];
        // SAFETY: recording state; both ranges lie within their buffers (checked by callers).
        unsafe {
            self.ctx
                .device
                .cmd_copy_buffer(self.cmd, src.handle, dst.handle, &region)
        }
    }

    fn push(&self, layout: &BindingLayout, push: &[u8]) {
        // SAFETY: the layout's push range covers all stages and `push.len()` bytes.
        unsafe {
            self.ctx.device.cmd_push_constants(
                self.cmd,
                layout.pipeline_layout,
                vk::ShaderStageFlags::ALL,
                0,
                push,
            )
        }
    }

    /// Binds `pipeline` with the shared descriptor set and dispatches `groups` workgroups.
    pub fn dispatch(
        &self,
        pipeline: &ComputePipeline,
        layout: &BindingLayout,
        push: &[u8],
        groups: [u32; 3],
    ) {
        self.bind_compute(pipeline, layout, push);
        // SAFETY: recording state outside a render pass, a compute pipeline bound.
        unsafe {
            self.ctx
                .device
                .cmd_dispatch(self.cmd, groups[0], groups[1], groups[2])
        }
    }

    /// As `dispatch`, with the workgroup counts read by the GPU from three words of `args`
    /// at `offset` (a buffer made with `BufferDesc::indirect_storage`), which an earlier
    /// pass wrote ([`Commands::compute_to_indirect`] between them).
    pub fn dispatch_indirect(
        &self,
        pipeline: &ComputePipeline,
        layout: &BindingLayout,
        push: &[u8],
        args: &Buffer,
        offset: u64,
    ) {
        self.bind_compute(pipeline, layout, push);
        // SAFETY: as `dispatch`; `args` has INDIRECT_BUFFER usage and 12 bytes at `offset`.
        unsafe {
            self.ctx
                .device
                .cmd_dispatch_indirect(self.cmd, args.handle, offset)
        }
    }

    fn bind_compute(&self, pipeline: &ComputePipeline, layout: &BindingLayout, push: &[u8]) {
        // SAFETY: recording state outside a render pass; set and pipeline share `layout`.
        unsafe {
            self.ctx.device.cmd_bind_pipeline(
                self.cmd,
                vk::PipelineBindPoint::COMPUTE,
                pipeline.handle,
            );
            self.ctx.device.cmd_bind_descriptor_sets(
                self.cmd,
                vk::PipelineBindPoint::COMPUTE,
                layout.pipeline_layout,
                0,
                &[layout.set],
                &[],
            );
        }
        self.push(layout, push);
    }

    /// Begins the attachment-less render pass of `pipeline` with a viewport covering its
    /// whole framebuffer, drawing only inside the scissor rectangle (`origin`, `size`). Tiles
    /// share one viewport, so every tile rasterizes exactly the fragments an untiled pass
    /// would, bit for bit.
    pub fn begin_raster(
        &self,
        pipeline: &RasterPipeline,
        layout: &BindingLayout,
        origin: [u32; 2],
        size: [u32; 2],
    ) {
        let area = vk::Rect2D {
            offset: vk::Offset2D {
                x: origin[0] as i32,
                y: origin[1] as i32,
            },
            extent: vk::Extent2D {
                width: size[0],
                height: size[1],
            },
        };
        let begin = vk::RenderPassBeginInfo::default()
            .render_pass(pipeline.render_pass)
            .framebuffer(pipeline.framebuffer)
            .render_area(area);
        let viewport = [vk::Viewport {
            x: 0.0,
            y: 0.0,
            width: pipeline.extent[0] as f32,
            height: pipeline.extent[1] as f32,
            min_depth: 0.0,
            max_depth: 1.0,
        }];
        // SAFETY: recording state; render pass, framebuffer and pipeline are compatible.
        unsafe {
            let d = &self.ctx.device;
            d.cmd_begin_render_pass(self.cmd, &begin, vk::SubpassContents::INLINE);
            d.cmd_bind_pipeline(self.cmd, vk::PipelineBindPoint::GRAPHICS, pipeline.handle);
            d.cmd_bind_descriptor_sets(
                self.cmd,
                vk::PipelineBindPoint::GRAPHICS,
                layout.pipeline_layout,
                0,
                &[layout.set],
                &[],
            );
            d.cmd_set_viewport(self.cmd, 0, &viewport);
            d.cmd_set_scissor(self.cmd, 0, &[area]);
        }
    }

    pub fn bind_geometry(&self, vertices: &Buffer, indices: &Buffer) {
        // SAFETY: recording inside a render pass; buffers have vertex/index usage.
        unsafe {
            self.ctx
                .device
                .cmd_bind_vertex_buffers(self.cmd, 0, &[vertices.handle], &[0]);
            self.ctx.device.cmd_bind_index_buffer(
                self.cmd,
                indices.handle,
                0,
                vk::IndexType::UINT32,
            );
        }
    }

    /// Draws `index_count` indices from `first_index` with the given push constants.
    pub fn draw_indexed(
        &self,
        layout: &BindingLayout,
        push: &[u8],
        first_index: u32,
        index_count: u32,
    ) {
        self.draw_indexed_instanced(layout, push, first_index, index_count, 1);
    }

    /// As `draw_indexed`, `instances` times (`gl_InstanceIndex` 0 to `instances` - 1).
    pub fn draw_indexed_instanced(
        &self,
        layout: &BindingLayout,
        push: &[u8],
        first_index: u32,
        index_count: u32,
        instances: u32,
    ) {
        self.push(layout, push);
        // SAFETY: recording inside a render pass with geometry bound.
        unsafe {
            self.ctx
                .device
                .cmd_draw_indexed(self.cmd, index_count, instances, first_index, 0, 0)
        }
    }

    pub fn end_raster(&self) {
        // SAFETY: a render pass was begun by `begin_raster`.
        unsafe { self.ctx.device.cmd_end_render_pass(self.cmd) }
    }

    pub fn reset_timestamps(&self, pool: &TimestampPool) {
        // SAFETY: recording outside a render pass; the range lies within the pool.
        unsafe {
            self.ctx
                .device
                .cmd_reset_query_pool(self.cmd, pool.pool, 0, pool.count)
        }
    }

    /// Writes timestamp `index` once all previously recorded work has finished.
    pub fn timestamp(&self, pool: &TimestampPool, index: u32) {
        if index < pool.count {
            // SAFETY: the query was reset in this command buffer before use.
            unsafe {
                self.ctx.device.cmd_write_timestamp(
                    self.cmd,
                    vk::PipelineStageFlags::BOTTOM_OF_PIPE,
                    pool.pool,
                    index,
                )
            }
        }
    }
}

impl Drop for Commands {
    fn drop(&mut self) {
        // SAFETY: every submission was waited on; the pool frees its command buffer.
        unsafe {
            self.ctx.device.destroy_fence(self.fence, None);
            self.ctx.device.destroy_command_pool(self.pool, None);
        }
        self.ctx.object_destroyed();
    }
}

/// A pool of timestamp queries, read back in nanoseconds.
pub struct TimestampPool {
    ctx: Arc<Context>,
    pool: vk::QueryPool,
    count: u32,
    period_ns: f64,
}

impl TimestampPool {
    /// `None` when the device's queue has no timestamps.
    pub fn new(ctx: &Arc<Context>, count: u32) -> Result<Option<Self>> {
        let Some(period_ns) = ctx.info.timestamp_period_ns else {
            return Ok(None);
        };
        let info = vk::QueryPoolCreateInfo::default()
            .query_type(vk::QueryType::TIMESTAMP)
            .query_count(count);
        // SAFETY: valid create info; the handle is owned by the result.
        let pool = unsafe { ctx.device.create_query_pool(&info, None) }
            .context("creating timestamp query pool")?;
        ctx.object_created();
        Ok(Some(Self {
            ctx: Arc::clone(ctx),
            pool,
            count,
            period_ns,
        }))
    }

    /// Reads the first `n` timestamps (after the submission that wrote them was waited on),
    /// in nanoseconds.
    pub fn read_ns(&self, n: u32) -> Result<Vec<f64>> {
        let n = n.min(self.count);
        let mut ticks = vec![0u64; n as usize];
        // SAFETY: the queries 0..n were written by a completed submission.
        unsafe {
            self.ctx.device.get_query_pool_results(
                self.pool,
                0,
                &mut ticks,
                vk::QueryResultFlags::TYPE_64 | vk::QueryResultFlags::WAIT,
            )?;
        }
        Ok(ticks.iter().map(|&t| t as f64 * self.period_ns).collect())
    }
}

impl Drop for TimestampPool {
    fn drop(&mut self) {
        // SAFETY: no submission using the pool is pending.
        unsafe { self.ctx.device.destroy_query_pool(self.pool, None) };
        self.ctx.object_destroyed();
    }
}
