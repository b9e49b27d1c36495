//! Every number of the report, computed from the rows of a sweep file whose status is `done`.
//!
//! **Groups.** Rows are grouped by (protocol, ξ, amplitude); the amplitude is γmax (AQS) or
//! ũmax/L (AQRD). A group's strain amplitude is γmax, or γ̃max = (ũmax/L)/√(N/3) (docs/physics.md §7).
//! Within a group every done row is one seed.
//!
//! **Seed averages** (σmax, γ₀, I, μ₀, κ₀, 𝔉₀, 𝔉 and κ at the last snapshot, MSD(t, t−1) for
//! every t; §9): the mean over the seeds whose value is finite, with the two-sided 95 % Student-t
//! interval mean ± t₀.₉₇₅,ₙ₋₁ · s/√n (s the sample standard deviation, n − 1 in the
//! denominator). With one seed the interval is NaN and the group is flagged `single_seed`.
//! NaN values (γ₀ when a branch never crosses the loop centre, moduli not computed) are left out
//! of that quantity only; every estimate carries its own n.
//!
//! **κ₀(ξ) and 𝔉₀(ξ)/𝔉₀^AQS** (§9): every AQRD row of one (ξ, seed) starts from the same initial
//! state with the same pattern, so each (ξ, seed) contributes one pair, taken from its done row of
//! smallest amplitude: (μ₀_AQRD, μ₀_AQS) for κ₀ and (𝔉₀, 𝔉₀^AQS) for the pattern variance, both
//! members measured on the same initial state. The estimate is the ratio of seed means,
//! κ₀(ξ) = ⟨μ₀_AQRD⟩ / ⟨μ₀_AQS⟩ over the same seeds. Its 95 % interval is a paired percentile
//! bootstrap: [`BOOTSTRAP_RESAMPLES`] resamples of the seeds with replacement (a seed's pair
//! stays together), the ratio of means of each, and the 2.5 % and 97.5 % quantiles (linear
//! interpolation between order statistics). The generator is ChaCha20 keyed by the fixed
//! [`BOOTSTRAP_SEED`], the table and ξ (see [`Bootstrap`]), so the report is reproducible bit for
//! bit and one ξ's interval does not depend on which other ξ the file holds.
//!
//! **Power laws** κ₀ = A ξ^β and 𝔉₀/𝔉₀^AQS = A ξ^β: ordinary least squares of ln(ratio) on ln ξ
//! over the ξ with a positive estimate (at least two). Intervals: the same bootstrap with whole
//! seeds resampled jointly across ξ (a seed index is one initial state for every ξ, so the
//! correlation between ξ is kept); in each resample every ξ's ratio of means is taken over the
//! drawn seeds it has, ξ without any drawn seed are left out, and the fit is redone.
//!
//! **Effective strain** (§11 conversion): √κ₀·γ̃max with κ₀ = κ₀(ξ) above; its interval is
//! [√κ₀_low·γ̃max, √κ₀_high·γ̃max]. For AQS κ₀ ≡ 1 and the effective strain is γmax. The
//! rescaled loop measures are σ̃max/√κ₀ and √κ₀·γ̃₀ (their intervals are the seed intervals
//! scaled by the point estimate of √κ₀; κ₀'s own uncertainty is carried only by the effective
//! strain and the conversion table); Ĩ is invariant under this rescaling.
//!
//! This module owns the [`Report`] value and [`build`]: the groups, the ξ tables, the rescaling
//! and the conversion table. The statistics themselves (t intervals, the bootstrap, the fits,
//! histograms) are [`super::stats`]'s, re-exported here; reading the file's columns, curves and
//! stress drops is `super::read`'s.

pub use super::quantity::Quantity;
use super::read::{Columns, Rows};
pub use super::stats::{
    fit_power_law, log_histogram, msd_decay_rate, quantile, ratio_of_means, t_quantile, Bootstrap,
    BootstrapTable, Estimate, Interval, LogHistogram, PowerLaw, RatioEstimate, BOOTSTRAP_RESAMPLES,
    BOOTSTRAP_SEED, CONFIDENCE,
};
use super::stats::{power_law, PairsByXi};
use super::ReportError;
use crate::drive::Schedule;
use crate::simulate::Curve;
use crate::store::{Layout, Provenance, Status, SweepFile};
use crate::task::Protocol;
use std::cmp::Ordering;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// Relative difference above which two rows of one (ξ, seed) are reported as inconsistent
/// (they share the initial state, so μ₀ must agree to round-off).
const SAME_STATE_RTOL: f64 = 1e-9;

