//! Soundness of a quasistatic step (docs/physics.md §12) and the continuation of an elastic branch.
//!
//! **Which states are minima.** [`BranchFactor`] is the sparse LDLᵀ factor of the Hessian of one
//! configuration, M = H + δ d̄ I on the non-rattler dofs (`minimize::factor`; δ = 1e-8 lifts the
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
//! instability to within ~1e-16 in strain). The pivots and s both come from the f64
//! factorization (s as the Schur complement of the bordered matrix,
//! [`HessianFactor::bordered`]); the f32 solves of the stored factor are not accurate enough for
//! s near a singular M and once flipped its sign (docs/physics.md §12). Where the state has
//! rattlers the decision is made over every particle ([`stability`]): the factor with the
//! rattlers held fixed is not U's Hessian when one carries load.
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

use super::factor::HessianFactor;
use super::newton::{complete_step, rattler_blocks};
use crate::model::hessian::Hessian;
use crate::model::structure::rattlers;
use crate::model::sums::dot;
use crate::model::{ForceField, Packing};

/// An iteration that multiplies max|F| by more than this diverges: not the branch's basin.
pub const CHORD_FAIL_RATIO: f64 = 2.0;
/// The corrector's displacement from the affine state may exceed its first (linear-response)
/// step by at most this factor (max over particles): an elastic step moves the packing by its
/// linear response plus a correction of second order in Δs; an avalanche moves it by orders
/// of magnitude more.
pub const DISPLACEMENT_FACTOR: f64 = 2.0;
/// Corrector iterations per step (search directions; about one decade of max|F| each).
pub const CHORD_MAX_ITERATIONS: usize = 24;
/// A corrector that needed more iterations than this marks the factor stale: the accepted
/// state is factored anew (which also checks it rigorously).
pub const CHORD_REFRESH_ITERATIONS: usize = 16;

/// The factor of the Hessian of one state, with what the constrained solves need.
#[derive(Debug, Clone)]
pub struct BranchFactor {
    /// The Hessian it was built from: its projection (rattlers, translations, the constraint).
    h: Hessian,
    factor: HessianFactor,
    /// AQRD only: what the constraint u = `h.direction()` needs.
    constraint: Option<Constraint>,
    /// Whether the state has rattlers (their dofs are outside the factor).
    has_rattlers: bool,
}

/// The constraint's part of an AQRD [`BranchFactor`].
#[derive(Debug, Clone)]
struct Constraint {
    /// w = P₀ M⁻¹ u by the (f32) solve.
    w: Vec<f64>,
    /// uᵀ w, which the corrector's C uses (so that C u = 0 holds for the factor's own M⁻¹).
    s_solve: f64,
    /// s = uᵀ M⁻¹ u from the f64 factorization ([`HessianFactor::bordered`]), which decides
    /// the inertia: the f32 solve's s can have the wrong sign near a singular M.
    s: f64,
}

