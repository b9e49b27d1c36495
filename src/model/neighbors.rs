//! Neighbor search that knows Lees-Edwards (docs/physics.md §3): a cell list finds candidate pairs, a
//! Verlet list with skin keeps them, and a displacement-plus-strain criterion decides rebuilds.
//!
//! * Half list in CSR form: for each i, the partners j > i (and, in tiny boxes, further images)
//!   with the reduced image shift that was the Lees-Edwards minimum image at build time. Between
//!   builds the force loop needs no rounding: ds = s_j − s_i + shift, r = (ds_x + γ ds_y, ds_y).
//! * Cells live in the reduced frame of the equivalent strain γ' = γ − round(γ) ∈ [−½, ½] (the
//!   image lattice at γ and γ' is the same). A pair at real distance ≤ R has
//!   |Δs'_y| ≤ R and |Δs'_x| ≤ R √(1+γ'²), so cells of at least that width and a 3×3 stencil
//!   find every pair, at any γ. With fewer than 3 cells per side the list is built by brute force
//!   over all pairs and all images within reach, so even N = 4 boxes are exact.
//! * Rebuild rule: a pair outside the list at build (|r| ≥ σᵢⱼ + skin at γ₀) can reach contact
//!   only if 2 d_max (1 + |Δγ|) + |Δγ| σ_max ≥ skin, where d_max is the largest real
//!   displacement since the build and Δγ = γ − γ₀ (the strain moves a pair at height Δy by
//!   Δγ·Δy in x, and only pairs with |Δy| < σ_max + 2 d_max can touch). The list is rebuilt as
//!   soon as that bound reaches the skin.

use super::packing::{min_image, Packing};
use crate::avx2::avx2_or;
// NaN-sticky: `f64::max` would drop a NaN and hide a diverged coordinate from the rebuild rule.
use super::sums::max_sticky as sticky_max;

/// max_i |r_i − r_i(build)|² in the real frame at the current strain (NaN if any coordinate is
/// NaN). Four independent lanes so the loop vectorizes (it runs before every force evaluation);
/// a maximum does not depend on the order it is taken in, so the lanes change no result.
fn max_displacement2(p: &Packing, ref_sx: &[f64], ref_sy: &[f64]) -> f64 {
    avx2_or!(
        max_displacement2_avx2(p, ref_sx, ref_sy),
        max_displacement2_body(p, ref_sx, ref_sy)
    )
}

/// [`max_displacement2_body`] compiled for AVX2 (a maximum: the same value in any build).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn max_displacement2_avx2(p: &Packing, ref_sx: &[f64], ref_sy: &[f64]) -> f64 {
    max_displacement2_body(p, ref_sx, ref_sy)
}

#[inline(always)]
fn max_displacement2_body(p: &Packing, ref_sx: &[f64], ref_sy: &[f64]) -> f64 {
    let n = p.n();
    let g = p.strain;
    let (sx, sy, rx, ry) = (&p.sx[..n], &p.sy[..n], &ref_sx[..n], &ref_sy[..n]);
    let d2 = |x: f64, y: f64, x0: f64, y0: f64| {
        let dsx = x - x0;
        let dsy = y - y0;
        let dx = dsx + g * dsy;
        dx * dx + dsy * dsy
    };
    let mut lanes = [0.0f64; 4];
    let chunks = sx
        .chunks_exact(4)
        .zip(sy.chunks_exact(4))
        .zip(rx.chunks_exact(4).zip(ry.chunks_exact(4)));
    for ((x, y), (x0, y0)) in chunks {
        for l in 0..4 {
            lanes[l] = sticky_max(lanes[l], d2(x[l], y[l], x0[l], y0[l]));
        }
    }
    let mut m = lanes.iter().fold(0.0f64, |acc, &x| sticky_max(acc, x));
    for i in n / 4 * 4..n {
        m = sticky_max(m, d2(sx[i], sy[i], rx[i], ry[i]));
    }
    m
}

/// Verlet list with Lees-Edwards images.
#[derive(Debug, Clone)]
pub struct NeighborList {
    skin: f64,
    /// CSR offsets: pairs of i are `start[i]..start[i+1]`.
    start: Vec<u32>,
    /// Partner index j of each pair.
    partner: Vec<u32>,
    /// Reduced image shift (x, y) of each pair (multiples of L).
    shift: Vec<[f64; 2]>,
    /// 1/σᵢⱼ of each pair.
    inv_sigma: Vec<f64>,
    /// The i of each pair (the CSR row it belongs to), for the flat force loop.
    owner: Vec<u32>,
    ref_sx: Vec<f64>,
    ref_sy: Vec<f64>,
    ref_strain: f64,
    ref_box: f64,
    sigma_max: f64,
    builds: u64,
    valid: bool,
    /// The particle count the list was built for (every index is below it).
    built_n: usize,
    /// Whether the positions at the last build were all finite.
    finite: bool,
    // Scratch for the cell sort (kept to avoid allocation on rebuild).
    cell_of: Vec<u32>,
    cell_start: Vec<u32>,
    cell_members: Vec<u32>,
}

