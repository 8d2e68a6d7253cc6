//! The bake's per-texel state: where each light-map texel sits (the texel G-buffer, on the
//! surface the bundles rasterize, tessellation included) and the GPU buffers every pass
//! reads or writes per texel (layouts in `glsl/include/bindings.glsl`).

use std::borrow::Cow;
use std::sync::Arc;

use anyhow::Result;

use super::resolve::ResolveScope;
use crate::gpu::{TexelAccess, TexelBinder};
use crate::scene::lightmap::{self, TexelGbuffer};
use crate::scene::tessellation;
use crate::scene::Scene;
use crate::vk::shaders::shared;
use crate::vk::{BindingLayout, Buffer, BufferDesc, Commands, Context};

/// Triangles the CPU refinement of one tessellated instance may produce for the G-buffer.
const GBUFFER_TRIANGLE_BUDGET: f64 = 4e6;

/// The texel G-buffer of `scene`, on the surface the bundles see (tessellated instances
/// refined on the CPU, [`surface_scene`]).
pub fn gbuffer(scene: &Scene, tessellation_cap: u32) -> TexelGbuffer {
    lightmap::texel_gbuffer(&surface_scene(scene, tessellation_cap))
}

/// The scene as per-texel passes (the texel G-buffer, hence direct light) see it: tessellated
/// instances refined on the CPU with the shared formulas, uniformly at the largest level
/// their edges get, so texels sit on the displaced surface the bundles rasterize.
fn surface_scene(scene: &Scene, cap: u32) -> Cow<'_, Scene> {
    if scene.tessellated_instances().next().is_none() {
        return Cow::Borrowed(scene);
    }
    let mut refined = scene.clone();
    for instance in &mut refined.instances {
        // Only texels need the refined surface; an instance without a light map has none.
        let (Some(t), Some(_)) = (
            scene.materials[instance.material].tessellation,
            instance.lightmap,
        ) else {
            continue;
        };
        let level = instance
            .indices
            .chunks_exact(3)
            .flat_map(|tri| {
                let p = [tri[0], tri[1], tri[2]].map(|i| instance.positions[i as usize]);
                [
                    t.wanted_level(p[0], p[1]),
                    t.wanted_level(p[1], p[2]),
                    t.wanted_level(p[2], p[0]),
                ]
            })
            .fold(1.0f32, f32::max)
            .min(cap as f32);
        // Keep the CPU copy to a few million triangles; texels then sample a coarser (but
        // still displaced) version of very dense surfaces.
        let budget = (GBUFFER_TRIANGLE_BUDGET / (instance.indices.len() / 3).max(1) as f64).sqrt();
        let level = level.min(budget.max(1.0) as f32) as u32;
        *instance = tessellation::tessellate_on_cpu(instance, &t, &scene.height_maps, level.max(1));
    }
    Cow::Owned(refined)
}

/// Per-texel state of the bake, 16 bytes a texel each.
pub struct TexelBuffers {
    /// The lookups' irradiance estimate (EMA of sums and counts, see `update.rs`).
    pub estimate: Buffer,
    /// This direction's fixed-point sums: low and high words.
    pub direction_lo: Buffer,
    pub direction_hi: Buffer,
    /// The output: accumulated sums, their Kahan compensation, the odd half's sums.
    pub accum_sum: Buffer,
    pub accum_compensation: Buffer,
    pub accum_half: Buffer,
    /// Direct E/π from the direct pass.
    pub direct: Buffer,
    /// The texels this direction deposited into, with the resolve's workgroup counts
    /// (`BINDING_TOUCHED`).
    pub touched: Buffer,
    position: Buffer,
    normal: Buffer,
    /// Directional sums per basis function (Y00, Y1 along x, y, z; `BINDING_SH_*`), or
    /// one-entry dummies when the bake makes no directional maps.
    directional: [Buffer; 4],
    /// Per texel: covered by the light maps' charts (the G-buffer's coverage).
    pub covered: Vec<bool>,
}

