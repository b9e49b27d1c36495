//! FIRE and the quasistatic steps against the reference minimized packings
//! (tests/data/packing_N64.json, packing_N256.json): perturb-and-recover, the AQS and AQRD
//! finite-difference blocks, and why the pattern's mean must be removed.

#![allow(clippy::needless_range_loop)]

mod common;
use common::*;
use memsweep::error::Termination;
use memsweep::minimize::polished::Polish;
use memsweep::minimize::stability::FactorCache;
use memsweep::minimize::{Fire, FireParams};
use memsweep::model::{ForceField, Packing, Potential};
use rand::{RngExt, SeedableRng};

fn fire(ftol: f64) -> Fire {
    Fire::new(plain_fire_params(ftol))
}

/// A small random perturbation (uniform in ±5e-4 per coordinate: far inside the basin, though it
/// may open or close a marginal contact on the way) is undone by FIRE to ftol = 1e-12: the energy
/// returns to 1e-10 relative (E − E₀ = O(|δF|²/k) ≈ 1e-24/1e-2, far below) and σ to 1e-8
/// relative (δσ ≈ |δr|·|F|/L² with |δr| ≲ ftol/λ_min ≈ 1e-12/1e-4).
#[test]
fn perturbed_packings_relax_back_to_reference_energy_and_stress() {
    for name in ["packing_N64.json", "packing_N256.json"] {
        let fix = load(name);
        let mut p = packing(&fix, "positions", 0.0);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        for i in 0..p.n() {
            p.displace_real(
                i,
                1e-3 * (rng.random::<f64>() - 0.5),
                1e-3 * (rng.random::<f64>() - 0.5),
            );
        }
        let mut ff = ForceField::new(Potential::Hertz, 0.25);
        let mut fr = fire(1e-12);
        let st = fr.minimize(&mut p, &mut ff, None, None);
        assert_eq!(st.termination, Termination::Converged, "{name}");
        assert!(st.max_force < 1e-12);
        assert_rel(st.evaluation.energy, f(&fix["energy"]), 1e-10, "energy");
        assert_rel(
            st.evaluation.shear_stress(p.box_l),
            f(&fix["shear_stress"]),
            1e-8,
            "σ",
        );
        assert_rel(
            st.evaluation.pressure(p.box_l),
            f(&fix["pressure"]),
            1e-10,
            "p",
        );
        assert_eq!(
            st.evaluation.contacts as u64,
            fix["n_contacts"].as_u64().unwrap()
        );
    }
}

/// σ after a ±1e-6 strain step and re-minimization (FIRE to 1e-12), and the central-difference
/// μ: the fixture's own FIRE-at-1e-12 route is 1.9e-5 / 7.6e-6 from the Hessian value, and its
/// README suggests 1e-4 relative for a Rust FD test.
#[test]
fn aqs_finite_difference_block() {
    for name in ["packing_N64.json", "packing_N256.json"] {
        let fix = load(name);
        let fd = &fix["fd_AQS"];
        let h = f(&fd["fire_ftol_1e-12"]["gamma_plus"]);
        let mut sig = [0.0; 2];
        for (k, sign) in [1.0, -1.0].iter().enumerate() {
            let mut p = packing(&fix, "positions", sign * h);
            let mut ff = ForceField::new(Potential::Hertz, 0.25);
            let st = fire(1e-12).minimize(&mut p, &mut ff, None, None);
            assert_eq!(st.termination, Termination::Converged);
            sig[k] = st.evaluation.shear_stress(p.box_l);
            let key = if k == 0 {
                "energy_at_gamma_plus"
            } else {
                "energy_at_gamma_minus"
            };
            assert_rel(
                st.evaluation.energy,
                f(&fd["newton"][key]),
                1e-9,
                "energy after the step",
            );
        }
        let newton = &fd["newton"];
        // Newton reaches 1e-15; FIRE at 1e-12 leaves σ errors of ≈ 1e-12/L² per ulp of force.
        assert!(
            (sig[0] - f(&newton["sigma_at_gamma_plus"])).abs() < 1e-10,
            "{name}: σ(+h)"
        );
        assert!(
            (sig[1] - f(&newton["sigma_at_gamma_minus"])).abs() < 1e-10,
            "{name}: σ(−h)"
        );
        let mu = (sig[0] - sig[1]) / (2.0 * h);
        assert_rel(mu, f(&fix["mu_AQS"]), 1e-4, "μ_AQS by FD");
    }
}

