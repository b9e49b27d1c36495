//! Exports (`memsweep export`): the CSV tables hold the file's values bit for bit, and an
//! extended-XYZ state read back by `run --initial` is the stored state — running the same task
//! from it reproduces the task's results; the AQRD pattern in the XYZ is the task's own.

mod common;
use common::*;
use std::path::{Path, PathBuf};

fn scratch(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("export-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn sweep(d: &Path) -> PathBuf {
    let out = d.join("tiny.h5");
    run_ok(
        memsweep()
            .args(["sweep", "tests/jobs/tiny.toml", "-q", "-o"])
            .arg(&out),
    );
    out
}

/// A value of the CSV: empty is NaN, else the shortest round-trip decimal.
fn value(s: &str) -> f64 {
    if s.is_empty() {
        f64::NAN
    } else {
        s.parse().unwrap()
    }
}

fn same(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

#[test]
fn csv_holds_the_files_values_bit_for_bit() {
    let d = scratch("csv");
    let h5 = sweep(&d);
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

/// The per-particle pattern columns of an exported AQRD frame are the task's pattern,
/// regenerated from the seed on a fresh quench, bit for bit; and the file has every snapshot.
fn assert_xyz_pattern_is_the_tasks(text: &str, aqrd: &memsweep::Task, snapshots: usize) {
    let (c, _) = memsweep::Config::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/configs/tiny.toml"),
    )
    .unwrap();
    let (p0, _) = memsweep::simulate::initial_state(&c, aqrd.job_seed, aqrd.seed, None).unwrap();
    let mut ff =
        memsweep::model::ForceField::new(memsweep::model::Potential::Hertz, c.neighbors.skin);
    let pat = memsweep::simulate::task_pattern(&c, aqrd, &p0, &mut ff);
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(2)
        .take(c.system.n)
        .map(|l| {
            l.split_whitespace()
                .skip(1)
                .map(|v| v.parse().unwrap())
                .collect()
        })
        .collect();
    for (i, r) in rows.iter().enumerate() {
        assert!(
            same(r[4], pat.cx[i]) && same(r[5], pat.cy[i]),
            "particle {i}"
        );
    }
    assert_eq!(text.matches("frame=snapshot_").count(), snapshots);
}

#[test]
fn xyz_states_round_trip_through_initial() {
    let d = scratch("xyz");
    let h5 = sweep(&d);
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
    let h5 = sweep(&d);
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
