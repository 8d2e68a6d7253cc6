//! Denoising finished light maps (`--denoise oidn`), chart by chart.
//!
//! A denoiser is a filter over whole images; a light map is an atlas of charts that are
//! neighbours in the texture and strangers in the scene. So each chart (its covered texels,
//! 8-connected) is denoised in a window of its own: its bounding box and a margin of
//! [`CONTEXT_TEXELS`], where every texel outside the chart holds the chart's own values
//! dilated outwards, ring by ring. Small windows are packed side by side into shared images
//! ([`PAGE_SIDE`]), a chart's margin between it and the next window. The filter then never
//! sees another chart's light nor a gutter's black, and no light crosses a gutter; only the
//! chart's covered texels are taken back, each chart keeps its raw mean
//! ([`keep_chart_means`]), and the gutters are dilated again from the denoised values.
//!
//! The self-estimate of the denoised maps ([`Denoisers::denoise`]): the two half-bakes (the
//! replicates of [`super::stopping`]) are denoised apart, and how much their difference
//! shrinks scales the bake's own noise estimate. Each half has half the directions, so it keeps more noise than
//! the whole: the estimate leans high. What it cannot see is what the denoiser takes away
//! from both halves alike (a contact shadow blurred), which the tests bound against an
//! independent reference.

// The FFI of the one filter the `oidn` crate does not wrap.
#[cfg(feature = "oidn")]
#[allow(unsafe_code)]
mod oidn;

use anyhow::Result;

use super::directional::DirectionalMap;
use super::post::{self, neighbour_mean, neighbours};
use super::settings::{BakeSettings, Denoise, Directional};
use crate::io::Image;

/// Texels of context around each chart's bounding box (the chart's values dilated): half
/// its longer side, within these bounds. A large chart gets the filter's view of a
/// continuation beyond its edges; a chart of a few texels (thousands of them on a real
/// model's generated UVs) is mostly margin, which the filter pays for by the pixel, so its
/// margin shrinks with it, never under the smaller bound.
pub const CONTEXT_TEXELS: std::ops::RangeInclusive<usize> = 4..=16;

/// What the images a [`Filter`] denoises hold.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Content {
    /// Light: E/π, or a directional map's L0 band. HDR, never negative.
    Light,
    /// A directional map's L1 coefficients over √3 times its L0 (so within [-1, 1] for
    /// any radiance that is nowhere negative): OIDN's directional mode.
    Normalized,
}

impl Content {
    /// The range a denoised value is clamped to.
    fn clamp(self, v: f32) -> f32 {
        match self {
            Self::Light => v.max(0.0),
            Self::Normalized => v.clamp(-1.0, 1.0),
        }
    }
}

/// A denoiser of packed RGB images (three floats a pixel, row y = 0 first).
pub trait Filter {
    /// Which library and filter, as printed and written to the manifest.
    fn name(&self) -> String;
    /// What its images hold.
    fn content(&self) -> Content;
    /// Denoises `rgb`, `width × height` pixels, in place.
    fn filter_rgb(&mut self, rgb: &mut [f32], width: usize, height: usize) -> Result<()>;
}

/// The filter `--denoise` asks for, of images holding `content` (`None` for off), or why
/// this build cannot give it.
pub fn filter_for(denoise: Denoise, content: Content) -> Result<Option<Box<dyn Filter>>> {
    match denoise {
        Denoise::Off => Ok(None),
        #[cfg(feature = "oidn")]
        Denoise::Oidn => Ok(Some(Box::new(oidn::Oidn::new(content)?))),
        #[cfg(not(feature = "oidn"))]
        Denoise::Oidn => {
            let _ = content;
            anyhow::bail!(
                "--denoise oidn: this bundlebake was built without Open Image Denoise; run scripts/setup-debian.sh, then `source scripts/oidn-env.sh` and build with `cargo build --release --features oidn` (README, \"Denoising\")"
            )
        }
    }
}

