//! Traced texels: a check of the GPU's accumulation. For a few texels
//! ([`super::BakeSettings::trace_texels`]) each accumulated direction's fixed-point sums are
//! copied back and summed on the host in f64, to compare with what the GPU's Kahan-
//! compensated f32 accumulators hold at the end ([`TracedTexel`]).

use std::sync::Arc;

use anyhow::{bail, Result};

use super::texels::TexelBuffers;
use crate::vk::{Buffer, BufferDesc, Commands, Context};

/// One traced texel's accumulated (Σ radiance, Σ count), as the GPU summed them and as the
/// host summed the same samples in f64.
#[derive(Clone, Debug, Default)]
pub struct TracedTexel {
    pub texel: u32,
    pub gpu: [f64; 4],
    pub host: [f64; 4],
}

/// The host's f64 sums of the traced texels, from copies of their per-direction sums.
pub struct Trace {
    texels: Vec<u32>,
    readback: Option<Buffer>,
    host: Vec<[f64; 4]>,
}

/// Bytes a traced texel's per-direction sums take in the readback: 4 low then 4 high words.
const TRACE_BYTES: u64 = 32;

impl Trace {
    pub fn new(ctx: &Arc<Context>, texels: &[u32], texel_count: u32) -> Result<Self> {
        if let Some(bad) = texels.iter().find(|&&t| t >= texel_count) {
            bail!("traced texel {bad} is past the light maps' {texel_count} texels");
        }
        let readback = match texels.len() {
            0 => None,
            n => Some(Buffer::new(
                ctx,
                "traced texels",
                BufferDesc::readback(n as u64 * TRACE_BYTES),
            )?),
        };
        Ok(Self {
            texels: texels.to_vec(),
            readback,
            host: vec![[0.0; 4]; texels.len()],
        })
    }

    /// After the exchange, before the resolve clears them: records the copy of the traced
    /// texels' sums of this direction.
    pub fn record(&self, commands: &Commands, texels: &TexelBuffers) {
        let Some(readback) = &self.readback else {
            return;
        };
        commands.compute_to_transfer();
        for (k, &t) in self.texels.iter().enumerate() {
            let at = k as u64 * TRACE_BYTES;
            let from = t as u64 * 16;
            commands.copy_range(&texels.direction_lo, from, readback, at, 16);
            commands.copy_range(&texels.direction_hi, from, readback, at + 16, 16);
        }
    }

    /// After the submit: adds this direction's samples, as the resolve weighs them.
    pub fn add(&mut self, fixed_point_bits: i32, weight: f32) -> Result<()> {
        let Some(readback) = &self.readback else {
            return Ok(());
        };
        let words: Vec<u32> = readback.read()?;
        let scale = (-f64::from(fixed_point_bits)).exp2();
        for (k, host) in self.host.iter_mut().enumerate() {
            let (lo, hi) = (&words[8 * k..8 * k + 4], &words[8 * k + 4..8 * k + 8]);
            for c in 0..3 {
                let fixed = (u64::from(hi[c]) << 32) + u64::from(lo[c]);
                host[c] += fixed as f64 * scale * f64::from(weight);
            }
            host[3] += f64::from(lo[3]) * f64::from(weight);
        }
        Ok(())
    }

    /// Forgets the samples added so far (the accumulators were cleared).
    pub fn restart(&mut self) {
        self.host.iter_mut().for_each(|h| *h = [0.0; 4]);
    }

    /// The traced texels against the GPU's final accumulated sums `accumulated`.
    pub fn finish(&self, accumulated: &[[f64; 4]]) -> Vec<TracedTexel> {
        self.texels
            .iter()
            .zip(&self.host)
            .map(|(&texel, &host)| TracedTexel {
                texel,
                gpu: accumulated[texel as usize],
                host,
            })
            .collect()
    }
}
