//! The weak-contact test of "The end of a branch" (docs/physics.md §12): whether the stability of
//! a continued minimum rests on contacts that the step itself made or nearly broke.
//!
//! A contact of the minimum x is **weak** when its overlap is below twice what the step changed
//! it by, ε(x) < 2|ε(x) − ε(x_a)| ([`WEAK_RATIO`]): a contact that the relaxation from x_a
//! closed, or one that it opened a good part of the way. FIRE from x_a takes another path than
//! the continuation: its inertia can carry it past x towards the mirror point 2x − x_a, and its
//! path leaves the straight segment by the order of the step, so it need not close (or keep)
//! such a contact. The factor 2 covers a path that changes an overlap by up to twice what the
//! straight relaxation did; with a factor 1 the test missed a contact at 1.44 that FIRE opened
//! (N = 8192, AQRD ξ = 3.5, ũmax/L = 0.02, seed 0, step 485; BENCHMARKS.md, "N = 8192").
//!
//! If x is a minimum without its weak contacts too, whether they are there does not decide
//! where the relaxation ends. If it is not, the basin of x is only as wide as
//! those contacts' overlaps (10⁻⁵–10⁻⁴ of a diameter, against relaxations of 10⁻² per step at
//! N = 8192), and FIRE can end in another minimum although every mode of x is stiff and the
//! budget probe (`drive::modes`) passes: at a contact change the energy is not analytic (Hertz:
//! V‴ ∝ ε^{−1/2}), so the probe's cubic model says nothing beyond it.
//!
//! **The test.** H′ is the Hessian of x without its weak contacts, on the relaxation space
//! without the rattlers that this leaves (fewer than three contacts), ⊥ c for AQRD. Its lowest
//! Ritz value on the span of the tracked modes V of x and of the responses C eₖ of the weak
//! contacts' relative displacements (normal and transverse; C the kept factor's inverse, ≈ H⁻¹)
//! bounds its lowest eigenvalue from above (Courant–Fischer), so a negative Ritz value proves
//! H′ indefinite: the test fails and the driver cross-checks the step by plain FIRE. The
//! subspace is the one that holds H′'s lowest mode: H′ = H − Σₖ Pₖ differs from H by the weak
//! contacts' pair blocks, so an eigenvector u of H′ with eigenvalue μ ≈ 0 solves
//! H u = Σₖ Pₖ u + μu and lies in span(H⁻¹eₖ) up to O(μ); the tracked modes add the softest
//! directions of H. Its cost is two solves and two Hessian products per weak contact, and one
//! product per tracked mode.

use super::modes::{push_orthonormal, ritz, SoftModes};
use crate::minimize::branch::BranchFactor;
use crate::model::hessian::Hessian;
use crate::model::structure::rattlers;
use crate::model::{min_image, Contact, Packing, Potential};

/// A contact is weak when ε(x) < WEAK_RATIO·|ε(x) − ε(x_a)| (module doc: FIRE's path can
/// change an overlap by up to about twice what the straight relaxation did).
pub const WEAK_RATIO: f64 = 2.0;

/// What the weak-contact test found at a continued minimum.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WeakContacts {
    /// Weak contacts of the minimum.
    pub weak: usize,
    /// The lowest Ritz value of H′ on the test's subspace (module doc), an upper bound of its
    /// lowest eigenvalue on the relaxation space; NaN if there was no subspace.
    pub lowest: f64,
    /// The largest diagonal entry of H′ (the scale of [`WeakContacts::fails`]).
    pub scale: f64,
    /// Hessian products and factor solves made.
    pub products: u64,
    /// Whether the exact inertia of H′ (an LDLᵀ factorization, Sylvester's law; module doc)
    /// shows it indefinite or singular; None where the Ritz value already proved it indefinite
    /// and no factorization was made.
    pub exact_indefinite: Option<bool>,
}

impl WeakContacts {
    /// The test fails: without its weak contacts the minimum is not one (module doc). The
    /// threshold, 1e-12 of the largest diagonal entry of H′, is above the rounding of the Ritz
    /// values (~1e-15 of it) and below any curvature the probe resolves.
    pub fn fails(&self) -> bool {
        self.ritz_fails() || self.exact_indefinite == Some(true)
    }

