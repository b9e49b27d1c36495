//! `--initial` of `memsweep run`: the state to drive instead of the seed's quench, from a
//! memsweep .h5 file (a finished row's initial state or snapshot t), extended XYZ
//! (`model::xyz`) or the plain-text format (`model::snapshot`), and its check against the
//! config (N and box).

use super::run::RunArgs;
use super::{CommandError, CLI};
use crate::config::Config;
use crate::error::InputError;
use crate::model::snapshot::parse_text;
use crate::model::Packing;
use crate::store::{Layout, SweepFile};
use crate::task::Protocol;
use std::path::Path;

/// The `--initial` state, if given; `--initial-snapshot`/`--initial-row` without it are errors.
pub(super) fn initial_from_args(args: &RunArgs) -> Result<Option<Packing>, CommandError> {
    match &args.initial {
        Some(p) => Ok(Some(load_initial(
            p,
            args.initial_snapshot.as_deref(),
            args.initial_row,
        )?)),
        None => {
            for (key, given) in [
                ("--initial-snapshot", args.initial_snapshot.is_some()),
                ("--initial-row", args.initial_row.is_some()),
            ] {
                if given {
                    return Err(
                        InputError::new(CLI, key, "applies only with --initial FILE.h5").into(),
                    );
                }
            }
            Ok(None)
        }
    }
}

/// Checks that an `--initial` state has the config's N and box.
pub(super) fn check_initial_fits(
    p: &Packing,
    config: &Config,
    args: &RunArgs,
) -> Result<(), CommandError> {
    // The state's box must be the config's: a different L is a different φ, which the
    // file's config_text would misstate.
    let want_l = crate::input::box_length(config);
    if p.n() == config.system.n && (p.box_l - want_l).abs() > 1e-9 * want_l {
        return Err(InputError::new(
            args.initial.as_ref().unwrap().display().to_string(),
            "L",
            format!(
                "is {} (φ = {:.6}) but the config's box for N = {} at φ = {} is L = {}; use a config with that φ, or a state in this box",
                p.box_l,
                p.packing_fraction(),
                config.system.n,
                config.system.phi,
                want_l
            ),
        )
        .into());
    }
    if p.n() != config.system.n {
        return Err(InputError::new(
            args.initial.as_ref().unwrap().display().to_string(),
            "N",
            format!(
                "is {} but [system] n = {} in {}; use a config with the same N",
                p.n(),
                config.system.n,
                args.config.display()
            ),
        )
        .into());
    }
    Ok(())
}

/// Reads `--initial`: a memsweep .h5 file (a row's initial state or snapshot t), extended XYZ,
/// or the plain-text format of `model::snapshot`. A text file is read once, for both the format
/// test and the parse; an .h5 file only through HDF5.
pub fn load_initial(
    path: &Path,
    snapshot: Option<&str>,
    row: Option<usize>,
) -> Result<Packing, CommandError> {
    let shown = path.display().to_string();
    if is_hdf5_file(path, &shown)? {
        return load_h5_initial(path, snapshot.unwrap_or("initial"), row.unwrap_or(0), shown);
    }
    let text = crate::config::read_text(path);
    if text.as_deref().is_ok_and(is_extended_xyz) {
        load_xyz_initial(text, snapshot, row, &shown)
    } else {
        load_text_initial(text, snapshot, row, &shown)
    }
}

/// Whether `path` starts with the HDF5 signature (only its first 8 bytes are read); a missing
/// or unreadable file is an input error.
fn is_hdf5_file(path: &Path, shown: &str) -> Result<bool, CommandError> {
    use std::io::Read as _;
    let mut head = Vec::with_capacity(8);
    std::fs::File::open(path)
        .and_then(|f| f.take(8).read_to_end(&mut head))
        .map_err(|e| {
            InputError::whole(
                shown.to_string(),
                if e.kind() == std::io::ErrorKind::NotFound {
                    "no such file".to_string()
                } else {
                    format!("cannot be read: {e}")
                },
            )
        })?;
    Ok(head == b"\x89HDF\r\n\x1a\n")
}

/// Whether `text` looks like extended XYZ: a particle count, then a line with `Lattice=`.
fn is_extended_xyz(text: &str) -> bool {
    let mut l = text.lines();
    l.next().is_some_and(|a| a.trim().parse::<usize>().is_ok())
        && l.next().is_some_and(|b| b.contains("Lattice="))
}

