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
//! The factored matrix is M = H₀ (non-rattler rows and columns; docs/physics.md §9 pair blocks) with
//! rattler dofs replaced by the mean diagonal entry d̄, plus δ d̄ I with δ = 1e-8 to lift the two
//! translations (M⁻¹ is only ever applied to translation-free vectors, and the result is projected
//! again, so δ only fixes the null space; it is far below the softest non-zero mode, λ/d̄ ≳ 1e-4).
//! Fill-reducing order: geometric nested dissection of
//! the contact graph (bisect at the median coordinate, alternating x and y; the separator is the
//! smaller of the two sides' boundary sets, numbered after both halves), both dofs of a particle
//! kept together. The factorization (`block_ldl`) is Tim Davis's up-looking LDL run on the
//! particles' 2×2 blocks (no pivoting, a fixed operation order, no FMA, hence the same bits on
//! every CPU; checked against `sprs-ldl`'s scalar LDL in the unit tests), and L is kept in 2×2
//! blocks for the solves ([`HessianFactor`]). What decides stability is computed in f64 during
//! the factorization: the inertia (the signs of D) and, for an AQRD constraint u, the bordered
//! form uᵀM⁻¹u ([`HessianFactor::bordered`]); the stored L is f32, enough for a preconditioner
//! but not for uᵀM⁻¹u near a singular M (docs/physics.md §12).

use crate::avx2::avx2_or;
use crate::model::hessian::Hessian;
use crate::model::Packing;

/// Relative shift δ of the factored matrix (see the module doc).
const SHIFT: f64 = 1e-8;
/// Pivots of magnitude ≤ this × the mean diagonal entry make the matrix numerically singular
/// (no inertia can be read off, and the solves would amplify rounding by more than 1e13).
const PIVOT_FLOOR: f64 = 1e-13;
/// Nested dissection stops at parts of this many particles.
const LEAF: usize = 8;

/// A kept order fills L by at most this factor over the fill it gave when it was computed.
pub const REORDER_FILL: f64 = 1.05;

/// The nested-dissection order of an earlier factorization, kept for the next ones. Any order
/// factors any pattern; the contact network changes little between quasistatic steps, so the
/// order of an earlier state fills L about as little as its own, and computing it is a sixth of
/// a factorization at N = 2048. It is recomputed once the fill has grown by [`REORDER_FILL`].
/// The order is a function of the states factored, so the factors, like every result, depend
/// only on the task.
#[derive(Debug, Clone, Default)]
pub struct OrderCache {
    /// The order and the nnz(L) of its first factorization (None until then).
    kept: Option<(Vec<usize>, Option<usize>)>,
}

impl OrderCache {
    /// The kept order, or the nested-dissection order of `h` at `p` (kept from now on).
    fn order_for(&mut self, h: &Hessian, p: &Packing) -> &[usize] {
        if self.kept.as_ref().is_none_or(|(o, _)| o.len() != h.n) {
            self.kept = Some((nested_dissection_of(h, p), None));
        }
        &self.kept.as_ref().expect("just set").0
    }

    /// Records the fill of a factorization in the kept order; drops the order where it has
    /// grown by more than [`REORDER_FILL`].
    fn note_fill(&mut self, nnz: usize) {
        if let Some((_, first)) = &mut self.kept {
            let first = *first.get_or_insert(nnz);
            if nnz as f64 > REORDER_FILL * first as f64 {
                self.kept = None;
            }
        }
    }
}

/// The nested-dissection order of `h`'s contact graph at the positions of `p`.
fn nested_dissection_of(h: &Hessian, p: &Packing) -> Vec<usize> {
    let mut adjacency = vec![Vec::new(); h.n];
    for k in 0..h.pi.len() {
        let (i, j) = (h.pi[k] as usize, h.pj[k] as usize);
        adjacency[i].push(j);
        adjacency[j].push(i);
    }
    nested_dissection(&p.real_positions_wrapped(), &adjacency)
}

/// The mean diagonal entry d̄ of `h` over its active dofs: the scale of the shift δ d̄ and of the
/// pivot floor.
pub(crate) fn mean_diagonal(h: &Hessian) -> f64 {
    h.diag
        .iter()
        .zip(&h.active)
        .filter(|(_, &a)| a)
        .map(|(d, _)| d[0] + d[2])
        .sum::<f64>()
        / (2 * h.n_active.max(1)) as f64
}

/// The shift δ d̄ that [`HessianFactor`] adds to the diagonal of `h` (module doc).
pub(crate) fn shift_of(h: &Hessian) -> f64 {
    SHIFT * mean_diagonal(h)
}

/// The pivot magnitude below which a factor of `h` is numerically singular.
pub(crate) fn pivot_floor_of(h: &Hessian) -> f64 {
    PIVOT_FLOOR * mean_diagonal(h)
}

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
    /// Negative entries of D (the inertia of the factored matrix).
    negative: usize,
    /// The Gram matrix bᵢᵀ M⁻¹ bⱼ of the borders given to [`HessianFactor::with_borders`]
    /// (row-major, as many rows as borders), from the f64 factor.
    gram: Vec<f64>,
}

