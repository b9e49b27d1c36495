//! The Hessian H = ∂²U/∂r∂r of a configuration (docs/physics.md §9), restricted to its non-rattlers,
//! applied matrix-free, with the projection onto the non-rattler, translation-free space (and
//! optionally ⊥ an AQRD constraint direction), and its solvers: block-Jacobi-preconditioned CG,
//! MINRES for indefinite states. Used by the exact moduli (`measure::moduli`) and the Newton
//! polish of the minimizer (`minimize::newton`).
//!
//! Pair block of a contact with unit vector n̂: K = V'' n̂n̂ᵀ + (V'/r)(I − n̂n̂ᵀ).

use super::sums::{combine8, dot};
use super::{Contact, Potential};
use crate::error::SimError;

/// A preconditioner M⁻¹ of a CG solve: z = M⁻¹ r for (r, z), both interleaved 2N vectors.
pub type Preconditioner<'a> = &'a dyn Fn(&[f64], &mut [f64]);

/// The Hessian of a configuration restricted to its non-rattlers. The blocks are crate-visible
/// for the one reader that needs them whole, the LDLᵀ factorization (`minimize::factor`); only
/// this module writes them.
#[derive(Debug, Clone)]
pub struct Hessian {
    potential: Potential,
    pub(crate) n: usize,
    /// Contacts between two distinct non-rattlers, with their pair blocks.
    pub(crate) pi: Vec<u32>,
    pub(crate) pj: Vec<u32>,
    pub(crate) kxx: Vec<f64>,
    pub(crate) kxy: Vec<f64>,
    pub(crate) kyy: Vec<f64>,
    /// Diagonal blocks that contacts with rattlers add to a non-rattler (deleting the rattler's
    /// rows and columns leaves exactly these): (particle, [K_xx, K_xy, K_yy]).
    edge: Vec<(u32, [f64; 3])>,
    pub(crate) active: Vec<bool>,
    /// 1.0 for a non-rattler, 0.0 for a rattler (the weight of the mean in [`Hessian::project`]).
    weight: Vec<f64>,
    pub(crate) n_active: usize,
    /// The 2×2 diagonal blocks [K_xx, K_xy, K_yy] (zero for a rattler) ...
    pub(crate) diag: Vec<[f64; 3]>,
    /// ... and their inverses (block-Jacobi preconditioner).
    dinv: Vec<[f64; 3]>,
    /// An extra unit direction removed by the projection (an AQRD constraint c, orthogonalized
    /// against the other removed directions), interleaved.
    extra: Option<Vec<f64>>,
}

/// (V'(r), V''(r)) of a contact.
pub fn derivatives(potential: Potential, c: &Contact) -> (f64, f64) {
    let eps = c.eps();
    (
        -potential.g(eps) / c.sigma,
        potential.g_prime(eps) / (c.sigma * c.sigma),
    )
}

/// The pair block K = V'' n̂n̂ᵀ + (V'/r)(I − n̂n̂ᵀ) as (K_xx, K_xy, K_yy).
pub fn pair_block(potential: Potential, c: &Contact) -> (f64, f64, f64) {
    let (v1, v2) = derivatives(potential, c);
    let (nx, ny) = (c.dx / c.r, c.dy / c.r);
    let t = v1 / c.r;
    (
        v2 * nx * nx + t * (1.0 - nx * nx),
        (v2 - t) * nx * ny,
        v2 * ny * ny + t * (1.0 - ny * ny),
    )
}

/// v ← v − a·u, returning ⟨w, v⟩ over the new v in the lane order of [`dot`] (⟨v, v⟩ when
/// `w` is None).
#[inline]
fn sub_scaled_dot(v: &mut [f64], a: f64, u: &[f64], w: Option<&[f64]>) -> f64 {
    let m = v.len();
    let u = &u[..m];
    let mut acc = [0.0f64; 8];
    let m8 = m / 8 * 8;
    match w {
        None => {
            for (vc, uc) in v[..m8].chunks_exact_mut(8).zip(u.chunks_exact(8)) {
                for k in 0..8 {
                    vc[k] -= a * uc[k];
                    acc[k] += vc[k] * vc[k];
                }
            }
            for k in m8..m {
                v[k] -= a * u[k];
                acc[k - m8] += v[k] * v[k];
            }
        }
        Some(w) => {
            let w = &w[..m];
            for ((vc, uc), wc) in v[..m8]
                .chunks_exact_mut(8)
                .zip(u.chunks_exact(8))
                .zip(w.chunks_exact(8))
            {
                for k in 0..8 {
                    vc[k] -= a * uc[k];
                    acc[k] += wc[k] * vc[k];
                }
            }
            for k in m8..m {
                v[k] -= a * u[k];
                acc[k - m8] += w[k] * v[k];
            }
        }
    }
    combine8(acc)
}

