//! A sparse LDLᵀ factorization of the Hessian of one configuration, used as the preconditioner
//! of the Newton polish's CG at later configurations (`[minimizer] polish_factor`; see
//! `minimize::newton`).
//!
//! Block-Jacobi CG needs ≈ 55 iterations per decade on these packings (the condition number of
//! a 2D elastic network grows as (L/a)²). Between quasistatic steps the Hessian changes by a few
//! per cent plus the contacts that open or close, so the exact factor of an earlier Hessian H₀
//! makes M⁻¹H close to the identity with a few outlying eigenvalues: CG then needs ≈ 1 iteration
//! per decade right after the factorization and more as the state moves away; the caller
//! refactors when a solve gets slow.
//!
//! The factored matrix is M = H₀ (non-rattler rows and columns; PHYSICS.md §9 pair blocks) with
//! rattler dofs replaced by the mean diagonal entry d̄, plus δ d̄ I with δ = 1e-8 to lift the two
//! translations (M⁻¹ is only ever applied to translation-free vectors, and the result is projected
//! again, so δ only fixes the null space; it is far below the softest non-zero mode, λ/d̄ ≳ 1e-4).
//! Fill-reducing order: geometric nested dissection of
//! the contact graph (bisect at the median coordinate, alternating x and y; the separator is the
//! smaller of the two sides' boundary sets, numbered after both halves), both dofs of a particle
//! kept together. The matrix is assembled straight into CSC with `u32` indices; the numeric
//! LDLᵀ is `sprs-ldl` (Tim Davis's LDL: scalar code, no pivoting, a fixed operation order, hence
//! the same bits on every CPU); L is then kept in 2×2 blocks for the solves ([`HessianFactor`]).

use super::hessian::Hessian;
use super::Packing;
use sprs::{PermOwnedI, SymmetryCheck};
use sprs_ldl::LdlNumeric;

/// Relative shift δ of the factored matrix (see the module doc).
const SHIFT: f64 = 1e-8;
/// Nested dissection stops at parts of this many particles.
const LEAF: usize = 8;

/// The factor M = L D Lᵀ (in nested-dissection order) of a Hessian, stored for fast solves in
/// 2×2 blocks — the two dofs of a particle stay adjacent in the order, so L is block-sparse —
/// with one `u32` index per block and `f32` entries (the solves run in f64; a preconditioner
/// needs no more than single precision). Both triangular solves are then gathers of particle
/// pairs: a quarter of the index loads and 10 bytes per entry instead of 16 for f64 CSC plus
/// CSR (BENCHMARKS.md).
#[derive(Clone)]
pub struct HessianFactor {
    /// perm[k] = the original dof of position k.
    perm: Vec<u32>,
    /// The strictly lower blocks by block rows (for L y = x) ...
    rowptr: Vec<u32>,
    cols: Vec<u32>,
    rvals: Vec<[f32; 4]>,
    /// ... and by block columns (for Lᵀ v = w); a block is [L₀₀, L₀₁, L₁₀, L₁₁].
    colptr: Vec<u32>,
    rows: Vec<u32>,
    cvals: Vec<[f32; 4]>,
    /// L₁₀ of each diagonal block (its L₀₀ = L₁₁ = 1, L₀₁ = 0).
    ldiag: Vec<f64>,
    /// 1/D.
    dinv: Vec<f64>,
    nnz: usize,
}

impl std::fmt::Debug for HessianFactor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "HessianFactor {{ nnz(L): {}, blocks: {} }}",
            self.nnz,
            self.rows.len()
        )
    }
}

impl HessianFactor {
    /// Factors the Hessian `h` (its pair and diagonal blocks, rattlers as `h` has them) of the
    /// packing `p` (whose positions give the order). None if a pivot is not positive (the state
    /// is not a stable minimum, or the factorization failed): the caller falls back to
    /// block-Jacobi.
    pub fn new(h: &Hessian, p: &Packing) -> Option<HessianFactor> {
        Self::build(h, p, None)
    }

    /// The same with a given particle order (eliminated first → first) instead of the nested
    /// dissection: for tests and experiments.
    pub fn with_order(h: &Hessian, p: &Packing, order: &[usize]) -> Option<HessianFactor> {
        Self::build(h, p, Some(order))
    }

