//! Soundness of a quasistatic step (PHYSICS.md §12) and the continuation of an elastic branch.
//!
//! **Which states are minima.** [`BranchFactor`] is the sparse LDLᵀ factor of the Hessian of one
//! configuration, M = H + δ d̄ I on the non-rattler dofs (`model::factor`; δ = 1e-8 lifts the
//! translations). By Sylvester's law of inertia its negative pivots count the eigenvalues of H
//! below −δ d̄ on the non-rattler, translation-free space. Without a constraint (AQS, and the
//! initial state) the state is a local minimum iff there are none. With an AQRD constraint
//! (relaxation only ⊥ u, u the pattern projected onto that space and normalized) the relevant
//! matrix is H restricted to u⊥; with s = uᵀM⁻¹u, the inertia of the bordered matrix
//! [[M, u], [uᵀ, 0]] gives (Haynsworth) n₋(M|u⊥) = n₋(M) − 1 + [s > 0], so the state is a
//! constrained minimum iff (n₋(M) = 0 and s > 0) or (n₋(M) = 1 and s < 0) — the second case is
//! real: an AQRD equilibrium carries a force along c and can sit on a saddle of U that is a
//! minimum within the constraint surface. Zero modes (beyond the translations) count as
//! positive: the shift puts them at +δ d̄, and a negative eigenvalue smaller than δ d̄ ≈ 1e-8 of
//! the mean stiffness is not resolved either (a state that close to a saddle-node is at the
//! instability to within ~1e-16 in strain).
//!
//! **The corrector.** With the factor of a verified minimum, C = M⁻¹ − w wᵀ/s (w = M⁻¹u; C = M⁻¹
//! without constraint) is the inverse of M on the constraint space, and it is positive definite
//! there whenever that state was a minimum. An elastic step is then solved by the chord
//! iteration x ← x + P C P F from the affinely driven state: the first iterate is the tangent
//! predictor of the branch, δx = H⁻¹F(x_affine) ≈ −H⁻¹Ξ Δγ (AQS; the constrained analogue for
//! AQRD), the later ones correct it. Because C is positive definite, every step is a descent
//! direction (Fᵀ C F > 0) and the iteration is a preconditioned gradient method: a saddle is a
//! repelling fixed point of it (the linearized error map I − C H has an eigenvalue > 1 there),
//! unlike a Newton iteration with the current, possibly indefinite H, which converges to any
//! critical point. The chord is accepted only if every iterate cuts max|F| by at least
//! [`CHORD_FAIL_RATIO`] — the contraction that makes the converged state the unique critical
//! point within a few predictor lengths of the affine state (Newton–Kantorovich): the same
//! minimum as the branch of the previous step. Otherwise (the branch ended: a plastic event,
//! or the factor is too old) the driver redoes the step with FIRE from the affine state.

use super::newton::complete_step;
use crate::model::factor::HessianFactor;
use crate::model::hessian::Hessian;
use crate::model::structure::rattlers;
use crate::model::sums::dot;
use crate::model::{Evaluation, ForceField, Packing};

/// A chord iteration that cuts max|F| by less than this (ratio of successive max|F|) has left
/// the linear regime of the branch: the step is not elastic, or the factor is too far off.
pub const CHORD_FAIL_RATIO: f64 = 0.5;
/// Chord iterations per step (at the slowest accepted contraction, 0.5, this is three decades;
/// a fresh factor gains two to four decades per iteration).
pub const CHORD_MAX_ITERATIONS: usize = 24;
/// A chord slower than this (worst ratio of successive max|F|) marks the factor stale: the
/// next accepted state is factored anew (which also checks it rigorously).
pub const CHORD_REFRESH_RATIO: f64 = 0.05;

/// The factor of the Hessian of one state, with what the constrained solves need.
#[derive(Debug, Clone)]
pub struct BranchFactor {
    /// The Hessian it was built from: its projection (rattlers, translations, the constraint).
    h: Hessian,
    factor: HessianFactor,
    /// AQRD: w = P₀ M⁻¹ u and s = uᵀ w, u = `h.direction()`.
    constraint: Option<(Vec<f64>, f64)>,
}

impl BranchFactor {
    /// Factors `h` (built at `p`, with its constraint direction if any). None if the factor is
    /// numerically singular (a pivot below 1e-13 of the mean diagonal entry).
    pub fn new(h: Hessian, p: &Packing) -> Option<BranchFactor> {
        let factor = HessianFactor::new(&h, p)?;
        let constraint = h.direction().map(|u| {
            let mut w = vec![0.0; u.len()];
            factor.apply(u, &mut w);
            h.project_base(&mut w);
            let s = dot(u, &w);
            (w, s)
        });
        Some(BranchFactor {
            h,
            factor,
            constraint,
        })
    }

    /// Builds the Hessian of `p` (rattlers removed, ⊥ `constraint`) and factors it.
    pub fn at(
        p: &Packing,
        ff: &mut ForceField,
        constraint: Option<(&[f64], &[f64])>,
    ) -> Option<BranchFactor> {
        let contacts = ff.contacts(p);
        let rattler = rattlers(p.n(), &contacts);
        let mut h = Hessian::new(ff.potential, p.n(), &contacts, &rattler);
        if let Some((cx, cy)) = constraint {
            h = h.with_direction(cx, cy);
        }
        BranchFactor::new(h, p)
    }

