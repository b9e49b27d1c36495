//! Progress of a sweep on rank 0: an indicatif bar (done/failed/total, throughput, ETA) on a
//! terminal, plain log lines otherwise (SLURM logs), nothing with `--quiet`.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::time::Instant;

pub struct Progress {
    bar: Option<ProgressBar>,
    log: bool,
    total: usize,
    done: usize,
    failed: usize,
    start: Instant,
    already: usize,
}

impl Progress {
    /// `total` = tasks of this file, `already` = finished before this run (resume).
    pub fn new(total: usize, already: usize, quiet: bool) -> Progress {
        let tty = std::io::stderr().is_terminal();
        let bar = if !quiet && tty {
            let b = ProgressBar::with_draw_target(Some(total as u64), ProgressDrawTarget::stderr());
            b.set_style(
                ProgressStyle::with_template(
                    "{spinner} [{elapsed_precise}] [{bar:30}] {pos}/{len} tasks {msg} ETA {eta}",
                )
                .expect("valid template")
                .progress_chars("=> "),
            );
            b.set_position(already as u64);
            b.reset_eta();
            Some(b)
        } else {
            None
        };
        Progress {
            bar,
            log: !quiet && !tty,
            total,
            done: already,
            failed: 0,
            start: Instant::now(),
            already,
        }
    }

    fn rate(&self) -> f64 {
        let n = (self.done + self.failed).saturating_sub(self.already);
        n as f64 / self.start.elapsed().as_secs_f64().max(1e-9)
    }

    /// One finished task (`label` describes it; `error` for a failure).
    pub fn finished(&mut self, label: &str, ok: bool, wall: f64, error: Option<&str>) {
        if ok {
            self.done += 1;
        } else {
            self.failed += 1;
        }
        let rate = self.rate();
        let left = self.total.saturating_sub(self.done + self.failed);
        let eta = if rate > 0.0 {
            left as f64 / rate
        } else {
            f64::NAN
        };
        if let Some(b) = &self.bar {
            b.set_position((self.done + self.failed) as u64);
            b.set_message(format!(
                "({} done, {} failed, {:.2}/min)",
                self.done,
                self.failed,
                rate * 60.0
            ));
            if let Some(e) = error {
                b.println(format!("failed: {label}: {e}"));
            }
        } else if self.log {
            let status = match error {
                None => format!("done in {wall:.1} s"),
                Some(e) => format!("FAILED after {wall:.1} s: {e}"),
            };
            eprintln!(
                "[{}/{} done, {} failed, {:.2} tasks/min, ETA {}] {label}: {status}",
                self.done,
                self.total,
                self.failed,
                rate * 60.0,
                fmt_secs(eta)
            );
        }
    }

    /// A plain message (kept out of the bar's way).
    pub fn note(&self, msg: &str) {
        match &self.bar {
            Some(b) => b.println(msg),
            None => eprintln!("{msg}"),
        }
    }

    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

/// A duration in words for the log lines ("4 minutes"; "?" while no estimate exists), as
/// indicatif writes it.
pub fn fmt_secs(s: f64) -> String {
    if !s.is_finite() || s < 0.0 {
        return "?".into();
    }
    indicatif::HumanDuration(std::time::Duration::from_secs_f64(s)).to_string()
}