    fn build(h: &Hessian, p: &Packing, order: Option<&[usize]>) -> Option<HessianFactor> {
        let n = h.n;
        let (diag, active) = (&h.diag, &h.active);
        let np = h.pi.len();
        let mut adjacency = vec![Vec::new(); n];
        for k in 0..np {
            let (i, j) = (h.pi[k] as usize, h.pj[k] as usize);
            adjacency[i].push(j);
            adjacency[j].push(i);
        }
        let mean = diag
            .iter()
            .zip(active)
            .filter(|(_, &a)| a)
            .map(|(d, _)| d[0] + d[2])
            .sum::<f64>()
            / (2 * h.n_active.max(1)) as f64;
        if !(mean > 0.0 && mean.is_finite()) {
            return None;
        }
        // CSC of the 2N × 2N matrix, assembled per particle: its blocks sorted by neighbour, a
        // neighbour touched through two images summed into one block.
        let mut blocks: Vec<Vec<(usize, [f64; 3])>> = vec![Vec::new(); n];
        for k in 0..np {
            let (i, j) = (h.pi[k] as usize, h.pj[k] as usize);
            let block = [-h.kxx[k], -h.kxy[k], -h.kyy[k]];
            blocks[i].push((j, block));
            blocks[j].push((i, block));
        }
        let (mut indptr, mut indices, mut data) = (
            Vec::with_capacity(2 * n + 1),
            Vec::with_capacity(4 * n + 8 * np),
            Vec::with_capacity(4 * n + 8 * np),
        );
        indptr.push(0u32);
        for (i, list) in blocks.iter_mut().enumerate() {
            let [a, b, d] = if active[i] {
                diag[i]
            } else {
                [mean, 0.0, mean]
            };
            list.push((i, [a + SHIFT * mean, b, d + SHIFT * mean]));
            list.sort_unstable_by_key(|e| e.0);
            let mut merged: Vec<(usize, [f64; 3])> = Vec::with_capacity(list.len());
            for &(j, k) in list.iter() {
                match merged.last_mut() {
                    Some((lj, lk)) if *lj == j => {
                        for t in 0..3 {
                            lk[t] += k[t];
                        }
                    }
                    _ => merged.push((j, k)),
                }
            }
            for col in 0..2 {
                for &(j, [a, b, d]) in &merged {
                    let (upper, lower) = if col == 0 { (a, b) } else { (b, d) };
                    indices.push((2 * j) as u32);
                    data.push(upper);
                    indices.push((2 * j + 1) as u32);
                    data.push(lower);
                }
                indptr.push(indices.len() as u32);
            }
        }
        if let Some(o) = order {
            let mut seen = vec![false; n];
            if o.len() != n
                || !o
                    .iter()
                    .all(|&i| i < n && !std::mem::replace(&mut seen[i], true))
            {
                return None;
            }
        }
        let perm: Vec<usize> = match order {
            Some(o) => o.iter().flat_map(|&i| [2 * i, 2 * i + 1]).collect(),
            None => nested_dissection(&p.real_positions_wrapped(), &adjacency)
                .iter()
                .flat_map(|&i| [2 * i, 2 * i + 1])
                .collect(),
        };
        let mat = sprs::CsMatI::<f64, u32>::new_csc((2 * n, 2 * n), indptr, indices, data);
        let ldl = LdlNumeric::new_perm(
            mat.view(),
            PermOwnedI::new(perm.iter().map(|&k| k as u32).collect::<Vec<u32>>()),
            SymmetryCheck::DontCheckSymmetry,
        )
        .ok()?;
        if !ldl.d().iter().all(|&d| d > 0.0 && d.is_finite()) {
            return None;
        }
        let l = ldl.l();
        if !l.data().iter().all(|v| v.is_finite()) {
            return None;
        }
        let m = perm.len();
        let nb = m / 2;
        let indptr = l.indptr();
        let cp: Vec<usize> = indptr.raw_storage().iter().map(|&k| k as usize).collect();
        let li: Vec<usize> = l.indices().iter().map(|&k| k as usize).collect();
        let lv = l.data();
        // Block columns: merge the sorted row lists of columns 2k and 2k + 1.
        let mut ldiag = vec![0.0f64; nb];
        let (mut colptr, mut rows, mut cvals) = (vec![0u32], Vec::new(), Vec::<[f32; 4]>::new());
        for k in 0..nb {
            let (mut p, pe) = (cp[2 * k], cp[2 * k + 1]);
            let (mut q, qe) = (cp[2 * k + 1], cp[2 * k + 2]);
            if p < pe && li[p] == 2 * k + 1 {
                ldiag[k] = lv[p];
                p += 1;
            }
            while p < pe || q < qe {
                let bi = match (p < pe, q < qe) {
                    (true, true) => (li[p] / 2).min(li[q] / 2),
                    (true, false) => li[p] / 2,
                    _ => li[q] / 2,
                };
                let mut blk = [0.0f32; 4];
                while p < pe && li[p] / 2 == bi {
                    blk[2 * (li[p] % 2)] = lv[p] as f32;
                    p += 1;
                }
                while q < qe && li[q] / 2 == bi {
                    blk[2 * (li[q] % 2) + 1] = lv[q] as f32;
                    q += 1;
                }
                rows.push(bi as u32);
                cvals.push(blk);
            }
            colptr.push(rows.len() as u32);
        }
        Some(HessianFactor::from_block_columns(
            perm.iter().map(|&k| k as u32).collect(),
            colptr,
            rows,
            cvals,
            ldiag,
            ldl.d().iter().map(|&d| 1.0 / d).collect(),
            li.len(),
        ))
    }

