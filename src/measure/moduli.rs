//! Exact linear-response moduli, κ and the pattern variance 𝔉 (PHYSICS.md §9).
//!
//! With H = ∂²U/∂r∂r (real coordinates, dof order x₀, y₀, x₁, y₁, …), whose pair block for a
//! contact with unit vector n̂ is K = V'' n̂n̂ᵀ + (V'/r)(I − n̂n̂ᵀ):
//! * μ_Born = U_γγ / L², U_γγ = Σ [V'' (d_x d_y/r)² + V' (d_y²/r − d_x² d_y²/r³)];
//! * μ_AQS = (U_γγ − Ξᵀ H⁺ Ξ) / L², Ξᵢ = ∂/∂rᵢ (∂U/∂γ) with ∂U/∂γ = Σ V' d_x d_y / r read as a
//!   function of the positions (the fixture's convention). It differs from −∂Fᵢ/∂γ|_s by
//!   (0, Fᵢ,ₓ), which vanishes at the mechanical equilibria where moduli are evaluated;
//! * μ_AQRD = (N/3) / (cᵀ H⁺ c) for a unit pattern c with zero rattler components and zero
//!   non-rattler mean; κ = μ_AQRD / μ_AQS.
//!
//! H⁺ is applied matrix-free: rattler dofs are deleted (their rows and columns), the two
//! translations are removed by projecting every vector onto zero non-rattler mean (P), and
//! P H P x = P b is solved by conjugate gradients with a 2×2 block-Jacobi preconditioner. For the
//! quadratic forms needed here the CG error is bᵀx* − bᵀx_k = r_kᵀ H⁺ r_k ≥ 0, quadratic in the
//! residual, so a relative residual of 1e-10 gives the modulus to ≈ 1e-12 or better.
//!
//! Pattern variance: 𝔉(c) = (d/N_c) Σ_contacts |cᵢ − cⱼ|² (d = 2, all contacts); 𝔉^AQS uses the
//! centred affine pattern cᵢ = ((yᵢ − ȳ)/‖y − ȳ‖, 0) with Lees-Edwards-consistent differences
//! cⱼ − cᵢ = (d_y/‖y − ȳ‖, 0).

use crate::error::SimError;
use crate::model::{Contact, Packing, Potential};

/// The Hessian of a configuration restricted to its non-rattlers.
#[derive(Debug, Clone)]
pub struct Hessian {
    n: usize,
    /// Contacts between two non-rattlers, or a non-rattler and a rattler (the latter only
    /// feed the non-rattler's diagonal block, as deleting the rattler's rows and columns does).
    pairs: Vec<(u32, u32)>,
    kxx: Vec<f64>,
    kxy: Vec<f64>,
    kyy: Vec<f64>,
    active: Vec<bool>,
    n_active: usize,
    /// Inverses of the 2×2 diagonal blocks (block-Jacobi preconditioner).
    dinv: Vec<[f64; 3]>,
}

/// (V'(r), V''(r)) of a contact.
fn derivatives(potential: Potential, c: &Contact) -> (f64, f64) {
    let eps = c.eps();
    (
        -potential.g(eps) / c.sigma,
        potential.g_prime(eps) / (c.sigma * c.sigma),
    )
}

/// The pair block K = V'' n̂n̂ᵀ + (V'/r)(I − n̂n̂ᵀ) as (K_xx, K_xy, K_yy).
fn pair_block(potential: Potential, c: &Contact) -> (f64, f64, f64) {
    let (v1, v2) = derivatives(potential, c);
    let (nx, ny) = (c.dx / c.r, c.dy / c.r);
    let t = v1 / c.r;
    (
        v2 * nx * nx + t * (1.0 - nx * nx),
        (v2 - t) * nx * ny,
        v2 * ny * ny + t * (1.0 - ny * ny),
    )
}

impl Hessian {
    /// Builds H from the contacts; `rattler[i]` removes particle i's dofs.
    pub fn new(potential: Potential, n: usize, contacts: &[Contact], rattler: &[bool]) -> Hessian {
        let active: Vec<bool> = rattler.iter().map(|&r| !r).collect();
        let mut h = Hessian {
            n,
            pairs: Vec::with_capacity(contacts.len()),
            kxx: Vec::with_capacity(contacts.len()),
            kxy: Vec::with_capacity(contacts.len()),
            kyy: Vec::with_capacity(contacts.len()),
            n_active: active.iter().filter(|&&a| a).count(),
            active,
            dinv: vec![[0.0; 3]; n],
        };
        let mut diag = vec![[0.0f64; 3]; n];
        for c in contacts {
            if !h.active[c.i] && !h.active[c.j] {
                continue;
            }
            let (a, b, d) = pair_block(potential, c);
            if c.i != c.j {
                for k in [c.i, c.j] {
                    diag[k][0] += a;
                    diag[k][1] += b;
                    diag[k][2] += d;
                }
            }
            h.pairs.push((c.i as u32, c.j as u32));
            h.kxx.push(a);
            h.kxy.push(b);
            h.kyy.push(d);
        }
        for i in 0..n {
            let [a, b, d] = diag[i];
            let det = a * d - b * b;
            h.dinv[i] = if h.active[i] && det > 0.0 && a > 0.0 {
                [d / det, -b / det, a / det]
            } else {
                [1.0, 0.0, 1.0]
            };
        }
        h
    }

