//! Comparing the result datasets of two sweep files (determinism checks, torture test).
//! Everything a task computes is compared bit for bit (NaN included); the diagnostics that are
//! not deterministic — wall times, attempt counts and the creation time — are not.

use super::schema::{ERROR_BYTES, FLOAT_FIELDS, INT_FIELDS};
use super::{StoreError, SweepFile};
use hdf5::types::FixedUnicode;
use std::path::Path;

/// Datasets compared, with their element type.
fn datasets() -> Vec<(String, &'static str)> {
    let mut v: Vec<(String, &'static str)> = Vec::new();
    for f in FLOAT_FIELDS {
        v.push((format!("summary/{}", f.name), "f64"));
    }
    for f in INT_FIELDS {
        v.push((format!("summary/{}", f.name), "u64"));
    }
    for c in super::schema::CURVE_F64 {
        v.push((format!("curves/{c}"), "f64"));
    }
    for c in super::schema::PER_CYCLE {
        v.push((c.to_string(), "f64"));
    }
    for (n, t) in [
        ("curves/iterations", "u32"),
        ("drops/step", "u32"),
        ("drops/strain", "f64"),
        ("drops/size", "f64"),
        ("snapshots/initial", "f64"),
        ("snapshots/positions", "f64"),
        ("snapshots/radius", "f64"),
        ("tasks/id", "u64"),
        ("tasks/protocol", "u8"),
        ("tasks/xi", "f64"),
        ("tasks/amplitude", "f64"),
        ("tasks/seed", "u64"),
        ("tasks/job_seed", "u64"),
        ("tasks/steps_per_amplitude", "u64"),
        ("tasks/status", "u8"),
        ("tasks/error", "str"),
    ] {
        v.push((n.to_string(), t));
    }
    v
}

/// Names of the result datasets whose contents differ (empty: identical). Unused drop slots
/// (beyond each task's count) are excluded: they hold whatever the file system gave.
pub fn differing_datasets(a: &Path, b: &Path) -> Result<Vec<String>, StoreError> {
    let fa = SweepFile::open_read(a)?;
    let fb = SweepFile::open_read(b)?;
    let mut out = Vec::new();
    if fa.layout != fb.layout {
        out.push("layout (tasks, offsets)".to_string());
        return Ok(out);
    }
    let drops_a = fa.int_column("stress_drops_last_cycle")?;
    let used = |i: usize| -> bool {
        // Index i of a drops dataset is used if it falls within a task's count.
        let l = &fa.layout;
        let r = l.drop_offset.partition_point(|&o| o as usize <= i) - 1;
        (i - l.drop_offset[r] as usize) < drops_a[r] as usize
    };
    let io = |p: &Path| {
        let p = p.display().to_string();
        move |e: hdf5::Error| StoreError::Io {
            path: p.clone(),
            message: e.to_string(),
        }
    };
    for (name, ty) in datasets() {
        let (da, db) = (
            fa.hdf5().dataset(&name).map_err(io(a))?,
            fb.hdf5().dataset(&name).map_err(io(b))?,
        );
        let drops = name.starts_with("drops/");
        let same = match ty {
            "f64" => {
                let (x, y): (Vec<f64>, Vec<f64>) =
                    (da.read_raw().map_err(io(a))?, db.read_raw().map_err(io(b))?);
                x.len() == y.len()
                    && (0..x.len()).all(|i| (drops && !used(i)) || x[i].to_bits() == y[i].to_bits())
            }
            "u64" => {
                let (x, y): (Vec<u64>, Vec<u64>) =
                    (da.read_raw().map_err(io(a))?, db.read_raw().map_err(io(b))?);
                x == y
            }
            "u32" => {
                let (x, y): (Vec<u32>, Vec<u32>) =
                    (da.read_raw().map_err(io(a))?, db.read_raw().map_err(io(b))?);
                x.len() == y.len() && (0..x.len()).all(|i| (drops && !used(i)) || x[i] == y[i])
            }
            "u8" => {
                let (x, y): (Vec<u8>, Vec<u8>) =
                    (da.read_raw().map_err(io(a))?, db.read_raw().map_err(io(b))?);
                x == y
            }
            _ => {
                let x: Vec<FixedUnicode<ERROR_BYTES>> = da.read_raw().map_err(io(a))?;
                let y: Vec<FixedUnicode<ERROR_BYTES>> = db.read_raw().map_err(io(b))?;
                x.iter()
                    .map(|s| s.as_str())
                    .eq(y.iter().map(|s| s.as_str()))
            }
        };
        if !same {
            out.push(name);
        }
    }
    Ok(out)
}