/// What the denoising step of a bake did.
#[derive(Clone, Debug)]
pub struct DenoiseReport {
    /// The filter, as [`Filter::name`] gives it.
    pub filter: String,
    /// Charts denoised over all light maps (each in a window of its own).
    pub charts: usize,
    /// Wall time of denoising the output maps, and of the two half-bakes for the estimate.
    pub seconds: f64,
    pub estimate_seconds: f64,
    /// The bundle noise left in the denoised maps, relative to their mean
    /// ([`Denoisers::denoise`]); `None` without two half-bakes.
    pub noise: Option<f64>,
    /// With directional maps: the filter of their L1 bands (L0 takes `filter`).
    pub directional_filter: Option<String>,
}

/// The filters a bake's `--denoise` asks for: one for light, and with directional maps one
/// for their normalized L1 bands. Made before any work, so that a build or machine without
/// the denoiser fails first.
pub struct Denoisers {
    light: Box<dyn Filter>,
    normalized: Option<Box<dyn Filter>>,
}

impl Denoisers {
    /// `None` when the settings ask for no denoising.
    pub fn for_settings(settings: &BakeSettings) -> Result<Option<Self>> {
        let Some(light) = filter_for(settings.denoise, Content::Light)? else {
            return Ok(None);
        };
        let normalized = match settings.directional {
            Directional::ShL1 => filter_for(settings.denoise, Content::Normalized)?,
            Directional::Off => None,
        };
        Ok(Some(Self { light, normalized }))
    }

    /// Denoises a bake's light `maps` and `directional` maps in place, and its two
    /// half-bakes `halves` (even and odd replicates, finished as the maps are) for the
    /// self-estimate: the bake's estimated bundle noise `raw_noise` times what denoising
    /// did to the halves' difference ([`halves_noise`] after over before), so that maps
    /// and charts left raw keep the raw estimate.
    pub fn denoise(
        &mut self,
        maps: &mut [Image],
        directional: Option<&mut [DirectionalMap]>,
        halves: Option<[Vec<Image>; 2]>,
        raw_noise: Option<f64>,
    ) -> Result<DenoiseReport> {
        let started = std::time::Instant::now();
        let light = self.light.as_mut();
        let mut charts = 0;
        for map in maps.iter_mut() {
            charts += denoise_map(light, map)?;
        }
        let mut directional_filter = None;
        if let (Some(directional), Some(normalized)) = (directional, self.normalized.as_deref_mut())
        {
            for map in directional {
                denoise_directional(light, normalized, &mut map.coefficients)?;
            }
            directional_filter = Some(normalized.name());
        }
        let seconds = started.elapsed().as_secs_f64();
        let started = std::time::Instant::now();
        let noise = match (halves, raw_noise) {
            (Some([mut even, mut odd]), Some(raw_noise)) => {
                let before = halves_noise(&even, &odd, maps);
                for map in even.iter_mut().chain(odd.iter_mut()) {
                    denoise_map(light, map)?;
                }
                let after = halves_noise(&even, &odd, maps);
                // Halves that agree exactly (an exact bake) have nothing to shrink.
                before.zip(after).map(|(b, a)| match b > 0.0 {
                    true => raw_noise * a / b,
                    false => raw_noise,
                })
            }
            _ => None,
        };
        Ok(DenoiseReport {
            filter: light.name(),
            charts,
            seconds,
            estimate_seconds: started.elapsed().as_secs_f64(),
            noise,
            directional_filter,
        })
    }
}

/// √3 = Y1/Y00: an L1 coefficient is at most this times the L0 one (all the light from
/// one direction).
const L1_OVER_L0_BOUND: f32 = 1.732_050_8;