    /// Number of non-rattlers.
    pub fn active_particles(&self) -> usize {
        self.n_active
    }

    /// out = H v on the non-rattler dofs (rattler components of v are ignored, of out zero).
    pub fn apply(&self, v: &[f64], out: &mut [f64]) {
        out[..2 * self.n].fill(0.0);
        for (k, &(i, j)) in self.pairs.iter().enumerate() {
            let (i, j) = (i as usize, j as usize);
            if i == j {
                // A contact with the particle's own image moves both ends together: no stiffness.
                continue;
            }
            let (ai, aj) = (self.active[i], self.active[j]);
            let (vix, viy) = if ai {
                (v[2 * i], v[2 * i + 1])
            } else {
                (0.0, 0.0)
            };
            let (vjx, vjy) = if aj {
                (v[2 * j], v[2 * j + 1])
            } else {
                (0.0, 0.0)
            };
            let (dx, dy) = (vix - vjx, viy - vjy);
            let fx = self.kxx[k] * dx + self.kxy[k] * dy;
            let fy = self.kxy[k] * dx + self.kyy[k] * dy;
            if ai {
                out[2 * i] += fx;
                out[2 * i + 1] += fy;
            }
            if aj {
                out[2 * j] -= fx;
                out[2 * j + 1] -= fy;
            }
        }
    }