impl Hessian {
    /// Builds H from the contacts; `rattler[i]` removes particle i's dofs.
    pub fn new(potential: Potential, n: usize, contacts: &[Contact], rattler: &[bool]) -> Hessian {
        let active: Vec<bool> = rattler.iter().map(|&r| !r).collect();
        let mut h = Hessian {
            potential,
            n,
            pi: Vec::with_capacity(contacts.len()),
            pj: Vec::with_capacity(contacts.len()),
            kxx: Vec::with_capacity(contacts.len()),
            kxy: Vec::with_capacity(contacts.len()),
            kyy: Vec::with_capacity(contacts.len()),
            edge: Vec::new(),
            n_active: active.iter().filter(|&&a| a).count(),
            weight: active.iter().map(|&a| if a { 1.0 } else { 0.0 }).collect(),
            active,
            diag: vec![[0.0; 3]; n],
            dinv: vec![[0.0; 3]; n],
            extra: None,
        };
        let diag = &mut h.diag;
        for c in contacts {
            let (ai, aj) = (h.active[c.i], h.active[c.j]);
            // A contact with the particle's own image moves both ends together: no stiffness.
            if (!ai && !aj) || c.i == c.j {
                continue;
            }
            let (a, b, d) = pair_block(potential, c);
            for (k, act) in [(c.i, ai), (c.j, aj)] {
                if act {
                    diag[k][0] += a;
                    diag[k][1] += b;
                    diag[k][2] += d;
                }
            }
            if ai && aj {
                h.pi.push(c.i as u32);
                h.pj.push(c.j as u32);
                h.kxx.push(a);
                h.kxy.push(b);
                h.kyy.push(d);
            } else {
                let k = if ai { c.i } else { c.j };
                h.edge.push((k as u32, [a, b, d]));
            }
        }
        for i in 0..n {
            let [a, b, d] = h.diag[i];
            let det = a * d - b * b;
            h.dinv[i] = if h.active[i] && det > 0.0 && a > 0.0 {
                [d / det, -b / det, a / det]
            } else {
                [1.0, 0.0, 1.0]
            };
        }
        h
    }

    /// Also removes direction c (columns c_x, c_y) in [`Hessian::project`]: P becomes the
    /// orthogonal projector onto the non-rattler, translation-free vectors ⊥ c — the tangent
    /// space of an AQRD constraint.
    pub fn with_direction(mut self, cx: &[f64], cy: &[f64]) -> Hessian {
        let mut c: Vec<f64> = (0..self.n).flat_map(|i| [cx[i], cy[i]]).collect();
        self.project_base(&mut c);
        let norm = dot(&c, &c).sqrt();
        if norm > 0.0 {
            c.iter_mut().for_each(|v| *v /= norm);
            self.extra = Some(c);
        }
        self
    }

    /// The pair potential it was built with.
    pub fn potential(&self) -> Potential {
        self.potential
    }

    /// out = H v on the non-rattler dofs (rattler components of v are ignored, of out zero).
    pub fn apply(&self, v: &[f64], out: &mut [f64]) {
        let m = 2 * self.n;
        let (v, out) = (&v[..m], &mut out[..m]);
        out.fill(0.0);
        let np = self.pi.len();
        let (pi, pj) = (&self.pi[..np], &self.pj[..np]);
        let (kxx, kxy, kyy) = (&self.kxx[..np], &self.kxy[..np], &self.kyy[..np]);
        for k in 0..np {
            let (i, j) = (pi[k] as usize, pj[k] as usize);
            let (dx, dy) = (v[2 * i] - v[2 * j], v[2 * i + 1] - v[2 * j + 1]);
            let fx = kxx[k] * dx + kxy[k] * dy;
            let fy = kxy[k] * dx + kyy[k] * dy;
            out[2 * i] += fx;
            out[2 * i + 1] += fy;
            out[2 * j] -= fx;
            out[2 * j + 1] -= fy;
        }
        for &(i, [a, b, d]) in &self.edge {
            let i = i as usize;
            let (x, y) = (v[2 * i], v[2 * i + 1]);
            out[2 * i] += a * x + b * y;
            out[2 * i + 1] += b * x + d * y;
        }
    }

