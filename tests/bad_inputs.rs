//! The bad-input corpus through the real binary: every bad config (`tests/config/bad/*.toml`,
//! via `memsweep run --config`), every bad job (`tests/job/bad/*.toml`, via `memsweep sweep` and
//! `memsweep plan`) and a table of bad command lines and output files must
//!
//! - exit with code 2 (bad input),
//! - print the error annotated in the case (a corpus file's first line `# error: <substring>`),
//!   which names the key and what is allowed, and name the file at fault (the case file itself,
//!   or the one a `# file: NAME` line names, e.g. the bad config a job refers to),
//! - not panic (stderr never contains "panicked"),
//! - change nothing: every file under the test's temporary directory (which holds a copy of the
//!   corpus and the existing outputs the cases point at) has the same SHA-256 before and after,
//!   and no file appears or disappears.
//!
//! A job file may say `# commands: sweep` when only `sweep` must refuse it (the per-task memory
//! check compares with this machine's memory; `plan` may run elsewhere and only reports it).

mod common;
use common::memsweep_bin;
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

fn manifest() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let p = e.path();
        if p.is_dir() {
            copy_dir(&p, &to.join(e.file_name()));
        } else {
            std::fs::copy(&p, to.join(e.file_name())).unwrap();
        }
    }
}

/// A temporary directory with the corpus at the same relative paths as in the repository
/// (`tests/config/bad`, `tests/job/bad`, `tests/configs`), the working directory of every case.
fn workspace() -> tempfile::TempDir {
    let d = tempfile::tempdir().expect("temp dir");
    for sub in ["tests/config/bad", "tests/job/bad", "tests/configs"] {
        copy_dir(&manifest().join(sub), &d.path().join(sub));
    }
    d
}