impl BranchFactor {
    /// Factors `h` (built at `p` with the rattlers `rattler`, with its constraint direction if
    /// any). None if the factor is numerically singular (a pivot below 1e-13 of the mean
    /// diagonal entry).
    pub fn new(h: Hessian, p: &Packing, rattler: &[bool]) -> Option<BranchFactor> {
        let (factor, constraint) = match h.direction() {
            None => (HessianFactor::new(&h, p)?, None),
            Some(u) => {
                let factor = HessianFactor::bordered(&h, p, u)?;
                let mut w = vec![0.0; u.len()];
                factor.apply(u, &mut w);
                h.project_base(&mut w);
                let c = Constraint {
                    s_solve: dot(u, &w),
                    s: factor.border_form()?,
                    w,
                };
                (factor, Some(c))
            }
        };
        Some(BranchFactor {
            has_rattlers: rattler.iter().any(|&r| r),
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
        let (h, _, rattler) = state_hessian(p, ff, constraint);
        BranchFactor::new(h, p, &rattler)
    }

    /// Eigenvalues of the Hessian below −δ d̄ on the relaxation space (non-rattlers,
    /// translation-free, ⊥ u for AQRD): Sylvester's inertia of M, with Haynsworth's correction
    /// for the constraint (module doc).
    pub fn negative_modes(&self) -> usize {
        let neg = self.factor.negative_pivots();
        match &self.constraint {
            None => neg,
            Some(c) => (neg + usize::from(c.s > 0.0)).saturating_sub(1),
        }
    }

    /// The state it was built at is a local minimum (on the constraint surface for AQRD).
    pub fn is_minimum(&self) -> bool {
        let neg = self.factor.negative_pivots();
        match &self.constraint {
            None => neg == 0,
            Some(c) => (neg == 0 && c.s > 0.0) || (neg == 1 && c.s < 0.0),
        }
    }

    /// The factor's f32 solves agree with its f64 factorization on the sign of s = uᵀ M⁻¹ u
    /// (always true without a constraint). Where they do not, the corrector's C is not the
    /// positive definite constrained inverse the continuation needs, although the state may be
    /// a minimum: such a factor is not kept (`minimize::newton::FactorCache::offer`).
    pub fn solves_are_consistent(&self) -> bool {
        self.constraint
            .as_ref()
            .is_none_or(|c| (c.s_solve > 0.0) == (c.s > 0.0))
    }

    /// s = uᵀ M⁻¹ u of an AQRD factor: (the f64 factorization's, the f32 solve's).
    pub fn constraint_forms(&self) -> Option<(f64, f64)> {
        self.constraint.as_ref().map(|c| (c.s, c.s_solve))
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
        if let Some(c) = &self.constraint {
            let a = dot(&c.w, &rr) / c.s_solve;
            for (zk, &wk) in z.iter_mut().zip(&c.w) {
                *zk -= a * wk;
            }
        }
        self.h.project(z);
    }
}

/// Whether a state is a local minimum (docs/physics.md §12), decided over every particle, and
/// the factor the continuation keeps.
pub struct Stability {
    /// The state is a minimum (on the constraint surface for AQRD).
    pub minimum: bool,
    /// Eigenvalues below −δ d̄ on the relaxation space (see [`BranchFactor::negative_modes`]).
    pub negative_modes: usize,
    /// The factor on the non-rattler space, for the continuation's corrector and the polish
    /// (None where it is numerically singular).
    pub factor: Option<BranchFactor>,
    /// Factorizations made: 1, or 2 where a rattler has a contact or weight in the pattern.
    pub factorizations: u64,
}

/// The stability certificate of `p` (module doc, "Which states are minima"): the inertia of
/// U's Hessian over every particle, the translations and for AQRD the constraint removed. The
/// continuation's factor works on the non-rattler space with the rattlers held fixed; where the
/// state has rattlers that is not U's Hessian, so the decision comes from a second
/// factorization with every particle free:
/// - a rattler (fewer than three contacts) can carry load: in AQRD the constraint force holds
///   one between two compressed, nearly opposite contacts, whose transverse stiffness −f/r
///   each makes the particle's sideways motion unstable on its own (−1.2e-4 … −1.1e-5 in the
///   three states found);
/// - held fixed, such a rattler also resists the translations of the rest, so that a
///   near-translation picked up that negative stiffness (−4.8e-7) while the constraint
///   direction, projected off the translations, missed it: minima were called saddles;
/// - with the rattler free, the pattern's weight on it (the pattern's rattlers are those of
///   the initial state) is what pins that motion: those states are minima on the constraint
///   surface (lowest eigenvalue 4.9e-5 … 2.5e-4), the full factor says so.
///
/// Free rattlers without contacts are exact zero modes there, lifted by the shift like the
/// translations. Where every rattler is free and has no weight in the pattern, U's Hessian is the
/// held-fixed one plus their zero blocks and the constraint direction is the same, so the
/// held-fixed factor decides alone (its inertia and s are the full one's). A free rattler with
/// weight in the pattern does not: its free motion keeps the constraint while a negative mode
/// of the rest is followed, so the full factor (s > 0 from the rattler's lifted zero block)
/// finds the constrained saddle that the held-fixed one would pass as a minimum.
/// None: the Hessian that decides is numerically singular.
pub fn stability(
    p: &Packing,
    ff: &mut ForceField,
    constraint: Option<(&[f64], &[f64])>,
) -> Option<Stability> {
    let contacts = ff.contacts(p);
    let rattler = rattlers(p.n(), &contacts);
    let factor_on = |mask: &[bool]| {
        let h = hessian_on(ff.potential, p.n(), &contacts, mask, constraint);
        BranchFactor::new(h, p, mask)
    };
    let reduced = factor_on(&rattler);
    // Unless a rattler has a contact or weight in the pattern, U's Hessian is the held-fixed
    // one plus zero blocks, with the same constraint direction: the held-fixed factor's inertia
    // and s are the full one's, and it decides alone.
    let in_pattern = |i: usize| constraint.is_some_and(|(cx, cy)| cx[i] != 0.0 || cy[i] != 0.0);
    let decisive = (0..p.n()).filter(|&i| rattler[i]).all(|i| !in_pattern(i))
        && contacts.iter().all(|c| !rattler[c.i] && !rattler[c.j]);
    if decisive {
        let f = reduced?;
        return Some(Stability {
            minimum: f.is_minimum(),
            negative_modes: f.negative_modes(),
            factor: Some(f),
            factorizations: 1,
        });
    }
    let full = factor_on(&vec![false; p.n()])?;
    Some(Stability {
        minimum: full.is_minimum(),
        negative_modes: full.negative_modes(),
        factor: reduced,
        factorizations: 2,
    })
}

/// The Hessian of `p` on its relaxation space: the rattlers of its current contacts removed,
/// and ⊥ `constraint` for AQRD; with those contacts and the rattler mask.
pub fn state_hessian(
    p: &Packing,
    ff: &mut ForceField,
    constraint: Option<(&[f64], &[f64])>,
) -> (Hessian, Vec<crate::model::Contact>, Vec<bool>) {
    let contacts = ff.contacts(p);
    let rattler = rattlers(p.n(), &contacts);
    let h = hessian_on(ff.potential, p.n(), &contacts, &rattler, constraint);
    (h, contacts, rattler)
}

/// The Hessian of `contacts` with the particles flagged in `rattler` held fixed, ⊥
/// `constraint` for AQRD.
fn hessian_on(
    potential: crate::model::Potential,
    n: usize,
    contacts: &[crate::model::Contact],
    rattler: &[bool],
    constraint: Option<(&[f64], &[f64])>,
) -> Hessian {
    let h = Hessian::new(potential, n, contacts, rattler);
    match constraint {
        Some((cx, cy)) => h.with_direction(cx, cy),
        None => h,
    }
}

/// Why the corrector stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChordStop {
    /// max|F| < ftol.
    Converged,
    /// The iteration budget ran out.
    Budget,
    /// A direction with non-positive curvature, or not a descent direction.
    Curvature,
    /// max|F| grew by more than [`CHORD_FAIL_RATIO`] in an iteration, or a value is not finite.
    Divergence,
    /// The displacement exceeded [`DISPLACEMENT_FACTOR`] × the first step.
    Displacement,
}

/// How a chord attempt ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chord {
    pub converged: bool,
    pub stop: ChordStop,
    /// Force evaluations made.
    pub evaluations: u64,
    /// The worst ratio of successive max|F| (0 if no iteration was needed).
    pub worst_ratio: f64,
    /// Iterations (search directions) made.
    pub iterations: usize,
    /// The forces at the final positions.
    pub residual: super::Residual,
}

