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

use super::ReportError;
use crate::drive::Schedule;
use crate::simulate::Protocol;
use crate::store::{Provenance, Status, SweepFile};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha20Rng;
use statrs::distribution::{ContinuousCDF, StudentsT};
use std::cmp::Ordering;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// Two-sided confidence level of every interval of the report.
pub const CONFIDENCE: f64 = 0.95;
/// Bootstrap resamples per interval.
pub const BOOTSTRAP_RESAMPLES: usize = 2000;
/// Fixed key of the bootstrap generator ("memsweep" in ASCII): changing it changes the report.
pub const BOOTSTRAP_SEED: u64 = 0x6d65_6d73_7765_6570;
/// Relative difference above which two rows of one (ξ, seed) are reported as inconsistent
/// (they share the initial state, so μ₀ must agree to round-off).
const SAME_STATE_RTOL: f64 = 1e-9;

/// Bootstrap tables (part of the generator key).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BootstrapTable {
    Kappa0 = 1,
    Pattern0 = 2,
    Kappa0Fit = 3,
    Pattern0Fit = 4,
}

/// The group of a row: (protocol, ξ, amplitude). AQS groups have `xi = None`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroupKey {
    pub protocol: Protocol,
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

/// Mean and 95 % Student-t interval over seeds (finite values only).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Seeds with a finite value.
    pub n: usize,
    pub mean: f64,
    /// Sample standard deviation (n − 1 in the denominator; NaN for n < 2).
    pub std: f64,
    /// Half width t₀.₉₇₅,ₙ₋₁ · s/√n of the 95 % interval (NaN for n < 2).
    pub ci95: f64,
}

impl Estimate {
    pub const EMPTY: Estimate = Estimate {
        n: 0,
        mean: f64::NAN,
        std: f64::NAN,
        ci95: f64::NAN,
    };

    /// The t interval of the finite `values`.
    pub fn of(values: &[f64]) -> Estimate {
        let v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
        let n = v.len();
        if n == 0 {
            return Estimate::EMPTY;
        }
        let mean = v.iter().sum::<f64>() / n as f64;
        if n == 1 {
            return Estimate {
                n,
                mean,
                std: f64::NAN,
                ci95: f64::NAN,
            };
        }
        let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1) as f64;
        let std = var.sqrt();
        Estimate {
            n,
            mean,
            std,
            ci95: t_quantile(n - 1) * std / (n as f64).sqrt(),
        }
    }

    pub fn low(&self) -> f64 {
        self.mean - self.ci95
    }

    pub fn high(&self) -> f64 {
        self.mean + self.ci95
    }

    /// The estimate of f·X for a constant f.
    pub fn scaled(&self, f: f64) -> Estimate {
        Estimate {
            n: self.n,
            mean: self.mean * f,
            std: self.std * f.abs(),
            ci95: self.ci95 * f.abs(),
        }
    }
}

/// t₀.₉₇₅ with `df` degrees of freedom (two-sided 95 %), from statrs' inverse CDF.
pub fn t_quantile(df: usize) -> f64 {
    let p = 0.5 + 0.5 * CONFIDENCE;
    StudentsT::new(0.0, 1.0, df as f64)
        .map(|t| t.inverse_cdf(p))
        .unwrap_or(f64::NAN)
}

/// A point estimate with an interval (NaN bounds where it has none).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    pub value: f64,
    pub low: f64,
    pub high: f64,
}

impl Interval {
    pub const NAN: Interval = Interval {
        value: f64::NAN,
        low: f64::NAN,
        high: f64::NAN,
    };

    pub fn exact(v: f64) -> Interval {
        Interval {
            value: v,
            low: v,
            high: v,
        }
    }
}

/// A ratio of seed means with its paired-bootstrap interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RatioEstimate {
    /// Seeds used (each contributes one numerator/denominator pair).
    pub seeds: usize,
    pub numerator_mean: f64,
    pub denominator_mean: f64,
    /// ⟨numerator⟩/⟨denominator⟩ with the 2.5 % and 97.5 % bootstrap quantiles.
    pub ratio: Interval,
    /// Resamples whose ratio was finite (out of [`BOOTSTRAP_RESAMPLES`]; 0 with one seed).
    pub valid_resamples: usize,
}

/// A fitted power law y = A ξ^β with bootstrap intervals.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PowerLaw {
    /// Number of ξ in the fit.
    pub points: usize,
    pub beta: Interval,
    pub prefactor: Interval,
    /// Resamples with at least two ξ (out of [`BOOTSTRAP_RESAMPLES`]).
    pub valid_resamples: usize,
}

impl PowerLaw {
    pub fn at(&self, xi: f64) -> f64 {
        self.prefactor.value * xi.powf(self.beta.value)
    }
}

/// The per-task quantities averaged over seeds (§9). AQRD rows hold the tilde quantities.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Quantity {
    SigmaMax,
    Gamma0,
    LoopArea,
    Mu0,
    Mu0Aqs,
    Kappa0,
    PatternVariance0,
    PatternVariance0Aqs,
    MuEnd,
    KappaEnd,
    PatternVarianceEnd,
    PatternRatioEnd,
    StressDrops,
    Locked,
    LockCycle,
    MsdDecay,
}