/// The group of a row: (protocol, ξ, amplitude). AQS groups have `xi = None`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroupKey {
    /// The protocol of the group's rows.
    pub protocol: Protocol,
    /// Correlation length ξ (None for AQS).
    pub xi: Option<f64>,
    /// γmax (AQS) or ũmax/L (AQRD).
    pub amplitude: f64,
}

impl GroupKey {
    /// Order: AQS before AQRD, then ξ, then amplitude.
    pub fn order(&self, other: &GroupKey) -> Ordering {
        let p = |k: &GroupKey| k.protocol == Protocol::Aqrd;
        p(self)
            .cmp(&p(other))
            .then(self.xi.unwrap_or(0.0).total_cmp(&other.xi.unwrap_or(0.0)))
            .then(self.amplitude.total_cmp(&other.amplitude))
    }

    fn same(&self, other: &GroupKey) -> bool {
        self.order(other) == Ordering::Equal
    }

    /// "AQS γmax = 0.002" or "AQRD ξ = 2, ũmax/L = 0.002".
    pub fn label(&self) -> String {
        match self.protocol {
            Protocol::Aqs => format!("AQS γmax = {}", self.amplitude),
            Protocol::Aqrd => format!(
                "AQRD ξ = {}, ũmax/L = {}",
                self.xi.unwrap_or(f64::NAN),
                self.amplitude
            ),
        }
    }
}

/// One (protocol, ξ, amplitude) group.
#[derive(Debug, Clone)]
pub struct Group {
    /// The group's (protocol, ξ, amplitude).
    pub key: GroupKey,
    /// Done rows, ordered by seed.
    pub rows: Vec<usize>,
    /// Seeds of `rows`.
    pub seeds: Vec<u64>,
    /// Rows of the group in the file, by status.
    pub status: RowCounts,
    /// Σ over the done rows of how their steps were relaxed (§12): `summary/steps_continued`
    /// (on the branch), `summary/events` (where it ended), `summary/steps_redone` (events whose
    /// result broke an invariant, redone by plain FIRE), `summary/factorizations`.
    pub steps_continued: u64,
    /// Σ `summary/events` of the done rows.
    pub events: u64,
    /// Σ `summary/steps_redone` of the done rows.
    pub steps_redone: u64,
    /// Σ `summary/factorizations` of the done rows.
    pub factorizations: u64,
    /// Steps per amplitude K.
    pub k: usize,
    /// Box side L (mean over done rows; the file's L where none is done).
    pub box_l: f64,
    /// γmax (AQS) or γ̃max = (ũmax/L)/√(N/3) (AQRD).
    pub strain_amplitude: f64,
    /// √κ₀(ξ)·γ̃max (AQS: γmax).
    pub effective_strain: Interval,
    /// √κ₀(ξ) used to rescale (1 for AQS; NaN where κ₀(ξ) is unknown).
    pub sqrt_kappa0: f64,
    /// Seed estimates, in the order of [`Quantity::ALL`].
    pub values: Vec<Estimate>,
    /// σmax/√κ₀ (AQS: σmax).
    pub sigma_max_rescaled: Estimate,
    /// √κ₀·γ₀ (AQS: γ₀).
    pub gamma_0_rescaled: Estimate,
    /// MSD(t, t−1) for t = 1..T.
    pub msd: Vec<Estimate>,
    /// Quartiles (q₁, median, q₃) of MSD(t, t−1) over the done seeds, t = 1..T (NaN without
    /// data): MSD spans decades between seeds, so the median and quartiles describe it where a
    /// mean's t interval would cross zero on a log axis.
    pub msd_quartiles: Vec<(f64, f64, f64)>,
    /// The seed-averaged last cycle (None without curves in the file or done rows).
    pub last_cycle: Option<LoopAverage>,
    /// All cycles of the lowest done seed (None without curves).
    pub first_seed: Option<SeedCycles>,
    /// Last-cycle stress-drop sizes |Δσ| (|Δσ̃| for AQRD) of the done rows, pooled (finite,
    /// positive).
    pub drop_sizes: Vec<f64>,
}