/// An extended-XYZ `--initial` (its text as read): its initial frame or snapshot t
/// (`--initial-snapshot`).
fn load_xyz_initial(
    text: Result<String, InputError>,
    snapshot: Option<&str>,
    row: Option<usize>,
    shown: &str,
) -> Result<Packing, CommandError> {
    refuse_h5_only(&[("--initial-row", row.is_some())], shown, "extended XYZ")?;
    let which = match snapshot {
        None => None,
        Some("initial") => Some("initial".to_string()),
        Some(t) => Some(format!("snapshot_{t}")),
    };
    Ok(crate::model::xyz::parse_xyz(
        &text?,
        which.as_deref(),
        shown,
    )?)
}

/// A plain-text `--initial` (`model::snapshot`; its text as read), refusing the .h5-only
/// options.
fn load_text_initial(
    text: Result<String, InputError>,
    snapshot: Option<&str>,
    row: Option<usize>,
    shown: &str,
) -> Result<Packing, CommandError> {
    refuse_h5_only(
        &[
            ("--initial-snapshot", snapshot.is_some()),
            ("--initial-row", row.is_some()),
        ],
        shown,
        "a text state",
    )?;
    Ok(parse_text(&text?, shown)?)
}

/// Refuses the options (key, given) that apply to a memsweep .h5 state only, for a state of
/// another kind (`kind`, e.g. "extended XYZ"): an error, not silently ignored.
fn refuse_h5_only(options: &[(&str, bool)], shown: &str, kind: &str) -> Result<(), CommandError> {
    match options.iter().find(|(_, given)| *given) {
        Some((key, _)) => Err(InputError::new(
            CLI,
            *key,
            format!("applies to a memsweep .h5 state only; {shown} is {kind}"),
        )
        .into()),
        None => Ok(()),
    }
}

/// Reads an .h5 `--initial`: row `row`'s initial state or its snapshot `snapshot` (a cycle
/// index), which must be recorded and finished.
fn load_h5_initial(
    path: &Path,
    snapshot: &str,
    row: usize,
    shown: String,
) -> Result<Packing, CommandError> {
    let f = SweepFile::open_read(path)?;
    check_h5_row(&f, row, shown)?;
    let l = &f.layout;
    let (ini, pos, radius) = f.snapshots(row)?;
    let n = l.n;
    let box_l = f.float_column("box_l")?[row];
    let (flat, strain) = if snapshot == "initial" {
        (ini, 0.0)
    } else {
        snapshot_positions(l, row, snapshot, &pos)?
    };
    let p = Packing {
        box_l,
        strain,
        sx: (0..n)
            .map(|i| flat[2 * i] - strain * flat[2 * i + 1])
            .collect(),
        sy: (0..n).map(|i| flat[2 * i + 1]).collect(),
        radius,
    };
    Ok(p.wrapped())
}

/// Checks that row `row` of an .h5 `--initial` exists, has snapshots and is finished.
fn check_h5_row(f: &SweepFile, row: usize, shown: String) -> Result<(), CommandError> {
    let l = &f.layout;
    if row >= l.rows() {
        return Err(InputError::new(
            CLI,
            "--initial-row",
            format!("must be < {} (rows of {shown}; got {row})", l.rows()),
        )
        .into());
    }
    if !l.record_snapshots {
        return Err(InputError::whole(
            shown,
            "holds no snapshots ([record] snapshots = false when it was written)",
        )
        .into());
    }
    if f.statuses()?[row] != crate::store::Status::Done {
        return Err(InputError::whole(
            shown,
            format!("row {row} is not finished; its snapshots are not written"),
        )
        .into());
    }
    Ok(())
}

/// The flat positions of snapshot `snapshot` (a cycle index in [0, T]) of row `row`, with the
/// strain they are at (the amplitude for AQS, 0 for AQRD).
fn snapshot_positions(
    l: &Layout,
    row: usize,
    snapshot: &str,
    pos: &[f64],
) -> Result<(Vec<f64>, f64), CommandError> {
    let n = l.n;
    let t: usize = snapshot
        .parse()
        .ok()
        .filter(|&t| t <= l.cycles)
        .ok_or_else(|| {
            InputError::new(
                CLI,
                "--initial-snapshot",
                format!(
                    "must be 'initial' or a cycle index in [0, {}] (got '{snapshot}')",
                    l.cycles
                ),
            )
        })?;
    let task = &l.tasks[row];
    let strain = if task.protocol == Protocol::Aqs {
        task.amplitude
    } else {
        0.0
    };
    Ok((pos[t * n * 2..(t + 1) * n * 2].to_vec(), strain))
}
