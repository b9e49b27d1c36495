//! Helpers shared by the integration tests: fixture loading (tests/data, copied from the
//! independent reference implementation; see tests/data/FIXTURES.md) and small utilities.
#![allow(dead_code)]

use memsweep::minimize::FireParams;
use memsweep::model::Packing;
use serde_json::Value;
use std::path::PathBuf;

pub fn data_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests")
        .join("data")
        .join(name)
}

pub fn load(name: &str) -> Value {
    let text = std::fs::read_to_string(data_path(name)).expect("fixture present in tests/data");
    serde_json::from_str(&text).expect("fixture is valid JSON")
}

pub fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

pub fn vec1(v: &Value) -> Vec<f64> {
    v.as_array().expect("array").iter().map(f).collect()
}

/// An N×2 array as two columns.
pub fn cols(v: &Value) -> (Vec<f64>, Vec<f64>) {
    let rows = v.as_array().expect("array");
    (
        rows.iter().map(|r| f(&r[0])).collect(),
        rows.iter().map(|r| f(&r[1])).collect(),
    )
}

/// An M×M grid, row-major G[a][b] → out[a*M + b].
pub fn grid(v: &Value) -> Vec<f64> {
    v.as_array().expect("array").iter().flat_map(vec1).collect()
}

/// The packing of a fixture: `positions` (or `positions_reduced`), radii, L, at strain γ.
pub fn packing(fix: &Value, key: &str, strain: f64) -> Packing {
    let (sx, sy) = cols(&fix[key]);
    Packing {
        box_l: f(&fix["L"]),
        strain,
        sx,
        sy,
        radius: vec1(&fix["radii"]),
    }
}

pub fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[track_caller]
pub fn assert_rel(got: f64, want: f64, tol: f64, what: &str) {
    let r = rel(got, want);
    assert!(
        r <= tol,
        "{what}: got {got:e}, want {want:e}, relative deviation {r:e} > {tol:e}"
    );
}

/// The memsweep binary under test.
pub fn memsweep_bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_memsweep"))
}

/// A `memsweep` command.
pub fn memsweep() -> std::process::Command {
    let mut c = std::process::Command::new(memsweep_bin());
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

/// `memsweep run --config tests/configs/tiny.toml --protocol PROTOCOL`; the caller adds the rest.
pub fn tiny_run(protocol: &str) -> std::process::Command {
    let mut c = memsweep();
    c.args([
        "run",
        "--config",
        "tests/configs/tiny.toml",
        "--protocol",
        protocol,
    ]);
    c
}

/// Wall-clock limit of every `mpirun` a test starts: a deadlock fails the test (mpirun kills the
/// job and exits non-zero) instead of hanging CI. The longest MPI test takes well under a minute.
pub const MPIRUN_TIMEOUT_S: u32 = 600;

/// `mpirun -n K memsweep ...`, as root and oversubscribed (CI runs as root on 2 cores), with
/// [`MPIRUN_TIMEOUT_S`].
pub fn mpirun(ranks: usize) -> std::process::Command {
    let mut c = std::process::Command::new("mpirun");
    c.current_dir(env!("CARGO_MANIFEST_DIR"))
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .env("OMPI_MCA_rmaps_base_oversubscribe", "1")
        .args(["--timeout", &MPIRUN_TIMEOUT_S.to_string()])
        .args(["--oversubscribe", "-n", &ranks.to_string()])
        .arg(memsweep_bin());
    c
}

/// Output of a finished command, with stdout/stderr shown on failure.
#[track_caller]
pub fn run_ok(cmd: &mut std::process::Command) -> std::process::Output {
    let out = cmd.output().expect("command starts");
    assert!(
        out.status.success(),
        "command failed ({:?}): {:?}\nstdout:\n{}\nstderr:\n{}",
        out.status,
        cmd,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Serializes the tests that start MPI jobs (2 cores; concurrent mpiruns only slow each other).
pub static MPI_LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());

pub fn mpi_lock() -> std::sync::MutexGuard<'static, ()> {
    MPI_LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// Starts `cmd` (typically `mpirun`) in its own process group with `MEMSWEEP_KILL_TAG=tag` in
/// its environment, which every rank inherits: Open MPI puts each rank in a process group of
/// its own, so killing mpirun's group alone leaves the ranks running (and writing) as orphans.
pub fn spawn_tagged(mut cmd: std::process::Command, tag: &str) -> std::process::Child {
    use std::os::unix::process::CommandExt;
    cmd.env("MEMSWEEP_KILL_TAG", tag)
        .process_group(0)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped());
    cmd.spawn().expect("command starts")
}

/// Live (not zombie) processes whose environment holds `MEMSWEEP_KILL_TAG=tag`.
pub fn tagged_processes(tag: &str) -> Vec<i32> {
    let want = format!("MEMSWEEP_KILL_TAG={tag}");
    let mut out = Vec::new();
    let Ok(dir) = std::fs::read_dir("/proc") else {
        return out;
    };
    for e in dir.flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>() else {
            continue;
        };
        let Ok(env) = std::fs::read(e.path().join("environ")) else {
            continue;
        };
        if !env.split(|&b| b == 0).any(|v| v == want.as_bytes()) {
            continue;
        }
        // State is the first field after the parenthesised command name.
        let zombie = std::fs::read_to_string(e.path().join("stat"))
            .ok()
            .and_then(|s| {
                s.rsplit_once(')')
                    .map(|(_, r)| r.trim_start().starts_with('Z'))
            })
            .unwrap_or(true);
        if !zombie {
            out.push(pid);
        }
    }
    out
}