/// AQRD with Δũ = ±u along the stored c, projected FIRE to 1e-12: σ̃ and μ_AQRD by central
/// difference against the fixture (its FIRE route: 1.9e-6 / 5.3e-7 from the Hessian value).
#[test]
fn aqrd_finite_difference_block() {
    for name in ["packing_N64.json", "packing_N256.json"] {
        let fix = load(name);
        let fd = &fix["fd_AQRD"];
        let (cx, cy) = cols(&fix["pattern"]["c"]);
        let gt = f(&fd["projected_fire_ftol_1e-12"]["gamma_tilde_plus"]);
        let p0 = packing(&fix, "positions", 0.0);
        let n = p0.n() as f64;
        let u = gt * p0.box_l * (n / 3.0).sqrt();
        assert_rel(
            u,
            f(&fd["projected_fire_ftol_1e-12"]["displacement_amplitude_u_plus"]),
            1e-12,
            "u",
        );
        let mut sig = [0.0; 2];
        for (k, sign) in [1.0, -1.0].iter().enumerate() {
            let mut p = p0.clone();
            for i in 0..p.n() {
                p.sx[i] += sign * u * cx[i];
                p.sy[i] += sign * u * cy[i];
            }
            let mut ff = ForceField::new(Potential::Hertz, 0.25);
            let st = fire(1e-12).minimize(&mut p, &mut ff, Some((&cx, &cy)), None);
            assert_eq!(st.termination, Termination::Converged);
            sig[k] = -st.force_along_pattern * (n / 3.0).sqrt() / p.box_l;
            // The constraint ⟨c|r − r₀⟩ = ±u holds to rounding.
            let proj: f64 = (0..p.n())
                .map(|i| cx[i] * (p.sx[i] - p0.sx[i]) + cy[i] * (p.sy[i] - p0.sy[i]))
                .sum();
            assert!(
                (proj - sign * u).abs() < 1e-13,
                "constraint residual {}",
                proj - sign * u
            );
            let key = if k == 0 {
                "energy_at_plus"
            } else {
                "energy_at_minus"
            };
            assert_rel(
                st.evaluation.energy,
                f(&fd["newton_kkt"][key]),
                1e-9,
                "energy after the step",
            );
        }
        let kkt = &fd["newton_kkt"];
        let scale = f(&kkt["sigma_tilde_at_plus"]).abs();
        assert!(
            (sig[0] - f(&kkt["sigma_tilde_at_plus"])).abs() < 1e-5 * scale,
            "{name}: σ̃(+)"
        );
        assert!(
            (sig[1] - f(&kkt["sigma_tilde_at_minus"])).abs() < 1e-5 * scale,
            "{name}: σ̃(−)"
        );
        let mu = (sig[0] - sig[1]) / (2.0 * gt);
        assert_rel(mu, f(&fix["pattern"]["mu_AQRD"]), 1e-4, "μ_AQRD by FD");
    }
}