impl std::fmt::Debug for HessianFactor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "HessianFactor {{ nnz(L): {}, blocks: {}, negative pivots: {} }}",
            self.nnz,
            self.rows.len(),
            self.negative
        )
    }
}

impl HessianFactor {
    /// Factors the Hessian `h` (its pair and diagonal blocks, rattlers as `h` has them) of the
    /// packing `p` (whose positions give the order). None if a pivot is not positive (the state
    /// is not a stable minimum, or the factorization failed): the caller falls back to
    /// block-Jacobi.
    pub fn new(h: &Hessian, p: &Packing) -> Option<HessianFactor> {
        Self::build(h, p, None, &[])
    }

    /// The same, and uᵀ M⁻¹ u for the interleaved 2N vector `u` computed in f64 during the
    /// factorization ([`HessianFactor::border_form`]; see `block_ldl`).
    pub fn bordered(h: &Hessian, p: &Packing, u: &[f64]) -> Option<HessianFactor> {
        Self::build(h, p, None, &[u])
    }

    /// The same with several borders b₁ … b_m (interleaved 2N vectors, zero on the dofs `h`
    /// holds fixed): their Gram matrix bᵢᵀ M⁻¹ bⱼ in f64 ([`HessianFactor::border_gram`];
    /// [`HessianFactor::border_form`] is its first entry).
    pub fn with_borders(h: &Hessian, p: &Packing, borders: &[&[f64]]) -> Option<HessianFactor> {
        Self::build(h, p, None, borders)
    }

    /// The same with a given particle order (eliminated first → first) instead of the nested
    /// dissection: for tests and experiments.
    pub fn with_order(h: &Hessian, p: &Packing, order: &[usize]) -> Option<HessianFactor> {
        Self::build(h, p, Some(order), &[])
    }

    /// [`HessianFactor::with_borders`] in the order `orders` keeps (computed here where it has
    /// none, and dropped for the next factorization once it fills L by more than
    /// [`REORDER_FILL`] over the fill it gave when computed).
    pub fn with_kept_order(
        h: &Hessian,
        p: &Packing,
        borders: &[&[f64]],
        orders: &mut OrderCache,
    ) -> Option<HessianFactor> {
        let order = orders.order_for(h, p);
        let f = Self::build(h, p, Some(order), borders);
        if let Some(f) = &f {
            orders.note_fill(f.nnz);
        }
        f
    }

    fn build(
        h: &Hessian,
        p: &Packing,
        order: Option<&[usize]>,
        borders: &[&[f64]],
    ) -> Option<HessianFactor> {
        let n = h.n;
        let (diag, active) = (&h.diag, &h.active);
        let np = h.pi.len();
        let mean = mean_diagonal(h);
        if !(mean > 0.0 && mean.is_finite()) {
            return None;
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
        // Each particle's blocks (its own diagonal block included), sorted by neighbour, a
        // neighbour touched through two images summed into one block; all blocks are
        // symmetric, kept as [a, b, d] = [[a, b], [b, d]].
        let mut blocks: Vec<Vec<(usize, [f64; 3])>> = vec![Vec::new(); n];
        for k in 0..np {
            let (i, j) = (h.pi[k] as usize, h.pj[k] as usize);
            let block = [-h.kxx[k], -h.kxy[k], -h.kyy[k]];
            blocks[i].push((j, block));
            blocks[j].push((i, block));
        }
        for (i, list) in blocks.iter_mut().enumerate() {
            let [a, b, d] = if active[i] {
                diag[i]
            } else {
                [mean, 0.0, mean]
            };
            list.push((i, [a + SHIFT * mean, b, d + SHIFT * mean]));
            list.sort_unstable_by_key(|e| e.0);
            // `dedup_by` hands (later, kept earlier): sums run left to right.
            list.dedup_by(|(j, k), (lj, lk)| {
                if j != lj {
                    return false;
                }
                for t in 0..3 {
                    lk[t] += k[t];
                }
                true
            });
        }
        let ord: Vec<usize> = match order {
            Some(o) => o.to_vec(),
            None => nested_dissection_of(h, p),
        };
        // A pivot this small relative to the mean diagonal is numerical zero: every pivot of a
        // positive definite M is ≥ its lowest eigenvalue ≥ the shift, 1e5 times larger.
        let f = block_ldl(&blocks, &ord, PIVOT_FLOOR * mean, borders)?;
        let perm = ord
            .iter()
            .flat_map(|&i| [2 * i as u32, 2 * i as u32 + 1])
            .collect();
        Some(HessianFactor::from_block_columns(perm, f, n))
    }

    /// Completes the factor from its strictly lower blocks by block columns
    /// ([L₀₀, L₀₁, L₁₀, L₁₁] each, rows increasing): adds the copy by block rows for L y = x and
    /// transposes the column copy's blocks for Lᵀ v = w, so that one kernel does both solves.
    fn from_block_columns(perm: Vec<u32>, f: BlockFactor, n: usize) -> HessianFactor {
        let BlockFactor {
            colptr,
            rows,
            mut cvals,
            ldiag,
            dinv,
            negative,
            gram,
        } = f;
        let nnz = 4 * rows.len() + n;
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
            negative,
            gram,
        }
    }