/// Projects F ⊥ c in place (if constrained); returns (max_i |F_i|², ⟨F|c⟩ of the full force).
pub fn project_force(
    fx: &mut [f64],
    fy: &mut [f64],
    constraint: Option<(&[f64], &[f64])>,
) -> (f64, f64) {
    let n = fx.len();
    let fc = super::remove_pattern_component(fx, fy, constraint);
    let m = crate::model::sums::sticky_max((0..n).map(|i| fx[i] * fx[i] + fy[i] * fy[i]));
    (m, fc)
}

/// Interleaved ⟨F, d⟩ of the force columns and a 2N step.
fn force_dot(fx: &[f64], fy: &[f64], d: &[f64]) -> f64 {
    (0..fx.len())
        .map(|i| fx[i] * d[2 * i] + fy[i] * d[2 * i + 1])
        .sum()
}

/// Where the corrector's displacement is measured from, how far it may go, and when it has
/// arrived (max|F| < ftol).
#[derive(Debug, Clone)]
pub struct Reach {
    /// Force tolerance of the converged state.
    pub ftol: f64,
    /// Reduced positions of the affine state.
    pub origin: (Vec<f64>, Vec<f64>),
    /// Largest allowed max_i |Δrᵢ| from the origin (real coordinates); `None`: set from the
    /// first step, [`DISPLACEMENT_FACTOR`] × its length.
    pub allowed: Option<f64>,
}

