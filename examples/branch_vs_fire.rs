//! Which minimum one AQS step reaches, by each relaxation: the presets' branch continuation,
//! plain FIRE 2.0 at several Δt_max, and steepest descent (the gradient flow, explicit Euler at
//! η = 1/λ_max) from the same affinely driven state x_a. Also the lowest Hessian eigenvalues of
//! the continuation's result (dense, so N = 256: the small preset) and the energy along the
//! straight segment from it to x_a. BENCHMARKS.md ("The branch can outlive the affine state's
//! basin") and docs/physics.md §12 cite its output for step 190 of the seed-0 ramp of the
//! equivalence study (job seed 2026, Δγ = 1e-4):
//!
//!     cargo run --release --example branch_vs_fire -- 190
//!
//! Arguments: the step (default 190), the seed (default 0), the job seed (default 2026).
use memsweep::drive::step::Mode;
use memsweep::drive::Driver;
use memsweep::model::hessian::Hessian;
use memsweep::model::structure::rattlers;
use memsweep::model::Packing;
use memsweep::simulate::initial_state;
use memsweep::Config;

/// All eigenvalues of the Hessian at the driver's state (rattlers and translations included
/// as zeros), ascending.
fn spectrum(d: &mut Driver) -> Vec<f64> {
    let p = d.packing.clone();
    let contacts = d.ff.contacts(&p);
    let r = rattlers(p.n(), &contacts);
    let h = Hessian::new(d.ff.potential, p.n(), &contacts, &r);
    let m = 2 * p.n();
    let mut dense = nalgebra::DMatrix::<f64>::zeros(m, m);
    let (mut e, mut out) = (vec![0.0; m], vec![0.0; m]);
    for j in 0..m {
        e.fill(0.0);
        e[j] = 1.0;
        h.apply(&e, &mut out);
        for (i, &v) in out.iter().enumerate() {
            dense[(i, j)] = v;
        }
    }
    let sym = (&dense + dense.transpose()) * 0.5;
    let mut ev: Vec<f64> = sym.symmetric_eigen().eigenvalues.iter().copied().collect();
    ev.sort_by(f64::total_cmp);
    ev
}

/// Steepest descent from `q` at step η until max|F| < 1e-11; returns (U, iterations).
fn steepest_descent(d: &mut Driver, mut q: Packing, eta: f64) -> (f64, usize) {
    let n = q.n();
    let (mut fx, mut fy) = (vec![0.0; n], vec![0.0; n]);
    for it in 0..5_000_000 {
        let ev = d.ff.compute(&q, &mut fx, &mut fy);
        if (0..n).all(|i| fx[i].hypot(fy[i]) < 1e-11) {
            return (ev.energy, it);
        }
        let g = q.strain;
        for i in 0..n {
            let (dx, dy) = (eta * fx[i], eta * fy[i]);
            q.sx[i] += dx - g * dy;
            q.sy[i] += dy;
        }
    }
    (f64::NAN, 5_000_000)
}

fn main() {
    let arg = |k: usize, default: u64| {
        std::env::args()
            .nth(k)
            .map_or(default, |a| a.parse().expect("a whole number"))
    };
    let (target, seed, job_seed) = (arg(1, 190) as i64, arg(2, 0), arg(3, 2026));
    let c = Config::from_toml_str(include_str!("../configs/small.toml"), "small").unwrap();
    let (p0, _) = initial_state(&c, job_seed, seed, None).unwrap();
    let mode = Mode::Aqs {
        strain_step: 1e-4,
        strain_offset: 0.0,
    };
    let mut d = Driver::from_config(&c, p0, mode);
    d.relax(None).unwrap();
    for s in 1..target {
        d.step_to(s, None).unwrap();
    }
    let before = d.clone();
    let r = d.step_to(target, None).unwrap();
    println!(
        "presets, step {target} (γ = {:.4}): σ = {:.12e}, U = {:.15e}, {:?}, {} force evaluations",
        r.strain, r.stress, r.energy, r.method, r.iterations
    );
    let ev = spectrum(&mut d);
    let low: Vec<String> = ev[..5].iter().map(|v| format!("{v:.3e}")).collect();
    println!("  lowest Hessian eigenvalues there: {}", low.join(", "));
    // x_a: the previous minimum at the new strain (reduced positions unchanged).
    let mut xa = before.packing.clone();
    xa.strain = d.packing.strain;
    let n = xa.n();
    let mut line = Vec::new();
    for k in 0..=4 {
        let s = k as f64 / 4.0;
        let mut q = d.packing.clone();
        for i in 0..n {
            q.sx[i] += s * (xa.sx[i] - q.sx[i]);
            q.sy[i] += s * (xa.sy[i] - q.sy[i]);
        }
        line.push(format!("{:.3e}", d.ff.evaluate(&q).energy - r.energy));
    }
    println!(
        "  U − U* along the segment to x_a (s = 0, ¼, ½, ¾, 1): {}",
        line.join(", ")
    );
    for dt_max in [1.0, 0.5, 0.2, 0.1, 0.05] {
        let mut e = before.clone();
        e.options.continuation = false;
        e.fire.params.polish_below = 0.0;
        e.fire.params.dt_max = dt_max;
        let r = e.step_to(target, None).unwrap();
        println!(
            "plain FIRE, Δt_max = {dt_max}: σ = {:.12e}, U = {:.15e}, {} force evaluations",
            r.stress, r.energy, r.iterations
        );
    }
    let eta = 1.0 / ev[ev.len() - 1];
    let (u, it) = steepest_descent(&mut d, xa, eta);
    println!("steepest descent, η = 1/λ_max = {eta:.3e}: U = {u:.15e}, {it} iterations");
}