    /// The Ritz value alone proves H′ indefinite.
    pub fn ritz_fails(&self) -> bool {
        self.lowest < -1e-12 * self.scale
    }
}

/// The overlap ε = 1 − r/σ of the pair of contact `c` at the reduced positions `s` (same box and
/// strain as `p`).
pub fn overlap_at(p: &Packing, s: (&[f64], &[f64]), c: &Contact) -> f64 {
    let (dsx, dsy) = min_image(s.0[c.j] - s.0[c.i], s.1[c.j] - s.1[c.i], p.box_l, p.strain);
    1.0 - (dsx + p.strain * dsy).hypot(dsy) / c.sigma
}

/// The weak contacts of the minimum `p` (contacts `contacts`) reached from the affinely driven
/// reduced positions `affine` (same box and strain): a mask over `contacts`.
pub fn weak_contacts(p: &Packing, contacts: &[Contact], affine: (&[f64], &[f64])) -> Vec<bool> {
    contacts
        .iter()
        .map(|c| {
            let e = c.eps();
            c.i != c.j && e < WEAK_RATIO * (e - overlap_at(p, affine, c)).abs()
        })
        .collect()
}

/// The weak-contact test (module doc) of the minimum `p` with its contacts `contacts`, reached
/// from the affinely driven reduced positions `affine` (same box and strain), with the tracked
/// modes `modes` of `p` and the kept factor `bf`. `constraint` is the AQRD pattern (c_x, c_y).
/// None where the minimum has no weak contact.
pub fn weak_contact_test(
    potential: Potential,
    p: &Packing,
    contacts: &[Contact],
    affine: (&[f64], &[f64]),
    constraint: Option<(&[f64], &[f64])>,
    modes: &SoftModes,
    bf: &BranchFactor,
) -> Option<WeakContacts> {
    let weak = weak_contacts(p, contacts, affine);
    if !weak.contains(&true) {
        return None;
    }
    Some(without_contacts(
        potential, p, contacts, &weak, constraint, modes, bf,
    ))
}

/// H′ = the Hessian of `p` without the contacts that `leave_out` marks, and the lowest Ritz
/// value of H′ on the test's subspace (module doc).
pub fn without_contacts(
    potential: Potential,
    p: &Packing,
    contacts: &[Contact],
    leave_out: &[bool],
    constraint: Option<(&[f64], &[f64])>,
    modes: &SoftModes,
    bf: &BranchFactor,
) -> WeakContacts {
    let n = p.n();
    let kept: Vec<Contact> = contacts
        .iter()
        .zip(leave_out)
        .filter(|(_, &w)| !w)
        .map(|(c, _)| *c)
        .collect();
    let rattler = rattlers(n, &kept);
    let h = hessian_without_rattlers(potential, n, &kept, &rattler, constraint);
    let mut basis: Vec<Vec<f64>> = Vec::new();
    for v in modes.vectors() {
        let mut v = v.clone();
        h.project(&mut v);
        push_orthonormal(&mut basis, v);
    }
    // The response C e of each left-out contact's normal and transverse relative displacement.
    let mut products = 0;
    for (c, _) in contacts.iter().zip(leave_out).filter(|(_, &w)| w) {
        let (nx, ny) = (c.dx / c.r, c.dy / c.r);
        for along in [(nx, ny), (-ny, nx)] {
            let e = relative_displacement(n, c, along);
            let mut z = vec![0.0; 2 * n];
            bf.apply(&e, &mut z);
            products += 1;
            h.project(&mut z);
            push_orthonormal(&mut basis, z);
        }
    }
    products += basis.len() as u64;
    let lowest = ritz(&h, &basis, Vec::new(), 1).map_or(f64::NAN, |(values, _)| values[0]);
    let scale = h.max_diagonal();
    let mut out = WeakContacts {
        weak: leave_out.iter().filter(|&&w| w).count(),
        lowest,
        scale,
        products,
        exact_indefinite: None,
    };
    if !out.ritz_fails() {
        // The Ritz value bounds λ_min(H′) from above only: where it is positive, the inertia
        // of a factorization decides. A singular H′ (a pivot below 1e-13 of the mean) counts
        // as failing: without its weak contacts x has a zero mode. Where leaving the weak
        // contacts out makes a new rattler, its remaining contacts stay as springs on its
        // neighbours and the factor's inertia includes the translations, which those springs'
        // tension terms can make negative: the check is then conservative (it can fail where
        // H′ is positive definite on the relaxation space), which costs one plain-FIRE
        // cross-check and cannot change a result that FIRE would not change.
        let exact = BranchFactor::new(h, p, &rattler).is_none_or(|f| !f.is_minimum());
        out.exact_indefinite = Some(exact);
    }
    out
}

