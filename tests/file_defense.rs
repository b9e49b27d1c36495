//! Result files defend themselves (`store::lock`, `store::validate`): one writer at a time (a
//! contested sweep, a stale lock, orphaned temporary files), and a fuzz of mutated files
//! against every command that reads one — each refused with exit 2 and a message, no panic,
//! the file's bytes unchanged (the descriptive attributes of format version 5 included); a
//! version-4 file, without those attributes, is still read by every command.

mod common;
use common::*;
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

fn scratch(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("file-defense-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn sha(path: &Path) -> Vec<u8> {
    Sha256::digest(std::fs::read(path).unwrap()).to_vec()
}

/// A sweep is started under `mpirun -n 2`; a second sweep of the same job into the same output
/// while it runs is refused with exit 2 naming the holder's lock; so is a third once the lock
/// file has been removed by hand (the first writer also holds a lock on the output itself); the
/// first finishes, and its file has the same result datasets as an uncontested sweep (the
/// project's bit-for-bit comparison, `store::compare`). The lock file is gone afterwards.
#[test]
fn a_second_writer_is_refused_while_the_first_runs() {
    let _g = mpi_lock();
    let d = scratch("contested");
    // Long enough (a few seconds) to be still running when the test holds it.
    let job = d.join("long.toml");
    std::fs::write(
        &job,
        format!(
            "name = \"long\"\nconfig = {:?}\njob_seed = 3\ncycles = 6\n[seeds]\nfirst = 0\ncount = 4\n[aqs]\namplitudes = [0.02, 0.04]\n",
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/configs/tiny.toml")
        ),
    )
    .unwrap();
    let out = d.join("twice.h5");
    let mut first = mpirun(2);
    first.arg("sweep").arg(&job).arg("-o").arg(&out);
    let tag = format!("contested-{}", std::process::id());
    let mut child = spawn_tagged(first, &tag);
    let lock = d.join("twice.h5.lock");
    let t0 = Instant::now();
    while !(lock.exists() && out.exists()) {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "the first sweep never took its lock"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    // The first sweep is held (SIGSTOP to mpirun and its ranks: a stopped writer is alive and
    // keeps its lock) while the second tries, so that the outcome does not depend on how fast
    // the machine runs the first one; then it goes on.
    let signal_all = |sig| {
        for p in tagged_processes(&tag) {
            // SAFETY: a plain signal to a process this test started.
            unsafe {
                libc::kill(p, sig);
            }
        }
    };
    signal_all(libc::SIGSTOP);
    assert!(
        lock.exists(),
        "the first sweep finished before it could be held; lengthen the job"
    );
    let second = memsweep()
        .arg("sweep")
        .arg(&job)
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    std::fs::remove_file(&lock).unwrap();
    let third = memsweep()
        .arg("sweep")
        .arg(&job)
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    signal_all(libc::SIGCONT);
    let err = String::from_utf8_lossy(&second.stderr);
    let first_status = child.wait().unwrap();
    assert!(first_status.success(), "the first sweep fails");
    assert_eq!(second.status.code(), Some(2), "{err}");
    assert!(
        err.contains("is being written by another memsweep (pid ") && err.contains("twice.h5.lock"),
        "{err}"
    );
    let err = String::from_utf8_lossy(&third.stderr);
    assert_eq!(third.status.code(), Some(2), "{err}");
    assert!(
        err.contains("holds the writer lock on the file itself")
            && err.contains("twice.h5.lock is missing"),
        "{err}"
    );
    assert!(!lock.exists(), "the lock file is removed at the end");
    let alone = d.join("alone.h5");
    run_ok(memsweep().arg("sweep").arg(&job).arg("-o").arg(&alone));
    let diff = memsweep::store::compare::differing_datasets(&out, &alone).unwrap();
    assert!(diff.is_empty(), "{diff:?}");
}

/// A lock file left by a writer that died (a record naming a PID that is not running, no lock
/// held) is taken over with a message; temporary files of dead writers are removed and
/// reported, one of a running process (this test's own PID) is kept; `status` lists them
/// beforehand.
#[test]
fn stale_locks_and_orphans_are_taken_over() {
    let d = scratch("stale");
    let out = d.join("run.h5");
    let dead = 999_999_999u32;
    // A lock file naming this host and a process that is not running.
    let write_stale_lock = || {
        std::fs::write(
            d.join("run.h5.lock"),
            format!(
                "host {}\npid {dead}\nstarted 2026-01-01T00:00:00Z\ncommand memsweep run\n",
                memsweep::store::lock::host_name()
            ),
        )
        .unwrap()
    };
    write_stale_lock();
    let orphan = d.join(format!(".run.h5.partial-{dead}"));
    let alive = d.join(format!(".run.h5.partial-{}", std::process::id()));
    std::fs::write(&orphan, b"half a file").unwrap();
    std::fs::write(&alive, b"being written").unwrap();
    let o = run_ok(
        tiny_run("aqs")
            .args(["--amplitude", "0.001", "--seed", "0", "-o"])
            .arg(&out),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("taking over the lock") && err.contains(&format!("pid {dead}")),
        "{err}"
    );
    assert!(err.contains("removed") && !orphan.exists(), "{err}");
    assert!(alive.exists(), "a running process's temporary file is kept");
    let st = run_ok(memsweep().arg("status").arg(&out));
    let text = String::from_utf8_lossy(&st.stdout);
    assert!(
        text.contains("leftover temporary files") && text.contains("still being created"),
        "{text}"
    );
    assert!(!d.join("run.h5.lock").exists());
    // `status --json` says the same: a stale lock (its writer is not running) and the temporary
    // file of a running process.
    write_stale_lock();
    let st = run_ok(memsweep().args(["status", "--json"]).arg(&out));
    let j: serde_json::Value = serde_json::from_slice(&st.stdout).unwrap();
    assert_eq!(j["writer"]["running"], false, "{j}");
    assert!(
        j["writer"]["holder"]
            .as_str()
            .unwrap()
            .contains(&format!("pid {dead}")),
        "{j}"
    );
    assert_eq!(
        j["writer"]["lock_file"],
        d.join("run.h5.lock").display().to_string()
    );
    assert_eq!(
        j["partial_files"],
        serde_json::json!([{"path": alive.display().to_string(), "pid": std::process::id(), "running": true}])
    );
    assert_eq!(
        (j["kind"].as_str(), j["tasks"]["done"].as_u64()),
        (Some("run"), Some(1))
    );
}

/// The valid base file: a one-shard sweep of the tiny job (N = 64, 18 tasks), so that every
/// reading command accepts it.
fn base_file(d: &Path) -> PathBuf {
    let f = d.join("base.h5");
    run_ok(
        memsweep()
            .args(["sweep", "tests/jobs/tiny.toml", "--shard", "0/1", "-o"])
            .arg(&f),
    );
    f
}

/// The reading commands, on `f`: (name, exit code, stderr).
fn read_with_every_command(d: &Path, f: &Path) -> Vec<(&'static str, Option<i32>, String)> {
    let run = |name: &'static str, cmd: &mut std::process::Command| {
        let o = cmd.output().unwrap();
        (
            name,
            o.status.code(),
            String::from_utf8_lossy(&o.stderr).to_string(),
        )
    };
    let report_dir = d.join("report");
    let merged = d.join("merged.h5");
    let from_state = d.join("from-state.h5");
    let _ = std::fs::remove_file(&merged);
    let _ = std::fs::remove_file(&from_state);
    vec![
        run("status", memsweep().arg("status").arg(f)),
        run(
            "report",
            memsweep().arg("report").arg(f).arg("-o").arg(&report_dir),
        ),
        run(
            "sweep (resume)",
            memsweep()
                .args(["sweep", "tests/jobs/tiny.toml", "--shard", "0/1", "-o"])
                .arg(f),
        ),
        run(
            "merge",
            memsweep().arg("merge").arg(f).arg("-o").arg(&merged),
        ),
        run(
            "run --initial",
            tiny_run("aqs")
                .args(["--amplitude", "0.001", "--seed", "0", "--initial"])
                .arg(f)
                .args(["--initial-row", "0", "-o"])
                .arg(&from_state),
        ),
    ]
}

type Mutation = (&'static str, Box<dyn Fn(&hdf5::File)>);

fn rewrite_u64(name: &'static str, row: usize, value: u64) -> Box<dyn Fn(&hdf5::File)> {
    Box::new(move |f| {
        let ds = f.dataset(name).unwrap();
        let mut v: Vec<u64> = ds.read_raw().unwrap();
        v[row] = value;
        ds.write_raw(&v).unwrap();
    })
}

fn rewrite_u8(name: &'static str, row: usize, value: u8) -> Box<dyn Fn(&hdf5::File)> {
    Box::new(move |f| {
        let ds = f.dataset(name).unwrap();
        let mut v: Vec<u8> = ds.read_raw().unwrap();
        v[row] = value;
        ds.write_raw(&v).unwrap();
    })
}

fn delete(name: &'static str) -> Box<dyn Fn(&hdf5::File)> {
    Box::new(move |f| f.unlink(name).unwrap())
}

/// Replaces a dataset by an f64 one of another shape.
fn reshape(name: &'static str, shape: fn(&[usize]) -> Vec<usize>) -> Box<dyn Fn(&hdf5::File)> {
    Box::new(move |f| {
        let old = f.dataset(name).unwrap().shape();
        f.unlink(name).unwrap();
        f.new_dataset::<f64>()
            .shape(shape(&old))
            .create(name)
            .unwrap();
    })
}

/// Replaces a dataset by one of the same shape and another element type.
fn retype<T: hdf5::H5Type>(name: &'static str) -> Box<dyn Fn(&hdf5::File)> {
    Box::new(move |f| {
        let old = f.dataset(name).unwrap().shape();
        f.unlink(name).unwrap();
        f.new_dataset::<T>().shape(old).create(name).unwrap();
    })
}

fn mutations() -> Vec<Mutation> {
    vec![
        ("summary/sigma_max deleted", delete("summary/sigma_max")),
        ("msd deleted", delete("msd")),
        ("curves/work deleted", delete("curves/work")),
        ("snapshots/positions deleted", delete("snapshots/positions")),
        (
            "msd with T + 1 columns",
            reshape("msd", |s| vec![s[0], s[1] + 1]),
        ),
        (
            "tasks/id one row longer",
            reshape("tasks/id", |s| vec![s[0] + 1]),
        ),
        (
            "snapshots/initial [rows, N, 3]",
            reshape("snapshots/initial", |s| vec![s[0], s[1], 3]),
        ),
        (
            "drops/size shorter",
            reshape("drops/size", |s| vec![s[0] - 1]),
        ),
        ("tasks/status as f64", retype::<f64>("tasks/status")),
        ("curves/stress as f32", retype::<f32>("curves/stress")),
        (
            "summary/fire_iterations as f64",
            retype::<f64>("summary/fire_iterations"),
        ),
        ("status code 7", rewrite_u8("tasks/status", 0, 7)),
        ("protocol code 5", rewrite_u8("tasks/protocol", 3, 5)),
        (
            "curve offset out of range",
            rewrite_u64("tasks/curve_offset", 1, u64::MAX / 2),
        ),
        (
            "curve length off by one",
            rewrite_u64("tasks/curve_length", 0, 10_000),
        ),
        (
            "drop offset shifted",
            rewrite_u64("tasks/drop_offset", 2, 3),
        ),
        (
            "steps per amplitude 0",
            rewrite_u64("tasks/steps_per_amplitude", 0, 0),
        ),
        (
            "attribute config_text removed",
            Box::new(|f| f.delete_attr("config_text").unwrap()),
        ),
        (
            "attribute cycles as a string",
            Box::new(|f| {
                f.delete_attr("cycles").unwrap();
                let v = hdf5::types::VarLenUnicode::from_str_ok("two");
                f.new_attr::<hdf5::types::VarLenUnicode>()
                    .shape(())
                    .create("cycles")
                    .unwrap()
                    .write_scalar(&v)
                    .unwrap();
            }),
        ),
        (
            "attribute record_snapshots 7",
            Box::new(|f| {
                f.attr("record_snapshots")
                    .unwrap()
                    .write_scalar(&7u64)
                    .unwrap()
            }),
        ),
        (
            "attribute n 65 (snapshots of 64)",
            Box::new(|f| f.attr("n").unwrap().write_scalar(&65u64).unwrap()),
        ),
        (
            "description of /summary/sigma_max removed",
            Box::new(|f| {
                f.dataset("summary/sigma_max")
                    .unwrap()
                    .delete_attr("description")
                    .unwrap()
            }),
        ),
        (
            "description of group /curves removed",
            Box::new(|f| {
                f.group("curves")
                    .unwrap()
                    .delete_attr("description")
                    .unwrap()
            }),
        ),
        (
            "units of /drops/size 'd'",
            Box::new(|f| {
                let ds = f.dataset("drops/size").unwrap();
                ds.delete_attr("units").unwrap();
                write_str(&ds, "units", "d");
            }),
        ),
        (
            "units on the dimensionless /summary/gamma_0",
            Box::new(|f| write_str(&f.dataset("summary/gamma_0").unwrap(), "units", "d")),
        ),
        (
            "names of /tasks/status reordered",
            Box::new(|f| {
                let ds = f.dataset("tasks/status").unwrap();
                ds.delete_attr("names").unwrap();
                let v: Vec<hdf5::types::VarLenUnicode> = ["done", "pending", "running", "failed"]
                    .iter()
                    .map(|s| hdf5::types::VarLenUnicode::from_str_ok(s))
                    .collect();
                ds.new_attr::<hdf5::types::VarLenUnicode>()
                    .shape(v.len())
                    .create("names")
                    .unwrap()
                    .write_raw(&v)
                    .unwrap();
            }),
        ),
        (
            "root attribute schema removed",
            Box::new(|f| f.delete_attr("schema").unwrap()),
        ),
        (
            "format version 1",
            Box::new(|f| {
                f.attr("format_version")
                    .unwrap()
                    .write_scalar(&1u64)
                    .unwrap()
            }),
        ),
    ]
}

/// Writes a scalar string attribute.
fn write_str(loc: &hdf5::Location, name: &str, value: &str) {
    loc.new_attr::<hdf5::types::VarLenUnicode>()
        .shape(())
        .create(name)
        .unwrap()
        .write_scalar(&hdf5::types::VarLenUnicode::from_str_ok(value))
        .unwrap();
}

trait FromStrOk {
    fn from_str_ok(s: &str) -> Self;
}

impl FromStrOk for hdf5::types::VarLenUnicode {
    fn from_str_ok(s: &str) -> Self {
        s.parse().unwrap()
    }
}

/// At least 20 mutations of a valid file (datasets deleted, reshaped, retyped; offsets and
/// lengths out of range; bad status and protocol codes; attributes removed, of the wrong type
/// or value; truncation at several points; an empty file) against status, report, sweep
/// (resume), merge and run --initial: each refused with exit 2 and a message on stderr, no
/// panic, and the mutated file byte for byte as it was. The unmutated file is accepted by all.
#[test]
fn mutated_files_are_refused_by_every_reader() {
    let d = scratch("fuzz");
    let base = base_file(&d);
    for (name, code, err) in read_with_every_command(&d, &base) {
        assert_eq!(code, Some(0), "{name} refuses the valid file: {err}");
    }
    let bytes = std::fs::read(&base).unwrap();
    let mut cases: Vec<(String, PathBuf)> = Vec::new();
    for (i, (what, m)) in mutations().into_iter().enumerate() {
        let p = d.join(format!("m{i:02}.h5"));
        std::fs::write(&p, &bytes).unwrap();
        {
            let f = hdf5::File::open_rw(&p).unwrap();
            m(&f);
        }
        cases.push((what.to_string(), p));
    }
    for (i, frac) in [0.1, 0.5, 0.9, 0.999].into_iter().enumerate() {
        let p = d.join(format!("t{i}.h5"));
        std::fs::write(&p, &bytes[..(bytes.len() as f64 * frac) as usize]).unwrap();
        cases.push((format!("truncated to {frac} of its bytes"), p));
    }
    let p = d.join("empty.h5");
    std::fs::write(&p, b"").unwrap();
    cases.push(("empty file".into(), p));
    assert!(cases.len() >= 20, "{} cases", cases.len());
    for (what, p) in &cases {
        let before = sha(p);
        for (name, code, err) in read_with_every_command(&d, p) {
            assert_eq!(code, Some(2), "{what}: {name} exits {code:?}: {err}");
            assert!(!err.contains("panicked"), "{what}: {name} panics: {err}");
            assert!(
                err.contains(&p.file_name().unwrap().to_string_lossy().to_string()),
                "{what}: {name}: the message names the file: {err}"
            );
        }
        assert_eq!(sha(p), before, "{what}: the file changed");
        assert!(!d
            .join(format!("{}.lock", p.file_name().unwrap().to_string_lossy()))
            .exists());
    }
}

/// Turns a version-5 file into the version-4 file the same run would have written: without the
/// descriptive attributes of the groups and datasets and the root's `schema` and `description`,
/// `format_version` 4 and `attribute_checksums` over the version-4 root attributes.
fn make_version_4(path: &Path) {
    use memsweep::store::schema::{self, AttrType, ObjectKind};
    let f = hdf5::File::open_rw(path).unwrap();
    for o in schema::objects().iter().filter(|o| !o.name.is_empty()) {
        let strip = |loc: &hdf5::Location| {
            for a in ["description", "units", "names"] {
                if loc.attr_names().unwrap().iter().any(|n| n == a) {
                    loc.delete_attr(a).unwrap();
                }
            }
        };
        match o.kind {
            ObjectKind::Group => strip(&f.group(&o.path()).unwrap()),
            ObjectKind::Dataset => strip(&f.dataset(&o.path()).unwrap()),
        }
    }
    f.delete_attr("schema").unwrap();
    f.delete_attr("description").unwrap();
    f.attr("format_version")
        .unwrap()
        .write_scalar(&4u64)
        .unwrap();
    let mut sums = String::new();
    for a in schema::checksummed_attributes(4) {
        let value = match a.ty {
            AttrType::Str => f
                .attr(a.name)
                .unwrap()
                .read_scalar::<hdf5::types::VarLenUnicode>()
                .unwrap()
                .as_bytes()
                .to_vec(),
            AttrType::U64 => f
                .attr(a.name)
                .unwrap()
                .read_scalar::<u64>()
                .unwrap()
                .to_le_bytes()
                .to_vec(),
        };
        sums += &format!(
            "{} {:016x}\n",
            a.name,
            schema::attribute_digest(a.name, &value)
        );
    }
    f.delete_attr("attribute_checksums").unwrap();
    write_str(&f, "attribute_checksums", &sums);
}

/// A version-4 file (no descriptive attributes) is read by every command — status, report,
/// sweep (resume), merge and run --initial — exit 0; resumed it stays version 4, and the merge
/// of it is a version-5 file with every attribute. A version-5 file stripped the same way but
/// still saying version 5 is refused, naming the file and what is missing.
#[test]
fn version_4_files_are_still_read() {
    let d = scratch("v4");
    let base = base_file(&d);
    let v5_bytes = std::fs::read(&base).unwrap();
    make_version_4(&base);
    for (name, code, err) in read_with_every_command(&d, &base) {
        assert_eq!(code, Some(0), "{name} refuses the version-4 file: {err}");
    }
    let version = |p: &Path| {
        hdf5::File::open(p)
            .unwrap()
            .attr("format_version")
            .unwrap()
            .read_scalar::<u64>()
            .unwrap()
    };
    assert_eq!(version(&base), 4, "resumed, the file stays version 4");
    let merged = d.join("merged.h5");
    assert_eq!(version(&merged), 5);
    let m = hdf5::File::open(&merged).unwrap();
    assert_eq!(
        m.attr("schema")
            .unwrap()
            .read_scalar::<hdf5::types::VarLenUnicode>()
            .unwrap()
            .as_str(),
        "memsweep-sweep 5, docs/file-format.md"
    );
    assert!(m
        .dataset("summary/sigma_max")
        .unwrap()
        .attr_names()
        .unwrap()
        .contains(&"units".to_string()));
    drop(m);

    // Without its attributes but still saying version 5: refused.
    let p = d.join("stripped-v5.h5");
    std::fs::write(&p, &v5_bytes).unwrap();
    {
        let f = hdf5::File::open_rw(&p).unwrap();
        f.dataset("tasks/status")
            .unwrap()
            .delete_attr("names")
            .unwrap();
    }
    let o = memsweep().arg("status").arg(&p).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("stripped-v5.h5") && err.contains("/tasks/status") && err.contains("names"),
        "{err}"
    );
}
