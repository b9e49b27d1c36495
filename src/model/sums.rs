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

/// NaN-sticky maximum of two values: a NaN in either gives NaN. `f64::max` returns the other
/// operand when one is NaN, so `fold(0.0, f64::max)` silently drops a diverged value — a
/// maximum force or displacement must show it instead.
#[inline(always)]
pub fn max_sticky(m: f64, x: f64) -> f64 {
    // A NaN `m` stays: `x > NaN` is false.
    if x > m || x.is_nan() {
        x
    } else {
        m
    }
}

/// The NaN-sticky maximum of a sequence, starting from 0 (for non-negative quantities: squared
/// forces, displacements, radii): NaN if any element is NaN.
pub fn sticky_max(values: impl IntoIterator<Item = f64>) -> f64 {
    values.into_iter().fold(0.0, max_sticky)
}

#[cfg(test)]
mod sticky_tests {
    use super::*;

    /// The sticky maximum keeps a NaN wherever it appears (first, middle, last), where
    /// `fold(0.0, f64::max)` drops it; without NaN it is the ordinary maximum.
    #[test]
    fn sticky_max_keeps_nan_where_f64_max_drops_it() {
        for seq in [
            vec![f64::NAN, 1.0, 2.0],
            vec![1.0, f64::NAN, 2.0],
            vec![1.0, 2.0, f64::NAN],
        ] {
            assert!(seq.iter().copied().fold(0.0, f64::max) == 2.0);
            assert!(sticky_max(seq.iter().copied()).is_nan(), "{seq:?}");
        }
        assert_eq!(sticky_max([3.0, 1.0, 7.5, 2.0]), 7.5);
        assert_eq!(sticky_max(std::iter::empty()), 0.0);
        assert!(max_sticky(f64::NAN, 1.0).is_nan() && max_sticky(1.0, f64::NAN).is_nan());
        assert_eq!(max_sticky(f64::INFINITY, 1.0), f64::INFINITY);
    }
}