    /// Entries of L below the diagonal.
    pub fn nnz(&self) -> usize {
        self.nnz
    }

    /// Negative pivots of D: by Sylvester's law of inertia the number of eigenvalues of the
    /// factored matrix M below zero, i.e. of the Hessian below −δ d̄ (the shift; see the module
    /// doc), on the non-rattler, translation-free space.
    pub fn negative_pivots(&self) -> usize {
        self.negative
    }

    /// uᵀ M⁻¹ u for the `u` of [`HessianFactor::bordered`] (the first border of
    /// [`HessianFactor::with_borders`]; None without), from the f64 factor: accurate where
    /// [`HessianFactor::apply`]'s f32 solve is not.
    pub fn border_form(&self) -> Option<f64> {
        self.gram.first().copied()
    }

    /// The Gram matrix bᵢᵀ M⁻¹ bⱼ of the borders of [`HessianFactor::with_borders`], row-major
    /// (empty without borders), from the f64 factor.
    pub fn border_gram(&self) -> &[f64] {
        &self.gram
    }

    /// z = M⁻¹ r (interleaved 2N vectors): x = Pr, L y = x, D w = y, Lᵀ v = w, z = Pᵀ v. Every
    /// sum runs in a fixed order (see `block_gather`), so the result has the same bits on every
    /// machine; on AVX2 CPUs the same operations run four lanes wide.
    pub fn apply(&self, r: &[f64], z: &mut [f64]) {
        avx2_or!(self.apply_avx2(r, z), self.apply_body(r, z))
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

/// A 2×2 block, row-major: [m₀₀, m₀₁, m₁₀, m₁₁].
type B2 = [f64; 4];

#[inline(always)]
fn b2_mul(a: B2, b: B2) -> B2 {
    [
        a[0] * b[0] + a[1] * b[2],
        a[0] * b[1] + a[1] * b[3],
        a[2] * b[0] + a[3] * b[2],
        a[2] * b[1] + a[3] * b[3],
    ]
}

#[inline(always)]
fn b2_transpose(a: B2) -> B2 {
    [a[0], a[2], a[1], a[3]]
}

#[inline(always)]
fn b2_sub(a: B2, b: B2) -> B2 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2], a[3] - b[3]]
}

/// y_r ← y_r − L_ri y_i for the blocks (r, L_ri) of one column of L: the inner loop of the
/// factorization, [`b2_sub`]`(y_r, `[`b2_mul`]`(L_ri, y_i))` in lane form. Entry t of the
/// product is a·b + a'·b' with (a, a') = (L₀₀, L₀₁) for t < 2 and (L₁₀, L₁₁) for t ≥ 2, and
/// (b, b') = (y₀ₜ, y₁ₜ) column t mod 2 of y_i: one 4-wide multiply of the broadcast pairs
/// [L₀₀, L₀₀, L₁₀, L₁₀] · [y₀₀, y₀₁, y₀₀, y₀₁], one of [L₀₁, L₀₁, L₁₁, L₁₁] · [y₁₀, y₁₁, y₁₀,
/// y₁₁], an add and a subtract per block — the same IEEE operations on the same operands as the
/// block form, so the same bits (unit test), vectorized under AVX2.
#[inline(always)]
fn column_update(rows: &[u32], vals: &[B2], yi: B2, y: &mut [B2]) {
    let bl = [yi[0], yi[1], yi[0], yi[1]];
    let bh = [yi[2], yi[3], yi[2], yi[3]];
    for (&r, a) in rows.iter().zip(vals) {
        let yr = &mut y[r as usize];
        let ae = [a[0], a[0], a[2], a[2]];
        let ao = [a[1], a[1], a[3], a[3]];
        for t in 0..4 {
            yr[t] -= ae[t] * bl[t] + ao[t] * bh[t];
        }
    }
}

/// The factor's pieces in the form [`HessianFactor::from_block_columns`] takes, with the
/// inertia of D.
struct BlockFactor {
    /// Strictly lower blocks of L by block columns ([L₀₀, L₀₁, L₁₀, L₁₁], rows increasing).
    colptr: Vec<u32>,
    rows: Vec<u32>,
    cvals: Vec<[f32; 4]>,
    /// L₁₀ of each diagonal block.
    ldiag: Vec<f64>,
    /// 1/D.
    dinv: Vec<f64>,
    /// Negative entries of D: by Sylvester's law of inertia, the number of negative
    /// eigenvalues of the factored matrix.
    negative: usize,
    /// bᵢᵀ A⁻¹ bⱼ for the borders given, row-major, from the f64 factor.
    gram: Vec<f64>,
}