    /// P: zero the rattler components and subtract the non-rattler mean of each component
    /// (and the extra direction, if any).
    pub fn project(&self, v: &mut [f64]) {
        self.project_base(v);
        if let Some(c) = &self.extra {
            // c lies in the range of the projection above, so this keeps P an orthogonal
            // projector.
            let a = dot(c, v);
            for (x, &ck) in v.iter_mut().zip(c) {
                *x -= a * ck;
            }
        }
    }

    /// The extra direction removed by [`Hessian::project`] (an AQRD constraint, projected onto
    /// the non-rattler, translation-free space and normalized), interleaved.
    pub fn direction(&self) -> Option<&[f64]> {
        self.extra.as_deref()
    }

    /// Whether particle i is a non-rattler (its dofs are in H).
    pub fn is_active(&self, i: usize) -> bool {
        self.active[i]
    }

    /// P₀: zero the rattler components and subtract the non-rattler mean of each component —
    /// [`Hessian::project`] without the extra direction.
    pub fn project_base(&self, v: &mut [f64]) {
        let n = self.n;
        let v = &mut v[..2 * n];
        let all_active = self.n_active == n;
        // Rattler components are zeroed first, so the sums run over all particles.
        if !all_active {
            for i in 0..n {
                if !self.active[i] {
                    v[2 * i] = 0.0;
                    v[2 * i + 1] = 0.0;
                }
            }
        }
        let (mut mx, mut my) = ([0.0f64; 4], [0.0f64; 4]);
        for i in 0..n {
            mx[i & 3] += v[2 * i];
            my[i & 3] += v[2 * i + 1];
        }
        let m = self.n_active.max(1) as f64;
        let mx = ((mx[0] + mx[1]) + (mx[2] + mx[3])) / m;
        let my = ((my[0] + my[1]) + (my[2] + my[3])) / m;
        if all_active {
            for i in 0..n {
                v[2 * i] -= mx;
                v[2 * i + 1] -= my;
            }
        } else {
            for i in 0..n {
                // Rattlers stay at zero: subtract the mean only where active.
                let a = if self.active[i] { 1.0 } else { 0.0 };
                v[2 * i] -= a * mx;
                v[2 * i + 1] -= a * my;
            }
        }
    }

    fn precondition(&self, r: &[f64], z: &mut [f64]) {
        for i in 0..self.n {
            let [a, b, d] = self.dinv[i];
            let (x, y) = (r[2 * i], r[2 * i + 1]);
            z[2 * i] = a * x + b * y;
            z[2 * i + 1] = b * x + d * y;
        }
        self.project(z);
    }

    /// Solves P H P x = P b by CG preconditioned with the block-Jacobi z = P D⁻¹ r (D the 2×2
    /// diagonal blocks, identity where a block is not positive definite); returns (x, iterations,
    /// relative residual), the residual ∞ on a breakdown (the one CG loop of this type, `pcg`).
    pub fn solve(&self, b: &[f64], rtol: f64, max_iterations: usize) -> (Vec<f64>, usize, f64) {
        self.pcg(b, rtol, max_iterations, None)
    }

    /// Solves P H P x = P b by CG preconditioned with z = P M⁻¹ r, M⁻¹ given by `pc`
    /// (a [`crate::minimize::factor::HessianFactor`] of an earlier Hessian). Returns (x,
    /// iterations, relative residual), the residual ∞ on a breakdown (the one CG loop of this type, `pcg`).
    pub fn solve_with(
        &self,
        b: &[f64],
        rtol: f64,
        max_iterations: usize,
        pc: Preconditioner<'_>,
    ) -> (Vec<f64>, usize, f64) {
        self.pcg(b, rtol, max_iterations, Some(pc))
    }