    /// Completes the factor from its strictly lower blocks by block columns
    /// ([L₀₀, L₀₁, L₁₀, L₁₁] each, rows increasing): adds the copy by block rows for L y = x and
    /// transposes the column copy's blocks for Lᵀ v = w, so that one kernel does both solves.
    fn from_block_columns(
        perm: Vec<u32>,
        colptr: Vec<u32>,
        rows: Vec<u32>,
        mut cvals: Vec<[f32; 4]>,
        ldiag: Vec<f64>,
        dinv: Vec<f64>,
        nnz: usize,
    ) -> HessianFactor {
        let nb = ldiag.len();
        let mut rowptr = vec![0u32; nb + 1];
        for &i in &rows {
            rowptr[i as usize + 1] += 1;
        }
        for i in 0..nb {
            rowptr[i + 1] += rowptr[i];
        }
        let mut fill: Vec<u32> = rowptr[..nb].to_vec();
        let mut cols = vec![0u32; rows.len()];
        let mut rvals = vec![[0f32; 4]; rows.len()];
        for k in 0..nb {
            for e in colptr[k] as usize..colptr[k + 1] as usize {
                let i = rows[e] as usize;
                cols[fill[i] as usize] = k as u32;
                rvals[fill[i] as usize] = cvals[e];
                fill[i] += 1;
            }
        }
        for b in cvals.iter_mut() {
            b.swap(1, 2);
        }
        HessianFactor {
            perm,
            rowptr,
            cols,
            rvals,
            colptr,
            rows,
            cvals,
            ldiag,
            dinv,
            nnz,
        }
    }

    /// Entries of L below the diagonal.
    pub fn nnz(&self) -> usize {
        self.nnz
    }

    /// z = M⁻¹ r (interleaved 2N vectors): x = Pr, L y = x, D w = y, Lᵀ v = w, z = Pᵀ v. Every
    /// sum runs in a fixed order (see [`block_gather`]), so the result has the same bits on every
    /// machine; on AVX2 CPUs the same operations run four lanes wide.
    pub fn apply(&self, r: &[f64], z: &mut [f64]) {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU supports AVX2 (checked at run time).
                return unsafe { self.apply_avx2(r, z) };
            }
        }
        self.apply_body(r, z)
    }

    /// [`HessianFactor::apply_body`] compiled for AVX2: the same IEEE operations in the same
    /// order per lane (no FMA), so the bits are the baseline's.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn apply_avx2(&self, r: &[f64], z: &mut [f64]) {
        self.apply_body(r, z)
    }

    #[inline(always)]
    fn apply_body(&self, r: &[f64], z: &mut [f64]) {
        let m = self.perm.len();
        let nb = m / 2;
        let perm = &self.perm[..m];
        let mut x: Vec<f64> = perm.iter().map(|&k| r[k as usize]).collect();
        let (rowptr, cols, rvals) = (&self.rowptr[..nb + 1], &self.cols[..], &self.rvals[..]);
        for i in 0..nb {
            let (a, b) = (rowptr[i] as usize, rowptr[i + 1] as usize);
            let (s0, s1) = block_gather(&cols[a..b], &rvals[a..b], &x);
            let y0 = x[2 * i] - s0;
            x[2 * i] = y0;
            x[2 * i + 1] -= s1 + self.ldiag[i] * y0;
        }
        for (xj, d) in x.iter_mut().zip(&self.dinv[..m]) {
            *xj *= d;
        }
        let (colptr, rows, cvals) = (&self.colptr[..nb + 1], &self.rows[..], &self.cvals[..]);
        for k in (0..nb).rev() {
            let (a, b) = (colptr[k] as usize, colptr[k + 1] as usize);
            let (t0, t1) = block_gather(&rows[a..b], &cvals[a..b], &x);
            let x1 = x[2 * k + 1] - t1;
            x[2 * k + 1] = x1;
            x[2 * k] -= t0 + self.ldiag[k] * x1;
        }
        for (k, &v) in perm.iter().zip(&x) {
            z[*k as usize] = v;
        }
    }
}

