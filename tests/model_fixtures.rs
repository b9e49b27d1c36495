//! The model against the independent reference (tests/data/forces_unminimized_N64.json):
//! energy, per-particle forces, contacts, virial, σ and p at γ = 0 and γ = 0.37; forces as
//! −∂U/∂r by finite differences; σ as (1/L²) ∂U/∂γ; Lees-Edwards invariance under γ → γ ± 1;
//! the Verlet list against brute force while particles move and the strain changes.

#![allow(clippy::needless_range_loop)]

mod common;
use common::*;
use memsweep::model::{ForceField, Packing, Potential};
use rand::{RngExt, SeedableRng};

/// Reference values are exact to ≈1e-15 (50-digit check in the fixture); our summation order
/// differs, so 1e-12 relative for scalars and 1e-12·max|F| for force components (FIXTURES.md §3).
const TOL: f64 = 1e-12;

fn field(skin: f64) -> ForceField {
    ForceField::new(Potential::Hertz, skin)
}

#[test]
fn energy_forces_stress_pressure_match_reference_at_both_strains() {
    let fix = load("forces_unminimized_N64.json");
    for st in fix["strains"].as_array().unwrap() {
        let gamma = f(&st["gamma"]);
        let p = packing(&fix, "positions_reduced", gamma);
        let mut ff = field(0.3);
        let mut fx = vec![0.0; p.n()];
        let mut fy = vec![0.0; p.n()];
        let ev = ff.compute(&p, &mut fx, &mut fy);
        let l = p.box_l;
        assert_rel(ev.energy, f(&st["energy"]), TOL, "energy");
        assert_eq!(
            ev.contacts as u64,
            st["n_contacts"].as_u64().unwrap(),
            "contacts at γ={gamma}"
        );
        assert_rel(
            ev.shear_stress(l),
            f(&st["shear_stress"]),
            TOL,
            "shear stress",
        );
        assert_rel(ev.pressure(l), f(&st["pressure"]), TOL, "pressure");
        let t = &st["virial_tensor"];
        assert_rel(ev.virial_xx / (l * l), f(&t[0][0]), TOL, "T_xx");
        assert_rel(ev.virial_xy / (l * l), f(&t[0][1]), TOL, "T_xy");
        assert_rel(ev.virial_yy / (l * l), f(&t[1][1]), TOL, "T_yy");
        let (rfx, rfy) = cols(&st["forces_real"]);
        let scale = f(&st["max_abs_force_component"]);
        for i in 0..p.n() {
            assert!(
                (fx[i] - rfx[i]).abs() <= TOL * scale,
                "F_x[{i}] at γ={gamma}: {} vs {}",
                fx[i],
                rfx[i]
            );
            assert!(
                (fy[i] - rfy[i]).abs() <= TOL * scale,
                "F_y[{i}] at γ={gamma}: {} vs {}",
                fy[i],
                rfy[i]
            );
        }
        // Contact set, pair by pair, including the separation vector (from i to j).
        let contacts = ff.contacts(&p);
        let rows = st["contacts"]["rows"].as_array().unwrap();
        assert_eq!(contacts.len(), rows.len());
        let mut ours: Vec<_> = contacts
            .iter()
            .map(|c| (c.i.min(c.j), c.i.max(c.j), c))
            .collect();
        ours.sort_by_key(|&(i, j, _)| (i, j));
        for ((i, j, c), row) in ours.iter().zip(rows) {
            assert_eq!(
                (*i as u64, *j as u64),
                (row[0].as_u64().unwrap(), row[1].as_u64().unwrap())
            );
            let sign = if c.i == *i { 1.0 } else { -1.0 };
            assert!(
                (sign * c.dx - f(&row[4])).abs() < 1e-12
                    && (sign * c.dy - f(&row[5])).abs() < 1e-12
            );
        }
        // Contacts per particle.
        let mut z = vec![0u64; p.n()];
        for c in &contacts {
            z[c.i] += 1;
            z[c.j] += 1;
        }
        let zref: Vec<u64> = st["contact_numbers"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap())
            .collect();
        assert_eq!(z, zref);
    }
}

