//! Job files (`jobs/*.toml`): what to simulate. Typed (`deny_unknown_fields`), validated with
//! errors that name file, key and allowed range, and expanded into tasks in a fixed order so
//! task ids are stable:
//!
//! 1. AQS: for each amplitude (file order), for each seed (ascending) → ids 0, 1, …
//! 2. AQRD: for each ξ (file order), for each amplitude (file order, skipping exclusions), for each
//!    seed (ascending) → the following ids.
//!
//! ```toml
//! name = "paper"                      # optional, default: file stem
//! config = "../configs/paper.toml"    # relative to the job file, or a preset: "paper", "small"
//! job_seed = 0                        # base of the random streams (§10)
//! cycles = 10                         # optional: overrides [drive] cycles
//! [seeds]
//! first = 0
//! count = 30
//! [aqs]
//! amplitudes = [0.0025, 0.005]        # γmax
//! [aqrd]
//! xi = [1.0, 2.0]
//! amplitudes = [0.0025, 0.15]         # ũmax/L
//! exclude = [{ xi = 1.0, amplitudes = [0.15] }]
//! ```
//!
//! A loaded job also gives what a sweep of it writes: the file layout of its rows (or of one
//! shard's), each task's K (`Task::steps_per_amplitude`), and the provenance of a new file.

use crate::config::{from_toml, read_text, Config};
use crate::error::InputError;
use crate::store::schema::sha256_hex;
use crate::store::{Layout, Provenance};
use crate::task::{Protocol, Task};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The quick demo job and its config, embedded so `memsweep sweep` works without files.
pub const QUICK_JOB: &str = include_str!("../../jobs/quick.toml");
/// How messages and provenance name the embedded quick job.
pub const QUICK_JOB_SOURCE: &str = "jobs/quick.toml (embedded)";
/// Configs the embedded job may name, by the path written in it.
pub const EMBEDDED_CONFIGS: &[(&str, &str)] = &[
    (
        "../configs/small.toml",
        include_str!("../../configs/small.toml"),
    ),
    (
        "../configs/paper.toml",
        include_str!("../../configs/paper.toml"),
    ),
];

/// Largest seed index accepted (seed indices are u64 internally; this keeps first + count sane).
pub const MAX_SEED: u64 = 1 << 48;
/// Largest number of tasks of one job.
pub const MAX_TASKS: usize = 10_000_000;
/// Largest total number of quasistatic steps of one job (≈ 2 × 10⁵ times the study's).
pub const MAX_TOTAL_STEPS: u128 = 10_000_000_000_000;
/// Relative tolerance for duplicate amplitudes / ξ values.
const DUPLICATE_RTOL: f64 = 1e-12;

/// `[seeds]`: the seed indices `first..first + count`, one task per seed for every combination.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Seeds {
    /// The first seed index.
    pub first: u64,
    /// Number of seeds (≥ 1; first + count ≤ 2^48).
    pub count: u64,
}

/// `[aqs]`: the AQS amplitudes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AqsSpec {
    /// γmax values.
    pub amplitudes: Vec<f64>,
}

/// One entry of `[aqrd] exclude`: amplitudes left out at one ξ.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Exclusion {
    /// The ξ it applies to (one of `[aqrd] xi`).
    pub xi: f64,
    /// The ũmax/L values left out at that ξ (each one of `[aqrd] amplitudes`).
    pub amplitudes: Vec<f64>,
}

/// `[aqrd]`: the AQRD correlation lengths and amplitudes, every ξ with every amplitude but the
/// excluded ones.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AqrdSpec {
    /// Correlation lengths ξ (d).
    pub xi: Vec<f64>,
    /// ũmax/L values.
    pub amplitudes: Vec<f64>,
    /// (ξ, amplitude) combinations left out.
    #[serde(default)]
    pub exclude: Vec<Exclusion>,
}

/// A job file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Job {
    /// The job's name (default: the file stem).
    #[serde(default)]
    pub name: Option<String>,
    /// The config: a path relative to the job file, or the name of a preset
    /// ([`crate::config::PRESETS`]).
    pub config: String,
    /// Base of the random streams (§10; default 0).
    #[serde(default)]
    pub job_seed: u64,
    /// Overrides `[drive] cycles` of the config.
    #[serde(default)]
    pub cycles: Option<usize>,
    /// The seed indices.
    pub seeds: Seeds,
    /// The AQS tasks, if any.
    #[serde(default)]
    pub aqs: Option<AqsSpec>,
    /// The AQRD tasks, if any.
    #[serde(default)]
    pub aqrd: Option<AqrdSpec>,
}