/// LDLᵀ of the symmetric block matrix whose particle q has the blocks `blocks[q]` (neighbour,
/// [a, b, d]; its own diagonal block included), in the particle order `ord`: Tim Davis's
/// up-looking LDL (elimination tree, then row k of L from a sparse triangular solve over the
/// reach of row k's pattern) run on 2×2 blocks, A = L_B D_B L_Bᵀ with unit block-lower L_B and
/// 2×2 diagonal blocks D_k; then each D_k = l_k d_k l_kᵀ (l_k unit lower, d_k diagonal) and
/// L = L_B diag(l_k), the scalar LDLᵀ of the same order (unique for a positive definite matrix).
/// A quarter of the index work of the scalar algorithm, in a fixed operation order. Pivots may
/// be negative (an indefinite matrix: the count is the factor's inertia, see [`BlockFactor`]);
/// `None` if a pivot's magnitude is at most `floor` (numerically singular: no inertia can be
/// read off) or an entry is not finite.
///
/// With `borders` b₁ … b_m (interleaved 2N vectors in the original dof order), also their Gram
/// matrix bᵢᵀ A⁻¹ bⱼ from the factor in f64, before L is rounded to f32 for the solves: with
/// zᵢ = L_B⁻¹ bᵢ (a forward solve each), bᵢᵀ A⁻¹ bⱼ = Σ_k zᵢ,ₖᵀ D_k⁻¹ zⱼ,ₖ. For one border this is
/// the Schur complement of the bordered matrix [[A, b], [bᵀ, 0]], whose sign decides the
/// constrained inertia; for several, −Gram is that of [[A, B], [Bᵀ, 0]] (`minimize::stability`). It
/// must not come from the f32 solves: near a singular A (a soft mode, or the constrained
/// saddle of an AQRD minimum) the f32 rounding of L, amplified by the small pivots, moves
/// A⁻¹b by O(1) and can flip the sign.
fn block_ldl(
    blocks: &[Vec<(usize, [f64; 3])>],
    ord: &[usize],
    floor: f64,
    borders: &[&[f64]],
) -> Option<BlockFactor> {
    avx2_or!(
        block_ldl_avx2(blocks, ord, floor, borders),
        block_ldl_body(blocks, ord, floor, borders)
    )
}

/// [`block_ldl_body`] compiled for AVX2 (no FMA: the same bits as the baseline build).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn block_ldl_avx2(
    blocks: &[Vec<(usize, [f64; 3])>],
    ord: &[usize],
    floor: f64,
    borders: &[&[f64]],
) -> Option<BlockFactor> {
    block_ldl_body(blocks, ord, floor, borders)
}