/// Why the pattern's mean is removed (§7): a pattern with a uniform component u₀ lets the
/// constrained minimization satisfy ⟨c|Δr⟩ = u by a rigid translation, at zero energy cost.
/// Driving along c' = (c + t)/|c + t| (t uniform) relaxes to the *unstrained* energy with the
/// whole packing translated; the mean-free c keeps the strain energy.
#[test]
fn pattern_with_uniform_component_relaxes_by_translation() {
    let fix = load("packing_N64.json");
    let p0 = packing(&fix, "positions", 0.0);
    let n = p0.n();
    let (cx, cy) = cols(&fix["pattern"]["c"]);
    let e0 = f(&fix["energy"]);
    // Uniform component of weight comparable to the pattern's: t = (0.1, 0) per particle.
    let mut bx: Vec<f64> = cx.iter().map(|v| v + 0.1).collect();
    let mut by = cy.clone();
    let norm = bx.iter().chain(&by).map(|v| v * v).sum::<f64>().sqrt();
    bx.iter_mut().for_each(|v| *v /= norm);
    by.iter_mut().for_each(|v| *v /= norm);
    let u = 0.02;
    let drive = |px: &[f64], py: &[f64]| {
        let mut p = p0.clone();
        for i in 0..n {
            p.sx[i] += u * px[i];
            p.sy[i] += u * py[i];
        }
        let mut ff = ForceField::new(Potential::Hertz, 0.25);
        let st = fire(1e-12).minimize(&mut p, &mut ff, Some((px, py)), None);
        assert_eq!(st.termination, Termination::Converged);
        (st.evaluation.energy, p)
    };
    let (e_biased, p_biased) = drive(&bx, &by);
    let (e_clean, _) = drive(&cx, &cy);
    // Mean-free pattern: the work ½ μ_AQRD-like stiffness × u² stays stored.
    assert!(
        e_clean - e0 > 1e-6,
        "mean-free pattern stores energy: ΔE = {}",
        e_clean - e0
    );
    // Biased pattern: back to the inherent-state energy (to the FIRE tolerance).
    assert!(
        (e_biased - e0).abs() < 1e-12,
        "biased pattern relaxes away: ΔE = {}",
        e_biased - e0
    );
    // ... by a rigid translation: every particle moved by the same vector.
    let mean_dx = (0..n).map(|i| p_biased.sx[i] - p0.sx[i]).sum::<f64>() / n as f64;
    let mean_dy = (0..n).map(|i| p_biased.sy[i] - p0.sy[i]).sum::<f64>() / n as f64;
    let mut dev = 0.0f64;
    for i in 0..n {
        dev = dev
            .max((p_biased.sx[i] - p0.sx[i] - mean_dx).abs())
            .max((p_biased.sy[i] - p0.sy[i] - mean_dy).abs());
    }
    assert!(
        dev < 1e-8,
        "relaxation is a rigid translation (max deviation {dev:e})"
    );
    assert!(
        mean_dx.abs() > 1e-3,
        "the packing translated: ⟨Δx⟩ = {mean_dx}"
    );
}

/// FIRE reports non-convergence as a typed termination, never a silent pass.
#[test]
fn fire_reports_max_iterations_and_non_finite() {
    let fix = load("forces_unminimized_N64.json");
    let mut p = packing(&fix, "positions_reduced", 0.0);
    let mut ff = ForceField::new(Potential::Hertz, 0.25);
    let mut fr = Fire::new(FireParams {
        max_iterations: 10,
        ..plain_fire_params(1e-12)
    });
    let st = fr.minimize(&mut p, &mut ff, None, None);
    assert_eq!(st.termination, Termination::MaxIterations);
    assert_eq!(st.iterations, 10);
    assert!(st.max_force > 1e-3);
    let mut q: Packing = packing(&fix, "positions_reduced", 0.0);
    q.sx[3] = f64::NAN;
    let st = fire(1e-12).minimize(
        &mut q,
        &mut ForceField::new(Potential::Hertz, 0.25),
        None,
        None,
    );
    assert_eq!(st.termination, Termination::NonFinite);
}

/// The fixture's minimum with every particle displaced uniformly in ±5e-4 per coordinate
/// (real frame; seeded), inside its basin.
fn perturbed(fix: &serde_json::Value, seed: u64) -> Packing {
    let mut start = packing(fix, "positions", 0.0);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    for i in 0..start.n() {
        start.displace_real(
            i,
            1e-3 * (rng.random::<f64>() - 0.5),
            1e-3 * (rng.random::<f64>() - 0.5),
        );
    }
    start
}