impl Quantity {
    pub const ALL: [Quantity; 16] = [
        Quantity::SigmaMax,
        Quantity::Gamma0,
        Quantity::LoopArea,
        Quantity::Mu0,
        Quantity::Mu0Aqs,
        Quantity::Kappa0,
        Quantity::PatternVariance0,
        Quantity::PatternVariance0Aqs,
        Quantity::MuEnd,
        Quantity::KappaEnd,
        Quantity::PatternVarianceEnd,
        Quantity::PatternRatioEnd,
        Quantity::StressDrops,
        Quantity::Locked,
        Quantity::LockCycle,
        Quantity::MsdDecay,
    ];

    /// ASCII name: the CSV column prefix.
    pub fn name(self) -> &'static str {
        match self {
            Quantity::SigmaMax => "sigma_max",
            Quantity::Gamma0 => "gamma_0",
            Quantity::LoopArea => "loop_area",
            Quantity::Mu0 => "mu0",
            Quantity::Mu0Aqs => "mu0_aqs",
            Quantity::Kappa0 => "kappa0",
            Quantity::PatternVariance0 => "F0",
            Quantity::PatternVariance0Aqs => "F0_aqs",
            Quantity::MuEnd => "mu_end",
            Quantity::KappaEnd => "kappa_end",
            Quantity::PatternVarianceEnd => "F_end",
            Quantity::PatternRatioEnd => "F_end_over_F0_aqs",
            Quantity::StressDrops => "stress_drops",
            Quantity::Locked => "locked",
            Quantity::LockCycle => "lock_cycle",
            Quantity::MsdDecay => "msd_decay_rate",
        }
    }

    /// Symbol for the Markdown summary.
    pub fn symbol(self) -> &'static str {
        match self {
            Quantity::SigmaMax => "σmax (σ̃max)",
            Quantity::Gamma0 => "γ₀ (γ̃₀)",
            Quantity::LoopArea => "I (Ĩ)",
            Quantity::Mu0 => "μ₀",
            Quantity::Mu0Aqs => "μ₀_AQS",
            Quantity::Kappa0 => "κ₀",
            Quantity::PatternVariance0 => "𝔉₀",
            Quantity::PatternVariance0Aqs => "𝔉₀^AQS",
            Quantity::MuEnd => "μ(end)",
            Quantity::KappaEnd => "κ(end)",
            Quantity::PatternVarianceEnd => "𝔉(end)",
            Quantity::PatternRatioEnd => "𝔉(end)/𝔉₀^AQS",
            Quantity::StressDrops => "drops (last cycle)",
            Quantity::Locked => "locked fraction",
            Quantity::LockCycle => "t* (lock cycle)",
            Quantity::MsdDecay => "λ (MSD decay per cycle)",
        }
    }

    /// Definition and unit.
    pub fn doc(self) -> &'static str {
        match self {
            Quantity::SigmaMax => "½[σ(+A) − σ(−A)] of the last cycle; σ̃ for AQRD (stress: energy/diameter², §1) (§9)",
            Quantity::Gamma0 => "½(γ_d − γ_u), centre crossings of the last cycle; γ̃ for AQRD (dimensionless) (§9)",
            Quantity::LoopArea => "∮σ dγ over the last cycle, > 0 dissipative; Ĩ for AQRD (energy per area: energy/diameter²) (§9)",
            Quantity::Mu0 => "modulus of the task's protocol at the initial state: μ_AQS or μ_AQRD (energy/diameter²) (§9)",
            Quantity::Mu0Aqs => "μ_AQS of the initial state (§9)",
            Quantity::Kappa0 => "per-task μ₀_AQRD/μ₀_AQS (AQRD only; dimensionless; the sweep-level κ₀(ξ) is in xi_summary.csv) (§9)",
            Quantity::PatternVariance0 => "pattern variance (d/N_c) Σ_contacts |cᵢ − cⱼ|² of the task's pattern at the initial state (AQS: the affine one) (§9)",
            Quantity::PatternVariance0Aqs => "pattern variance of the centred affine pattern at the initial state (§9)",
            Quantity::MuEnd => "modulus of the task's protocol at the last snapshot (§9)",
            Quantity::KappaEnd => "κ = μ_AQRD/μ_AQS at the last snapshot (AQRD only) (§9)",
            Quantity::PatternVarianceEnd => "pattern variance of the task's pattern at the last snapshot (§9)",
            Quantity::PatternRatioEnd => "per-task 𝔉(end)/𝔉₀^AQS, 𝔉₀^AQS of the same task's initial state (§9)",
            Quantity::StressDrops => "number of stress drops in the last cycle (§9)",
            Quantity::Locked => "1 if the packing is in a limit cycle (period 1 or 2) at the end of the run, else 0: its seed mean is the locked fraction (interval: Student-t of the 0/1 values) (§9)",
            Quantity::LockCycle => "the cycle t* from which the snapshots repeat with the final period, over the locked seeds (§9)",
            Quantity::MsdDecay => "decay rate λ of MSD(t, t−1) ≈ A e^(−λt) per cycle: least squares of ln MSD on t over the cycles above 1e-16, per seed with at least two such cycles (§9)",
        }
    }
}

