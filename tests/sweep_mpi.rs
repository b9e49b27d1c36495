//! The sweep driver for real under mpirun: the same job on 1 rank (singleton), 2 and 3 ranks and
//! as 3 shards merged gives bit-identical result datasets; a sweep killed with SIGKILL (under
//! mpirun, on a single rank, or one shard of two) resumes, loses no finished task and ends
//! identical (tests/torture.rs repeats the kill at random moments); SIGTERM drains and exits 3
//! with the resume line; failing tasks are recorded while the rest finish; a file of another job
//! is refused; the README's h5py snippet reads the file.

#![allow(clippy::needless_range_loop)]

mod common;
use common::*;
use memsweep::store::compare::differing_datasets;
use memsweep::store::{Status, SweepFile};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().expect("temp dir")
}

fn sweep_args(job: &str, out: &Path) -> Vec<String> {
    vec![
        "sweep".into(),
        job.into(),
        "-o".into(),
        out.display().to_string(),
        "-q".into(),
    ]
}

fn statuses(p: &Path) -> Vec<Status> {
    SweepFile::open_read(p)
        .expect("file opens")
        .statuses()
        .unwrap()
}

#[track_caller]
fn assert_identical(a: &Path, b: &Path) {
    let d = differing_datasets(a, b).expect("both files readable");
    assert!(
        d.is_empty(),
        "{} and {} differ in {d:?}",
        a.display(),
        b.display()
    );
}

/// The reference: the tiny job on a single rank without mpirun.
fn reference(dir: &Path) -> PathBuf {
    let out = dir.join("ref.h5");
    run_ok(memsweep().args(sweep_args("tests/jobs/tiny.toml", &out)));
    out
}

#[test]
fn same_results_on_1_2_3_ranks_and_as_merged_shards() {
    let _g = mpi_lock();
    let d = tmp();
    let r = reference(d.path());
    assert!(statuses(&r).iter().all(|&s| s == Status::Done));
    for n in [1usize, 2, 3] {
        let out = d.path().join(format!("n{n}.h5"));
        run_ok(mpirun(n).args(sweep_args("tests/jobs/tiny.toml", &out)));
        assert_identical(&r, &out);
    }
    // Rank 0 only scheduling (no local worker thread) changes nothing either.
    let out = d.path().join("dedicated.h5");
    let mut a = sweep_args("tests/jobs/tiny.toml", &out);
    a.push("--dedicated-master".into());
    run_ok(mpirun(3).args(a));
    assert_identical(&r, &out);
    // Three shards (one of them under mpirun -n 2), merged.
    let mut shards = Vec::new();
    for i in 0..3 {
        let out = d.path().join(format!("out.{i}.h5"));
        let mut a = sweep_args("tests/jobs/tiny.toml", &out);
        a.extend(["--shard".into(), format!("{i}/3")]);
        if i == 1 {
            run_ok(mpirun(2).args(a));
        } else {
            run_ok(memsweep().args(a));
        }
        shards.push(out);
    }
    let merged = d.path().join("merged.h5");
    let mut m = memsweep();
    m.arg("merge");
    m.args(&shards).arg("-o").arg(&merged);
    run_ok(&mut m);
    assert_identical(&r, &merged);
    // An incomplete set of shards is refused (exit 2) and writes nothing.
    let bad = d.path().join("bad.h5");
    let out = memsweep()
        .arg("merge")
        .arg(&shards[0])
        .arg(&shards[2])
        .arg("-o")
        .arg(&bad)
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("shard 1/3 is missing"));
    assert!(!bad.exists());
}

/// Starts an mpirun in its own process group (so that every rank can be killed at once).
fn spawn_group(mut cmd: Command) -> std::process::Child {
    use std::os::unix::process::CommandExt;
    cmd.process_group(0)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped());
    cmd.spawn().expect("mpirun starts")
}

fn done_count(p: &Path) -> Option<usize> {
    SweepFile::open_read(p)
        .ok()
        .and_then(|f| f.statuses().ok())
        .map(|s| s.iter().filter(|&&x| x == Status::Done).count())
}

