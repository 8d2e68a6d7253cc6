//! The sweep's chart: relative RMSE against seconds, log-log, drawn by hand into an RGB
//! buffer that `io::write_png_rgb` writes.
//!
//! Why by hand rather than `plotters`: the chart needs anti-aliased lines, discs, a dashed
//! line and short ASCII labels, which take a few hundred lines here; `plotters` would add a
//! dependency tree and, for any text at all, a font found through fontconfig or shipped as a
//! file, which a fresh headless Debian does not have. The built-in 5×7 bitmap font below
//! (upper case, digits and the punctuation the chart uses; lower case is drawn as upper case)
//! makes the output the same on every machine.

/// An sRGB colour.
pub type Rgb = [u8; 3];

const WHITE: Rgb = [255, 255, 255];
const BLACK: Rgb = [0, 0, 0];
const AXIS: Rgb = [60, 60, 60];
const GRID: Rgb = [215, 215, 215];
const MINOR_GRID: Rgb = [238, 238, 238];
/// Colour of the reference noise floor.
pub const FLOOR: Rgb = [110, 110, 110];
/// Series colours, in order (repeating).
pub const PALETTE: [Rgb; 6] = [
    [31, 119, 180],
    [230, 115, 0],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
];

/// An RGB image, row 0 at the top.
#[derive(Clone, Debug)]
pub struct Canvas {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
}

impl Canvas {
    pub fn new(width: u32, height: u32, background: Rgb) -> Self {
        Self {
            width,
            height,
            rgb: background
                .iter()
                .copied()
                .cycle()
                .take(3 * width as usize * height as usize)
                .collect(),
        }
    }