impl TexelBuffers {
    /// Creates the buffers, uploads the G-buffer and records nothing yet; call
    /// [`TexelBuffers::clear`] before the first pass.
    pub fn new(
        ctx: &Arc<Context>,
        texels: u32,
        gbuffer: &TexelGbuffer,
        access: TexelAccess,
        directional: bool,
    ) -> Result<Self> {
        let sized = |name: &str, texels: u64| {
            let desc = access.buffer(BufferDesc::storage(texels * 16));
            Buffer::new(ctx, name, desc)
        };
        let storage = |name: &str| sized(name, u64::from(texels));
        let sh_texels = if directional { u64::from(texels) } else { 1 };
        let upload = |name: &str, data: &[[f32; 4]]| access.upload(ctx, name, data);
        Ok(Self {
            estimate: storage("irradiance estimate")?,
            direction_lo: storage("direction sums (low words)")?,
            direction_hi: storage("direction sums (high words)")?,
            accum_sum: storage("accumulated sums")?,
            accum_compensation: storage("accumulated sums (compensation)")?,
            accum_half: storage("accumulated sums (odd half)")?,
            direct: storage("direct light")?,
            touched: Buffer::new(
                ctx,
                "touched texels",
                access.buffer(BufferDesc::indirect_storage(
                    4 * (u64::from(shared::TOUCHED_HEADER_WORDS) + u64::from(texels)),
                )),
            )?,
            directional: [
                sized("directional sums (Y00)", sh_texels)?,
                sized("directional sums (Y1, x)", sh_texels)?,
                sized("directional sums (Y1, y)", sh_texels)?,
                sized("directional sums (Y1, z)", sh_texels)?,
            ],
            position: upload("texel positions", &gbuffer.positions)?,
            normal: upload("texel normals", &gbuffer.normals)?,
            covered: (0..gbuffer.normals.len())
                .map(|i| gbuffer.is_covered(i))
                .collect(),
        })
    }

    /// Binds the buffers the way `binder`'s access reads them.
    pub fn bind(&self, layout: &BindingLayout, binder: &mut TexelBinder) -> Result<()> {
        for (binding, buffer) in [
            (shared::BINDING_ESTIMATE, &self.estimate),
            (shared::BINDING_DIRECTION_LO, &self.direction_lo),
            (shared::BINDING_DIRECTION_HI, &self.direction_hi),
            (shared::BINDING_ACCUM_SUM, &self.accum_sum),
            (shared::BINDING_ACCUM_COMPENSATION, &self.accum_compensation),
            (shared::BINDING_ACCUM_HALF, &self.accum_half),
            (shared::BINDING_DIRECT, &self.direct),
            (shared::BINDING_TOUCHED, &self.touched),
            (shared::BINDING_TEXEL_POSITION, &self.position),
            (shared::BINDING_TEXEL_NORMAL, &self.normal),
            (shared::BINDING_SH_L00, &self.directional[0]),
            (shared::BINDING_SH_L1X, &self.directional[1]),
            (shared::BINDING_SH_L1Y, &self.directional[2]),
            (shared::BINDING_SH_L1Z, &self.directional[3]),
        ] {
            binder.bind(layout, binding, buffer)?;
        }
        Ok(())
    }

    /// Clears the estimate, this direction's sums, the accumulators and the direct light,
    /// once per bake (from there the resolve clears the sums it folds).
    pub fn clear(&self, commands: &mut Commands) -> Result<()> {
        commands.begin()?;
        for b in [
            &self.estimate,
            &self.direction_lo,
            &self.direction_hi,
            &self.accum_sum,
            &self.accum_compensation,
            &self.accum_half,
            &self.direct,
        ]
        .into_iter()
        .chain(&self.directional)
        {
            commands.fill(b, 0);
        }
        commands.submit_and_wait()
    }

    /// The directional sums so far, read and then cleared: the direct pass's part, before
    /// the bundles add theirs.
    pub fn take_directional(
        &self,
        ctx: &Arc<Context>,
        commands: &mut Commands,
    ) -> Result<[Vec<[f32; 4]>; 4]> {
        let sums = self.directional_sums(ctx, commands)?;
        commands.begin()?;
        for b in &self.directional {
            commands.fill(b, 0);
        }
        commands.submit_and_wait()?;
        Ok(sums)
    }

    /// The directional sums per basis function (Y00, Y1 along x, y, z), per texel rgb.
    pub fn directional_sums(
        &self,
        ctx: &Arc<Context>,
        commands: &mut Commands,
    ) -> Result<[Vec<[f32; 4]>; 4]> {
        let [a, b, c, d] = &self.directional;
        Ok([
            read_back(ctx, commands, a)?,
            read_back(ctx, commands, b)?,
            read_back(ctx, commands, c)?,
            read_back(ctx, commands, d)?,
        ])
    }

    /// Clears the output accumulators (when what they held turns out to be burn-in).
    pub fn clear_accumulation(&self, commands: &mut Commands) -> Result<()> {
        commands.begin()?;
        for b in [&self.accum_sum, &self.accum_compensation, &self.accum_half]
            .into_iter()
            .chain(&self.directional)
        {
            commands.fill(b, 0);
        }
        commands.submit_and_wait()
    }

    /// Records the reset of this direction's sums: of every texel's, or, when the resolve
    /// visits only the touched texels (and clears their sums itself), of the touched list:
    /// no texels, a dispatch of (0, 1, 1) workgroups.
    pub fn record_direction_reset(&self, commands: &Commands, scope: ResolveScope) {
        match scope {
            ResolveScope::EveryTexel => {
                commands.fill(&self.direction_lo, 0);
                commands.fill(&self.direction_hi, 0);
            }
            ResolveScope::TouchedTexels => commands.clear_dispatch_list(&self.touched, 0),
        }
    }

