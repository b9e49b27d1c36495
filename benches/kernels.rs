//! Criterion benches of the hot loops on the standard state (the seed-0 inherent state of
//! configs/paper.toml: N = 2048, φ = 0.95): neighbor-list build, one force evaluation, one AQS and
//! one AQRD step (the config's Δ, 1e-4; `Protocol::mode`) at ftol = 1e-12 and 1e-13, one Hessian-vector product.
//! `memsweep bench` measures the same figures (and more) in one run for BENCHMARKS.md.

use criterion::{criterion_group, criterion_main, Criterion};
use memsweep::measure::moduli::Hessian;
use memsweep::measure::structure::rattlers;
use memsweep::model::{Packing, Potential};
use memsweep::simulate::{initial_state, task_pattern};
use memsweep::task::{Protocol, Task};
use memsweep::Config;
use std::hint::black_box;

fn standard() -> (Config, Packing) {
    let c =
        Config::from_toml_str(include_str!("../configs/paper.toml"), "configs/paper.toml").unwrap();
    let (p, _) = initial_state(&c, 0, 0, None).unwrap();
    (c, p)
}

fn kernels(cr: &mut Criterion) {
    let (c, p) = standard();
    let potential = Potential::from_alpha(c.system.alpha);
    let mut g = cr.benchmark_group("N2048");
    g.sample_size(20);
    g.bench_function("neighbor_build", |b| {
        let mut ff = memsweep::input::force_field(&c);
        b.iter(|| ff.list.build(black_box(&p)))
    });
    g.bench_function("force_evaluation", |b| {
        let mut ff = memsweep::input::force_field(&c);
        let (mut fx, mut fy) = (vec![0.0; p.n()], vec![0.0; p.n()]);
        b.iter(|| black_box(ff.compute(black_box(&p), &mut fx, &mut fy)))
    });
    g.bench_function("hessian_vector_product", |b| {
        let mut ff = memsweep::input::force_field(&c);
        let contacts = ff.contacts(&p);
        let h = Hessian::new(potential, p.n(), &contacts, &rattlers(p.n(), &contacts));
        let v: Vec<f64> = (0..2 * p.n()).map(|k| (k as f64 * 0.37).sin()).collect();
        let mut out = vec![0.0; 2 * p.n()];
        b.iter(|| h.apply(black_box(&v), &mut out))
    });
    for ftol in [1e-12, 1e-13] {
        g.bench_function(format!("aqs_step_ftol_{ftol:.0e}"), |b| {
            b.iter_batched(
                || {
                    let mut cf = c.clone();
                    cf.minimizer.ftol = ftol;
                    let mode = Protocol::Aqs.mode(&cf, &p, None);
                    // Relaxed (and its factor made) outside the timed part.
                    let mut d = memsweep::input::driver(&cf, p.clone(), mode);
                    d.relax(None).unwrap();
                    d
                },
                |mut d| black_box(d.step_to(1, None).unwrap()),
                criterion::BatchSize::LargeInput,
            )
        });
    }
    let task = Task {
        id: 0,
        protocol: Protocol::Aqrd,
        xi: Some(3.5),
        amplitude: 1e-4,
        seed: 0,
        job_seed: 0,
    };
    let pattern = task_pattern(&c, &task, &p, &mut memsweep::input::force_field(&c));
    g.bench_function("aqrd_step_ftol_1e-12", |b| {
        b.iter_batched(
            || {
                let mode = Protocol::Aqrd.mode(&c, &p, Some(pattern.clone()));
                let mut d = memsweep::input::driver(&c, p.clone(), mode);
                d.relax(None).unwrap();
                d
            },
            |mut d| black_box(d.step_to(1, None).unwrap()),
            criterion::BatchSize::LargeInput,
        )
    });
    g.finish();
}

criterion_group!(benches, kernels);
criterion_main!(benches);
