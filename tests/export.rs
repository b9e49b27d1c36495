//! Exports (`memsweep export`): the CSV tables hold the file's values bit for bit, with `NaN`
//! for a missing value; an extended-XYZ state read back by `run --initial` is the stored state —
//! running the same task from it reproduces the task's results; the AQRD pattern in the XYZ is
//! the task's own. The tools the exports are for read them: the tutorial's pandas code keeps
//! every AQS and AQRD group, and `ase.io.read` reads every frame with its box tilt and columns.
//! The HDF5 file describes itself as `store::schema` says, read with h5py.

mod common;
use common::*;
use std::path::{Path, PathBuf};
use std::process::Command;

fn scratch(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("export-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// One sweep of tests/jobs/tiny.toml (18 tasks: AQS at 2 amplitudes, AQRD at 2 ξ × 2
/// amplitudes, 3 seeds each) that every test of this file reads; run once, by the first test
/// that needs it.
fn sweep() -> PathBuf {
    static FILE: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    FILE.get_or_init(|| {
        let out = scratch("sweep").join("tiny.h5");
        run_ok(
            memsweep()
                .args(["sweep", "tests/jobs/tiny.toml", "-q", "-o"])
                .arg(&out),
        );
        out
    })
    .clone()
}

/// A python3 that can import `module` (Debian's packages live with /usr/bin/python3; a
/// python3 earlier on PATH may lack them). None is a failure, not a skip: the test suite needs
/// it, and `scripts/bootstrap.sh --test` (which CI runs) installs `package`.
fn python_with(module: &str, package: &str) -> &'static str {
    ["/usr/bin/python3", "python3"]
        .into_iter()
        .find(|p| {
            Command::new(p)
                .args(["-c", &format!("import {module}")])
                .output()
                .is_ok_and(|o| o.status.success())
        })
        .unwrap_or_else(|| {
            panic!(
                "no python3 here can import {module}: this test runs it on a real export; \
                 install the Debian package {package} (scripts/bootstrap.sh --test does, as CI)"
            )
        })
}

/// The line of `out` that starts with `tag`, parsed as JSON.
fn tagged_json(out: &std::process::Output, tag: &str) -> serde_json::Value {
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text
        .lines()
        .find_map(|l| l.strip_prefix(tag))
        .unwrap_or_else(|| panic!("no line {tag} in the output:\n{text}"));
    serde_json::from_str(line).unwrap()
}

/// A number that python wrote as `repr(float(x))` into a JSON string (parsed by Rust, exactly).
fn f64_of(v: &serde_json::Value) -> f64 {
    v.as_str()
        .unwrap_or_else(|| panic!("not a number string: {v}"))
        .parse()
        .unwrap()
}

/// A value of the CSV: `NaN` or the shortest round-trip decimal; never empty.
fn value(s: &str) -> f64 {
    assert!(!s.is_empty(), "an empty CSV field");
    s.parse().unwrap()
}

fn same(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

#[test]
fn csv_holds_the_files_values_bit_for_bit() {
    let d = scratch("csv");
    let h5 = sweep();
    let ex = d.join("csv");
    run_ok(
        memsweep()
            .arg("export")
            .arg(&h5)
            .args(["--format", "csv", "-o"])
            .arg(&ex),
    );
    let f = memsweep::store::SweepFile::open_read(&h5).unwrap();
    let text = std::fs::read_to_string(ex.join("summary.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), f.layout.rows());
    let col = |name: &str| head.iter().position(|h| *h == name).unwrap();
    // One missing-value convention: no empty field anywhere; an AQS task's ξ (it has none, NaN
    // in the file) and its κ₀ (NaN) are `NaN`, as in the report's tables.
    assert!(rows.iter().flatten().all(|v| !v.is_empty()), "{text}");
    for row in rows.iter().filter(|r| r[col("protocol")] == "aqs") {
        assert_eq!((row[col("xi")], row[col("kappa0")]), ("NaN", "NaN"));
    }
    assert_eq!(
        rows.iter().filter(|r| r[col("xi")] == "NaN").count(),
        f.layout.tasks.iter().filter(|t| t.xi.is_none()).count()
    );
    let mut checked = 0;
    for fld in memsweep::store::schema::FLOAT_FIELDS {
        let want = f.float_column(fld.name).unwrap();
        let c = col(fld.name);
        for (r, row) in rows.iter().enumerate() {
            let got = value(row[c]);
            assert!(
                same(got, want[row[0].parse::<usize>().unwrap()]),
                "{} row {r}",
                fld.name
            );
            checked += 1;
        }
    }
    for fld in memsweep::store::schema::INT_FIELDS {
        let want = f.int_column(fld.name).unwrap();
        let c = col(fld.name);
        for row in &rows {
            assert_eq!(
                row[c].parse::<u64>().unwrap(),
                want[row[0].parse::<usize>().unwrap()]
            );
            checked += 1;
        }
    }
    let (msd, t) = (f.msd().unwrap(), f.layout.cycles);
    for row in &rows {
        let r: usize = row[0].parse().unwrap();
        for k in 1..=t {
            assert!(same(
                value(row[col(&format!("msd_{k}"))]),
                msd[r * t + k - 1]
            ));
        }
    }
    assert!(checked > 500, "{checked}");
    // One task's curve.
    let id = f.layout.tasks[4].id;
    let curve = f.curve(4).unwrap();
    let text = std::fs::read_to_string(ex.join("curves").join(format!("task_{id}.csv"))).unwrap();
    for (k, line) in text.lines().skip(1).enumerate() {
        let v: Vec<&str> = line.split(',').collect();
        assert!(same(value(v[1]), curve.strain[k]) && same(value(v[2]), curve.stress[k]));
        assert!(same(value(v[3]), curve.energy[k]) && same(value(v[4]), curve.work[k]));
        assert_eq!(v[5].parse::<u32>().unwrap(), curve.iterations[k]);
    }
    assert_eq!(text.lines().count(), curve.strain.len() + 1);
}

/// `memsweep run` of the AQS task `t` (2 cycles, tests/configs/tiny.toml) from `initial`.
fn run_from(
    t: &memsweep::Task,
    initial: &Path,
    extra: &[&str],
    out: &Path,
) -> memsweep::store::SweepFile {
    run_ok(
        tiny_run("aqs")
            .args([
                "--amplitude",
                &t.amplitude.to_string(),
                "--seed",
                &t.seed.to_string(),
                "--job-seed",
                &t.job_seed.to_string(),
                "--cycles",
                "2",
                "-q",
                "--initial",
            ])
            .arg(initial)
            .args(extra)
            .arg("-o")
            .arg(out),
    );
    memsweep::store::SweepFile::open_read(out).unwrap()
}

/// The pattern (cx, cy) of the AQRD task `t` of tests/configs/tiny.toml, regenerated from its
/// seed on a fresh quench.
fn regenerated_pattern(t: &memsweep::Task) -> (Vec<f64>, Vec<f64>) {
    let (c, _) = memsweep::Config::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/configs/tiny.toml"),
    )
    .unwrap();
    let (p0, _) = memsweep::simulate::initial_state(&c, t.job_seed, t.seed, None).unwrap();
    let mut ff =
        memsweep::model::ForceField::new(memsweep::model::Potential::Hertz, c.neighbors.skin);
    let pat = memsweep::simulate::task_pattern(&c, t, &p0, &mut ff);
    (pat.cx, pat.cy)
}

/// Per particle (cx, cy) is the task's pattern, bit for bit.
#[track_caller]
fn assert_pattern_is_the_tasks(pattern: &[Vec<f64>], aqrd: &memsweep::Task) {
    let (cx, cy) = regenerated_pattern(aqrd);
    assert_eq!(pattern.len(), cx.len());
    for (i, c) in pattern.iter().enumerate() {
        assert!(same(c[0], cx[i]) && same(c[1], cy[i]), "particle {i}");
    }
}

/// The per-particle pattern columns of an exported AQRD frame (after species, x, y, z, radius
/// and size_class) are the task's pattern; and the file has every snapshot.
fn assert_xyz_pattern_is_the_tasks(text: &str, aqrd: &memsweep::Task, snapshots: usize) {
    let n = text.lines().next().unwrap().trim().parse().unwrap();
    let pattern: Vec<Vec<f64>> = text
        .lines()
        .skip(2)
        .take(n)
        .map(|l| {
            l.split_whitespace()
                .skip(6)
                .map(|v| v.parse().unwrap())
                .collect()
        })
        .collect();
    assert_pattern_is_the_tasks(&pattern, aqrd);
    assert_eq!(text.matches("frame=snapshot_").count(), snapshots);
}

#[test]
fn xyz_states_round_trip_through_initial() {
    let d = scratch("xyz");
    let h5 = sweep();
    let ex = d.join("xyz");
    let f = memsweep::store::SweepFile::open_read(&h5).unwrap();
    // Row 0: AQS A = 0.001 seed 0; an AQRD row for the pattern.
    let aqs = &f.layout.tasks[0];
    let aqrd = f.layout.tasks.iter().find(|t| t.xi.is_some()).unwrap();
    run_ok(
        memsweep()
            .arg("export")
            .arg(&h5)
            .args(["--format", "xyz", "--tasks"])
            .arg(format!("{},{}", aqs.id, aqrd.id))
            .arg("-o")
            .arg(&ex),
    );
    // The same task from the exported initial state and from the HDF5 file's stored one: the
    // same state, hence the same results bit for bit; and the original task's to rounding (the
    // stored state is the quench's, wrapped into the box: sums over wrapped coordinates round
    // differently, ~1e-12 relative, far below the 1e-9 σ agreement of two converged runs).
    let from_xyz = run_from(
        aqs,
        &ex.join(format!("task_{}.xyz", aqs.id)),
        &["--initial-snapshot", "initial"],
        &d.join("from-xyz.h5"),
    );
    let from_h5 = run_from(aqs, &h5, &["--initial-row", "0"], &d.join("from-h5.h5"));
    let diff = memsweep::store::compare::differing_datasets(&from_xyz.path, &from_h5.path).unwrap();
    assert!(diff.is_empty(), "{diff:?}");
    // Tolerance 1e-9 of each quantity's scale: γ₀ and I of this elastic loop sit at the
    // numerical floor (γ₀ ≈ 3e-11 of γmax = 1e-3), so their scales are γmax and σmax·γmax.
    let sigma = f.float_column("sigma_max").unwrap()[0];
    for (name, scale) in [
        ("sigma_max", sigma),
        ("gamma_0", aqs.amplitude),
        ("loop_area", sigma * aqs.amplitude),
        ("mu0_aqs", f.float_column("mu0_aqs").unwrap()[0]),
        (
            "energy_end_per_particle",
            f.float_column("energy_end_per_particle").unwrap()[0],
        ),
    ] {
        let (a, b) = (
            f.float_column(name).unwrap()[0],
            from_xyz.float_column(name).unwrap()[0],
        );
        assert!((a - b).abs() <= 1e-9 * scale.abs(), "{name}: {a} vs {b}");
    }
    assert_eq!(
        f.snapshots(0).unwrap().0,
        from_xyz.snapshots(0).unwrap().0,
        "initial positions"
    );
    let text = std::fs::read_to_string(ex.join(format!("task_{}.xyz", aqrd.id))).unwrap();
    assert_xyz_pattern_is_the_tasks(&text, aqrd, f.layout.cycles + 1);
}

/// `plan --calibrate`: a sweep file prices its own job at exactly its tasks' wall time (Σ over
/// tasks of steps × Σ wall / Σ steps of the task's group = Σ wall); a task of an amplitude the
/// file lacks takes the nearest amplitude of its ξ on a log scale; a file of another N is
/// refused, naming the file and the option.
#[test]
fn plan_calibrated_on_a_sweep_prices_tasks_by_their_groups_wall_time() {
    use memsweep::commands::plan::{plan_calibrated, Calibration};
    let d = scratch("calibrate");
    let h5 = sweep();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let f = memsweep::store::SweepFile::open_read(&h5).unwrap();
    let wall = f.wall_seconds().unwrap();
    let cal = Calibration::from_file(&h5, 64).unwrap();
    assert_eq!(cal.rows, f.layout.rows());
    let own = memsweep::sweep::job::LoadedJob::load(&root.join("tests/jobs/tiny.toml")).unwrap();
    let p = plan_calibrated(&own, &cal).unwrap();
    let total: f64 = wall.iter().sum();
    assert!(
        (p.core_hours * 3600.0 - total).abs() <= 1e-12 * total,
        "{} h vs {total} s",
        p.core_hours
    );
    // AQS at 0.002 (not in the file): priced at 0.003's cost per step (|ln 1.5| < |ln 2|).
    let job = d.join("other.toml");
    std::fs::write(
        &job,
        format!(
            "name = \"other\"\nconfig = \"{}\"\njob_seed = 7\n[seeds]\nfirst = 0\ncount = 2\n[aqs]\namplitudes = [0.002]\n",
            root.join("tests/configs/tiny.toml").display()
        ),
    )
    .unwrap();
    let other = memsweep::sweep::job::LoadedJob::load(&job).unwrap();
    let rows: Vec<usize> = (0..f.layout.rows())
        .filter(|&r| f.layout.tasks[r].xi.is_none() && f.layout.tasks[r].amplitude == 0.003)
        .collect();
    let ms = 1000.0 * rows.iter().map(|&r| wall[r]).sum::<f64>()
        / rows.iter().map(|&r| f.layout.steps(r) as f64).sum::<f64>();
    let want = other.total_steps() as f64 * ms / 3.6e6;
    let got = plan_calibrated(&other, &cal).unwrap().core_hours;
    assert!((got - want).abs() <= 1e-12 * want, "{got} vs {want}");
    let e = Calibration::from_file(&h5, 128)
        .err()
        .expect("another N")
        .to_string();
    assert!(
        e.contains("tiny.h5") && e.contains("--calibrate") && e.contains("N = 64"),
        "{e}"
    );
}

/// The pandas code of docs/tutorial.md (the block after `<!-- pandas-snippet -->`) runs on a real
/// export and keeps every task: one group per (protocol, ξ, amplitude) of the file — the AQS
/// ones too, whose ξ is NaN — each with its number of seeds and its mean σmax.
#[test]
fn the_tutorials_pandas_code_keeps_the_aqs_and_aqrd_groups() {
    let d = scratch("pandas");
    let h5 = sweep();
    run_ok(
        memsweep()
            .arg("export")
            .arg(&h5)
            .arg("-o")
            .arg(d.join("export")),
    );
    let code = doc_python_block("docs/tutorial.md", "<!-- pandas-snippet -->");
    // The snippet's own groupby `g` and its means `means`, one row per group.
    let check = r#"
import json
m = means.reset_index()
m["n"] = g.size().values
print("GROUPS " + json.dumps([[r.protocol, repr(float(r.xi)), repr(float(r.amplitude)), int(r.n),
                               repr(float(r.sigma_max))] for r in m.itertuples()]))
"#;
    std::fs::write(d.join("snippet.py"), format!("{code}{check}")).unwrap();
    let python = python_with("pandas", "python3-pandas");
    let out = run_ok(Command::new(python).arg("snippet.py").current_dir(&d));
    let groups = tagged_json(&out, "GROUPS ");
    let f = memsweep::store::SweepFile::open_read(&h5).unwrap();
    let sigma = f.float_column("sigma_max").unwrap();
    let groups = groups.as_array().unwrap();
    // tiny.toml: 2 AQS amplitudes and 2 ξ × 2 AQRD amplitudes, 3 seeds each.
    assert_eq!(groups.len(), 6, "{groups:?}");
    let mut aqs = 0;
    for g in groups {
        let (protocol, xi, amplitude) = (g[0].as_str().unwrap(), f64_of(&g[1]), f64_of(&g[2]));
        let rows: Vec<usize> = (0..f.layout.rows())
            .filter(|&r| {
                let t = &f.layout.tasks[r];
                t.protocol.name() == protocol
                    && t.amplitude == amplitude
                    && t.xi.map_or(xi.is_nan(), |x| x == xi)
            })
            .collect();
        assert_eq!(protocol == "aqs", xi.is_nan(), "{g}");
        aqs += usize::from(protocol == "aqs");
        assert_eq!((g[3].as_u64().unwrap(), rows.len()), (3, 3), "{g}");
        let want = rows.iter().map(|&r| sigma[r]).sum::<f64>() / 3.0;
        assert_rel(f64_of(&g[4]), want, 1e-12, &format!("mean σmax of {g}"));
    }
    assert_eq!(aqs, 2, "both AQS groups kept: {groups:?}");
}

/// `ase.io.read(index=":")` reads an exported AQS and AQRD task: every frame, the positions,
/// the cell with the Lees-Edwards tilt (γmax·L at the AQS snapshots, 0 at the initial state and
/// for AQRD), periodic in x and y, the species (C small, Si large), `size_class` and `radius`
/// as in the HDF5 file, and the AQRD pattern as the task's own.
#[test]
fn ase_reads_the_exported_frames_as_the_file_holds_them() {
    let d = scratch("ase");
    let h5 = sweep();
    let f = memsweep::store::SweepFile::open_read(&h5).unwrap();
    let aqs = f.layout.tasks.iter().position(|t| t.xi.is_none()).unwrap();
    let aqrd = f.layout.tasks.iter().position(|t| t.xi.is_some()).unwrap();
    let (aqs_id, aqrd_id) = (f.layout.tasks[aqs].id, f.layout.tasks[aqrd].id);
    run_ok(
        memsweep()
            .arg("export")
            .arg(&h5)
            .args(["--format", "xyz", "--tasks", &format!("{aqs_id},{aqrd_id}")])
            .arg("-o")
            .arg(&d),
    );
    let script = r#"
import json, sys
import ase.io
out = []
for path in sys.argv[1:]:
    frames = []
    for a in ase.io.read(path, index=":"):
        r = lambda xs: [repr(float(x)) for x in xs]
        frames.append({
            "frame": a.info["frame"],
            "symbols": a.get_chemical_symbols(),
            "positions": [r(p) for p in a.get_positions()],
            "cell": [r(v) for v in a.get_cell()],
            "pbc": [bool(p) for p in a.get_pbc()],
            "radius": r(a.arrays["radius"]),
            "size_class": [int(c) for c in a.arrays["size_class"]],
            "pattern": [r(c) for c in a.arrays["pattern"]] if "pattern" in a.arrays else None,
        })
    out.append(frames)
print("FRAMES " + json.dumps(out))
"#;
    std::fs::write(d.join("read.py"), script).unwrap();
    let python = python_with("ase.io", "python3-ase");
    let out = run_ok(
        Command::new(python)
            .arg(d.join("read.py"))
            .arg(d.join(format!("task_{aqs_id}.xyz")))
            .arg(d.join(format!("task_{aqrd_id}.xyz"))),
    );
    let files = tagged_json(&out, "FRAMES ");
    let (n, cycles) = (f.layout.n, f.layout.cycles);
    let box_l = f.float_column("box_l").unwrap();
    for (row, frames) in [aqs, aqrd].into_iter().zip(files.as_array().unwrap()) {
        let task = &f.layout.tasks[row];
        let l = box_l[row];
        let (initial, snapshots, radius) = f.snapshots(row).unwrap();
        let frames = frames.as_array().unwrap();
        assert_eq!(frames.len(), cycles + 2, "initial + snapshots 0..=T");
        for (k, fr) in frames.iter().enumerate() {
            let (name, want, strain) = match k {
                0 => ("initial".to_string(), &initial[..], 0.0),
                _ => (
                    format!("snapshot_{}", k - 1),
                    &snapshots[(k - 1) * n * 2..k * n * 2],
                    if task.xi.is_none() {
                        task.amplitude
                    } else {
                        0.0
                    },
                ),
            };
            let what = format!("task {} frame {name}", task.id);
            assert_eq!(fr["frame"], name.as_str(), "{what}");
            let cell: Vec<Vec<f64>> = fr["cell"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_array().unwrap().iter().map(f64_of).collect())
                .collect();
            let tilt = strain * l;
            assert_eq!(
                cell,
                [[l, 0.0, 0.0], [tilt, l, 0.0], [0.0, 0.0, 1.0]],
                "{what}: cell"
            );
            assert_eq!(fr["pbc"], serde_json::json!([true, true, false]), "{what}");
            let pos = fr["positions"].as_array().unwrap();
            assert_eq!(pos.len(), n, "{what}");
            for (i, p) in pos.iter().enumerate() {
                let p: Vec<f64> = p.as_array().unwrap().iter().map(f64_of).collect();
                // The file's real positions, through x = s_x + γ s_y and back (rounding only).
                assert!(
                    (p[0] - want[2 * i]).abs() <= 1e-13 * l
                        && p[1] == want[2 * i + 1]
                        && p[2] == 0.0,
                    "{what}: particle {i} at {p:?}, the file has ({}, {})",
                    want[2 * i],
                    want[2 * i + 1]
                );
            }
            let radii: Vec<f64> = fr["radius"]
                .as_array()
                .unwrap()
                .iter()
                .map(f64_of)
                .collect();
            assert_eq!(radii, radius, "{what}: radius");
            for i in 0..n {
                let large = radius[i] > 0.6;
                assert_eq!(
                    fr["size_class"][i],
                    u64::from(large),
                    "{what}: particle {i}"
                );
                assert_eq!(
                    fr["symbols"][i],
                    if large { "Si" } else { "C" },
                    "{what}: particle {i}"
                );
            }
            assert_eq!(fr["pattern"].is_null(), task.xi.is_none(), "{what}");
        }
        if task.xi.is_some() {
            let pattern: Vec<Vec<f64>> = frames[0]["pattern"]
                .as_array()
                .unwrap()
                .iter()
                .map(|c| c.as_array().unwrap().iter().map(f64_of).collect())
                .collect();
            assert_pattern_is_the_tasks(&pattern, task);
        }
    }
}

/// Walked with h5py (`visititems`), a sweep file of the tiny job (curves and snapshots recorded)
/// is self-describing as `store::schema` says: its groups and datasets are exactly the schema's
/// objects, each with a non-empty `description` equal to the schema's, `units` exactly where the
/// schema gives units (and equal to them), `names` exactly on the two code datasets as a string
/// array whose entry at each row's code is that row's protocol and status as memsweep reads
/// them; the root has every root attribute of the schema, `schema` and `description` among
/// them. The second h5py snippet of docs/file-format.md prints one line per object.
#[test]
fn h5py_finds_every_group_and_dataset_described() {
    let d = scratch("described");
    let h5 = sweep();
    let script = r#"
import json, sys
import h5py
import numpy as np

def value(v):
    if isinstance(v, np.ndarray):
        return [x.decode() if isinstance(x, bytes) else str(x) for x in v.tolist()]
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.integer):
        return int(v)
    return str(v)

def attrs(o):
    return {k: value(o.attrs[k]) for k in o.attrs}

with h5py.File(sys.argv[1], "r") as f:
    objects = {}
    def visit(name, obj):
        kind = "group" if isinstance(obj, h5py.Group) else "dataset"
        objects[name] = {"kind": kind, "attrs": attrs(obj)}
    f.visititems(visit)
    t = f["tasks"]
    coded = {n: [str(x) for x in t[n].attrs["names"][t[n][:]]] for n in ("protocol", "status")}
    print("WALK " + json.dumps({"root": attrs(f), "objects": objects, "coded": coded}))
"#;
    std::fs::write(d.join("walk.py"), script).unwrap();
    let python = python_with("h5py", "python3-h5py");
    let out = run_ok(Command::new(python).arg(d.join("walk.py")).arg(&h5));
    let walk = tagged_json(&out, "WALK ");
    use memsweep::store::schema::{self, ObjectKind};
    let schema_objects = schema::objects();

    let root = walk["root"].as_object().unwrap();
    let mut root_names: Vec<&str> = root.keys().map(|k| k.as_str()).collect();
    let mut want_root: Vec<&str> = schema::ROOT_ATTRIBUTES.iter().map(|a| a.name).collect();
    root_names.sort();
    want_root.sort();
    assert_eq!(root_names, want_root, "the root attributes");
    assert_eq!(root["schema"], schema::schema_attribute().as_str());
    assert_eq!(root["schema"], "memsweep-sweep 5, docs/file-format.md");
    assert_eq!(root["format_version"], 5);
    assert_eq!(root["description"], schema::ROOT_DESCRIPTION);

    let objects = walk["objects"].as_object().unwrap();
    let mut found: Vec<&str> = objects.keys().map(|k| k.as_str()).collect();
    let mut want: Vec<String> = schema_objects
        .iter()
        .filter(|o| !o.name.is_empty())
        .map(|o| o.path())
        .collect();
    found.sort();
    want.sort();
    assert_eq!(
        found, want,
        "the file's groups and datasets are the schema's"
    );
    let mut with_units = 0;
    for o in schema_objects.iter().filter(|o| !o.name.is_empty()) {
        let got = &objects[&o.path()];
        let what = o.shown();
        let kind = match o.kind {
            ObjectKind::Group => "group",
            ObjectKind::Dataset => "dataset",
        };
        assert_eq!(got["kind"], kind, "{what}");
        let attrs = got["attrs"].as_object().unwrap();
        let desc = attrs["description"].as_str().unwrap_or("");
        assert!(!desc.trim().is_empty(), "{what}: no description");
        assert_eq!(desc, o.description, "{what}");
        assert_eq!(
            attrs.get("units").and_then(|u| u.as_str()),
            o.units,
            "{what}: units"
        );
        with_units += usize::from(o.units.is_some());
        let names = attrs.get("names").map(|n| {
            n.as_array()
                .unwrap_or_else(|| panic!("{what}: names is not an array: {n}"))
                .iter()
                .map(|s| s.as_str().unwrap().to_string())
                .collect::<Vec<_>>()
        });
        assert_eq!(
            names,
            o.names.map(|n| n.iter().map(|s| s.to_string()).collect()),
            "{what}: names"
        );
        let extra: Vec<&String> = attrs
            .keys()
            .filter(|k| !["description", "units", "names"].contains(&k.as_str()))
            .collect();
        assert!(extra.is_empty(), "{what}: other attributes {extra:?}");
    }
    // Lengths, energies, stresses and the MSDs at least (tasks/xi, summary/*, curves/*, …).
    assert!(with_units >= 25, "{with_units} datasets with units");
    assert_eq!(
        objects["summary/sigma_max"]["attrs"]["units"], "E/d^2",
        "σmax is a stress"
    );
    assert!(objects["summary/gamma_0"]["attrs"].get("units").is_none());

    // The names at each row's code are what memsweep reads the row as.
    let f = memsweep::store::SweepFile::open_read(&h5).unwrap();
    let protocols: Vec<&str> = f.layout.tasks.iter().map(|t| t.protocol.name()).collect();
    let statuses: Vec<&str> = f.statuses().unwrap().iter().map(|s| s.name()).collect();
    assert_eq!(walk["coded"]["protocol"], serde_json::json!(protocols));
    assert_eq!(walk["coded"]["status"], serde_json::json!(statuses));
    // tiny.toml: 6 AQS and 12 AQRD tasks, all done.
    assert_eq!(protocols.iter().filter(|&&p| p == "aqs").count(), 6);
    assert_eq!(protocols.iter().filter(|&&p| p == "aqrd").count(), 12);
    assert!(statuses.iter().all(|&s| s == "done"), "{statuses:?}");

    // The documented snippet: the schema line, then one line per group and dataset.
    let code = doc_python_block("docs/file-format.md", "<!-- h5py-attributes-snippet -->");
    std::fs::write(d.join("attributes.py"), code).unwrap();
    let out = run_ok(Command::new(python).arg(d.join("attributes.py")).arg(&h5));
    let text = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], schema::schema_attribute(), "{text}");
    assert_eq!(lines.len(), 1 + want.len(), "{text}");
    assert!(
        lines
            .iter()
            .any(|l| l.starts_with("summary/sigma_max E/d^2 σmax")),
        "{text}"
    );
}