/// Denoises one light map's directional coefficients (`--directional sh-l1`, layers in
/// [`super::directional::BASIS`] order) in place: L0 as light by `light`, each L1 band over
/// √3 times the denoised L0 (within [-1, 1]) by `normalized` (OIDN's directional mode),
/// then scaled back by it, and each chart given back its raw mean ([`keep_chart_means`]).
/// Where L0 is 0 so are the L1 bands.
pub fn denoise_directional(
    light: &mut dyn Filter,
    normalized: &mut dyn Filter,
    coefficients: &mut [Image; 4],
) -> Result<()> {
    denoise_map(light, &mut coefficients[0])?;
    let (l0, bands) = coefficients.split_first_mut().expect("four layers");
    let covered: Vec<bool> = l0.rgba.chunks_exact(4).map(|t| t[3] > 0.0).collect();
    let charts = charts(l0.width as usize, l0.height as usize, &covered);
    for band in bands {
        let raw = band.clone();
        // Over the denoised L0, which the band is scaled back by: over the raw one, its
        // noise would correlate the ratio with its scale and move the band's mean.
        for (b, r) in band.rgba.chunks_exact_mut(4).zip(l0.rgba.chunks_exact(4)) {
            for k in 0..3 {
                b[k] = match r[k] > 0.0 {
                    true => b[k] / (L1_OVER_L0_BOUND * r[k]),
                    false => 0.0,
                };
            }
        }
        denoise_map(normalized, band)?;
        for (b, l) in band.rgba.chunks_exact_mut(4).zip(l0.rgba.chunks_exact(4)) {
            if b[3] > 0.0 {
                for k in 0..3 {
                    b[k] *= L1_OVER_L0_BOUND * l[k];
                }
            }
        }
        keep_chart_means(band, &raw, &charts, MeanFix::Offset);
        post::dilate_gutters(band);
    }
    Ok(())
}

/// The noise of the mean of two independent half-estimates `even` and `odd`, relative to
/// the mean of `output`, over `output`'s covered texels and RGB: for halves of equal weight
/// Var(mean) = Var(difference)/4, so sqrt(mean (e − o)²/4) / mean(output). `None` without
/// covered texels or light.
pub fn halves_noise(even: &[Image], odd: &[Image], output: &[Image]) -> Option<f64> {
    let (mut squares, mut total, mut n) = (0.0f64, 0.0f64, 0usize);
    for ((e, o), out) in even.iter().zip(odd).zip(output) {
        let texels = e.rgba.chunks_exact(4).zip(o.rgba.chunks_exact(4));
        for ((te, to), tout) in texels.zip(out.rgba.chunks_exact(4)) {
            if tout[3] == 0.0 {
                continue;
            }
            for k in 0..3 {
                let difference = f64::from(te[k]) - f64::from(to[k]);
                squares += 0.25 * difference * difference;
                total += f64::from(tout[k]);
                n += 1;
            }
        }
    }
    (n > 0 && total > 0.0).then(|| (squares / n as f64).sqrt() / (total / n as f64))
}

/// The covered texels of one chart (8-connected) and their bounding box.
#[derive(Clone, Debug, PartialEq)]
pub struct Chart {
    /// Texel indices (y · width + x), in scan order.
    pub texels: Vec<usize>,
    /// Inclusive bounds, in texels.
    pub min: [usize; 2],
    pub max: [usize; 2],
}

/// The charts of a `width × height` map with coverage `covered`: its 8-connected
/// components of covered texels, in scan order of their first texel.
pub fn charts(width: usize, height: usize, covered: &[bool]) -> Vec<Chart> {
    let mut label = vec![usize::MAX; width * height];
    let mut charts = Vec::new();
    for start in 0..width * height {
        if !covered[start] || label[start] != usize::MAX {
            continue;
        }
        let id = charts.len();
        label[start] = id;
        let mut stack = vec![start];
        let mut texels = Vec::new();
        while let Some(i) = stack.pop() {
            texels.push(i);
            for j in neighbours(width, height, i) {
                if covered[j] && label[j] == usize::MAX {
                    label[j] = id;
                    stack.push(j);
                }
            }
        }
        texels.sort_unstable();
        let (mut min, mut max) = ([usize::MAX; 2], [0; 2]);
        for &i in &texels {
            let (x, y) = (i % width, i / width);
            min = [min[0].min(x), min[1].min(y)];
            max = [max[0].max(x), max[1].max(y)];
        }
        charts.push(Chart { texels, min, max });
    }
    charts
}

