//! The lowest modes of the accepted states, tracked from step to step, and the two tests of
//! "The end of a branch" (docs/physics.md §12) that use them.
//!
//! **Tracking.** A block of [`TRACKED_MODES`] vectors V (interleaved real displacements,
//! orthonormal on the relaxation space: no rattlers, no translations, ⊥ c for AQRD) follows the
//! lowest modes of the Hessian H of each accepted state. One step of the block preconditioned
//! inverse iteration with Rayleigh–Ritz per driving step (Knyazev's PINVIT in block form): the
//! residuals Rⱼ = H vⱼ − ρⱼ vⱼ (ρⱼ = vⱼᵀHvⱼ), the corrections Wⱼ = C Rⱼ with C the kept LDLᵀ
//! factor's inverse, and the lowest [`TRACKED_MODES`] Ritz pairs of H on span(V, W). Along a
//! branch H changes slowly, so the iterations accumulate over the steps.
//!
//! **The budget probe.** The affine step puts in B = U(x_a) − U(x) above the minimum x that the
//! continuation reached; the gradient flow from x_a has that energy to spend. For each tracked
//! mode v with curvature λ, at the distance s = √(2B/λ) where the harmonic energy ½λs² equals B,
//! the energy U(x ± s v) − U(x) is compared with B. In the cubic model U = ½λs² − κs³/6 the
//! barrier along v, 2λ³/(3κ²), is below B exactly when that ratio is below
//! 1 − 2/(3√3) ≈ 0.615 ([`PROBE_RATIO`] = 0.6). Near a saddle-node at γ_c the softest mode's
//! barrier vanishes as (γ_c − γ)^{3/2} and fails this test once it is below B; a branch that ends
//! along another low mode shows the same way. A mode that fails the probe sends the step to the
//! cross-check by plain FIRE. Modes above the lowest [`TRACKED_MODES`] are not probed, and the
//! cubic model does not hold across a contact change: a minimum whose stability rests on a
//! contact that the step made is the weak-contact test's (`drive::weak`).

use crate::minimize::branch::{move_by, BranchFactor};
use crate::model::hessian::Hessian;
use crate::model::sums::dot;
use crate::model::{ForceField, Packing};

/// How many of the lowest modes are tracked and probed.
pub const TRACKED_MODES: usize = 4;
/// A probe below this fraction of the budget fails (module doc: the cubic model's barrier is
/// then below the budget).
pub const PROBE_RATIO: f64 = 0.6;

/// The tracked block (module doc).
#[derive(Debug, Clone)]
pub struct SoftModes {
    /// The vectors, orthonormal on the relaxation space.
    v: Vec<Vec<f64>>,
    /// Their Rayleigh quotients vᵀHv at the last update, ascending.
    curvature: Vec<f64>,
}

impl SoftModes {
    /// A block of [`TRACKED_MODES`] fixed pseudo-random start vectors for N particles
    /// (deterministic).
    pub fn new(n: usize) -> SoftModes {
        SoftModes::with_block(n, TRACKED_MODES)
    }