/// Rows by status.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RowCounts {
    /// Rows of any status.
    pub total: usize,
    /// Rows with status `pending`.
    pub pending: usize,
    /// Rows with status `running`.
    pub running: usize,
    /// Rows with status `done`.
    pub done: usize,
    /// Rows with status `failed`.
    pub failed: usize,
}

impl RowCounts {
    /// The counts of `status`.
    pub fn of(status: &[Status]) -> RowCounts {
        let count = |s: Status| status.iter().filter(|&&x| x == s).count();
        RowCounts {
            total: status.len(),
            pending: count(Status::Pending),
            running: count(Status::Running),
            done: count(Status::Done),
            failed: count(Status::Failed),
        }
    }
}

impl Group {
    /// The seed estimate of `q`.
    pub fn get(&self, q: Quantity) -> Estimate {
        self.values[Quantity::ALL.iter().position(|&x| x == q).expect("in ALL")]
    }

    /// "ok" (≥ 2 seeds), "single_seed" (1: no interval) or "no_data" (no done row).
    pub fn flag(&self) -> &'static str {
        match self.status.done {
            0 => "no_data",
            1 => "single_seed",
            _ => "ok",
        }
    }
}

/// κ₀ and 𝔉₀/𝔉₀^AQS at one ξ.
#[derive(Debug, Clone)]
pub struct XiSummary {
    /// Correlation length ξ.
    pub xi: f64,
    /// Seeds with a done AQRD row at this ξ.
    pub seeds: Vec<u64>,
    /// ⟨μ₀_AQRD⟩/⟨μ₀_AQS⟩.
    pub kappa0: RatioEstimate,
    /// ⟨𝔉₀⟩/⟨𝔉₀^AQS⟩.
    pub pattern0: RatioEstimate,
    /// Rows of one (ξ, seed) whose μ₀ or 𝔉₀ differ from the seed's first row by more than 1e-9
    /// (relative): they should share the initial state.
    pub inconsistent_rows: usize,
}

/// One row of the conversion table ũmax/L → ũmax → γ̃max → √κ₀·γ̃max (§11).
#[derive(Debug, Clone, Copy)]
pub struct ConversionRow {
    /// Correlation length ξ.
    pub xi: f64,
    /// ũmax/L.
    pub amplitude: f64,
    /// ũmax = (ũmax/L)·L.
    pub u_max: f64,
    /// Box side L of the group.
    pub box_l: f64,
    /// γ̃max = (ũmax/L)/√(N/3).
    pub gamma_tilde_max: f64,
    /// κ₀(ξ) with its bootstrap interval.
    pub kappa0: Interval,
    /// √κ₀·γ̃max.
    pub effective_strain: Interval,
    /// Done rows of this group (the conversion itself needs none: κ₀ comes from the whole ξ).
    pub done: usize,
}

/// The whole report.
#[derive(Debug, Clone)]
pub struct Report {
    /// The sweep file.
    pub path: PathBuf,
    /// The file's provenance.
    pub provenance: Provenance,
    /// Particles N.
    pub n: usize,
    /// Cycles T.
    pub cycles: usize,
    /// Whether the file holds the stress-strain curves.
    pub record_curve: bool,
    /// Rows of the file by status.
    pub rows: RowCounts,
    /// Every group of the file, done rows or not, in [`GroupKey::order`].
    pub groups: Vec<Group>,
    /// One summary per ξ of the file's AQRD groups, ascending.
    pub xis: Vec<XiSummary>,
    /// κ₀ = A ξ^β (None with fewer than two ξ of positive κ₀).
    pub kappa0_fit: Option<PowerLaw>,
    /// 𝔉₀/𝔉₀^AQS = A ξ^β (None with fewer than two ξ of positive ratio).
    pub pattern0_fit: Option<PowerLaw>,
    /// The conversion table, one row per AQRD group.
    pub conversion: Vec<ConversionRow>,
    /// Consistency warnings found while aggregating.
    pub notes: Vec<String>,
}

impl Report {
    /// The summary of `xi` (None if no AQRD group has that ξ).
    pub fn xi(&self, xi: f64) -> Option<&XiSummary> {
        self.xis.iter().find(|x| x.xi.to_bits() == xi.to_bits())
    }