/// Loads the job named on the command line, or the embedded quick job without one.
pub fn load_job(job: Option<&Path>) -> Result<LoadedJob, InputError> {
    match job {
        Some(p) => LoadedJob::load(p),
        None => LoadedJob::quick(),
    }
}

/// A validated job with its effective config and task list.
#[derive(Debug, Clone)]
pub struct LoadedJob {
    /// The job as parsed.
    pub job: Job,
    /// The job's name: its `name`, else the file stem ("quick" for the embedded job).
    pub name: String,
    /// Where the job came from (path or "embedded").
    pub source: String,
    /// The job file's text, recorded as provenance.
    pub job_text: String,
    /// The effective config (with the job's `cycles` applied).
    pub config: Config,
    /// Where the config came from (its path, or the preset's or embedded file's name).
    pub config_source: String,
    /// The tasks in id order; each one's K follows from it and the config ([`LoadedJob::k`]).
    pub tasks: Vec<Task>,
}

fn same(a: f64, b: f64) -> bool {
    (a - b).abs() <= DUPLICATE_RTOL * a.abs().max(b.abs())
}

fn check_list(source: &str, key: &str, values: &[f64], what: &str) -> Result<(), InputError> {
    if values.is_empty() {
        return Err(InputError::new(
            source,
            key,
            format!("must list at least one {what}"),
        ));
    }
    for (i, &v) in values.iter().enumerate() {
        if !(v.is_finite() && v > 0.0) {
            return Err(InputError::new(
                source,
                format!("{key}[{i}]"),
                format!(
                    "must be a finite number > 0 (got {})",
                    crate::config::num(v)
                ),
            ));
        }
        if let Some(j) = values[..i].iter().position(|&u| same(u, v)) {
            return Err(InputError::new(
                source,
                format!("{key}[{i}]"),
                format!("duplicates {key}[{j}] = {}", values[j]),
            ));
        }
    }
    Ok(())
}

impl Job {
    /// Parses the TOML text of a job (no cross-checks with the config yet).
    pub fn parse(text: &str, source: &str) -> Result<Job, InputError> {
        from_toml(source, text)
    }

    /// Canonical text (every key spelled out), hashed to recognise a job on resume.
    pub fn canonical(&self) -> String {
        toml::to_string(self).expect("a Job always serializes")
    }
}

impl LoadedJob {
    /// Loads a job file (and its config, relative to the job file's directory).
    pub fn load(path: &Path) -> Result<LoadedJob, InputError> {
        let source = path.display().to_string();
        let text = read_text(path)?;
        let job = Job::parse(&text, &source)?;
        if let Some((file, preset_text)) = crate::config::preset(&job.config) {
            let config_source = format!("{file} (preset {})", job.config);
            return Self::build(
                job,
                text,
                source,
                preset_text,
                config_source,
                default_name(path),
            );
        }
        let config_path = resolve(path, &job.config);
        let config_source = config_path.display().to_string();
        let config_text = read_text(&config_path).map_err(|e| {
            InputError::new(
                &source,
                "config",
                format!("names {}: {}", e.source, e.message),
            )
        })?;
        Self::build(
            job,
            text,
            source,
            &config_text,
            config_source,
            default_name(path),
        )
    }

    /// The embedded quick job (`memsweep sweep` without a job file).
    pub fn quick() -> Result<LoadedJob, InputError> {
        let job = Job::parse(QUICK_JOB, QUICK_JOB_SOURCE)?;
        let (cfg_path, cfg_text) = EMBEDDED_CONFIGS
            .iter()
            .find(|(p, _)| *p == job.config)
            .ok_or_else(|| {
                InputError::new(
                    QUICK_JOB_SOURCE,
                    "config",
                    format!("names '{}', which is not embedded", job.config),
                )
            })?;
        Self::build(
            job,
            QUICK_JOB.to_string(),
            QUICK_JOB_SOURCE.into(),
            cfg_text,
            format!(
                "configs/{} (embedded)",
                cfg_path.trim_start_matches("../configs/")
            ),
            "quick".into(),
        )
    }