#[inline(always)]
fn block_ldl_body(
    blocks: &[Vec<(usize, [f64; 3])>],
    ord: &[usize],
    floor: f64,
    borders: &[&[f64]],
) -> Option<BlockFactor> {
    const NONE: usize = usize::MAX;
    let nb = ord.len();
    let mut inv = vec![0usize; nb];
    for (k, &q) in ord.iter().enumerate() {
        inv[q] = k;
    }
    // Upper block columns of the permuted matrix: (row i < k, block) and the diagonal block.
    let mut ustart = Vec::with_capacity(nb + 1);
    let mut upper: Vec<(usize, B2)> = Vec::new();
    let mut diag = vec![[0.0f64; 4]; nb];
    ustart.push(0);
    for (k, &q) in ord.iter().enumerate() {
        for &(j, [a, b, d]) in &blocks[q] {
            let i = inv[j];
            if i < k {
                upper.push((i, [a, b, b, d]));
            } else if i == k {
                diag[k] = [a, b, b, d];
            }
        }
        ustart.push(upper.len());
    }
    // Symbolic: elimination tree and the number of blocks in each block column of L.
    let mut parent = vec![NONE; nb];
    let mut flag = vec![NONE; nb];
    let mut lnz = vec![0usize; nb];
    for k in 0..nb {
        flag[k] = k;
        for &(i0, _) in &upper[ustart[k]..ustart[k + 1]] {
            let mut i = i0;
            while flag[i] != k {
                if parent[i] == NONE {
                    parent[i] = k;
                }
                lnz[i] += 1;
                flag[i] = k;
                i = parent[i];
            }
        }
    }
    let mut lp = vec![0usize; nb + 1];
    for k in 0..nb {
        lp[k + 1] = lp[k] + lnz[k];
    }
    // Numeric.
    let total = lp[nb];
    let mut li = vec![0u32; total];
    let mut lx = vec![[0.0f64; 4]; total];
    let mut y = vec![[0.0f64; 4]; nb];
    let mut pattern = vec![0usize; nb];
    let mut dinv_b = vec![[0.0f64; 4]; nb];
    let mut dsc = vec![[0.0f64; 3]; nb];
    flag.fill(NONE);
    lnz.fill(0);
    let mut negative = 0usize;
    for k in 0..nb {
        let mut top = nb;
        flag[k] = k;
        for &(i0, blk) in &upper[ustart[k]..ustart[k + 1]] {
            y[i0] = blk;
            let (mut len, mut i) = (0usize, i0);
            while flag[i] != k {
                pattern[len] = i;
                len += 1;
                flag[i] = k;
                i = parent[i];
            }
            while len > 0 {
                top -= 1;
                len -= 1;
                pattern[top] = pattern[len];
            }
        }
        let mut dk = diag[k];
        for &i in &pattern[top..nb] {
            let yi = y[i];
            y[i] = [0.0; 4];
            let (p0, p1) = (lp[i], lp[i] + lnz[i]);
            column_update(&li[p0..p1], &lx[p0..p1], yi, &mut y);
            // L_ki = y_iᵀ D_i⁻¹ (D_i symmetric), D_k −= L_ki y_i.
            let lki = b2_mul(b2_transpose(yi), dinv_b[i]);
            dk = b2_sub(dk, b2_mul(lki, yi));
            li[p1] = k as u32;
            lx[p1] = lki;
            lnz[i] += 1;
        }
        // D_k = [[a, s], [s, d]] = l d lᵀ: ℓ = s/a, d₁ = d − ℓ s.
        let (a, s, d) = (dk[0], 0.5 * (dk[1] + dk[2]), dk[3]);
        if !(a.abs() > floor && a.is_finite()) {
            return None;
        }
        let ell = s / a;
        let d1 = d - ell * s;
        if !(d1.abs() > floor && d1.is_finite()) {
            return None;
        }
        negative += usize::from(a < 0.0) + usize::from(d1 < 0.0);
        let det = a * d1;
        dinv_b[k] = [d / det, -s / det, -s / det, a / det];
        dsc[k] = [a, ell, d1];
    }
    // The borders' Gram matrix, in f64: zᵢ = L_B⁻¹ bᵢ column by column (z[i] is final when
    // column i is reached), then Σ_k zᵢ,ₖᵀ D_k⁻¹ zⱼ,ₖ in block order.
    let z: Vec<Vec<[f64; 2]>> = borders
        .iter()
        .map(|b| {
            let mut z: Vec<[f64; 2]> = ord.iter().map(|&q| [b[2 * q], b[2 * q + 1]]).collect();
            for i in 0..nb {
                let zi = z[i];
                for p in lp[i]..lp[i] + lnz[i] {
                    let (k, m) = (li[p] as usize, lx[p]);
                    z[k][0] -= m[0] * zi[0] + m[1] * zi[1];
                    z[k][1] -= m[2] * zi[0] + m[3] * zi[1];
                }
            }
            z
        })
        .collect();
    let m = borders.len();
    let mut gram = vec![0.0; m * m];
    for a in 0..m {
        for b in a..m {
            let mut sum = 0.0;
            for ((x, y), d) in z[a].iter().zip(&z[b]).zip(&dinv_b) {
                sum += x[0] * (d[0] * y[0] + d[1] * y[1]) + x[1] * (d[2] * y[0] + d[3] * y[1]);
            }
            gram[a * m + b] = sum;
            gram[b * m + a] = sum;
        }
    }
    // Scalar form: block (r, i) of L = L_B[r, i] l_i.
    let mut colptr = Vec::with_capacity(nb + 1);
    let mut rows = Vec::with_capacity(total);
    let mut cvals = Vec::with_capacity(total);
    colptr.push(0u32);
    for i in 0..nb {
        let ell = dsc[i][1];
        for p in lp[i]..lp[i] + lnz[i] {
            let m = lx[p];
            let blk = [m[0] + m[1] * ell, m[1], m[2] + m[3] * ell, m[3]];
            if !blk.iter().all(|v| v.is_finite()) {
                return None;
            }
            rows.push(li[p]);
            cvals.push(blk.map(|v| v as f32));
        }
        colptr.push(rows.len() as u32);
    }
    Some(BlockFactor {
        colptr,
        rows,
        cvals,
        ldiag: dsc.iter().map(|d| d[1]).collect(),
        dinv: dsc.iter().flat_map(|d| [1.0 / d[0], 1.0 / d[2]]).collect(),
        negative,
        gram,
    })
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

    /// A periodic triangular spring network on a `side` × `side` grid with random bond angles
    /// and normal stiffnesses (and random transverse ones if `transverse`): its off-diagonal
    /// 2×2 blocks per row and its diagonal blocks, a Hessian-like matrix.
    struct SpringNetwork {
        off: Vec<Vec<(usize, [f64; 3])>>,
        diag: Vec<[f64; 3]>,
    }

    impl SpringNetwork {
        fn random(rng: &mut rand_chacha::ChaCha8Rng, side: usize, transverse: bool) -> Self {
            let nb = side * side;
            let mut off: Vec<Vec<(usize, [f64; 3])>> = vec![Vec::new(); nb];
            let mut diag = vec![[0.0f64; 3]; nb];
            for y in 0..side {
                for x in 0..side {
                    let i = y * side + x;
                    for (dx, dy) in [(1usize, 0usize), (0, 1), (1, 1)] {
                        let j = ((y + dy) % side) * side + (x + dx) % side;
                        let th = rng.random::<f64>() * std::f64::consts::PI;
                        let (c, s) = (th.cos(), th.sin());
                        let k = if transverse {
                            let (kn, kt) = (0.5 + rng.random::<f64>(), 0.1 * rng.random::<f64>());
                            [
                                kn * c * c + kt * s * s,
                                (kn - kt) * c * s,
                                kn * s * s + kt * c * c,
                            ]
                        } else {
                            let kn = 0.5 + rng.random::<f64>();
                            [kn * c * c, kn * c * s, kn * s * s]
                        };
                        off[i].push((j, k.map(|v| -v)));
                        off[j].push((i, k.map(|v| -v)));
                        for t in 0..3 {
                            diag[i][t] += k[t];
                            diag[j][t] += k[t];
                        }
                    }
                }
            }
            SpringNetwork { off, diag }
        }

        /// The block rows of the matrix minus `shift`·1, each sorted by column (the input of
        /// [`block_ldl`]).
        fn shifted_blocks(&self, shift: f64) -> Vec<Vec<(usize, [f64; 3])>> {
            (0..self.off.len())
                .map(|i| {
                    let mut list = self.off[i].clone();
                    let [p, q, r] = self.diag[i];
                    list.push((i, [p - shift, q, r - shift]));
                    list.sort_unstable_by_key(|e| e.0);
                    list
                })
                .collect()
        }

        /// The matrix minus `shift`·1, dense.
        fn dense(&self, shift: f64) -> nalgebra::DMatrix<f64> {
            let m = 2 * self.off.len();
            let mut a = nalgebra::DMatrix::<f64>::zeros(m, m);
            for (i, list) in self.off.iter().enumerate() {
                for &(j, [p, q, r]) in list {
                    a[(2 * i, 2 * j)] += p;
                    a[(2 * i, 2 * j + 1)] += q;
                    a[(2 * i + 1, 2 * j)] += q;
                    a[(2 * i + 1, 2 * j + 1)] += r;
                }
                let [p, q, r] = self.diag[i];
                a[(2 * i, 2 * i)] += p - shift;
                a[(2 * i, 2 * i + 1)] += q;
                a[(2 * i + 1, 2 * i)] += q;
                a[(2 * i + 1, 2 * i + 1)] += r - shift;
            }
            a
        }
    }

    /// A random order of 0..n (Fisher–Yates).
    fn shuffled(rng: &mut rand_chacha::ChaCha8Rng, n: usize) -> Vec<usize> {
        let mut ord: Vec<usize> = (0..n).collect();
        for k in (1..n).rev() {
            ord.swap(k, rng.random_range(0..=k));
        }
        ord
    }

    /// The same matrix in scalar CSC, factored by sprs-ldl in the particle order `ord`.
    fn sprs_reference(
        blocks: &[Vec<(usize, [f64; 3])>],
        ord: &[usize],
    ) -> sprs_ldl::LdlNumeric<f64, usize> {
        use sprs::{PermOwnedI, SymmetryCheck};
        let nb = blocks.len();
        let (mut indptr, mut indices, mut data) = (vec![0usize], Vec::new(), Vec::new());
        for list in blocks {
            for col in 0..2 {
                for &(j, [a, b, d]) in list {
                    let (u, l) = if col == 0 { (a, b) } else { (b, d) };
                    indices.extend([2 * j, 2 * j + 1]);
                    data.extend([u, l]);
                }
                indptr.push(indices.len());
            }
        }
        let mat = sprs::CsMat::new_csc((2 * nb, 2 * nb), indptr, indices, data);
        let perm: Vec<usize> = ord.iter().flat_map(|&i| [2 * i, 2 * i + 1]).collect();
        sprs_ldl::LdlNumeric::new_perm(
            mat.view(),
            PermOwnedI::new(perm),
            SymmetryCheck::DontCheckSymmetry,
        )
        .expect("sprs-ldl")
    }

    /// The strictly lower part of a block factor's L as a dense 2nb × 2nb matrix (the scalar
    /// lower entry of each diagonal block included).
    fn dense_lower(f: &BlockFactor, nb: usize) -> Vec<Vec<f64>> {
        let m = 2 * nb;
        let mut dense = vec![vec![0.0f64; m]; m];
        for k in 0..nb {
            dense[2 * k + 1][2 * k] = f.ldiag[k];
            for e in f.colptr[k] as usize..f.colptr[k + 1] as usize {
                let r = f.rows[e] as usize;
                let b = f.cvals[e];
                dense[2 * r][2 * k] = f64::from(b[0]);
                dense[2 * r][2 * k + 1] = f64::from(b[1]);
                dense[2 * r + 1][2 * k] = f64::from(b[2]);
                dense[2 * r + 1][2 * k + 1] = f64::from(b[3]);
            }
        }
        dense
    }

    /// The lane form of the factorization's inner loop gives the bits of the block form
    /// `y_r = b2_sub(y_r, b2_mul(L_ri, y_i))` (the update written block by block), in the AVX2 build
    /// (where the CPU has it) and the baseline: random blocks over 12 decades of magnitude,
    /// columns of 0 to 37 blocks in distinct rows.
    #[test]
    fn column_update_is_bit_identical_to_the_block_form() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(23);
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        fn update_avx2(rows: &[u32], vals: &[B2], yi: B2, y: &mut [B2]) {
            column_update(rows, vals, yi, y)
        }
        let mut value = || {
            let m: f64 = rng.random::<f64>() * 12.0 - 6.0;
            (rng.random::<f64>() - 0.5) * 10f64.powf(m)
        };
        for len in [0usize, 1, 3, 8, 37] {
            let nb = 40;
            let y0: Vec<B2> = (0..nb)
                .map(|_| [value(), value(), value(), value()])
                .collect();
            let vals: Vec<B2> = (0..len)
                .map(|_| [value(), value(), value(), value()])
                .collect();
            let rows: Vec<u32> = (0..len).map(|k| ((k * 7) % nb) as u32).collect();
            let yi = [value(), value(), value(), value()];
            let mut want = y0.clone();
            for (&r, &a) in rows.iter().zip(&vals) {
                want[r as usize] = b2_sub(want[r as usize], b2_mul(a, yi));
            }
            let bits = |y: &[B2]| y.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>();
            let mut got = y0.clone();
            column_update(&rows, &vals, yi, &mut got);
            assert_eq!(bits(&got), bits(&want), "baseline, {len} blocks");
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                let mut got = y0.clone();
                // SAFETY: the CPU supports AVX2 (checked above).
                unsafe { update_avx2(&rows, &vals, yi, &mut got) };
                assert_eq!(bits(&got), bits(&want), "AVX2, {len} blocks");
            }
        }
    }

    /// The block LDLᵀ against an independent implementation, `sprs-ldl`'s scalar LDL (Tim
    /// Davis's algorithm on the 2N × 2N CSC matrix), in the same random particle order, on a
    /// periodic triangular spring network with random stiffnesses (a Hessian-like positive
    /// definite matrix, shifted as the factorization shifts it): L (stored in f32: ≤ 1e-6 of
    /// max|L|, single-precision rounding 6e-8 with margin) and D (f64: 1e-9 relative, rounding
    /// in a different operation order on a well-conditioned matrix).
    #[test]
    fn block_ldl_matches_scalar_sprs_ldl() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let side = 9usize;
        let nb = side * side;
        // The diagonal shifted by 1e-3 (positive definite).
        let blocks = SpringNetwork::random(&mut rng, side, true).shifted_blocks(-1e-3);
        let ord = shuffled(&mut rng, nb);
        let factor = block_ldl(&blocks, &ord, 1e-12, &[]).expect("factor");
        assert_eq!(
            factor.negative, 0,
            "a positive definite matrix has no negative pivot"
        );
        let ldl = sprs_reference(&blocks, &ord);
        let m = 2 * nb;
        let mut dense_ref = vec![vec![0.0f64; m]; m];
        for (v, (r, c)) in ldl.l().iter() {
            dense_ref[r][c] = *v;
        }
        let dense = dense_lower(&factor, nb);
        let lmax = dense_ref
            .iter()
            .flatten()
            .fold(0.0f64, |a, &v| a.max(v.abs()));
        let mut worst = 0.0f64;
        for r in 0..m {
            for c in 0..r {
                worst = worst.max((dense[r][c] - dense_ref[r][c]).abs());
            }
        }
        assert!(
            lmax > 0.1 && worst <= 1e-6 * lmax,
            "max |ΔL| = {worst:e} (max|L| {lmax})"
        );
        for (k, (&di, &dr)) in factor.dinv.iter().zip(ldl.d()).enumerate() {
            assert!((di * dr - 1.0).abs() < 1e-9, "D[{k}]: 1/{di} vs {dr}");
        }
        // Fill: sprs-ldl's scalar pattern is the block pattern (every block of L is dense here).
        assert_eq!(ldl.l().nnz(), 4 * factor.rows.len() + nb);
    }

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
        let dinv = (0..m).map(|_| 0.5 + rng.random::<f64>()).collect();
        let f = HessianFactor::from_block_columns(
            perm,
            BlockFactor {
                colptr,
                rows,
                cvals,
                ldiag,
                dinv,
                negative: 0,
                gram: Vec::new(),
            },
            nb,
        );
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

    /// Sylvester's law of inertia: the negative pivots of the block LDLᵀ equal the number of
    /// negative eigenvalues of the matrix, computed independently by a dense symmetric
    /// eigen-decomposition (nalgebra), for spring networks whose diagonal is shifted down so
    /// that 0, 1, 2, … eigenvalues become negative (the shift is placed midway between two
    /// eigenvalues, so the count is unambiguous by a wide margin against rounding).
    #[test]
    fn negative_pivots_count_negative_eigenvalues() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
        let side = 6usize;
        let nb = side * side;
        let net = SpringNetwork::random(&mut rng, side, false);
        let mut eig: Vec<f64> = net
            .dense(0.0)
            .symmetric_eigenvalues()
            .iter()
            .copied()
            .collect();
        eig.sort_by(f64::total_cmp);
        let ord = shuffled(&mut rng, nb);
        // The network's own zero modes (translations) sit at eig[0], eig[1] ≈ 0: a shift between
        // those two would be decided by rounding, so counts with a gap below 1e-6 are skipped.
        let counts: Vec<usize> = [0usize, 1, 2, 3, 5, 8, 13]
            .into_iter()
            .filter(|&w| w == 0 || eig[w] - eig[w - 1] > 1e-6)
            .collect();
        assert!(counts.len() >= 5, "{counts:?}");
        for want in counts {
            // Shift so that exactly `want` eigenvalues are negative: midway between
            // eig[want − 1] and eig[want] (below eig[0] for want = 0).
            let shift = if want == 0 {
                eig[0] - 1e-2
            } else {
                0.5 * (eig[want - 1] + eig[want])
            };
            let mut ev: Vec<f64> = net
                .dense(shift)
                .symmetric_eigenvalues()
                .iter()
                .copied()
                .collect();
            ev.sort_by(f64::total_cmp);
            assert_eq!(ev.iter().filter(|&&v| v < 0.0).count(), want);
            let f = block_ldl(&net.shifted_blocks(shift), &ord, 1e-12, &[]).expect("nonsingular");
            assert_eq!(
                f.negative,
                want,
                "shift {shift}: eigenvalues {:?}",
                &ev[..10]
            );
        }
    }

    /// The border's quadratic form bᵀA⁻¹b, computed in f64 inside the factorization, against
    /// the dense spectral sum Σ (vₖ·b)²/λₖ (nalgebra), for a spring network shifted so that 2 to
    /// 5 eigenvalues are negative and the one nearest zero is 1e-6 away from it, on either side
    /// (a nearly singular, indefinite A, as at a constrained minimum near its end). Both sides
    /// have a relative error of about ε κ ≈ 1e-16 × 10 / 1e-6 = 1e-9 (κ: the largest
    /// eigenvalue ≈ 10 over the smallest |λ|), so 1e-7 is loose by 100 and still fails a
    /// wrong sign or an f32-sized error.
    #[test]
    fn border_form_is_the_dense_inverse_form() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(22);
        let side = 6usize;
        let nb = side * side;
        let net = SpringNetwork::random(&mut rng, side, true);
        let eig = net.dense(0.0).symmetric_eigen();
        let mut ev: Vec<f64> = eig.eigenvalues.iter().copied().collect();
        ev.sort_by(f64::total_cmp);
        let ord = shuffled(&mut rng, nb);
        let b: Vec<f64> = (0..2 * nb).map(|_| rng.random::<f64>() - 0.5).collect();
        let bv = nalgebra::DVector::from_vec(b.clone());
        let mut signs = [false; 2];
        // The translations (ev[0], ev[1] ≈ 0) are not moved next to zero: they are a degenerate
        // pair, which the pivot count test skips too. The eigenvalue ev[w] is moved to +1e-6
        // (w negative ones) or to −1e-6 (w + 1): the form is dominated by its term and takes
        // its sign.
        for (w, offset) in [(2usize, 1e-6), (2, -1e-6), (4, 1e-6), (4, -1e-6)] {
            let shift = ev[w] - offset;
            assert!(ev[w - 1] < shift - 1e-3, "a clear gap below");
            assert!(
                ev[w + 1] > shift + 1e-3,
                "a clear gap above: {:?}",
                &ev[..8]
            );
            let dense: f64 = (0..2 * nb)
                .map(|k| {
                    let o = eig.eigenvectors.column(k).dot(&bv);
                    o * o / (eig.eigenvalues[k] - shift)
                })
                .sum();
            let f = block_ldl(&net.shifted_blocks(shift), &ord, 1e-12, &[&b]).expect("nonsingular");
            let form = f.gram[0];
            assert_eq!(f.negative, w + usize::from(offset < 0.0));
            assert!(
                (form - dense).abs() <= 1e-7 * dense.abs(),
                "ev[{w}] at {offset:e}: {form} against the dense {dense}"
            );
            signs[usize::from(dense > 0.0)] = true;
        }
        assert_eq!(signs, [true, true], "both signs of the form are covered");
    }
}
