//! Forces, energy, virial and contacts of a configuration (docs/physics.md §2, §6), evaluated over
//! the Verlet list.
//!
//! With d = r_j − r_i the separation from i to j, r = |d|, σ = ρᵢ + ρⱼ, ε = 1 − r/σ:
//! U = (1/α) Σ_{i<j} ε^α Θ(ε); the force on i is Fᵢ = Σⱼ V'(r) d/r with V'(r) = −ε^(α−1)/σ
//! (repulsive: it points from j to i). The virial sums are T_ab L² = Σ V'(r) d_a d_b / r, so the
//! shear stress is σ = T_xy (= (1/L²) ∂U/∂γ, §6) and the pressure p = −(T_xx + T_yy)/2.

use super::neighbors::NeighborList;
use super::packing::Packing;
use super::potential::{Harmonic, Hertz, PairLaw, Potential, Power};
use crate::avx2::avx2_or;

/// What one evaluation returns besides the forces.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Evaluation {
    /// Total energy U.
    pub energy: f64,
    /// Σ V'(r) d_x² / r.
    pub virial_xx: f64,
    /// Σ V'(r) d_x d_y / r.
    pub virial_xy: f64,
    /// Σ V'(r) d_y² / r.
    pub virial_yy: f64,
    /// Number of pairs with ε > 0.
    pub contacts: usize,
}

impl Evaluation {
    /// Shear stress σ = (1/L²) Σ V'(r) d_x d_y / r (§6).
    pub fn shear_stress(&self, box_l: f64) -> f64 {
        self.virial_xy / (box_l * box_l)
    }

    /// Pressure p = −(1/(2L²)) Σ r V'(r) (§6), positive for repulsion.
    pub fn pressure(&self, box_l: f64) -> f64 {
        -(self.virial_xx + self.virial_yy) / (2.0 * box_l * box_l)
    }
}

/// One contact (ε > 0) of a configuration, with its real separation d = r_j − r_i.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// Index of the first particle (i ≤ j).
    pub i: usize,
    /// Index of the second particle (j = i only for a periodic self-image in a tiny box).
    pub j: usize,
    /// x component of d = r_j − r_i, Lees-Edwards image (d).
    pub dx: f64,
    /// y component of d (d).
    pub dy: f64,
    /// Distance r = |d| (d).
    pub r: f64,
    /// Contact distance σ = ρᵢ + ρⱼ (d).
    pub sigma: f64,
}

impl Contact {
    /// Overlap ε = 1 − r/σ.
    pub fn eps(&self) -> f64 {
        1.0 - self.r / self.sigma
    }
}

/// The potential plus its neighbor list.
#[derive(Debug, Clone)]
pub struct ForceField {
    /// The pair law (α, §2).
    pub potential: Potential,
    /// The Verlet list the forces are evaluated over, rebuilt when needed.
    pub list: NeighborList,
    evaluations: u64,
    scratch: Scratch,
}

/// The kernel's per-particle work arrays, kept between evaluations (no allocation in the loop):
/// positions and forces interleaved as (x, y), so one pair's two coordinates move as one
/// 16-byte load, add and store.
#[derive(Debug, Clone, Default)]
struct Scratch {
    pos: Vec<[f64; 2]>,
    frc: Vec<[f64; 2]>,
}

impl ForceField {
    /// A force field of `potential` with an empty Verlet list of the given skin (d).
    pub fn new(potential: Potential, skin: f64) -> ForceField {
        ForceField {
            potential,
            list: NeighborList::new(skin),
            evaluations: 0,
            scratch: Scratch::default(),
        }
    }

    /// Number of force evaluations so far.
    pub fn evaluations(&self) -> u64 {
        self.evaluations
    }

    /// Real forces into (fx, fy) (overwritten) and the energy, virial and contact count.
    /// Rebuilds the neighbor list when the rebuild rule says so. A non-finite configuration
    /// gives a NaN energy.
    pub fn compute(&mut self, p: &Packing, fx: &mut [f64], fy: &mut [f64]) -> Evaluation {
        self.evaluations += 1;
        self.list.ensure(p);
        let mut ev = match self.potential {
            Potential::Hertz => kernel(Hertz, p, &self.list, &mut self.scratch, fx, fy),
            Potential::Harmonic => kernel(Harmonic, p, &self.list, &mut self.scratch, fx, fy),
            Potential::Power(a) => kernel(Power(a), p, &self.list, &mut self.scratch, fx, fy),
        };
        // Non-finite positions always force a rebuild (their displacement bound is NaN), and
        // the rebuild records them.
        if !self.list.finite() {
            ev.energy = f64::NAN;
        }
        ev
    }