    /// A block of `k` fixed pseudo-random start vectors for N particles (deterministic; the
    /// first vectors are those of a smaller block).
    pub fn with_block(n: usize, k: usize) -> SoftModes {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x50f7);
        let v = (0..k)
            .map(|_| (0..2 * n).map(|_| rng.random::<f64>() - 0.5).collect())
            .collect();
        SoftModes {
            v,
            curvature: vec![f64::NAN; k],
        }
    }

    /// The tracked vectors (interleaved real displacements), in the order of [`Self::curvatures`].
    pub fn vectors(&self) -> &[Vec<f64>] {
        &self.v
    }

    /// The tracked curvatures (Rayleigh quotients at the last update, ascending; NaN before it).
    pub fn curvatures(&self) -> &[f64] {
        &self.curvature
    }

    /// One block PINVIT step with Rayleigh–Ritz at the state of `h` with the factor `bf`
    /// (module doc). Returns whether the result is finite; otherwise the block stays as it was.
    pub fn update(&mut self, h: &Hessian, bf: &BranchFactor) -> bool {
        let m = self.v.first().map_or(0, Vec::len);
        let mut basis: Vec<Vec<f64>> = Vec::with_capacity(2 * self.v.len());
        for v in &self.v {
            let mut v = v.clone();
            h.project(&mut v);
            push_orthonormal(&mut basis, v);
        }
        let mut products = Vec::with_capacity(2 * basis.len());
        let mut corrections = Vec::with_capacity(basis.len());
        for v in &basis {
            let mut hv = vec![0.0; m];
            apply(h, v, &mut hv);
            let rho = dot(v, &hv);
            let r: Vec<f64> = hv.iter().zip(v).map(|(a, b)| a - rho * b).collect();
            let mut w = vec![0.0; m];
            bf.apply(&r, &mut w);
            corrections.push(w);
            products.push(hv);
        }
        for w in corrections {
            push_orthonormal(&mut basis, w);
        }
        let Some((values, vectors)) = ritz(h, &basis, products, self.v.len()) else {
            return false;
        };
        self.v = vectors;
        self.curvature = values;
        true
    }

    /// The budget probe (module doc) at the state `p` of energy `energy`, with budget B =
    /// U(x_a) − U(p) > 0: the index of the first mode whose energy at ±√(2B/λ) is below
    /// [`PROBE_RATIO`]·B, if any, and the energy evaluations made. `ff` evaluates the probes; `p`
    /// is not changed.
    pub fn probe(
        &self,
        p: &Packing,
        ff: &mut ForceField,
        energy: f64,
        budget: f64,
    ) -> (Option<usize>, u64) {
        let mut evaluations = 0;
        for j in 0..self.v.len() {
            for sign in [1.0, -1.0] {
                let Some(ratio) = self.probe_ratio(p, ff, energy, budget, (j, sign)) else {
                    continue;
                };
                evaluations += 1;
                // NaN (a non-finite energy) fails too.
                if ratio.is_nan() || ratio < PROBE_RATIO {
                    return (Some(j), evaluations);
                }
            }
        }
        (None, evaluations)
    }

    /// (U(p + σ s vⱼ) − energy)/B for mode j = `mode.0` and σ = `mode.1` = ±1, s = √(2B/λⱼ); None
    /// (nothing evaluated) unless B > 0 and λⱼ > 0.
    pub fn probe_ratio(
        &self,
        p: &Packing,
        ff: &mut ForceField,
        energy: f64,
        budget: f64,
        mode: (usize, f64),
    ) -> Option<f64> {
        let (v, lambda) = (&self.v[mode.0], self.curvature[mode.0]);
        if budget.is_nan() || lambda.is_nan() || budget <= 0.0 || lambda <= 0.0 {
            return None;
        }
        let s = (2.0 * budget / lambda).sqrt();
        let mut q = p.clone();
        move_by(&mut q, mode.1 * s, v);
        Some((ff.evaluate(&q).energy - energy) / budget)
    }
}

/// out = P H v on the relaxation space.
fn apply(h: &Hessian, v: &[f64], out: &mut [f64]) {
    h.apply(v, out);
    h.project(out);
}

/// Appends `v` to the orthonormal `basis` after Gram–Schmidt against it (twice, for rounding),
/// unless nothing of it is left (relative norm below 1e-10) or it is not finite.
pub(crate) fn push_orthonormal(basis: &mut Vec<Vec<f64>>, mut v: Vec<f64>) {
    let norm0 = dot(&v, &v).sqrt();
    for _ in 0..2 {
        for b in basis.iter() {
            let a = dot(b, &v);
            v.iter_mut().zip(b).for_each(|(x, y)| *x -= a * y);
        }
    }
    let norm = dot(&v, &v).sqrt();
    if norm.is_finite() && norm > 1e-10 * norm0 {
        v.iter_mut().for_each(|x| *x /= norm);
        basis.push(v);
    }
}