    /// The one preconditioned CG loop: z = P M⁻¹ r with M⁻¹ = `pc` where given, the block-Jacobi
    /// D⁻¹ otherwise. The textbook iteration (q = P H p, α = ⟨r,z⟩/⟨p,q⟩, x += αp, r −= αq,
    /// z = P M⁻¹ r, β = ⟨r,z⟩new/⟨r,z⟩, p = z + βp), stopping at |r| ≤ rtol |P b| or on a breakdown
    /// (⟨p, q⟩ or ⟨r, z⟩ not positive: not positive definite on the subspace, or a non-finite
    /// value; the block-Jacobi ⟨r, D⁻¹ r⟩ is positive by construction). The projections are fused
    /// into the passes that follow them ([`Hessian::project_then_dot`]: the same arithmetic in the
    /// same order as [`Hessian::project`] and [`crate::model::sums::dot`], mean by particle lanes
    /// i mod 4, dots by element lanes k mod 8), so the result is bit-identical to the unfused loop
    /// — only the number of passes over the vectors drops (12 → 7 per iteration, 16 → 9 with an
    /// AQRD direction, for the block-Jacobi preconditioner).
    fn pcg(
        &self,
        b: &[f64],
        rtol: f64,
        max_iterations: usize,
        pc: Option<Preconditioner<'_>>,
    ) -> (Vec<f64>, usize, f64) {
        let m = 2 * self.n;
        let mut x = vec![0.0; m];
        let Some((mut r, bnorm, tol2)) = self.cg_start(b, rtol) else {
            return (x, 0, 0.0);
        };
        let mut z = vec![0.0; m];
        match pc {
            Some(pc) => {
                pc(&r, &mut z);
                self.project(&mut z);
            }
            None => self.precondition(&r, &mut z),
        }
        let mut p = z.clone();
        let mut q = vec![0.0; m];
        let mut rz = dot(&r, &z);
        let mut rr = bnorm * bnorm;
        for it in 1..=max_iterations {
            self.apply(&p, &mut q);
            // q ← P q and ⟨p, q⟩.
            let pq = self.project_then_dot(&mut q, &p, None);
            if pq.is_nan() || pq <= 0.0 || rz.is_nan() || rz <= 0.0 {
                return (x, it, f64::INFINITY);
            }
            let a = rz / pq;
            for k in 0..m {
                x[k] += a * p[k];
            }
            // r −= αq and rr = ⟨r, r⟩ in one pass (the lane order of `dot`).
            rr = sub_scaled_dot(&mut r, a, &q, None);
            if rr <= tol2 {
                return (x, it, rr.sqrt() / bnorm);
            }
            // z ← P M⁻¹ r and ⟨r, z⟩.
            let rz_new = match pc {
                Some(pc) => {
                    pc(&r, &mut z);
                    self.project_then_dot(&mut z, &r, None)
                }
                None => self.project_then_dot(&mut z, &r, Some(&r)),
            };
            let beta = rz_new / rz;
            rz = rz_new;
            for k in 0..m {
                p[k] = z[k] + beta * p[k];
            }
        }
        (x, max_iterations, rr.sqrt() / bnorm)
    }

    /// The start of a CG solve: r = P b, |r|, and the stopping threshold (rtol |r|)²; None when
    /// P b = 0 (the solution is x = 0).
    fn cg_start(&self, b: &[f64], rtol: f64) -> Option<(Vec<f64>, f64, f64)> {
        let mut r = b.to_vec();
        self.project(&mut r);
        let bnorm = dot(&r, &r).sqrt();
        if bnorm == 0.0 {
            return None;
        }
        Some((r, bnorm, (rtol * bnorm) * (rtol * bnorm)))
    }