    /// Energy and virial only (forces discarded).
    pub fn evaluate(&mut self, p: &Packing) -> Evaluation {
        let mut fx = vec![0.0; p.n()];
        let mut fy = vec![0.0; p.n()];
        self.compute(p, &mut fx, &mut fy)
    }

    /// All contacts (ε > 0), in list order (i ascending).
    pub fn contacts(&mut self, p: &Packing) -> Vec<Contact> {
        self.contacts_where(p, |_, _| true)
    }

    /// The contacts with at least one particle marked in `mask` (length N), in the order of
    /// [`ForceField::contacts`]: the same values as filtering that list, without the distance
    /// of every other pair (the corrector needs the rattlers' contacts at every iteration).
    pub fn contacts_touching(&mut self, p: &Packing, mask: &[bool]) -> Vec<Contact> {
        assert_eq!(mask.len(), p.n(), "one mask entry per particle");
        self.contacts_where(p, |i, j| mask[i] || mask[j])
    }

    /// The contacts of the listed pairs (i, j) for which `keep(i, j)`, in list order.
    fn contacts_where(&mut self, p: &Packing, keep: impl Fn(usize, usize) -> bool) -> Vec<Contact> {
        self.list.ensure(p);
        let l = &self.list;
        let g = p.strain;
        let mut out = Vec::new();
        for i in 0..p.n() {
            for k in l.start()[i] as usize..l.start()[i + 1] as usize {
                let j = l.partner()[k] as usize;
                if !keep(i, j) {
                    continue;
                }
                let dsx = p.sx[j] - p.sx[i] + l.shift()[k][0];
                let dsy = p.sy[j] - p.sy[i] + l.shift()[k][1];
                let dx = dsx + g * dsy;
                let r = (dx * dx + dsy * dsy).sqrt();
                let sigma = p.radius[i] + p.radius[j];
                if r < sigma {
                    out.push(Contact {
                        i,
                        j,
                        dx,
                        dy: dsy,
                        r,
                        sigma,
                    });
                }
            }
        }
        out
    }
}

/// Phase 2 of the kernel: w = g(ε)/(σ r) and V(ε) for each pair, from r² and 1/σ; returns
/// the number of contacts (V > 0) among them.
#[inline(always)]
fn pair_law_body<L: PairLaw>(
    law: L,
    r2: &[f64],
    isg: &[f64],
    w: &mut [f64],
    e: &mut [f64],
) -> usize {
    let mut contacts = 0usize;
    for c in 0..r2.len() {
        let r = r2[c].sqrt();
        let e0 = 1.0 - r * isg[c];
        let eps = if e0 > 0.0 { e0 } else { 0.0 };
        let (en, gg) = law.energy_and_g(eps);
        // −V'(r)/r = g/(σ r); guard r = 0 (coincident centres, only in random starts).
        let rr = if r > 1e-300 { r } else { 1e-300 };
        w[c] = gg * isg[c] / rr;
        e[c] = en;
        contacts += (en > 0.0) as usize;
    }
    contacts
}

/// Pairs per block of the force loop: the block's work arrays (5 × 8 B × 256 = 10 KiB) stay in
/// L1 while the vectorizable middle phase runs over them.
const BLOCK: usize = 256;

/// The pair loop, monomorphized per law, in three phases per block of pairs:
/// 0. positions copied into (x, y) pairs, so that a particle's two coordinates (and its two
///    force components, and a pair's image shift) are one 16-byte load or store;
/// 1. gather: separations d (Lees-Edwards image from the list) and r² of each listed pair;
/// 2. pair law, element-wise and branch-free (ε clamped at 0, so listed non-contacts give exact
///    zeros): r = √r², ε, g = ε^(α−1), the weight w = g/(σ r) and the energy — a loop the compiler
///    vectorizes (square roots and divisions dominate the cost, and SIMD runs several at once;
///    every lane computes exactly what the scalar code would: no FMA, no reassociation);
/// 3. scatter: forces, energy and virial sums in list order (fixed summation order), the
///    forces accumulated in (x, y) pairs and copied out at the end.
///
/// Every force component receives the same terms in the same order as a plain pair loop over
/// the list (the x and y lanes of one pair operation are the two scalar operations), so the
/// layout changes no bit (checked against the scalar reference `reference_kernel` in the unit
/// tests).
///
/// Where the CPU has AVX2 the whole loop runs as [`kernel_avx2`]: the pair law in 4 lanes and
/// three-operand instructions everywhere, with the same IEEE operations in the same order per
/// pair (square root, multiply, subtract and divide are correctly rounded; Rust never contracts
/// into FMA), so both builds give the same bits — a task's results do not depend on the CPU it
/// lands on (the same unit test runs both builds).
fn kernel<L: PairLaw>(
    law: L,
    p: &Packing,
    list: &NeighborList,
    scratch: &mut Scratch,
    fx: &mut [f64],
    fy: &mut [f64],
) -> Evaluation {
    avx2_or!(
        kernel_avx2(law, p, list, scratch, fx, fy),
        kernel_body(law, p, list, scratch, fx, fy)
    )
}

