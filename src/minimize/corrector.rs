//! The corrector of the branch (docs/physics.md §12): from the affinely driven state, preconditioned
//! nonlinear CG with the factor of the last verified minimum, to the continued minimum.
//!
//! With the factor of a verified minimum, C = M⁻¹ − w wᵀ/s (w = M⁻¹u; C = M⁻¹
//! without constraint) is the inverse of M on the constraint space, and it is positive definite
//! there whenever that state was a minimum. An elastic step is solved from the affinely driven
//! state by preconditioned nonlinear CG with C: the first iterate is the tangent predictor of
//! the branch, δx = H⁻¹F(x_affine) ≈ −H⁻¹Ξ Δγ (AQS; the constrained analogue for AQRD), the later
//! ones correct it. Every direction is a descent direction (Fᵀ C F > 0) and every line search
//! lowers the energy. The corrector gives up — the branch may have ended, and the driver follows
//! it in sub-steps or takes an event — when a direction has non-positive curvature, when max|F|
//! rises [`DIVERGENCE_RATIO`] above the lowest it has reached, when the relaxation energy
//! exceeds [`RELAXATION_ENERGY_FACTOR`] times the linear response's, or after
//! [`CORRECTOR_MAX_ITERATIONS`]. Whether the state it reaches is a minimum is not inferred from
//! the iteration: the driver factors every accepted state ([`super::stability`]).

use super::project_force;
use super::rattlers::{complete_step, rattler_blocks};
use super::stability::BranchFactor;
use crate::model::{ForceField, Packing};

/// The corrector diverges when max|F| rises more than this factor above the lowest value it has
/// reached. Nonlinear CG lowers the energy at every iteration but not max|F|, which can rise by
/// a factor 2–3 in one iteration on the way to convergence (a per-iteration bound of 2 failed
/// about one continued step in 40 at N = 2048).
pub const DIVERGENCE_RATIO: f64 = 10.0;
/// The relaxation energy U(x_a) − U(x) of the corrector's state may exceed that of its linear
/// response — the first iterate, the tangent (or secant) predictor with its length
/// line-searched — by at most this factor. An elastic step releases the energy ½ δxᵀHδx of
/// its linear response plus a correction of higher order in Δs, which the first iterate
/// captures up to the change of H within the step (a factor below 2 even next to a saddle-node,
/// where the soft mode dominates and the line search fixes its length); an event releases the
/// elastic energy stored over many steps, 10³–10⁵ times more (docs/physics.md §12). Energy,
/// not displacement: a nearly floppy mode (a particle about to become a rattler) lets the
/// minimum move far at no cost in energy, and moves of the branch along it are not events.
pub const RELAXATION_ENERGY_FACTOR: f64 = 4.0;
/// Corrector iterations per step (search directions; about one decade of max|F| each).
pub const CORRECTOR_MAX_ITERATIONS: usize = 24;

/// Why the corrector stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CorrectorStop {
    /// max|F| < ftol.
    Converged,
    /// The iteration budget ran out.
    Budget,
    /// A direction with non-positive curvature, or not a descent direction.
    Curvature,
    /// max|F| rose more than [`DIVERGENCE_RATIO`] above its lowest value, or a value is not
    /// finite.
    Divergence,
    /// The relaxation energy exceeded [`RELAXATION_ENERGY_FACTOR`] × the first step's.
    Reach,
}

/// How a corrector attempt ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Correction {
    /// Whether it reached max|F| < ftol.
    pub converged: bool,
    /// Why it stopped.
    pub stop: CorrectorStop,
    /// Force evaluations made.
    pub evaluations: u64,
    /// The largest ratio of max|F| to the lowest value before it (0 if no iteration was
    /// needed).
    pub worst_ratio: f64,
    /// Iterations (search directions) made.
    pub iterations: usize,
    /// The forces at the final positions.
    pub residual: super::Residual,
}

