//! The correlated driving field C_ξ and the pattern |c⟩ (docs/physics.md §7; the convention of
//! tests/data/FIXTURES.md §2, which reproduces the study's κ₀(ξ)).
//!
//! 1. Grid M × M with spacing h = L/M (M = round(L) by default), node (p h, q h), p along x.
//! 2. Spectrum S\[a,b\] = exp(−½ (k_a² + k_b²) s²), s = ξ/√2, k = 2πn/L with n the FFT frequency of
//!    index a (0, 1, …, ⌈M/2⌉−1, −⌊M/2⌋, …, −1); S\[0,0\] = 0. In the continuum this is the
//!    correlator exp(−r²/ξ²).
//! 3. White noise A\[a,b\] = √(S\[a,b\]/2) (g_re + i g_im), g iid N(0,1) for all M² entries, g_re
//!    drawn first (row-major a, b), then g_im; no Hermitian symmetry.
//! 4. C\[p,q\] = Σ_{a,b} A\[a,b\] exp(+2πi(ap + bq)/M) (unnormalized inverse DFT, rustfft);
//!    x component = Re C, y component = Im C: two independent real fields.
//! 5. Periodic bilinear interpolation at the particles' initial positions.
//! 6. Pattern: subtract the mean over all particles and normalize; then zero the rattlers of the
//!    initial state, subtract the non-rattler mean and normalize again, so ⟨c|c⟩ = 1.
//!
//! One seed fixes one white-noise realization; different ξ filter the same noise.

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use rustfft::num_complex::Complex64;
use rustfft::FftPlanner;

/// Complex white noise on the M × M grid (row-major [a·M + b]).
#[derive(Debug, Clone, PartialEq)]
pub struct WhiteNoise {
    /// The grid side M.
    pub m: usize,
    /// Real parts g_re, M² values.
    pub re: Vec<f64>,
    /// Imaginary parts g_im, M² values.
    pub im: Vec<f64>,
}

impl WhiteNoise {
    /// Draws g_re (all M² entries, row-major), then g_im, from `rng` (the field-noise stream).
    pub fn draw<R: Rng>(m: usize, rng: &mut R) -> WhiteNoise {
        let re = (0..m * m).map(|_| StandardNormal.sample(rng)).collect();
        let im = (0..m * m).map(|_| StandardNormal.sample(rng)).collect();
        WhiteNoise { m, re, im }
    }
}

/// FFT frequency index of array index a on M points (numpy.fft.fftfreq(M, 1/M)).
pub fn fft_frequency(a: usize, m: usize) -> f64 {
    let half = m.div_ceil(2);
    if a < half {
        a as f64
    } else {
        a as f64 - m as f64
    }
}

/// S\[a·M + b\] = exp(−½ (k_a² + k_b²) ξ²/2), S\[0\] = 0.
pub fn spectrum(m: usize, box_l: f64, xi: f64) -> Vec<f64> {
    // s = ξ/√2 squared as the reference does (bit-for-bit closer than ξ²/2).
    let s = xi / std::f64::consts::SQRT_2;
    let s2 = s * s;
    let k = |a: usize| 2.0 * std::f64::consts::PI * fft_frequency(a, m) / box_l;
    let mut out = vec![0.0; m * m];
    for a in 0..m {
        for b in 0..m {
            let (ka, kb) = (k(a), k(b));
            out[a * m + b] = (-0.5 * (ka * ka + kb * kb) * s2).exp();
        }
    }
    out[0] = 0.0;
    out
}

/// The grid size M of the field on a box of side L (§7): `[drive] field_grid`, or round(L) (at
/// least 4) when that setting is 0.
pub fn grid_size(setting: usize, box_l: f64) -> usize {
    if setting == 0 {
        (box_l.round() as usize).max(4)
    } else {
        setting
    }
}

