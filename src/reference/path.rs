//! The estimator: one path per sample, cosine-weighted directions, next-event estimation at
//! every vertex, the two combined by multiple importance sampling (power heuristic), and
//! Russian roulette after [`RR_START`] bounces (see the module notes of [`super`]).

use std::f64::consts::PI;

use glam::DVec3;

use super::bvh::Ray;
use super::sampling::{cosine_direction, uniform_in_triangle, Rng};
use super::tracer::Tracer;

/// Bounces after which Russian roulette may end a path.
pub const RR_START: u32 = 3;
/// Highest survival probability Russian roulette grants, so paths in lossless enclosures end.
const RR_MAX_SURVIVAL: f64 = 0.95;

impl Tracer<'_> {
    /// One sample of E/π at `x` on a front side with normal `n`: a path with NEE and MIS.
    pub(super) fn estimate(&self, x: DVec3, n: DVec3, rng: &mut Rng) -> DVec3 {
        let (mut x, mut n) = (x, n);
        let mut throughput = DVec3::ONE;
        let mut sum = DVec3::ZERO;
        let mut bounce = 0;
        loop {
            sum += throughput * self.direct(x, n, rng);
            let dir = cosine_direction(n, rng.f64(), rng.f64());
            let origin = x + n * self.offset;
            let ray = Ray { origin, dir };
            let Some(hit) = self.closest(&ray) else {
                sum += throughput * (self.lighting.environment)(dir);
                break;
            };
            let s = &self.surfaces[hit.triangle as usize];
            let cos_y = -s.normal.dot(dir);
            let front = cos_y > 0.0;
            let y = origin + dir * hit.t;
            let emitted = self.emitted(s, y, front);
            if emitted != DVec3::ZERO {
                // MIS weight of the cosine-sampled direction against next-event estimation.
                let p_bsdf = n.dot(dir) / PI;
                let p_light = s.emit_pdf_area * hit.t * hit.t / cos_y.abs();
                sum += throughput
                    * emitted
                    * (p_bsdf * p_bsdf / (p_bsdf * p_bsdf + p_light * p_light));
            }
            if !front || bounce >= self.max_bounces {
                break;
            }
            throughput *= self.albedo(s, y);
            bounce += 1;
            if bounce > RR_START {
                let survive = throughput.max_element().min(RR_MAX_SURVIVAL);
                if survive <= 0.0 || rng.f64() >= survive {
                    break;
                }
                throughput /= survive;
            } else if throughput == DVec3::ZERO {
                break;
            }
            x = y;
            n = s.normal;
        }
        sum
    }

    /// Next-event estimate of the light arriving at `x` (normal `n`) straight from emitters,
    /// as its share of E/π, MIS-weighted against finding the same point by cosine sampling.
    fn direct(&self, x: DVec3, n: DVec3, rng: &mut Rng) -> DVec3 {
        // Punctual lights would be sampled here; `PunctualLight` has no variants yet.
        if let Some(light) = self.lighting.lights.first() {
            match *light {}
        }
        if self.emitters.is_empty() {
            return DVec3::ZERO;
        }
        let u = rng.f64();
        let k = self
            .emitter_cdf
            .partition_point(|&c| c <= u)
            .min(self.emitters.len() - 1);
        let s = &self.surfaces[self.emitters[k] as usize];
        let y = uniform_in_triangle(&s.p, rng.f64(), rng.f64());
        let to = y - x;
        let d2 = to.length_squared();
        if d2 == 0.0 {
            return DVec3::ZERO;
        }
        let dist = d2.sqrt();
        let w = to / dist;
        let cos_x = n.dot(w);
        let cos_y = -s.normal.dot(w);
        if cos_x <= 0.0 || cos_y.abs() < 1e-12 {
            return DVec3::ZERO;
        }
        let emitted = self.emitted(s, y, cos_y > 0.0);
        if emitted == DVec3::ZERO {
            return DVec3::ZERO;
        }
        // Shadow ray between the two offset points, stopping short of the emitter's plane.
        let origin = x + n * self.offset;
        let target = y + s.normal * (self.offset * cos_y.signum());
        let seg = target - origin;
        let len = seg.length();
        if self.occluded(
            &Ray {
                origin,
                dir: seg / len,
            },
            len,
        ) {
            return DVec3::ZERO;
        }
        let p_light = s.emit_pdf_area * d2 / cos_y.abs();
        let p_bsdf = cos_x / PI;
        // (cos_x/π) / p_light × p_light² / (p_light² + p_bsdf²)
        emitted * (p_bsdf * p_light / (p_light * p_light + p_bsdf * p_bsdf))
    }
}
