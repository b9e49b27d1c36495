//! Whether a state is a local minimum (docs/physics.md §12), and the factor of its Hessian that
//! the corrector, the polish and the certificate share.
//!
//! [`BranchFactor`] is the sparse LDLᵀ factor of the Hessian of one
//! configuration, M = H + δ d̄ I on the non-rattler dofs (`minimize::factor`; δ = 1e-8 lifts the
//! translations). By Sylvester's law of inertia its negative pivots count the eigenvalues of H
//! below −δ d̄ on the non-rattler, translation-free space. Without a constraint (AQS, and the
//! initial state) the state is a local minimum iff there are none. With an AQRD constraint
//! (relaxation only ⊥ u, u the pattern projected onto that space and normalized) the relevant
//! matrix is H restricted to u⊥; with s = uᵀM⁻¹u, the inertia of the bordered matrix
//! \[\[M, u\], \[uᵀ, 0\]\] gives (Haynsworth) n₋(M|u⊥) = n₋(M) − 1 + \[s > 0\], so the state is a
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

use super::factor::{self, HessianFactor, OrderCache};
use crate::model::hessian::Hessian;
use crate::model::structure::rattlers;
use crate::model::sums::dot;
use crate::model::{ForceField, Packing};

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
        Self::with_borders(h, p, rattler, &[], &mut OrderCache::default()).map(|(f, _)| f)
    }

    /// [`BranchFactor::new`] in the order `orders` keeps (`minimize::factor::OrderCache`), and
    /// the Gram matrix bᵢᵀ M⁻¹ bⱼ (row-major, f64) of `borders` (interleaved 2N vectors, zero on
    /// the dofs `h` holds fixed), from the same factorization.
    pub fn with_borders(
        h: Hessian,
        p: &Packing,
        rattler: &[bool],
        borders: &[&[f64]],
        orders: &mut OrderCache,
    ) -> Option<(BranchFactor, Vec<f64>)> {
        let m = borders.len();
        let (factor, constraint, gram) = match h.direction() {
            None => {
                let f = HessianFactor::with_kept_order(&h, p, borders, orders)?;
                let gram = f.border_gram().to_vec();
                (f, None, gram)
            }
            Some(u) => {
                let mut all = vec![u];
                all.extend_from_slice(borders);
                let factor = HessianFactor::with_kept_order(&h, p, &all, orders)?;
                let full = factor.border_gram();
                // The borders' own block: rows and columns 1.. of the Gram matrix.
                let gram = (0..m * m)
                    .map(|k| full[(1 + k / m) * (m + 1) + 1 + k % m])
                    .collect();
                let mut w = vec![0.0; u.len()];
                factor.apply(u, &mut w);
                h.project_base(&mut w);
                let c = Constraint {
                    s_solve: dot(u, &w),
                    s: factor.border_form()?,
                    w,
                };
                (factor, Some(c), gram)
            }
        };
        let f = BranchFactor {
            has_rattlers: rattler.iter().any(|&r| r),
            h,
            factor,
            constraint,
        };
        Some((f, gram))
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

    /// Negative pivots of the factored matrix M itself: its eigenvalues below −δ d̄ without the
    /// constraint (Sylvester).
    pub fn negative_pivots(&self) -> usize {
        self.factor.negative_pivots()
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

    /// The factor can serve the corrector and the polish: its state is a minimum on the
    /// factor's own space and its solves are consistent ([`BranchFactor::solves_are_consistent`]),
    /// so that its constrained inverse is positive definite there.
    pub fn can_precondition(&self) -> bool {
        self.is_minimum() && self.solves_are_consistent()
    }

    /// s = uᵀ M⁻¹ u of an AQRD factor: (the f64 factorization's, the f32 solve's).
    pub fn constraint_forms(&self) -> Option<(f64, f64)> {
        self.constraint.as_ref().map(|c| (c.s, c.s_solve))
    }

    /// Whether the factor holds particle i fixed (a rattler of its state).
    pub fn holds_fixed(&self, i: usize) -> bool {
        !self.h.is_active(i)
    }

    /// Whether the state has rattlers (their dofs are outside the factor).
    pub fn has_rattlers(&self) -> bool {
        self.has_rattlers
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
    /// The factor on the non-rattler space, for the continuation's corrector and the polish.
    pub factor: Option<BranchFactor>,
    /// Factorizations made (1).
    pub factorizations: u64,
}

/// The stability certificate of `p` (module doc, "Which states are minima"): the inertia of
/// U's Hessian over every particle, the translations and for AQRD the constraint removed, from
/// one factorization — that of the non-rattler Hessian with the rattlers held fixed, which the
/// corrector keeps — and, where a rattler has a contact, the Schur complement of its block.
///
/// Held fixed, a rattler with a contact misrepresents U's Hessian:
/// - it can carry load: in AQRD the constraint force holds one between two compressed, nearly
///   opposite contacts, whose transverse stiffness −f/r each makes the particle's sideways
///   motion unstable on its own (−1.2e-4 … −1.1e-5 in three states found), while the pattern's
///   weight on it (the pattern's rattlers are those of the initial state) pins that motion:
///   those states are minima on the constraint surface (lowest eigenvalue 4.9e-5 … 2.5e-4);
/// - it resists the translations of the rest, and a near-translation then took up that
///   negative stiffness (−4.8e-7) while the constraint direction, projected off the
///   translations, missed it: minima were called saddles; and its contact's stiffness (∝ ε^½,
///   not small where ε is) can mask a negative mode of its neighbours.
///
/// Over every particle, with the held-fixed block A (shifted: the factored M), the rattlers'
/// couplings B and their own block R (shifted alike), Haynsworth's inertia additivity gives
/// n₋([[A, B], [Bᵀ, R]]) = n₋(M) + n₋(R − BᵀM⁻¹B), and for AQRD, with the constraint u = (u_a,
/// u_r) over every particle (the pattern off the translations, normalized), the bordered matrix
/// [[A, B, u_a], [Bᵀ, R, u_r], [u_aᵀ, u_rᵀ, 0]] has n₋(M) + n₋(T) negative eigenvalues with T =
/// [[R − BᵀM⁻¹B, u_r − BᵀM⁻¹u_a], [·ᵀ, −u_aᵀM⁻¹u_a]], one more than the Hessian on u⊥. The Gram
/// matrix of [B | u_a] against M⁻¹ comes from the factorization in f64 (one forward solve per
/// column, `minimize::factor`); T has two rows per rattler with a contact and is decided by its
/// dense eigenvalues. This equals a factorization over every particle up to the shift's
/// normalization, at the cost of a few solves.
///
/// A rattler without contacts is an exact zero mode, decoupled from the rest, and stays out of
/// both. If it has weight in the AQRD pattern it keeps the constraint by itself, at no cost in
/// energy, while the other particles move freely: the constraint restricts nothing, and the
/// state is a minimum iff U's Hessian is positive definite without the constraint (no
/// Haynsworth correction). This is the limit δ → 0 of the factorization that frees that rattler
/// too, whose s = uᵀM⁻¹u gains the rattler's |u_r|²/(δ d̄).
///
/// None: the matrix that decides is numerically singular (a pivot or an eigenvalue of T below
/// 1e-13 of the mean diagonal entry).
pub fn stability(
    p: &Packing,
    ff: &mut ForceField,
    constraint: Option<(&[f64], &[f64])>,
) -> Option<Stability> {
    stability_with(p, ff, constraint, &mut OrderCache::default())
}

/// [`stability`] with the factorization's order kept in `orders` (`minimize::factor`).
pub fn stability_with(
    p: &Packing,
    ff: &mut ForceField,
    constraint: Option<(&[f64], &[f64])>,
    orders: &mut OrderCache,
) -> Option<Stability> {
    let n = p.n();
    let contacts = ff.contacts(p);
    let rattler = rattlers(n, &contacts);
    let h = hessian_on(ff.potential, n, &contacts, &rattler, constraint);
    let touched = TouchedRattlers::of(ff.potential, n, &contacts, &rattler);
    let free_in_pattern = constraint.is_some_and(|(cx, cy)| {
        (0..n).any(|i| rattler[i] && !touched.has(i) && (cx[i] != 0.0 || cy[i] != 0.0))
    });
    if touched.is_empty() {
        let (f, _) = BranchFactor::with_borders(h, p, &rattler, &[], orders)?;
        let (minimum, negative_modes) = if free_in_pattern {
            (f.negative_pivots() == 0, f.negative_pivots())
        } else {
            (f.is_minimum(), f.negative_modes())
        };
        return Some(Stability {
            minimum,
            negative_modes,
            factor: Some(f),
            factorizations: 1,
        });
    }
    let (shift, floor) = (factor::shift_of(&h), factor::pivot_floor_of(&h));
    let u = constraint
        .filter(|_| !free_in_pattern)
        .map(|(cx, cy)| full_constraint(cx, cy));
    let mut borders: Vec<&[f64]> = touched.columns.iter().map(|c| &c[..]).collect();
    let u_a = u.as_ref().map(|u| {
        let mut a = u.clone();
        for i in (0..n).filter(|&i| rattler[i]) {
            a[2 * i] = 0.0;
            a[2 * i + 1] = 0.0;
        }
        a
    });
    if let Some(a) = &u_a {
        borders.push(a);
    }
    let (f, gram) = BranchFactor::with_borders(h, p, &rattler, &borders, orders)?;
    let t = touched.schur(&gram, shift, u.as_deref());
    let eig = nalgebra::SymmetricEigen::new(t);
    if eig
        .eigenvalues
        .iter()
        .any(|l| l.is_nan() || l.abs() <= floor)
    {
        return None;
    }
    let negative = f.negative_pivots() + eig.eigenvalues.iter().filter(|&&l| l < 0.0).count();
    // With the constraint, the bordered matrix has one negative eigenvalue more than the
    // Hessian on u⊥ (and at least one).
    let negative_modes = if u.is_some() {
        negative.saturating_sub(1)
    } else {
        negative
    };
    Some(Stability {
        minimum: negative_modes == 0 && (u.is_none() || negative >= 1),
        negative_modes,
        factor: Some(f),
        factorizations: 1,
    })
}

/// The AQRD constraint over every particle: the pattern (c_x, c_y) interleaved, its mean (the
/// translations) removed, normalized.
fn full_constraint(cx: &[f64], cy: &[f64]) -> Vec<f64> {
    let n = cx.len();
    let (mx, my) = (
        cx.iter().sum::<f64>() / n as f64,
        cy.iter().sum::<f64>() / n as f64,
    );
    let mut u: Vec<f64> = (0..n).flat_map(|i| [cx[i] - mx, cy[i] - my]).collect();
    let norm = dot(&u, &u).sqrt();
    if norm > 0.0 {
        u.iter_mut().for_each(|v| *v /= norm);
    }
    u
}

/// The rattlers with a contact, as U's Hessian over every particle sees them: their own block R
/// (two rows each: the sum of their contacts' pair blocks, minus those with each other) and the
/// columns of their couplings B to the non-rattlers (−K of each such contact), interleaved 2N
/// vectors in the order of R's rows (`stability`).
struct TouchedRattlers {
    /// The particles, in R's order; `slot[i]` is i's place there (None: not a touched rattler).
    particles: Vec<usize>,
    slot: Vec<Option<usize>>,
    /// R, 2k × 2k, row-major (unshifted).
    r: Vec<f64>,
    /// B's 2k columns.
    columns: Vec<Vec<f64>>,
}

impl TouchedRattlers {
    fn of(
        potential: crate::model::Potential,
        n: usize,
        contacts: &[crate::model::Contact],
        rattler: &[bool],
    ) -> TouchedRattlers {
        let mut slot = vec![None; n];
        let mut particles = Vec::new();
        for c in contacts.iter().filter(|c| c.i != c.j) {
            for i in [c.i, c.j] {
                if rattler[i] && slot[i].is_none() {
                    slot[i] = Some(particles.len());
                    particles.push(i);
                }
            }
        }
        let m = 2 * particles.len();
        let mut r = vec![0.0; m * m];
        let mut columns = vec![vec![0.0; 2 * n]; m];
        for c in contacts.iter().filter(|c| c.i != c.j) {
            let (a, b, d) = crate::model::hessian::pair_block(potential, c);
            let k = [[a, b], [b, d]];
            for (x, y) in [(c.i, c.j), (c.j, c.i)] {
                let Some(sx) = slot[x] else { continue };
                for (al, be) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                    r[(2 * sx + al) * m + 2 * sx + be] += k[al][be];
                    match slot[y] {
                        Some(sy) => r[(2 * sx + al) * m + 2 * sy + be] -= k[al][be],
                        None => columns[2 * sx + be][2 * y + al] -= k[al][be],
                    }
                }
            }
        }
        TouchedRattlers {
            particles,
            slot,
            r,
            columns,
        }
    }

    fn is_empty(&self) -> bool {
        self.particles.is_empty()
    }

    fn has(&self, i: usize) -> bool {
        self.slot[i].is_some()
    }

    /// T = R + shift·I − BᵀM⁻¹B, bordered with u (its rattler rows u_r and the last entries of
    /// the Gram matrix, those of u_a) where given (see `stability`). `gram`: that of [B | u_a].
    fn schur(&self, gram: &[f64], shift: f64, u: Option<&[f64]>) -> nalgebra::DMatrix<f64> {
        let m = self.columns.len();
        let g = m + usize::from(u.is_some());
        let mut t = nalgebra::DMatrix::<f64>::zeros(g, g);
        for a in 0..m {
            for b in 0..m {
                t[(a, b)] = self.r[a * m + b] - gram[a * g + b];
            }
            t[(a, a)] += shift;
        }
        if let Some(u) = u {
            for a in 0..m {
                let (i, al) = (self.particles[a / 2], a % 2);
                let v = u[2 * i + al] - gram[a * g + m];
                t[(a, m)] = v;
                t[(m, a)] = v;
            }
            t[(m, m)] = -gram[m * g + m];
        }
        t
    }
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

/// The factor of `polish_factor` and of the branch continuation, carried from one minimization
/// to the next. Only factors of minima are kept ([`BranchFactor::is_minimum`]): their
/// constrained inverse is positive definite, as a CG preconditioner and a descent corrector
/// need.
#[derive(Debug, Clone, Default)]
pub struct FactorCache {
    pub(crate) factor: Option<BranchFactor>,
    /// The factor has become a poor approximation: refactor at the next chance.
    pub(crate) stale: bool,
    /// Factorizations made.
    pub factorizations: u64,
    /// The fill-reducing order the factorizations keep (`minimize::factor::OrderCache`).
    pub(crate) orders: super::factor::OrderCache,
}

impl FactorCache {
    /// The kept factor (of a verified minimum), if any.
    pub fn factor(&self) -> Option<&BranchFactor> {
        self.factor.as_ref()
    }

    /// Keeps `f` if it is a factor of a minimum whose solves agree with its factorization
    /// ([`BranchFactor::solves_are_consistent`]), else leaves the cache as it was; returns
    /// whether it was kept.
    pub fn offer(&mut self, f: BranchFactor) -> bool {
        if f.can_precondition() {
            self.factor = Some(f);
            self.stale = false;
            true
        } else {
            false
        }
    }
}