    /// Eigenvalues of the Hessian below −δ d̄ on the relaxation space (non-rattlers,
    /// translation-free, ⊥ u for AQRD): Sylvester's inertia of M, with Haynsworth's correction
    /// for the constraint (module doc).
    pub fn negative_modes(&self) -> usize {
        let neg = self.factor.negative_pivots();
        match &self.constraint {
            None => neg,
            Some((_, s)) => (neg + usize::from(*s > 0.0)).saturating_sub(1),
        }
    }

    /// The state it was built at is a local minimum (on the constraint surface for AQRD).
    pub fn is_minimum(&self) -> bool {
        match &self.constraint {
            None => self.factor.negative_pivots() == 0,
            Some((_, s)) => {
                let neg = self.factor.negative_pivots();
                (neg == 0 && *s > 0.0) || (neg == 1 && *s < 0.0)
            }
        }
    }

    /// The Hessian the factor was built from.
    pub fn hessian(&self) -> &Hessian {
        &self.h
    }

    /// z = P C P₀ r with C = M⁻¹ − w wᵀ/s (module doc): the constrained inverse of M, projected
    /// with this factor's own projection. Symmetric, and positive definite on the relaxation
    /// space when [`BranchFactor::is_minimum`].
    pub fn apply(&self, r: &[f64], z: &mut [f64]) {
        let mut rr = r.to_vec();
        self.h.project_base(&mut rr);
        self.factor.apply(&rr, z);
        self.h.project_base(z);
        if let Some((w, s)) = &self.constraint {
            let a = dot(w, &rr) / s;
            for (zk, &wk) in z.iter_mut().zip(w) {
                *zk -= a * wk;
            }
        }
        self.h.project(z);
    }
}

/// How a chord attempt ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chord {
    pub converged: bool,
    /// Force evaluations made.
    pub evaluations: u64,
    /// The worst ratio of successive max|F| (0 if no iteration was needed).
    pub worst_ratio: f64,
    /// Max |F_i|² (projected) at the final positions, with their evaluation and ⟨F|c⟩.
    pub fmax2: f64,
    pub evaluation: Evaluation,
    pub force_along_pattern: f64,
}

/// Projects F ⊥ c in place (if constrained); returns (max_i |F_i|², ⟨F|c⟩ of the full force).
pub(crate) fn project_force(
    fx: &mut [f64],
    fy: &mut [f64],
    constraint: Option<(&[f64], &[f64])>,
) -> (f64, f64) {
    let n = fx.len();
    let mut fc = 0.0;
    if let Some((cx, cy)) = constraint {
        fc = (0..n).map(|i| fx[i] * cx[i] + fy[i] * cy[i]).sum();
        for i in 0..n {
            fx[i] -= fc * cx[i];
            fy[i] -= fc * cy[i];
        }
    }
    let m = crate::model::sums::sticky_max((0..n).map(|i| fx[i] * fx[i] + fy[i] * fy[i]));
    (m, fc)
}

/// The chord iteration x ← x + P C P F (module doc) from `p`, whose (projected) forces are in
/// (fx, fy) with max² `fmax2`. Stops converged at max|F| < ftol, or not converged as soon as an
/// iteration cuts max|F| by less than [`CHORD_FAIL_RATIO`], a value is not finite, or the
/// budget is spent; `p` is then left where the iteration stopped (the caller restores it).
#[allow(clippy::too_many_arguments)]
pub fn chord(
    p: &mut Packing,
    ff: &mut ForceField,
    constraint: Option<(&[f64], &[f64])>,
    bf: &BranchFactor,
    fx: &mut [f64],
    fy: &mut [f64],
    start: (f64, Evaluation, f64),
    ftol: f64,
) -> Chord {
    let n = p.n();
    let (mut fmax2, mut evaluation, mut fc) = start;
    let mut out = Chord {
        converged: false,
        evaluations: 0,
        worst_ratio: 0.0,
        fmax2,
        evaluation,
        force_along_pattern: fc,
    };
    let has_rattlers = (0..n).any(|i| !bf.h.is_active(i));
    let mut b = vec![0.0; 2 * n];
    let mut delta = vec![0.0; 2 * n];
    for _ in 0..CHORD_MAX_ITERATIONS {
        if fmax2 < ftol * ftol {
            out.converged = true;
            break;
        }
        for i in 0..n {
            b[2 * i] = fx[i];
            b[2 * i + 1] = fy[i];
        }
        bf.apply(&b, &mut delta);
        if has_rattlers {
            let contacts = ff.contacts(p);
            let rattler: Vec<bool> = (0..n).map(|i| !bf.h.is_active(i)).collect();
            complete_step(
                ff.potential,
                &contacts,
                &rattler,
                fx,
                fy,
                constraint,
                &mut delta,
            );
        }
        let g = p.strain;
        for i in 0..n {
            let (dx, dy) = (delta[2 * i], delta[2 * i + 1]);
            p.sx[i] += dx - g * dy;
            p.sy[i] += dy;
        }
        evaluation = ff.compute(p, fx, fy);
        out.evaluations += 1;
        let (m2, c) = project_force(fx, fy, constraint);
        let ratio = (m2 / fmax2).sqrt();
        if !(evaluation.energy.is_finite() && ratio.is_finite()) || ratio > CHORD_FAIL_RATIO {
            out.worst_ratio = if ratio.is_nan() { f64::INFINITY } else { ratio };
            return out;
        }
        out.worst_ratio = out.worst_ratio.max(ratio);
        fmax2 = m2;
        fc = c;
    }
    out.converged = fmax2 < ftol * ftol;
    out.fmax2 = fmax2;
    out.evaluation = evaluation;
    out.force_along_pattern = fc;
    out
}
