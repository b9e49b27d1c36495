//! The pair law (docs/physics.md §2): ε = 1 − r/(ρᵢ+ρⱼ), V = ε^α/α for ε > 0, else 0.
//! V'(r) = −ε^(α−1)/σᵢⱼ, V''(r) = (α−1) ε^(α−2)/σᵢⱼ² with σᵢⱼ = ρᵢ + ρⱼ.
//!
//! Kernels are monomorphized per law ([`PairLaw`]) so the Hertz case evaluates ε^1.5 as ε·√ε and
//! the harmonic case needs no root at all; any other α uses `powf`.

/// The pair law selected by the exponent α.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Potential {
    /// α = 2.
    Harmonic,
    /// α = 2.5.
    Hertz,
    /// Any other α > 1.
    Power(f64),
}

impl Potential {
    /// The law for exponent α (exact comparisons: 2 and 2.5 are exact in binary).
    pub fn from_alpha(alpha: f64) -> Potential {
        if alpha == 2.0 {
            Potential::Harmonic
        } else if alpha == 2.5 {
            Potential::Hertz
        } else {
            Potential::Power(alpha)
        }
    }

    /// The exponent α.
    pub fn alpha(self) -> f64 {
        match self {
            Potential::Harmonic => 2.0,
            Potential::Hertz => 2.5,
            Potential::Power(a) => a,
        }
    }

    /// V(ε) = ε^α/α (ε ≥ 0).
    pub fn energy(self, eps: f64) -> f64 {
        match self {
            Potential::Harmonic => Harmonic.energy_and_g(eps).0,
            Potential::Hertz => Hertz.energy_and_g(eps).0,
            Potential::Power(a) => Power(a).energy_and_g(eps).0,
        }
    }

    /// g(ε) = ε^(α−1), so that V'(r) = −g/σ.
    pub fn g(self, eps: f64) -> f64 {
        match self {
            Potential::Harmonic => Harmonic.energy_and_g(eps).1,
            Potential::Hertz => Hertz.energy_and_g(eps).1,
            Potential::Power(a) => Power(a).energy_and_g(eps).1,
        }
    }

    /// g'(ε) = (α−1) ε^(α−2), so that V''(r) = g'/σ².
    pub fn g_prime(self, eps: f64) -> f64 {
        match self {
            Potential::Harmonic => Harmonic.g_prime(eps),
            Potential::Hertz => Hertz.g_prime(eps),
            Potential::Power(a) => Power(a).g_prime(eps),
        }
    }
}

/// A pair law in terms of the overlap ε ≥ 0 (callers clamp ε at 0).
pub trait PairLaw: Copy {
    /// (V(ε), g(ε) = ε^(α−1)).
    fn energy_and_g(self, eps: f64) -> (f64, f64);
    /// g'(ε) = (α−1) ε^(α−2) for ε > 0.
    fn g_prime(self, eps: f64) -> f64;
}

/// α = 2: V = ε²/2.
#[derive(Debug, Clone, Copy)]
pub struct Harmonic;
/// α = 2.5: V = ε^2.5/2.5, with ε^1.5 = ε·√ε (exact to rounding, no `powf`).
#[derive(Debug, Clone, Copy)]
pub struct Hertz;
/// General α > 1.
#[derive(Debug, Clone, Copy)]
pub struct Power(pub f64);

impl PairLaw for Harmonic {
    #[inline(always)]
    fn energy_and_g(self, eps: f64) -> (f64, f64) {
        (0.5 * eps * eps, eps)
    }
    #[inline(always)]
    fn g_prime(self, eps: f64) -> f64 {
        if eps > 0.0 {
            1.0
        } else {
            0.0
        }
    }
}

impl PairLaw for Hertz {
    #[inline(always)]
    fn energy_and_g(self, eps: f64) -> (f64, f64) {
        let g = eps * eps.sqrt();
        (g * eps * 0.4, g)
    }
    #[inline(always)]
    fn g_prime(self, eps: f64) -> f64 {
        1.5 * eps.sqrt()
    }
}

impl PairLaw for Power {
    #[inline(always)]
    fn energy_and_g(self, eps: f64) -> (f64, f64) {
        if eps <= 0.0 {
            return (0.0, 0.0);
        }
        let g = eps.powf(self.0 - 1.0);
        (g * eps / self.0, g)
    }
    #[inline(always)]
    fn g_prime(self, eps: f64) -> f64 {
        if eps <= 0.0 {
            return 0.0;
        }
        (self.0 - 1.0) * eps.powf(self.0 - 2.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// g = dV/dε and g' = dg/dε by central differences (h = 1e-6: truncation ~h² ≈ 1e-12,
    /// round-off ~1e-16/h ≈ 1e-10; tolerance 1e-8 relative).
    #[test]
    fn derivatives_match_finite_differences() {
        for pot in [
            Potential::Harmonic,
            Potential::Hertz,
            Potential::Power(3.0),
            Potential::Power(1.7),
        ] {
            for &eps in &[0.01, 0.1, 0.3, 0.8] {
                let h = 1e-6;
                let dv = (pot.energy(eps + h) - pot.energy(eps - h)) / (2.0 * h);
                assert!(
                    (dv - pot.g(eps)).abs() <= 1e-8 * pot.g(eps).abs(),
                    "{pot:?} eps={eps}"
                );
                let dg = (pot.g(eps + h) - pot.g(eps - h)) / (2.0 * h);
                assert!(
                    (dg - pot.g_prime(eps)).abs() <= 1e-8 * pot.g_prime(eps).abs(),
                    "{pot:?} eps={eps}"
                );
            }
        }
    }

    #[test]
    fn hertz_matches_powf_and_vanishes_at_contact() {
        for &eps in &[1e-6, 0.05, 0.5] {
            let (e, g) = Hertz.energy_and_g(eps);
            assert!((g - f64::powf(eps, 1.5)).abs() <= 4.0 * f64::EPSILON * g);
            assert!((e - f64::powf(eps, 2.5) / 2.5).abs() <= 4.0 * f64::EPSILON * e);
        }
        assert_eq!(Hertz.energy_and_g(0.0), (0.0, 0.0));
        assert_eq!(Potential::from_alpha(2.5), Potential::Hertz);
        assert_eq!(Potential::from_alpha(2.0), Potential::Harmonic);
    }
}