impl Chart {
    /// Texels of context its window gets around its bounding box ([`CONTEXT_TEXELS`]).
    pub fn context(&self) -> usize {
        let side = (self.max[0] - self.min[0]).max(self.max[1] - self.min[1]) + 1;
        (side / 2).clamp(*CONTEXT_TEXELS.start(), *CONTEXT_TEXELS.end())
    }
}

/// Charts of fewer texels are left raw. What noise a chart that small has is already
/// smoothed by the bake's neighbour prior, and a filter can only move light between its few
/// texels: on the 2CylinderEngine sample (texels 12 units, 47,000 texels in thousands of
/// charts, against the CPU reference) denoising every chart raised the error from 7.39 % to
/// 8.35 % at 256 directions, charts of 16 texels and more 7.46 %, of 32 or 64 and more
/// 7.40 %, while the Cornell box's charts (the smallest is a block's side) are all larger.
pub const MIN_CHART_TEXELS: usize = 64;

/// Denoises the covered texels of `image` (alpha > 0) chart by chart, then dilates its
/// gutters again ([`post::dilate_gutters`]). Denoised values are clamped to the range of
/// the filter's [`Content`]; light keeps each chart's raw mean ([`keep_chart_means`]).
/// Returns the number of charts denoised (those of [`MIN_CHART_TEXELS`] or more).
pub fn denoise_map(filter: &mut dyn Filter, image: &mut Image) -> Result<usize> {
    let (width, height) = (image.width as usize, image.height as usize);
    let covered: Vec<bool> = image.rgba.chunks_exact(4).map(|t| t[3] > 0.0).collect();
    let charts: Vec<Chart> = charts(width, height, &covered)
        .into_iter()
        .filter(|c| c.texels.len() >= MIN_CHART_TEXELS)
        .collect();
    let raw = image.clone();
    let windows: Vec<Window> = charts
        .iter()
        .map(|c| Window::around(c, c.context()))
        .collect();
    for page in pages(&windows) {
        let mut value: Vec<Option<[f32; 3]>> = vec![None; page.width * page.height];
        for &(c, at) in &page.windows {
            let own = windows[c].fill(image, &charts[c]);
            for y in 0..windows[c].height {
                let row = &own[3 * y * windows[c].width..3 * (y + 1) * windows[c].width];
                for (x, rgb) in row.chunks_exact(3).enumerate() {
                    value[(at[1] + y) * page.width + at[0] + x] = Some([rgb[0], rgb[1], rgb[2]]);
                }
            }
        }
        // What the shelves leave between windows continues them, as each window's margin
        // continues its chart.
        dilate(&mut value, page.width, page.height);
        let mut rgb: Vec<f32> = value
            .into_iter()
            .flat_map(|v| v.unwrap_or([0.0; 3]))
            .collect();
        filter.filter_rgb(&mut rgb, page.width, page.height)?;
        for &(c, at) in &page.windows {
            for &i in &charts[c].texels {
                let w = windows[c].index(i % width, i / width);
                let (x, y) = (at[0] + w % windows[c].width, at[1] + w / windows[c].width);
                let p = y * page.width + x;
                for k in 0..3 {
                    image.rgba[4 * i + k] = filter.content().clamp(rgb[3 * p + k]);
                }
            }
        }
    }
    if filter.content() == Content::Light {
        keep_chart_means(image, &raw, &charts, MeanFix::Scale);
    }
    post::dilate_gutters(image);
    Ok(charts.len())
}

/// How [`keep_chart_means`] gives a chart back its raw mean.
#[derive(Clone, Copy, PartialEq, Eq)]
enum MeanFix {
    /// Light: scaled, so it stays non-negative (where the denoised mean is above 0).
    Scale,
    /// Signed coefficients: shifted.
    Offset,
}