/// Waits until at least `n` tasks are done in the file (read serially while the job writes).
fn wait_for_done(p: &Path, n: usize, child: &mut std::process::Child) -> bool {
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(120) {
        if done_count(p).unwrap_or(0) >= n {
            return true;
        }
        if let Ok(Some(_)) = child.try_wait() {
            return false;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    false
}

#[test]
fn sigkill_mid_run_loses_nothing_and_resumes_to_identical_results() {
    let _g = mpi_lock();
    let d = tmp();
    let full = d.path().join("full.h5");
    run_ok(memsweep().args(sweep_args("tests/jobs/kill.toml", &full)));
    let out = d.path().join("killed.h5");
    let mut cmd = mpirun(3);
    cmd.args(sweep_args("tests/jobs/kill.toml", &out));
    let tag = format!("sweep_mpi-kill-{}", std::process::id());
    let mut child = spawn_tagged(cmd, &tag);
    assert!(
        wait_for_done(&out, 10, &mut child),
        "the sweep made progress"
    );
    let before: Vec<Status> = statuses(&out);
    // SIGKILL to mpirun and every rank (each rank has a process group of its own, so the
    // signal goes to every process of the job, found by its tag).
    kill_all(&mut child, &tag);
    assert!(tagged_processes(&tag).is_empty(), "every rank is dead");
    // The file opens and keeps every task that was done before the kill.
    let after = statuses(&out);
    let done_before = before.iter().filter(|&&s| s == Status::Done).count();
    let done_after = after.iter().filter(|&&s| s == Status::Done).count();
    assert!(
        done_after >= done_before,
        "done before the kill {done_before}, after {done_after}"
    );
    for (i, (&b, &a)) in before.iter().zip(&after).enumerate() {
        if b == Status::Done {
            assert_eq!(a, Status::Done, "row {i} was done before the kill");
        }
    }
    assert!(
        done_after < after.len(),
        "the kill came before the end (done {done_after})"
    );
    // Resume under a different rank count.
    run_ok(mpirun(2).args(sweep_args("tests/jobs/kill.toml", &out)));
    assert!(statuses(&out).iter().all(|&s| s == Status::Done));
    assert_identical(&full, &out);
}

/// The rest of the determinism matrix: a sweep on a single rank (no mpirun) killed with SIGKILL
/// and resumed on one rank, and a shard killed under `mpirun -n 2`, resumed on one rank and
/// merged with the other shard, give the uninterrupted single-rank result bit for bit.
#[test]
fn killed_single_rank_and_killed_shard_resume_to_identical_results() {
    let _g = mpi_lock();
    let d = tmp();
    let job = "tests/jobs/kill.toml";
    let full = d.path().join("full.h5");
    run_ok(memsweep().args(sweep_args(job, &full)));
    let kill_after = |cmd: Command, out: &Path, tag: &str| {
        let mut child = spawn_tagged(cmd, tag);
        assert!(wait_for_done(out, 5, &mut child), "the sweep made progress");
        kill_all(&mut child, tag);
        let st = statuses(out);
        assert!(
            st.iter().any(|&s| s != Status::Done),
            "the kill came before the end"
        );
    };
    let single = d.path().join("single.h5");
    let mut cmd = memsweep();
    cmd.args(sweep_args(job, &single));
    kill_after(
        cmd,
        &single,
        &format!("matrix-single-{}", std::process::id()),
    );
    run_ok(memsweep().args(sweep_args(job, &single)));
    assert_identical(&full, &single);

    let shard_args = |i: usize, out: &Path| {
        let mut a = sweep_args(job, out);
        a.extend(["--shard".into(), format!("{i}/2")]);
        a
    };
    let s0 = d.path().join("out.0.h5");
    let s1 = d.path().join("out.1.h5");
    let mut cmd = mpirun(2);
    cmd.args(shard_args(0, &s0));
    kill_after(cmd, &s0, &format!("matrix-shard-{}", std::process::id()));
    run_ok(memsweep().args(shard_args(0, &s0)));
    run_ok(memsweep().args(shard_args(1, &s1)));
    let merged = d.path().join("merged.h5");
    run_ok(
        memsweep()
            .arg("merge")
            .arg(&s0)
            .arg(&s1)
            .arg("-o")
            .arg(&merged),
    );
    assert_identical(&full, &merged);
}

/// Sends `sig` to a running sweep (mpirun with 3 ranks, or a singleton) after some progress and
/// checks the drain: within 30 s, the resume line printed, no task left "running", then the
/// same command finishes the job. Returns the exit code.
fn drain_with(sig: i32, ranks: usize, dir: &Path) -> Option<i32> {
    let out = dir.join(format!("term-{sig}-{ranks}.h5"));
    let cmd = if ranks > 1 {
        let mut c = mpirun(ranks);
        c.args(sweep_args("tests/jobs/term.toml", &out));
        c
    } else {
        let mut c = memsweep();
        c.args(sweep_args("tests/jobs/term.toml", &out));
        c
    };
    let mut child = spawn_group(cmd);
    assert!(
        wait_for_done(&out, 3, &mut child),
        "progress before the signal"
    );
    let t0 = Instant::now();
    // SAFETY: kill(2) takes two integers and touches no memory of ours; the pid is our own
    // child, not yet waited for (`wait_with_output` comes after), so it cannot have been reused.
    unsafe {
        libc::kill(child.id() as i32, sig);
    }
    let output = child.wait_with_output().unwrap();
    let drained = t0.elapsed();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(drained < Duration::from_secs(30), "drained in {drained:?}");
    let st = statuses(&out);
    assert!(
        st.iter().any(|&s| s != Status::Done),
        "the signal came before the end"
    );
    assert!(
        stderr.contains("Resume with the same command: memsweep sweep tests/jobs/term.toml -o"),
        "stderr:\n{stderr}"
    );
    assert!(
        st.iter().all(|&s| s != Status::Running),
        "abandoned tasks are left pending, not running: {st:?}"
    );
    run_ok(memsweep().args(sweep_args("tests/jobs/term.toml", &out)));
    assert!(statuses(&out).iter().all(|&s| s == Status::Done));
    output.status.code()
}

/// SIGTERM to mpirun: Open MPI forwards it to every rank and tears the job down about a second
/// later (mpirun then exits 1 whatever the ranks return), so the ranks must drain and say how to
/// resume within that second.
#[test]
fn sigterm_to_mpirun_drains_and_says_how_to_resume() {
    let _g = mpi_lock();
    let d = tmp();
    let code = drain_with(libc::SIGTERM, 3, d.path());
    assert_ne!(code, Some(0));
}

/// SIGUSR1 (which mpirun forwards without tearing the job down; the sbatch scripts use it) and
/// SIGTERM to a single rank: a clean drain with exit code 3.
#[test]
fn sigusr1_to_mpirun_and_sigterm_to_a_singleton_exit_3() {
    let _g = mpi_lock();
    let d = tmp();
    assert_eq!(drain_with(libc::SIGUSR1, 3, d.path()), Some(3));
    assert_eq!(drain_with(libc::SIGTERM, 1, d.path()), Some(3));
}

#[test]
fn failing_tasks_are_recorded_and_the_rest_finish() {
    let _g = mpi_lock();
    let d = tmp();
    // Quench budgets: find each seed's quench iterations, then allow fewer than the largest,
    // so the seeds above the budget fail in their quench (a MaxIterations termination).
    let cfg_text = std::fs::read_to_string(data_path("../configs/tiny.toml")).unwrap();
    let cfg = memsweep::Config::from_toml_str(&cfg_text, "tiny").unwrap();
    let iters: Vec<u64> = (0..3)
        .map(|s| {
            memsweep::simulate::initial_state(&cfg, 7, s, None)
                .unwrap()
                .1
        })
        .collect();
    let (lo, hi) = (*iters.iter().min().unwrap(), *iters.iter().max().unwrap());
    assert!(lo < hi, "seeds differ in quench cost: {iters:?}");
    let budget = (lo + hi) / 2;
    let cfg_path = d.path().join("budget.toml");
    std::fs::write(
        &cfg_path,
        format!("{cfg_text}\n[quench]\nmax_iterations = {budget}\n"),
    )
    .unwrap();
    let job_path = d.path().join("job.toml");
    let job = std::fs::read_to_string(data_path("../jobs/tiny.toml"))
        .unwrap()
        .replace("../configs/tiny.toml", "budget.toml");
    std::fs::write(&job_path, job).unwrap();
    let out = d.path().join("fail.h5");
    run_ok(mpirun(3).args(sweep_args(&job_path.display().to_string(), &out)));
    let f = SweepFile::open_read(&out).unwrap();
    let st = f.statuses().unwrap();
    let errors = f.errors().unwrap();
    for (r, t) in f.layout.tasks.iter().enumerate() {
        let should_fail = iters[t.seed as usize] > budget;
        if should_fail {
            assert_eq!(st[r], Status::Failed, "row {r} (seed {})", t.seed);
            assert!(
                errors[r].contains("quench") && errors[r].contains("maximum iterations"),
                "error text: {}",
                errors[r]
            );
        } else {
            assert_eq!(st[r], Status::Done, "row {r}");
            assert!(errors[r].is_empty());
        }
    }
    let status = run_ok(memsweep().arg("status").arg(&out));
    let text = String::from_utf8_lossy(&status.stdout);
    assert!(text.contains("failures ("), "{text}");
    // `status --json`: the same counts, overall and per (protocol, ξ), and every failure with
    // its task and error as the file holds them.
    let json = run_ok(memsweep().args(["status", "--json"]).arg(&out));
    let j: serde_json::Value = serde_json::from_slice(&json.stdout).unwrap();
    let failed: Vec<usize> = (0..st.len()).filter(|&r| st[r] == Status::Failed).collect();
    assert!(!failed.is_empty());
    let done = st.iter().filter(|&&s| s == Status::Done).count() as u64;
    assert_eq!(
        j["tasks"],
        serde_json::json!({"total": st.len(), "done": done, "failed": failed.len(),
                           "running": 0, "pending": 0})
    );
    assert!(
        text.contains(&format!("done {done}, failed {}", failed.len())),
        "{text}"
    );
    let listed = j["failures"].as_array().unwrap();
    assert_eq!(listed.len(), failed.len());
    for (fj, &r) in listed.iter().zip(&failed) {
        assert_eq!(fj["id"], f.layout.tasks[r].id);
        assert_eq!(fj["error"], errors[r].as_str());
        assert_eq!(fj["attempt"], 1);
        assert!(
            text.contains(fj["task"].as_str().unwrap()),
            "{fj} in {text}"
        );
    }
    let groups = j["groups"].as_array().unwrap();
    // tiny.toml: AQS, AQRD ξ = 1 and ξ = 3, 6 tasks each.
    assert_eq!(groups.len(), 3, "{groups:?}");
    for g in groups {
        let of_group = |r: &usize| {
            let t = &f.layout.tasks[*r];
            t.protocol.name() == g["protocol"] && t.xi == g["xi"].as_f64()
        };
        let rows: Vec<usize> = (0..st.len()).filter(of_group).collect();
        assert_eq!(g["total"], rows.len(), "{g}");
        assert_eq!(
            g["failed"],
            rows.iter().filter(|&&r| st[r] == Status::Failed).count(),
            "{g}"
        );
    }
    // A resume does not rerun failures; --retry-failed does (and they fail again, attempt 2).
    run_ok(memsweep().args(sweep_args(&job_path.display().to_string(), &out)));
    assert_eq!(
        SweepFile::open_read(&out)
            .unwrap()
            .attempts()
            .unwrap()
            .iter()
            .max(),
        Some(&1)
    );
    let mut a = sweep_args(&job_path.display().to_string(), &out);
    a.push("--retry-failed".into());
    run_ok(memsweep().args(a));
    let f = SweepFile::open_read(&out).unwrap();
    let att = f.attempts().unwrap();
    for (r, &s) in f.statuses().unwrap().iter().enumerate() {
        assert_eq!(att[r], if s == Status::Failed { 2 } else { 1 });
    }
}

#[test]
fn a_file_of_another_job_is_refused_and_force_moves_it_aside() {
    let _g = mpi_lock();
    let d = tmp();
    let r = reference(d.path());
    let before = std::fs::read(&r).unwrap();
    let out = memsweep()
        .args(sweep_args("tests/jobs/kill.toml", &r))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("belongs to another job"), "{err}");
    assert_eq!(std::fs::read(&r).unwrap(), before, "refused file unchanged");
    // Resuming a finished file runs nothing and changes no result.
    let copy = d.path().join("copy.h5");
    std::fs::copy(&r, &copy).unwrap();
    run_ok(memsweep().args(sweep_args("tests/jobs/tiny.toml", &copy)));
    assert_identical(&r, &copy);
    // --force keeps the old file under a new name.
    let mut a = sweep_args("tests/jobs/kill.toml", &r);
    a.push("--force".into());
    let out = run_ok(memsweep().args(a));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("moved the old file to"), "{err}");
    let aside: Vec<_> = std::fs::read_dir(d.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".replaced-"))
        .collect();
    assert_eq!(aside.len(), 1);
    assert_eq!(std::fs::read(aside[0].path()).unwrap(), before);
}