    /// Groups of a protocol (and ξ for AQRD) with at least one done row, by amplitude.
    pub fn groups_of(&self, protocol: Protocol, xi: Option<f64>) -> Vec<&Group> {
        self.groups
            .iter()
            .filter(|g| {
                g.key.protocol == protocol
                    && g.status.done > 0
                    && (protocol == Protocol::Aqs
                        || g.key.xi.map(f64::to_bits) == xi.map(f64::to_bits))
            })
            .collect()
    }

    /// ξ values with at least one done AQRD row, ascending.
    pub fn xis_with_data(&self) -> Vec<f64> {
        self.xis
            .iter()
            .filter(|x| !x.seeds.is_empty())
            .map(|x| x.xi)
            .collect()
    }

    /// The ξ shown in single-ξ panels: the lower median of [`Report::xis_with_data`].
    pub fn reference_xi(&self) -> Option<f64> {
        let x = self.xis_with_data();
        if x.is_empty() {
            None
        } else {
            Some(x[(x.len() - 1) / 2])
        }
    }

    /// The target strain of the cross-protocol overlays: the lower median of the AQS γmax with
    /// done rows; without AQS data, the lower median of the effective strains at the
    /// reference ξ.
    pub fn reference_strain(&self) -> Option<f64> {
        let aqs = self.groups_of(Protocol::Aqs, None);
        if !aqs.is_empty() {
            return Some(aqs[(aqs.len() - 1) / 2].strain_amplitude);
        }
        let g: Vec<f64> = self
            .groups_of(Protocol::Aqrd, self.reference_xi())
            .iter()
            .map(|g| g.effective_strain.value)
            .filter(|v| v.is_finite())
            .collect();
        if g.is_empty() {
            None
        } else {
            Some(g[(g.len() - 1) / 2])
        }
    }

    /// The AQRD group at `xi` (with done rows and a finite effective strain) whose √κ₀γ̃max is
    /// closest to `target` on a log scale.
    pub fn closest_effective(&self, xi: f64, target: f64) -> Option<&Group> {
        let dist = |g: &&Group| (g.effective_strain.value / target).ln().abs();
        self.groups_of(Protocol::Aqrd, Some(xi))
            .into_iter()
            .filter(|g| g.effective_strain.value.is_finite() && g.effective_strain.value > 0.0)
            .min_by(|a, b| dist(a).total_cmp(&dist(b)))
    }
}

fn rel_diff(a: f64, b: f64) -> f64 {
    if a == b {
        0.0
    } else {
        (a - b).abs() / a.abs().max(b.abs())
    }
}

/// Reads `file` and computes the whole report, figures' data included: the report is a
/// complete value, and the tables and figures are functions of it. Errors if the file has no
/// done row.
pub fn build(file: &SweepFile) -> Result<Report, ReportError> {
    let status = file.statuses()?;
    let counts = RowCounts::of(&status);
    if counts.done == 0 {
        return Err(ReportError::Input {
            path: file.path.display().to_string(),
            message: format!(
                "has no finished (done) rows yet ({} rows: {} pending, {} running, {} failed); nothing to report",
                counts.total, counts.pending, counts.running, counts.failed
            ),
        });
    }
    let mut notes = Vec::new();
    let cols = Columns::read(file)?;
    let file_l = mean_box_side(&cols, &status, &mut notes);
    let rows = Rows {
        file,
        status,
        cols,
        file_l,
    };
    let mut groups = sorted_groups(&file.layout)
        .into_iter()
        .map(|(key, all)| rows.group(key, &all, &mut notes))
        .collect::<Result<Vec<_>, _>>()?;
    let (xis, kappa_pairs, pattern_pairs) = xi_tables(&groups, &rows.cols, &mut notes);
    rescale(&mut groups, &xis);
    let conversion = conversion_table(&groups, &xis);
    Ok(Report {
        path: file.path.clone(),
        provenance: file.provenance.clone(),
        n: file.layout.n,
        cycles: file.layout.cycles,
        record_curve: file.layout.record_curve,
        rows: counts,
        kappa0_fit: power_law(&kappa_pairs, BootstrapTable::Kappa0Fit),
        pattern0_fit: power_law(&pattern_pairs, BootstrapTable::Pattern0Fit),
        groups,
        xis,
        conversion,
        notes,
    })
}

