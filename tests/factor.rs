//! The sparse LDLᵀ preconditioner of the Newton polish (`minimize::factor`) against the
//! independent reference (tests/data/packing_N64.json, packing_N256.json, which has a rattler):
//! μ_AQS and μ_AQRD through factor-preconditioned CG, the factor as an (approximate) inverse,
//! the fill-reducing order, and a lagged factor at a strained state.

#![allow(clippy::needless_range_loop)]

mod common;
use common::*;
use memsweep::measure::moduli::{affine_terms, Hessian};
use memsweep::measure::structure::rattlers;
use memsweep::minimize::factor::{nested_dissection, HessianFactor};
use memsweep::model::sums::dot;
use memsweep::model::{ForceField, Potential};
use rand::{RngExt, SeedableRng};

/// A fixture packing with its contacts, Hessian (rattlers removed) and factor.
fn fixture_factor(
    name: &str,
) -> (
    serde_json::Value,
    memsweep::model::Packing,
    Vec<memsweep::model::Contact>,
    Hessian,
    HessianFactor,
) {
    let fix = load(name);
    let p = packing(&fix, "positions", 0.0);
    let mut ff = ForceField::new(Potential::Hertz, 0.3);
    let contacts = ff.contacts(&p);
    let rat = rattlers(p.n(), &contacts);
    let h = Hessian::new(Potential::Hertz, p.n(), &contacts, &rat);
    let factor = HessianFactor::new(&h, &p).expect("factor");
    (fix, p, contacts, h, factor)
}

/// μ_AQS = (U_γγ − Ξᵀ(PHP)⁺Ξ)/L² and μ_AQRD = (N/3)/(cᵀ(PHP)⁺c) with the CG preconditioned by
/// the factor of the same Hessian match the reference to 1e-8 (the tolerance of the
/// block-Jacobi route in moduli_fixtures.rs: CG to a relative residual of 1e-10 makes a
/// quadratic-form error ≲ 1e-12). The factor is the exact inverse up to its f32 entries and
/// the 1e-8 shift, so CG needs only a few iterations: ≤ 6 for ten decades (one decade or more
/// per iteration; block-Jacobi needs hundreds here).
#[test]
fn factor_preconditioned_cg_gives_the_reference_moduli() {
    for name in ["packing_N64.json", "packing_N256.json"] {
        let (fix, p, contacts, h, factor) = fixture_factor(name);
        let n = p.n();
        let pc = |r: &[f64], z: &mut [f64]| factor.apply(r, z);
        let (ugg, xi) = affine_terms(Potential::Hertz, n, &contacts);
        let (x, its, res) = h.solve_with(&xi, 1e-10, 1000, &pc);
        assert!(res <= 1e-10, "{name}: residual {res:e}");
        assert!(its <= 6, "{name}: {its} iterations with the exact factor");
        let (_, its_bj, _) = h.solve(&xi, 1e-10, 100_000);
        assert!(its_bj > 10 * its, "{name}: block-Jacobi {its_bj} vs {its}");
        let l2 = p.box_l * p.box_l;
        assert_rel((ugg - dot(&xi, &x)) / l2, f(&fix["mu_AQS"]), 1e-8, "μ_AQS");

        let pat = &fix["pattern"];
        let (cx, cy) = cols(&pat["c"]);
        let c: Vec<f64> = (0..n).flat_map(|i| [cx[i], cy[i]]).collect();
        let (x, its, res) = h.solve_with(&c, 1e-10, 1000, &pc);
        assert!(
            res <= 1e-10 && its <= 6,
            "{name}: μ_AQRD solve {its} its, {res:e}"
        );
        assert_rel(
            (n as f64 / 3.0) / dot(&c, &x),
            f(&pat["mu_AQRD"]),
            1e-8,
            "μ_AQRD",
        );
    }
}

