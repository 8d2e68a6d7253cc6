//! The sweep's numbers as text: the CSV (one row per bake, full precision, for tools), the
//! markdown report (rounded, for people) and the time to reach an error target.
//!
//! Time to reach a target is read off the measured curve, not extrapolated: error against time
//! is close to a power law between neighbouring bakes, so the crossing is interpolated
//! linearly in (log time, log error) between the last bake above the target and the first at
//! or below it. A target the first bake already meets is reported as "≤ its time"; one no
//! bake meets as "not reached".

use std::fmt::Write as _;

/// One bake of the grid, as baked or denoised (a denoised bake gives both rows).
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    pub bundle_res: u32,
    pub directions: u32,
    /// Whether these are the bake's denoised maps (`--denoise`).
    pub denoised: bool,
    /// Wall time of the whole bake (`BakeStats::seconds`); for the raw row of a denoised
    /// bake, without the denoising step.
    pub wall_seconds: f64,
    /// GPU timestamp time of the bundle passes plus the direct pass's wall time.
    pub device_seconds: f64,
    /// Relative RMSE against the reference (`reference::compare`).
    pub rel_rmse: f64,
    /// The reference's own noise on the same scale (0 for an analytic reference).
    pub noise_floor: f64,
    /// The bake's own estimate of its relative RMSE (`BakeStats::estimated_rel_rmse`, or
    /// `rel_rmse_noise_removed` for the denoised row).
    pub estimated_rel_rmse: Option<f64>,
}

/// A curve of the report: the bakes of one bundle resolution, raw or denoised.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Series {
    pub bundle_res: u32,
    pub denoised: bool,
}

impl Series {
    pub fn of(row: &Row) -> Self {
        Self {
            bundle_res: row.bundle_res,
            denoised: row.denoised,
        }
    }

    /// "256²", or "256² denoised".
    pub fn label(self) -> String {
        match self.denoised {
            false => format!("{}²", self.bundle_res),
            true => format!("{}² denoised", self.bundle_res),
        }
    }
}

impl Row {
    /// The bake's error with the reference's noise taken out: since the reference's errors
    /// are independent of the bake's, rel RMSE² ≈ bake error² + noise floor².
    pub fn rel_rmse_noise_removed(&self) -> f64 {
        (self.rel_rmse.powi(2) - self.noise_floor.powi(2))
            .max(0.0)
            .sqrt()
    }

    /// The self-estimate over the measured error (the reference's noise removed): 1 when
    /// the bake knows its error.
    pub fn estimate_ratio(&self) -> Option<f64> {
        let measured = self.rel_rmse_noise_removed();
        self.estimated_rel_rmse
            .filter(|_| measured > 0.0)
            .map(|e| e / measured)
    }
}

/// Relative RMSE targets of the report.
pub const TARGETS: [f64; 3] = [0.05, 0.025, 0.01];

/// When a curve first reaches an error target.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Reach {
    /// Interpolated between the neighbouring bakes, seconds.
    At(f64),
    /// The fastest bake already meets the target: at most its time, seconds.
    ByFirst(f64),
    NotReached,
}

/// Errors below this count as this for the logarithm (an exact bake has error 0).
const LOG_FLOOR: f64 = 1e-12;

/// When the curve `(seconds, error)` (any order) first gets to `target` or below.
pub fn time_to_reach(points: &[(f64, f64)], target: f64) -> Reach {
    let mut points: Vec<(f64, f64)> = points
        .iter()
        .copied()
        .filter(|(t, e)| t.is_finite() && *t > 0.0 && e.is_finite())
        .collect();
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    let Some(&(t0, e0)) = points.first() else {
        return Reach::NotReached;
    };
    if e0 <= target {
        return Reach::ByFirst(t0);
    }
    for pair in points.windows(2) {
        let [(ta, ea), (tb, eb)] = [pair[0], pair[1]];
        if ea > target && eb <= target {
            let (la, lb) = (ea.max(LOG_FLOOR).ln(), eb.max(LOG_FLOOR).ln());
            let f = (target.ln() - la) / (lb - la);
            return Reach::At((ta.ln() + f * (tb.ln() - ta.ln())).exp());
        }
    }
    Reach::NotReached
}