/// The mean box side L of the done rows; a note if it differs between them.
fn mean_box_side(cols: &Columns, status: &[Status], notes: &mut Vec<String>) -> f64 {
    let done_l: Vec<f64> = (0..status.len())
        .filter(|&r| status[r] == Status::Done)
        .map(|r| cols.box_l[r])
        .collect();
    if done_l
        .iter()
        .any(|&l| rel_diff(l, done_l[0]) > SAME_STATE_RTOL)
    {
        notes.push(
            "the box side L differs between done rows; each group uses the mean L of its own rows"
                .into(),
        );
    }
    done_l.iter().sum::<f64>() / done_l.len() as f64
}

/// Every row of the layout, grouped: rows sorted by (key, seed, row) and cut where the key
/// changes, in [`GroupKey::order`].
fn sorted_groups(layout: &Layout) -> Vec<(GroupKey, Vec<usize>)> {
    let key_of = |r: usize| {
        let t = &layout.tasks[r];
        GroupKey {
            protocol: t.protocol,
            xi: t.xi,
            amplitude: t.amplitude,
        }
    };
    let mut order: Vec<usize> = (0..layout.rows()).collect();
    order.sort_by(|&a, &b| {
        key_of(a)
            .order(&key_of(b))
            .then(layout.tasks[a].seed.cmp(&layout.tasks[b].seed))
            .then(a.cmp(&b))
    });
    let mut out: Vec<(GroupKey, Vec<usize>)> = Vec::new();
    for r in order {
        match out.last_mut() {
            Some((key, rows)) if key_of(r).same(key) => rows.push(r),
            _ => out.push((key_of(r), vec![r])),
        }
    }
    out
}

impl Rows<'_> {
    /// One group from all its rows (any status): seed estimates, MSD, curves and drops of the
    /// done rows. The ξ-dependent fields (κ₀ rescaling) are filled in by [`rescale`].
    fn group(
        &self,
        key: GroupKey,
        all: &[usize],
        notes: &mut Vec<String>,
    ) -> Result<Group, ReportError> {
        let layout = &self.file.layout;
        let rows: Vec<usize> = all
            .iter()
            .copied()
            .filter(|&r| self.status[r] == Status::Done)
            .collect();
        let box_l = if rows.is_empty() {
            self.file_l
        } else {
            rows.iter().map(|&r| self.cols.box_l[r]).sum::<f64>() / rows.len() as f64
        };
        let strain_amplitude = match key.protocol {
            Protocol::Aqs => key.amplitude,
            Protocol::Aqrd => key.amplitude / (layout.n as f64 / 3.0).sqrt(),
        };
        if rows
            .iter()
            .any(|&r| rel_diff(self.cols.strain_amplitude[r], strain_amplitude) > SAME_STATE_RTOL)
        {
            notes.push(format!(
                "{}: the stored strain_amplitude differs from the formula (§7) by more than 1e-9",
                key.label()
            ));
        }
        let k = layout.k[all[0]];
        let (msd, msd_quartiles) = self.msd(&rows);
        let (last_cycle, first_seed) = self.curves(&rows, k)?;
        Ok(Group {
            key,
            seeds: rows.iter().map(|&r| layout.tasks[r].seed).collect(),
            status: RowCounts::of(&all.iter().map(|&r| self.status[r]).collect::<Vec<_>>()),
            steps_continued: rows.iter().map(|&r| self.cols.steps_continued[r]).sum(),
            events: rows.iter().map(|&r| self.cols.events[r]).sum(),
            steps_redone: rows.iter().map(|&r| self.cols.steps_redone[r]).sum(),
            factorizations: rows.iter().map(|&r| self.cols.factorizations[r]).sum(),
            k,
            box_l,
            strain_amplitude,
            effective_strain: Interval::NAN,
            sqrt_kappa0: f64::NAN,
            values: Quantity::ALL
                .iter()
                .map(|&q| {
                    Estimate::of(
                        &rows
                            .iter()
                            .map(|&r| self.cols.quantity(q, r))
                            .collect::<Vec<_>>(),
                    )
                })
                .collect(),
            sigma_max_rescaled: Estimate::EMPTY,
            gamma_0_rescaled: Estimate::EMPTY,
            msd,
            msd_quartiles,
            last_cycle,
            first_seed,
            drop_sizes: self.drop_sizes(&rows)?,
            rows,
        })
    }

    /// MSD(t, t−1) over the done `rows` for t = 1..T: the t estimates and the quartiles.
    fn msd(&self, rows: &[usize]) -> (Vec<Estimate>, Vec<(f64, f64, f64)>) {
        let t_cycles = self.file.layout.cycles;
        let msd_at = |t: usize| -> Vec<f64> {
            rows.iter()
                .map(|&r| self.cols.msd[r * t_cycles + t])
                .collect()
        };
        let estimates = (0..t_cycles).map(|t| Estimate::of(&msd_at(t))).collect();
        let quartiles = (0..t_cycles)
            .map(|t| {
                let mut v: Vec<f64> = msd_at(t).into_iter().filter(|x| x.is_finite()).collect();
                v.sort_by(f64::total_cmp);
                (quantile(&v, 0.25), quantile(&v, 0.5), quantile(&v, 0.75))
            })
            .collect();
        (estimates, quartiles)
    }
}