/// Interleaved ⟨F, d⟩ of the force columns and a 2N step.
fn force_dot(fx: &[f64], fy: &[f64], d: &[f64]) -> f64 {
    (0..fx.len())
        .map(|i| fx[i] * d[2 * i] + fy[i] * d[2 * i + 1])
        .sum()
}

/// How far the corrector may relax from the affine state x_a, in energy, and when it has
/// arrived (max|F| < ftol).
#[derive(Debug, Clone, Copy)]
pub struct Reach {
    /// Force tolerance of the converged state.
    pub ftol: f64,
    /// U(x_a).
    pub affine_energy: f64,
    /// Largest allowed relaxation energy U(x_a) − U(x); `None`: set from the first step,
    /// [`RELAXATION_ENERGY_FACTOR`] × its relaxation energy ([`Reach::set_from`]).
    pub allowed: Option<f64>,
}

impl Reach {
    /// The reach of a corrector from the affine state of energy `affine_energy`.
    pub fn new(ftol: f64, affine_energy: f64) -> Reach {
        Reach {
            ftol,
            affine_energy,
            allowed: None,
        }
    }

    /// Sets the allowed relaxation energy from a linear-response state of energy `energy`:
    /// [`RELAXATION_ENERGY_FACTOR`] × U(x_a) − U, and at least the rounding of the two energy
    /// sums (1e-12 of |U(x_a)|; `drive::step::ENERGY_ROUNDING`).
    pub fn set_from(&mut self, energy: f64) {
        let floor = 1e-12 * self.affine_energy.abs();
        let first = (self.affine_energy - energy).max(0.0);
        self.allowed = Some(RELAXATION_ENERGY_FACTOR * first + floor);
    }

    /// Whether a state of energy `energy` lies beyond the allowed relaxation (NaN does).
    fn exceeded_by(&self, energy: f64) -> bool {
        let drop = self.affine_energy - energy;
        drop.is_nan() || drop > self.allowed.unwrap_or(f64::INFINITY)
    }
}

/// The corrector (module doc) from `p`, whose (projected) forces are in (fx, fy) with max²
/// `fmax2`: preconditioned nonlinear conjugate gradients with C, Polak–Ribière⁺ directions and
/// a secant line search on the directional force. Stops converged at max|F| < ftol, or not
/// converged (with the reason) as soon as a direction has non-positive curvature, max|F| rises
/// more than [`DIVERGENCE_RATIO`] above its lowest value, a value is not finite, the relaxation
/// energy exceeds the
/// allowed reach, or the budget is spent; `p` is then left where the iteration stopped (the
/// caller restores it). `reach.allowed` is set on return.
pub fn correct(
    p: &mut Packing,
    ff: &mut ForceField,
    constraint: Option<(&[f64], &[f64])>,
    bf: &BranchFactor,
    forces: (&mut [f64], &mut [f64]),
    start: super::Residual,
    reach: &mut Reach,
) -> Correction {
    let (fx, fy) = forces;
    let ftol = reach.ftol;
    let n = p.n();
    let (mut fmax2, mut evaluation, mut fc) =
        (start.fmax2, start.evaluation, start.force_along_pattern);
    let mut out = Correction {
        converged: false,
        stop: CorrectorStop::Budget,
        evaluations: 0,
        worst_ratio: 0.0,
        iterations: 0,
        residual: start,
    };
    let mut precondition = Preconditioner::new(bf, constraint, n);
    let mut search = Directions::new(n);
    let mut lowest2 = fmax2;
    for it in 0..CORRECTOR_MAX_ITERATIONS {
        if fmax2 < ftol * ftol {
            break;
        }
        precondition.apply(p, ff, fx, fy, &mut search.z);
        let Some(g0) = search.next(it, fx, fy) else {
            out.stop = CorrectorStop::Curvature;
            return out;
        };
        let (trial, evaluations) =
            secant_search(p, ff, constraint, (&mut *fx, &mut *fy), &search.d, g0);
        out.evaluations += evaluations;
        let Some(r) = trial else {
            // Not positive curvature along a descent direction: not an elastic branch.
            out.stop = CorrectorStop::Curvature;
            return out;
        };
        let (m2, ev2, c2) = (r.fmax2, r.evaluation, r.force_along_pattern);
        let ratio = (m2 / lowest2).sqrt();
        lowest2 = lowest2.min(m2);
        if !(ev2.energy.is_finite() && ratio.is_finite()) || ratio > DIVERGENCE_RATIO {
            out.worst_ratio = if ratio.is_nan() { f64::INFINITY } else { ratio };
            out.stop = CorrectorStop::Divergence;
            return out;
        }
        if reach.allowed.is_none() {
            reach.set_from(ev2.energy); // the first step is the linear response
        }
        if reach.exceeded_by(ev2.energy) {
            out.stop = CorrectorStop::Reach; // beyond linear response: a plastic event
            return out;
        }
        out.worst_ratio = out.worst_ratio.max(ratio);
        out.iterations = it + 1;
        (fmax2, evaluation, fc) = (m2, ev2, c2);
    }
    out.converged = fmax2 < ftol * ftol;
    if out.converged {
        out.stop = CorrectorStop::Converged;
    }
    out.residual = super::Residual {
        fmax2,
        evaluation,
        force_along_pattern: fc,
    };
    out
}