/// Gives every chart of `image` the mean `raw` has over it, per channel. A chart's raw mean
/// is an unbiased estimate far less noisy than its texels, and what a denoiser changes in it
/// is its own bias: on the Cornell box at 64 directions it took up to 0.74 % from a chart's
/// light and 1.3 % of L0 from the L1z band's mean. The fix keeps what the denoiser did
/// within the chart and none of what it did to the chart as a whole.
fn keep_chart_means(image: &mut Image, raw: &Image, charts: &[Chart], fix: MeanFix) {
    for chart in charts {
        let mean = |image: &Image, k: usize| {
            let sum: f64 = chart
                .texels
                .iter()
                .map(|&i| f64::from(image.rgba[4 * i + k]))
                .sum();
            sum / chart.texels.len() as f64
        };
        for k in 0..3 {
            let (before, after) = (mean(raw, k), mean(image, k));
            for &i in &chart.texels {
                let v = &mut image.rgba[4 * i + k];
                match fix {
                    MeanFix::Scale if after > 0.0 => *v = (f64::from(*v) * before / after) as f32,
                    MeanFix::Scale => {}
                    MeanFix::Offset => *v = (f64::from(*v) + before - after) as f32,
                }
            }
        }
    }
}

/// Side of the square images chart windows are packed into (a window wider or taller than
/// this gets an image of its own size). One filter call has a fixed cost of a few
/// milliseconds on the CPU device, which thousands of small charts (a real model's
/// generated UVs) would pay each; packed, they share a call, and each window's margin of
/// its own dilated values keeps its context ([`Chart::context`]) between its chart and the
/// next window.
pub const PAGE_SIDE: usize = 1024;

/// Windows of at least this many pixels are denoised alone: their filter call costs
/// several times its fixed part already, and they keep the whole image to themselves.
pub const ALONE_PIXELS: usize = 128 * 128;

/// The images the `windows` are denoised in: one each for the large, the small packed
/// ([`pack`]) into pages about square over their area (so that a few small charts do not
/// fill a whole page side with dilated values), at most [`PAGE_SIDE`] wide.
fn pages(windows: &[Window]) -> Vec<Page> {
    let (alone, small): (Vec<usize>, Vec<usize>) =
        (0..windows.len()).partition(|&w| windows[w].width * windows[w].height >= ALONE_PIXELS);
    let mut pages: Vec<Page> = alone
        .into_iter()
        .map(|w| Page {
            width: windows[w].width,
            height: windows[w].height,
            windows: vec![(w, [0, 0])],
        })
        .collect();
    let area: usize = small
        .iter()
        .map(|&w| windows[w].width * windows[w].height)
        .sum();
    let side = ((area as f64).sqrt().ceil() as usize).clamp(1, PAGE_SIDE);
    let packed = pack(
        &small.iter().map(|&w| &windows[w]).collect::<Vec<_>>(),
        side,
    );
    pages.extend(packed.into_iter().map(|mut page| {
        for (w, _) in &mut page.windows {
            *w = small[*w];
        }
        page
    }));
    pages
}

/// Windows packed into one image: (window index, its top-left pixel there).
struct Page {
    width: usize,
    height: usize,
    windows: Vec<(usize, [usize; 2])>,
}

/// Packs `windows` into shelves of images `side` wide (wider where a window is), tallest
/// first; a new image when the next shelf would pass `side` rows.
fn pack(windows: &[&Window], side: usize) -> Vec<Page> {
    let mut order: Vec<usize> = (0..windows.len()).collect();
    order.sort_by_key(|&w| std::cmp::Reverse((windows[w].height, windows[w].width)));
    let mut pages: Vec<Page> = Vec::new();
    // The last page's open shelf: its top row and the next free column. Tallest first, so
    // the shelf's first window sets its height.
    let (mut shelf_y, mut x) = (0usize, 0usize);
    for w in order {
        let (ww, wh) = (windows[w].width, windows[w].height);
        let page = match pages.last_mut() {
            Some(page) if x + ww <= page.width => page,
            Some(page) if page.height + wh <= side => {
                (shelf_y, x) = (page.height, 0);
                page
            }
            _ => {
                (shelf_y, x) = (0, 0);
                pages.push(Page {
                    width: side.max(ww),
                    height: 0,
                    windows: Vec::new(),
                });
                pages.last_mut().expect("just pushed")
            }
        };
        page.windows.push((w, [x, shelf_y]));
        x += ww;
        page.height = page.height.max(shelf_y + wh);
    }
    pages
}