    /// v ← P v (with v ← D⁻¹ `precondition_from` first, if given), returning ⟨w, P v⟩: exactly
    /// what [`Hessian::precondition`] / [`Hessian::project`] followed by `dot(w, v)` compute.
    /// Fused for N a multiple of 4, in blocks of four particles so that the mean lanes
    /// (i mod 4) and the dot lanes (k mod 8) are fixed within a block; otherwise the unfused
    /// functions.
    fn project_then_dot(&self, v: &mut [f64], w: &[f64], precondition_from: Option<&[f64]>) -> f64 {
        let n = self.n;
        if !n.is_multiple_of(4) {
            match precondition_from {
                Some(r) => self.precondition(r, v),
                None => self.project(v),
            }
            return dot(w, v);
        }
        let v = &mut v[..2 * n];
        let w = &w[..2 * n];
        // Pass 1: (z = D⁻¹ r,) sums for the mean.
        let (mut mx, mut my) = ([0.0f64; 4], [0.0f64; 4]);
        match precondition_from {
            Some(r) => {
                for (((vc, rc), dc), ac) in v
                    .chunks_exact_mut(8)
                    .zip(r[..2 * n].chunks_exact(8))
                    .zip(self.dinv.chunks_exact(4))
                    .zip(self.active.chunks_exact(4))
                {
                    for l in 0..4 {
                        let [a, b, d] = dc[l];
                        let (x, y) = (rc[2 * l], rc[2 * l + 1]);
                        let (mut zx, mut zy) = (a * x + b * y, b * x + d * y);
                        if !ac[l] {
                            (zx, zy) = (0.0, 0.0);
                        }
                        vc[2 * l] = zx;
                        vc[2 * l + 1] = zy;
                        mx[l] += zx;
                        my[l] += zy;
                    }
                }
            }
            None => {
                for (vc, ac) in v.chunks_exact_mut(8).zip(self.active.chunks_exact(4)) {
                    for l in 0..4 {
                        if !ac[l] {
                            vc[2 * l] = 0.0;
                            vc[2 * l + 1] = 0.0;
                        }
                        mx[l] += vc[2 * l];
                        my[l] += vc[2 * l + 1];
                    }
                }
            }
        }
        let cnt = self.n_active.max(1) as f64;
        let mx = ((mx[0] + mx[1]) + (mx[2] + mx[3])) / cnt;
        let my = ((my[0] + my[1]) + (my[2] + my[3])) / cnt;
        // Pass 2: subtract the mean; accumulate ⟨c, v⟩ (AQRD) or ⟨w, v⟩.
        let u: &[f64] = self.extra.as_deref().unwrap_or(w);
        let mut acc = [0.0f64; 8];
        if self.n_active == n {
            for (vc, uc) in v.chunks_exact_mut(8).zip(u.chunks_exact(8)) {
                for l in 0..4 {
                    vc[2 * l] -= mx;
                    vc[2 * l + 1] -= my;
                }
                for k in 0..8 {
                    acc[k] += uc[k] * vc[k];
                }
            }
        } else {
            // Rattlers stay at zero: the mean is subtracted with weight 1 (active) or 0.
            for ((vc, uc), gc) in v
                .chunks_exact_mut(8)
                .zip(u.chunks_exact(8))
                .zip(self.weight.chunks_exact(4))
            {
                for l in 0..4 {
                    vc[2 * l] -= gc[l] * mx;
                    vc[2 * l + 1] -= gc[l] * my;
                }
                for k in 0..8 {
                    acc[k] += uc[k] * vc[k];
                }
            }
        }
        let Some(c) = &self.extra else {
            return combine8(acc);
        };
        // Pass 3 (AQRD): remove c; accumulate ⟨w, v⟩.
        sub_scaled_dot(v, combine8(acc), c, Some(w))
    }