/// z = C F (the preconditioned force) with the rattlers' own Newton steps, their blocks from
/// the current contacts. A rattler's equilibrium is degenerate (a one-contact rattler may sit
/// anywhere along its contact's tangent); its current-contact block has no component along
/// the degenerate directions, so the rattler never moves along them and its end point does
/// not depend on the solver's path. (Blocks of the factor's older state can have full rank
/// where the rattler has since lost a contact: they moved it along its tangent, differently
/// in every cycle — MSD 1e-13 … 1e-10 in a limit cycle.)
struct Preconditioner<'a> {
    bf: &'a BranchFactor,
    constraint: Option<(&'a [f64], &'a [f64])>,
    /// The factor's rattlers (particles outside its Hessian).
    rattler: Vec<bool>,
    /// F interleaved.
    b: Vec<f64>,
}

impl<'a> Preconditioner<'a> {
    fn new(
        bf: &'a BranchFactor,
        constraint: Option<(&'a [f64], &'a [f64])>,
        n: usize,
    ) -> Preconditioner<'a> {
        Preconditioner {
            bf,
            constraint,
            rattler: (0..n).map(|i| bf.holds_fixed(i)).collect(),
            b: vec![0.0; 2 * n],
        }
    }

    /// z = C F for the forces (fx, fy) at `p`.
    fn apply(&mut self, p: &Packing, ff: &mut ForceField, fx: &[f64], fy: &[f64], z: &mut [f64]) {
        let n = self.rattler.len();
        let b = &mut self.b;
        for i in 0..n {
            b[2 * i] = fx[i];
            b[2 * i + 1] = fy[i];
        }
        self.bf.apply(b, z);
        if self.bf.has_rattlers() {
            let contacts = ff.contacts_touching(p, &self.rattler);
            let blocks = rattler_blocks(ff.potential, &contacts, &self.rattler);
            complete_step(&blocks, fx, fy, self.constraint, z);
        }
    }
}

/// The corrector's search directions: Polak–Ribière⁺ on the preconditioned force z.
struct Directions {
    /// z = C F at the current point (set by the [`Preconditioner`]).
    z: Vec<f64>,
    /// The search direction.
    d: Vec<f64>,
    /// ⟨z, F⟩ of the last direction's start and the force there (for Polak–Ribière).
    zf_old: f64,
    fx_old: Vec<f64>,
    fy_old: Vec<f64>,
}

impl Directions {
    fn new(n: usize) -> Directions {
        Directions {
            z: vec![0.0; 2 * n],
            d: vec![0.0; 2 * n],
            zf_old: 0.0,
            fx_old: vec![0.0; n],
            fy_old: vec![0.0; n],
        }
    }