/// Σ_b B_b x[idx_b] over 2×2 blocks B = [b₀₀, b₀₁, b₁₀, b₁₁] and particle pairs
/// x[idx] = (x[2 idx], x[2 idx + 1]), in lanes: block b adds (b₀₀u, b₀₁v, b₁₀u, b₁₁v) to the
/// four lanes of accumulator b mod 4 (one 4-wide multiply and add per block under AVX2), and at
/// the end row 0 = Σ over accumulators 0..4 of (lane 0 + lane 1), row 1 of (lane 2 + lane 3),
/// pairwise in a fixed order.
#[inline(always)]
fn block_gather(idx: &[u32], blocks: &[[f32; 4]], x: &[f64]) -> (f64, f64) {
    let n = idx.len().min(blocks.len());
    let (idx, blocks) = (&idx[..n], &blocks[..n]);
    let mut acc = [[0.0f64; 4]; 4];
    let n4 = n / 4 * 4;
    for (ic, bc) in idx[..n4].chunks_exact(4).zip(blocks[..n4].chunks_exact(4)) {
        for l in 0..4 {
            let j = 2 * ic[l] as usize;
            let (u, v) = (x[j], x[j + 1]);
            let xv = [u, v, u, v];
            let b = bc[l];
            for t in 0..4 {
                acc[l][t] += f64::from(b[t]) * xv[t];
            }
        }
    }
    for k in n4..n {
        let j = 2 * idx[k] as usize;
        let (u, v) = (x[j], x[j + 1]);
        let xv = [u, v, u, v];
        let b = blocks[k];
        for t in 0..4 {
            acc[k - n4][t] += f64::from(b[t]) * xv[t];
        }
    }
    let row = |p: usize| {
        ((acc[0][p] + acc[0][p + 1]) + (acc[1][p] + acc[1][p + 1]))
            + ((acc[2][p] + acc[2][p + 1]) + (acc[3][p] + acc[3][p + 1]))
    };
    (row(0), row(2))
}

/// Nested-dissection order of the particles (eliminated first → first).
pub fn nested_dissection(pos: &[[f64; 2]], adjacency: &[Vec<usize>]) -> Vec<usize> {
    let n = pos.len();
    let mut nodes: Vec<usize> = (0..n).collect();
    let mut side = vec![0u64; n];
    let mut stamp = 0u64;
    let mut out = Vec::with_capacity(n);
    dissect(
        &mut nodes, 0, pos, adjacency, &mut side, &mut stamp, &mut out,
    );
    out
}