    /// Validates a parsed job against its config (`config_text`) and expands it into tasks.
    fn build(
        job: Job,
        job_text: String,
        source: String,
        config_text: &str,
        config_source: String,
        default_name: String,
    ) -> Result<LoadedJob, InputError> {
        let mut config = Config::from_toml_str(config_text, &config_source)?;
        let src = source.as_str();
        check_header(&job, src)?;
        if let Some(c) = job.cycles {
            config.drive.cycles = c;
        }
        let count = check_protocols(&job, src)?;
        // Checked before the seed list is built: [seeds] count alone may be up to 2^48.
        let total = (count as u128) * (job.seeds.count as u128);
        if total > MAX_TASKS as u128 {
            return Err(InputError::new(src, "[seeds] count", format!("gives {total} tasks; at most {MAX_TASKS} are allowed per job (use shards or several jobs)")));
        }
        let steps = StepSources {
            job: src,
            config: &config_source,
        };
        let mut list = TaskList::new(&job);
        if let Some(aqs) = &job.aqs {
            list.add_aqs(aqs, &config, &steps)?;
        }
        if let Some(aqrd) = &job.aqrd {
            list.add_aqrd(aqrd, &config, &steps)?;
        }
        let TaskList { tasks, .. } = list;
        if tasks.is_empty() {
            return Err(InputError::new(
                src,
                "[aqrd] exclude",
                "leaves no task: every (ξ, amplitude) combination is excluded",
            ));
        }
        let ks = tasks.iter().map(|t| k_of(&config, t));
        check_total_steps(ks, config.drive.cycles, src)?;
        let name = job.name.clone().unwrap_or(default_name);
        Ok(LoadedJob {
            job,
            name,
            source,
            job_text,
            config,
            config_source,
            tasks,
        })
    }

    /// Steps per amplitude K of task i (`Task::steps_per_amplitude`).
    pub fn k(&self, i: usize) -> usize {
        k_of(&self.config, &self.tasks[i])
    }

    /// Number of quasistatic steps of task i (`drive::cycle::task_steps`).
    pub fn steps(&self, i: usize) -> u64 {
        crate::drive::cycle::task_steps(self.k(i), self.config.drive.cycles) as u64
    }

    /// Total steps of the job.
    pub fn total_steps(&self) -> u64 {
        (0..self.tasks.len()).map(|i| self.steps(i)).sum()
    }

    /// SHA-256 of the canonical job (what to simulate).
    pub fn job_hash(&self) -> String {
        sha256_hex(&self.job.canonical())
    }

    /// SHA-256 of the canonical effective config (how to simulate).
    pub fn config_hash(&self) -> String {
        sha256_hex(&self.config.to_toml())
    }

    /// The rows of the job (or of shard (i, K): the tasks with id ≡ i mod K) and their file
    /// layout.
    pub fn layout(&self, shard: Option<(u64, u64)>) -> Layout {
        let (tasks, k): (Vec<Task>, Vec<usize>) = (0..self.tasks.len())
            .filter(|&r| shard.is_none_or(|(i, kk)| self.tasks[r].id % kk == i))
            .map(|r| (self.tasks[r], self.k(r)))
            .unzip();
        Layout::new(
            tasks,
            k,
            self.config.drive.cycles,
            self.config.system.n,
            self.config.record.curve,
            self.config.record.snapshots,
        )
    }

    /// The physics warnings of the job (`input::physics_warnings` over its ξ values).
    pub fn warnings(&self) -> Vec<String> {
        crate::input::physics_warnings(&self.config, &self.xis())
    }

    /// The job's ξ values, sorted, each once.
    fn xis(&self) -> Vec<f64> {
        let mut xis: Vec<f64> = self.tasks.iter().filter_map(|t| t.xi).collect();
        xis.sort_by(f64::total_cmp);
        xis.dedup();
        xis
    }

    /// Provenance of a new file of the job (or of shard (i, K) of it), created at `created`.
    pub fn provenance(&self, shard: Option<(u64, u64)>, created: String) -> Provenance {
        Provenance {
            kind: if shard.is_some() {
                "shard".into()
            } else {
                "sweep".into()
            },
            job_name: self.name.clone(),
            job_text: self.job_text.clone(),
            config_text: self.config.to_toml(),
            job_hash: self.job_hash(),
            config_hash: self.config_hash(),
            memsweep_version: crate::VERSION.into(),
            git_commit: crate::GIT_COMMIT.into(),
            created,
            shard: shard.map_or(String::new(), |(i, k)| format!("{i}/{k}")),
            warnings: self.warnings().join("\n"),
            job_tasks: self.tasks.len() as u64,
        }
    }
}

