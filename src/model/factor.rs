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
//! again, so δ only fixes the null space). Fill-reducing order: geometric nested dissection of
//! the contact graph (bisect at the median coordinate, alternating x and y; the separator is the
//! smaller of the two sides' boundary sets, numbered after both halves), both dofs of a particle
//! kept together. The numeric LDLᵀ is `sprs-ldl` (Tim Davis's LDL: scalar code, no pivoting,
//! a fixed operation order, hence the same bits on every CPU).

use super::hessian::pair_block;
use super::structure::rattlers;
use super::{Contact, Packing, Potential};
use sprs::{PermOwnedI, SymmetryCheck, TriMat};
use sprs_ldl::LdlNumeric;

/// Relative shift δ of the factored matrix (see the module doc).
const SHIFT: f64 = 1e-8;
/// Nested dissection stops at parts of this many particles.
const LEAF: usize = 8;

/// The factor M = L D Lᵀ (in nested-dissection order) of a Hessian, stored for fast solves:
/// L column-wise with `u32` row indices and `f32` entries (the solves run in f64; a
/// preconditioner needs no more than single-precision entries, and half the bytes per entry is
/// half the memory traffic of the two triangular sweeps, which bound their speed).
#[derive(Clone)]
pub struct HessianFactor {
    /// perm[k] = the original dof of position k.
    perm: Vec<u32>,
    /// L by columns (for Lᵀ v = w) ...
    colptr: Vec<u32>,
    rows: Vec<u32>,
    vals: Vec<f32>,
    /// ... and by rows (for L y = x): both solves are then gathers (dot products), which run
    /// with independent partial sums instead of a chain of dependent updates.
    rowptr: Vec<u32>,
    cols: Vec<u32>,
    rvals: Vec<f32>,
    /// 1/D.
    dinv: Vec<f64>,
}

impl std::fmt::Debug for HessianFactor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "HessianFactor {{ nnz(L): {} }}", self.rows.len())
    }
}

impl HessianFactor {
    /// Factors the Hessian of `p` with its contacts. None if a pivot is not positive (the state
    /// is not a stable minimum, or the factorization failed): the caller falls back to
    /// block-Jacobi.
    pub fn new(potential: Potential, p: &Packing, contacts: &[Contact]) -> Option<HessianFactor> {
        Self::build(potential, p, contacts, None)
    }

    /// The same with a given particle order (eliminated first → first) instead of the nested
    /// dissection: for tests and experiments.
    pub fn with_order(
        potential: Potential,
        p: &Packing,
        contacts: &[Contact],
        order: &[usize],
    ) -> Option<HessianFactor> {
        Self::build(potential, p, contacts, Some(order))
    }

