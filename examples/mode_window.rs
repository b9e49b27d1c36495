//! Which mode or contact a branch ends along, at any N: one step of a `configs/paper.toml` task
//! (T = 1, N given) relaxed by the presets and by plain FIRE 2.0 (also at Δt_max = 0.5 and at
//! ftol = 1e-13: is the step chaotic?) from the same state. On the way there, how many continued
//! steps the weak-contact test (`drive::weak`) would flag at the ratios 1, 2, 3, 4. At the
//! continuation's minimum x: the weak-contact test at those ratios and, for ratio 1, the exact
//! inertia of the Hessian without the weak contacts (a factorization); a block of K modes
//! converged by the block iteration of `drive::modes` (60 updates on the exact factor of x), and
//! for each mode v with curvature λ the budget probe's ratios (U(x ± s v) − U(x))/B at
//! s = √(2B/λ), B = U(x_a) − U(x), the share of the relaxation x − x_a in that mode,
//! ½λ(v·(x − x_a))²/B, and the overlap of the unit vector from x to plain FIRE's minimum with v;
//! the energy along the straight segment to plain FIRE's minimum and along the line through x_a
//! and x; the contacts that differ between the two minima and the weakest ones; each contact's
//! overlap against its energy reach √(2B gᵀH⁻¹g) (g = ∇ε; the most a path of energy B in the
//! harmonic model about x can lower it; one solve per contact); and plain FIRE's
//! path from x_a (stopped after m iterations). docs/physics.md §12 ("The weak-contact test") and
//! BENCHMARKS.md ("N = 8192") cite its output:
//!
//!     cargo run --release --example mode_window -- aqs 8192 0.01 0 186 32
//!     cargo run --release --example mode_window -- aqrd 8192 0.02 0 485 8 3.5
//!
//! Arguments: protocol (aqs | aqrd), N, amplitude (γmax or ũmax/L), seed, step, K (default 32),
//! ξ (AQRD; default 3.5). Job seed 2026. The minimum analysed is the continuation's alone (the
//! end-of-branch tests off, `DriverOptions::guard_branch_end`); the presets' own step, which
//! the weak-contact test sends to plain FIRE at both steps above, is printed first.
use memsweep::drive::modes::SoftModes;
use memsweep::drive::step::Mode;
use memsweep::drive::weak::{overlap_at, reduced_hessian, relative_displacement, without_contacts};
use memsweep::drive::{Driver, Schedule};
use memsweep::minimize::branch::{state_hessian, BranchFactor};
use memsweep::model::structure::rattlers;
use memsweep::model::{Contact, Packing};
use memsweep::simulate::{initial_state, protocol_step, task_pattern, Protocol, Task};
use memsweep::Config;

