//! Progress of a bake's direction loop on stderr: a bar on a terminal, and where no terminal
//! is (CI, a job scheduler's log), a plain line every few seconds, so a long bake of a big
//! model says how far it is instead of nothing until the end.

use std::io::IsTerminal;
use std::time::{Duration, Instant};

/// Seconds between plain progress lines; `BUNDLEBAKE_PROGRESS_SECONDS` overrides it.
const LINE_INTERVAL_SECONDS: f64 = 5.0;

pub enum Progress {
    Bar(indicatif::ProgressBar),
    Lines {
        start: Instant,
        last: Option<Instant>,
        interval: Duration,
        /// The bake's `--time-budget`, which caps the time left.
        budget: Option<f64>,
    },
}

impl Progress {
    /// A bar when stderr is a terminal, else periodic lines; `budget`: the bake's time
    /// budget in seconds, if any.
    pub fn new(total: u32, budget: Option<f64>) -> Self {
        if std::io::stderr().is_terminal() {
            let bar = indicatif::ProgressBar::new(total as u64);
            bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "{bar:40} {pos}/{len} directions, {elapsed} elapsed, ~{eta} left",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            return Self::Bar(bar);
        }
        let seconds = std::env::var("BUNDLEBAKE_PROGRESS_SECONDS")
            .ok()
            .and_then(|s| s.parse::<f64>().ok())
            .filter(|s| s.is_finite() && *s >= 0.0)
            .unwrap_or(LINE_INTERVAL_SECONDS);
        Self::Lines {
            start: Instant::now(),
            last: None,
            interval: Duration::from_secs_f64(seconds),
            budget,
        }
    }

    /// `done` of `total` directions are finished.
    pub fn update(&mut self, done: u32, total: u32) {
        match self {
            Self::Bar(bar) => bar.set_position(done as u64),
            Self::Lines {
                start,
                last,
                interval,
                budget,
            } => {
                let now = Instant::now();
                let due = last.map_or(now - *start >= *interval, |l| now - l >= *interval);
                if due || done == total {
                    *last = Some(now);
                    let elapsed = (now - *start).as_secs_f64();
                    eprintln!("{}", line(done, total, elapsed, *budget));
                }
            }
        }
    }

    pub fn finish(self) {
        if let Self::Bar(bar) = self {
            bar.finish_and_clear();
        }
    }
}

/// "312/1024 directions (30 %), 41 s elapsed, ~94 s left" (the rate so far, or what is left
/// of `budget` when that is less; the last line says "done").
fn line(done: u32, total: u32, elapsed: f64, budget: Option<f64>) -> String {
    let percent = 100.0 * done as f64 / total.max(1) as f64;
    let head = format!("{done}/{total} directions ({percent:.0} %), {elapsed:.0} s elapsed");
    if done >= total {
        return format!("{head}, done");
    }
    if done == 0 {
        return head;
    }
    let at_this_rate = elapsed / done as f64 * (total - done) as f64;
    let left = budget.map_or(at_this_rate, |b| at_this_rate.min((b - elapsed).max(0.0)));
    format!("{head}, ~{left:.0} s left")
}

#[cfg(test)]
mod tests {
    use super::line;

    #[test]
    fn lines_say_how_far_and_how_long() {
        assert_eq!(
            line(256, 1024, 40.0, None),
            "256/1024 directions (25 %), 40 s elapsed, ~120 s left"
        );
        assert_eq!(
            line(1024, 1024, 160.2, None),
            "1024/1024 directions (100 %), 160 s elapsed, done"
        );
        assert_eq!(line(0, 8, 0.0, None), "0/8 directions (0 %), 0 s elapsed");
    }

    /// A bake with a time budget and no direction count runs up to 2^20 directions: the
    /// time left is what the budget leaves, not 2^20 directions at this rate.
    #[test]
    fn a_budget_caps_the_time_left() {
        assert_eq!(
            line(2048, 1 << 20, 5.0, Some(20.0)),
            "2048/1048576 directions (0 %), 5 s elapsed, ~15 s left"
        );
        assert_eq!(
            line(256, 1024, 40.0, Some(1000.0)),
            "256/1024 directions (25 %), 40 s elapsed, ~120 s left"
        );
    }
}
