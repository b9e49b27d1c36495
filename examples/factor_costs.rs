//! What one renewal of the continuation's factor costs on the standard state (the seed-0
//! inherent state of configs/paper.toml, N = 2048): the contact list, the rattlers, the Hessian's
//! assembly, and the LDLᵀ factor with its nested-dissection order and with that order given
//! (the difference is the ordering). Mean of 20 repetitions each, in ms (BENCHMARKS.md, "Where a
//! step's time goes"):
//!
//!     cargo build --release --example factor_costs && taskset -c 1 target/release/examples/factor_costs
use memsweep::minimize::factor::{nested_dissection, HessianFactor};
use memsweep::model::hessian::Hessian;
use memsweep::model::structure::rattlers;
use memsweep::simulate::initial_state;
use memsweep::Config;
use std::time::Instant;
fn main() {
    let c = Config::from_toml_str(include_str!("../configs/paper.toml"), "paper").unwrap();
    let (p, _) = initial_state(&c, 0, 0, None).unwrap();
    let mut ff = c.force_field();
    let reps = 20;
    let t = Instant::now();
    let mut contacts = Vec::new();
    for _ in 0..reps {
        contacts = ff.contacts(&p);
    }
    let t_contacts = t.elapsed().as_secs_f64() / reps as f64;
    let n = p.n();
    let t = Instant::now();
    let mut r = Vec::new();
    for _ in 0..reps {
        r = rattlers(n, &contacts);
    }
    let t_r = t.elapsed().as_secs_f64() / reps as f64;
    let t = Instant::now();
    let mut h = None;
    for _ in 0..reps {
        h = Some(Hessian::new(ff.potential, n, &contacts, &r));
    }
    let t_h = t.elapsed().as_secs_f64() / reps as f64;
    let h = h.unwrap();
    let t = Instant::now();
    for _ in 0..reps {
        std::hint::black_box(HessianFactor::new(&h, &p));
    }
    let t_f = t.elapsed().as_secs_f64() / reps as f64;
    let mut adjacency = vec![Vec::new(); n];
    for c in &contacts {
        if c.i != c.j {
            adjacency[c.i].push(c.j);
            adjacency[c.j].push(c.i);
        }
    }
    let t = Instant::now();
    let mut ord = Vec::new();
    for _ in 0..reps {
        ord = nested_dissection(&p.real_positions_wrapped(), &adjacency);
    }
    let t_nd = t.elapsed().as_secs_f64() / reps as f64;
    let t = Instant::now();
    for _ in 0..reps {
        std::hint::black_box(HessianFactor::with_order(&h, &p, &ord));
    }
    let t_fo = t.elapsed().as_secs_f64() / reps as f64;
    println!("ms: contacts {:.3}, rattlers {:.3}, Hessian::new {:.3}, factor {:.3} (nested dissection {:.3}, factor with the order given {:.3})",
        t_contacts*1e3, t_r*1e3, t_h*1e3, t_f*1e3, t_nd*1e3, t_fo*1e3);
}