/// The `k` lowest Ritz pairs of H on the span of the orthonormal `basis` (values ascending),
/// given the products P H b of its first vectors in `products`; None if the projected matrix is
/// not finite or the basis has fewer than `k` vectors. The matrix is bᵢᵀ(H bⱼ) for i ≤ j,
/// mirrored (H is symmetric; its rounding asymmetry, ~1e-16 relative, is far below what the
/// probe resolves).
pub(crate) fn ritz(
    h: &Hessian,
    basis: &[Vec<f64>],
    mut products: Vec<Vec<f64>>,
    k: usize,
) -> Option<(Vec<f64>, Vec<Vec<f64>>)> {
    let d = basis.len();
    if d < k {
        return None;
    }
    let m = basis[0].len();
    for b in &basis[products.len()..] {
        let mut out = vec![0.0; m];
        apply(h, b, &mut out);
        products.push(out);
    }
    let mut a = nalgebra::DMatrix::<f64>::zeros(d, d);
    for j in 0..d {
        for i in 0..=j {
            let x = dot(&basis[i], &products[j]);
            a[(i, j)] = x;
            a[(j, i)] = x;
        }
    }
    if a.iter().any(|x| !x.is_finite()) {
        return None;
    }
    let eig = a.symmetric_eigen();
    let mut order: Vec<usize> = (0..d).collect();
    order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
    let values = order[..k].iter().map(|&i| eig.eigenvalues[i]).collect();
    let vectors = order[..k]
        .iter()
        .map(|&i| {
            let mut v = vec![0.0; m];
            for (c, b) in eig.eigenvectors.column(i).iter().zip(basis) {
                v.iter_mut().zip(b).for_each(|(x, y)| *x += c * y);
            }
            v
        })
        .collect();
    Some((values, vectors))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::minimize::branch::state_hessian;

    /// The inherent state of the test config at N = 64 (seed 1), its force field and Hessian.
    fn minimum() -> (Packing, ForceField, Hessian) {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/configs/tiny.toml");
        let (mut c, _) = crate::config::Config::load(std::path::Path::new(path)).unwrap();
        c.system.n = 64;
        let (p, _) = crate::simulate::initial_state(&c, 0, 1, None).unwrap();
        let mut ff = c.force_field();
        let (h, _, _) = state_hessian(&p, &mut ff, None);
        (p, ff, h)
    }

    /// The nonzero eigenvalues of P H P (the relaxation space), ascending, by nalgebra.
    fn dense_spectrum(h: &Hessian, m: usize) -> Vec<f64> {
        let mut a = nalgebra::DMatrix::<f64>::zeros(m, m);
        let (mut e, mut out) = (vec![0.0; m], vec![0.0; m]);
        for j in 0..m {
            e.fill(0.0);
            e[j] = 1.0;
            h.project(&mut e);
            apply(h, &e, &mut out);
            for (i, &x) in out.iter().enumerate() {
                a[(i, j)] = x;
            }
        }
        let sym = (&a + a.transpose()) * 0.5;
        let mut ev: Vec<f64> = sym
            .symmetric_eigenvalues()
            .iter()
            .copied()
            .filter(|x| x.abs() > 1e-9)
            .collect();
        ev.sort_by(f64::total_cmp);
        ev
    }

    /// With the exact factor of the state, the block iteration converges to the lowest
    /// eigenvalues of the dense spectrum (Rayleigh–Ritz values are upper bounds and, for an
    /// exact inverse preconditioner, their errors contract by about (λ_k/λ_{k+1})² per step:
    /// 30 steps reach the rounding of the dense solver, 1e-9 relative).
    #[test]
    fn the_tracked_block_converges_to_the_lowest_modes() {
        let (p, mut ff, h) = minimum();
        let bf = BranchFactor::at(&p, &mut ff, None).expect("a factor");
        assert!(bf.is_minimum());
        let dense = dense_spectrum(&h, 2 * p.n());
        let mut modes = SoftModes::new(p.n());
        for _ in 0..30 {
            assert!(modes.update(&h, &bf));
        }
        for (k, (&got, &want)) in modes.curvatures().iter().zip(&dense).enumerate() {
            assert!(
                (got - want).abs() <= 1e-9 * want,
                "mode {k}: tracked {got:e}, dense {want:e}"
            );
        }
    }

    /// In the harmonic limit the energy along every tracked mode is ½λs² to O(s³) (with the
    /// modes converged, λ is the curvature along v). A budget of 1e-12 puts the probes at
    /// s ≈ 1e-5: the cubic term is then ~1e-5 of B, the residual force's linear term at most
    /// ‖F‖s/B ≈ (8e-11 · 1.4e-5)/1e-12 ≈ 1e-3 (ftol 1e-11, N = 64), the energies' rounding
    /// ~1e-5. So each ratio is 1 within 5e-3, and the probe passes.
    #[test]
    fn probes_are_harmonic_for_a_small_budget() {
        let (p, mut ff, h) = minimum();
        let bf = BranchFactor::at(&p, &mut ff, None).expect("a factor");
        let mut modes = SoftModes::new(p.n());
        for _ in 0..30 {
            modes.update(&h, &bf);
        }
        let energy = ff.evaluate(&p).energy;
        let budget = 1e-12;
        for j in 0..TRACKED_MODES {
            for sign in [1.0, -1.0] {
                let r = modes
                    .probe_ratio(&p, &mut ff, energy, budget, (j, sign))
                    .expect("a probe");
                assert!((r - 1.0).abs() < 5e-3, "mode {j}, sign {sign}: ratio {r}");
            }
        }
        assert_eq!(modes.probe(&p, &mut ff, energy, budget).0, None);
    }
}
