//! Exact linear-response moduli, κ and the pattern variance 𝔉 (docs/physics.md §9).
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
pub use crate::model::hessian::Hessian;
use crate::model::hessian::{derivatives, pair_block};
use crate::model::{Contact, Packing, Potential};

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
    /// Affine (Born) shear modulus μ_Born = U_γγ/L² (E/d²).
    pub mu_born: f64,
    /// Shear modulus μ_AQS, non-affine relaxation included (E/d²).
    pub mu_aqs: f64,
    /// μ_AQRD of the pattern (NaN without pattern).
    pub mu_aqrd: f64,
    /// κ = μ_AQRD / μ_AQS (NaN without pattern).
    pub kappa: f64,
    /// 𝔉(c) (NaN without pattern).
    pub pattern_variance: f64,
    /// 𝔉^AQS.
    pub pattern_variance_aqs: f64,
    /// Number of contacts of the configuration.
    pub contacts: usize,
    /// Number of rattlers (§2), left out of the Hessian.
    pub rattlers: usize,
    /// Iterations of all solves (CG, plus MINRES where CG fell short).
    pub cg_iterations: usize,
}

impl LinearResponse {
    /// Every modulus NaN (not computed, or the solve failed); counts zero.
    pub fn unavailable() -> Self {
        LinearResponse {
            mu_born: f64::NAN,
            mu_aqs: f64::NAN,
            mu_aqrd: f64::NAN,
            kappa: f64::NAN,
            pattern_variance: f64::NAN,
            pattern_variance_aqs: f64::NAN,
            ..Default::default()
        }
    }
}

/// Options of the CG solves.
#[derive(Debug, Clone, Copy)]
pub struct SolveOptions {
    /// CG stops when ‖r‖ ≤ rtol ‖b‖.
    pub rtol: f64,
    /// Iteration budget of each solve.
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
