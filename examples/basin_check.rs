//! Which minimum one AQRD step reaches, by each relaxation, and why they differ: the presets,
//! plain FIRE 2.0, FIRE with a Newton polish from max|F| < 1e-5, and projected steepest descent
//! (the gradient flow, explicit Euler at η = 1/(2λ_max)) from the same affinely driven state x_a;
//! where FIRE's max|F| first falls below 1e-5 (where a polish would start) and the energy it
//! carries there. For each relaxation that ends elsewhere than plain FIRE: the lowest Hessian
//! eigenvalues of its state x (dense, so N = 256: the small preset), the highest energy along
//! the straight segment from x to plain FIRE's minimum, and, for each of the four lowest modes
//! v, the energy at x ± s v where the harmonic energy ½λs² equals U(x_a) − U(x), as a fraction
//! of ½λs² (below 1: the landscape along v falls short of harmonic within the energy the step
//! put in).
//! docs/physics.md §12 ("The Newton polish", "What the guard does not see") and BENCHMARKS.md
//! cite its output for two steps of the equivalence study (ξ = 2, ũmax/L = 0.02, job seed 2026):
//!
//!     cargo run --release --example basin_check -- 1610 2
//!     cargo run --release --example basin_check -- 901 5
//!
//! Arguments: the step (default 901), the seed (default 5), ξ (default 2), ũmax/L (default 0.02).
use memsweep::drive::step::{Mode, StepRecord};
use memsweep::drive::{Driver, Schedule};
use memsweep::minimize::branch::state_hessian;
use memsweep::model::Packing;
use memsweep::simulate::{initial_state, task_pattern, Protocol, Task};
use memsweep::Config;

type Constraint<'a> = Option<(&'a [f64], &'a [f64])>;

/// The nonzero eigenpairs of the projected Hessian at `p` (the relaxation space), ascending.
fn modes(p: &Packing, d: &mut Driver, cons: Constraint) -> Vec<(f64, Vec<f64>)> {
    let (h, _, _) = state_hessian(p, &mut d.ff, cons);
    let m = 2 * p.n();
    let mut dense = nalgebra::DMatrix::<f64>::zeros(m, m);
    let (mut e, mut out) = (vec![0.0; m], vec![0.0; m]);
    for j in 0..m {
        e.fill(0.0);
        e[j] = 1.0;
        h.project(&mut e);
        h.apply(&e, &mut out);
        h.project(&mut out);
        for (i, &v) in out.iter().enumerate() {
            dense[(i, j)] = v;
        }
    }
    let eig = ((&dense + dense.transpose()) * 0.5).symmetric_eigen();
    let mut idx: Vec<usize> = (0..m)
        .filter(|&i| eig.eigenvalues[i].abs() > 1e-9)
        .collect();
    idx.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    idx.iter()
        .map(|&i| {
            (
                eig.eigenvalues[i],
                eig.eigenvectors.column(i).iter().copied().collect(),
            )
        })
        .collect()
}

/// `p` moved by `s` along the interleaved vector `v` (γ = 0: real = reduced coordinates).
fn moved(p: &Packing, v: &[f64], s: f64) -> Packing {
    let mut q = p.clone();
    for i in 0..q.n() {
        q.sx[i] += s * v[2 * i];
        q.sy[i] += s * v[2 * i + 1];
    }
    q
}

/// Projected steepest descent from `q` at step η until max|F| < 1e-11; its energy.
fn steepest_descent(d: &mut Driver, mut q: Packing, eta: f64, c: (&[f64], &[f64])) -> f64 {
    let n = q.n();
    let (mut fx, mut fy) = (vec![0.0; n], vec![0.0; n]);
    for _ in 0..5_000_000 {
        let ev = d.ff.compute(&q, &mut fx, &mut fy);
        let fc: f64 = (0..n).map(|i| fx[i] * c.0[i] + fy[i] * c.1[i]).sum();
        for i in 0..n {
            fx[i] -= fc * c.0[i];
            fy[i] -= fc * c.1[i];
        }
        if (0..n).all(|i| fx[i].hypot(fy[i]) < 1e-11) {
            return ev.energy;
        }
        for i in 0..n {
            q.sx[i] += eta * fx[i];
            q.sy[i] += eta * fy[i];
        }
    }
    f64::NAN
}

fn show(name: &str, r: &StepRecord) {
    println!(
        "{name:<28} U {:.13} σ̃ {:+.4e} {:?}, {} force evaluations",
        r.energy, r.stress, r.method, r.iterations
    );
}