/// The two grid components (Re C, Im C), row-major [p·M + q].
pub fn grid_field(noise: &WhiteNoise, spectrum: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let m = noise.m;
    let mut data: Vec<Complex64> = (0..m * m)
        .map(|k| {
            let amp = (spectrum[k] / 2.0).sqrt();
            Complex64::new(amp * noise.re[k], amp * noise.im[k])
        })
        .collect();
    let mut planner = FftPlanner::<f64>::new();
    let fft = planner.plan_fft_inverse(m);
    // Along b (contiguous rows), then along a (columns via a transposed copy).
    fft.process(&mut data);
    let mut col = vec![Complex64::new(0.0, 0.0); m * m];
    for a in 0..m {
        for b in 0..m {
            col[b * m + a] = data[a * m + b];
        }
    }
    fft.process(&mut col);
    let mut gx = vec![0.0; m * m];
    let mut gy = vec![0.0; m * m];
    for p in 0..m {
        for q in 0..m {
            let v = col[q * m + p];
            gx[p * m + q] = v.re;
            gy[p * m + q] = v.im;
        }
    }
    (gx, gy)
}

/// Periodic bilinear interpolation of a grid (row-major [p·M + q], node (p h, q h)) at (x, y).
pub fn interpolate(grid: &[f64], m: usize, box_l: f64, x: f64, y: f64) -> f64 {
    let h = box_l / m as f64;
    let u = x.rem_euclid(box_l) / h;
    let v = y.rem_euclid(box_l) / h;
    let (a0, b0) = (u.floor(), v.floor());
    let (fu, fv) = (u - a0, v - b0);
    let a0 = (a0 as usize) % m;
    let b0 = (b0 as usize) % m;
    let (a1, b1) = ((a0 + 1) % m, (b0 + 1) % m);
    (1.0 - fu) * (1.0 - fv) * grid[a0 * m + b0]
        + fu * (1.0 - fv) * grid[a1 * m + b0]
        + (1.0 - fu) * fv * grid[a0 * m + b1]
        + fu * fv * grid[a1 * m + b1]
}

/// The driving pattern |c⟩ as columns, ⟨c|c⟩ = 1.
#[derive(Debug, Clone, PartialEq)]
pub struct Pattern {
    /// x components c_x,i, one per particle.
    pub cx: Vec<f64>,
    /// y components c_y,i, one per particle.
    pub cy: Vec<f64>,
}

impl Pattern {
    /// Step 6 of the module docs from the raw interpolated field.
    pub fn from_raw(raw_x: &[f64], raw_y: &[f64], rattler: &[bool]) -> Pattern {
        let n = raw_x.len();
        let mut cx = raw_x.to_vec();
        let mut cy = raw_y.to_vec();
        let all = vec![true; n];
        remove_mean_and_normalize(&mut cx, &mut cy, &all);
        for i in 0..n {
            if rattler[i] {
                cx[i] = 0.0;
                cy[i] = 0.0;
            }
        }
        let keep: Vec<bool> = rattler.iter().map(|&r| !r).collect();
        remove_mean_and_normalize(&mut cx, &mut cy, &keep);
        Pattern { cx, cy }
    }

    /// The raw field of a configuration: interpolate the grid components at real positions.
    pub fn raw_field(
        gx: &[f64],
        gy: &[f64],
        m: usize,
        box_l: f64,
        positions: &[[f64; 2]],
    ) -> (Vec<f64>, Vec<f64>) {
        let rx = positions
            .iter()
            .map(|p| interpolate(gx, m, box_l, p[0], p[1]))
            .collect();
        let ry = positions
            .iter()
            .map(|p| interpolate(gy, m, box_l, p[0], p[1]))
            .collect();
        (rx, ry)
    }

    /// The whole chain for one configuration: noise → grid (for ξ) → field at the positions →
    /// pattern with the given rattlers removed.
    pub fn generate(
        noise: &WhiteNoise,
        box_l: f64,
        xi: f64,
        positions: &[[f64; 2]],
        rattler: &[bool],
    ) -> Pattern {
        let s = spectrum(noise.m, box_l, xi);
        let (gx, gy) = grid_field(noise, &s);
        let (rx, ry) = Self::raw_field(&gx, &gy, noise.m, box_l, positions);
        Self::from_raw(&rx, &ry, rattler)
    }

