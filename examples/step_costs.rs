//! Where the time of the 200 AQS steps of `memsweep bench` goes (the standard state, ftol 1e-13):
//! the steps accepted by continuation with and without a renewal of the factor, and the FIRE
//! steps (plastic events), with their medians (BENCHMARKS.md). `STEP_COSTS_VERBOSE=1` prints
//! each FIRE step's time, force evaluations, Hessian products and factorizations.
//!
//!     cargo build --release --example step_costs && taskset -c 1 target/release/examples/step_costs
use memsweep::drive::step::{Method, Mode};
use memsweep::drive::Driver;
use memsweep::simulate::initial_state;
use memsweep::Config;
fn main() {
    let mut c = Config::from_toml_str(include_str!("../configs/paper.toml"), "paper").unwrap();
    c.minimizer.ftol = 1e-13;
    let (p0, _) = initial_state(&c, 0, 0, None).unwrap();
    let mut d = Driver::from_config(
        &c,
        p0,
        Mode::Aqs {
            strain_step: 1e-4,
            strain_offset: 0.0,
        },
    );
    d.relax(None).unwrap();
    let (mut cont, mut fire) = (Vec::new(), Vec::new());
    for s in 1..=200 {
        let f0 = d.fire.factor_cache.factorizations;
        let t = std::time::Instant::now();
        let r = d.step_to(s, None).unwrap();
        let ms = t.elapsed().as_secs_f64() * 1e3;
        let refreshed = d.fire.factor_cache.factorizations > f0;
        match r.method {
            Method::Continuation => cont.push((ms, refreshed, r.iterations)),
            _ => {
                if std::env::var_os("STEP_COSTS_VERBOSE").is_some() {
                    eprintln!(
                        "FIRE step {s}: {ms:.2} ms, {} evaluations, {} Hessian products, {} factorizations",
                        r.iterations,
                        r.hessian_products,
                        d.fire.factor_cache.factorizations - f0
                    );
                }
                fire.push((ms, r.iterations))
            }
        }
    }
    let med = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let plain: Vec<f64> = cont.iter().filter(|x| !x.1).map(|x| x.0).collect();
    let refr: Vec<f64> = cont.iter().filter(|x| x.1).map(|x| x.0).collect();
    println!("continuation steps: {} ({} without a refactorization: median {:.2} ms, {} with one: median {:.2} ms), evaluations median {}", cont.len(), plain.len(), med(plain.clone()), refr.len(), if refr.is_empty() {0.0} else {med(refr.clone())}, { let mut e: Vec<u64> = cont.iter().map(|x| x.2).collect(); e.sort(); e[e.len()/2] });
    println!(
        "branch ends cross-checked by FIRE: {}, of which another minimum: {}",
        d.counts.branch_checks, d.counts.branch_diverted
    );
    println!(
        "FIRE steps: {} median {:.2} ms, total {:.0} ms of {:.0}",
        fire.len(),
        med(fire.iter().map(|x| x.0).collect()),
        fire.iter().map(|x| x.0).sum::<f64>(),
        cont.iter().map(|x| x.0).sum::<f64>() + fire.iter().map(|x| x.0).sum::<f64>()
    );
}