/// One (protocol, ξ, amplitude) group.
#[derive(Debug, Clone)]
pub struct Group {
    pub key: GroupKey,
    /// Done rows, ordered by seed.
    pub rows: Vec<usize>,
    /// Seeds of `rows`.
    pub seeds: Vec<u64>,
    /// Rows of the group in the file, by status.
    pub total: usize,
    pub done: usize,
    pub failed: usize,
    pub running: usize,
    pub pending: usize,
    /// Σ `summary/steps_redone` over the done rows: steps whose first result broke an
    /// invariant (§12) and were redone by plain FIRE.
    pub steps_redone: u64,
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
}

/// The decay rate λ of MSD(t, t−1) ≈ A e^(−λt) of one task: least squares of ln MSD on t over the
/// cycles before it locked (MSD ≥ [`crate::measure::memory::LOCK_MSD`]); NaN with fewer than two
/// such cycles. Per cycle.
pub fn msd_decay_rate(msd: &[f64]) -> f64 {
    let pts: Vec<(f64, f64)> = msd
        .iter()
        .enumerate()
        .filter(|(_, &m)| m.is_finite() && m >= crate::measure::memory::LOCK_MSD)
        .map(|(i, &m)| ((i + 1) as f64, m.ln()))
        .collect();
    if pts.len() < 2 {
        return f64::NAN;
    }
    let n = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n,
        pts.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx) * (p.0 - mx)).sum();
    -sxy / sxx
}

impl Group {
    pub fn get(&self, q: Quantity) -> Estimate {
        self.values[Quantity::ALL.iter().position(|&x| x == q).expect("in ALL")]
    }

    /// "ok" (≥ 2 seeds), "single_seed" (1: no interval) or "no_data" (no done row).
    pub fn flag(&self) -> &'static str {
        match self.done {
            0 => "no_data",
            1 => "single_seed",
            _ => "ok",
        }
    }
}

/// κ₀ and 𝔉₀/𝔉₀^AQS at one ξ.
#[derive(Debug, Clone)]
pub struct XiSummary {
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
    pub xi: f64,
    /// ũmax/L.
    pub amplitude: f64,
    /// ũmax = (ũmax/L)·L.
    pub u_max: f64,
    pub box_l: f64,
    /// γ̃max = (ũmax/L)/√(N/3).
    pub gamma_tilde_max: f64,
    pub kappa0: Interval,
    /// √κ₀·γ̃max.
    pub effective_strain: Interval,
    /// Done rows of this group (the conversion itself needs none: κ₀ comes from the whole ξ).
    pub done: usize,
}

/// The whole report.
#[derive(Debug, Clone)]
pub struct Report {
    pub path: PathBuf,
    pub provenance: Provenance,
    pub n: usize,
    pub cycles: usize,
    pub record_curve: bool,
    /// Rows by status: pending, running, done, failed.
    pub rows_total: usize,
    pub rows_pending: usize,
    pub rows_running: usize,
    pub rows_done: usize,
    pub rows_failed: usize,
    pub groups: Vec<Group>,
    pub xis: Vec<XiSummary>,
    pub kappa0_fit: Option<PowerLaw>,
    pub pattern0_fit: Option<PowerLaw>,
    pub conversion: Vec<ConversionRow>,
    /// Consistency warnings found while aggregating.
    pub notes: Vec<String>,
}

impl Report {
    pub fn xi(&self, xi: f64) -> Option<&XiSummary> {
        self.xis.iter().find(|x| x.xi.to_bits() == xi.to_bits())
    }

