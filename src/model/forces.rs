//! Forces, energy, virial and contacts of a configuration (PHYSICS.md §2, §6), evaluated over
//! the Verlet list.
//!
//! With d = r_j − r_i the separation from i to j, r = |d|, σ = ρᵢ + ρⱼ, ε = 1 − r/σ:
//! U = (1/α) Σ_{i<j} ε^α Θ(ε); the force on i is Fᵢ = Σⱼ V'(r) d/r with V'(r) = −ε^(α−1)/σ
//! (repulsive: it points from j to i). The virial sums are T_ab L² = Σ V'(r) d_a d_b / r, so the
//! shear stress is σ = T_xy (= (1/L²) ∂U/∂γ, §6) and the pressure p = −(T_xx + T_yy)/2.

use super::neighbors::NeighborList;
use super::packing::Packing;
use super::potential::{Harmonic, Hertz, PairLaw, Potential, Power};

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
    pub i: usize,
    pub j: usize,
    pub dx: f64,
    pub dy: f64,
    pub r: f64,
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
    pub potential: Potential,
    pub list: NeighborList,
    evaluations: u64,
}

impl ForceField {
    pub fn new(potential: Potential, skin: f64) -> ForceField {
        ForceField {
            potential,
            list: NeighborList::new(skin),
            evaluations: 0,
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
            Potential::Hertz => kernel(Hertz, p, &self.list, fx, fy),
            Potential::Harmonic => kernel(Harmonic, p, &self.list, fx, fy),
            Potential::Power(a) => kernel(Power(a), p, &self.list, fx, fy),
        };
        if !p.is_finite() {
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
        self.list.ensure(p);
        let l = &self.list;
        let g = p.strain;
        let mut out = Vec::new();
        for i in 0..p.n() {
            for k in l.start[i] as usize..l.start[i + 1] as usize {
                let j = l.partner[k] as usize;
                let dsx = p.sx[j] - p.sx[i] + l.shift_x[k];
                let dsy = p.sy[j] - p.sy[i] + l.shift_y[k];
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

/// The pair loop, monomorphized per law. Branch-free in the contact test: ε is clamped at 0, so
/// listed non-contacts contribute exact zeros.
#[inline(never)]
fn kernel<L: PairLaw>(
    law: L,
    p: &Packing,
    list: &NeighborList,
    fx: &mut [f64],
    fy: &mut [f64],
) -> Evaluation {
    let n = p.n();
    let g = p.strain;
    let (sx, sy) = (&p.sx[..n], &p.sy[..n]);
    let fx = &mut fx[..n];
    let fy = &mut fy[..n];
    fx.fill(0.0);
    fy.fill(0.0);
    let start = &list.start[..n + 1];
    let partner = &list.partner[..];
    let shx = &list.shift_x[..partner.len()];
    let shy = &list.shift_y[..partner.len()];
    let inv_sigma = &list.inv_sigma[..partner.len()];
    let (mut energy, mut vxx, mut vxy, mut vyy) = (0.0, 0.0, 0.0, 0.0);
    let mut contacts = 0usize;
    for i in 0..n {
        let (xi, yi) = (sx[i], sy[i]);
        let (mut fxi, mut fyi) = (0.0, 0.0);
        let (a, b) = (start[i] as usize, start[i + 1] as usize);
        for k in a..b {
            let j = partner[k] as usize;
            let dsy = sy[j] - yi + shy[k];
            let dx = sx[j] - xi + shx[k] + g * dsy;
            let dy = dsy;
            let r2 = dx * dx + dy * dy;
            let r = r2.sqrt();
            let eps = (1.0 - r * inv_sigma[k]).max(0.0);
            contacts += (eps > 0.0) as usize;
            let (e, gg) = law.energy_and_g(eps);
            energy += e;
            // −V'(r)/r = g/(σ r); guard r = 0 (coincident centres, only in random starts).
            let w = gg * inv_sigma[k] / r.max(1e-300);
            let (ux, uy) = (w * dx, w * dy);
            fxi -= ux;
            fyi -= uy;
            fx[j] += ux;
            fy[j] += uy;
            vxx -= ux * dx;
            vxy -= ux * dy;
            vyy -= uy * dy;
        }
        fx[i] += fxi;
        fy[i] += fyi;
    }
    Evaluation {
        energy,
        virial_xx: vxx,
        virial_xy: vxy,
        virial_yy: vyy,
        contacts,
    }
}