/// Central differences of U with h = 1e-6: truncation O(h²·U''') ≈ 1e-12, round-off
/// ≈ 1e-16·U/h ≈ 1e-10·U; tolerance 1e-7 relative to max|F| covers both with margin.
#[test]
fn forces_are_minus_energy_gradient() {
    let fix = load("forces_unminimized_N64.json");
    for &gamma in &[0.0, 0.37] {
        let p = packing(&fix, "positions_reduced", gamma);
        let mut ff = field(0.3);
        let mut fx = vec![0.0; p.n()];
        let mut fy = vec![0.0; p.n()];
        ff.compute(&p, &mut fx, &mut fy);
        let fmax = fx.iter().chain(&fy).fold(0.0f64, |m, v| m.max(v.abs()));
        let h = 1e-6;
        for i in (0..p.n()).step_by(3) {
            for axis in 0..2 {
                let mut q = p.clone();
                let e = |q: &Packing, ff: &mut ForceField| ff.evaluate(q).energy;
                let (dx, dy) = if axis == 0 { (h, 0.0) } else { (0.0, h) };
                q.displace_real(i, dx, dy);
                let up = e(&q, &mut ff);
                q.displace_real(i, -2.0 * dx, -2.0 * dy);
                let down = e(&q, &mut ff);
                let fd = -(up - down) / (2.0 * h);
                let an = if axis == 0 { fx[i] } else { fy[i] };
                assert!(
                    (fd - an).abs() < 1e-7 * fmax,
                    "γ={gamma} i={i} axis={axis}: fd {fd} vs {an}"
                );
            }
        }
    }
}

/// σ = (1/L²) ∂U/∂γ at fixed reduced positions (§6), central difference h = 1e-6. The
/// reference itself agrees with this FD to 9e-9; σ at γ = 0.37 suffers cancellation (terms
/// of 1e-1 sum to 5e-4), hence 1e-6 relative.
#[test]
fn shear_stress_is_strain_derivative_of_energy() {
    let fix = load("forces_unminimized_N64.json");
    for &gamma in &[0.0, 0.37] {
        let mut p = packing(&fix, "positions_reduced", gamma);
        let mut ff = field(0.3);
        let l = p.box_l;
        let sigma = ff.evaluate(&p).shear_stress(l);
        let h = 1e-6;
        p.strain = gamma + h;
        let up = ff.evaluate(&p).energy;
        p.strain = gamma - h;
        let down = ff.evaluate(&p).energy;
        let fd = (up - down) / (2.0 * h * l * l);
        assert_rel(fd, sigma, 1e-6, "σ vs ∂U/∂γ");
    }
}

/// The same physical configuration expressed at γ and γ ± 1 (reduced x shifted by ∓y) has the
/// same energy, stress and forces: the Lees-Edwards image lattice is invariant under γ → γ ± 1.
#[test]
fn lees_edwards_invariance_under_unit_strain_shift() {
    let fix = load("forces_unminimized_N64.json");
    for &(gamma, shift) in &[(0.37, -1.0), (0.37, 1.0), (-0.2, 1.0), (0.0, 1.0)] {
        let p = packing(&fix, "positions_reduced", gamma);
        let mut q = p.clone();
        q.strain = gamma + shift;
        for i in 0..q.n() {
            q.sx[i] -= shift * q.sy[i];
        }
        let q = q.wrapped();
        let mut ff = field(0.3);
        let (mut fx, mut fy) = (vec![0.0; p.n()], vec![0.0; p.n()]);
        let a = ff.compute(&p, &mut fx, &mut fy);
        let mut ff2 = field(0.3);
        let (mut gx, mut gy) = (vec![0.0; p.n()], vec![0.0; p.n()]);
        let b = ff2.compute(&q, &mut gx, &mut gy);
        assert_eq!(a.contacts, b.contacts);
        assert_rel(b.energy, a.energy, 1e-12, "energy");
        assert!(
            (b.shear_stress(p.box_l) - a.shear_stress(p.box_l)).abs() < 1e-12 * a.pressure(p.box_l)
        );
        for i in 0..p.n() {
            assert!((fx[i] - gx[i]).abs() < 1e-12 && (fy[i] - gy[i]).abs() < 1e-12);
        }
    }
}