/// The interleaved 2N vector that moves the two particles of contact `c` apart along the
/// unit vector `along` (−`along` on i, +`along` on j; a self-image contact gives zero). With
/// `along` the normal from i to j, unit amplitude separates them by 2 and lowers ε by 2/σ.
pub fn relative_displacement(n: usize, c: &Contact, along: (f64, f64)) -> Vec<f64> {
    let mut e = vec![0.0; 2 * n];
    e[2 * c.i] = -along.0;
    e[2 * c.i + 1] = -along.1;
    e[2 * c.j] += along.0;
    e[2 * c.j + 1] += along.1;
    e
}

/// The Hessian of the contacts `kept` on its relaxation space: without the rattlers of `kept`,
/// translation-free, ⊥ c for AQRD.
pub fn reduced_hessian(
    potential: Potential,
    n: usize,
    kept: &[Contact],
    constraint: Option<(&[f64], &[f64])>,
) -> Hessian {
    hessian_without_rattlers(potential, n, kept, &rattlers(n, kept), constraint)
}

/// [`reduced_hessian`] with the rattlers of `kept` given.
fn hessian_without_rattlers(
    potential: Potential,
    n: usize,
    kept: &[Contact],
    rattler: &[bool],
    constraint: Option<(&[f64], &[f64])>,
) -> Hessian {
    let h = Hessian::new(potential, n, kept, rattler);
    match constraint {
        Some((cx, cy)) => h.with_direction(cx, cy),
        None => h,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::ForceField;

    /// The test config at N = 64.
    fn tiny() -> crate::config::Config {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/configs/tiny.toml");
        let (mut c, _) = crate::config::Config::load(std::path::Path::new(path)).unwrap();
        c.system.n = 64;
        c
    }

    /// The inherent state of the test config at N = 64 (seed 1), its force field and contacts.
    fn minimum() -> (Packing, ForceField, Vec<Contact>) {
        let c = tiny();
        let (p, _) = crate::simulate::initial_state(&c, 0, 1, None).unwrap();
        let mut ff = c.force_field();
        let contacts = ff.contacts(&p);
        (p, ff, contacts)
    }

    /// For every single contact left out: the test's lowest Ritz value, the dense lowest
    /// eigenvalue μ of H′ on its relaxation space (⊥ c for AQRD), and H′'s scale.
    fn single_removals(
        constraint: Option<(&[f64], &[f64])>,
    ) -> Vec<(f64, f64, WeakContacts, bool)> {
        let (p, mut ff, _) = minimum();
        let bf = BranchFactor::at(&p, &mut ff, constraint).expect("a factor");
        let (h, _, _) = crate::minimize::branch::state_hessian(&p, &mut ff, constraint);
        let mut modes = SoftModes::new(p.n());
        for _ in 0..30 {
            modes.update(&h, &bf);
        }
        removals_with(constraint, &modes, &bf)
    }

    /// The same with the given tracked modes and kept factor.
    fn removals_with(
        constraint: Option<(&[f64], &[f64])>,
        modes: &SoftModes,
        bf: &BranchFactor,
    ) -> Vec<(f64, f64, WeakContacts, bool)> {
        let (p, ff, contacts) = minimum();
        let count = |r: Vec<bool>| r.iter().filter(|&&x| x).count();
        let before = count(rattlers(p.n(), &contacts));
        (0..contacts.len())
            .map(|k| {
                let mut mask = vec![false; contacts.len()];
                mask[k] = true;
                let w = without_contacts(ff.potential, &p, &contacts, &mask, constraint, modes, bf);
                let kept: Vec<Contact> = contacts
                    .iter()
                    .enumerate()
                    .filter(|&(j, _)| j != k)
                    .map(|(_, c)| *c)
                    .collect();
                let hk = reduced_hessian(ff.potential, p.n(), &kept, constraint);
                let new_rattlers = count(rattlers(p.n(), &kept)) > before;
                (w.lowest, dense_lowest(&hk, 2 * p.n()), w, new_rattlers)
            })
            .collect()
    }

    /// The lowest eigenvalue of H on its relaxation space (dense, by nalgebra): the projected
    /// matrix P H P has zeros on the complement, so the lowest of the others is taken by
    /// deflating the complement with a shift above the spectrum.
    fn dense_lowest(h: &Hessian, m: usize) -> f64 {
        let mut a = nalgebra::DMatrix::<f64>::zeros(m, m);
        let (mut e, mut out) = (vec![0.0; m], vec![0.0; m]);
        let shift = 10.0 * h.max_diagonal() * 8.0;
        for j in 0..m {
            e.fill(0.0);
            e[j] = 1.0;
            let mut pe = e.clone();
            h.project(&mut pe);
            h.apply(&pe, &mut out);
            h.project(&mut out);
            // + shift (I − P) e: the complement of the relaxation space above the spectrum.
            for i in 0..m {
                a[(i, j)] = out[i] + shift * (e[i] - pe[i]);
            }
        }
        let sym = (&a + a.transpose()) * 0.5;
        sym.symmetric_eigenvalues()
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min)
    }

    /// The definition of a weak contact: ε(x) < t|ε(x) − ε(x_a)| with t = [`WEAK_RATIO`]. Moving
    /// one particle of a contact along the contact normal, away from its partner, by
    /// s = λσε changes that contact's overlap by λε (to first order; the second order is
    /// ~(εσ)²/σ ≈ 1e-5 of it here): weak for λ = 1.2/t (ε < 1.2ε), not weak for λ = 0.8/t.
    #[test]
    fn a_contact_is_weak_when_the_step_changed_it_by_more_than_a_part_of_its_overlap() {
        let (p, _, contacts) = minimum();
        let k = (0..contacts.len())
            .find(|&k| contacts[k].i != contacts[k].j)
            .unwrap();
        let c = &contacts[k];
        assert_eq!(
            weak_contacts(&p, &contacts, (&p.sx, &p.sy)),
            vec![false; contacts.len()]
        );
        for (lambda, weak) in [(1.2 / WEAK_RATIO, true), (0.8 / WEAK_RATIO, false)] {
            let s = lambda * c.sigma * c.eps();
            let (mut ax, mut ay) = (p.sx.clone(), p.sy.clone());
            // c.dx, c.dy point from i to j (real units; γ = 0 here).
            assert_eq!(p.strain, 0.0);
            ax[c.j] += s * c.dx / c.r;
            ay[c.j] += s * c.dy / c.r;
            let mask = weak_contacts(&p, &contacts, (&ax, &ay));
            assert_eq!(mask[k], weak, "λ = {lambda}");
        }
    }

    /// Courant–Fischer: the test's Ritz value is an upper bound of the lowest eigenvalue of H′
    /// (the Hessian without the left-out contacts), for every single contact left out; and
    /// with the exact factor of the state the subspace holds H′'s lowest mode up to O(μ), so
    /// where H′ is indefinite (dense μ < 0) the Ritz value is negative too, and within 10 % of
    /// μ. At N = 64, 27 of the 162 contacts leave H′ indefinite.
    #[test]
    fn the_ritz_value_bounds_and_finds_the_lowest_eigenvalue_without_a_contact() {
        let results = single_removals(None);
        let indefinite = check_bound(&results);
        for (k, &(ritz, mu, w, _)) in results.iter().enumerate() {
            if mu < -1e-8 * w.scale {
                // O(μ) with μ/λ of the next modes ~ 0.1 here; measured: at most 3.4 %.
                assert!(
                    (ritz - mu).abs() <= 0.1 * mu.abs(),
                    "contact {k}: dense {mu}, Ritz {ritz}"
                );
            }
        }
        let checked = results.len();
        assert!(
            checked > 100 && indefinite > 10,
            "{checked} contacts, {indefinite} indefinite"
        );
    }

    /// The bound of every single removal (Ritz ≥ dense μ, to rounding: 1e-10 of H′'s scale),
    /// that every removal leaving H′ indefinite (μ below −1e-8 of the scale) fails the test,
    /// and that the exact inertia, where it was computed, has the sign of the dense μ (outside
    /// ±1e-6 of the scale: the factorization's shift resolves 1e-8 of the mean stiffness)
    /// where the removal makes no new rattler (with one the check is conservative: module
    /// code). Returns how many removals left H′ indefinite.
    fn check_bound(results: &[(f64, f64, WeakContacts, bool)]) -> usize {
        let mut indefinite = 0;
        for (k, &(ritz, mu, w, new_rattlers)) in results.iter().enumerate() {
            assert!(
                ritz >= mu - 1e-10 * w.scale,
                "contact {k}: Ritz {ritz} below the dense {mu}"
            );
            if mu < -1e-8 * w.scale {
                indefinite += 1;
                assert!(w.fails(), "contact {k}: dense {mu}, Ritz {ritz}");
            }
            if let (Some(exact), false) = (w.exact_indefinite, new_rattlers) {
                if mu.abs() > 1e-6 * w.scale {
                    assert_eq!(exact, mu < 0.0, "contact {k}: dense {mu}, exact {exact}");
                }
            }
        }
        indefinite
    }

    /// With a poor subspace the Ritz value can miss an indefinite H′ (it is only an upper
    /// bound), and the exact inertia then decides: the kept factor here is that of another
    /// packing (seed 2) and the tracked modes are not converged, as far from the state as a
    /// lagged factor can be. Every single removal that leaves H′ indefinite still fails the
    /// test, and the Ritz value alone misses some of them.
    #[test]
    fn the_exact_inertia_decides_where_the_ritz_value_misses() {
        let c = tiny();
        let (p, _, _) = minimum();
        let (other, _) = crate::simulate::initial_state(&c, 0, 2, None).unwrap();
        let bf = BranchFactor::at(&other, &mut c.force_field(), None).expect("a factor");
        let modes = SoftModes::new(p.n());
        let (mut indefinite, mut missed) = (0, 0);
        for (k, &(_, mu, w, _)) in removals_with(None, &modes, &bf).iter().enumerate() {
            if mu < -1e-8 * w.scale {
                indefinite += 1;
                assert!(w.fails(), "contact {k}: dense {mu}, Ritz {}", w.lowest);
                missed += usize::from(!w.ritz_fails());
            }
        }
        assert!(
            indefinite > 10 && missed > 0,
            "{indefinite} indefinite, {missed} missed by Ritz"
        );
    }

    /// The same with an AQRD constraint (the pattern of ξ = 2 on that state): H′ and the
    /// subspace on the tangent space ⊥ c, the Ritz value an upper bound of the dense lowest
    /// eigenvalue there, and every removal that leaves H′ indefinite on it found.
    #[test]
    fn the_bound_holds_on_the_constraint_surface() {
        let c = tiny();
        let (p, mut ff, _) = minimum();
        let task = crate::simulate::Task {
            id: 0,
            protocol: crate::simulate::Protocol::Aqrd,
            xi: Some(2.0),
            amplitude: 0.01,
            seed: 1,
            job_seed: 0,
        };
        let pattern = crate::simulate::task_pattern(&c, &task, &p, &mut ff);
        let results = single_removals(Some((&pattern.cx, &pattern.cy)));
        let indefinite = check_bound(&results);
        assert!(indefinite > 10, "{indefinite} indefinite");
    }
}
