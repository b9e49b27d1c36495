//! Progress of a sweep on rank 0: an indicatif bar (done/failed/total, throughput, ETA) on a
//! terminal, plain log lines otherwise (SLURM logs), nothing with `--quiet`. It also owns how the
//! sweep writes a line to stderr ([`log`]): as is on a terminal; otherwise (a batch job's log)
//! each line prefixed with the UTC time, RFC 3339 to the second (`2026-03-01T12:00:00Z …`), so a
//! log says when each task ended and when a stop came; and that time itself ([`utc_now`]), which
//! also dates a file's provenance and the names of files moved aside.
//!
//! The ETA is weighted by work, not by task count: tasks differ in length by the number of
//! quasistatic steps (100× between the smallest and the largest amplitude of a study) and run
//! longest first, so a count-based estimate starts far too pessimistic. ETA = (steps left) ×
//! (wall time so far) / (steps finished in this run); the ranks' parallelism is in the wall time.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::time::{Instant, SystemTime};

/// Current UTC time as RFC 3339 to the second, e.g. `2026-12-17T12:34:56Z` (provenance, log
/// lines, names of files moved aside; never part of a result).
pub fn utc_now() -> String {
    humantime::format_rfc3339_seconds(SystemTime::now()).to_string()
}

/// Writes `msg` to stderr as a log line of the sweep (module doc): time-stamped unless stderr is
/// a terminal.
pub fn log(msg: &str) {
    eprintln!(
        "{}",
        stamped(msg, std::io::stderr().is_terminal(), SystemTime::now())
    );
}

/// `msg` as [`log`] writes it: unchanged on a terminal (`tty`), else every line of it prefixed
/// with `now` in RFC 3339 UTC to the second and a space.
pub fn stamped(msg: &str, tty: bool, now: SystemTime) -> String {
    if tty {
        return msg.to_string();
    }
    let at = humantime::format_rfc3339_seconds(now);
    msg.split('\n')
        .map(|l| format!("{at} {l}"))
        .collect::<Vec<_>>()
        .join("\n")
}

/// The progress display of rank 0 (module doc): a bar on a terminal, log lines otherwise,
/// nothing when quiet.
pub struct Progress {
    bar: Option<ProgressBar>,
    log: bool,
    total: usize,
    done: usize,
    failed: usize,
    start: Instant,
    already: usize,
    /// Quasistatic steps of the tasks to run in this run, and of those finished so far.
    steps_to_run: u64,
    steps_finished: u64,
}

impl Progress {
    /// `total` = tasks of this file, `already` = finished before this run (resume),
    /// `steps_to_run` = quasistatic steps of the tasks this run will run.
    pub fn new(total: usize, already: usize, steps_to_run: u64, quiet: bool) -> Progress {
        let tty = std::io::stderr().is_terminal();
        let bar = if !quiet && tty {
            let b = ProgressBar::with_draw_target(Some(total as u64), ProgressDrawTarget::stderr());
            b.set_style(
                ProgressStyle::with_template(
                    "{spinner} [{elapsed_precise}] [{bar:30}] {pos}/{len} tasks {msg}",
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
            steps_to_run,
            steps_finished: 0,
        }
    }

    fn rate(&self) -> f64 {
        let n = (self.done + self.failed).saturating_sub(self.already);
        n as f64 / self.start.elapsed().as_secs_f64().max(1e-9)
    }

    /// Seconds left by the work-weighted estimate (module doc); NaN before any step finished.
    pub fn eta(&self) -> f64 {
        self.eta_after(self.start.elapsed().as_secs_f64())
    }

    /// The estimate after `elapsed` seconds of this run.
    fn eta_after(&self, elapsed: f64) -> f64 {
        if self.steps_finished == 0 {
            return f64::NAN;
        }
        let left = self.steps_to_run.saturating_sub(self.steps_finished) as f64;
        left * elapsed / self.steps_finished as f64
    }

    /// One finished task of `steps` quasistatic steps (`label` describes it; `error` for a
    /// failure).
    pub fn finished(&mut self, label: &str, steps: u64, wall: f64, error: Option<&str>) {
        if error.is_none() {
            self.done += 1;
        } else {
            self.failed += 1;
        }
        self.steps_finished += steps;
        let rate = self.rate();
        let eta = self.eta();
        if let Some(b) = &self.bar {
            b.set_position((self.done + self.failed) as u64);
            b.set_message(format!(
                "({} done, {} failed, {:.2}/min) ETA {}",
                self.done,
                self.failed,
                rate * 60.0,
                fmt_secs(eta)
            ));
            if let Some(e) = error {
                b.println(format!("failed: {label}: {e}"));
            }
        } else if self.log {
            let status = match error {
                None => format!("done in {wall:.1} s"),
                Some(e) => format!("FAILED after {wall:.1} s: {e}"),
            };
            log(&format!(
                "[{}/{} done, {} failed, {:.2} tasks/min, ETA {}] {label}: {status}",
                self.done,
                self.total,
                self.failed,
                rate * 60.0,
                fmt_secs(eta)
            ));
        }
    }

    /// A plain message (kept out of the bar's way).
    pub fn note(&self, msg: &str) {
        match &self.bar {
            Some(b) => b.println(msg),
            None => log(msg),
        }
    }

    /// Ends the display: clears the bar (on a terminal; log lines need no ending).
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_now_is_rfc3339_shaped() {
        let s = utc_now();
        assert_eq!(s.len(), 20);
        assert!(s.starts_with("20") && s.ends_with('Z') && &s[10..11] == "T");
    }

    /// Work-weighted: one long task of 3 000 steps done out of 4 000 after 600 s leaves 200 s,
    /// whatever the task count (a count-based estimate would say 3 × 600 s for 3 of 4 tasks
    /// left); nothing finished: no estimate.
    #[test]
    fn eta_is_weighted_by_steps() {
        let mut p = Progress::new(4, 0, 4000, true);
        assert!(p.eta_after(10.0).is_nan());
        p.finished("long", 3000, 600.0, None);
        assert_eq!(p.eta_after(600.0), 200.0);
        p.finished("short", 400, 60.0, Some("failed"));
        assert_eq!((p.done, p.failed), (1, 1));
        assert_eq!(p.eta_after(680.0), 600.0 * 680.0 / 3400.0);
    }

    /// Off a terminal every line of a message gets the UTC time, RFC 3339 to the second; on a
    /// terminal the message is unchanged.
    #[test]
    fn log_lines_are_stamped_off_a_terminal() {
        let t = std::time::UNIX_EPOCH + std::time::Duration::from_millis(1_772_366_400_250);
        assert_eq!(
            stamped("task 3: done\nsecond line", false, t),
            "2026-03-01T12:00:00Z task 3: done\n2026-03-01T12:00:00Z second line"
        );
        assert_eq!(stamped("task 3: done", true, t), "task 3: done");
    }
}