/// The AQRD pairs of one ξ: per seed, the row of smallest amplitude (groups are ordered by
/// amplitude, so the first row met per seed), and the number of later rows whose initial-state
/// values (μ₀, μ₀_AQS, 𝔉₀, 𝔉₀^AQS) differ from it by more than [`SAME_STATE_RTOL`].
fn first_row_per_seed(xi: f64, groups: &[Group], cols: &Columns) -> (BTreeMap<u64, usize>, usize) {
    let mut first: BTreeMap<u64, usize> = BTreeMap::new();
    let mut inconsistent = 0;
    for g in groups
        .iter()
        .filter(|g| g.key.xi.map(f64::to_bits) == Some(xi.to_bits()))
    {
        for (&r, &s) in g.rows.iter().zip(&g.seeds) {
            match first.get(&s) {
                None => {
                    first.insert(s, r);
                }
                Some(&r0) => {
                    let (now, then) = (cols.initial_state(r), cols.initial_state(r0));
                    if now
                        .iter()
                        .zip(&then)
                        .any(|(&x, &y)| rel_diff(x, y) > SAME_STATE_RTOL)
                    {
                        inconsistent += 1;
                    }
                }
            }
        }
    }
    (first, inconsistent)
}

/// Per seed, the finite pair (numerator, denominator ≠ 0) of two columns at its first row.
fn seed_pairs(first: &BTreeMap<u64, usize>, num: &[f64], den: &[f64]) -> BTreeMap<u64, (f64, f64)> {
    first
        .iter()
        .map(|(&s, &r)| (s, (num[r], den[r])))
        .filter(|(_, (x, y))| x.is_finite() && y.is_finite() && *y != 0.0)
        .collect()
}

/// ⟨numerator⟩/⟨denominator⟩ over the seeds of `pairs`, with its bootstrap.
fn ratio_of_pairs(pairs: &BTreeMap<u64, (f64, f64)>, boot: Bootstrap) -> RatioEstimate {
    let num: Vec<f64> = pairs.values().map(|p| p.0).collect();
    let den: Vec<f64> = pairs.values().map(|p| p.1).collect();
    ratio_of_means(&num, &den, boot)
}

/// The ξ tables: per ξ with AQRD groups its [`XiSummary`] and the (μ₀_AQRD, μ₀_AQS) and
/// (𝔉₀, 𝔉₀^AQS) pairs per seed, for the power-law fits.
fn xi_tables(
    groups: &[Group],
    cols: &Columns,
    notes: &mut Vec<String>,
) -> (Vec<XiSummary>, PairsByXi, PairsByXi) {
    let mut xi_values: Vec<f64> = groups.iter().filter_map(|g| g.key.xi).collect();
    xi_values.sort_by(f64::total_cmp);
    xi_values.dedup_by(|a, b| a.to_bits() == b.to_bits());
    let mut xis = Vec::new();
    let (mut kappa_pairs, mut pattern_pairs): (PairsByXi, PairsByXi) = (Vec::new(), Vec::new());
    for xi in xi_values {
        let (first, inconsistent) = first_row_per_seed(xi, groups, cols);
        if inconsistent > 0 {
            notes.push(format!("ξ = {xi}: {inconsistent} row(s) disagree with the first row of the same seed on μ₀ or 𝔉₀ (they should share the initial state); the first row (smallest amplitude) is used"));
        }
        let kp = seed_pairs(&first, &cols.mu0, &cols.mu0_aqs);
        let pp = seed_pairs(&first, &cols.pattern_variance0, &cols.pattern_variance0_aqs);
        xis.push(XiSummary {
            xi,
            seeds: first.keys().copied().collect(),
            kappa0: ratio_of_pairs(&kp, Bootstrap::new(BootstrapTable::Kappa0, xi)),
            pattern0: ratio_of_pairs(&pp, Bootstrap::new(BootstrapTable::Pattern0, xi)),
            inconsistent_rows: inconsistent,
        });
        kappa_pairs.push((xi, kp));
        pattern_pairs.push((xi, pp));
    }
    (xis, kappa_pairs, pattern_pairs)
}