    pub fn pixel(&self, x: u32, y: u32) -> Rgb {
        let i = 3 * (y as usize * self.width as usize + x as usize);
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    /// Mixes `colour` into pixel (x, y) with weight `alpha`; outside the image, nothing.
    fn blend(&mut self, x: i64, y: i64, colour: Rgb, alpha: f64) {
        if x < 0 || y < 0 || x >= self.width as i64 || y >= self.height as i64 || alpha <= 0.0 {
            return;
        }
        let a = alpha.min(1.0);
        let i = 3 * (y as usize * self.width as usize + x as usize);
        for (dst, &src) in self.rgb[i..i + 3].iter_mut().zip(&colour) {
            *dst = (*dst as f64 * (1.0 - a) + src as f64 * a).round() as u8;
        }
    }

    /// Fills the pixels [x0, x1) × [y0, y1).
    pub fn fill_rect(&mut self, x0: i64, y0: i64, x1: i64, y1: i64, colour: Rgb) {
        for y in y0..y1 {
            for x in x0..x1 {
                self.blend(x, y, colour, 1.0);
            }
        }
    }

    /// An anti-aliased segment of `width` pixels between two points (pixel units, pixel
    /// (x, y) spans [x, x+1) × [y, y+1)): each pixel is covered by how far its centre is
    /// from the segment.
    pub fn line(&mut self, a: (f64, f64), b: (f64, f64), width: f64, colour: Rgb) {
        let half = width / 2.0;
        let pad = half + 1.0;
        let (x0, x1) = (a.0.min(b.0) - pad, a.0.max(b.0) + pad);
        let (y0, y1) = (a.1.min(b.1) - pad, a.1.max(b.1) + pad);
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let length2 = dx * dx + dy * dy;
        for y in y0.floor() as i64..=y1.ceil() as i64 {
            for x in x0.floor() as i64..=x1.ceil() as i64 {
                let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                let t = if length2 > 0.0 {
                    (((px - a.0) * dx + (py - a.1) * dy) / length2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let d = ((px - a.0 - t * dx).powi(2) + (py - a.1 - t * dy).powi(2)).sqrt();
                self.blend(x, y, colour, (half + 0.5 - d).clamp(0.0, 1.0));
            }
        }
    }

    /// A dashed segment: `dash` pixels drawn, `gap` pixels skipped, from `a` on.
    pub fn dashed_line(
        &mut self,
        a: (f64, f64),
        b: (f64, f64),
        width: f64,
        (dash, gap): (f64, f64),
        colour: Rgb,
    ) {
        let length = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        if length <= 0.0 || dash <= 0.0 {
            return;
        }
        let at = |s: f64| {
            let f = (s / length).min(1.0);
            (a.0 + f * (b.0 - a.0), a.1 + f * (b.1 - a.1))
        };
        let mut s = 0.0;
        while s < length {
            self.line(at(s), at(s + dash), width, colour);
            s += dash + gap;
        }
    }

    /// An anti-aliased filled disc.
    pub fn disc(&mut self, centre: (f64, f64), radius: f64, colour: Rgb) {
        self.line(centre, centre, 2.0 * radius, colour);
    }

    /// Text with its top-left corner at (x, y), each font pixel `scale` pixels wide.
    pub fn text(&mut self, x: i64, y: i64, text: &str, scale: u32, colour: Rgb) {
        let s = scale as i64;
        for (k, c) in text.chars().enumerate() {
            let left = x + k as i64 * ADVANCE as i64 * s;
            for (gx, gy) in glyph_pixels(c) {
                let (px, py) = (left + gx * s, y + gy * s);
                self.fill_rect(px, py, px + s, py + s, colour);
            }
        }
    }

    /// Text turned a quarter turn counter-clockwise (reading upwards): the upright text's
    /// top-left corner lands at (x, y), and the text runs up from there, one glyph height
    /// wide.
    pub fn text_up(&mut self, x: i64, y: i64, text: &str, scale: u32, colour: Rgb) {
        let s = scale as i64;
        for (k, c) in text.chars().enumerate() {
            let bottom = y - k as i64 * ADVANCE as i64 * s;
            for (gx, gy) in glyph_pixels(c) {
                // Upright (gx, gy) goes to (gy, -gx): rows become columns.
                let (px, py) = (x + gy * s, bottom - (gx + 1) * s);
                self.fill_rect(px, py, px + s, py + s, colour);
            }
        }
    }
}

/// Glyph cell of the font8x8 font: 8 by 8, spacing included (glyphs leave their right
/// column, and all but descenders their bottom row, blank).
pub const GLYPH_WIDTH: u32 = 8;
pub const GLYPH_HEIGHT: u32 = 8;
const ADVANCE: u32 = GLYPH_WIDTH;

/// Width in pixels of `text` at `scale` (without the last glyph's blank column).
pub fn text_width(text: &str, scale: u32) -> u32 {
    let n = text.chars().count() as u32;
    (n * ADVANCE).saturating_sub(1) * scale
}

/// The 8×8 bitmap of `c` from font8x8, one byte per row from the top, bit 0 the leftmost
/// column; characters outside ASCII and Latin-1 as `?`.
///
/// The arrays are indexed by code point directly: the crate's `LATIN_FONTS.get` looks its
/// table up by binary search, and that table lists U+00B2 three times (for B2, B3 and B4),
/// so '²' could come back as '³'.
pub fn glyph(c: char) -> [u8; 8] {
    use font8x8::legacy::{BASIC_LEGACY, LATIN_LEGACY};
    let code = c as usize;
    match code {
        0..=0x7f => BASIC_LEGACY[code],
        0xa0..=0xff => LATIN_LEGACY[code - 0xa0],
        _ => BASIC_LEGACY[b'?' as usize],
    }
}

/// The set pixels (column, row) of `c`'s glyph.
fn glyph_pixels(c: char) -> impl Iterator<Item = (i64, i64)> {
    let rows = glyph(c);
    (0..GLYPH_HEIGHT as i64).flat_map(move |gy| {
        (0..GLYPH_WIDTH as i64)
            .filter(move |&gx| rows[gy as usize] & (1 << gx) != 0)
            .map(move |gx| (gx, gy))
    })
}

/// A logarithmic axis over whole decades, 10^lo to 10^hi.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LogAxis {
    pub lo: i32,
    pub hi: i32,
}

impl LogAxis {
    /// The smallest run of whole decades holding every positive finite value (at least one
    /// decade; 10^0 to 10^1 when there is none).
    pub fn covering(values: impl IntoIterator<Item = f64>) -> Self {
        let (mut min, mut max) = (f64::INFINITY, 0.0f64);
        for v in values {
            if v.is_finite() && v > 0.0 {
                min = min.min(v);
                max = max.max(v);
            }
        }
        if max == 0.0 {
            return Self { lo: 0, hi: 1 };
        }
        // A hair of slack so that values a rounding step off a decade stay inside it.
        let lo = (min.log10() + 1e-9).floor() as i32;
        let hi = ((max.log10() - 1e-9).ceil() as i32).max(lo + 1);
        Self { lo, hi }
    }

    /// Where `v` lies from 0 (10^lo) to 1 (10^hi).
    pub fn fraction(&self, v: f64) -> f64 {
        (v.log10() - self.lo as f64) / (self.hi - self.lo) as f64
    }
}

/// "1", "10", "0.01", … for 10^k (scientific beyond 10^±6).
pub fn decade_label(k: i32) -> String {
    match k {
        0..=6 => format!("1{}", "0".repeat(k as usize)),
        -6..=-1 => format!("0.{}1", "0".repeat((-k - 1) as usize)),
        _ => format!("1E{k}"),
    }
}

/// One curve of the chart.
#[derive(Clone, Debug)]
pub struct Series {
    pub label: String,
    /// (x, y), joined in this order; points that are not positive and finite are left out.
    pub points: Vec<(f64, f64)>,
}

/// A log-log line chart with y shown in percent.
#[derive(Clone, Debug)]
pub struct Chart {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// A horizontal dashed line (the reference's noise floor) and its legend label.
    pub floor: Option<(f64, String)>,
}

pub const WIDTH: u32 = 900;
pub const HEIGHT: u32 = 600;
/// Font scale of all text.
const SCALE: u32 = 2;
/// The plot area: left, top, right, bottom (pixels).
pub const PLOT: (i64, i64, i64, i64) = (130, 50, WIDTH as i64 - 30, HEIGHT as i64 - 80);

impl Chart {
    fn usable(p: &(f64, f64)) -> bool {
        p.0.is_finite() && p.0 > 0.0 && p.1.is_finite() && p.1 > 0.0
    }

    /// The axes: decades around every point (and the floor). Times count even where the
    /// error is 0 (an exact bake), so the time axis still spans the bakes.
    pub fn axes(&self) -> (LogAxis, LogAxis) {
        let points = || self.series.iter().flat_map(|s| &s.points);
        let x = LogAxis::covering(points().map(|p| p.0));
        let y = LogAxis::covering(
            points()
                .filter(|p| Self::usable(p))
                .map(|p| p.1)
                .chain(self.floor.as_ref().map(|f| f.0)),
        );
        (x, y)
    }

    /// Pixel position of the point (x, y).
    pub fn to_pixel(&self, axes: (LogAxis, LogAxis), (x, y): (f64, f64)) -> (f64, f64) {
        let (l, t, r, b) = PLOT;
        (
            l as f64 + axes.0.fraction(x) * (r - l) as f64,
            b as f64 - axes.1.fraction(y) * (b - t) as f64,
        )
    }

    pub fn render(&self) -> Canvas {
        let mut c = Canvas::new(WIDTH, HEIGHT, WHITE);
        let axes = self.axes();
        let (l, t, r, b) = PLOT;
        let glyph_h = (GLYPH_HEIGHT * SCALE) as i64;

        self.draw_axes(&mut c, axes);

        if let Some((floor, _)) = &self.floor {
            if *floor > 0.0 && floor.is_finite() {
                let (_, py) = self.to_pixel(axes, (1.0, *floor));
                c.dashed_line((l as f64, py), (r as f64, py), 2.0, (10.0, 7.0), FLOOR);
            }
        }
        for (k, s) in self.series.iter().enumerate() {
            let colour = PALETTE[k % PALETTE.len()];
            let points: Vec<(f64, f64)> = s.points.iter().copied().filter(Self::usable).collect();
            let pixels: Vec<(f64, f64)> = points.iter().map(|&p| self.to_pixel(axes, p)).collect();
            for pair in pixels.windows(2) {
                c.line(pair[0], pair[1], 2.5, colour);
            }
            for &p in &pixels {
                c.disc(p, 5.0, colour);
                c.disc(p, 2.5, WHITE);
            }
        }

        // Labels.
        let w = text_width(&self.title, SCALE) as i64;
        c.text(
            (l + r) / 2 - w / 2,
            (t - glyph_h) / 2,
            &self.title,
            SCALE,
            BLACK,
        );
        let w = text_width(&self.x_label, SCALE) as i64;
        c.text((l + r) / 2 - w / 2, b + 44, &self.x_label, SCALE, BLACK);
        let w = text_width(&self.y_label, SCALE) as i64;
        c.text_up(18, (t + b) / 2 + w / 2, &self.y_label, SCALE, BLACK);

        self.legend(&mut c);
        c
    }

    /// Grid, ticks with their decade labels, and the frame of the plot area.
    fn draw_axes(&self, c: &mut Canvas, axes: (LogAxis, LogAxis)) {
        let (xa, ya) = axes;
        let (l, t, r, b) = PLOT;
        let glyph_h = (GLYPH_HEIGHT * SCALE) as i64;
        // Grid: faint lines at 2..9 × each decade, stronger ones at the decades.
        for (axis, vertical) in [(xa, true), (ya, false)] {
            for k in axis.lo..axis.hi {
                for m in 2..10 {
                    let v = m as f64 * 10f64.powi(k);
                    let (px, py) = self.to_pixel(axes, (v, v));
                    if vertical {
                        c.line((px, t as f64), (px, b as f64), 1.0, MINOR_GRID);
                    } else {
                        c.line((l as f64, py), (r as f64, py), 1.0, MINOR_GRID);
                    }
                }
            }
        }
        for k in xa.lo..=xa.hi {
            let (px, _) = self.to_pixel(axes, (10f64.powi(k), 1.0));
            c.line((px, t as f64), (px, b as f64), 1.0, GRID);
            c.line((px, b as f64), (px, b as f64 + 8.0), 2.0, AXIS);
            let label = decade_label(k);
            let w = text_width(&label, SCALE) as i64;
            c.text(px.round() as i64 - w / 2, b + 14, &label, SCALE, BLACK);
        }
        for k in ya.lo..=ya.hi {
            let (_, py) = self.to_pixel(axes, (1.0, 10f64.powi(k)));
            c.line((l as f64, py), (r as f64, py), 1.0, GRID);
            c.line((l as f64 - 8.0, py), (l as f64, py), 2.0, AXIS);
            let label = format!("{}%", decade_label(k + 2));
            let w = text_width(&label, SCALE) as i64;
            c.text(
                l - 14 - w,
                py.round() as i64 - glyph_h / 2,
                &label,
                SCALE,
                BLACK,
            );
        }
        // Minor ticks.
        for k in xa.lo..xa.hi {
            for m in 2..10 {
                let (px, _) = self.to_pixel(axes, (m as f64 * 10f64.powi(k), 1.0));
                c.line((px, b as f64), (px, b as f64 + 4.0), 1.0, AXIS);
            }
        }
        for k in ya.lo..ya.hi {
            for m in 2..10 {
                let (_, py) = self.to_pixel(axes, (1.0, m as f64 * 10f64.powi(k)));
                c.line((l as f64 - 4.0, py), (l as f64, py), 1.0, AXIS);
            }
        }
        // Frame.
        for (a, z) in [
            ((l, t), (r, t)),
            ((r, t), (r, b)),
            ((r, b), (l, b)),
            ((l, b), (l, t)),
        ] {
            c.line(
                (a.0 as f64, a.1 as f64),
                (z.0 as f64, z.1 as f64),
                1.5,
                AXIS,
            );
        }
    }

    /// A box in the top-right corner of the plot: one entry per series, then the floor.
    fn legend(&self, c: &mut Canvas) {
        let mut entries: Vec<(String, Option<Rgb>)> = self
            .series
            .iter()
            .enumerate()
            .map(|(k, s)| (s.label.clone(), Some(PALETTE[k % PALETTE.len()])))
            .collect();
        if let Some((_, label)) = &self.floor {
            entries.push((label.clone(), None));
        }
        if entries.is_empty() {
            return;
        }
        let (_, t, r, _) = PLOT;
        let row = 26i64;
        let sample = 36i64;
        let text_w = entries
            .iter()
            .map(|(label, _)| text_width(label, SCALE))
            .max()
            .unwrap_or(0) as i64;
        let (w, h) = (sample + 30 + text_w, row * entries.len() as i64 + 12);
        let (x0, y0) = (r - 12 - w, t + 12);
        c.fill_rect(x0, y0, x0 + w, y0 + h, WHITE);
        for (a, z) in [
            ((x0, y0), (x0 + w, y0)),
            ((x0 + w, y0), (x0 + w, y0 + h)),
            ((x0 + w, y0 + h), (x0, y0 + h)),
            ((x0, y0 + h), (x0, y0)),
        ] {
            c.line(
                (a.0 as f64, a.1 as f64),
                (z.0 as f64, z.1 as f64),
                1.0,
                GRID,
            );
        }
        for (k, (label, colour)) in entries.iter().enumerate() {
            let cy = (y0 + 6 + row * k as i64 + row / 2) as f64;
            let (sx0, sx1) = ((x0 + 10) as f64, (x0 + 10 + sample) as f64);
            match colour {
                Some(colour) => {
                    c.line((sx0, cy), (sx1, cy), 2.5, *colour);
                    c.disc(((sx0 + sx1) / 2.0, cy), 5.0, *colour);
                    c.disc(((sx0 + sx1) / 2.0, cy), 2.5, WHITE);
                }
                None => c.dashed_line((sx0, cy), (sx1, cy), 2.0, (10.0, 7.0), FLOOR),
            }
            let gh = (GLYPH_HEIGHT * SCALE) as i64;
            c.text(x0 + 20 + sample, cy as i64 - gh / 2, label, SCALE, BLACK);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chart() -> Chart {
        Chart {
            title: "sweep".into(),
            x_label: "wall time, s".into(),
            y_label: "relative RMSE".into(),
            series: vec![
                Series {
                    label: "256²".into(),
                    points: vec![(1.0, 0.2), (4.0, 0.1), (16.0, 0.05)],
                },
                Series {
                    label: "512²".into(),
                    points: vec![(3.0, 0.15), (12.0, 0.07), (0.0, 0.01), (50.0, f64::NAN)],
                },
            ],
            floor: Some((0.004, "reference noise 0.4%".into())),
        }
    }

    #[test]
    fn axes_span_whole_decades_around_the_data_and_the_floor() {
        let (x, y) = chart().axes();
        assert_eq!(x, LogAxis { lo: 0, hi: 2 }, "1 s .. 50 s (0 is left out)");
        assert_eq!(y, LogAxis { lo: -3, hi: 0 }, "0.4 % .. 20 %");
        assert_eq!(LogAxis::covering([]), LogAxis { lo: 0, hi: 1 });
        assert_eq!(LogAxis::covering([10.0, 10.0]), LogAxis { lo: 1, hi: 2 });
        assert!((x.fraction(10.0) - 0.5).abs() < 1e-12);
        assert!((y.fraction(0.01) - 1.0 / 3.0).abs() < 1e-12);
    }

    #[test]
    fn decade_labels_read_as_plain_numbers() {
        assert_eq!(decade_label(0), "1");
        assert_eq!(decade_label(3), "1000");
        assert_eq!(decade_label(-1), "0.1");
        assert_eq!(decade_label(-3), "0.001");
        assert_eq!(decade_label(9), "1E9");
    }

    #[test]
    fn points_land_on_their_decades() {
        let c = chart();
        let axes = c.axes();
        let (l, t, r, b) = PLOT;
        assert_eq!(c.to_pixel(axes, (1.0, 1.0)), (l as f64, t as f64));
        assert_eq!(c.to_pixel(axes, (100.0, 0.001)), (r as f64, b as f64));
    }

    #[test]
    fn the_chart_shows_series_markers_and_a_dashed_floor() {
        let c = chart();
        let image = c.render();
        assert_eq!((image.width, image.height), (WIDTH, HEIGHT));
        assert_eq!(image.rgb.len(), (3 * WIDTH * HEIGHT) as usize);
        let axes = c.axes();
        // A marker: series colour on its rim, white in its centre.
        let (mx, my) = c.to_pixel(axes, (4.0, 0.1));
        assert_eq!(image.pixel(mx as u32, my as u32), WHITE);
        let near = |a: Rgb, b: Rgb| a.iter().zip(&b).all(|(&p, &q)| p.abs_diff(q) <= 12);
        let rim = image.pixel(mx as u32 + 4, my as u32);
        assert!(near(rim, PALETTE[0]), "marker rim {rim:?}");
        // Between markers, the line.
        let (ax, ay) = c.to_pixel(axes, (3.0, 0.15));
        let (bx, by) = c.to_pixel(axes, (12.0, 0.07));
        let mid = ((ax + bx) / 2.0, (ay + by) / 2.0);
        assert_eq!(image.pixel(mid.0 as u32, mid.1 as u32), PALETTE[1]);
        // The floor: a dashed line, on and off along its row, left of the legend.
        let (_, fy) = c.to_pixel(axes, (1.0, 0.004));
        let (l, _, r, _) = PLOT;
        let on: Vec<bool> = (l + 2..r - 2)
            .map(|x| image.pixel(x as u32, fy as u32) == FLOOR)
            .collect();
        let runs = on.windows(2).filter(|w| w[0] != w[1]).count();
        assert!(
            on.iter().filter(|&&v| v).count() > on.len() / 3,
            "too little floor"
        );
        assert!(runs > 40, "the floor is not dashed ({runs} runs)");
    }

    #[test]
    fn the_font_covers_the_labels() {
        let unknown = glyph('€');
        for c in
            "0123456789ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz.,:-+=_%()/×²".chars()
        {
            let g = glyph(c);
            assert!(g.iter().any(|&row| row != 0), "'{c}' is blank");
            assert_ne!(g, unknown, "'{c}' has no glyph of its own");
        }
        assert!(glyph(' ').iter().all(|&row| row == 0));
        assert_ne!(glyph('²'), glyph('³'), "'²' is its own glyph");
        assert_eq!(glyph('€'), glyph('?'));
        assert_eq!(text_width("", 2), 0);
        assert_eq!(text_width("10", 2), 30);
    }

    #[test]
    fn text_is_drawn_where_asked_upright_and_turned() {
        let black = |c: &Canvas| -> Vec<(u32, u32)> {
            (0..40)
                .flat_map(|y| (0..40).map(move |x| (x, y)))
                .filter(|&(x, y)| c.pixel(x, y) == BLACK)
                .collect()
        };
        let set: Vec<(i64, i64)> = glyph_pixels('L').collect();
        assert!(!set.is_empty());
        // Upright: glyph pixel (gx, gy) at (2 + gx, 3 + gy).
        let mut c = Canvas::new(40, 40, WHITE);
        c.text(2, 3, "L", 1, BLACK);
        let mut want: Vec<(u32, u32)> = set
            .iter()
            .map(|&(gx, gy)| (2 + gx as u32, 3 + gy as u32))
            .collect();
        want.sort_by_key(|&(x, y)| (y, x));
        assert_eq!(black(&c), want);
        // Turned: (gx, gy) at (10 + gy, 30 - gx - 1): columns become rows, read upwards.
        let mut u = Canvas::new(40, 40, WHITE);
        u.text_up(10, 30, "L", 1, BLACK);
        let mut want: Vec<(u32, u32)> = set
            .iter()
            .map(|&(gx, gy)| ((10 + gy) as u32, (29 - gx) as u32))
            .collect();
        want.sort_by_key(|&(x, y)| (y, x));
        assert_eq!(black(&u), want);
    }
}