    /// Groups of a protocol (and ξ for AQRD) with at least one done row, by amplitude.
    pub fn groups_of(&self, protocol: Protocol, xi: Option<f64>) -> Vec<&Group> {
        self.groups
            .iter()
            .filter(|g| {
                g.key.protocol == protocol
                    && g.done > 0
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

/// The bootstrap generator: ChaCha20 with key BOOTSTRAP_SEED (LE) ‖ table (LE) ‖ ξ's bits (LE)
/// ‖ 8 zero bytes, stream 0. Indices are drawn as ⌊u·n/2⁶⁴⌋ from the raw 64-bit output u (a
/// bias below n/2⁶⁴, and no dependence on rand's range sampler), so resamples are fixed by the
/// cipher alone.
pub struct Bootstrap {
    rng: ChaCha20Rng,
}

impl Bootstrap {
    pub fn new(table: BootstrapTable, xi: f64) -> Bootstrap {
        let mut key = [0u8; 32];
        key[..8].copy_from_slice(&BOOTSTRAP_SEED.to_le_bytes());
        key[8..16].copy_from_slice(&(table as u64).to_le_bytes());
        key[16..24].copy_from_slice(&xi.to_bits().to_le_bytes());
        Bootstrap {
            rng: ChaCha20Rng::from_seed(key),
        }
    }

    /// An index in 0..n.
    pub fn index(&mut self, n: usize) -> usize {
        ((self.rng.next_u64() as u128 * n as u128) >> 64) as usize
    }
}

/// Quantile p of sorted values (linear interpolation between order statistics, "type 7").
pub fn quantile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let h = (sorted.len() - 1) as f64 * p;
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// The central 95 % percentile interval of finite replicate values.
fn percentile_interval(mut reps: Vec<f64>) -> (f64, f64, usize) {
    reps.retain(|v| v.is_finite());
    reps.sort_by(f64::total_cmp);
    let a = 0.5 * (1.0 - CONFIDENCE);
    (quantile(&reps, a), quantile(&reps, 1.0 - a), reps.len())
}

/// ⟨num⟩/⟨den⟩ with its paired percentile bootstrap (see the module docs).
pub fn ratio_of_means(num: &[f64], den: &[f64], mut boot: Bootstrap) -> RatioEstimate {
    assert_eq!(num.len(), den.len());
    let n = num.len();
    if n == 0 {
        return RatioEstimate {
            seeds: 0,
            numerator_mean: f64::NAN,
            denominator_mean: f64::NAN,
            ratio: Interval::NAN,
            valid_resamples: 0,
        };
    }
    let mn = num.iter().sum::<f64>() / n as f64;
    let md = den.iter().sum::<f64>() / n as f64;
    let value = mn / md;
    if n == 1 {
        return RatioEstimate {
            seeds: 1,
            numerator_mean: mn,
            denominator_mean: md,
            ratio: Interval {
                value,
                low: f64::NAN,
                high: f64::NAN,
            },
            valid_resamples: 0,
        };
    }
    let mut reps = Vec::with_capacity(BOOTSTRAP_RESAMPLES);
    for _ in 0..BOOTSTRAP_RESAMPLES {
        let (mut sn, mut sd) = (0.0, 0.0);
        for _ in 0..n {
            let i = boot.index(n);
            sn += num[i];
            sd += den[i];
        }
        reps.push(sn / sd);
    }
    let (low, high, valid) = percentile_interval(reps);
    RatioEstimate {
        seeds: n,
        numerator_mean: mn,
        denominator_mean: md,
        ratio: Interval { value, low, high },
        valid_resamples: valid,
    }
}

/// Least squares of ln y on ln x: (β, ln A), or None with fewer than two distinct x.
pub fn fit_power_law(points: &[(f64, f64)]) -> Option<(f64, f64)> {
    let pts: Vec<(f64, f64)> = points
        .iter()
        .filter(|(x, y)| *x > 0.0 && *y > 0.0 && x.is_finite() && y.is_finite())
        .map(|(x, y)| (x.ln(), y.ln()))
        .collect();
    if pts.len() < 2 {
        return None;
    }
    let m = pts.len() as f64;
    let mx = pts.iter().map(|p| p.0).sum::<f64>() / m;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / m;
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx) * (p.0 - mx)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let beta = sxy / sxx;
    Some((beta, my - beta * mx))
}

/// Per ξ: seed → (numerator, denominator).
type PairsByXi = Vec<(f64, BTreeMap<u64, (f64, f64)>)>;

/// The power law of the ratio of seed means over ξ, with the joint seed bootstrap.
fn power_law(pairs: &PairsByXi, table: BootstrapTable) -> Option<PowerLaw> {
    let ratio = |m: &BTreeMap<u64, (f64, f64)>, counts: Option<&BTreeMap<u64, usize>>| -> f64 {
        let (mut sn, mut sd, mut c) = (0.0, 0.0, 0usize);
        for (s, (a, b)) in m {
            let w = counts.map_or(1, |cs| cs.get(s).copied().unwrap_or(0));
            sn += w as f64 * a;
            sd += w as f64 * b;
            c += w;
        }
        if c == 0 {
            f64::NAN
        } else {
            sn / sd
        }
    };
    let full: Vec<(f64, f64)> = pairs.iter().map(|(xi, m)| (*xi, ratio(m, None))).collect();
    let (beta, ln_a) = fit_power_law(&full)?;
    let points = full
        .iter()
        .filter(|(x, y)| *x > 0.0 && *y > 0.0 && y.is_finite())
        .count();
    let mut union: Vec<u64> = pairs.iter().flat_map(|(_, m)| m.keys().copied()).collect();
    union.sort_unstable();
    union.dedup();
    let (mut betas, mut prefs) = (Vec::new(), Vec::new());
    if union.len() >= 2 {
        let mut boot = Bootstrap::new(table, 0.0);
        for _ in 0..BOOTSTRAP_RESAMPLES {
            let mut counts: BTreeMap<u64, usize> = BTreeMap::new();
            for _ in 0..union.len() {
                *counts.entry(union[boot.index(union.len())]).or_insert(0) += 1;
            }
            let rep: Vec<(f64, f64)> = pairs
                .iter()
                .map(|(xi, m)| (*xi, ratio(m, Some(&counts))))
                .collect();
            if let Some((b, la)) = fit_power_law(&rep) {
                betas.push(b);
                prefs.push(la.exp());
            }
        }
    }
    let (bl, bh, valid) = percentile_interval(betas);
    let (pl, ph, _) = percentile_interval(prefs);
    Some(PowerLaw {
        points,
        beta: Interval {
            value: beta,
            low: bl,
            high: bh,
        },
        prefactor: Interval {
            value: ln_a.exp(),
            low: pl,
            high: ph,
        },
        valid_resamples: valid,
    })
}

/// The summary columns the report uses, read once.
struct Columns {
    cols: BTreeMap<&'static str, Vec<f64>>,
    drops: Vec<u64>,
    redone: Vec<u64>,
    lock_period: Vec<u64>,
    /// Per row, [`msd_decay_rate`].
    msd_decay: Vec<f64>,
}

const COLUMNS: &[&str] = &[
    "box_l",
    "strain_amplitude",
    "sigma_max",
    "gamma_0",
    "loop_area",
    "mu0",
    "mu0_aqs",
    "kappa0",
    "pattern_variance0",
    "pattern_variance0_aqs",
    "mu_end",
    "kappa_end",
    "pattern_variance_end",
    "lock_cycle",
];

impl Columns {
    fn read(file: &SweepFile) -> Result<Columns, ReportError> {
        let mut cols = BTreeMap::new();
        for &c in COLUMNS {
            cols.insert(c, file.float_column(c)?);
        }
        Ok(Columns {
            cols,
            drops: file.int_column("stress_drops_last_cycle")?,
            redone: file.int_column("steps_redone")?,
            lock_period: file.int_column("lock_period")?,
            msd_decay: {
                let t = file.layout.cycles.max(1);
                file.msd()?.chunks(t).map(msd_decay_rate).collect()
            },
        })
    }

    fn f(&self, name: &str, row: usize) -> f64 {
        self.cols[name][row]
    }

    fn quantity(&self, q: Quantity, row: usize) -> f64 {
        match q {
            Quantity::SigmaMax => self.f("sigma_max", row),
            Quantity::Gamma0 => self.f("gamma_0", row),
            Quantity::LoopArea => self.f("loop_area", row),
            Quantity::Mu0 => self.f("mu0", row),
            Quantity::Mu0Aqs => self.f("mu0_aqs", row),
            Quantity::Kappa0 => self.f("kappa0", row),
            Quantity::PatternVariance0 => self.f("pattern_variance0", row),
            Quantity::PatternVariance0Aqs => self.f("pattern_variance0_aqs", row),
            Quantity::MuEnd => self.f("mu_end", row),
            Quantity::KappaEnd => self.f("kappa_end", row),
            Quantity::PatternVarianceEnd => self.f("pattern_variance_end", row),
            Quantity::PatternRatioEnd => {
                self.f("pattern_variance_end", row) / self.f("pattern_variance0_aqs", row)
            }
            Quantity::StressDrops => self.drops[row] as f64,
            Quantity::Locked => f64::from(u8::from(self.lock_period[row] > 0)),
            Quantity::LockCycle => self.f("lock_cycle", row),
            Quantity::MsdDecay => self.msd_decay[row],
        }
    }
}

fn rel_diff(a: f64, b: f64) -> f64 {
    if a == b {
        0.0
    } else {
        (a - b).abs() / a.abs().max(b.abs())
    }
}

/// Reads `file` and computes the whole report. Errors if the file has no done row.
pub fn build(file: &SweepFile) -> Result<Report, ReportError> {
    let path = file.path.display().to_string();
    let layout = &file.layout;
    let status = file.statuses()?;
    let count = |s: Status| status.iter().filter(|&&x| x == s).count();
    let (pending, running, done, failed) = (
        count(Status::Pending),
        count(Status::Running),
        count(Status::Done),
        count(Status::Failed),
    );
    if done == 0 {
        return Err(ReportError::Input {
            path,
            message: format!(
                "has no finished (done) rows yet ({} rows: {pending} pending, {running} running, {failed} failed); nothing to report",
                status.len()
            ),
        });
    }
    let cols = Columns::read(file)?;
    let msd = file.msd()?;
    let t_cycles = layout.cycles;
    let n = layout.n;
    let mut notes = Vec::new();

    let done_l: Vec<f64> = (0..status.len())
        .filter(|&r| status[r] == Status::Done)
        .map(|r| cols.f("box_l", r))
        .collect();
    let file_l = done_l.iter().sum::<f64>() / done_l.len() as f64;
    if done_l
        .iter()
        .any(|&l| rel_diff(l, done_l[0]) > SAME_STATE_RTOL)
    {
        notes.push(
            "the box side L differs between done rows; each group uses the mean L of its own rows"
                .into(),
        );
    }

    // Groups: sort rows by (key, seed) and cut where the key changes.
    let mut order: Vec<usize> = (0..layout.rows()).collect();
    let key_of = |r: usize| {
        let t = &layout.tasks[r];
        GroupKey {
            protocol: t.protocol,
            xi: t.xi,
            amplitude: t.amplitude,
        }
    };
    order.sort_by(|&a, &b| {
        key_of(a)
            .order(&key_of(b))
            .then(layout.tasks[a].seed.cmp(&layout.tasks[b].seed))
            .then(a.cmp(&b))
    });
    let mut groups: Vec<Group> = Vec::new();
    let mut start = 0;
    while start < order.len() {
        let key = key_of(order[start]);
        let mut end = start;
        while end < order.len() && key_of(order[end]).same(&key) {
            end += 1;
        }
        let all = &order[start..end];
        let rows: Vec<usize> = all
            .iter()
            .copied()
            .filter(|&r| status[r] == Status::Done)
            .collect();
        let st = |s: Status| all.iter().filter(|&&r| status[r] == s).count();
        let values: Vec<Estimate> = Quantity::ALL
            .iter()
            .map(|&q| {
                Estimate::of(
                    &rows
                        .iter()
                        .map(|&r| cols.quantity(q, r))
                        .collect::<Vec<_>>(),
                )
            })
            .collect();
        let msd_at =
            |t: usize| -> Vec<f64> { rows.iter().map(|&r| msd[r * t_cycles + t]).collect() };
        let msd_t: Vec<Estimate> = (0..t_cycles).map(|t| Estimate::of(&msd_at(t))).collect();
        let msd_quartiles = (0..t_cycles)
            .map(|t| {
                let v = msd_at(t);
                let mut v: Vec<f64> = v.into_iter().filter(|x| x.is_finite()).collect();
                v.sort_by(f64::total_cmp);
                (quantile(&v, 0.25), quantile(&v, 0.5), quantile(&v, 0.75))
            })
            .collect();
        let box_l = if rows.is_empty() {
            file_l
        } else {
            rows.iter().map(|&r| cols.f("box_l", r)).sum::<f64>() / rows.len() as f64
        };
        let strain_amplitude = match key.protocol {
            Protocol::Aqs => key.amplitude,
            Protocol::Aqrd => key.amplitude / (n as f64 / 3.0).sqrt(),
        };
        if rows
            .iter()
            .any(|&r| rel_diff(cols.f("strain_amplitude", r), strain_amplitude) > SAME_STATE_RTOL)
        {
            notes.push(format!(
                "{}: the stored strain_amplitude differs from the formula (§7) by more than 1e-9",
                key.label()
            ));
        }
        let steps_redone = rows.iter().map(|&r| cols.redone[r]).sum();
        groups.push(Group {
            key,
            seeds: rows.iter().map(|&r| layout.tasks[r].seed).collect(),
            rows,
            total: all.len(),
            done: st(Status::Done),
            failed: st(Status::Failed),
            running: st(Status::Running),
            pending: st(Status::Pending),
            steps_redone,
            k: layout.k[all[0]],
            box_l,
            strain_amplitude,
            effective_strain: Interval::NAN,
            sqrt_kappa0: f64::NAN,
            values,
            sigma_max_rescaled: Estimate::EMPTY,
            gamma_0_rescaled: Estimate::EMPTY,
            msd: msd_t,
            msd_quartiles,
        });
        start = end;
    }

    // ξ tables: one (μ₀_AQRD, μ₀_AQS) and one (𝔉₀, 𝔉₀^AQS) pair per (ξ, seed).
    let mut xi_values: Vec<f64> = groups.iter().filter_map(|g| g.key.xi).collect();
    xi_values.sort_by(f64::total_cmp);
    xi_values.dedup_by(|a, b| a.to_bits() == b.to_bits());
    let mut xis = Vec::new();
    let mut kappa_pairs: PairsByXi = Vec::new();
    let mut pattern_pairs: PairsByXi = Vec::new();
    for &xi in &xi_values {
        // Groups are ordered by amplitude, so the first row met per seed has the smallest.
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
                        let differs = [
                            "mu0",
                            "mu0_aqs",
                            "pattern_variance0",
                            "pattern_variance0_aqs",
                        ]
                        .iter()
                        .any(|c| rel_diff(cols.f(c, r), cols.f(c, r0)) > SAME_STATE_RTOL);
                        if differs {
                            inconsistent += 1;
                        }
                    }
                }
            }
        }
        if inconsistent > 0 {
            notes.push(format!("ξ = {xi}: {inconsistent} row(s) disagree with the first row of the same seed on μ₀ or 𝔉₀ (they should share the initial state); the first row (smallest amplitude) is used"));
        }
        let pairs = |a: &str, b: &str| -> BTreeMap<u64, (f64, f64)> {
            first
                .iter()
                .map(|(&s, &r)| (s, (cols.f(a, r), cols.f(b, r))))
                .filter(|(_, (x, y))| x.is_finite() && y.is_finite() && *y != 0.0)
                .collect()
        };
        let kp = pairs("mu0", "mu0_aqs");
        let pp = pairs("pattern_variance0", "pattern_variance0_aqs");
        let split = |m: &BTreeMap<u64, (f64, f64)>| -> (Vec<f64>, Vec<f64>) {
            (
                m.values().map(|p| p.0).collect(),
                m.values().map(|p| p.1).collect(),
            )
        };
        let (kn, kd) = split(&kp);
        let (pn, pd) = split(&pp);
        xis.push(XiSummary {
            xi,
            seeds: first.keys().copied().collect(),
            kappa0: ratio_of_means(&kn, &kd, Bootstrap::new(BootstrapTable::Kappa0, xi)),
            pattern0: ratio_of_means(&pn, &pd, Bootstrap::new(BootstrapTable::Pattern0, xi)),
            inconsistent_rows: inconsistent,
        });
        kappa_pairs.push((xi, kp));
        pattern_pairs.push((xi, pp));
    }
    let kappa0_fit = power_law(&kappa_pairs, BootstrapTable::Kappa0Fit);
    let pattern0_fit = power_law(&pattern_pairs, BootstrapTable::Pattern0Fit);

    // Effective strains and rescaled loop measures.
    for g in &mut groups {
        let (sk, eff) = match g.key.xi {
            None => (1.0, Interval::exact(g.strain_amplitude)),
            Some(xi) => {
                let k = xis
                    .iter()
                    .find(|x| x.xi.to_bits() == xi.to_bits())
                    .expect("every ξ has a summary")
                    .kappa0
                    .ratio;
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

    let conversion = groups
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
                kappa0: xis
                    .iter()
                    .find(|x| x.xi.to_bits() == xi.to_bits())
                    .expect("summary")
                    .kappa0
                    .ratio,
                effective_strain: g.effective_strain,
                done: g.done,
            }
        })
        .collect();

    Ok(Report {
        path: file.path.clone(),
        provenance: file.provenance.clone(),
        n,
        cycles: t_cycles,
        record_curve: layout.record_curve,
        rows_total: status.len(),
        rows_pending: pending,
        rows_running: running,
        rows_done: done,
        rows_failed: failed,
        groups,
        xis,
        kappa0_fit,
        pattern0_fit,
        conversion,
        notes,
    })
}

