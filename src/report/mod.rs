//! `memsweep report`: seed averages, the κ₀(ξ) and 𝔉₀(ξ) tables with their power-law fits, the
//! conversion table and the figures of one sweep file. Reads only the HDF5 file (serially, no
//! MPI), uses rows whose status is `done` only, so it works on a file that is still being
//! written or was left partial, and says how many seeds each group used.
//!
//! Who owns what:
//! - [`aggregate`]: every number of the report, as one complete value ([`Report`]; the curves,
//!   cycles and drop sizes the figures draw included) — groups (protocol, ξ, amplitude), seed
//!   estimates, the ratio-of-seed-means estimates κ₀(ξ) and 𝔉₀(ξ)/𝔉₀^AQS, the power-law fits,
//!   effective strains √κ₀·γ̃max, averaged loops and pooled stress drops (docs/physics.md §7–§9,
//!   §11).
//! - [`stats`]: the statistics under it, independent of the file: Student-t intervals over
//!   seeds, the paired bootstrap and its generator, quantiles, the power-law fit, the MSD decay
//!   rate, log histograms.
//! - `read`: the file's summary columns (by their schema names), curves and stress drops, read
//!   into [`aggregate`]'s inputs.
//! - [`table`]: writing those numbers as CSV files (one per table) and the Markdown summary.
//! - [`plots`]: the four figures as PNG and SVG, a pure function of the [`Report`]: what each
//!   panel shows.
//! - `chart`: the chart layer under [`plots`] (axes, ticks, log scales, panels, legends, notes,
//!   the PNG and SVG backends over plotters, the embedded DejaVu Sans font); nothing of the study.
//!
//! [`write_report`] runs [`aggregate`], [`table`] and [`plots`] in order and returns what it wrote.

pub mod aggregate;
mod chart;
pub mod plots;
pub mod quantity;
mod read;
pub mod stats;
pub mod table;

use crate::store::SweepFile;
use std::path::{Path, PathBuf};

pub use aggregate::Report;

/// Why a report could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The input cannot be reported on (no finished rows, …): a user error, exit code 2.
    #[error("{path}: {message}")]
    Input {
        /// The sweep file.
        path: String,
        /// Why it cannot be reported on.
        message: String,
    },
    /// The store could not be read.
    #[error("{0}")]
    Store(#[from] crate::store::StoreError),
    /// An output file could not be written.
    #[error("{path}: cannot be written: {message}")]
    Output {
        /// The file or directory that could not be written.
        path: String,
        /// Why.
        message: String,
    },
}

/// What [`write_report`] produced.
#[derive(Debug, Clone)]
pub struct Written {
    /// Every file written, in the order written.
    pub files: Vec<PathBuf>,
    /// Figure panels that had no data to show (each figure is still written, with a note).
    pub empty_panels: Vec<String>,
}

/// Builds the report of `file` and writes all tables and figures into `output_dir` (created if
/// missing; only files inside it are written, existing report files there are replaced).
pub fn write_report(file: &SweepFile, output_dir: &Path) -> Result<(Report, Written), ReportError> {
    let report = aggregate::build(file)?;
    std::fs::create_dir_all(output_dir).map_err(|e| ReportError::Output {
        path: output_dir.display().to_string(),
        message: e.to_string(),
    })?;
    let mut files = table::write_tables(&report, output_dir)?;
    let figures = plots::write_figures(&report, output_dir)?;
    files.extend(figures.files.iter().cloned());
    let summary = table::write_summary(&report, &figures, output_dir)?;
    files.push(summary);
    Ok((
        report,
        Written {
            files,
            empty_panels: figures.empty_panels,
        },
    ))
}