/// The image a chart is denoised in: its bounding box grown by the context margin, in
/// coordinates that may lie outside the light map.
struct Window {
    /// The light-map texel of the window's pixel (0, 0); may be negative.
    origin: [isize; 2],
    width: usize,
    height: usize,
}

impl Window {
    fn around(chart: &Chart, margin: usize) -> Self {
        Self {
            origin: [
                chart.min[0] as isize - margin as isize,
                chart.min[1] as isize - margin as isize,
            ],
            width: chart.max[0] - chart.min[0] + 1 + 2 * margin,
            height: chart.max[1] - chart.min[1] + 1 + 2 * margin,
        }
    }

    /// The window pixel of light-map texel (x, y), which must lie inside the window.
    fn index(&self, x: usize, y: usize) -> usize {
        let wx = (x as isize - self.origin[0]) as usize;
        let wy = (y as isize - self.origin[1]) as usize;
        wy * self.width + wx
    }

    /// Packed RGB of the window: the chart's texels' values, and everywhere else the
    /// chart's values dilated outwards ([`dilate`]).
    fn fill(&self, image: &Image, chart: &Chart) -> Vec<f32> {
        let map_width = image.width as usize;
        let mut value: Vec<Option<[f32; 3]>> = vec![None; self.width * self.height];
        for &i in &chart.texels {
            let t = image.texel((i % map_width) as u32, (i / map_width) as u32);
            value[self.index(i % map_width, i / map_width)] = Some([t[0], t[1], t[2]]);
        }
        dilate(&mut value, self.width, self.height);
        value
            .into_iter()
            .flat_map(|v| v.unwrap_or([0.0; 3]))
            .collect()
    }
}