/// Checks the job's own keys: `cycles`, `name`, `[seeds]`, and that it names a protocol.
fn check_header(job: &Job, src: &str) -> Result<(), InputError> {
    if let Some(c) = job.cycles {
        if c == 0 || c > 10_000 {
            return Err(InputError::new(
                src,
                "cycles",
                format!("must be in [1, 10000] (got {c})"),
            ));
        }
    }
    if let Some(name) = &job.name {
        if name.trim().is_empty() || name.len() > 200 {
            return Err(InputError::new(
                src,
                "name",
                "must be a non-empty string of at most 200 characters",
            ));
        }
    }
    if job.seeds.count == 0 {
        return Err(InputError::new(src, "[seeds] count", "must be ≥ 1 (got 0)"));
    }
    if job.seeds.first > MAX_SEED || job.seeds.count > MAX_SEED - job.seeds.first.min(MAX_SEED) {
        return Err(InputError::new(
            src,
            "[seeds]",
            format!(
                "first + count must be ≤ 2^48 = {MAX_SEED} (got first = {}, count = {})",
                job.seeds.first, job.seeds.count
            ),
        ));
    }
    if job.aqs.is_none() && job.aqrd.is_none() {
        return Err(InputError::whole(
            src,
            "names no protocol: add an [aqs] and/or an [aqrd] table",
        ));
    }
    Ok(())
}

/// Checks the amplitude and ξ lists and the exclusions; returns the number of (protocol, ξ,
/// amplitude) combinations before exclusions.
fn check_protocols(job: &Job, src: &str) -> Result<usize, InputError> {
    let mut count = 0usize;
    if let Some(aqs) = &job.aqs {
        check_list(src, "[aqs] amplitudes", &aqs.amplitudes, "amplitude")?;
        count += aqs.amplitudes.len();
    }
    if let Some(aqrd) = &job.aqrd {
        check_list(src, "[aqrd] xi", &aqrd.xi, "ξ")?;
        check_list(src, "[aqrd] amplitudes", &aqrd.amplitudes, "amplitude")?;
        for (i, ex) in aqrd.exclude.iter().enumerate() {
            if !aqrd.xi.iter().any(|&x| same(x, ex.xi)) {
                return Err(InputError::new(
                    src,
                    format!("[aqrd] exclude[{i}].xi"),
                    format!("= {} is not in [aqrd] xi", ex.xi),
                ));
            }
            for (j, &a) in ex.amplitudes.iter().enumerate() {
                if !aqrd.amplitudes.iter().any(|&b| same(a, b)) {
                    return Err(InputError::new(
                        src,
                        format!("[aqrd] exclude[{i}].amplitudes[{j}]"),
                        format!("= {a} is not in [aqrd] amplitudes"),
                    ));
                }
            }
        }
        count += aqrd.xi.len() * aqrd.amplitudes.len();
    }
    Ok(count)
}

/// K of a task of a loaded job, whose amplitudes were checked to be whole numbers of steps.
fn k_of(config: &Config, t: &Task) -> usize {
    t.steps_per_amplitude(config)
        .expect("a job's amplitudes are checked as its tasks are listed")
}

/// Where an amplitude's step count is checked: the job file and its config (for the message).
struct StepSources<'a> {
    job: &'a str,
    config: &'a str,
}

impl StepSources<'_> {
    /// Checks that amplitude `a` is a whole number of the protocol's steps
    /// (`Protocol::steps_per_amplitude`); an error names the job's `key` and the config's step.
    fn check(
        &self,
        protocol: Protocol,
        config: &Config,
        a: f64,
        key: String,
    ) -> Result<(), InputError> {
        match protocol.steps_per_amplitude(config, a) {
            Ok(_) => Ok(()),
            Err(m) => Err(InputError::new(
                self.job,
                key,
                format!("{m}; {}", protocol.step_in_words(config, self.config)),
            )),
        }
    }
}

/// The tasks being expanded, in id order (module docs).
struct TaskList {
    tasks: Vec<Task>,
    seeds: Vec<u64>,
    job_seed: u64,
}

impl TaskList {
    fn new(job: &Job) -> TaskList {
        TaskList {
            tasks: Vec::new(),
            seeds: (job.seeds.first..job.seeds.first + job.seeds.count).collect(),
            job_seed: job.job_seed,
        }
    }