/// FIRE's two loops (`Fire::minimize`, and `Polish::minimize` with the Newton polish) run the same
/// iteration: with a polish that never starts (`below` = 0) the second gives the first's result
/// bit for bit — every position and the stats — unconstrained and along the fixture's pattern,
/// from a perturbed N = 64 packing to ftol = 1e-13. Exact equality: the same operations in the
/// same order.
#[test]
fn a_polish_that_never_starts_is_plain_fire_bit_for_bit() {
    let fix = load("packing_N64.json");
    let start = perturbed(&fix, 5);
    let (cx, cy) = cols(&fix["pattern"]["c"]);
    for c in [None, Some((&cx[..], &cy[..]))] {
        let mut plain = start.clone();
        let a = fire(1e-13).minimize(
            &mut plain,
            &mut ForceField::new(Potential::Hertz, 0.25),
            c,
            None,
        );
        let mut gated = start.clone();
        let b = Polish {
            below: 0.0,
            forcing: 0.0,
            cache: None,
        }
        .minimize(
            &mut fire(1e-13),
            &mut gated,
            &mut ForceField::new(Potential::Hertz, 0.25),
            c,
            None,
        );
        let case = if c.is_some() { "along c" } else { "free" };
        assert_eq!(a.termination, Termination::Converged, "{case}");
        assert!(a.iterations > 100, "{case}: a real minimization");
        assert_eq!(a, b, "{case}: stats");
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&plain.sx), bits(&gated.sx), "{case}: s_x");
        assert_eq!(bits(&plain.sy), bits(&gated.sy), "{case}: s_y");
    }
}

/// The Newton–CG polish (FIRE to 1e-8, then Newton; and the presets' variant: from 1e-5, inexact
/// Newton, CG preconditioned by a sparse factor) reaches the same minimum as plain FIRE: from
/// the same perturbed start both end below ftol = 1e-13 with the reference energy and stress,
/// and their positions agree to |Δr| ≲ ftol/λ_min (λ_min ≈ 1e-3 for these packings, FIXTURES.md
/// eigenvalues): 1e-9 with margin. Also constrained (AQRD, ⊥ c): the same ⟨F|c⟩, hence σ̃, within
/// 1e-7 relative (a stress sums ~N contact terms each off by ≈ ftol/|F_contact| ≈ 1e-11; seen 3e-9).
#[test]
fn newton_polish_reaches_the_same_minimum_as_fire() {
    for name in ["packing_N64.json", "packing_N256.json"] {
        let fix = load(name);
        let start = perturbed(&fix, 2);
        let (cx, cy) = cols(&fix["pattern"]["c"]);
        for constrained in [false, true] {
            let c = if constrained {
                Some((&cx[..], &cy[..]))
            } else {
                None
            };
            let run = |polish: f64, forcing: f64, factor: bool| {
                let mut p = start.clone();
                let mut cache = FactorCache::default();
                let st = Polish {
                    below: polish,
                    forcing,
                    cache: factor.then_some(&mut cache),
                }
                .minimize(
                    &mut fire(1e-13),
                    &mut p,
                    &mut ForceField::new(Potential::Hertz, 0.25),
                    c,
                    None,
                );
                assert_eq!(
                    st.termination,
                    Termination::Converged,
                    "{name} polish {polish}"
                );
                (p, st)
            };
            let (p1, s1) = run(0.0, 0.0, false);
            // The presets' polish (from 1e-5, inexact, lagged-factor CG) and the plain one.
            for (polish, forcing, factor) in [(1e-8, 0.0, false), (1e-5, 1e3, true)] {
                let (p2, s2) = run(polish, forcing, factor);
                assert!(s2.hessian_products > 0, "the polish ran");
                assert!(
                    s2.iterations < s1.iterations,
                    "fewer force evaluations: {} vs {}",
                    s2.iterations,
                    s1.iterations
                );
                assert!(s2.max_force < 1e-13);
                // The centre of mass does not move (Σ F = 0 under FIRE; the polish's steps,
                // rattlers' included, are made translation-free): to rounding, 1e-12.
                let (mut mx, mut my) = (0.0, 0.0);
                for i in 0..p2.n() {
                    let (x1, y1) = p2.real_position(i);
                    let (x0, y0) = start.real_position(i);
                    mx += (x1 - x0) / p2.n() as f64;
                    my += (y1 - y0) / p2.n() as f64;
                }
                assert!(
                    mx.abs() < 1e-12 && my.abs() < 1e-12,
                    "{name} polish {polish}: centre of mass moved by ({mx:e}, {my:e})"
                );
                let dmax = (0..p1.n())
                    .map(|i| ((p1.sx[i] - p2.sx[i]).powi(2) + (p1.sy[i] - p2.sy[i]).powi(2)).sqrt())
                    .fold(0.0, f64::max);
                assert!(
                    dmax < 1e-9,
                    "{name} constrained={constrained}: positions differ by {dmax:e}"
                );
                assert_rel(s2.evaluation.energy, s1.evaluation.energy, 1e-12, "energy");
                if constrained {
                    assert!(
                        (s2.force_along_pattern - s1.force_along_pattern).abs()
                            < 1e-7 * s1.force_along_pattern.abs().max(1e-12),
                        "F·c {} vs {}",
                        s1.force_along_pattern,
                        s2.force_along_pattern
                    );
                } else {
                    assert_rel(
                        s2.evaluation.shear_stress(p2.box_l),
                        f(&fix["shear_stress"]),
                        1e-8,
                        "σ",
                    );
                }
            }
        }
    }
}