/// κ₀(ξ) of the summary of `xi` (every AQRD group's ξ has one).
fn kappa0_at(xis: &[XiSummary], xi: f64) -> Interval {
    xis.iter()
        .find(|x| x.xi.to_bits() == xi.to_bits())
        .expect("every ξ has a summary")
        .kappa0
        .ratio
}

/// Effective strains √κ₀·γ̃max and the rescaled loop measures σ̃max/√κ₀, √κ₀·γ̃₀ of every
/// group (κ₀ ≡ 1 for AQS; §11).
fn rescale(groups: &mut [Group], xis: &[XiSummary]) {
    for g in groups {
        let (sk, eff) = match g.key.xi {
            None => (1.0, Interval::exact(g.strain_amplitude)),
            Some(xi) => {
                let k = kappa0_at(xis, xi);
                let s = |v: f64| if v >= 0.0 { v.sqrt() } else { f64::NAN };
                (
                    s(k.value),
                    Interval {
                        value: s(k.value) * g.strain_amplitude,
                        low: s(k.low) * g.strain_amplitude,
                        high: s(k.high) * g.strain_amplitude,
                    },
                )
            }
        };
        g.sqrt_kappa0 = sk;
        g.effective_strain = eff;
        g.sigma_max_rescaled = g.get(Quantity::SigmaMax).scaled(1.0 / sk);
        g.gamma_0_rescaled = g.get(Quantity::Gamma0).scaled(sk);
    }
}

/// The conversion table ũmax/L → ũmax → γ̃max → √κ₀·γ̃max, one row per AQRD group (§11).
fn conversion_table(groups: &[Group], xis: &[XiSummary]) -> Vec<ConversionRow> {
    groups
        .iter()
        .filter(|g| g.key.protocol == Protocol::Aqrd)
        .map(|g| {
            let xi = g.key.xi.expect("AQRD");
            ConversionRow {
                xi,
                amplitude: g.key.amplitude,
                u_max: g.key.amplitude * g.box_l,
                box_l: g.box_l,
                gamma_tilde_max: g.strain_amplitude,
                kappa0: kappa0_at(xis, xi),
                effective_strain: g.effective_strain,
                done: g.status.done,
            }
        })
        .collect()
}

/// The seed-averaged last cycle of a group: the 4K + 1 path points +A → −A → +A, each seed
/// centred on its loop centre σ_c (see `Rows::curves`).
#[derive(Debug, Clone)]
pub struct LoopAverage {
    /// The common strain grid (γ or γ̃).
    pub strain: Vec<f64>,
    /// Mean over seeds of σ − σ_c (σ̃ − σ̃_c for AQRD), point by point, with its t interval.
    pub stress: Vec<Estimate>,
    /// Seeds averaged.
    pub seeds: usize,
    /// Index of −A (= 2K): the down branch is ..=half, the up branch half..
    pub half: usize,
}

/// All cycles 1..T of one seed (a group's lowest), raw stress.
#[derive(Debug, Clone)]
pub struct SeedCycles {
    /// The seed.
    pub seed: u64,
    /// Per cycle t = 1..T, the path (strain, stress).
    pub paths: Vec<(Vec<f64>, Vec<f64>)>,
}

impl SeedCycles {
    /// The cycles of one curve; None if the curve is shorter than T cycles.
    pub(super) fn of(seed: u64, c: &Curve, sched: &Schedule, cycles: usize) -> Option<SeedCycles> {
        let mut paths = Vec::new();
        for t in 1..=cycles {
            let (a, b) = sched.cycle_points(t);
            if c.strain.len() <= b {
                return None;
            }
            paths.push((c.strain[a..=b].to_vec(), c.stress[a..=b].to_vec()));
        }
        Some(SeedCycles { seed, paths })
    }
}