    /// P: zero the rattler components and subtract the non-rattler mean of each component.
    pub fn project(&self, v: &mut [f64]) {
        let (mut mx, mut my) = (0.0, 0.0);
        for i in 0..self.n {
            if self.active[i] {
                mx += v[2 * i];
                my += v[2 * i + 1];
            }
        }
        let m = self.n_active.max(1) as f64;
        let (mx, my) = (mx / m, my / m);
        for i in 0..self.n {
            if self.active[i] {
                v[2 * i] -= mx;
                v[2 * i + 1] -= my;
            } else {
                v[2 * i] = 0.0;
                v[2 * i + 1] = 0.0;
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

    /// Solves P H P x = P b by preconditioned CG; returns (x, iterations, relative residual).
    pub fn solve(&self, b: &[f64], rtol: f64, max_iterations: usize) -> (Vec<f64>, usize, f64) {
        let m = 2 * self.n;
        let mut r = b.to_vec();
        self.project(&mut r);
        let bnorm = dot(&r, &r).sqrt();
        let mut x = vec![0.0; m];
        if bnorm == 0.0 {
            return (x, 0, 0.0);
        }
        let mut z = vec![0.0; m];
        self.precondition(&r, &mut z);
        let mut p = z.clone();
        let mut q = vec![0.0; m];
        let mut rz = dot(&r, &z);
        let mut res = 1.0;
        for it in 1..=max_iterations {
            self.apply(&p, &mut q);
            self.project(&mut q);
            let pq = dot(&p, &q);
            if pq.is_nan() || pq <= 0.0 {
                // Not positive definite on the subspace (an unstable state) or breakdown.
                return (x, it, f64::INFINITY);
            }
            let a = rz / pq;
            for k in 0..m {
                x[k] += a * p[k];
                r[k] -= a * q[k];
            }
            res = dot(&r, &r).sqrt() / bnorm;
            if res <= rtol {
                return (x, it, res);
            }
            self.precondition(&r, &mut z);
            let rz_new = dot(&r, &z);
            let beta = rz_new / rz;
            rz = rz_new;
            for k in 0..m {
                p[k] = z[k] + beta * p[k];
            }
        }
        (x, max_iterations, res)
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

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// U_γγ (second strain derivative at fixed reduced positions) and Ξ (interleaved 2N).
pub fn affine_terms(potential: Potential, n: usize, contacts: &[Contact]) -> (f64, Vec<f64>) {
    let mut ugg = 0.0;
    let mut xi = vec![0.0; 2 * n];
    for c in contacts {
        let (v1, v2) = derivatives(potential, c);
        let (dx, dy, r) = (c.dx, c.dy, c.r);
        let a = dx * dy / r;
        ugg += v2 * a * a + v1 * (dy * dy / r - dx * dx * dy * dy / (r * r * r));
        if c.i == c.j {
            continue;
        }
        // ∂U/∂γ = Σ ψ(d), ψ = V'(r) d_x d_y / r = φ_x d_y with φ(d) = V(|d|), d = r_j − r_i;
        // ∇_d ψ = K (d_y, 0)ᵀ + (0, V' d_x / r); Ξ_i = −∇_d ψ, Ξ_j = +∇_d ψ.
        let (kxx, kxy, _) = pair_block(potential, c);
        let (tx, ty) = (kxx * dy, kxy * dy + v1 * dx / r);
        xi[2 * c.i] -= tx;
        xi[2 * c.i + 1] -= ty;
        xi[2 * c.j] += tx;
        xi[2 * c.j + 1] += ty;
    }
    (ugg, xi)
}

/// 𝔉(c) = (2/N_c) Σ_contacts |cᵢ − cⱼ|² (§9), c given as columns.
pub fn pattern_variance(contacts: &[Contact], cx: &[f64], cy: &[f64]) -> f64 {
    if contacts.is_empty() {
        return f64::NAN;
    }
    let s: f64 = contacts
        .iter()
        .map(|c| {
            let (a, b) = (cx[c.j] - cx[c.i], cy[c.j] - cy[c.i]);
            a * a + b * b
        })
        .sum();
    2.0 * s / contacts.len() as f64
}

/// 𝔉^AQS of the centred affine pattern (§9), y wrapped into [0, L), all N in the norm.
pub fn pattern_variance_aqs(p: &Packing, contacts: &[Contact]) -> f64 {
    if contacts.is_empty() {
        return f64::NAN;
    }
    let w = p.wrapped();
    let n = p.n() as f64;
    let ybar = w.sy.iter().sum::<f64>() / n;
    let norm2: f64 = w.sy.iter().map(|y| (y - ybar) * (y - ybar)).sum();
    let s: f64 = contacts.iter().map(|c| c.dy * c.dy).sum();
    2.0 * s / (contacts.len() as f64 * norm2)
}

/// Linear-response results at one configuration.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct LinearResponse {
    pub mu_born: f64,
    pub mu_aqs: f64,
    /// μ_AQRD of the pattern (NaN without pattern).
    pub mu_aqrd: f64,
    /// κ = μ_AQRD / μ_AQS (NaN without pattern).
    pub kappa: f64,
    /// 𝔉(c) (NaN without pattern).
    pub pattern_variance: f64,
    /// 𝔉^AQS.
    pub pattern_variance_aqs: f64,
    pub contacts: usize,
    pub rattlers: usize,
    pub cg_iterations: usize,
}

/// Options of the CG solves.
#[derive(Debug, Clone, Copy)]
pub struct SolveOptions {
    pub rtol: f64,
    pub max_iterations: usize,
}

/// All moduli of a mechanically stable configuration. `pattern` = (c_x, c_y), already processed
/// (unit norm, zero on rattlers of the initial state, zero non-rattler mean).
pub fn linear_response(
    potential: Potential,
    p: &Packing,
    contacts: &[Contact],
    pattern: Option<(&[f64], &[f64])>,
    opts: SolveOptions,
) -> Result<LinearResponse, SimError> {
    let n = p.n();
    let l2 = p.box_l * p.box_l;
    let rattler = super::structure::rattlers(n, contacts);
    let h = Hessian::new(potential, n, contacts, &rattler);
    let (ugg, xi) = affine_terms(potential, n, contacts);
    let (nonaffine, it1) = h.compliance(&xi, opts.rtol, opts.max_iterations, "μ_AQS")?;
    let mu_born = ugg / l2;
    let mu_aqs = (ugg - nonaffine) / l2;
    let mut out = LinearResponse {
        mu_born,
        mu_aqs,
        mu_aqrd: f64::NAN,
        kappa: f64::NAN,
        pattern_variance: f64::NAN,
        pattern_variance_aqs: pattern_variance_aqs(p, contacts),
        contacts: contacts.len(),
        rattlers: rattler.iter().filter(|&&r| r).count(),
        cg_iterations: it1,
    };
    if let Some((cx, cy)) = pattern {
        let mut c = vec![0.0; 2 * n];
        for i in 0..n {
            c[2 * i] = cx[i];
            c[2 * i + 1] = cy[i];
        }
        let (compliance, it2) = h.compliance(&c, opts.rtol, opts.max_iterations, "μ_AQRD")?;
        out.mu_aqrd = (n as f64 / 3.0) / compliance;
        out.kappa = out.mu_aqrd / mu_aqs;
        out.pattern_variance = pattern_variance(contacts, cx, cy);
        out.cg_iterations += it2;
    }
    Ok(out)
}