/// The h5py snippet of docs/file-format.md (after the `h5py-snippet` marker) runs on a sweep
/// file and prints the mean σmax per group, which must equal our own reading of the file.
#[test]
fn the_documented_h5py_snippet_reads_the_file() {
    let _g = mpi_lock();
    let d = tmp();
    let r = reference(d.path());
    let code = doc_python_block("docs/file-format.md", "<!-- h5py-snippet -->");
    let script = d.path().join("snippet.py");
    std::fs::write(&script, code).unwrap();
    // Debian's python3-h5py lives with /usr/bin/python3 (installed by scripts/bootstrap.sh --test).
    let python = ["/usr/bin/python3", "python3"]
        .into_iter()
        .find(|p| {
            Command::new(p)
                .args(["-c", "import h5py"])
                .output()
                .is_ok_and(|o| o.status.success())
        })
        .expect("a python3 with h5py (scripts/bootstrap.sh --test installs python3-h5py)");
    let out = run_ok(Command::new(python).arg(&script).arg(&r));
    let text = String::from_utf8_lossy(&out.stdout);
    let f = SweepFile::open_read(&r).unwrap();
    let sm = f.float_column("sigma_max").unwrap();
    // The snippet prints "aqs xi=nan A=0.001 n=3 mean_sigma_max=..." lines.
    let line = text
        .lines()
        .find(|l| l.starts_with("aqs") && l.contains("A=0.001 "))
        .unwrap_or_else(|| panic!("snippet output:\n{text}"));
    let got: f64 = line.rsplit('=').next().unwrap().trim().parse().unwrap();
    let rows: Vec<usize> = (0..f.layout.rows())
        .filter(|&i| {
            f.layout.tasks[i].protocol == memsweep::Protocol::Aqs
                && f.layout.tasks[i].amplitude == 0.001
        })
        .collect();
    let want = rows.iter().map(|&i| sm[i]).sum::<f64>() / rows.len() as f64;
    assert!(
        (got - want).abs() <= 1e-12 * want.abs(),
        "snippet mean σmax {got} vs {want}"
    );
}