/// The seed-averaged last cycle of a group: the 4K + 1 path points +A → −A → +A.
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

/// Averages the last-cycle curves of a group's done rows point by point (the rows of one group
/// share the strain grid, since they share K). Each seed's loop is first centred on its own
/// loop centre σ_c = ½[σ(+A) + σ(−A)] (`summary/sigma_center`, §9): the residual shear stress
/// of a packing differs from seed to seed by more than a small loop's σmax, so an uncentred
/// mean would show the spread of residual stresses rather than the loop. None if the file holds
/// no curves or the group has no done row.
pub fn mean_last_cycle(
    file: &SweepFile,
    report: &Report,
    group: &Group,
) -> Result<Option<LoopAverage>, ReportError> {
    if !report.record_curve || group.rows.is_empty() {
        return Ok(None);
    }
    let (a, b) = Schedule::new(group.k, report.cycles).cycle_points(report.cycles);
    let centre = file.float_column("sigma_center")?;
    let mut strain: Vec<f64> = Vec::new();
    let mut stresses: Vec<Vec<f64>> = Vec::new();
    for &r in &group.rows {
        let c = file.curve(r)?;
        if c.strain.len() <= b || !centre[r].is_finite() {
            continue;
        }
        if strain.is_empty() {
            strain = c.strain[a..=b].to_vec();
        }
        stresses.push(c.stress[a..=b].iter().map(|s| s - centre[r]).collect());
    }
    if stresses.is_empty() {
        return Ok(None);
    }
    let stress = (0..strain.len())
        .map(|i| Estimate::of(&stresses.iter().map(|s| s[i]).collect::<Vec<_>>()))
        .collect();
    Ok(Some(LoopAverage {
        strain,
        stress,
        seeds: stresses.len(),
        half: 2 * group.k,
    }))
}