    /// The accumulated output per texel, (Σ radiance, Σ count), compensation applied, in f64.
    pub fn accumulated(
        &self,
        ctx: &Arc<Context>,
        commands: &mut Commands,
    ) -> Result<Vec<[f64; 4]>> {
        let sums: Vec<[f32; 4]> = read_back(ctx, commands, &self.accum_sum)?;
        let comps: Vec<[f32; 4]> = read_back(ctx, commands, &self.accum_compensation)?;
        Ok(sums
            .iter()
            .zip(&comps)
            .map(|(s, c)| std::array::from_fn(|k| s[k] as f64 - c[k] as f64))
            .collect())
    }

    /// The odd half's accumulated sums per texel (for the self-estimated error).
    pub fn odd_half(&self, ctx: &Arc<Context>, commands: &mut Commands) -> Result<Vec<[f64; 4]>> {
        let halves: Vec<[f32; 4]> = read_back(ctx, commands, &self.accum_half)?;
        Ok(halves.iter().map(|h| h.map(f64::from)).collect())
    }

    /// Sets every texel's direct E/π to `e_over_pi` (what a direct pass on another grid
    /// found, see `detail.rs`), in place of running the direct pass here.
    pub fn set_direct_light(
        &self,
        ctx: &Arc<Context>,
        commands: &mut Commands,
        e_over_pi: &[[f32; 4]],
    ) -> Result<()> {
        write_whole(ctx, commands, &self.direct, e_over_pi)
    }

    /// The lookups' state per texel (the estimate's decayed Σ radiance rgb and Σ count).
    pub fn lookups(&self, ctx: &Arc<Context>, commands: &mut Commands) -> Result<Vec<[f32; 4]>> {
        read_back(ctx, commands, &self.estimate)
    }

    /// Replaces the lookups' state (as [`TexelBuffers::lookups`] reads it).
    pub fn set_lookups(
        &self,
        ctx: &Arc<Context>,
        commands: &mut Commands,
        state: &[[f32; 4]],
    ) -> Result<()> {
        write_whole(ctx, commands, &self.estimate, state)
    }

    /// Multiplies the lookups' state by `factor` (a new epoch of their weights,
    /// [`super::update::Forgetting`]); their ratios, what lookups read, stay.
    pub fn scale_lookups(
        &self,
        ctx: &Arc<Context>,
        commands: &mut Commands,
        factor: f32,
    ) -> Result<()> {
        let mut state = self.lookups(ctx, commands)?;
        for cell in &mut state {
            for v in cell.iter_mut() {
                *v *= factor;
            }
        }
        self.set_lookups(ctx, commands, &state)
    }

    /// Clears the output accumulators and the odd half's, leaving the directional sums.
    pub fn clear_output_sums(&self, commands: &mut Commands) -> Result<()> {
        commands.begin()?;
        for b in [&self.accum_sum, &self.accum_compensation, &self.accum_half] {
            commands.fill(b, 0);
        }
        commands.submit_and_wait()
    }

    /// Direct E/π per texel, as the direct pass left it.
    pub fn direct_light(
        &self,
        ctx: &Arc<Context>,
        commands: &mut Commands,
    ) -> Result<Vec<[f32; 4]>> {
        read_back(ctx, commands, &self.direct)
    }
}

/// Writes `values` over the whole of `buffer` (one value per texel) through a staging copy.
fn write_whole(
    ctx: &Arc<Context>,
    commands: &mut Commands,
    buffer: &Buffer,
    values: &[[f32; 4]],
) -> Result<()> {
    let bytes: &[u8] = bytemuck::cast_slice(values);
    anyhow::ensure!(
        bytes.len() as u64 == buffer.size,
        "{} for {} texels, the buffer holds {}",
        buffer.name,
        values.len(),
        buffer.size / 16
    );
    let mut staging = Buffer::new(
        ctx,
        &format!("{} upload", buffer.name),
        BufferDesc::staging(bytes.len() as u64),
    )?;
    staging.write(0, bytes)?;
    commands.begin()?;
    commands.copy(&staging, buffer, buffer.size);
    commands.transfer_to_shaders();
    commands.submit_and_wait()
}

/// Copies a device-local buffer into a host-visible one and reads it.
fn read_back<T: bytemuck::Pod>(
    ctx: &Arc<Context>,
    commands: &mut Commands,
    buffer: &Buffer,
) -> Result<Vec<T>> {
    let readback = Buffer::new(
        ctx,
        &format!("{} readback", buffer.name),
        BufferDesc::download(buffer.size),
    )?;
    commands.begin()?;
    commands.copy(buffer, &readback, buffer.size);
    commands.submit_and_wait()?;
    readback.read()
}