/// The centre of mass in reduced coordinates is invariant under AQS driving (the affine strain
/// does not move s; FIRE conserves Σ Δr since Σ F = 0), so it must stay put through a stretch of
/// steps of the branch with the presets' polish (events: FIRE, then Newton from 1e-5 with
/// rattler steps, factor CG; continued steps: the corrector with its rattler steps). Before the polish's steps were made translation-free, the rattlers' steps shifted it
/// a little every step and a warm start carried the shift on: a uniform drift that showed as
/// MSD ≈ 1e-8 between cycles of a task in its limit cycle. Tolerance 1e-12: rounding of the
/// position updates over the run.
#[test]
fn driving_with_the_polish_keeps_the_centre_of_mass() {
    use memsweep::drive::relax::{Definition, PolishOptions, RelaxOptions, Relaxer};
    use memsweep::drive::step::Mode;
    use memsweep::drive::Driver;
    let fix = load("packing_N256.json");
    let p0 = packing(&fix, "positions", 0.0);
    let n = p0.n() as f64;
    let relaxer = Relaxer::new(
        *fire(1e-12).params(),
        RelaxOptions {
            definition: Definition::Branch,
            check_invariants: true,
            polish: PolishOptions {
                below: 1e-5,
                forcing: 1e3,
                factor: true,
            },
        },
    );
    let mut d = Driver::new(
        p0.clone(),
        ForceField::new(Potential::Hertz, 0.25),
        relaxer,
        Mode::Aqs {
            strain_step: 1e-3,
            strain_offset: 0.0,
        },
    );
    let com = |p: &Packing| (p.sx.iter().sum::<f64>() / n, p.sy.iter().sum::<f64>() / n);
    let (x0, y0) = com(&p0);
    let mut hp = 0;
    for s in 1..=40 {
        hp += d.step_to(s, None).expect("step").hessian_products;
    }
    assert!(hp > 0, "the polish ran");
    let (x1, y1) = com(&d.packing);
    assert!(
        (x1 - x0).abs() < 1e-12 && (y1 - y0).abs() < 1e-12,
        "centre of mass moved by ({:e}, {:e})",
        x1 - x0,
        y1 - y0
    );
}