    fn build(
        potential: Potential,
        p: &Packing,
        contacts: &[Contact],
        order: Option<&[usize]>,
    ) -> Option<HessianFactor> {
        let n = p.n();
        let rat = rattlers(n, contacts);
        let mut diag = vec![[0.0f64; 3]; n];
        let mut adjacency = vec![Vec::new(); n];
        let mut off = Vec::with_capacity(contacts.len());
        for c in contacts {
            if c.i == c.j || rat[c.i] || rat[c.j] {
                // Contacts with rattlers are not in the non-rattler Hessian except through the
                // diagonal of the non-rattler end.
                if c.i != c.j {
                    let (a, b, d) = pair_block(potential, c);
                    for k in [c.i, c.j] {
                        if !rat[k] {
                            diag[k][0] += a;
                            diag[k][1] += b;
                            diag[k][2] += d;
                        }
                    }
                }
                continue;
            }
            let (a, b, d) = pair_block(potential, c);
            for k in [c.i, c.j] {
                diag[k][0] += a;
                diag[k][1] += b;
                diag[k][2] += d;
            }
            adjacency[c.i].push(c.j);
            adjacency[c.j].push(c.i);
            off.push((c.i, c.j, a, b, d));
        }
        let active = rat.iter().filter(|&&r| !r).count().max(1);
        let mean = diag
            .iter()
            .zip(&rat)
            .filter(|(_, &r)| !r)
            .map(|(d, _)| d[0] + d[2])
            .sum::<f64>()
            / (2 * active) as f64;
        if !(mean > 0.0 && mean.is_finite()) {
            return None;
        }
        // A particle may touch another more than once only through different images; the
        // triplets of repeated (i, j) are summed by the conversion, as they should be.
        let mut tri = TriMat::with_capacity((2 * n, 2 * n), 4 * n + 8 * off.len());
        for &(i, j, a, b, d) in &off {
            for (u, v) in [(i, j), (j, i)] {
                tri.add_triplet(2 * u, 2 * v, -a);
                tri.add_triplet(2 * u, 2 * v + 1, -b);
                tri.add_triplet(2 * u + 1, 2 * v, -b);
                tri.add_triplet(2 * u + 1, 2 * v + 1, -d);
            }
        }
        for i in 0..n {
            let [a, b, d] = if rat[i] { [mean, 0.0, mean] } else { diag[i] };
            tri.add_triplet(2 * i, 2 * i, a + SHIFT * mean);
            tri.add_triplet(2 * i, 2 * i + 1, b);
            tri.add_triplet(2 * i + 1, 2 * i, b);
            tri.add_triplet(2 * i + 1, 2 * i + 1, d + SHIFT * mean);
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
        let mat: sprs::CsMat<f64> = tri.to_csc();
        let ldl = LdlNumeric::new_perm(
            mat.view(),
            PermOwnedI::new(perm.clone()),
            SymmetryCheck::DontCheckSymmetry,
        )
        .ok()?;
        if !ldl.d().iter().all(|&d| d > 0.0 && d.is_finite()) {
            return None;
        }
        let l = ldl.l();
        let vals: Vec<f32> = l.data().iter().map(|&v| v as f32).collect();
        if !vals.iter().all(|v| v.is_finite()) {
            return None;
        }
        let colptr: Vec<u32> = l.indptr().raw_storage().iter().map(|&k| k as u32).collect();
        let rows: Vec<u32> = l.indices().iter().map(|&k| k as u32).collect();
        // The transpose, rows in increasing column order.
        let m = perm.len();
        let mut rowptr = vec![0u32; m + 1];
        for &i in &rows {
            rowptr[i as usize + 1] += 1;
        }
        for i in 0..m {
            rowptr[i + 1] += rowptr[i];
        }
        let mut fill: Vec<u32> = rowptr[..m].to_vec();
        let mut cols = vec![0u32; rows.len()];
        let mut rvals = vec![0f32; rows.len()];
        for j in 0..m {
            for k in colptr[j] as usize..colptr[j + 1] as usize {
                let i = rows[k] as usize;
                cols[fill[i] as usize] = j as u32;
                rvals[fill[i] as usize] = vals[k];
                fill[i] += 1;
            }
        }
        Some(HessianFactor {
            perm: perm.iter().map(|&k| k as u32).collect(),
            colptr,
            rows,
            vals,
            rowptr,
            cols,
            rvals,
            dinv: ldl.d().iter().map(|&d| 1.0 / d).collect(),
        })
    }

    /// Entries of L below the diagonal.
    pub fn nnz(&self) -> usize {
        self.rows.len()
    }

    /// z = M⁻¹ r (interleaved 2N vectors): x = Pr, L y = x, D w = y, Lᵀ v = w, z = Pᵀ v.
    pub fn apply(&self, r: &[f64], z: &mut [f64]) {
        let m = self.perm.len();
        let perm = &self.perm[..m];
        let mut x: Vec<f64> = perm.iter().map(|&k| r[k as usize]).collect();
        let (rowptr, cols, rvals) = (&self.rowptr[..m + 1], &self.cols[..], &self.rvals[..]);
        for i in 0..m {
            let (a, b) = (rowptr[i] as usize, rowptr[i + 1] as usize);
            x[i] -= gather_dot(&cols[a..b], &rvals[a..b], &x);
        }
        for (xj, d) in x.iter_mut().zip(&self.dinv[..m]) {
            *xj *= d;
        }
        let (colptr, rows, vals) = (&self.colptr[..m + 1], &self.rows[..], &self.vals[..]);
        for j in (0..m).rev() {
            let (a, b) = (colptr[j] as usize, colptr[j + 1] as usize);
            x[j] -= gather_dot(&rows[a..b], &vals[a..b], &x);
        }
        for (k, &v) in perm.iter().zip(&x) {
            z[*k as usize] = v;
        }
    }
}

/// Σ vₖ x[idxₖ] with four partial sums (lane k mod 4, combined pairwise): a fixed order.
#[inline]
fn gather_dot(idx: &[u32], v: &[f32], x: &[f64]) -> f64 {
    let n = idx.len().min(v.len());
    let (idx, v) = (&idx[..n], &v[..n]);
    let mut acc = [0.0f64; 4];
    let n4 = n / 4 * 4;
    for (ic, vc) in idx[..n4].chunks_exact(4).zip(v[..n4].chunks_exact(4)) {
        for l in 0..4 {
            acc[l] += f64::from(vc[l]) * x[ic[l] as usize];
        }
    }
    for k in n4..n {
        acc[k - n4] += f64::from(v[k]) * x[idx[k] as usize];
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3])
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