/// The corrector (module doc) from `p`, whose (projected) forces are in (fx, fy) with max²
/// `fmax2`: preconditioned nonlinear conjugate gradients with C, Polak–Ribière⁺ directions and
/// a secant line search on the directional force. Stops converged at max|F| < ftol, or not
/// converged (with the reason) as soon as a direction has non-positive curvature, max|F| grows
/// by more than [`CHORD_FAIL_RATIO`], a value is not finite, the displacement from the origin
/// exceeds the allowed reach, or the budget is spent; `p` is then left where the iteration
/// stopped (the caller restores it). `reach.allowed` is set on return.
pub fn chord(
    p: &mut Packing,
    ff: &mut ForceField,
    constraint: Option<(&[f64], &[f64])>,
    bf: &BranchFactor,
    forces: (&mut [f64], &mut [f64]),
    start: super::Residual,
    reach: &mut Reach,
) -> Chord {
    let (fx, fy) = forces;
    let ftol = reach.ftol;
    let n = p.n();
    let (mut fmax2, mut evaluation, mut fc) =
        (start.fmax2, start.evaluation, start.force_along_pattern);
    let mut out = Chord {
        converged: false,
        stop: ChordStop::Budget,
        evaluations: 0,
        worst_ratio: 0.0,
        iterations: 0,
        residual: start,
    };
    let mut precondition = Preconditioner::new(bf, constraint, n);
    let mut search = Directions::new(n);
    for it in 0..CHORD_MAX_ITERATIONS {
        if fmax2 < ftol * ftol {
            break;
        }
        precondition.apply(p, ff, fx, fy, &mut search.z);
        let Some(g0) = search.next(it, fx, fy) else {
            out.stop = ChordStop::Curvature;
            return out;
        };
        let (trial, evaluations) = secant_search(
            p,
            ff,
            constraint,
            (&mut *fx, &mut *fy),
            &search.d,
            g0,
            reach,
        );
        out.evaluations += evaluations;
        let Some(r) = trial else {
            // Not positive curvature along a descent direction: not an elastic branch.
            out.stop = ChordStop::Curvature;
            return out;
        };
        let (m2, ev2, c2) = (r.fmax2, r.evaluation, r.force_along_pattern);
        let ratio = (m2 / fmax2).sqrt();
        if !(ev2.energy.is_finite() && ratio.is_finite()) || ratio > CHORD_FAIL_RATIO {
            out.worst_ratio = if ratio.is_nan() { f64::INFINITY } else { ratio };
            out.stop = ChordStop::Divergence;
            return out;
        }
        let moved = displacement2(p, &reach.origin);
        let allowed = reach.allowed.unwrap_or(f64::INFINITY);
        if moved.is_nan() || moved.sqrt() > allowed {
            out.stop = ChordStop::Displacement; // beyond linear response: a plastic event
            return out;
        }
        out.worst_ratio = out.worst_ratio.max(ratio);
        out.iterations = it + 1;
        (fmax2, evaluation, fc) = (m2, ev2, c2);
    }
    out.converged = fmax2 < ftol * ftol;
    if out.converged {
        out.stop = ChordStop::Converged;
    }
    out.residual = super::Residual {
        fmax2,
        evaluation,
        force_along_pattern: fc,
    };
    out
}

