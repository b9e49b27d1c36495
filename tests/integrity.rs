//! Results that cannot be silently wrong (`store::schema` row checksums, `store::merge`,
//! `store::error::write_error`): byte flips at random offsets of a finished file never give a
//! reader that exits 0 with other numbers; a damaged row is listed by `status`, refused by every
//! other reader and rerun by `sweep --rerun-damaged` to the same result; merges of shards of
//! different jobs, or of unfinished shards, are refused; a full disk stops a sweep with exit 3
//! naming the device, and the resume finishes identically; an output that cannot be written says
//! why.

mod common;
use common::*;
use memsweep::commands::export::{export, ExportArgs};
use memsweep::commands::CommandError;
use memsweep::store::compare::differing_datasets;
use memsweep::store::{Status, SweepFile};
use std::path::{Path, PathBuf};

fn scratch(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("integrity-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

const TINY: &str = "tests/jobs/tiny.toml";

/// A finished one-shard sweep of the tiny job (18 tasks, N = 64): every reader accepts it, and
/// `merge` takes it as the only shard.
fn base_file(d: &Path) -> PathBuf {
    let f = d.join("base.h5");
    run_ok(
        memsweep()
            .args(["sweep", TINY, "--shard", "0/1", "-q", "-o"])
            .arg(&f),
    );
    f
}

/// What one reader made of a file: its exit code and either its output (exit 0) or its error.
#[derive(Debug, Clone, PartialEq)]
struct Outcome {
    code: i32,
    text: String,
}

fn outcome(r: Result<String, CommandError>) -> Outcome {
    match r {
        Ok(text) => Outcome { code: 0, text },
        Err(e) => Outcome {
            code: e.exit_code(),
            text: e.to_string(),
        },
    }
}

/// Every file under `dir`, names and contents, in name order.
fn dir_text(dir: &Path) -> String {
    let mut files: Vec<PathBuf> = walk(dir);
    files.sort();
    files
        .iter()
        .map(|p| {
            format!(
                "== {}\n{}",
                p.strip_prefix(dir).unwrap().display(),
                std::fs::read_to_string(p).unwrap()
            )
        })
        .collect()
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        if e.path().is_dir() {
            out.extend(walk(&e.path()));
        } else {
            out.push(e.path());
        }
    }
    out
}

/// The in-process readers on `f` (scratch space in `work`): status (exit 2 where it lists
/// damaged rows), export as CSV and as XYZ, the report's numbers, and merge (its file compared
/// with `merged_ref`, the merge of the intact file).
fn readers(f: &Path, work: &Path, merged_ref: &Path) -> Vec<(&'static str, Outcome)> {
    let _ = std::fs::remove_dir_all(work);
    std::fs::create_dir_all(work).unwrap();
    let shown = f.display().to_string();
    let status = memsweep::commands::status::status(f).and_then(|r| match r.damaged.first() {
        None => Ok(r.text.replace(&shown, "FILE")),
        Some(d) => Err(CommandError::Other(format!("exit 2: {}", d.describe()))),
    });
    let status = match status {
        Err(CommandError::Other(m)) if m.starts_with("exit 2: ") => Outcome { code: 2, text: m },
        r => outcome(r),
    };
    let export_as = |format: &str| {
        let dir = work.join(format);
        outcome(
            export(&ExportArgs {
                input: f.to_path_buf(),
                tasks: None,
                format: format.into(),
                output_dir: dir.clone(),
            })
            .map(|_| dir_text(&dir)),
        )
    };
    let report = outcome(
        SweepFile::open_read(f)
            .map_err(CommandError::from)
            .and_then(|file| {
                memsweep::report::aggregate::build(&file)
                    .map(|r| format!("{r:?}").replace(&shown, "FILE"))
                    .map_err(CommandError::from)
            }),
    );
    let merged = work.join("merged.h5");
    let merge = outcome(
        memsweep::commands::merge::merge(&[f.to_path_buf()], &merged, false).and_then(|_| {
            Ok(format!(
                "{:?}",
                differing_datasets(&merged, merged_ref).map_err(CommandError::from)?
            ))
        }),
    );
    vec![
        ("status", status),
        ("export csv", export_as("csv")),
        ("export xyz", export_as("xyz")),
        ("report", report),
        ("merge", merge),
    ]
}

/// Where the raw data of each dataset of a file lies: (name, first byte, bytes, element size).
fn data_spans(f: &Path) -> Vec<(String, u64, u64, u64)> {
    let file = hdf5::File::open(f).unwrap();
    let mut names: Vec<String> = Vec::new();
    for g in ["tasks", "summary", "curves", "drops", "snapshots"] {
        for m in file.group(g).unwrap().member_names().unwrap() {
            names.push(format!("{g}/{m}"));
        }
    }
    names.extend(["msd".to_string(), "msd2".to_string()]);
    names
        .into_iter()
        .filter_map(|n| {
            let ds = file.dataset(&n).unwrap();
            let start = ds.offset()?;
            let elem = ds.dtype().unwrap().size() as u64;
            Some((n, start, ds.storage_size(), elem))
        })
        .collect()
}

/// The row that owns element `i` of dataset `name` of a file of `layout` and whether it is in
/// use (the unused slots of `/drops` are not: they hold what the file system gave).
fn owner(name: &str, i: u64, l: &memsweep::store::Layout, drops: &[u64]) -> (usize, bool) {
    let (n, t) = (l.n as u64, l.cycles as u64);
    let slot = |offsets: &[u64]| offsets.partition_point(|&o| o <= i) - 1;
    match name {
        "tasks/checksum" => (
            (i / memsweep::store::schema::checksum_part_count() as u64) as usize,
            true,
        ),
        "msd" | "msd2" => ((i / t) as usize, true),
        "snapshots/initial" => ((i / (2 * n)) as usize, true),
        "snapshots/positions" => ((i / (2 * n * (t + 1))) as usize, true),
        "snapshots/radius" => ((i / n) as usize, true),
        c if c.starts_with("curves/") => (slot(&l.curve_offset), true),
        d if d.starts_with("drops/") => {
            let r = slot(&l.drop_offset);
            (r, i - l.drop_offset[r] < drops[r])
        }
        _ => (i as usize, true),
    }
}

/// At least 50 seeded byte flips (XOR with a random nonzero byte at a random offset) of a
/// finished file, each in a copy, against status, export (CSV and XYZ), the report's numbers and
/// merge, in process, and every third also against a resume (the binary). A flip inside a row's
/// data (any dataset of /tasks, /summary, /msd, /msd2, /curves, the used /drops slots,
/// /snapshots) must give exit 2 from every reader, naming that row; the one documented
/// exception is a done row's status byte turned into 1 (running, a change of two bits), which
/// reads as unfinished. Any other flip — in the HDF5 metadata, in unused drop slots or free
/// space — must give exit 2 from every reader, or be harmless: exit 0 with output identical to
/// the intact file's. No reader may exit 0 with other output, or with any code but 0 and 2.
#[test]
fn byte_flips_never_give_other_numbers_with_exit_0() {
    let d = scratch("flips");
    let base = base_file(&d);
    let merged_ref = d.join("merged-ref.h5");
    memsweep::commands::merge::merge(std::slice::from_ref(&base), &merged_ref, false).unwrap();
    let work = d.join("work");
    let reference = readers(&base, &work, &merged_ref);
    for (name, o) in &reference {
        assert_eq!(o.code, 0, "{name} refuses the intact file: {}", o.text);
    }
    let layout = SweepFile::open_read(&base).unwrap().layout;
    let drops = SweepFile::open_read(&base)
        .unwrap()
        .int_column("stress_drops_last_cycle")
        .unwrap();
    let spans = data_spans(&base);
    let bytes = std::fs::read(&base).unwrap();
    let mut rng = Rng(0x6d65_6d73_7765_6570);
    let (mut in_rows, mut harmless, mut refused, mut as_running) = (0, 0, 0, 0);
    const FLIPS: usize = 60;
    for k in 0..FLIPS {
        let offset = rng.next() % bytes.len() as u64;
        let mask = (rng.next() % 255 + 1) as u8;
        let mut flipped = bytes.clone();
        flipped[offset as usize] ^= mask;
        let f = d.join(format!("flip{k:02}.h5"));
        std::fs::write(&f, &flipped).unwrap();
        let what = format!("flip {k}: byte {offset} ^ {mask:#04x}");
        let span = spans
            .iter()
            .find(|(_, s, len, _)| (*s..s + len).contains(&offset));
        let row = span.map(|(name, s, _, elem)| {
            let (r, used) = owner(name, (offset - s) / elem, &layout, &drops);
            (name.clone(), r, used)
        });
        let got = readers(&f, &work, &merged_ref);
        let resume = (k % 3 == 0).then(|| {
            let o = memsweep()
                .args(["sweep", TINY, "--shard", "0/1", "-q", "-o"])
                .arg(&f)
                .output()
                .unwrap();
            (
                o.status.code(),
                String::from_utf8_lossy(&o.stderr).to_string(),
            )
        });
        for (name, o) in &got {
            assert!(
                !o.text.contains("panicked"),
                "{what}: {name} panics: {}",
                o.text
            );
            assert!(
                o.code == 0 || o.code == 2,
                "{what} ({row:?}): {name} exits {}: {}",
                o.code,
                o.text
            );
        }
        let status_to_running = matches!(&row, Some((n, _, _)) if n == "tasks/status")
            && flipped[offset as usize] == Status::Running as u8;
        match &row {
            Some((name, r, true)) if !status_to_running => {
                in_rows += 1;
                for (reader, o) in &got {
                    assert_eq!(o.code, 2, "{what} in {name} row {r}: {reader} exits 0");
                    assert!(
                        o.text.contains(&format!("row {r}")) || o.text.contains(&format!("[{r}]")),
                        "{what} in {name} row {r}: {reader} does not name the row: {}",
                        o.text
                    );
                }
                if let Some((code, err)) = &resume {
                    assert_eq!(*code, Some(2), "{what} in {name} row {r}: resume: {err}");
                    assert!(
                        err.contains(&format!("row {r}")) || err.contains(&format!("[{r}]")),
                        "{err}"
                    );
                }
            }
            _ if status_to_running => {
                as_running += 1;
                let (_, st) = &got[0];
                assert!(
                    st.code == 0 && st.text.contains("running 1"),
                    "{what}: {}",
                    st.text
                );
            }
            _ => {
                let codes: Vec<i32> = got.iter().map(|(_, o)| o.code).collect();
                if codes.iter().all(|&c| c == 0) {
                    harmless += 1;
                    for ((name, o), (_, want)) in got.iter().zip(&reference) {
                        assert_eq!(
                            o, want,
                            "{what} ({row:?}): {name} exits 0 with other output"
                        );
                    }
                    if let Some((code, err)) = &resume {
                        assert_eq!(*code, Some(0), "{what}: resume of a harmless flip: {err}");
                    }
                } else {
                    refused += 1;
                    for (name, o) in &got {
                        assert_eq!(
                            o.code, 2,
                            "{what} ({row:?}): {name} exits 0 where another reader refuses: {}",
                            o.text
                        );
                    }
                    if let Some((code, err)) = &resume {
                        assert_eq!(*code, Some(2), "{what}: resume: {err}");
                    }
                }
            }
        }
        std::fs::remove_file(&f).unwrap();
    }
    eprintln!(
        "byte flips: {FLIPS} — {in_rows} in row data (refused naming the row), {refused} elsewhere refused, {harmless} harmless (identical output), {as_running} done → running"
    );
    assert!(
        in_rows >= 25,
        "only {in_rows} of {FLIPS} flips hit row data"
    );
}

/// A job file in `d` of the tiny config: job seed `seed`, `body` the rest.
fn job(d: &Path, name: &str, seed: u64, body: &str) -> PathBuf {
    let p = d.join(format!("{name}.toml"));
    std::fs::write(
        &p,
        format!(
            "name = \"{name}\"\nconfig = {:?}\njob_seed = {seed}\n{body}",
            Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/configs/tiny.toml")
        ),
    )
    .unwrap();
    p
}

const TWO_SEEDS: &str = "[seeds]\nfirst = 0\ncount = 2\n[aqs]\namplitudes = [0.001]\n";

/// A command that must fail with exit code 2; its stderr.
#[track_caller]
fn refused(cmd: &mut std::process::Command) -> String {
    let o = cmd.output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(o.status.code(), Some(2), "{cmd:?}: {err}");
    err
}

/// Shard 0/2 of a job and shard 1/2 of the same job with another job seed are refused by
/// `merge`, naming the file and `job_seed`; so is an unfinished shard (a row left running),
/// naming its counts; nothing is written. `merge --combine` combines the finished files of the
/// two jobs (the explicit operation) and refuses the unfinished one.
#[test]
fn merges_of_other_jobs_and_unfinished_shards_are_refused() {
    let d = scratch("merge");
    let a = job(&d, "tiny", 0, TWO_SEEDS);
    let b_dir = d.join("b");
    std::fs::create_dir_all(&b_dir).unwrap();
    let b = job(&b_dir, "tiny", 1, TWO_SEEDS);
    let (a0, a1, b1) = (d.join("a.0.h5"), d.join("a.1.h5"), d.join("b.1.h5"));
    for (j, shard, out) in [(&a, "0/2", &a0), (&a, "1/2", &a1), (&b, "1/2", &b1)] {
        run_ok(
            memsweep()
                .arg("sweep")
                .arg(j)
                .args(["--shard", shard, "-q", "-o"])
                .arg(out),
        );
    }
    let merged = d.join("merged.h5");
    let err = refused(
        memsweep()
            .arg("merge")
            .arg(&a0)
            .arg(&b1)
            .arg("-o")
            .arg(&merged),
    );
    assert!(
        err.contains("b.1.h5: is a shard of another job than") && err.contains("job_seed: 0 → 1"),
        "{err}"
    );
    assert!(!merged.exists(), "a refused merge writes nothing");
    // A row of shard 1 left running, as a kill mid-task leaves it.
    let unfinished = d.join("a.1-unfinished.h5");
    std::fs::copy(&a1, &unfinished).unwrap();
    {
        let f = hdf5::File::open_rw(&unfinished).unwrap();
        f.dataset("tasks/status")
            .unwrap()
            .write_slice(&[Status::Running as u8][..], 0..1)
            .unwrap();
    }
    let err = refused(
        memsweep()
            .arg("merge")
            .arg(&a0)
            .arg(&unfinished)
            .arg("-o")
            .arg(&merged),
    );
    assert!(
        err.contains("a.1-unfinished.h5: has 1 unfinished tasks (0 pending, 1 running)"),
        "{err}"
    );
    assert!(!merged.exists());
    let err = refused(
        memsweep()
            .args(["merge", "--combine"])
            .arg(&a0)
            .arg(&unfinished)
            .arg("-o")
            .arg(&merged),
    );
    assert!(err.contains("combine takes finished files only"), "{err}");
    let o = run_ok(
        memsweep()
            .args(["merge", "--combine"])
            .arg(&a0)
            .arg(&b1)
            .arg("-o")
            .arg(&merged),
    );
    assert!(String::from_utf8_lossy(&o.stdout).contains("combined 2 tasks from 2 files"));
    run_ok(
        memsweep()
            .arg("merge")
            .arg(&a0)
            .arg(&a1)
            .arg("-o")
            .arg(d.join("a.h5")),
    );
}

/// Two rows of a finished sweep are damaged — a value of row 1's stress curve and row 2's
/// amplitude in the task table changed, as a flipped byte would — : `status` lists both (exit
/// 2), report and export refuse the file naming the row, a resume is refused pointing to
/// `--rerun-damaged`, which reruns exactly those two rows (the job's amplitude restored) into a
/// file whose every result dataset equals the intact one's.
#[test]
fn damaged_rows_are_listed_refused_and_rerun() {
    let d = scratch("damaged");
    let j = job(
        &d,
        "four",
        3,
        "[seeds]\nfirst = 0\ncount = 2\n[aqs]\namplitudes = [0.001, 0.003]\n",
    );
    let out = d.join("out.h5");
    run_ok(
        memsweep()
            .arg("sweep")
            .arg(&j)
            .arg("-q")
            .arg("-o")
            .arg(&out),
    );
    let intact = d.join("intact.h5");
    std::fs::copy(&out, &intact).unwrap();
    let layout = SweepFile::open_read(&out).unwrap().layout;
    {
        let f = hdf5::File::open_rw(&out).unwrap();
        let stress = f.dataset("curves/stress").unwrap();
        let o = layout.curve_offset[1] as usize + 3;
        let v: Vec<f64> = stress.read_slice_1d(o..o + 1).unwrap().to_vec();
        stress
            .write_slice(&[f64::from_bits(v[0].to_bits() ^ 1)][..], o..o + 1)
            .unwrap();
        let amp = f.dataset("tasks/amplitude").unwrap();
        amp.write_slice(&[0.0030000001][..], 2..3).unwrap();
    }
    let o = memsweep().arg("status").arg(&out).output().unwrap();
    let (text, err) = (
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
    );
    assert_eq!(o.status.code(), Some(2), "{text}{err}");
    assert!(
        text.contains("damaged rows (2")
            && text.contains(
                "row 1, task 1 (aqs A=0.001 seed 1): /curves/stress does not match its checksum"
            )
            && text.contains(
                "row 2, task 2 (aqs A=0.0030000001 seed 0): /tasks does not match its checksum"
            ),
        "{text}"
    );
    let err = refused(
        memsweep()
            .arg("report")
            .arg(&out)
            .arg("-o")
            .arg(d.join("rep")),
    );
    assert!(err.contains("out.h5: is damaged: row 1, task 1"), "{err}");
    let err = refused(
        memsweep()
            .arg("export")
            .arg(&out)
            .arg("-o")
            .arg(d.join("exp")),
    );
    assert!(err.contains("(and 1 more row(s))"), "{err}");
    let err = refused(
        memsweep()
            .arg("sweep")
            .arg(&j)
            .arg("-q")
            .arg("-o")
            .arg(&out),
    );
    assert!(
        err.contains("2 row(s) of") && err.contains("--rerun-damaged"),
        "{err}"
    );
    let o = run_ok(
        memsweep()
            .arg("sweep")
            .arg(&j)
            .args(["--rerun-damaged", "-o"])
            .arg(&out),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("2 damaged row(s)") && err.contains("2 of 4 tasks to run"),
        "{err}"
    );
    let diff = differing_datasets(&out, &intact).unwrap();
    assert!(diff.is_empty(), "{diff:?}");
    run_ok(memsweep().arg("status").arg(&out));
}

/// A tmpfs mounted for a test, unmounted (lazily) when dropped.
struct Tmpfs(PathBuf);

impl Tmpfs {
    /// Mounts a tmpfs of `bytes` at `dir`; None (with the reason printed) where this machine
    /// does not let the test mount one (not root, no mount namespace rights).
    fn mount(dir: &Path, bytes: u64) -> Option<Tmpfs> {
        std::fs::create_dir_all(dir).unwrap();
        let o = std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={bytes}"), "tmpfs"])
            .arg(dir)
            .output();
        match o {
            Ok(o) if o.status.success() => Some(Tmpfs(dir.to_path_buf())),
            Ok(o) => {
                eprintln!(
                    "skipped: cannot mount a tmpfs here ({})",
                    String::from_utf8_lossy(&o.stderr).trim()
                );
                None
            }
            Err(e) => {
                eprintln!("skipped: cannot run mount ({e})");
                None
            }
        }
    }

    /// `mount -o remount,OPTIONS`.
    fn remount(&self, options: &str) {
        run_ok(
            std::process::Command::new("mount")
                .args(["-o", &format!("remount,{options}")])
                .arg(&self.0),
        );
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount")
            .arg("-l")
            .arg(&self.0)
            .status();
    }
}

/// The bytes a job's file needs by the up-front check (`Layout::bytes`).
fn layout_bytes(job: &Path) -> u64 {
    let j = memsweep::sweep::job::LoadedJob::load(job).unwrap();
    j.layout(None).bytes()
}

/// A disk that fills up during a sweep: a tmpfs with room for the up-front check (the datasets'
/// bytes and the lock file) but not for the whole file (its HDF5 metadata), so that the last
/// tasks' writes find no space. The sweep stops with exit 3, naming the device, its mount point
/// and the bytes needed, every finished task intact; once the tmpfs is larger the same command
/// resumes it into a file whose every result dataset equals an uninterrupted sweep's. Skipped
/// (with a message) where the machine cannot mount a tmpfs.
#[test]
fn a_full_disk_stops_the_sweep_resumably() {
    let d = scratch("full");
    let job = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/jobs/term.toml");
    let reference = d.join("reference.h5");
    run_ok(
        memsweep()
            .arg("sweep")
            .arg(&job)
            .arg("-q")
            .arg("-o")
            .arg(&reference),
    );
    let page = 4096u64;
    let need = layout_bytes(&job);
    let whole = std::fs::metadata(&reference).unwrap().len().div_ceil(page) * page;
    // The lock file takes a page; the check needs `need` after it.
    let size = (need + page).div_ceil(page) * page;
    assert!(
        whole > size,
        "the file ({whole} B) fits in {size} B: the test cannot fill the disk"
    );
    let Some(fs) = Tmpfs::mount(&d.join("mnt"), size) else {
        return;
    };
    let out = fs.0.join("out.h5");
    let o = memsweep()
        .arg("sweep")
        .arg(&job)
        .arg("-q")
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(3), "{err}");
    assert!(
        err.contains(&format!(
            "no space left on tmpfs (mounted at {})",
            fs.0.display()
        )) && err.contains("bytes (")
            && err.contains("every finished task is intact")
            && err.contains("resume with the same command"),
        "{err}"
    );
    let st = SweepFile::open_read(&out).unwrap().statuses().unwrap();
    let done = st.iter().filter(|&&s| s == Status::Done).count();
    assert!(done > 0 && done < st.len(), "{done} of {} done", st.len());
    fs.remount(&format!("size={}", 4 * size));
    run_ok(
        memsweep()
            .arg("sweep")
            .arg(&job)
            .arg("-q")
            .arg("-o")
            .arg(&out),
    );
    let diff = differing_datasets(&out, &reference).unwrap();
    assert!(diff.is_empty(), "{diff:?}");
}