impl NeighborList {
    /// An empty list with the given skin; built on first use.
    pub fn new(skin: f64) -> NeighborList {
        NeighborList {
            skin,
            start: Vec::new(),
            partner: Vec::new(),
            shift: Vec::new(),
            inv_sigma: Vec::new(),
            owner: Vec::new(),
            ref_sx: Vec::new(),
            ref_sy: Vec::new(),
            ref_strain: 0.0,
            ref_box: 0.0,
            sigma_max: 0.0,
            builds: 0,
            valid: false,
            built_n: 0,
            finite: true,
            cell_of: Vec::new(),
            cell_start: Vec::new(),
            cell_members: Vec::new(),
        }
    }

    /// The Verlet skin.
    pub fn skin(&self) -> f64 {
        self.skin
    }

    /// Whether the positions were finite at the last build (non-finite ones always trigger one).
    pub fn finite(&self) -> bool {
        self.finite
    }

    /// True if every listed index (owner and partner) is below `n`: the list was built for
    /// `n` particles (O(1): the indices were checked against that count when the list was built).
    pub(crate) fn indices_below(&self, n: usize) -> bool {
        self.built_n == n || self.partner.is_empty()
    }

    /// CSR offsets: the pairs of i are `start()[i]..start()[i + 1]`.
    #[inline]
    pub fn start(&self) -> &[u32] {
        &self.start
    }

    /// Partner index j of each pair.
    #[inline]
    pub fn partner(&self) -> &[u32] {
        &self.partner
    }

    /// Reduced image shift (x, y) of each pair (multiples of L).
    #[inline]
    pub fn shift(&self) -> &[[f64; 2]] {
        &self.shift
    }

    /// 1/σᵢⱼ of each pair.
    #[inline]
    pub fn inv_sigma(&self) -> &[f64] {
        &self.inv_sigma
    }

    /// The i of each pair (its CSR row).
    #[inline]
    pub fn owner(&self) -> &[u32] {
        &self.owner
    }

    /// Number of builds so far.
    pub fn builds(&self) -> u64 {
        self.builds
    }

    /// Number of listed pairs.
    pub fn len(&self) -> usize {
        self.partner.len()
    }

    /// True if no pair is listed.
    pub fn is_empty(&self) -> bool {
        self.partner.is_empty()
    }

    /// True if the displacement-plus-strain bound (module docs) reached the skin.
    pub fn needs_rebuild(&self, p: &Packing) -> bool {
        if !self.valid || p.n() != self.ref_sx.len() || p.box_l != self.ref_box {
            return true;
        }
        let d2max = max_displacement2(p, &self.ref_sx, &self.ref_sy);
        let g = p.strain;
        let dg = (g - self.ref_strain).abs();
        let bound = 2.0 * d2max.sqrt() * (1.0 + dg) + dg * self.sigma_max;
        // NaN positions make the bound NaN: rebuild (and let the force loop report non-finite).
        bound >= self.skin || bound.is_nan()
    }

    /// Rebuilds if needed; returns true if it rebuilt.
    pub fn ensure(&mut self, p: &Packing) -> bool {
        if self.needs_rebuild(p) {
            self.build(p);
            true
        } else {
            false
        }
    }

    /// Builds the list for the current positions and strain.
    pub fn build(&mut self, p: &Packing) {
        let n = p.n();
        let l = p.box_l;
        let rmax = super::sums::sticky_max(p.radius.iter().copied());
        self.sigma_max = 2.0 * rmax;
        let reach = self.sigma_max + self.skin;
        let g = p.strain;
        let k = g.round();
        let gp = g - k;
        let mx = (l / (reach * (1.0 + gp * gp).sqrt())).floor() as usize;
        let my = (l / reach).floor() as usize;

        self.start.clear();
        self.partner.clear();
        self.shift.clear();
        self.inv_sigma.clear();
        self.start.reserve(n + 1);

        self.finite = p.is_finite();
        if !self.finite {
            // Nothing sensible to list; the force evaluation reports the non-finite state.
            self.start.resize(n + 1, 0);
        } else if mx >= 3 && my >= 3 {
            self.build_cells_dispatch(p, mx, my, k);
        } else {
            self.build_brute_force(p);
        }

        self.owner.clear();
        for i in 0..n {
            let len = (self.start[i + 1] - self.start[i]) as usize;
            self.owner.extend(std::iter::repeat_n(i as u32, len));
        }
        self.ref_sx.clear();
        self.ref_sx.extend_from_slice(&p.sx);
        self.ref_sy.clear();
        self.ref_sy.extend_from_slice(&p.sy);
        self.ref_strain = g;
        self.ref_box = l;
        // Every index is below n by construction (cell members and CSR rows of this packing);
        // the force kernel's unchecked indexing relies on it through `indices_below`.
        debug_assert!(self
            .partner
            .iter()
            .chain(&self.owner)
            .all(|&j| (j as usize) < n));
        self.built_n = n;
        self.builds += 1;
        self.valid = true;
    }