/// z = C F (the preconditioned force) with the rattlers' own Newton steps, their blocks from
/// the current contacts. A rattler's equilibrium is degenerate (a one-contact rattler may sit
/// anywhere along its contact's tangent); its current-contact block has no component along
/// the degenerate directions, so the rattler never moves along them and its end point does
/// not depend on the solver's path. (Blocks of the factor's older state can have full rank
/// where the rattler has since lost a contact: they moved it along its tangent, differently
/// in every cycle — MSD 1e-13 … 1e-10 in a limit cycle.)
struct Preconditioner<'a> {
    bf: &'a BranchFactor,
    constraint: Option<(&'a [f64], &'a [f64])>,
    /// The factor's rattlers (particles outside its Hessian).
    rattler: Vec<bool>,
    /// F interleaved.
    b: Vec<f64>,
}

impl<'a> Preconditioner<'a> {
    fn new(
        bf: &'a BranchFactor,
        constraint: Option<(&'a [f64], &'a [f64])>,
        n: usize,
    ) -> Preconditioner<'a> {
        Preconditioner {
            bf,
            constraint,
            rattler: (0..n).map(|i| !bf.h.is_active(i)).collect(),
            b: vec![0.0; 2 * n],
        }
    }

    /// z = C F for the forces (fx, fy) at `p`.
    fn apply(&mut self, p: &Packing, ff: &mut ForceField, fx: &[f64], fy: &[f64], z: &mut [f64]) {
        let n = self.rattler.len();
        let b = &mut self.b;
        for i in 0..n {
            b[2 * i] = fx[i];
            b[2 * i + 1] = fy[i];
        }
        self.bf.apply(b, z);
        if self.bf.has_rattlers {
            let contacts = ff.contacts_touching(p, &self.rattler);
            let blocks = rattler_blocks(ff.potential, &contacts, &self.rattler);
            complete_step(&blocks, fx, fy, self.constraint, z);
        }
    }
}

/// The corrector's search directions: Polak–Ribière⁺ on the preconditioned force z.
struct Directions {
    /// z = C F at the current point (set by the [`Preconditioner`]).
    z: Vec<f64>,
    /// The search direction.
    d: Vec<f64>,
    /// ⟨z, F⟩ of the last direction's start and the force there (for Polak–Ribière).
    zf_old: f64,
    fx_old: Vec<f64>,
    fy_old: Vec<f64>,
}

impl Directions {
    fn new(n: usize) -> Directions {
        Directions {
            z: vec![0.0; 2 * n],
            d: vec![0.0; 2 * n],
            zf_old: 0.0,
            fx_old: vec![0.0; n],
            fy_old: vec![0.0; n],
        }
    }

    /// The direction of iteration `it` from z and the forces (fx, fy): z at the first iteration
    /// and where the Polak–Ribière⁺ direction is not a descent direction. Returns g₀ = ⟨F, d⟩,
    /// or None where d or z is not a descent direction; keeps ⟨z, F⟩ and F for the next.
    fn next(&mut self, it: usize, fx: &[f64], fy: &[f64]) -> Option<f64> {
        let n = self.fx_old.len();
        let (z, d) = (&self.z, &mut self.d);
        let (fx_old, fy_old) = (&mut self.fx_old, &mut self.fy_old);
        let zf = force_dot(fx, fy, z);
        if it == 0 {
            d.copy_from_slice(z);
        } else {
            // β = max(0, ⟨z, F − F_old⟩ / ⟨z_old, F_old⟩).
            let zdf: f64 = (0..n)
                .map(|i| z[2 * i] * (fx[i] - fx_old[i]) + z[2 * i + 1] * (fy[i] - fy_old[i]))
                .sum();
            let beta = (zdf / self.zf_old).max(0.0);
            for k in 0..2 * n {
                d[k] = z[k] + beta * d[k];
            }
            let g = force_dot(fx, fy, d);
            if g.is_nan() || g <= 0.0 {
                d.copy_from_slice(z); // not a descent direction: restart
            }
        }
        let g0 = force_dot(fx, fy, d);
        if !(g0 > 0.0 && zf > 0.0) {
            return None;
        }
        self.zf_old = zf;
        fx_old.copy_from_slice(fx);
        fy_old.copy_from_slice(fy);
        Some(g0)
    }
}