/// Path → SHA-256 of every file under `dir` (directories as entries of their own).
fn hashes(dir: &Path) -> BTreeMap<PathBuf, String> {
    fn walk(root: &Path, dir: &Path, out: &mut BTreeMap<PathBuf, String>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            let rel = p.strip_prefix(root).unwrap().to_path_buf();
            let meta = std::fs::symlink_metadata(&p).unwrap();
            if meta.is_dir() {
                out.insert(rel, "dir".into());
                walk(root, &p, out);
            } else {
                let bytes = std::fs::read(&p).unwrap_or_default();
                let h = Sha256::digest(&bytes);
                let hex: String = h.iter().map(|b| format!("{b:02x}")).collect();
                out.insert(rel, format!("{hex} mode {:o}", meta_mode(&meta)));
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

fn meta_mode(m: &std::fs::Metadata) -> u32 {
    use std::os::unix::fs::PermissionsExt;
    m.permissions().mode()
}

/// A corpus file's annotations: (expected stderr substring, file that must be named, commands).
struct Annotations {
    error: String,
    file: String,
    commands: Option<String>,
}

fn annotations(path: &Path) -> Annotations {
    let bytes = std::fs::read(path).unwrap();
    let text = String::from_utf8_lossy(&bytes);
    let mut error = None;
    let mut file = path.file_name().unwrap().to_string_lossy().to_string();
    let mut commands = None;
    for line in text.lines().take_while(|l| l.starts_with('#')) {
        if let Some(e) = line.strip_prefix("# error: ") {
            error = Some(e.trim_end().to_string());
        } else if let Some(f) = line.strip_prefix("# file: ") {
            file = f.trim().to_string();
        } else if let Some(c) = line.strip_prefix("# commands: ") {
            commands = Some(c.trim().to_string());
        }
    }
    Annotations {
        error: error.unwrap_or_else(|| panic!("{} has no '# error: ' line", path.display())),
        file,
        commands,
    }
}

/// Runs one case in `dir` and checks the four promises; returns the failure text if any.
fn check_case(dir: &Path, name: &str, args: &[String], expect: &str, names: &str) -> Vec<String> {
    let before = hashes(dir);
    let out = Command::new(memsweep_bin())
        .current_dir(dir)
        .args(args)
        .env("HDF5_USE_FILE_LOCKING", "FALSE")
        .output()
        .expect("memsweep starts");
    let after = hashes(dir);
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    let mut problems = Vec::new();
    let label = format!("{name} (memsweep {})", args.join(" "));
    if out.status.code() != Some(2) {
        problems.push(format!(
            "{label}: exit {:?}, want 2; stderr: {stderr}",
            out.status.code()
        ));
    }
    if !stderr.contains(expect) {
        problems.push(format!(
            "{label}: stderr lacks {expect:?}; stderr: {stderr}"
        ));
    }
    if !names.is_empty() && !stderr.contains(names) {
        problems.push(format!(
            "{label}: stderr does not name {names}; stderr: {stderr}"
        ));
    }
    if stderr.contains("panicked") {
        problems.push(format!("{label}: panicked: {stderr}"));
    }
    if before != after {
        let changed: Vec<_> = before
            .keys()
            .chain(after.keys())
            .filter(|k| before.get(*k) != after.get(*k))
            .collect();
        problems.push(format!("{label}: files changed: {changed:?}"));
    }
    problems
}

fn corpus(sub: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(manifest().join(sub))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    v.sort();
    v
}

fn s(v: &[&str]) -> Vec<String> {
    v.iter().map(|x| x.to_string()).collect()
}

#[track_caller]
fn report(problems: Vec<String>, cases: usize) {
    assert!(
        problems.is_empty(),
        "{} of {cases} checks failed:\n{}",
        problems.len(),
        problems.join("\n")
    );
}

/// The checker itself: a command that succeeds and writes a file breaks three promises.
#[test]
fn the_checker_sees_a_wrong_exit_code_and_a_written_file() {
    let d = workspace();
    let args = s(&[
        "run",
        "--config",
        "tests/configs/tiny.toml",
        "--protocol",
        "aqs",
        "--amplitude",
        "0.001",
        "-o",
        "written.h5",
        "-q",
    ]);
    let problems = check_case(d.path(), "a valid run", &args, "no such text", "");
    assert_eq!(problems.len(), 3, "{problems:?}");
    assert!(
        problems[0].contains("exit Some(0), want 2"),
        "{}",
        problems[0]
    );
    assert!(problems[1].contains("stderr lacks"), "{}", problems[1]);
    assert!(
        problems[2].contains("files changed: [\"written.h5\"]"),
        "{}",
        problems[2]
    );
}

#[test]
fn the_corpus_has_at_least_30_annotated_cases() {
    let configs = corpus("tests/config/bad");
    let jobs = corpus("tests/job/bad");
    for p in configs.iter().chain(&jobs) {
        let a = annotations(p);
        assert!(a.error.len() >= 10, "{}: annotation too vague", p.display());
    }
    assert!(configs.len() >= 30, "{} bad configs", configs.len());
    assert!(jobs.len() >= 30, "{} bad jobs", jobs.len());
}

#[test]
fn every_bad_config_is_refused_by_run() {
    let d = workspace();
    let mut problems = Vec::new();
    let configs = corpus("tests/config/bad");
    for p in &configs {
        let a = annotations(p);
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        let rel = format!("tests/config/bad/{name}");
        let args = s(&[
            "run",
            "--config",
            &rel,
            "--protocol",
            "aqs",
            "--amplitude",
            "0.001",
            "-o",
            "out.h5",
            "-q",
        ]);
        problems.extend(check_case(d.path(), &name, &args, &a.error, &a.file));
    }
    report(problems, configs.len());
}

#[test]
fn every_bad_job_is_refused_by_sweep_and_plan() {
    let d = workspace();
    let mut problems = Vec::new();
    let jobs = corpus("tests/job/bad");
    for p in &jobs {
        let a = annotations(p);
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        let rel = format!("tests/job/bad/{name}");
        let commands = a.commands.as_deref().unwrap_or("sweep plan");
        if commands.contains("sweep") {
            let args = s(&["sweep", &rel, "-o", "out.h5", "-q"]);
            problems.extend(check_case(d.path(), &name, &args, &a.error, &a.file));
        }
        if commands.contains("plan") {
            let args = s(&["plan", &rel]);
            problems.extend(check_case(d.path(), &name, &args, &a.error, &a.file));
        }
    }
    report(problems, jobs.len());
}

/// The job `sweep` refuses for its memory is reported by `plan`, which may run on another
/// machine than the sweep: exit 0 and the estimate with the comparison to this machine.
#[test]
fn plan_reports_the_memory_per_task() {
    let d = workspace();
    let out = Command::new(memsweep_bin())
        .current_dir(d.path())
        .args(["plan", "tests/job/bad/memory.toml"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // 28 B per step × (1 + K (1 + 4T)) with K = 2e7, T = 1e4: 2.24006e13 B = 20.37 TiB (the
    // curve dominates; binary units, as indicatif writes them).
    assert!(
        text.contains("memory per task: at least 20.37 TiB (largest task); more than the"),
        "{text}"
    );
}

/// Small valid inputs and existing outputs for the command-line cases.
fn cli_workspace() -> tempfile::TempDir {
    let d = workspace();
    let p = d.path();
    let job = |name: &str, count: u32| {
        std::fs::write(
            p.join(name),
            format!("config = \"tests/configs/tiny.toml\"\njob_seed = 3\n[seeds]\nfirst = 0\ncount = {count}\n[aqs]\namplitudes = [0.001]\n"),
        )
        .unwrap();
    };
    job("one.toml", 1);
    job("two.toml", 2);
    // Another amplitude: the finished task of one.toml is not a task of it.
    std::fs::write(
        p.join("elsewhere.toml"),
        "config = \"tests/configs/tiny.toml\"\njob_seed = 3\n[seeds]\nfirst = 0\ncount = 1\n[aqs]\namplitudes = [0.003]\n",
    )
    .unwrap();
    let ok = |args: &[&str]| {
        let out = Command::new(memsweep_bin())
            .current_dir(p)
            .args(args)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "setup {args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    ok(&["sweep", "one.toml", "-o", "other.h5", "-q"]);
    ok(&[
        "sweep", "two.toml", "--shard", "0/2", "-o", "shard.h5", "-q",
    ]);
    ok(&[
        "run",
        "--config",
        "tests/configs/tiny.toml",
        "--protocol",
        "aqs",
        "--amplitude",
        "0.001",
        "-o",
        "run.h5",
        "-q",
    ]);
    let other = std::fs::read(p.join("other.h5")).unwrap();
    std::fs::write(p.join("truncated.h5"), &other[..other.len() / 2]).unwrap();
    std::fs::write(p.join("garbage.h5"), "this is not an HDF5 file\n").unwrap();
    std::fs::write(p.join("existing.h5"), "an existing output\n").unwrap();
    std::fs::write(p.join("initial.txt"), "N 4\nL abc\n").unwrap();
    // Extended XYZ as far as the format test reads it (a count, then a Lattice= line).
    std::fs::write(
        p.join("state.xyz"),
        "2\nLattice=\"9 0 0 0 9 0 0 0 1\" Properties=species:S:1:pos:R:3\n",
    )
    .unwrap();
    // A text state of the config's N in another box (L = 9 instead of 8.849…).
    let mut other_box = String::from("N 64\nL 9.0\ngamma 0.0\n");
    for i in 0..64 {
        let r = if i < 32 { 0.5 } else { 0.7 };
        other_box += &format!("{} {} {r}\n", (i % 8) as f64 * 1.1, (i / 8) as f64 * 1.1);
    }
    std::fs::write(p.join("other_box.txt"), other_box).unwrap();
    std::fs::create_dir(p.join("adir")).unwrap();
    // An HDF5 file of another program.
    let f = hdf5::File::create(p.join("foreign.h5")).unwrap();
    f.new_dataset::<f64>().shape(3).create("x").unwrap();
    drop(f);
    d
}

/// A command-line case: (name, arguments, stderr substring, file that must be named or "").
type Case = (&'static str, Vec<String>, &'static str, &'static str);

/// `memsweep run` of the tiny AQS task with `extra` (an --amplitude and -o of its own replace
/// the defaults 0.001 and out.h5).
fn run(extra: &[&str]) -> Vec<String> {
    let mut v = s(&[
        "run",
        "--config",
        "tests/configs/tiny.toml",
        "--protocol",
        "aqs",
        "-q",
    ]);
    if !extra.iter().any(|a| a.starts_with("--amplitude")) {
        v.extend(s(&["--amplitude", "0.001"]));
    }
    v.extend(s(extra));
    if !extra.contains(&"-o") {
        v.extend(s(&["-o", "out.h5"]));
    }
    v
}

/// `memsweep run` of the tiny AQRD task with `extra`.
fn run_aqrd(extra: &[&str]) -> Vec<String> {
    let mut v = s(&[
        "run",
        "--config",
        "tests/configs/tiny.toml",
        "--protocol",
        "aqrd",
        "--amplitude",
        "0.001",
        "-q",
        "-o",
        "out.h5",
    ]);
    v.extend(s(extra));
    v
}

/// `memsweep sweep two.toml` with `extra` (-o out.h5 unless given).
fn sweep(extra: &[&str]) -> Vec<String> {
    let mut v = s(&["sweep", "two.toml", "-q"]);
    v.extend(s(extra));
    if !extra.contains(&"-o") {
        v.extend(s(&["-o", "out.h5"]));
    }
    v
}

/// `memsweep run` arguments out of range or of the wrong type.
fn run_argument_cases() -> Vec<Case> {
    vec![
        (
            "run without --protocol",
            s(&["run", "--amplitude", "0.001", "-o", "out.h5"]),
            "the following required arguments were not provided",
            "--protocol",
        ),
        (
            "run --protocol of another name",
            s(&["run", "--protocol", "aqx", "--amplitude", "0.001", "-o", "out.h5"]),
            "invalid value 'aqx' for '--protocol <PROTOCOL>'",
            "",
        ),
        (
            "run --amplitude not a number",
            run(&["--amplitude", "abc"]),
            "invalid value 'abc' for '--amplitude <AMPLITUDE>'",
            "",
        ),
        (
            "run --amplitude not a multiple of the step",
            run(&["--amplitude", "0.00015"]),
            "command line: --amplitude must be a whole multiple of the step 0.0005 (got 0.00015 = 0.300000 steps); the step is [drive] strain_step = 0.0005 in tests/configs/tiny.toml",
            "",
        ),
        (
            "run --amplitude negative",
            run(&["--amplitude=-0.001"]),
            "--amplitude must be a finite number > 0 (got -0.001)",
            "",
        ),
        (
            "run --amplitude NaN",
            run(&["--amplitude", "NaN"]),
            "--amplitude must be a finite number > 0 (got NaN)",
            "",
        ),
        (
            "run aqrd without --xi",
            run_aqrd(&[]),
            "command line: --xi is required for --protocol aqrd",
            "",
        ),
        (
            "run --xi 0",
            run_aqrd(&["--xi", "0"]),
            "command line: --xi must be a finite number in (0, 1e4] (got 0)",
            "",
        ),
        (
            "run --xi NaN",
            run_aqrd(&["--xi", "NaN"]),
            "--xi must be a finite number in (0, 1e4] (got NaN)",
            "",
        ),
        (
            "run aqs with --xi",
            run(&["--xi", "2"]),
            "command line: --xi only applies to --protocol aqrd",
            "",
        ),
        (
            "run --cycles 0",
            run(&["--cycles", "0"]),
            "command line: --cycles must be in [1, 10000] (got 0)",
            "",
        ),
        (
            "run --seed negative",
            run(&["--seed=-1"]),
            "invalid value '-1' for '--seed <SEED>'",
            "",
        ),
        (
            "run --seed beyond u64",
            run(&["--seed", "18446744073709551616"]),
            "invalid value '18446744073709551616' for '--seed <SEED>'",
            "",
        ),
    ]
}

/// `memsweep run` with a config or output that cannot be used.
fn run_file_cases() -> Vec<Case> {
    vec![
        (
            "run --config missing",
            s(&["run", "--config", "nope.toml", "--protocol", "aqs", "--amplitude", "0.001", "-o", "out.h5"]),
            "nope.toml: no such file",
            "",
        ),
        (
            "run --config a directory",
            s(&["run", "--config", "adir", "--protocol", "aqs", "--amplitude", "0.001", "-o", "out.h5"]),
            "adir: cannot be read: Is a directory",
            "",
        ),
        (
            "run -o an existing file",
            run(&["-o", "existing.h5"]),
            "existing.h5: -o already exists; memsweep run never overwrites an output without --force (nothing was changed)",
            "",
        ),
        (
            "run -o in a missing directory",
            run(&["-o", "nodir/out.h5"]),
            "nodir/out.h5: -o cannot be written: directory 'nodir' does not exist",
            "",
        ),
        (
            "run -o a directory",
            run(&["-o", "adir"]),
            "adir: -o is a directory; give a file name",
            "",
        ),
    ]
}

/// `memsweep run --initial` with states that cannot be used.
fn run_initial_cases() -> Vec<Case> {
    vec![
        (
            "run --initial missing",
            run(&["--initial", "nope.txt"]),
            "nope.txt: no such file",
            "",
        ),
        (
            "run --initial a bad text file",
            run(&["--initial", "initial.txt"]),
            "initial.txt: line 2 L must be a finite number (got 'abc')",
            "",
        ),
        (
            "run --initial a truncated HDF5 file",
            run(&["--initial", "truncated.h5"]),
            "truncated.h5: is not a readable HDF5 file (truncated, damaged, or not HDF5",
            "",
        ),
        (
            "run --initial-row beyond the rows",
            run(&["--initial", "run.h5", "--initial-row", "3"]),
            "command line: --initial-row must be < 1 (rows of run.h5; got 3)",
            "",
        ),
        (
            "run --initial-snapshot beyond the cycles",
            run(&["--initial", "run.h5", "--initial-snapshot", "7"]),
            "command line: --initial-snapshot must be 'initial' or a cycle index in [0, 2] (got '7')",
            "",
        ),
        (
            "run --initial-snapshot with a text state",
            run(&["--initial", "initial.txt", "--initial-snapshot", "2"]),
            "command line: --initial-snapshot applies to a memsweep .h5 state only; initial.txt is a text state",
            "",
        ),
        (
            "run --initial-row with an extended-XYZ state",
            run(&["--initial", "state.xyz", "--initial-row", "1"]),
            "command line: --initial-row applies to a memsweep .h5 state only; state.xyz is extended XYZ",
            "",
        ),
        (
            "run --initial-row without --initial",
            run(&["--initial-row", "1"]),
            "command line: --initial-row applies only with --initial FILE.h5",
            "",
        ),
        (
            "run --initial a state in another box",
            run(&["--initial", "other_box.txt"]),
            "other_box.txt: L is 9 (φ = 0.918",
            "",
        ),
    ]
}

/// `memsweep sweep` with a missing job or bad --shard/--grace.
fn sweep_argument_cases() -> Vec<Case> {
    vec![
        (
            "sweep of a missing job",
            s(&["sweep", "nope.toml", "-o", "out.h5"]),
            "nope.toml: no such file",
            "",
        ),
        (
            "sweep --shard K = 0",
            sweep(&["--shard", "0/0"]),
            "command line: --shard must be i/K with 0 ≤ i < K, e.g. 0/4 (got '0/0')",
            "",
        ),
        (
            "sweep --shard i = K",
            sweep(&["--shard", "3/3"]),
            "--shard must be i/K with 0 ≤ i < K, e.g. 0/4 (got '3/3')",
            "",
        ),
        (
            "sweep --shard not i/K",
            sweep(&["--shard", "half"]),
            "--shard must be i/K with 0 ≤ i < K, e.g. 0/4 (got 'half')",
            "",
        ),
        (
            "sweep --shard selecting no task",
            sweep(&["--shard", "2/3"]),
            "command line: --shard selects no task of the 2 tasks of job 'two'",
            "",
        ),
        (
            "sweep --grace negative",
            sweep(&["--grace=-1"]),
            "command line: --grace must be ≥ 0 seconds (got -1)",
            "",
        ),
        (
            "sweep --grace NaN",
            sweep(&["--grace", "NaN"]),
            "--grace must be ≥ 0 seconds (got NaN)",
            "",
        ),
    ]
}

/// `memsweep sweep -o` a file it must not resume or cannot write.
fn sweep_output_cases() -> Vec<Case> {
    vec![
        (
            "sweep -o a file of another job that it cannot grow into",
            s(&["sweep", "elsewhere.toml", "-q", "-o", "other.h5"]),
            "other.h5: cannot be resumed: other.h5 belongs to another job ('one', job hash",
            "",
        ),
        (
            "sweep -o a shard file without --shard",
            sweep(&["-o", "shard.h5"]),
            "shard.h5: cannot be resumed: shard.h5 holds shard '0/2' but this run is shard ''",
            "",
        ),
        (
            "sweep -o a run file",
            s(&["sweep", "one.toml", "-q", "-o", "run.h5"]),
            "run.h5: cannot be resumed: run.h5 belongs to another job ('run',",
            "",
        ),
        (
            "sweep -o a truncated file",
            sweep(&["-o", "truncated.h5"]),
            "truncated.h5: cannot be resumed: it is not a readable HDF5 file (truncated, damaged, or not HDF5: ",
            "",
        ),
        (
            "sweep -o a file that is not HDF5",
            sweep(&["-o", "garbage.h5"]),
            "garbage.h5: cannot be resumed: it is not a readable HDF5 file (truncated, damaged, or not HDF5: ",
            "",
        ),
        (
            "sweep -o an HDF5 file of another program",
            sweep(&["-o", "foreign.h5"]),
            "foreign.h5: cannot be resumed: it is not a memsweep sweep file (no 'format' attribute)",
            "",
        ),
        (
            "sweep -o a directory",
            sweep(&["-o", "adir"]),
            "adir: -o is a directory; give a file name",
            "",
        ),
        (
            "sweep -o in a missing directory",
            sweep(&["-o", "nodir/out.h5"]),
            "nodir/out.h5: -o cannot be written: directory 'nodir' does not exist",
            "",
        ),
    ]
}

/// status, merge, plan and the command line itself.
fn other_command_cases() -> Vec<Case> {
    vec![
        (
            "status of a missing file",
            s(&["status", "nope.h5"]),
            "nope.h5: no such file",
            "",
        ),
        (
            "status of a truncated file",
            s(&["status", "truncated.h5"]),
            "truncated.h5: is not a readable HDF5 file (truncated, damaged, or not HDF5",
            "",
        ),
        (
            "status of a file that is not HDF5",
            s(&["status", "garbage.h5"]),
            "garbage.h5: is not a readable HDF5 file",
            "",
        ),
        (
            "merge into an existing output",
            s(&["merge", "shard.h5", "-o", "existing.h5"]),
            "existing.h5: -o already exists; memsweep merge never overwrites an output (nothing was changed)",
            "",
        ),
        (
            "merge of a file that is not HDF5",
            s(&["merge", "garbage.h5", "-o", "merged.h5"]),
            "garbage.h5: is not a readable HDF5 file",
            "",
        ),
        (
            "merge of an incomplete set of shards",
            s(&["merge", "shard.h5", "-o", "merged.h5"]),
            "shard 1/2 is missing",
            "",
        ),
        (
            "plan of a missing job",
            s(&["plan", "nope.toml"]),
            "nope.toml: no such file",
            "",
        ),
        (
            "an unknown subcommand",
            s(&["frobnicate"]),
            "unrecognized subcommand 'frobnicate'",
            "",
        ),
        (
            "an unknown flag",
            sweep(&["--frobnicate"]),
            "unexpected argument '--frobnicate' found",
            "",
        ),
    ]
}

#[test]
fn bad_command_lines_and_outputs_are_refused() {
    let d = cli_workspace();
    let mut cases: Vec<Case> = [
        run_argument_cases(),
        run_file_cases(),
        run_initial_cases(),
        sweep_argument_cases(),
        sweep_output_cases(),
        other_command_cases(),
    ]
    .concat();
    // A file that exists but cannot be read: only testable without root (root reads anything).
    // SAFETY: geteuid has no preconditions.
    let root = unsafe { libc::geteuid() } == 0;
    if !root {
        let p = d.path().join("unreadable.toml");
        std::fs::write(&p, "[system]\nn = 64\n").unwrap();
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o000)).unwrap();
        cases.push((
            "run --config unreadable",
            s(&[
                "run",
                "--config",
                "unreadable.toml",
                "--protocol",
                "aqs",
                "--amplitude",
                "0.001",
                "-o",
                "out.h5",
            ]),
            "unreadable.toml: cannot be read: Permission denied",
            "",
        ));
    } else {
        eprintln!("running as root: the unreadable-file case is skipped (root reads any file)");
    }
    let n = cases.len();
    assert!(n >= 45, "{n} command-line cases");
    let mut problems = Vec::new();
    for (name, args, expect, names) in &cases {
        problems.extend(check_case(d.path(), name, args, expect, names));
    }
    report(problems, n);
}

/// Physically doubtful parameters are warnings, not errors: ξ ≥ L/2 (N = 64: L/2 = 4.42) runs,
/// says so on stderr and records it in the file's `warnings` attribute; a plain task has an
/// empty one.
#[test]
fn doubtful_parameters_are_warned_about_and_recorded() {
    let d = cli_workspace();
    let go = |xi: &str, out: &str| {
        let o = Command::new(memsweep_bin())
            .current_dir(d.path())
            .args([
                "run",
                "--config",
                "tests/configs/tiny.toml",
                "--protocol",
                "aqrd",
                "--xi",
                xi,
                "--amplitude",
                "0.001",
                "--cycles",
                "1",
                "-q",
                "-o",
                out,
            ])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let f = hdf5::File::open(d.path().join(out)).unwrap();
        let w: hdf5::types::VarLenUnicode = f.attr("warnings").unwrap().read_scalar().unwrap();
        (
            String::from_utf8_lossy(&o.stderr).to_string(),
            w.as_str().to_string(),
        )
    };
    let (err, attr) = go("5.0", "wide.h5");
    let want = "ξ = 5 is at least L/2 = 4.4246 (N = 64, φ = 0.95)";
    assert!(
        err.contains(&format!("memsweep run: warning: {want}")),
        "{err}"
    );
    assert!(attr.contains(want), "{attr}");
    let (err, attr) = go("1.0", "narrow.h5");
    assert!(
        !err.contains("warning") && attr.is_empty(),
        "{err} / {attr}"
    );
}