fn dissect(
    nodes: &mut [usize],
    depth: u32,
    pos: &[[f64; 2]],
    adjacency: &[Vec<usize>],
    side: &mut [u64],
    stamp: &mut u64,
    out: &mut Vec<usize>,
) {
    if nodes.len() <= LEAF {
        out.extend_from_slice(nodes);
        return;
    }
    let axis = (depth % 2) as usize;
    // Ties broken by index: the order is a function of the positions only.
    nodes.sort_unstable_by(|&a, &b| pos[a][axis].total_cmp(&pos[b][axis]).then(a.cmp(&b)));
    let m = nodes.len() / 2;
    *stamp += 2;
    let (l, r) = (*stamp, *stamp + 1);
    for &i in &nodes[..m] {
        side[i] = l;
    }
    for &i in &nodes[m..] {
        side[i] = r;
    }
    let touches =
        |i: usize, other: u64, side: &[u64]| adjacency[i].iter().any(|&j| side[j] == other);
    let left_boundary = nodes[..m].iter().filter(|&&i| touches(i, r, side)).count();
    let right_boundary = nodes[m..].iter().filter(|&&i| touches(i, l, side)).count();
    // The separator: the boundary of the side with the smaller one.
    let (sep_side, other) = if left_boundary <= right_boundary {
        (l, r)
    } else {
        (r, l)
    };
    let mut left = Vec::with_capacity(m);
    let mut right = Vec::with_capacity(nodes.len() - m);
    let mut sep = Vec::new();
    for &i in nodes.iter() {
        if side[i] == sep_side && touches(i, other, side) {
            sep.push(i);
        } else if side[i] == l {
            left.push(i);
        } else {
            right.push(i);
        }
    }
    dissect(&mut left, depth + 1, pos, adjacency, side, stamp, out);
    dissect(&mut right, depth + 1, pos, adjacency, side, stamp, out);
    out.extend_from_slice(&sep);
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    /// A factor with random block structure and entries (nb particles), its blocks as the
    /// factorization stores them, and the dense L (unit lower triangular, permuted order).
    fn random_factor(nb: usize, seed: u64) -> (HessianFactor, Vec<Vec<f64>>) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let m = 2 * nb;
        let mut dense = vec![vec![0.0f64; m]; m];
        let mut ldiag = vec![0.0; nb];
        let (mut colptr, mut rows, mut cvals) = (vec![0u32], Vec::new(), Vec::new());
        for k in 0..nb {
            ldiag[k] = rng.random::<f64>() - 0.5;
            dense[2 * k + 1][2 * k] = ldiag[k];
            for i in k + 1..nb {
                if rng.random::<f64>() < 0.3 {
                    let b: [f32; 4] = std::array::from_fn(|_| rng.random::<f32>() - 0.5);
                    dense[2 * i][2 * k] = f64::from(b[0]);
                    dense[2 * i][2 * k + 1] = f64::from(b[1]);
                    dense[2 * i + 1][2 * k] = f64::from(b[2]);
                    dense[2 * i + 1][2 * k + 1] = f64::from(b[3]);
                    rows.push(i as u32);
                    cvals.push(b);
                }
            }
            colptr.push(rows.len() as u32);
        }
        let mut perm: Vec<u32> = (0..m as u32).collect();
        for i in (1..m).rev() {
            perm.swap(i, rng.random_range(0..=i));
        }
        let nnz = rows.len() * 4 + nb;
        let dinv = (0..m).map(|_| 0.5 + rng.random::<f64>()).collect();
        let f = HessianFactor::from_block_columns(perm, colptr, rows, cvals, ldiag, dinv, nnz);
        (f, dense)
    }

    /// apply = Pᵀ L⁻ᵀ D⁻¹ L⁻¹ P against dense forward and back substitution with the same L:
    /// agreement to 1e-12 relative (different summation orders only; the entries are O(1) and
    /// L is well conditioned at this size).
    #[test]
    fn block_solves_match_dense_substitution() {
        for (nb, seed) in [(1, 1), (7, 2), (40, 3)] {
            let (f, l) = random_factor(nb, seed);
            let m = 2 * nb;
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed + 100);
            let r: Vec<f64> = (0..m).map(|_| rng.random::<f64>() - 0.5).collect();
            let mut z = vec![0.0; m];
            f.apply(&r, &mut z);
            let mut x: Vec<f64> = f.perm.iter().map(|&k| r[k as usize]).collect();
            for i in 0..m {
                let s: f64 = (0..i).map(|k| l[i][k] * x[k]).sum();
                x[i] -= s;
            }
            for i in 0..m {
                x[i] *= f.dinv[i];
            }
            for i in (0..m).rev() {
                let s: f64 = (i + 1..m).map(|k| l[k][i] * x[k]).sum();
                x[i] -= s;
            }
            let mut want = vec![0.0; m];
            for (k, &p) in f.perm.iter().enumerate() {
                want[p as usize] = x[k];
            }
            let norm = want.iter().map(|v| v * v).sum::<f64>().sqrt();
            for k in 0..m {
                assert!(
                    (z[k] - want[k]).abs() <= 1e-12 * norm,
                    "nb {nb}, dof {k}: {} vs {}",
                    z[k],
                    want[k]
                );
            }
        }
    }

    /// The AVX2 build of the solves gives the baseline's bits (the same operations per lane).
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_solves_are_bit_identical_to_baseline() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            eprintln!("no AVX2 on this CPU: nothing to compare");
            return;
        }
        for (nb, seed) in [(3, 4), (50, 5), (123, 6)] {
            let (f, _) = random_factor(nb, seed);
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let r: Vec<f64> = (0..2 * nb).map(|_| rng.random::<f64>() - 0.5).collect();
            let (mut z1, mut z2) = (vec![0.0; 2 * nb], vec![0.0; 2 * nb]);
            f.apply_body(&r, &mut z1);
            // SAFETY: AVX2 checked above.
            unsafe { f.apply_avx2(&r, &mut z2) };
            for k in 0..2 * nb {
                assert_eq!(z1[k].to_bits(), z2[k].to_bits(), "nb {nb}, dof {k}");
            }
        }
    }
}