/// Without `-o` a sweep writes `<job name>.h5` in the current directory: the job's `name`, else
/// its file name without `.toml`; a name that cannot be a file name is refused (exit 2, naming
/// the job file and the key). Off a terminal (stderr is a pipe here) every line the sweep logs,
/// its error line too, starts with the UTC time, RFC 3339 to the second, taken during the run.
#[test]
fn sweep_without_o_writes_the_jobs_name_and_stamps_its_log_lines() {
    let d = tmp();
    let config = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/configs/tiny.toml");
    let job = |file: &str, name: &str| {
        std::fs::write(
            d.path().join(file),
            format!(
                "{name}config = \"{}\"\njob_seed = 7\ncycles = 1\n[seeds]\nfirst = 0\ncount = 1\n[aqs]\namplitudes = [0.001]\n",
                config.display()
            ),
        )
        .unwrap();
    };
    job("named.toml", "name = \"study_a\"\n");
    job("plain.toml", "");
    job("bad.toml", "name = \"runs/a\"\n");
    let sweep = |file: &str| {
        let mut c = memsweep();
        c.args(["sweep", file]).current_dir(d.path());
        c
    };
    let secs =
        |t: std::time::SystemTime| t.duration_since(std::time::UNIX_EPOCH).unwrap().as_secs();
    // Every line of `stderr` starts with a time stamp in [t0, t1] (whole seconds) and a space.
    let assert_stamped = |stderr: &[u8], t0: u64, t1: u64| {
        let text = String::from_utf8_lossy(stderr).to_string();
        assert!(!text.trim().is_empty());
        for line in text.lines() {
            let (at, msg) = line
                .split_once(' ')
                .unwrap_or_else(|| panic!("unstamped line '{line}' in:\n{text}"));
            let t = humantime::parse_rfc3339(at)
                .unwrap_or_else(|e| panic!("'{at}' of line '{line}': {e}"));
            assert!(at.len() == 20 && at.ends_with('Z'), "{line}");
            assert!((t0..=t1).contains(&secs(t)), "{line}: not within the run");
            assert!(!msg.is_empty(), "{line}");
        }
        text
    };
    let t0 = secs(std::time::SystemTime::now());
    let out = run_ok(&mut sweep("named.toml"));
    let t1 = secs(std::time::SystemTime::now());
    let text = assert_stamped(&out.stderr, t0, t1);
    assert!(
        text.contains("memsweep sweep: job 'study_a'") && text.contains("→ study_a.h5"),
        "{text}"
    );
    assert!(
        text.contains("task 0 (aqs A=0.001 seed 0): done in"),
        "{text}"
    );
    let f = SweepFile::open_read(&d.path().join("study_a.h5")).unwrap();
    assert_eq!(f.provenance.job_name, "study_a");
    assert_eq!(statuses(&d.path().join("study_a.h5")), [Status::Done]);
    run_ok(sweep("plain.toml").arg("-q"));
    assert_eq!(statuses(&d.path().join("plain.h5")), [Status::Done]);
    assert!(!d.path().join("quick.h5").exists());
    let t0 = secs(std::time::SystemTime::now());
    let bad = sweep("bad.toml").output().unwrap();
    let t1 = secs(std::time::SystemTime::now());
    assert_eq!(bad.status.code(), Some(2));
    let text = assert_stamped(&bad.stderr, t0, t1);
    assert!(
        text.contains("memsweep: error: bad.toml: name is 'runs/a'") && text.contains("-o"),
        "{text}"
    );
}