    /// Solves P H P x = P b by MINRES (Paige & Saunders 1975), for states where H is
    /// indefinite on the subspace: the constrained equilibria of AQRD (a minimum only within the
    /// hyperplane ⊥ c, with a residual force along c) can have one negative eigenvalue, where CG
    /// breaks down. Unpreconditioned (MINRES needs a positive-definite preconditioner, and the
    /// diagonal blocks need not be). Returns (x, iterations, true relative residual).
    pub fn solve_minres(
        &self,
        b: &[f64],
        rtol: f64,
        max_iterations: usize,
    ) -> (Vec<f64>, usize, f64) {
        let m = 2 * self.n;
        let mut r2 = b.to_vec();
        self.project(&mut r2);
        let beta1 = dot(&r2, &r2).sqrt();
        let mut x = vec![0.0; m];
        if beta1 == 0.0 {
            return (x, 0, 0.0);
        }
        let mut r1 = r2.clone();
        let mut y = r2.clone();
        let (mut w, mut w1, mut w2) = (vec![0.0; m], vec![0.0; m], vec![0.0; m]);
        let mut v = vec![0.0; m];
        let (mut oldb, mut beta, mut dbar, mut epsln, mut phibar) = (0.0, beta1, 0.0, 0.0, beta1);
        let (mut cs, mut sn) = (-1.0f64, 0.0f64);
        let mut it = 0;
        while it < max_iterations {
            it += 1;
            let sc = 1.0 / beta;
            for k in 0..m {
                v[k] = sc * y[k];
            }
            self.apply(&v, &mut y);
            self.project(&mut y);
            if it >= 2 {
                let f = beta / oldb;
                for k in 0..m {
                    y[k] -= f * r1[k];
                }
            }
            let alfa = dot(&v, &y);
            let f = alfa / beta;
            for k in 0..m {
                y[k] -= f * r2[k];
            }
            std::mem::swap(&mut r1, &mut r2);
            r2.copy_from_slice(&y);
            oldb = beta;
            beta = dot(&r2, &r2).sqrt();
            let oldeps = epsln;
            let delta = cs * dbar + sn * alfa;
            let gbar = sn * dbar - cs * alfa;
            epsln = sn * beta;
            dbar = -cs * beta;
            let gamma = gbar.hypot(beta).max(f64::EPSILON);
            cs = gbar / gamma;
            sn = beta / gamma;
            let phi = cs * phibar;
            phibar *= sn;
            std::mem::swap(&mut w1, &mut w2);
            std::mem::swap(&mut w2, &mut w);
            for k in 0..m {
                w[k] = (v[k] - oldeps * w1[k] - delta * w2[k]) / gamma;
                x[k] += phi * w[k];
            }
            if phibar <= rtol * beta1 || beta == 0.0 {
                break;
            }
        }
        // The recursion's residual estimate can drift: report the true one.
        let mut hx = vec![0.0; m];
        self.apply(&x, &mut hx);
        self.project(&mut hx);
        let mut bp = b.to_vec();
        self.project(&mut bp);
        let res = hx
            .iter()
            .zip(&bp)
            .map(|(a, c)| (a - c) * (a - c))
            .sum::<f64>()
            .sqrt()
            / beta1;
        (x, it, res)
    }