/// P M⁻¹ H v = P v for translation-free non-rattler v: the factor inverts the Hessian it was
/// built from. Tolerance 1e-4 relative: L is stored in f32 (relative rounding 6e-8 per entry),
/// amplified by the condition number of H on the subspace (≲ 1e3 for these packings).
#[test]
fn factor_inverts_its_hessian() {
    for name in ["packing_N64.json", "packing_N256.json"] {
        let (_, p, _, h, factor) = fixture_factor(name);
        let n = p.n();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut v: Vec<f64> = (0..2 * n).map(|_| rng.random::<f64>() - 0.5).collect();
        h.project(&mut v);
        let mut hv = vec![0.0; 2 * n];
        h.apply(&v, &mut hv);
        h.project(&mut hv);
        let mut z = vec![0.0; 2 * n];
        factor.apply(&hv, &mut z);
        h.project(&mut z);
        let err: f64 = (0..2 * n)
            .map(|k| (z[k] - v[k]).powi(2))
            .sum::<f64>()
            .sqrt();
        let norm = dot(&v, &v).sqrt();
        assert!(
            err < 1e-4 * norm,
            "{name}: |PM⁻¹Hv − v| / |v| = {:e}",
            err / norm
        );
    }
}

/// The nested-dissection order is a permutation of the particles, and it is what makes the
/// factor sparse: against a random order it leaves less than half the fill at N = 256 (the
/// gap grows with N, as the separators grow as √N while a random order fills in densely).
#[test]
fn nested_dissection_is_a_fill_reducing_permutation() {
    let (_, p, contacts, h, _) = fixture_factor("packing_N256.json");
    let n = p.n();
    let mut adjacency = vec![Vec::new(); n];
    for c in &contacts {
        if c.i != c.j {
            adjacency[c.i].push(c.j);
            adjacency[c.j].push(c.i);
        }
    }
    let order = nested_dissection(&p.real_positions_wrapped(), &adjacency);
    let mut seen = vec![false; n];
    for &i in &order {
        assert!(!seen[i], "particle {i} twice");
        seen[i] = true;
    }
    assert_eq!(order.len(), n);
    let nd = HessianFactor::with_order(&h, &p, &order).unwrap();
    // A random order (Fisher–Yates, seeded).
    let mut random: Vec<usize> = (0..n).collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    for i in (1..n).rev() {
        random.swap(i, rng.random_range(0..=i));
    }
    let plain = HessianFactor::with_order(&h, &p, &random).unwrap();
    eprintln!(
        "nnz(L): nested dissection {}, random order {}",
        nd.nnz(),
        plain.nnz()
    );
    assert!(
        2 * nd.nnz() < plain.nnz(),
        "nnz(L): nested dissection {} vs random order {}",
        nd.nnz(),
        plain.nnz()
    );
}

/// A lagged factor still preconditions: the factor of the unstrained N = 256 packing, used for
/// the Hessian after an affine shear of Δγ = 1e-3 (ten AQS steps; contacts change), gives the
/// same solution as block-Jacobi CG (both to 1e-10: solutions agree to ≲ κ·1e-10 ≈ 1e-7) in far
/// fewer iterations.
#[test]
fn lagged_factor_preconditions_a_later_hessian() {
    let (fix, p0, _, _, factor) = fixture_factor("packing_N256.json");
    let n = p0.n();
    let mut ff = ForceField::new(Potential::Hertz, 0.3);
    let p1 = packing(&fix, "positions", 1e-3);
    let contacts = ff.contacts(&p1);
    let rat = rattlers(n, &contacts);
    let h = Hessian::new(Potential::Hertz, n, &contacts, &rat);
    let (_, xi) = affine_terms(Potential::Hertz, n, &contacts);
    let (x1, its1, r1) = h.solve_with(&xi, 1e-10, 1000, &|r, z| factor.apply(r, z));
    let (x2, its2, r2) = h.solve(&xi, 1e-10, 100_000);
    assert!(r1 <= 1e-10 && r2 <= 1e-10);
    assert!(
        3 * its1 < its2,
        "lagged factor {its1} vs block-Jacobi {its2} iterations"
    );
    let err: f64 = (0..2 * n)
        .map(|k| (x1[k] - x2[k]).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(
        err < 1e-6 * dot(&x2, &x2).sqrt(),
        "solutions differ by {err:e}"
    );
}