/// The interleaved real displacement from `a` to `b` (same box and strain).
fn displacement(a: &Packing, b: &Packing) -> Vec<f64> {
    let g = a.strain;
    let mut d = vec![0.0; 2 * a.n()];
    for i in 0..a.n() {
        let dy = b.sy[i] - a.sy[i];
        d[2 * i] = b.sx[i] - a.sx[i] + g * dy;
        d[2 * i + 1] = dy;
    }
    d
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn moved(p: &Packing, v: &[f64], s: f64) -> Packing {
    let mut q = p.clone();
    let g = q.strain;
    for i in 0..q.n() {
        let (dx, dy) = (s * v[2 * i], s * v[2 * i + 1]);
        q.sx[i] += dx - g * dy;
        q.sy[i] += dy;
    }
    q
}

/// The negative modes of the Hessian at `x` without the contacts that are weak against the
/// step from `xa` at ratio 1 (ε(x) < |ε(x) − ε(x_a)|; rattlers recomputed without them), by the
/// inertia of its factor: Some(count), None where that Hessian is singular; and how many
/// contacts were left out.
fn without_weak(
    d: &mut Driver,
    xa: &Packing,
    x: &Packing,
    cons: Option<(&[f64], &[f64])>,
) -> (Option<usize>, usize) {
    let all = d.ff.contacts(x);
    let mask = mask_at(xa, &all, 1.0);
    let kept: Vec<Contact> = all
        .iter()
        .zip(&mask)
        .filter(|(_, &w)| !w)
        .map(|(c, _)| *c)
        .collect();
    let rattler = rattlers(x.n(), &kept);
    let h = reduced_hessian(d.ff.potential, x.n(), &kept, cons);
    let bf = BranchFactor::new(h, x, &rattler);
    (bf.map(|b| b.negative_modes()), all.len() - kept.len())
}

/// The weak-contact ratios compared: a contact is left out if ε(x) < t |ε(x) − ε(x_a)|.
const RATIOS: [f64; 4] = [1.0, 2.0, 3.0, 4.0];

/// The contacts (of x) with ε(x) < t |ε(x) − ε(x_a)|.
fn mask_at(xa: &Packing, contacts: &[Contact], t: f64) -> Vec<bool> {
    contacts
        .iter()
        .map(|c| {
            let ea = overlap_at(xa, (&xa.sx, &xa.sy), c);
            c.i != c.j && c.eps() < t * (c.eps() - ea).abs()
        })
        .collect()
}

/// x_a: the driver's state moved affinely to `position`.
fn affine(d: &Driver, position: i64) -> Packing {
    let mut q = d.packing.clone();
    match &d.mode {
        Mode::Aqs { .. } => q.strain = d.strain_of(position),
        Mode::Aqrd { pattern, step } => {
            let delta = (position - d.position()) as f64 * step;
            for i in 0..q.n() {
                q.sx[i] += delta * pattern.cx[i];
                q.sy[i] += delta * pattern.cy[i];
            }
        }
    }
    q
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |k: usize, default: &str| args.get(k).cloned().unwrap_or(default.to_string());
    let protocol = Protocol::parse(&arg(1, "aqs")).expect("aqs or aqrd");
    let n: usize = arg(2, "8192").parse().expect("N");
    let amplitude: f64 = arg(3, "0.01").parse().expect("amplitude");
    let seed: u64 = arg(4, "0").parse().expect("seed");
    let target: usize = arg(5, "186").parse().expect("step");
    let block: usize = arg(6, "32").parse().expect("K");
    let xi: f64 = arg(7, "3.5").parse().expect("ξ");
    let mut c = Config::from_toml_str(include_str!("../configs/paper.toml"), "paper").unwrap();
    c.system.n = n;
    c.drive.cycles = 1;
    let task = Task {
        id: 0,
        protocol,
        xi: (protocol == Protocol::Aqrd).then_some(xi),
        amplitude,
        seed,
        job_seed: 2026,
    };
    let (p0, _) = initial_state(&c, task.job_seed, seed, None).unwrap();
    let step = protocol_step(&c, protocol);
    let k = Schedule::steps_per_amplitude(amplitude, step).unwrap();
    let schedule = Schedule::new(k, c.drive.cycles);
    let mut ff = c.force_field();
    let (mode, pattern) = match protocol {
        Protocol::Aqs => (
            Mode::Aqs {
                strain_step: step,
                strain_offset: 0.0,
            },
            None,
        ),
        Protocol::Aqrd => {
            let pattern = task_pattern(&c, &task, &p0, &mut ff);
            (
                Mode::Aqrd {
                    pattern: pattern.clone(),
                    step: step * p0.box_l,
                },
                Some(pattern),
            )
        }
    };
    let cons = pattern.as_ref().map(|p| (&p.cx[..], &p.cy[..]));
    let mut d = Driver::from_config(&c, p0, mode);
    d.relax(None).unwrap();
    // Along the way: the steps by continuation whose accepted minimum has another contact set
    // than the affinely driven state x_a it started from.
    let key = |c: &Contact| (c.i.min(c.j), c.i.max(c.j));
    let set = |d: &mut Driver, q: &Packing| -> std::collections::BTreeSet<(usize, usize)> {
        d.ff.contacts(q).iter().map(key).collect()
    };
    let (mut continued, mut changed) = (0, 0);
    let mut flagged = [0; 4];
    for s in 1..target {
        let q = affine(&d, schedule.position(s));
        let before = set(&mut d, &q);
        let r = d.step_to(schedule.position(s), None).unwrap();
        let x = d.packing.clone();
        let after = set(&mut d, &x);
        if r.method == memsweep::drive::step::Method::Continuation {
            continued += 1;
            let k = before.symmetric_difference(&after).count();
            if k > 0 {
                changed += 1;
            }
            let contacts = d.ff.contacts(&x);
            if let (Some(m), Some(bf)) = (d.tracked_modes(), d.fire.factor_cache.factor()) {
                for (k, &t) in RATIOS.iter().enumerate() {
                    let mask = mask_at(&q, &contacts, t);
                    if mask.contains(&true) {
                        let w = without_contacts(d.ff.potential, &x, &contacts, &mask, cons, m, bf);
                        if w.fails() {
                            flagged[k] += 1;
                        }
                    }
                }
            }
        }
    }
    println!("flagged by the weak-contact test at ratios {RATIOS:?}: {flagged:?}");
    println!(
        "steps 1..{target}: {continued} by continuation, {changed} of them with a contact change"
    );
    let position = schedule.position(target);
    let xa = affine(&d, position);
    let ua = d.ff.evaluate(&xa).energy;
    let guarded = d.clone().step_to(position, None).unwrap();
    println!(
        "the presets (guarded): σ {:.10e} {:?} ({} evaluations)",
        guarded.stress, guarded.method, guarded.iterations
    );
    // The continuation alone (the end-of-branch tests off): the minimum analysed below.
    let mut presets = d.clone();
    presets.options.guard_branch_end = false;
    let rp = presets.step_to(position, None).unwrap();
    let mut plain = d.clone();
    plain.options.continuation = false;
    let rf = plain.step_to(position, None).unwrap();
    println!(
        "step {target} (position {position}), N = {n}: continuation alone σ {:.10e} {:?} ({} evaluations), \
         plain FIRE σ {:.10e} ({} evaluations), ΔU {:.3e}",
        rp.stress,
        rp.method,
        rp.iterations,
        rf.stress,
        rf.iterations,
        rf.energy - rp.energy
    );
    if let Some(t) = presets.tracked_modes() {
        let low: Vec<String> = t.curvatures().iter().map(|x| format!("{x:.4e}")).collect();
        println!("tracked block's curvatures: {}", low.join(", "));
    }
    let x = presets.packing.clone();
    let (neg, weak) = without_weak(&mut presets, &xa, &x, cons);
    println!("at the continued minimum: {weak} weak contacts; without them {neg:?} negative modes");
    let contacts = presets.ff.contacts(&x);
    let local = memsweep::drive::weak::weak_contact_test(
        presets.ff.potential,
        &x,
        &contacts,
        (&xa.sx, &xa.sy),
        cons,
        presets.tracked_modes().unwrap(),
        presets.fire.factor_cache.factor().unwrap(),
    );
    println!("  local test: {local:?}");
    for &t in &RATIOS {
        let mask = mask_at(&xa, &contacts, t);
        let w = without_contacts(
            presets.ff.potential,
            &x,
            &contacts,
            &mask,
            cons,
            presets.tracked_modes().unwrap(),
            presets.fire.factor_cache.factor().unwrap(),
        );
        println!("  ratio {t}: {w:?}, fails {}", w.fails());
    }
    let ux = presets.ff.evaluate(&x).energy;
    let budget = ua - ux;
    let (h, _, rattler) = state_hessian(&x, &mut presets.ff, cons);
    let bf = BranchFactor::new(h.clone(), &x, &rattler).expect("a factor");
    let mut modes = SoftModes::with_block(n, block);
    for _ in 0..60 {
        modes.update(&h, &bf);
    }
    let mut relax = displacement(&xa, &x);
    h.project(&mut relax);
    let mut other = displacement(&x, &plain.packing);
    h.project(&mut other);
    let other_norm = dot(&other, &other).sqrt();
    println!(
        "B = {budget:.4e}, |x − x_a| = {:.4e}, |x_FIRE − x| = {other_norm:.4e}",
        dot(&relax, &relax).sqrt()
    );
    println!(" j   λ           ratio+   ratio−   share     overlap(x_FIRE − x)");
    for (j, (v, &lambda)) in modes.vectors().iter().zip(modes.curvatures()).enumerate() {
        let mut probe = |sign: f64| {
            modes
                .probe_ratio(&x, &mut presets.ff, ux, budget, (j, sign))
                .unwrap_or(f64::NAN)
        };
        let (plus, minus) = (probe(1.0), probe(-1.0));
        let c = dot(v, &relax);
        let overlap = if other_norm > 0.0 {
            dot(v, &other) / other_norm
        } else {
            f64::NAN
        };
        println!(
            "{j:2}  {lambda:.4e}  {plus:7.4}  {minus:7.4}  {:.2e}  {overlap:+.3}",
            0.5 * lambda * c * c / budget
        );
    }
    if other_norm > 0.0 {
        let mut top = f64::NEG_INFINITY;
        for i in 1..100 {
            let q = moved(&x, &other, i as f64 / 100.0);
            top = top.max(presets.ff.evaluate(&q).energy - ux);
        }
        println!(
            "segment to plain FIRE's minimum: highest energy − U(x) = {top:.3e} (B = {budget:.3e})"
        );
    }
    // The line through x_a and x, to the mirror point 2x − x_a: (U − U(x))/B.
    let line: Vec<String> = [-1.0, -0.5, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5]
        .iter()
        .map(|&t| {
            let q = moved(&x, &relax, -t);
            format!("{t}: {:.3}", (presets.ff.evaluate(&q).energy - ux) / budget)
        })
        .collect();
    println!("along x − t(x_a − x): {}", line.join(", "));
    // Contacts present in one minimum and not the other, and the smallest overlaps at x.
    let cx = presets.ff.contacts(&x);
    let cf = plain.ff.contacts(&plain.packing);
    let sx: std::collections::BTreeSet<_> = cx.iter().map(key).collect();
    let sf: std::collections::BTreeSet<_> = cf.iter().map(key).collect();
    println!(
        "contacts: x {}, plain FIRE {}, only at x {}, only at plain FIRE's {}",
        cx.len(),
        cf.len(),
        sx.difference(&sf).count(),
        sf.difference(&sx).count()
    );
    let mut eps: Vec<f64> = cx.iter().map(|c| c.eps()).collect();
    eps.sort_by(f64::total_cmp);
    let low: Vec<String> = eps.iter().take(6).map(|e| format!("{e:.2e}")).collect();
    println!("smallest overlaps at x: {}", low.join(", "));
    // The contacts at x that are weakest against this step's change: ε(x)/|ε(x) − ε(x_a)|.
    let mut weak: Vec<(f64, f64, f64, f64, bool)> = cx
        .iter()
        .map(|c| {
            let (e, ea) = (c.eps(), overlap_at(&xa, (&xa.sx, &xa.sy), c));
            let q = &plain.packing;
            let ef = overlap_at(q, (&q.sx, &q.sy), c);
            (e / (e - ea).abs(), e, ea, ef, sf.contains(&key(c)))
        })
        .collect();
    weak.sort_by(|a, b| a.0.total_cmp(&b.0));
    println!("weakest contacts at x: ε/|Δε|, ε(x), ε(x_a), ε(x_FIRE), kept by FIRE");
    for w in weak.iter().take(8) {
        println!(
            "  {:.3e}  {:.3e}  {:+.3e}  {:+.3e}  {}",
            w.0, w.1, w.2, w.3, w.4
        );
    }
    for t in [0.5, 1.0, 2.0, 4.0] {
        println!(
            "  contacts with ε/|Δε| < {t}: {}",
            weak.iter().filter(|w| w.0 < t).count()
        );
    }
    // The energy reach of each contact of x: in the harmonic model about x, a path that starts
    // at rest from x_a and does not gain energy stays in ½δᵀHδ ≤ B, where the overlap can fall
    // by at most √(2B gᵀH⁻¹g), g = ∇ε = −e/σ (e the normal relative displacement).
    // One solve per contact: skipped with MODE_WINDOW_REACH=0 (at N = 32768, ~85,000 solves).
    let with_reach = std::env::var("MODE_WINDOW_REACH").map_or(true, |v| v != "0");
    let mut reach: Vec<(f64, bool, f64)> = cx
        .iter()
        .filter(|c| with_reach && c.i != c.j)
        .map(|c| {
            let e = relative_displacement(n, c, (c.dx / c.r, c.dy / c.r));
            let mut z = vec![0.0; 2 * n];
            bf.apply(&e, &mut z);
            let q = dot(&e, &z) / (c.sigma * c.sigma);
            let ea = overlap_at(&xa, (&xa.sx, &xa.sy), c);
            let ratio = c.eps() / (c.eps() - ea).abs();
            (
                c.eps() / (2.0 * budget * q).sqrt(),
                sf.contains(&key(c)),
                ratio,
            )
        })
        .collect();
    reach.sort_by(|a, b| a.0.total_cmp(&b.0));
    let quant: Vec<String> = [0.0, 0.001, 0.01, 0.1, 0.5]
        .iter()
        .filter_map(|&f| {
            reach
                .get((f * reach.len() as f64) as usize)
                .map(|r| (f, r.0))
        })
        .map(|(f, r)| format!("{f}: {r:.3}"))
        .collect();
    println!(
        "ε/reach over {} contacts (quantiles): {}",
        reach.len(),
        quant.join(", ")
    );
    for t in [1.0, 2.0, 4.0] {
        println!(
            "  contacts with ε < {t}·reach: {}",
            reach.iter().filter(|r| r.0 < t).count()
        );
    }
    for r in reach.iter().filter(|r| !r.1) {
        println!("  opened by FIRE: ε/reach {:.3}, ε/|Δε| {:.3}", r.0, r.2);
    }
    // Plain FIRE with other parameters from the same state: where it ends.
    for (name, dt_max, ftol) in [("dt_max 0.5", 0.5, 1e-12), ("ftol 1e-13", 1.0, 1e-13)] {
        let mut e = d.clone();
        e.options.continuation = false;
        e.fire.params.dt_max = dt_max;
        e.fire.params.ftol = ftol;
        let r = e.step_to(position, None).unwrap();
        println!(
            "plain FIRE, {name}: σ {:.10e}, U − U(x) {:.3e}, U − U(plain FIRE) {:.3e}",
            r.stress,
            r.energy - ux,
            r.energy - rf.energy
        );
    }
    // Plain FIRE's path from x_a: FIRE stopped after m iterations.
    let unit: Vec<f64> = other.iter().map(|v| v / other_norm).collect();
    println!("  m   U−U(x)/B   |q−x|     |q−x_FIRE|  (q−x)·û");
    let mut m = 5;
    while m < 300 {
        let mut q = xa.clone();
        let mut fire = plain.fire.clone();
        fire.params.max_iterations = m as u64;
        fire.minimize(&mut q, &mut plain.ff, cons, None);
        let mut dq = displacement(&x, &q);
        h.project(&mut dq);
        let mut df = displacement(&plain.packing, &q);
        h.project(&mut df);
        println!(
            "{m:5}  {:8.4}  {:.3e}  {:.3e}  {:+.3e}",
            (plain.ff.evaluate(&q).energy - ux) / budget,
            dot(&dq, &dq).sqrt(),
            dot(&df, &df).sqrt(),
            dot(&dq, &unit)
        );
        m = if m < 100 { m + 10 } else { m + 50 };
    }
}