/// Gives every pixel without a value that some value reaches one, ring by ring outwards:
/// each the mean of its 8 neighbours that had a value in an earlier ring.
fn dilate(value: &mut [Option<[f32; 3]>], width: usize, height: usize) {
    let mut ring: Vec<usize> = (0..value.len()).filter(|&i| value[i].is_some()).collect();
    let mut queued = vec![false; value.len()];
    while !ring.is_empty() {
        let mut next = Vec::new();
        for &w in &ring {
            for j in neighbours(width, height, w) {
                if value[j].is_none() && !queued[j] {
                    queued[j] = true;
                    next.push(j);
                }
            }
        }
        // Every pixel of the next ring has a neighbour of this one.
        let means: Vec<Option<[f32; 3]>> = next
            .iter()
            .map(|&j| neighbour_mean(value, width, height, j))
            .collect();
        for (&j, v) in next.iter().zip(means) {
            value[j] = v;
        }
        ring = next;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stand-in denoiser: the mean over a (2r+1)² box, clamped at the image's edges.
    struct BoxFilter(usize);

    impl Filter for BoxFilter {
        fn name(&self) -> String {
            "box".into()
        }

        fn content(&self) -> Content {
            Content::Light
        }

        fn filter_rgb(&mut self, rgb: &mut [f32], width: usize, height: usize) -> Result<()> {
            let r = self.0 as isize;
            let input = rgb.to_vec();
            for y in 0..height as isize {
                for x in 0..width as isize {
                    let (mut sum, mut n) = ([0.0f32; 3], 0.0f32);
                    for dy in -r..=r {
                        for dx in -r..=r {
                            let (sx, sy) = (x + dx, y + dy);
                            if sx < 0 || sy < 0 || sx >= width as isize || sy >= height as isize {
                                continue;
                            }
                            let j = 3 * (sy as usize * width + sx as usize);
                            for k in 0..3 {
                                sum[k] += input[j + k];
                            }
                            n += 1.0;
                        }
                    }
                    let i = 3 * (y as usize * width + x as usize);
                    for k in 0..3 {
                        rgb[i + k] = sum[k] / n;
                    }
                }
            }
            Ok(())
        }
    }

    /// A map of two charts one gutter texel apart: a 10 × 10 square of `a` on the left, an L
    /// of `b` on the right (columns 12-15 of rows 1-10, and rows 7-10 of columns 16-22), and
    /// a lone texel of `b` touching the L at a corner only (8-connected: the same chart).
    fn two_charts(a: f32, b: f32) -> Image {
        let (w, h) = (24u32, 12u32);
        let mut rgba = vec![0.0f32; (4 * w * h) as usize];
        let mut set = |x: u32, y: u32, v: f32| {
            let i = (4 * (y * w + x)) as usize;
            rgba[i..i + 4].copy_from_slice(&[v, v, v, 1.0]);
        };
        for y in 1..=10 {
            for x in 1..=10 {
                set(x, y, a);
            }
            for x in 12..=15 {
                set(x, y, b);
            }
        }
        for y in 7..=10 {
            for x in 16..=22 {
                set(x, y, b);
            }
        }
        set(23, 11, b);
        Image::new(w, h, rgba)
    }

    #[test]
    fn charts_are_the_8_connected_covered_texels() {
        let map = two_charts(1.0, 2.0);
        let covered: Vec<bool> = map.rgba.chunks_exact(4).map(|t| t[3] > 0.0).collect();
        let found = charts(24, 12, &covered);
        assert_eq!(found.len(), 2, "{found:?}");
        assert_eq!(found[0].texels.len(), 100);
        assert_eq!((found[0].min, found[0].max), ([1, 1], [10, 10]));
        // The L's 68 texels and the corner-touching one.
        assert_eq!(found[1].texels.len(), 69);
        assert_eq!((found[1].min, found[1].max), ([12, 1], [23, 11]));
    }

    /// A filter that blurs over no more texels than the smallest margin sees only the
    /// chart's own values: the charts come back exactly constant, though they are a gutter
    /// texel apart and 100× apart in brightness and share one packed image; the gutters are
    /// dilated from the denoised values.
    #[test]
    fn no_light_crosses_a_gutter() {
        let mut map = two_charts(1.0, 100.0);
        let radius = *CONTEXT_TEXELS.start();
        let charts = denoise_map(&mut BoxFilter(radius), &mut map).unwrap();
        assert_eq!(charts, 2);
        for (i, t) in map.rgba.chunks_exact(4).enumerate() {
            let (x, y) = (i % 24, i / 24);
            if t[3] > 0.0 {
                let expected = if x < 11 { 1.0 } else { 100.0 };
                assert_eq!(t[..3], [expected; 3], "texel ({x}, {y})");
            }
        }
        // The gutter column between them holds a dilated mean of both, alpha 0.
        let gutter = map.texel(11, 3);
        assert_eq!(gutter[3], 0.0);
        assert!(gutter[0] > 1.0 && gutter[0] < 100.0, "{gutter:?}");
    }

    /// A chart under [`MIN_CHART_TEXELS`] comes back as it was (only its gutters dilated),
    /// though the filter would have smoothed it.
    #[test]
    fn small_charts_stay_raw() {
        let values: Vec<f32> = (0..9).map(|k| k as f32).collect();
        let mut rgba = vec![0.0f32; 4 * 5 * 5];
        for (k, &v) in values.iter().enumerate() {
            let i = 4 * ((1 + k / 3) * 5 + 1 + k % 3);
            rgba[i..i + 4].copy_from_slice(&[v, v, v, 1.0]);
        }
        let mut map = Image::new(5, 5, rgba);
        let before = map.clone();
        assert_eq!(denoise_map(&mut BoxFilter(1), &mut map).unwrap(), 0);
        let covered = |image: &Image| -> Vec<[f32; 4]> {
            image
                .rgba
                .chunks_exact(4)
                .filter(|t| t[3] > 0.0)
                .map(|t| [t[0], t[1], t[2], t[3]])
                .collect()
        };
        assert_eq!(covered(&map), covered(&before));
    }

    /// Each window's margin holds its own chart's values: the square's window is all 1,
    /// also where the other chart's texels lie.
    #[test]
    fn a_window_continues_its_own_chart() {
        let map = two_charts(1.0, 100.0);
        let covered: Vec<bool> = map.rgba.chunks_exact(4).map(|t| t[3] > 0.0).collect();
        let found = charts(24, 12, &covered);
        let window = Window::around(&found[0], 4);
        assert_eq!((window.width, window.height), (18, 18));
        let rgb = window.fill(&map, &found[0]);
        assert!(rgb.iter().all(|&v| v == 1.0));
    }

    /// Packing keeps windows apart and inside their images; large ones go alone.
    #[test]
    fn packed_windows_do_not_overlap() {
        let window = |w, h| Window {
            origin: [0, 0],
            width: w,
            height: h,
        };
        let mut windows: Vec<Window> = (0..200).map(|k| window(20 + k % 17, 18 + k % 13)).collect();
        windows.push(window(300, 200));
        windows.push(window(2000, 40));
        let pages = pages(&windows);
        let mut placed = vec![0; windows.len()];
        for page in &pages {
            let mut taken = vec![false; page.width * page.height];
            for &(w, [x, y]) in &page.windows {
                placed[w] += 1;
                assert!(x + windows[w].width <= page.width && y + windows[w].height <= page.height);
                for yy in y..y + windows[w].height {
                    for xx in x..x + windows[w].width {
                        assert!(
                            !taken[yy * page.width + xx],
                            "windows overlap at ({xx}, {yy})"
                        );
                        taken[yy * page.width + xx] = true;
                    }
                }
            }
        }
        assert!(placed.iter().all(|&n| n == 1), "{placed:?}");
        // The two large windows alone, the 200 small ones in few images.
        assert!(pages.iter().any(|p| p.windows == vec![(200, [0, 0])]));
        assert!(pages.iter().any(|p| p.windows == vec![(201, [0, 0])]));
        assert!(pages.len() <= 4, "{} images", pages.len());
    }

    /// Two halves off by ±δ around m: the mean of both is off by about δ/√2 per texel only if
    /// independent; the estimate is √(mean (2δ)²/4) / m = δ/m.
    #[test]
    fn halves_noise_is_the_rms_half_difference_over_the_mean() {
        let (m, delta) = (2.0f32, 0.1f32);
        let image = |v: f32| Image::new(2, 1, vec![v, v, v, 1.0, 0.0, 0.0, 0.0, 0.0]);
        let noise = halves_noise(&[image(m - delta)], &[image(m + delta)], &[image(m)]).unwrap();
        assert!((noise - f64::from(delta / m)).abs() < 1e-6, "{noise}");
        assert_eq!(
            halves_noise(&[image(1.0)], &[image(1.0)], &[image(0.0)]),
            None
        );
    }

    /// With Open Image Denoise: charts of constant light stay within 0.5 % of it next to a
    /// chart 100× brighter one gutter texel away, packed into the same image.
    #[cfg(feature = "oidn")]
    #[test]
    fn oidn_keeps_constant_charts_constant_beside_a_bright_one() {
        let mut filter = filter_for(Denoise::Oidn, Content::Light)
            .unwrap()
            .expect("a filter");
        let mut map = two_charts(1.0, 100.0);
        denoise_map(filter.as_mut(), &mut map).unwrap();
        for (i, t) in map.rgba.chunks_exact(4).enumerate() {
            if t[3] > 0.0 {
                let expected = if i % 24 < 11 { 1.0 } else { 100.0 };
                for &v in &t[..3] {
                    assert!(
                        (v / expected - 1.0).abs() < 0.005,
                        "texel {i}: {v} against {expected}"
                    );
                }
            }
        }
    }
}