/// [`kernel_body`] compiled for AVX2 (see [`kernel`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn kernel_avx2<L: PairLaw>(
    law: L,
    p: &Packing,
    list: &NeighborList,
    scratch: &mut Scratch,
    fx: &mut [f64],
    fy: &mut [f64],
) -> Evaluation {
    kernel_body(law, p, list, scratch, fx, fy)
}

/// The phases of [`kernel`], for either build.
#[inline(always)]
fn kernel_body<L: PairLaw>(
    law: L,
    p: &Packing,
    list: &NeighborList,
    scratch: &mut Scratch,
    fx: &mut [f64],
    fy: &mut [f64],
) -> Evaluation {
    let n = p.n();
    let g = p.strain;
    // Phase 0: (x, y) pairs.
    let Scratch { pos, frc } = scratch;
    pos.clear();
    pos.extend(p.sx[..n].iter().zip(&p.sy[..n]).map(|(&x, &y)| [x, y]));
    frc.clear();
    frc.resize(n, [0.0; 2]);
    let pos = &pos[..n];
    let frc = &mut frc[..n];
    let m = list.partner().len();
    let partner = &list.partner()[..m];
    let owner = &list.owner()[..m];
    let shift = &list.shift()[..m];
    let inv_sigma = &list.inv_sigma()[..m];
    // The unchecked indexing below relies on every listed index being < n.
    assert!(list.indices_below(n), "neighbor list built for another N");
    let (mut energy, mut vxx, mut vxy, mut vyy) = (0.0, 0.0, 0.0, 0.0);
    let mut contacts = 0usize;
    let mut bd = [[0.0f64; 2]; BLOCK];
    let mut br2 = [0.0f64; BLOCK];
    let mut bw = [0.0f64; BLOCK];
    let mut be = [0.0f64; BLOCK];
    let mut a = 0;
    while a < m {
        let len = BLOCK.min(m - a);
        // Phase 1: gather.
        for c in 0..len {
            let k = a + c;
            let (i, j) = (owner[k] as usize, partner[k] as usize);
            // SAFETY: i, j < n (list invariant, checked above).
            let (pi, pj) = unsafe { (*pos.get_unchecked(i), *pos.get_unchecked(j)) };
            let sh = shift[k];
            let dsx = pj[0] - pi[0] + sh[0];
            let dsy = pj[1] - pi[1] + sh[1];
            let dx = dsx + g * dsy;
            bd[c] = [dx, dsy];
            br2[c] = dx * dx + dsy * dsy;
        }
        // Phase 2: the pair law, element-wise.
        contacts += pair_law_body(
            law,
            &br2[..len],
            &inv_sigma[a..a + len],
            &mut bw[..len],
            &mut be[..len],
        );
        // Phase 3: scatter and sums, in list order.
        for c in 0..len {
            let k = a + c;
            let (i, j) = (owner[k] as usize, partner[k] as usize);
            let (d, w) = (bd[c], bw[c]);
            let u = [w * d[0], w * d[1]];
            // SAFETY: i, j < n (list invariant, checked above).
            unsafe {
                let fi = frc.get_unchecked_mut(i);
                fi[0] -= u[0];
                fi[1] -= u[1];
                let fj = frc.get_unchecked_mut(j);
                fj[0] += u[0];
                fj[1] += u[1];
            }
            energy += be[c];
            vxx -= u[0] * d[0];
            vxy -= u[0] * d[1];
            vyy -= u[1] * d[1];
        }
        a += len;
    }
    for ((x, y), f) in fx[..n].iter_mut().zip(&mut fy[..n]).zip(frc.iter()) {
        *x = f[0];
        *y = f[1];
    }
    Evaluation {
        energy,
        virial_xx: vxx,
        virial_xy: vxy,
        virial_yy: vyy,
        contacts,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::packing::box_length;
    use rand::{RngExt, SeedableRng};

    /// N bidisperse disks at uniformly random positions in the box of packing fraction `phi`,
    /// sheared to `strain`.
    fn random_packing(rng: &mut impl rand::Rng, n: usize, phi: f64, strain: f64) -> Packing {
        let l = box_length(n, phi);
        Packing {
            box_l: l,
            strain,
            sx: (0..n).map(|_| rng.random::<f64>() * l).collect(),
            sy: (0..n).map(|_| rng.random::<f64>() * l).collect(),
            radius: Packing::bidisperse_radii(n),
        }
    }

    /// The pair law compiled for AVX2, for the comparison below.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn pair_law_avx2<L: PairLaw>(
        law: L,
        r2: &[f64],
        isg: &[f64],
        w: &mut [f64],
        e: &mut [f64],
    ) -> usize {
        pair_law_body(law, r2, isg, w, e)
    }

    /// The AVX2 build of the pair law gives the same bits as the baseline (SSE2) build, for
    /// contacts, non-contacts, the r = 0 guard and every block length (lanes and remainders):
    /// results must not depend on which CPU a task lands on.
    #[test]
    fn avx2_pair_law_is_bit_identical_to_baseline() {
        #[cfg(target_arch = "x86_64")]
        {
            if !std::arch::is_x86_feature_detected!("avx2") {
                return;
            }
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
            for len in [1usize, 3, 4, 7, 64, 255] {
                let r2: Vec<f64> = (0..len)
                    .map(|k| {
                        if k == 2 {
                            0.0
                        } else {
                            rng.random::<f64>() * 2.5
                        }
                    })
                    .collect();
                let isg: Vec<f64> = (0..len)
                    .map(|k| if k % 2 == 0 { 1.0 } else { 1.0 / 1.2 })
                    .collect();
                for law in [Potential::Hertz, Potential::Harmonic] {
                    let (mut w1, mut e1) = (vec![0.0; len], vec![0.0; len]);
                    let (mut w2, mut e2) = (vec![0.0; len], vec![0.0; len]);
                    match law {
                        Potential::Hertz => {
                            pair_law_body(Hertz, &r2, &isg, &mut w1, &mut e1);
                            // SAFETY: AVX2 checked above.
                            unsafe { pair_law_avx2(Hertz, &r2, &isg, &mut w2, &mut e2) };
                        }
                        _ => {
                            pair_law_body(Harmonic, &r2, &isg, &mut w1, &mut e1);
                            // SAFETY: AVX2 checked above.
                            unsafe { pair_law_avx2(Harmonic, &r2, &isg, &mut w2, &mut e2) };
                        }
                    }
                    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                    assert_eq!(bits(&w1), bits(&w2), "{law:?} len {len}");
                    assert_eq!(bits(&e1), bits(&e2), "{law:?} len {len}");
                    assert!(w1.iter().all(|x| x.is_finite()));
                }
            }
        }
    }

    /// The plain pair loop over the list, one pair at a time in list order, the formulas of the
    /// module docs written out directly: the reference the blocked, interleaved kernel must
    /// reproduce bit for bit.
    fn reference_kernel(
        law: Potential,
        p: &Packing,
        list: &NeighborList,
    ) -> (Vec<f64>, Vec<f64>, Evaluation) {
        let n = p.n();
        let (mut fx, mut fy) = (vec![0.0; n], vec![0.0; n]);
        let mut ev = Evaluation::default();
        for k in 0..list.len() {
            let (i, j) = (list.owner()[k] as usize, list.partner()[k] as usize);
            let dsy = p.sy[j] - p.sy[i] + list.shift()[k][1];
            let dx = p.sx[j] - p.sx[i] + list.shift()[k][0] + p.strain * dsy;
            let r = (dx * dx + dsy * dsy).sqrt();
            let e0 = 1.0 - r * list.inv_sigma()[k];
            let eps = if e0 > 0.0 { e0 } else { 0.0 };
            let (en, gg) = match law {
                Potential::Hertz => Hertz.energy_and_g(eps),
                Potential::Harmonic => Harmonic.energy_and_g(eps),
                Potential::Power(a) => Power(a).energy_and_g(eps),
            };
            let w = gg * list.inv_sigma()[k] / if r > 1e-300 { r } else { 1e-300 };
            let (ux, uy) = (w * dx, w * dsy);
            fx[i] -= ux;
            fy[i] -= uy;
            fx[j] += ux;
            fy[j] += uy;
            ev.energy += en;
            ev.contacts += (en > 0.0) as usize;
            ev.virial_xx -= ux * dx;
            ev.virial_xy -= ux * dsy;
            ev.virial_yy -= uy * dsy;
        }
        (fx, fy, ev)
    }

    /// One evaluation by the baseline build or (`avx2`, only where the CPU has it) the AVX2
    /// build of the kernel, into force arrays that start non-zero (the kernel must overwrite).
    fn run_kernel(
        law: Potential,
        avx2: bool,
        p: &Packing,
        list: &NeighborList,
        scratch: &mut Scratch,
    ) -> (Vec<f64>, Vec<f64>, Evaluation) {
        fn go<L: PairLaw>(
            law: L,
            avx2: bool,
            p: &Packing,
            list: &NeighborList,
            s: &mut Scratch,
            fx: &mut [f64],
            fy: &mut [f64],
        ) -> Evaluation {
            #[cfg(target_arch = "x86_64")]
            if avx2 {
                assert!(std::arch::is_x86_feature_detected!("avx2"));
                // SAFETY: AVX2 checked just above.
                return unsafe { kernel_avx2(law, p, list, s, fx, fy) };
            }
            assert!(!avx2, "no AVX2 build on this architecture");
            kernel_body(law, p, list, s, fx, fy)
        }
        let n = p.n();
        let (mut fx, mut fy) = (vec![1.0; n], vec![1.0; n]);
        let ev = match law {
            Potential::Hertz => go(Hertz, avx2, p, list, scratch, &mut fx, &mut fy),
            Potential::Harmonic => go(Harmonic, avx2, p, list, scratch, &mut fx, &mut fy),
            Potential::Power(a) => go(Power(a), avx2, p, list, scratch, &mut fx, &mut fy),
        };
        (fx, fy, ev)
    }

    /// The kernel (baseline and, where the CPU has it, AVX2 build) gives the same bits —
    /// forces, energy, virial, contacts — as the plain reference loop, on sheared random
    /// packings of several sizes (lists across block boundaries and lane remainders), for all
    /// three pair laws, and with the scratch arrays reused across sizes.
    #[test]
    fn kernel_is_bit_identical_to_the_plain_pair_loop() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut scratch = Scratch::default();
        for n in [600usize, 64, 100, 256] {
            let p = random_packing(&mut rng, n, 0.9, 0.37);
            let mut list = NeighborList::new(0.25);
            list.build(&p);
            assert!(
                list.len() > BLOCK || n < 256,
                "n = {n}: {} pairs",
                list.len()
            );
            for law in [Potential::Hertz, Potential::Harmonic, Potential::Power(2.2)] {
                let (rx, ry, rev) = reference_kernel(law, &p, &list);
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                let sums = |e: Evaluation| {
                    [e.energy, e.virial_xx, e.virial_xy, e.virial_yy].map(f64::to_bits)
                };
                assert!(
                    rev.contacts > n / 2 && rev.energy > 0.0,
                    "{law:?} n {n}: {rev:?}"
                );
                let mut builds =
                    vec![("baseline", run_kernel(law, false, &p, &list, &mut scratch))];
                #[cfg(target_arch = "x86_64")]
                if std::arch::is_x86_feature_detected!("avx2") {
                    builds.push(("avx2", run_kernel(law, true, &p, &list, &mut scratch)));
                }
                for (build, (fx, fy, ev)) in builds {
                    assert_eq!(bits(&fx), bits(&rx), "{build} {law:?} n {n}: fx");
                    assert_eq!(bits(&fy), bits(&ry), "{build} {law:?} n {n}: fy");
                    assert_eq!(sums(ev), sums(rev), "{build} {law:?} n {n}: sums");
                    assert_eq!(ev.contacts, rev.contacts, "{build} {law:?} n {n}");
                }
            }
        }
    }

    /// `contacts_touching` is `contacts` filtered to the pairs with a marked particle: the same
    /// contacts, bit for bit, in the same order (the rattler blocks sum them in that order),
    /// for an empty, a sparse and a full mask of a sheared random packing.
    #[test]
    fn contacts_touching_is_the_filtered_contact_list() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let n = 300;
        let p = random_packing(&mut rng, n, 0.92, 0.21);
        let mut ff = ForceField::new(Potential::Hertz, 0.25);
        let all = ff.contacts(&p);
        assert!(all.len() > n, "{} contacts: too few to test", all.len());
        let key = |c: &Contact| {
            (
                c.i,
                c.j,
                c.dx.to_bits(),
                c.dy.to_bits(),
                c.r.to_bits(),
                c.sigma.to_bits(),
            )
        };
        for mask in [
            vec![false; n],
            (0..n).map(|i| i % 7 == 3).collect::<Vec<_>>(),
            vec![true; n],
        ] {
            let want: Vec<_> = all
                .iter()
                .filter(|c| mask[c.i] || mask[c.j])
                .map(key)
                .collect();
            let got: Vec<_> = ff.contacts_touching(&p, &mask).iter().map(key).collect();
            assert_eq!(got, want);
        }
    }
}