/// The path (strain, stress) of each cycle 1..T.
pub type CyclePaths = Vec<(Vec<f64>, Vec<f64>)>;

/// All cycles 1..T of one seed (the group's lowest): (seed, paths).
pub fn seed_cycles(
    file: &SweepFile,
    report: &Report,
    group: &Group,
) -> Result<Option<(u64, CyclePaths)>, ReportError> {
    if !report.record_curve || group.rows.is_empty() {
        return Ok(None);
    }
    let c = file.curve(group.rows[0])?;
    let sched = Schedule::new(group.k, report.cycles);
    let mut out = Vec::new();
    for t in 1..=report.cycles {
        let (a, b) = sched.cycle_points(t);
        if c.strain.len() <= b {
            return Ok(None);
        }
        out.push((c.strain[a..=b].to_vec(), c.stress[a..=b].to_vec()));
    }
    Ok(Some((group.seeds[0], out)))
}

/// The last-cycle stress-drop sizes of all done rows of a group, pooled and multiplied by
/// `scale` (1/√κ₀ for AQRD, so that |Δσ̃|/√κ₀ compares with |Δσ|).
pub fn pooled_drop_sizes(
    file: &SweepFile,
    group: &Group,
    scale: f64,
) -> Result<Vec<f64>, ReportError> {
    let counts = file.int_column("stress_drops_last_cycle")?;
    let mut out = Vec::new();
    for &r in &group.rows {
        let (_, _, sizes) = file.drops(r, counts[r] as usize)?;
        out.extend(
            sizes
                .iter()
                .map(|s| s * scale)
                .filter(|s| s.is_finite() && *s > 0.0),
        );
    }
    Ok(out)
}

