//! Particles, the box and the Lees-Edwards frame (docs/physics.md §1, §3, §4).
//!
//! Positions are stored in reduced (shear-frame) coordinates s, with real positions
//! r = H s / L, H = [[L, γL], [0, L]], i.e. r = (s_x + γ s_y, s_y). An AQS strain step at fixed s
//! is then exactly the affine displacement x ← x + Δγ y of §6, and the Lees-Edwards image of the
//! box above is shifted by γL in x. Positions are not wrapped while a task runs (the neighbor
//! list records each pair's image); [`Packing::wrapped`] folds them into [0, L)² for output.

use rand::RngExt;

/// Radius of the small particles (unit diameter, §1).
pub const SMALL_RADIUS: f64 = 0.5;
/// Radius of the large particles (size ratio 1:1.4, §1).
pub const LARGE_RADIUS: f64 = 0.7;

/// Box side L = sqrt(N π (1 + 1.4²) / (8 φ)) (§1), so that Σ π ρᵢ² = φ L² for 50:50 radii 0.5, 0.7.
pub fn box_length(n: usize, phi: f64) -> f64 {
    (n as f64 * std::f64::consts::PI * (1.0 + 1.4 * 1.4) / (8.0 * phi)).sqrt()
}

/// Lees-Edwards minimum image of a reduced separation `ds = s_j − s_i` (§3): first
/// dy ← dy − L round(dy/L) (which moves the image by round(dy/L)·γL in x), then the real x
/// separation is folded by L. Returns the reduced separation of the chosen image; the real
/// separation (vector from i to j) is (ds_x + γ ds_y, ds_y).
#[inline]
pub fn min_image(dsx: f64, dsy: f64, l: f64, strain: f64) -> (f64, f64) {
    let dsy = dsy - l * (dsy / l).round();
    let rx = dsx + strain * dsy;
    let dsx = dsx - l * (rx / l).round();
    (dsx, dsy)
}

/// A configuration: box, strain and particles.
#[derive(Debug, Clone, PartialEq)]
pub struct Packing {
    /// Box side L.
    pub box_l: f64,
    /// Lees-Edwards strain γ (0 for AQRD).
    pub strain: f64,
    /// Reduced x coordinates s_x.
    pub sx: Vec<f64>,
    /// Reduced y coordinates s_y (= real y).
    pub sy: Vec<f64>,
    /// Radii ρᵢ.
    pub radius: Vec<f64>,
}

impl Packing {
    /// Number of particles.
    pub fn n(&self) -> usize {
        self.radius.len()
    }

    /// The study's radii: the first N/2 small (0.5), the last N/2 large (0.7). The assignment is
    /// fixed rather than drawn: positions are iid uniform, so which half is small carries no
    /// information, and the fixtures use the same rule.
    pub fn bidisperse_radii(n: usize) -> Vec<f64> {
        (0..n)
            .map(|i| {
                if i < n / 2 {
                    SMALL_RADIUS
                } else {
                    LARGE_RADIUS
                }
            })
            .collect()
    }

    /// Uniform random positions in the box at γ = 0 (the infinite-temperature state of §4).
    /// Draw order: x₀, y₀, x₁, y₁, … from the packing stream, each `random::<f64>()·L`.
    pub fn random<R: rand::Rng>(n: usize, phi: f64, rng: &mut R) -> Packing {
        let box_l = box_length(n, phi);
        let mut sx = Vec::with_capacity(n);
        let mut sy = Vec::with_capacity(n);
        for _ in 0..n {
            sx.push(rng.random::<f64>() * box_l);
            sy.push(rng.random::<f64>() * box_l);
        }
        Packing {
            box_l,
            strain: 0.0,
            sx,
            sy,
            radius: Self::bidisperse_radii(n),
        }
    }

    /// Real position of particle i, r = (s_x + γ s_y, s_y) (not wrapped).
    #[inline]
    pub fn real_position(&self, i: usize) -> (f64, f64) {
        (self.sx[i] + self.strain * self.sy[i], self.sy[i])
    }

    /// Real minimum-image separation vector from i to j (§3).
    #[inline]
    pub fn separation(&self, i: usize, j: usize) -> (f64, f64) {
        let (dsx, dsy) = min_image(
            self.sx[j] - self.sx[i],
            self.sy[j] - self.sy[i],
            self.box_l,
            self.strain,
        );
        (dsx + self.strain * dsy, dsy)
    }

    /// Moves particle i by a real displacement (dx, dy): s_x += dx − γ dy, s_y += dy.
    #[inline]
    pub fn displace_real(&mut self, i: usize, dx: f64, dy: f64) {
        self.sx[i] += dx - self.strain * dy;
        self.sy[i] += dy;
    }

    /// A copy with reduced positions folded into [0, L)² (same physical state).
    pub fn wrapped(&self) -> Packing {
        let l = self.box_l;
        let wrap = |v: f64| {
            let w = v - l * (v / l).floor();
            // floor can return L itself for tiny negative v through rounding.
            if w >= l {
                w - l
            } else {
                w
            }
        };
        Packing {
            box_l: l,
            strain: self.strain,
            sx: self.sx.iter().map(|&v| wrap(v)).collect(),
            sy: self.sy.iter().map(|&v| wrap(v)).collect(),
            radius: self.radius.clone(),
        }
    }

    /// Real positions, wrapped into the primary box: x ∈ [0, L) after the Lees-Edwards shift.
    pub fn real_positions_wrapped(&self) -> Vec<[f64; 2]> {
        let w = self.wrapped();
        let l = self.box_l;
        (0..self.n())
            .map(|i| {
                let (x, y) = w.real_position(i);
                let x = x - l * (x / l).floor();
                [if x >= l { x - l } else { x }, y]
            })
            .collect()
    }

    /// Packing fraction Σ π ρᵢ² / L².
    pub fn packing_fraction(&self) -> f64 {
        self.radius
            .iter()
            .map(|r| std::f64::consts::PI * r * r)
            .sum::<f64>()
            / (self.box_l * self.box_l)
    }

    /// True if every coordinate is finite.
    pub fn is_finite(&self) -> bool {
        self.sx.iter().chain(self.sy.iter()).all(|v| v.is_finite()) && self.strain.is_finite()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_length_matches_fixture_values() {
        // Values from shared/data/README.md §1 (computed independently in numpy).
        assert!((box_length(64, 0.95) - 8.849199430754728).abs() < 1e-14);
        assert!((box_length(256, 0.95) - 17.698398861509457).abs() < 1e-14);
        assert!((box_length(2048, 0.95) - 50.05863140447043).abs() < 1e-13);
    }

    #[test]
    fn packing_fraction_is_phi() {
        let p = Packing {
            box_l: box_length(100, 0.9),
            strain: 0.0,
            sx: vec![0.0; 100],
            sy: vec![0.0; 100],
            radius: Packing::bidisperse_radii(100),
        };
        assert!((p.packing_fraction() - 0.9).abs() < 1e-14);
    }

    #[test]
    fn min_image_picks_lees_edwards_shifted_image() {
        let l = 10.0;
        // j sits just across the top boundary: reduced dy = 9.5 → image at dy = −0.5,
        // shifted by −γL in x.
        let (dsx, dsy) = min_image(0.2, 9.5, l, 0.3);
        assert!((dsy + 0.5).abs() < 1e-15);
        let rx = dsx + 0.3 * dsy;
        assert!((rx - (0.2 - 0.15)).abs() < 1e-14);
    }
}