/// An output that cannot be written is refused before anything runs, saying why: a file on a
/// read-only file system (a tmpfs remounted read-only: "read-only file system"), and a finished
/// file that a user other than its owner resumes ("permission denied", run as user nobody
/// through setpriv). Neither is called "not a readable HDF5 file"; `status` still reads both.
/// Each part is skipped (with a message) where the machine cannot set it up.
#[test]
fn an_unwritable_output_says_why() {
    let d = scratch("unwritable");
    let j = job(&d, "two", 2, TWO_SEEDS);
    if let Some(fs) = Tmpfs::mount(&d.join("mnt"), 8 << 20) {
        let out = fs.0.join("out.h5");
        run_ok(
            memsweep()
                .arg("sweep")
                .arg(&j)
                .arg("-q")
                .arg("-o")
                .arg(&out),
        );
        fs.remount("ro");
        let err = refused(
            memsweep()
                .arg("sweep")
                .arg(&j)
                .arg("-q")
                .arg("-o")
                .arg(&out),
        );
        assert!(
            err.contains(&format!(
                "cannot write {}: read-only file system",
                out.display()
            )),
            "{err}"
        );
        assert!(!err.contains("not a readable HDF5"), "{err}");
        run_ok(memsweep().arg("status").arg(&out));
    }
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("skipped: the permission check runs as root (it switches to user nobody)");
        return;
    }
    let shared = d.join("shared");
    std::fs::create_dir_all(&shared).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&shared, std::fs::Permissions::from_mode(0o777)).unwrap();
    let out = shared.join("out.h5");
    run_ok(
        memsweep()
            .arg("sweep")
            .arg(&j)
            .arg("-q")
            .arg("-o")
            .arg(&out),
    );
    std::fs::set_permissions(&out, std::fs::Permissions::from_mode(0o644)).unwrap();
    let as_nobody = |args: &[&str]| {
        let mut c = std::process::Command::new("setpriv");
        c.current_dir(env!("CARGO_MANIFEST_DIR"))
            .args(["--reuid=65534", "--regid=65534", "--clear-groups"])
            .arg(memsweep_bin())
            .args(args)
            .arg(&out);
        c.output()
    };
    let j = j.display().to_string();
    match as_nobody(&["status"]) {
        Ok(o) if o.status.success() => {}
        other => {
            eprintln!("skipped: cannot run memsweep as user nobody through setpriv ({other:?})");
            return;
        }
    }
    let o = as_nobody(&["sweep", &j, "-q", "-o"]).unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains(&format!(
            "cannot write {}: permission denied",
            out.display()
        )) && !err.contains("not a readable HDF5"),
        "{err}"
    );
}