    /// ⟨c|c⟩.
    pub fn norm2(&self) -> f64 {
        self.cx.iter().chain(&self.cy).map(|v| v * v).sum()
    }

    /// Mean of c over the particles flagged in `over`.
    pub fn mean(&self, over: &[bool]) -> (f64, f64) {
        let mut s = (0.0, 0.0);
        let mut k = 0usize;
        for i in 0..self.cx.len() {
            if over[i] {
                s.0 += self.cx[i];
                s.1 += self.cy[i];
                k += 1;
            }
        }
        (s.0 / k.max(1) as f64, s.1 / k.max(1) as f64)
    }
}

/// Subtracts the mean over `over` (from those entries only) and normalizes the whole vector.
fn remove_mean_and_normalize(cx: &mut [f64], cy: &mut [f64], over: &[bool]) {
    let n = cx.len();
    let k = over.iter().filter(|&&b| b).count().max(1) as f64;
    let (mut mx, mut my) = (0.0, 0.0);
    for i in 0..n {
        if over[i] {
            mx += cx[i];
            my += cy[i];
        }
    }
    let (mx, my) = (mx / k, my / k);
    for i in 0..n {
        if over[i] {
            cx[i] -= mx;
            cy[i] -= my;
        }
    }
    let norm = cx
        .iter()
        .chain(cy.iter())
        .map(|v| v * v)
        .sum::<f64>()
        .sqrt();
    if norm > 0.0 {
        for v in cx.iter_mut().chain(cy.iter_mut()) {
            *v /= norm;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fft_frequencies_follow_numpy_layout() {
        let f: Vec<f64> = (0..5).map(|a| fft_frequency(a, 5)).collect();
        assert_eq!(f, vec![0.0, 1.0, 2.0, -2.0, -1.0]);
        let f: Vec<f64> = (0..4).map(|a| fft_frequency(a, 4)).collect();
        assert_eq!(f, vec![0.0, 1.0, -2.0, -1.0]);
    }

    /// The FFT equals the explicit double sum of step 4 (O(M⁴) check on a 7×7 grid).
    #[test]
    fn grid_field_equals_explicit_inverse_dft() {
        use rand::SeedableRng;
        let m = 7;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let noise = WhiteNoise::draw(m, &mut rng);
        let s = spectrum(m, 7.3, 2.0);
        let (gx, gy) = grid_field(&noise, &s);
        for p in 0..m {
            for q in 0..m {
                let mut acc = Complex64::new(0.0, 0.0);
                for a in 0..m {
                    for b in 0..m {
                        let amp = (s[a * m + b] / 2.0).sqrt();
                        let val =
                            Complex64::new(amp * noise.re[a * m + b], amp * noise.im[a * m + b]);
                        let ph = 2.0 * std::f64::consts::PI * ((a * p + b * q) as f64) / m as f64;
                        acc += val * Complex64::new(ph.cos(), ph.sin());
                    }
                }
                assert!(
                    (acc.re - gx[p * m + q]).abs() < 1e-12
                        && (acc.im - gy[p * m + q]).abs() < 1e-12
                );
            }
        }
    }

    #[test]
    fn interpolation_is_exact_on_nodes_and_linear_between() {
        let m = 4;
        let grid: Vec<f64> = (0..16).map(|k| k as f64).collect();
        let l = 8.0; // h = 2
        assert_eq!(interpolate(&grid, m, l, 2.0, 4.0), grid[4 + 2]);
        // Halfway between nodes (1,2) and (2,2) in x.
        assert!((interpolate(&grid, m, l, 3.0, 4.0) - 0.5 * (grid[6] + grid[10])).abs() < 1e-15);
        // Periodic wrap: x = L is node 0.
        assert!((interpolate(&grid, m, l, 8.0, 0.0) - grid[0]).abs() < 1e-15);
        assert!((interpolate(&grid, m, l, -1.0, 0.0) - 0.5 * (grid[12] + grid[0])).abs() < 1e-15);
    }
}