/// The CSV: a header and one line per row, errors as fractions (not percent).
pub fn csv(rows: &[Row]) -> String {
    let mut out = String::from(
        "bundle_res,directions,denoised,wall_seconds,device_seconds,rel_rmse,reference_noise_rel_rmse,estimated_rel_rmse\n",
    );
    for r in rows {
        let estimate = r
            .estimated_rel_rmse
            .map_or(String::new(), |e| e.to_string());
        let _ = writeln!(
            out,
            "{},{},{},{},{},{},{},{estimate}",
            r.bundle_res,
            r.directions,
            u8::from(r.denoised),
            r.wall_seconds,
            r.device_seconds,
            r.rel_rmse,
            r.noise_floor
        );
    }
    out
}

/// What the markdown report says about the run besides its rows.
#[derive(Clone, Debug)]
pub struct Header {
    /// The scene file, as given.
    pub scene: String,
    pub device: String,
    pub seed: u64,
    /// Points the direct pass sampled on the emitters in every bake.
    pub light_samples: u32,
    /// One sentence naming the reference (analytic or CPU, with its samples).
    pub reference: String,
    /// The reference's noise floor (relative RMSE); 0 for an analytic reference.
    pub noise_floor: f64,
    /// Covered texels the error is measured over, all light maps together.
    pub texels: usize,
    /// Light maps as "name W×H".
    pub lightmaps: Vec<String>,
}

/// Three significant digits (two decimals at least below 1).
pub fn format_seconds(s: f64) -> String {
    if s >= 100.0 {
        format!("{s:.0}")
    } else if s >= 10.0 {
        format!("{s:.1}")
    } else if s >= 1.0 {
        format!("{s:.2}")
    } else {
        format!("{s:.3}")
    }
}

/// A fraction as a percentage with three significant digits (scientific when tiny).
pub fn format_percent(fraction: f64) -> String {
    let p = fraction * 100.0;
    if !p.is_finite() {
        format!("{p}")
    } else if p == 0.0 {
        "0 %".into()
    } else if p >= 10.0 {
        format!("{p:.1} %")
    } else if p >= 1.0 {
        format!("{p:.2} %")
    } else if p >= 0.01 {
        format!("{p:.3} %")
    } else {
        format!("{p:.1e} %")
    }
}

fn format_reach(reach: Reach) -> String {
    match reach {
        Reach::At(t) => format!("{} s", format_seconds(t)),
        Reach::ByFirst(t) => format!("≤ {} s", format_seconds(t)),
        Reach::NotReached => "not reached".into(),
    }
}

/// Distinct series of `rows`, in the order they first appear.
pub fn series(rows: &[Row]) -> Vec<Series> {
    let mut out: Vec<Series> = Vec::new();
    for r in rows {
        if !out.contains(&Series::of(r)) {
            out.push(Series::of(r));
        }
    }
    out
}

/// Per series, the wall time to reach each of [`TARGETS`] by `error`.
fn reach_table(out: &mut String, rows: &[Row], error: impl Fn(&Row) -> f64) {
    out.push_str("| bundle |");
    for t in TARGETS {
        let _ = write!(out, " {} % |", t * 100.0);
    }
    out.push_str("\n|---|");
    out.push_str(&"---|".repeat(TARGETS.len()));
    out.push('\n');
    for series in series(rows) {
        let points: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| Series::of(r) == series)
            .map(|r| (r.wall_seconds, error(r)))
            .collect();
        let _ = write!(out, "| {} |", series.label());
        for target in TARGETS {
            let _ = write!(out, " {} |", format_reach(time_to_reach(&points, target)));
        }
        out.push('\n');
    }
}