    /// bᵀ H⁺ b for b projected onto the non-rattler, zero-mean subspace: CG, or MINRES where
    /// CG breaks down (H indefinite on the subspace; see [`Hessian::solve_minres`]). MINRES is
    /// accepted to 100 × rtol of the true residual, since its error in the quadratic form is
    /// first order in the residual (CG's is second order).
    pub fn compliance(
        &self,
        b: &[f64],
        rtol: f64,
        max_iterations: usize,
        what: &str,
    ) -> Result<(f64, usize), SimError> {
        let mut bp = b.to_vec();
        self.project(&mut bp);
        let (x, it, res) = self.solve(&bp, rtol, max_iterations);
        if res <= rtol {
            return Ok((dot(&bp, &x), it));
        }
        let (x2, it2, res2) = self.solve_minres(&bp, rtol * 1e-2, max_iterations);
        if res2 <= 100.0 * rtol {
            return Ok((dot(&bp, &x2), it + it2));
        }
        Err(SimError::LinearResponse {
            what: what.to_string(),
            iterations: it + it2,
            residual: if res.is_finite() { res.min(res2) } else { res2 },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::ForceField;

    impl Hessian {
        /// The textbook, unfused PCG loop (project, precondition and dot as separate passes),
        /// preconditioned by P `pc` where given and by P D⁻¹ otherwise: the reference that the
        /// fused [`Hessian::solve`] and [`Hessian::solve_with`] must reproduce bit for bit.
        fn solve_unfused(
            &self,
            b: &[f64],
            rtol: f64,
            max_iterations: usize,
            pc: Option<Preconditioner<'_>>,
        ) -> (Vec<f64>, usize) {
            let precondition = |r: &[f64], z: &mut [f64]| match pc {
                Some(pc) => {
                    pc(r, z);
                    self.project(z);
                }
                None => self.precondition(r, z),
            };
            let m = 2 * self.n;
            let mut r = b.to_vec();
            self.project(&mut r);
            let bnorm = dot(&r, &r).sqrt();
            let tol2 = (rtol * bnorm) * (rtol * bnorm);
            let (mut x, mut z, mut q) = (vec![0.0; m], vec![0.0; m], vec![0.0; m]);
            precondition(&r, &mut z);
            let mut p = z.clone();
            let mut rz = dot(&r, &z);
            for it in 1..=max_iterations {
                self.apply(&p, &mut q);
                self.project(&mut q);
                let a = rz / dot(&p, &q);
                for k in 0..m {
                    x[k] += a * p[k];
                    r[k] -= a * q[k];
                }
                if dot(&r, &r) <= tol2 {
                    return (x, it);
                }
                precondition(&r, &mut z);
                let rz_new = dot(&r, &z);
                let beta = rz_new / rz;
                rz = rz_new;
                for k in 0..m {
                    p[k] = z[k] + beta * p[k];
                }
            }
            (x, max_iterations)
        }
    }

    /// The fused CG gives the same bits as the unfused one, with the block-Jacobi and with a
    /// given preconditioner: on an inherent state (N = 64, no rattlers), with an AQRD direction (the third pass), with two particles marked as
    /// rattlers (the masked passes), and at N = 66 (not a multiple of 4: the unfused fallback).
    /// Exact equality, not a tolerance: the fused loops promise the same operations in the same
    /// order.
    #[test]
    fn fused_cg_is_bit_identical_to_the_unfused_loop() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/configs/tiny.toml");
        let (mut c, _) = crate::config::Config::load(std::path::Path::new(path)).unwrap();
        for n in [64, 66] {
            c.system.n = n;
            let (p, _) = crate::simulate::initial_state(&c, 0, 1, None).unwrap();
            let pot = Potential::from_alpha(c.system.alpha);
            let contacts = ForceField::new(pot, c.neighbors.skin).contacts(&p);
            let b: Vec<f64> = (0..2 * n).map(|k| ((k * 37) % 17) as f64 - 8.0).collect();
            let cx: Vec<f64> = (0..n).map(|i| ((i * 13) % 7) as f64 - 3.0).collect();
            let cy: Vec<f64> = (0..n).map(|i| ((i * 5) % 11) as f64 - 5.0).collect();
            let free = crate::model::structure::rattlers(n, &contacts);
            let mut marked = free.clone();
            (marked[3], marked[40]) = (true, true);
            for (name, rattler, direction) in [
                ("as found", &free, false),
                ("AQRD direction", &free, true),
                ("two more rattlers", &marked, false),
                ("two more rattlers + direction", &marked, true),
            ] {
                let mut h = Hessian::new(pot, n, &contacts, rattler);
                if direction {
                    h = h.with_direction(&cx, &cy);
                }
                // A positive diagonal preconditioner other than D⁻¹, for `solve_with`.
                let scaled = |r: &[f64], z: &mut [f64]| {
                    for k in 0..r.len() {
                        z[k] = r[k] / (1.0 + (k % 3) as f64);
                    }
                };
                let given: Preconditioner = &scaled;
                for (pcname, pc) in [("block Jacobi", None), ("given", Some(given))] {
                    let (x, it, _) = match pc {
                        None => h.solve(&b, 1e-12, 10_000),
                        Some(pc) => h.solve_with(&b, 1e-12, 10_000, pc),
                    };
                    let (x_ref, it_ref) = h.solve_unfused(&b, 1e-12, 10_000, pc);
                    let case = format!("N = {n}, {name}, {pcname}");
                    assert_eq!(it, it_ref, "{case}: iterations");
                    assert!(it > 10, "{case}: a real solve ({it} iterations)");
                    for k in 0..2 * n {
                        assert_eq!(x[k].to_bits(), x_ref[k].to_bits(), "{case}: x[{k}]");
                    }
                }
            }
        }
    }
}