    /// [`Self::build_cells`], compiled for AVX2 where the CPU has it: the minimum-image rounding
    /// becomes an inline instruction instead of a libm call (rounding is exact, so the list is
    /// the same either way).
    fn build_cells_dispatch(&mut self, p: &Packing, mx: usize, my: usize, k: f64) {
        avx2_or!(
            self.build_cells_avx2(p, mx, my, k),
            self.build_cells(p, mx, my, k)
        )
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn build_cells_avx2(&mut self, p: &Packing, mx: usize, my: usize, k: f64) {
        self.build_cells(p, mx, my, k)
    }

    #[inline(always)]
    fn build_cells(&mut self, p: &Packing, mx: usize, my: usize, k: f64) {
        let n = p.n();
        let l = p.box_l;
        let g = p.strain;
        let skin = self.skin;
        let ncell = mx * my;
        let wrap = |v: f64| {
            let w = v - l * (v / l).floor();
            if w >= l {
                0.0
            } else {
                w
            }
        };
        self.cell_of.resize(n, 0);
        self.cell_start.clear();
        self.cell_start.resize(ncell + 1, 0);
        for i in 0..n {
            // Position in the frame of γ' = γ − k: s'_x = s_x + k s_y.
            let xp = wrap(p.sx[i] + k * p.sy[i]);
            let yp = wrap(p.sy[i]);
            let cx = ((xp / l * mx as f64) as usize).min(mx - 1);
            let cy = ((yp / l * my as f64) as usize).min(my - 1);
            let c = cy * mx + cx;
            self.cell_of[i] = c as u32;
            self.cell_start[c + 1] += 1;
        }
        for c in 0..ncell {
            self.cell_start[c + 1] += self.cell_start[c];
        }
        self.cell_members.resize(n, 0);
        let mut fill: Vec<u32> = self.cell_start[..ncell].to_vec();
        for i in 0..n {
            let c = self.cell_of[i] as usize;
            self.cell_members[fill[c] as usize] = i as u32;
            fill[c] += 1;
        }
        // The 3 × 3 cells around cell c (periodic), in the order rows cy − 1, cy, cy + 1 and
        // within a row columns cx − 1, cx, cx + 1; without integer division (mx, my ≥ 3).
        let stencil = |c: usize| {
            let (cy, cx) = (c / mx, c - (c / mx) * mx);
            let prev = |v: usize, m: usize| if v == 0 { m - 1 } else { v - 1 };
            let next = |v: usize, m: usize| if v + 1 == m { 0 } else { v + 1 };
            let cols = [prev(cx, mx), cx, next(cx, mx)];
            let rows = [prev(cy, my), cy, next(cy, my)];
            let mut out = [0usize; 9];
            for (r, &y) in rows.iter().enumerate() {
                for (q, &x) in cols.iter().enumerate() {
                    out[3 * r + q] = y * mx + x;
                }
            }
            out
        };
        let size = |c: usize| (self.cell_start[c + 1] - self.cell_start[c]) as usize;
        let bound: usize = (0..ncell)
            .map(|c| size(c) * stencil(c).into_iter().map(size).sum::<usize>())
            .sum();
        self.partner.resize(bound, 0);
        self.shift.resize(bound, [0.0; 2]);
        let (partner, shift) = (&mut self.partner[..], &mut self.shift[..]);
        let (sx, sy, radius) = (&p.sx[..n], &p.sy[..n], &p.radius[..n]);
        // Minimum image as in `min_image`, with 1/L multiplied instead of L divided: the two
        // ratios differ by an ulp at most, which changes a rounding only within an ulp of a
        // half-integer, i.e. for separations near L/2 > the cut-off: the listed pairs and their
        // shifts are the same bits.
        let inv_l = 1.0 / l;
        // Rows in the order of i; partners in stencil order, ascending within a cell (members
        // were filled in index order, so j > i is a suffix of each cell). The distance test is
        // branch-free: every candidate is written at the end of the list and kept by advancing
        // the length (about half the candidates are kept, a branch would mispredict often), in
        // buffers sized for every candidate up front.
        self.start.push(0);
        let mut len = 0usize;
        for i in 0..n {
            let (xi, yi, ri) = (sx[i], sy[i], radius[i]);
            for nc in stencil(self.cell_of[i] as usize) {
                let (a, b) = (
                    self.cell_start[nc] as usize,
                    self.cell_start[nc + 1] as usize,
                );
                let members = &self.cell_members[a..b];
                let below = members.iter().filter(|&&m| m as usize <= i).count();
                for &jj in &members[below..] {
                    let j = jj as usize;
                    let (dsx0, dsy0) = (sx[j] - xi, sy[j] - yi);
                    let dsy = dsy0 - l * (dsy0 * inv_l).round();
                    let rx0 = dsx0 + g * dsy;
                    let dsx = dsx0 - l * (rx0 * inv_l).round();
                    let rx = dsx + g * dsy;
                    let cut = ri + radius[j] + skin;
                    partner[len] = jj;
                    shift[len] = [dsx - dsx0, dsy - dsy0];
                    len += (rx * rx + dsy * dsy < cut * cut) as usize;
                }
            }
            self.start.push(len as u32);
        }
        self.partner.truncate(len);
        self.shift.truncate(len);
        for i in 0..n {
            let ri = p.radius[i];
            for k in self.start[i] as usize..self.start[i + 1] as usize {
                let sigma = ri + p.radius[self.partner[k] as usize];
                self.inv_sigma.push(1.0 / sigma);
            }
        }
    }

    /// All pairs i ≤ j and all images within reach (exact in boxes of any size).
    fn build_brute_force(&mut self, p: &Packing) {
        let n = p.n();
        let l = p.box_l;
        let g = p.strain;
        let reach = self.sigma_max + self.skin;
        let kmax = ((reach * (1.0 + g.abs())) / l).ceil() as i64 + 1;
        self.start.push(0);
        for i in 0..n {
            for j in i..n {
                let sigma = p.radius[i] + p.radius[j];
                let cut = sigma + self.skin;
                let (dsx0, dsy0) = (p.sx[j] - p.sx[i], p.sy[j] - p.sy[i]);
                // Centre the image search on the Lees-Edwards minimum image.
                let (cx, cy) = min_image(dsx0, dsy0, l, g);
                for ny in -kmax..=kmax {
                    for nx in -kmax..=kmax {
                        if i == j && (ny < 0 || (ny == 0 && nx <= 0)) {
                            // Self-images: count each unordered image pair once, skip n = 0.
                            continue;
                        }
                        let dsx = cx + nx as f64 * l;
                        let dsy = cy + ny as f64 * l;
                        let rx = dsx + g * dsy;
                        if rx * rx + dsy * dsy < cut * cut {
                            self.partner.push(j as u32);
                            self.shift.push([dsx - dsx0, dsy - dsy0]);
                            self.inv_sigma.push(1.0 / sigma);
                        }
                    }
                }
            }
            self.start.push(self.partner.len() as u32);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    /// The AVX2 build of the rebuild rule's displacement maximum equals the baseline build's and
    /// the plain maximum over the particles, for lengths with and without a remainder, at a
    /// strain; a NaN coordinate makes it NaN in both (the rule must see a diverged state).
    #[test]
    fn displacement_maximum_is_the_same_in_both_builds() {
        #[cfg(target_arch = "x86_64")]
        {
            if !std::arch::is_x86_feature_detected!("avx2") {
                return;
            }
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
            for n in [1usize, 3, 4, 9, 2048] {
                let mut p = Packing::random(n.max(2), 0.9, &mut rng);
                p.sx.truncate(n);
                p.sy.truncate(n);
                p.radius.truncate(n);
                p.strain = 0.021;
                let rx: Vec<f64> = p.sx.iter().map(|v| v + 0.1 * rng.random::<f64>()).collect();
                let ry: Vec<f64> = p.sy.iter().map(|v| v - 0.1 * rng.random::<f64>()).collect();
                let plain = (0..n)
                    .map(|i| {
                        let (dsx, dsy) = (p.sx[i] - rx[i], p.sy[i] - ry[i]);
                        let dx = dsx + p.strain * dsy;
                        dx * dx + dsy * dsy
                    })
                    .fold(0.0f64, f64::max);
                let base = max_displacement2_body(&p, &rx, &ry);
                // SAFETY: AVX2 checked above.
                let fast = unsafe { max_displacement2_avx2(&p, &rx, &ry) };
                assert_eq!(base.to_bits(), plain.to_bits(), "n {n}");
                assert_eq!(fast.to_bits(), plain.to_bits(), "n {n}");
                p.sy[n - 1] = f64::NAN;
                // SAFETY: AVX2 checked above.
                let nan = unsafe { max_displacement2_avx2(&p, &rx, &ry) };
                assert!(nan.is_nan() && max_displacement2_body(&p, &rx, &ry).is_nan());
            }
        }
    }
}