/// The markdown report: what was measured, the table of bakes, and per bundle resolution
/// the wall time to reach each target.
pub fn markdown(header: &Header, rows: &[Row]) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "# Sweep of `{}`\n", header.scene);
    if header.noise_floor > 0.0 {
        let _ = writeln!(
            out,
            "Reference: {}; its noise floor is {} relative RMSE.\n",
            header.reference,
            format_percent(header.noise_floor)
        );
    } else {
        let _ = writeln!(
            out,
            "Reference: {}; exact, so its noise floor is 0.\n",
            header.reference
        );
    }
    let _ = writeln!(
        out,
        "Light maps: {} ({} covered texels compared). Device: {}. Seed {}; {} light samples.\n",
        header.lightmaps.join(", "),
        header.texels,
        header.device,
        header.seed,
        header.light_samples
    );
    let cpu = header.noise_floor > 0.0;
    out.push_str("| bundle | directions | wall s | device s | rel. RMSE | noise floor |");
    if cpu {
        out.push_str(" rel. RMSE, noise removed |");
    }
    out.push_str(" self-estimate | estimate / measured |");
    out.push_str("\n|---|---|---|---|---|---|---|---|");
    if cpu {
        out.push_str("---|");
    }
    out.push('\n');
    for r in rows {
        let _ = write!(
            out,
            "| {} | {} | {} | {} | {} | {} |",
            Series::of(r).label(),
            r.directions,
            format_seconds(r.wall_seconds),
            format_seconds(r.device_seconds),
            format_percent(r.rel_rmse),
            format_percent(r.noise_floor)
        );
        if cpu {
            let _ = write!(out, " {} |", format_percent(r.rel_rmse_noise_removed()));
        }
        let _ = write!(
            out,
            " {} | {} |",
            r.estimated_rel_rmse.map_or("n/a".into(), format_percent),
            r.estimate_ratio()
                .map_or("n/a".into(), |q| format!("{q:.2}"))
        );
        out.push('\n');
    }
    out.push_str(
        "\nWall time to reach a relative RMSE (log-log interpolation between neighbouring bakes):\n\n",
    );
    reach_table(&mut out, rows, |r| r.rel_rmse);
    if cpu {
        out.push_str(
            "\nThe same with the reference's noise removed (√(rel. RMSE² − noise floor²)):\n\n",
        );
        reach_table(&mut out, rows, Row::rel_rmse_noise_removed);
    }
    out.push_str(
        "\nRel. RMSE = √(mean over covered texels and RGB of (bake − reference)²) / mean(reference) \
         (`reference::compare`). Wall s = the whole bake (`BakeStats::seconds`); device s = GPU \
         timestamps of bundle raster, exchange and resolve plus the direct pass's wall time.\n",
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(bundle_res: u32, directions: u32, wall: f64, err: f64) -> Row {
        Row {
            bundle_res,
            directions,
            denoised: false,
            wall_seconds: wall,
            device_seconds: wall * 0.8,
            rel_rmse: err,
            noise_floor: 0.003,
            estimated_rel_rmse: Some(err),
        }
    }

    #[test]
    fn a_power_law_is_interpolated_exactly() {
        // e = 0.1 · t^-0.5: 5 % at t = 4, 1 % at t = 100.
        let curve: Vec<(f64, f64)> = [1.0f64, 3.0, 10.0, 30.0, 300.0]
            .iter()
            .map(|&t| (t, 0.1 * t.powf(-0.5)))
            .collect();
        for (target, t) in [(0.05, 4.0), (0.01, 100.0), (0.025, 16.0)] {
            match time_to_reach(&curve, target) {
                Reach::At(got) => assert!((got - t).abs() < 1e-9 * t, "{target}: {got} vs {t}"),
                other => panic!("{target}: {other:?}"),
            }
        }
        assert_eq!(time_to_reach(&curve, 0.001), Reach::NotReached);
        assert_eq!(time_to_reach(&curve, 0.2), Reach::ByFirst(1.0));
        assert_eq!(time_to_reach(&[], 0.2), Reach::NotReached);
    }

    #[test]
    fn the_first_crossing_counts_and_order_does_not_matter() {
        // Unsorted, and the error rises again after the crossing.
        let curve = [(10.0, 0.02), (1.0, 0.08), (100.0, 0.03)];
        let Reach::At(t) = time_to_reach(&curve, 0.04) else {
            panic!("no crossing");
        };
        // Between (1, 8 %) and (10, 2 %): halfway in log error, so halfway in log time.
        assert!((t - 10f64.sqrt()).abs() < 1e-9, "{t}");
        // An exact bake (error 0) is not a NaN: the crossing lands just after the point before.
        let Reach::At(t) = time_to_reach(&[(1.0, 0.1), (2.0, 0.0)], 0.05) else {
            panic!("no crossing");
        };
        assert!(t > 1.0 && t < 1.1, "{t}");
    }

    #[test]
    fn csv_has_a_header_and_one_line_per_bake() {
        let denoised = Row {
            denoised: true,
            ..row(256, 256, 5.5, 0.03)
        };
        let rows = [row(256, 64, 1.5, 0.12), row(256, 256, 4.25, 0.06), denoised];
        let text = csv(&rows);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 4, "{text}");
        assert_eq!(
            lines[0],
            "bundle_res,directions,denoised,wall_seconds,device_seconds,rel_rmse,reference_noise_rel_rmse,estimated_rel_rmse"
        );
        assert_eq!(
            lines[2],
            "256,256,0,4.25,3.4000000000000004,0.06,0.003,0.06"
        );
        assert!(lines[3].starts_with("256,256,1,5.5,"), "{text}");
        for line in &lines[1..] {
            let fields: Vec<f64> = line.split(',').map(|f| f.parse().unwrap()).collect();
            assert_eq!(fields.len(), 8);
        }
    }

    #[test]
    fn markdown_has_the_rows_the_reach_table_and_the_reference() {
        let denoised = |r: Row| Row {
            denoised: true,
            ..r
        };
        let rows = [
            row(256, 64, 1.0, 0.10),
            denoised(row(256, 64, 1.2, 0.06)),
            row(256, 256, 4.0, 0.05),
            denoised(row(256, 256, 4.2, 0.02)),
            row(512, 64, 2.0, 0.04),
            row(512, 256, 8.0, 0.02),
        ];
        let header = Header {
            scene: "scenes/cornell_box.gltf".into(),
            device: "llvmpipe".into(),
            seed: 1,
            light_samples: 256,
            reference: "CPU path tracer, 1024 paths per texel (seed 0)".into(),
            noise_floor: 0.003,
            texels: 1000,
            lightmaps: vec!["cornell 256×256".into()],
        };
        let md = markdown(&header, &rows);
        assert!(md.contains("CPU path tracer, 1024 paths per texel"), "{md}");
        assert!(md.contains("noise floor is 0.300 %"), "{md}");
        assert!(
            md.contains("| 256² | 64 | 1.00 | 0.800 | 10.0 % | 0.300 % |"),
            "{md}"
        );
        // 256²: 5 % reached exactly by the second bake (interpolation ends on it).
        assert!(
            md.contains("| 256² | 4.00 s | not reached | not reached |"),
            "{md}"
        );
        // 512²: its first bake is already below 5 %; 2.5 % between 2 s and 8 s.
        let t = (2f64.ln() + (0.025f64 / 0.04).ln() / 0.5f64.ln() * 4f64.ln()).exp();
        let expected = format!(
            "| 512² | ≤ 2.00 s | {} s | not reached |",
            format_seconds(t)
        );
        assert!(md.contains(&expected), "{expected}\n{md}");
        assert!(md.contains("noise removed"), "{md}");
        // The denoised bakes are a series of their own: a row each, and a reach line
        // (5 % between 1.2 s at 6 % and 4.2 s at 2 %; 2.5 % too).
        assert!(md.contains("| 256² denoised | 64 | 1.20 |"), "{md}");
        let t = |target: f64| {
            let f = (target / 0.06f64).ln() / (0.02f64 / 0.06).ln();
            format_seconds((1.2f64.ln() + f * (4.2f64 / 1.2).ln()).exp())
        };
        let expected = format!(
            "| 256² denoised | {} s | {} s | not reached |",
            t(0.05),
            t(0.025)
        );
        assert!(md.contains(&expected), "{expected}\n{md}");
    }

    #[test]
    fn analytic_reports_have_no_noise_column() {
        let mut r = row(64, 16, 1.0, 0.01);
        r.noise_floor = 0.0;
        let header = Header {
            scene: "furnace.gltf".into(),
            device: "d".into(),
            seed: 1,
            light_samples: 256,
            reference: "analytic".into(),
            noise_floor: 0.0,
            texels: 10,
            lightmaps: vec![],
        };
        let md = markdown(&header, &[r]);
        assert!(!md.contains("noise removed"), "{md}");
        assert!(md.contains("noise floor is 0."), "{md}");
        assert!(md.contains("| bundle | 5 % | 2.5 % | 1 % |"), "{md}");
    }

    #[test]
    fn numbers_keep_three_significant_digits() {
        assert_eq!(format_seconds(123.4), "123");
        assert_eq!(format_seconds(12.34), "12.3");
        assert_eq!(format_seconds(1.234), "1.23");
        assert_eq!(format_seconds(0.1234), "0.123");
        assert_eq!(format_percent(0.1234), "12.3 %");
        assert_eq!(format_percent(0.01234), "1.23 %");
        assert_eq!(format_percent(0.001234), "0.123 %");
        assert_eq!(format_percent(1.5e-8), "1.5e-6 %");
        assert_eq!(format_percent(0.0), "0 %");
    }

    #[test]
    fn the_reference_noise_comes_out_in_quadrature() {
        let mut r = row(1, 1, 1.0, 0.005);
        r.noise_floor = 0.003;
        assert!((r.rel_rmse_noise_removed() - 0.004).abs() < 1e-12);
        r.rel_rmse = 0.002;
        assert_eq!(r.rel_rmse_noise_removed(), 0.0);
    }
}