/// SIGKILLs mpirun and every rank of a job started by [`spawn_tagged`], at (nearly) the same
/// moment: mpirun is stopped first so that it cannot start or signal anything, then every tagged
/// process gets SIGKILL, then mpirun. Returns once none of them is alive (panics after 20 s).
pub fn kill_all(child: &mut std::process::Child, tag: &str) {
    let pid = child.id() as i32;
    // SAFETY: plain signals to processes this test started (pid and the tagged ranks).
    unsafe {
        libc::kill(pid, libc::SIGSTOP);
    }
    let t0 = std::time::Instant::now();
    loop {
        let live = tagged_processes(tag);
        for &p in &live {
            // SAFETY: kill(2) takes two integers and touches no memory of ours. The pids are
            // processes carrying this test's tag, read from /proc just before; one that has
            // exited since then gets ESRCH, which is ignored.
            unsafe {
                libc::kill(p, libc::SIGKILL);
            }
        }
        // SAFETY: as above; -pid is the process group that `spawn_tagged` started mpirun in
        // (`process_group(0)`); once that group is gone the call gets ESRCH.
        unsafe {
            libc::kill(-pid, libc::SIGKILL);
        }
        let _ = child.try_wait();
        if live.is_empty() {
            break;
        }
        assert!(
            t0.elapsed() < std::time::Duration::from_secs(20),
            "processes {live:?} survive SIGKILL"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let _ = child.wait();
}

/// Plain FIRE 2.0 with the config's default parameters (no polish), to `ftol`, with a generous
/// iteration cap for the fixture minimizations.
pub fn plain_fire_params(ftol: f64) -> FireParams {
    FireParams {
        ftol,
        max_iterations: 500_000,
        ..memsweep::input::fire_params(&memsweep::config::Minimizer::default())
    }
}

/// A config file of the repository (a path relative to its root), validated.
pub fn config(path: &str) -> memsweep::Config {
    let text = std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(path))
        .unwrap();
    memsweep::Config::from_toml_str(&text, path).unwrap()
}

/// A task of job seed 0.
pub fn task(
    protocol: memsweep::Protocol,
    xi: Option<f64>,
    amplitude: f64,
    seed: u64,
) -> memsweep::Task {
    memsweep::Task {
        id: 0,
        protocol,
        xi,
        amplitude,
        seed,
        job_seed: 0,
    }
}

/// SplitMix64: a tiny seeded generator for the tests' schedules and byte flips, so that they do
/// not depend on a crate version.
pub struct Rng(pub u64);

impl Rng {
    pub fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The first ```python block after `marker` in the documentation page `page` (relative to the
/// repository root): the snippet a test runs as the page shows it.
pub fn doc_python_block(page: &str, marker: &str) -> String {
    let doc = std::fs::read_to_string(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(page))
        .unwrap_or_else(|e| panic!("{page}: {e}"));
    doc.split(marker)
        .nth(1)
        .and_then(|r| r.split("```python").nth(1))
        .and_then(|r| r.split("```").next())
        .unwrap_or_else(|| panic!("{page} has a python block after {marker}"))
        .to_string()
}
