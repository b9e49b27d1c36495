//! The per-task quantities a report averages over seeds (§9): their names, units and
//! descriptions in the tables.

/// The per-task quantities averaged over seeds (§9). AQRD rows hold the tilde quantities.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Quantity {
    /// σmax = ½[σ(+A) − σ(−A)] of the last cycle (σ̃max for AQRD).
    SigmaMax,
    /// γ₀ = ½(γ_d − γ_u) from the loop-centre crossings γ_d, γ_u of the last cycle (γ̃₀ for AQRD).
    Gamma0,
    /// The loop area I = ∮σ dγ of the last cycle (Ĩ for AQRD).
    LoopArea,
    /// μ₀: the modulus of the task's protocol (μ_AQS or μ_AQRD) at the initial state.
    Mu0,
    /// μ₀_AQS: μ_AQS of the initial state.
    Mu0Aqs,
    /// The task's own μ₀_AQRD/μ₀_AQS (AQRD only; the sweep's κ₀(ξ) is [`XiSummary::kappa0`](super::aggregate::XiSummary::kappa0)).
    Kappa0,
    /// 𝔉₀: the pattern variance of the task's pattern at the initial state (AQS: the affine one).
    PatternVariance0,
    /// 𝔉₀^AQS: the pattern variance of the centred affine pattern at the initial state.
    PatternVariance0Aqs,
    /// μ(end): the modulus of the task's protocol at the last snapshot.
    MuEnd,
    /// κ(end) = μ_AQRD/μ_AQS at the last snapshot (AQRD only).
    KappaEnd,
    /// 𝔉(end): the pattern variance of the task's pattern at the last snapshot.
    PatternVarianceEnd,
    /// 𝔉(end)/𝔉₀^AQS of one task.
    PatternRatioEnd,
    /// Stress drops in the last cycle.
    StressDrops,
    /// 1 if the packing ends in a limit cycle, else 0: its seed mean is the locked fraction.
    Locked,
    /// t*: the cycle from which the snapshots repeat with the final period (NaN if not locked).
    LockCycle,
    /// λ: the decay rate per cycle of MSD(t, t−1) ≈ A e^(−λt) ([`msd_decay_rate`](super::stats::msd_decay_rate)).
    MsdDecay,
}

impl Quantity {
    /// Every quantity, in the order of [`Group::values`](super::aggregate::Group::values).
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
