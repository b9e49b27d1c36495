//! The report's statistics, independent of the sweep file: the mean and two-sided Student-t
//! interval over seeds ([`Estimate`]), quantiles, the ratio of seed means with its paired
//! percentile bootstrap ([`ratio_of_means`]) and the reproducible generator behind it
//! ([`Bootstrap`]), the least-squares power law in log-log with the joint seed bootstrap across ξ
//! ([`fit_power_law`], `power_law`), the per-task MSD decay rate ([`msd_decay_rate`]) and
//! log-binned histograms ([`log_histogram`]). Which numbers of the report they make, and why
//! these methods, is in [`super::aggregate`]'s docs.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha20Rng;
use statrs::distribution::{ContinuousCDF, StudentsT};
use std::collections::BTreeMap;

/// Two-sided confidence level of every interval of the report.
pub const CONFIDENCE: f64 = 0.95;
/// Bootstrap resamples per interval.
pub const BOOTSTRAP_RESAMPLES: usize = 2000;
/// Fixed key of the bootstrap generator ("memsweep" in ASCII): changing it changes the report.
pub const BOOTSTRAP_SEED: u64 = 0x6d65_6d73_7765_6570;
/// Bootstrap tables (part of the generator key).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BootstrapTable {
    /// κ₀(ξ) at one ξ.
    Kappa0 = 1,
    /// 𝔉₀(ξ)/𝔉₀^AQS at one ξ.
    Pattern0 = 2,
    /// The power-law fit of κ₀(ξ).
    Kappa0Fit = 3,
    /// The power-law fit of 𝔉₀(ξ)/𝔉₀^AQS.
    Pattern0Fit = 4,
}

/// Mean and 95 % Student-t interval over seeds (finite values only).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Seeds with a finite value.
    pub n: usize,
    /// Mean of the finite values (NaN for n = 0).
    pub mean: f64,
    /// Sample standard deviation (n − 1 in the denominator; NaN for n < 2).
    pub std: f64,
    /// Half width t₀.₉₇₅,ₙ₋₁ · s/√n of the 95 % interval (NaN for n < 2).
    pub ci95: f64,
}

impl Estimate {
    /// No finite value: n = 0, the rest NaN.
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

    /// Lower end of the 95 % interval, mean − ci95.
    pub fn low(&self) -> f64 {
        self.mean - self.ci95
    }

    /// Upper end of the 95 % interval, mean + ci95.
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
    /// The point estimate.
    pub value: f64,
    /// Lower bound.
    pub low: f64,
    /// Upper bound.
    pub high: f64,
}

impl Interval {
    /// No estimate: all NaN.
    pub const NAN: Interval = Interval {
        value: f64::NAN,
        low: f64::NAN,
        high: f64::NAN,
    };

    /// The exact value `v`: both bounds `v`.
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
    /// ⟨numerator⟩ over the seeds.
    pub numerator_mean: f64,
    /// ⟨denominator⟩ over the seeds.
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
    /// Exponent β, with the 2.5 % and 97.5 % bootstrap quantiles.
    pub beta: Interval,
    /// Prefactor A, with the 2.5 % and 97.5 % bootstrap quantiles.
    pub prefactor: Interval,
    /// Resamples with at least two ξ (out of [`BOOTSTRAP_RESAMPLES`]).
    pub valid_resamples: usize,
}

impl PowerLaw {
    /// The fitted A ξ^β at `xi` (point estimates of A and β).
    pub fn at(&self, xi: f64) -> f64 {
        self.prefactor.value * xi.powf(self.beta.value)
    }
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

/// The bootstrap generator: ChaCha20 with key BOOTSTRAP_SEED (LE) ‖ table (LE) ‖ ξ's bits (LE)
/// ‖ 8 zero bytes, stream 0. Indices are drawn as ⌊u·n/2⁶⁴⌋ from the raw 64-bit output u (a
/// bias below n/2⁶⁴, and no dependence on rand's range sampler), so resamples are fixed by the
/// cipher alone.
pub struct Bootstrap {
    rng: ChaCha20Rng,
}

impl Bootstrap {
    /// The generator of `table` at `xi` (the power-law fits use ξ = 0).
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
pub(super) type PairsByXi = Vec<(f64, BTreeMap<u64, (f64, f64)>)>;

/// The power law of the ratio of seed means over ξ, with the joint seed bootstrap.
pub(super) fn power_law(pairs: &PairsByXi, table: BootstrapTable) -> Option<PowerLaw> {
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

/// A histogram on logarithmic bins shared by several samples: `edges` (bins + 1, geometric) and
/// per sample the probability density count/(total · bin width) per bin.
#[derive(Debug, Clone)]
pub struct LogHistogram {
    /// Bin edges, geometric (bins + 1).
    pub edges: Vec<f64>,
    /// Per sample, the density per bin (all 0 for an empty sample).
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