fn main() {
    let arg = |k: usize, default: f64| {
        std::env::args()
            .nth(k)
            .map_or(default, |a| a.parse().expect("a number"))
    };
    let (target, seed) = (arg(1, 901.0) as usize, arg(2, 5.0) as u64);
    let (xi, amplitude) = (arg(3, 2.0), arg(4, 0.02));
    let c = Config::from_toml_str(include_str!("../configs/small.toml"), "small").unwrap();
    let task = Task {
        id: 0,
        protocol: Protocol::Aqrd,
        xi: Some(xi),
        amplitude,
        seed,
        job_seed: 2026,
    };
    let (p0, _) = initial_state(&c, task.job_seed, seed, None).unwrap();
    let mut ff = c.force_field();
    let pattern = task_pattern(&c, &task, &p0, &mut ff);
    let step = c.drive.displacement_step * p0.box_l;
    let k = (amplitude / c.drive.displacement_step).round() as usize;
    let schedule = Schedule::new(k, c.drive.cycles);
    let mode = Mode::Aqrd {
        pattern: pattern.clone(),
        step,
    };
    let along = (&pattern.cx[..], &pattern.cy[..]);
    let cons = Some(along);
    let mut d = Driver::from_config(&c, p0, mode);
    d.relax(None).unwrap();
    for s in 1..target {
        d.step_to(schedule.position(s), None).unwrap();
    }
    let position = schedule.position(target);
    let delta = (position - d.position()) as f64 * step;
    let xa = {
        let mut q = d.packing.clone();
        for i in 0..q.n() {
            q.sx[i] += delta * pattern.cx[i];
            q.sy[i] += delta * pattern.cy[i];
        }
        q
    };
    let ua = d.ff.evaluate(&xa).energy;
    println!("step {target} (position {position}), U(x_a) = {ua:.13}");

    let run = |d: &Driver, continuation: bool, polish: f64, ftol: Option<f64>| {
        let mut e = d.clone();
        e.options.continuation = continuation;
        e.fire.params.polish_below = polish;
        if let Some(f) = ftol {
            e.options.check_invariants = false;
            e.fire.params.ftol = f;
        }
        let r = e.step_to(position, None).unwrap();
        (e, r)
    };
    let (presets, rp) = run(&d, c.minimizer.continuation, c.minimizer.polish_below, None);
    let (mut plain, rf) = run(&d, false, 0.0, None);
    let (polished, rn) = run(&d, false, 1e-5, None);
    let (switch, rs) = run(&d, false, 0.0, Some(1e-5));
    show("presets", &rp);
    show("plain FIRE", &rf);
    show("FIRE + polish from 1e-5", &rn);
    let spectrum = modes(&plain.packing.clone(), &mut plain, cons);
    let lambda_max = spectrum.last().map_or(f64::NAN, |m| m.0);
    let sd = steepest_descent(&mut plain, xa.clone(), 0.5 / lambda_max, along);
    println!(
        "steepest descent (η = {:.3e}): U − U(plain FIRE) {:.3e}",
        0.5 / lambda_max,
        sd - rf.energy
    );
    let (vx, vy) = switch.fire.velocities();
    let kinetic = 0.5 * vx.iter().chain(vy).map(|v| v * v).sum::<f64>();
    println!(
        "FIRE at max|F| < 1e-5: after {} iterations, U − U(plain FIRE) = {:.3e}, kinetic {:.3e}",
        rs.iterations,
        rs.energy - rf.energy,
        kinetic
    );
    for (name, mut other, r) in [("presets", presets, rp), ("polished", polished, rn)] {
        if (r.stress - rf.stress).abs() > 1e-9 {
            println!(
                "-- the {name} minimum (U − U(FIRE at 1e-5) = {:.3e}):",
                r.energy - rs.energy
            );
            analyse(&mut other, &plain.packing, ua, cons);
        }
    }
}

/// The lowest eigenvalues of the state `d` reached, the highest energy along the straight
/// segment from it to `reference`, and the energy along its four lowest modes (module doc).
fn analyse(d: &mut Driver, reference: &Packing, ua: f64, cons: Constraint) {
    let x = d.packing.clone();
    let u0 = d.ff.evaluate(&x).energy;
    let spectrum = modes(&x, d, cons);
    let low: Vec<String> = spectrum[..4]
        .iter()
        .map(|m| format!("{:.4e}", m.0))
        .collect();
    println!("   lowest eigenvalues {}", low.join(", "));
    let towards: Vec<f64> = (0..2 * x.n())
        .map(|k| {
            let i = k / 2;
            if k % 2 == 0 {
                reference.sx[i] - x.sx[i]
            } else {
                reference.sy[i] - x.sy[i]
            }
        })
        .collect();
    let mut barrier = f64::MIN;
    for t in 0..=4000 {
        let q = moved(&x, &towards, t as f64 / 4000.0);
        barrier = barrier.max(d.ff.evaluate(&q).energy - u0);
    }
    let budget = ua - u0;
    println!(
        "   segment to plain FIRE's minimum: highest U − U(here) {barrier:.3e}; U(x_a) − U(here) \
         {budget:.3e}"
    );
    for (lambda, v) in &spectrum[..4] {
        let s = (2.0 * budget / lambda).sqrt();
        let mut ratio = |sign: f64| (d.ff.evaluate(&moved(&x, v, sign * s)).energy - u0) / budget;
        let (up, down) = (ratio(1.0), ratio(-1.0));
        println!(
            "   mode λ = {lambda:.4e}: at ±{s:.2e}, U − U(here) = {up:.3} / {down:.3} of ½λs²"
        );
    }
}