    /// One task per seed (ascending) of this protocol, ξ and amplitude.
    fn push_seeds(&mut self, protocol: Protocol, xi: Option<f64>, amplitude: f64) {
        for &seed in &self.seeds {
            self.tasks.push(Task {
                id: self.tasks.len() as u64,
                protocol,
                xi,
                amplitude,
                seed,
                job_seed: self.job_seed,
            });
        }
    }

    /// The AQS tasks: for each amplitude (file order), for each seed.
    fn add_aqs(
        &mut self,
        aqs: &AqsSpec,
        config: &Config,
        steps: &StepSources,
    ) -> Result<(), InputError> {
        for (i, &a) in aqs.amplitudes.iter().enumerate() {
            steps.check(Protocol::Aqs, config, a, format!("[aqs] amplitudes[{i}]"))?;
            self.push_seeds(Protocol::Aqs, None, a);
        }
        Ok(())
    }

    /// The AQRD tasks: for each ξ (file order), for each amplitude (file order, skipping
    /// exclusions), for each seed.
    fn add_aqrd(
        &mut self,
        aqrd: &AqrdSpec,
        config: &Config,
        steps: &StepSources,
    ) -> Result<(), InputError> {
        for &xi in &aqrd.xi {
            for (i, &a) in aqrd.amplitudes.iter().enumerate() {
                let excluded = aqrd
                    .exclude
                    .iter()
                    .any(|ex| same(ex.xi, xi) && ex.amplitudes.iter().any(|&b| same(a, b)));
                if excluded {
                    continue;
                }
                steps.check(Protocol::Aqrd, config, a, format!("[aqrd] amplitudes[{i}]"))?;
                self.push_seeds(Protocol::Aqrd, Some(xi), a);
            }
        }
        Ok(())
    }
}

/// Bounds the job's total quasistatic steps so that step totals and file offsets never overflow
/// (u64).
fn check_total_steps(
    k: impl Iterator<Item = usize>,
    cycles: usize,
    src: &str,
) -> Result<(), InputError> {
    let total_steps: u128 = k
        .map(|kk| crate::drive::cycle::task_steps(kk, cycles))
        .sum();
    if total_steps > MAX_TOTAL_STEPS {
        return Err(InputError::new(
            src,
            "[seeds] count",
            format!("gives {total_steps} quasistatic steps in all; at most {MAX_TOTAL_STEPS:e} are allowed per job (fewer seeds, amplitudes or cycles, or several jobs)"),
        ));
    }
    Ok(())
}

fn resolve(job_path: &Path, config: &str) -> PathBuf {
    let p = Path::new(config);
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        job_path.parent().unwrap_or(Path::new(".")).join(p)
    }
}

fn default_name(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_else(|| "job".into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_job_has_the_studys_3270_tasks() {
        let j = LoadedJob::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("jobs/paper.toml"))
            .unwrap();
        // 16 AQS amplitudes + 6×16 − 3 AQRD combinations, times 30 seeds (docs/physics.md §11).
        assert_eq!(j.tasks.len(), (16 + 6 * 16 - 3) * 30);
        assert_eq!(j.tasks.len(), 3270);
        // Ids are the positions in the list.
        assert!(j.tasks.iter().enumerate().all(|(i, t)| t.id == i as u64));
        // The first AQRD task follows the 16 × 30 AQS tasks.
        assert_eq!(j.tasks[480].protocol, Protocol::Aqrd);
        assert_eq!(j.tasks[479].protocol, Protocol::Aqs);
        // ũmax/L = 0.15 is omitted at ξ = 1, 2, 9.5 and present at 3.5, 5.5, 7.5.
        for (xi, present) in [
            (1.0, false),
            (2.0, false),
            (3.5, true),
            (5.5, true),
            (7.5, true),
            (9.5, false),
        ] {
            let n = j
                .tasks
                .iter()
                .filter(|t| t.xi == Some(xi) && same(t.amplitude, 0.15))
                .count();
            assert_eq!(n, if present { 30 } else { 0 }, "ξ = {xi}");
        }
    }

    #[test]
    fn quick_job_is_embedded_and_valid() {
        let j = LoadedJob::quick().unwrap();
        assert!(!j.tasks.is_empty());
        assert_eq!(j.name, "quick");
    }
}
