//! Reductions with a fixed summation order and eight independent partial sums: element k goes
//! to lane k mod 8, the lanes are added pairwise at the end. The order is part of the code, so
//! results are bit-reproducible whatever the compiler or CPU does, and eight chains hide the
//! floating-point add latency (a single running sum is latency-bound: ~4 cycles per element).

const LANES: usize = 8;

/// The final pairwise sum of eight lanes, in the order of [`dot`] and [`sum`] (for loops that
/// fuse a reduction into other work and must give the same bits).
#[inline(always)]
pub fn combine8(acc: [f64; LANES]) -> f64 {
    ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]))
}

/// Σ aₖ bₖ.
#[inline]
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; LANES];
    let full = n / LANES * LANES;
    for k0 in (0..full).step_by(LANES) {
        for l in 0..LANES {
            acc[l] += a[k0 + l] * b[k0 + l];
        }
    }
    for k in full..n {
        acc[k - full] += a[k] * b[k];
    }
    combine8(acc)
}

/// Σ aₖ.
#[inline]
pub fn sum(a: &[f64]) -> f64 {
    let n = a.len();
    let mut acc = [0.0f64; LANES];
    let full = n / LANES * LANES;
    for k0 in (0..full).step_by(LANES) {
        for l in 0..LANES {
            acc[l] += a[k0 + l];
        }
    }
    for k in full..n {
        acc[k - full] += a[k];
    }
    combine8(acc)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sums_agree_with_exact_values() {
        // Integers below 2^53 sum exactly in any order.
        let a: Vec<f64> = (0..1003).map(|k| k as f64).collect();
        let b: Vec<f64> = (0..1003).map(|k| (k % 7) as f64).collect();
        assert_eq!(sum(&a), (1002.0 * 1003.0) / 2.0);
        let want: f64 = (0..1003).map(|k| (k * (k % 7)) as f64).sum();
        assert_eq!(dot(&a, &b), want);
        assert_eq!(sum(&[]), 0.0);
        assert_eq!(dot(&[2.0], &[3.5]), 7.0);
    }
}