/// Moves `p` by t·d (interleaved, real coordinates; the reduced frame follows).
pub(crate) fn move_by(p: &mut Packing, t: f64, d: &[f64]) {
    let n = p.n();
    let g = p.strain;
    for i in 0..n {
        let (dx, dy) = (t * d[2 * i], t * d[2 * i + 1]);
        p.sx[i] += dx - g * dy;
        p.sy[i] += dy;
    }
}

/// The line search along `d` from `p`, g₀ = ⟨F, d⟩: a trial unit step, then the secant
/// minimizer of the energy along d (the unit step itself where that is within 1e-3 of it); sets
/// `reach.allowed` from the first step where unset. Returns the residual at the new point, None
/// where the curvature along d is not positive or the trial not finite, and the force
/// evaluations made.
fn secant_search(
    p: &mut Packing,
    ff: &mut ForceField,
    constraint: Option<(&[f64], &[f64])>,
    forces: (&mut [f64], &mut [f64]),
    d: &[f64],
    g0: f64,
    reach: &mut Reach,
) -> (Option<super::Residual>, u64) {
    let (fx, fy) = forces;
    let n = p.n();
    let mut evaluations = 0u64;
    // Trial unit step, then the secant minimizer of the energy along d:
    // U(x + t d) ≈ U − t g₀ + ½ t² (g₀ − g₁), g = ⟨F, d⟩.
    let (sx0, sy0) = (p.sx.clone(), p.sy.clone());
    move_by(p, 1.0, d);
    let ev1 = ff.compute(p, fx, fy);
    evaluations += 1;
    let (m1, c1) = project_force(fx, fy, constraint);
    let g1 = force_dot(fx, fy, d);
    let curvature = g0 - g1;
    if !(curvature > 0.0 && ev1.energy.is_finite() && m1.is_finite()) {
        return (None, evaluations);
    }
    let t = g0 / curvature;
    if reach.allowed.is_none() {
        // The first step is the linear response.
        let first = crate::model::sums::sticky_max(
            (0..n).map(|i| t * t * (d[2 * i] * d[2 * i] + d[2 * i + 1] * d[2 * i + 1])),
        );
        reach.allowed = Some(DISPLACEMENT_FACTOR * first.sqrt());
    }
    let (m2, ev2, c2) = if (t - 1.0).abs() <= 1e-3 {
        (m1, ev1, c1)
    } else {
        p.sx.copy_from_slice(&sx0);
        p.sy.copy_from_slice(&sy0);
        move_by(p, t, d);
        let ev = ff.compute(p, fx, fy);
        evaluations += 1;
        let (m, c) = project_force(fx, fy, constraint);
        (m, ev, c)
    };
    let reached = super::Residual {
        fmax2: m2,
        evaluation: ev2,
        force_along_pattern: c2,
    };
    (Some(reached), evaluations)
}

/// max_i |Δrᵢ|² of `p` from the reduced positions `origin`, in real coordinates: Δy = Δs_y,
/// Δx = Δs_x + γΔs_y.
fn displacement2(p: &Packing, origin: &(Vec<f64>, Vec<f64>)) -> f64 {
    displacement2_where(p, origin, |_| true)
}

/// [`displacement2`] over the particles i with `keep(i)`.
pub(crate) fn displacement2_where(
    p: &Packing,
    origin: &(Vec<f64>, Vec<f64>),
    keep: impl Fn(usize) -> bool,
) -> f64 {
    let n = p.n();
    let (start_x, start_y) = (&origin.0, &origin.1);
    let g = p.strain;
    crate::model::sums::sticky_max((0..n).filter(|&i| keep(i)).map(|i| {
        let dy = p.sy[i] - start_y[i];
        let dx = p.sx[i] - start_x[i] + g * dy;
        dx * dx + dy * dy
    }))
}