/// Brute force: all pairs and all images within reach, straight from the pair law.
fn brute_force_energy(p: &Packing) -> (f64, usize) {
    let l = p.box_l;
    let mut e = 0.0;
    let mut c = 0;
    for i in 0..p.n() {
        for j in i..p.n() {
            let sigma = p.radius[i] + p.radius[j];
            for ny in -3i32..=3 {
                for nx in -3i32..=3 {
                    if i == j && (ny < 0 || (ny == 0 && nx <= 0)) {
                        continue;
                    }
                    let dsx = p.sx[j] - p.sx[i] + nx as f64 * l;
                    let dsy = p.sy[j] - p.sy[i] + ny as f64 * l;
                    let dx = dsx + p.strain * dsy;
                    let r = (dx * dx + dsy * dsy).sqrt();
                    if r < sigma {
                        let eps = 1.0 - r / sigma;
                        e += eps.powf(2.5) / 2.5;
                        c += 1;
                    }
                }
            }
        }
    }
    (e, c)
}

/// The Verlet list stays exact while particles diffuse and the strain walks up to |γ| = 0.5 and
/// beyond: every evaluation equals an all-images brute-force sum (1e-12 relative: summation
/// order only), and the list is rebuilt a reasonable number of times (not every step).
#[test]
fn verlet_list_exact_under_motion_and_large_strain() {
    let n = 128;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let mut p = Packing::random(n, 0.9, &mut rng);
    let mut ff = field(0.2);
    let steps = 400;
    for step in 0..steps {
        for i in 0..n {
            p.displace_real(
                i,
                0.01 * (rng.random::<f64>() - 0.5),
                0.01 * (rng.random::<f64>() - 0.5),
            );
        }
        p.strain = 0.6 * (step as f64 / steps as f64 * 2.0 * std::f64::consts::PI).sin();
        let ev = ff.evaluate(&p);
        let (e, c) = brute_force_energy(&p);
        assert_eq!(ev.contacts, c, "step {step} γ={}", p.strain);
        assert_rel(ev.energy, e, 1e-12, "energy vs brute force");
    }
    let builds = ff.list.builds();
    assert!(builds > 5 && builds < steps as u64 / 2, "builds = {builds}");
}

/// Tiny boxes (fewer than 3 cells per side, pairs interacting through several images and with
/// their own images) are handled by the all-images path.
#[test]
fn tiny_box_counts_every_image() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    for &n in &[4usize, 6, 10] {
        let mut p = Packing::random(n, 0.95, &mut rng);
        p.strain = 0.3;
        let mut ff = field(0.25);
        let ev = ff.evaluate(&p);
        let (e, c) = brute_force_energy(&p);
        assert_eq!(ev.contacts, c, "N={n}");
        assert_rel(ev.energy, e, 1e-12, "tiny box energy");
    }
}

/// A coordinate that turns non-finite after the list was built (a diverging minimizer) is
/// reported, never hidden: the displacement bound must see it and force the rebuild that flags
/// the state (a NaN pair would otherwise give ε = 0 and a silently non-interacting particle).
#[test]
fn nan_after_the_list_was_built_is_reported() {
    let fix = load("forces_unminimized_N64.json");
    for (k, y) in [(3usize, false), (40, true)] {
        let mut p = packing(&fix, "positions_reduced", 0.0);
        let mut ff = field(0.3);
        let (mut fx, mut fy) = (vec![0.0; p.n()], vec![0.0; p.n()]);
        assert!(ff.compute(&p, &mut fx, &mut fy).energy.is_finite());
        if y {
            p.sy[k] = f64::NAN;
        } else {
            p.sx[k] = f64::NAN;
        }
        let ev = ff.compute(&p, &mut fx, &mut fy);
        assert!(
            ev.energy.is_nan(),
            "NaN in particle {k} hidden: U = {}",
            ev.energy
        );
        assert!(!ff.list.finite());
    }
}