/// A histogram on logarithmic bins shared by several samples: `edges` (bins + 1, geometric) and
/// per sample the probability density count/(total · bin width) per bin.
#[derive(Debug, Clone)]
pub struct LogHistogram {
    pub edges: Vec<f64>,
    pub density: Vec<Vec<f64>>,
}

/// Log-binned densities of positive samples over their common range, at least one decade
/// (None if all are empty).
pub fn log_histogram(samples: &[Vec<f64>], bins: usize) -> Option<LogHistogram> {
    let all = samples
        .iter()
        .flatten()
        .copied()
        .filter(|v| v.is_finite() && *v > 0.0);
    let (lo, hi) = all.fold((f64::INFINITY, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        return None;
    }
    // Widen a little so that the extremes fall inside; samples within less than a decade get
    // one decade around their geometric centre (bins narrower than that mean nothing).
    let (lo, hi) = if hi / lo < 10.0 {
        let c = (lo * hi).sqrt();
        (c / 10f64.sqrt(), c * 10f64.sqrt())
    } else {
        (lo * (1.0 - 1e-9), hi * (1.0 + 1e-9))
    };
    let (l0, l1) = (lo.ln(), hi.ln());
    let edges: Vec<f64> = (0..=bins)
        .map(|i| (l0 + (l1 - l0) * i as f64 / bins as f64).exp())
        .collect();
    let density = samples
        .iter()
        .map(|s| {
            let mut c = vec![0usize; bins];
            let mut total = 0usize;
            for &v in s.iter().filter(|v| v.is_finite() && **v > 0.0) {
                let i = (((v.ln() - l0) / (l1 - l0)) * bins as f64).floor() as isize;
                c[i.clamp(0, bins as isize - 1) as usize] += 1;
                total += 1;
            }
            (0..bins)
                .map(|i| {
                    if total == 0 {
                        0.0
                    } else {
                        c[i] as f64 / (total as f64 * (edges[i + 1] - edges[i]))
                    }
                })
                .collect()
        })
        .collect();
    Some(LogHistogram { edges, density })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn t_quantiles_match_tables() {
        // Two-sided 95 % critical values (any statistics table).
        for (df, want) in [
            (1, 12.7062),
            (2, 4.3027),
            (4, 2.7764),
            (9, 2.2622),
            (29, 2.0452),
        ] {
            assert!(
                (t_quantile(df) - want).abs() < 1e-4,
                "df {df}: {}",
                t_quantile(df)
            );
        }
    }

    #[test]
    fn estimate_is_the_t_interval_of_finite_values() {
        let e = Estimate::of(&[1.0, 2.0, f64::NAN, 3.0, 6.0]);
        assert_eq!(e.n, 4);
        assert_eq!(e.mean, 3.0);
        let s = (14.0f64 / 3.0).sqrt(); // deviations −2, −1, 0, 3
        assert!((e.std - s).abs() < 1e-15);
        assert!((e.ci95 - 3.182446305284263 * s / 2.0).abs() < 1e-9);
        let one = Estimate::of(&[5.0]);
        assert_eq!((one.n, one.mean), (1, 5.0));
        assert!(one.ci95.is_nan());
        assert_eq!(Estimate::of(&[f64::NAN]).n, 0);
    }

    #[test]
    fn ratio_bootstrap_is_reproducible_and_brackets_the_estimate() {
        let num = [1.0, 1.2, 0.9, 1.1, 1.3, 0.8];
        let den = [2.0, 2.1, 1.9, 2.2, 2.4, 1.7];
        let a = ratio_of_means(&num, &den, Bootstrap::new(BootstrapTable::Kappa0, 2.0));
        let b = ratio_of_means(&num, &den, Bootstrap::new(BootstrapTable::Kappa0, 2.0));
        let c = ratio_of_means(&num, &den, Bootstrap::new(BootstrapTable::Kappa0, 3.5));
        assert_eq!(a.ratio.low.to_bits(), b.ratio.low.to_bits());
        assert_eq!(a.ratio.high.to_bits(), b.ratio.high.to_bits());
        assert_ne!(a.ratio.low.to_bits(), c.ratio.low.to_bits());
        assert!((a.ratio.value - 6.3 / 12.3).abs() < 1e-15);
        assert!(a.ratio.low < a.ratio.value && a.ratio.value < a.ratio.high);
        assert_eq!(a.valid_resamples, BOOTSTRAP_RESAMPLES);
    }

    #[test]
    fn power_law_fit_recovers_an_exact_law() {
        let pts: Vec<(f64, f64)> = [1.0, 2.0, 3.5, 5.5]
            .iter()
            .map(|&x| (x, 0.7 * f64::powf(x, -0.8)))
            .collect();
        let (b, la) = fit_power_law(&pts).unwrap();
        assert!((b + 0.8).abs() < 1e-12 && (la.exp() - 0.7).abs() < 1e-12);
        assert!(fit_power_law(&pts[..1]).is_none());
    }

    #[test]
    fn log_histogram_densities_integrate_to_one() {
        let s = vec![vec![1e-3, 2e-3, 5e-3, 1e-2, 3e-2], vec![4e-3]];
        let h = log_histogram(&s, 6).unwrap();
        for d in &h.density {
            let total: f64 = d
                .iter()
                .zip(h.edges.windows(2))
                .map(|(p, e)| p * (e[1] - e[0]))
                .sum();
            assert!((total - 1.0).abs() < 1e-12);
        }
        assert!(log_histogram(&[vec![]], 4).is_none());
    }

    #[test]
    fn quantile_interpolates() {
        assert_eq!(quantile(&[0.0, 10.0], 0.25), 2.5);
        assert_eq!(quantile(&[1.0, 2.0, 3.0], 0.5), 2.0);
    }
}

#[cfg(test)]
mod memory_tests {
    use super::*;

    /// MSD(t, t−1) = 1e-3 e^(−0.7 t) for five cycles, then the numerical floor: the rate is 0.7
    /// (the floor is left out); fewer than two cycles above the floor give NaN.
    #[test]
    fn msd_decay_rate_of_an_exponential() {
        let mut m: Vec<f64> = (1..=5).map(|t| 1e-3 * (-0.7 * t as f64).exp()).collect();
        m.extend([3e-24, 1e-25, 2e-24]);
        assert!((msd_decay_rate(&m) - 0.7).abs() < 1e-12);
        assert!(msd_decay_rate(&[1e-3, 1e-25, 1e-25]).is_nan());
        assert!(msd_decay_rate(&[]).is_nan());
    }
}