    /// The direction of iteration `it` from z and the forces (fx, fy): z at the first iteration
    /// and where the Polak–Ribière⁺ direction is not a descent direction. Returns g₀ = ⟨F, d⟩,
    /// or None where d or z is not a descent direction; keeps ⟨z, F⟩ and F for the next.
    fn next(&mut self, it: usize, fx: &[f64], fy: &[f64]) -> Option<f64> {
        let n = self.fx_old.len();
        let (z, d) = (&self.z, &mut self.d);
        let (fx_old, fy_old) = (&mut self.fx_old, &mut self.fy_old);
        let zf = force_dot(fx, fy, z);
        if it == 0 {
            d.copy_from_slice(z);
        } else {
            // β = max(0, ⟨z, F − F_old⟩ / ⟨z_old, F_old⟩).
            let zdf: f64 = (0..n)
                .map(|i| z[2 * i] * (fx[i] - fx_old[i]) + z[2 * i + 1] * (fy[i] - fy_old[i]))
                .sum();
            let beta = (zdf / self.zf_old).max(0.0);
            for k in 0..2 * n {
                d[k] = z[k] + beta * d[k];
            }
            let g = force_dot(fx, fy, d);
            if g.is_nan() || g <= 0.0 {
                d.copy_from_slice(z); // not a descent direction: restart
            }
        }
        let g0 = force_dot(fx, fy, d);
        if !(g0 > 0.0 && zf > 0.0) {
            return None;
        }
        self.zf_old = zf;
        fx_old.copy_from_slice(fx);
        fy_old.copy_from_slice(fy);
        Some(g0)
    }
}

/// Moves `p` by t·d (interleaved, real coordinates; the reduced frame follows).
pub(crate) fn move_by(p: &mut Packing, t: f64, d: &[f64]) {
    let n = p.n();
    let g = p.strain;
    for i in 0..n {
        let (dx, dy) = (t * d[2 * i], t * d[2 * i + 1]);
        p.sx[i] += dx - g * dy;
        p.sy[i] += dy;
    }
}

/// The line search along `d` from `p`, g₀ = ⟨F, d⟩: a trial unit step, then the secant
/// minimizer of the energy along d (the unit step itself where that is within 1e-3 of it).
/// Returns the residual at the new point, None where the curvature along d is not positive or
/// the trial not finite, and the force evaluations made.
fn secant_search(
    p: &mut Packing,
    ff: &mut ForceField,
    constraint: Option<(&[f64], &[f64])>,
    forces: (&mut [f64], &mut [f64]),
    d: &[f64],
    g0: f64,
) -> (Option<super::Residual>, u64) {
    let (fx, fy) = forces;
    let mut evaluations = 0u64;
    // Trial unit step, then the secant minimizer of the energy along d:
    // U(x + t d) ≈ U − t g₀ + ½ t² (g₀ − g₁), g = ⟨F, d⟩.
    let (sx0, sy0) = (p.sx.clone(), p.sy.clone());
    move_by(p, 1.0, d);
    let ev1 = ff.compute(p, fx, fy);
    evaluations += 1;
    let (m1, c1) = project_force(fx, fy, constraint);
    let g1 = force_dot(fx, fy, d);
    let curvature = g0 - g1;
    if !(curvature > 0.0 && ev1.energy.is_finite() && m1.is_finite()) {
        return (None, evaluations);
    }
    let t = g0 / curvature;
    let (m2, ev2, c2) = if (t - 1.0).abs() <= 1e-3 {
        (m1, ev1, c1)
    } else {
        p.sx.copy_from_slice(&sx0);
        p.sy.copy_from_slice(&sy0);
        move_by(p, t, d);
        let ev = ff.compute(p, fx, fy);
        evaluations += 1;
        let (m, c) = project_force(fx, fy, constraint);
        (m, ev, c)
    };
    let reached = super::Residual {
        fmax2: m2,
        evaluation: ev2,
        force_along_pattern: c2,
    };
    (Some(reached), evaluations)
}
