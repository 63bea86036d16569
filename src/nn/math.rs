//! Numeric helpers shared by the layers, the bottom of the nn module: the portable matrix
//! product, a vectorisable `exp`, CPU-feature dispatch for the element-wise loops, and
//! small array helpers. It uses no other nn file.
//!
//! The portable matrix product goes to `matrixmultiply` (through ndarray's
//! `general_mat_mul`), which has its own AVX-512 / AVX2 kernels; `kernels.rs` uses it where
//! its hand-blocked AVX-512 / AVX2+FMA kernels do not run. The element-wise loops (gates, ReLU, Adam)
//! are plain Rust that LLVM vectorises; [`multiversion!`] compiles them once per
//! instruction set and picks one at run time, because the crate is built for baseline
//! x86-64 (SSE2), where a GRU gate loop would run at a quarter of the width the CPU has.

use ndarray::linalg::general_mat_mul;
use ndarray::{Array2, ArrayView2, ArrayViewMut2};

/// `c = alpha · a · b + beta · c`, single-threaded (parallelism is across batch shards).
#[inline]
pub fn gemm(
    alpha: f32,
    a: ArrayView2<f32>,
    b: ArrayView2<f32>,
    beta: f32,
    c: &mut ArrayViewMut2<f32>,
) {
    general_mat_mul(alpha, &a, &b, beta, c);
}

/// Compiles the body once for AVX-512, once for AVX2+FMA and once for the baseline, and
/// calls the best one the CPU supports. The result of a given input is the same on every
/// call on one machine (the choice is fixed per machine), so determinism is unaffected.
macro_rules! multiversion {
    ($(#[$meta:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? $body:block) => {
        $(#[$meta])*
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[inline(always)]
            fn portable($($arg: $ty),*) $(-> $ret)? $body

            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
                fn avx512($($arg: $ty),*) $(-> $ret)? { portable($($arg),*) }
                #[target_feature(enable = "avx2,fma")]
                fn avx2($($arg: $ty),*) $(-> $ret)? { portable($($arg),*) }

                if std::is_x86_feature_detected!("avx512f") && std::is_x86_feature_detected!("avx512vl") {
                    // SAFETY: the CPU was just checked for these features.
                    return unsafe { avx512($($arg),*) };
                }
                if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
                    // SAFETY: as above.
                    return unsafe { avx2($($arg),*) };
                }
            }
            portable($($arg),*)
        }
    };
}
pub(crate) use multiversion;

/// Resizes `a` to `rows × cols` if it is not already; contents are then unspecified.
pub(crate) fn ensure_shape(a: &mut Array2<f32>, rows: usize, cols: usize) {
    if a.dim() != (rows, cols) {
        *a = Array2::zeros((rows, cols));
    }
}

/// `out[j] += Σ_i a[i, j]`, row by row so the inner loop is contiguous and vectorises.
pub(crate) fn add_column_sums(a: ArrayView2<f32>, out: &mut [f32]) {
    assert_eq!(a.ncols(), out.len());
    for row in a.rows() {
        match row.as_slice() {
            Some(row) => add_slice(out, row),
            None => out.iter_mut().zip(row.iter()).for_each(|(o, x)| *o += x),
        }
    }
}

multiversion! {
    fn add_slice(dst: &mut [f32], src: &[f32]) {
        dst.iter_mut().zip(src).for_each(|(d, s)| *d += s);
    }
}

/// e^x to about 2 ulp for x in [-87, 88] (clamped outside), written without branches or
/// calls so that loops over it vectorise; libm's `expf` is a scalar call and would make
/// the GRU's gate loop cost more than its matrix products.
#[inline(always)]
pub fn exp(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    // ln 2 split in a part exact in f32 and a remainder (Cody–Waite), so r below is exact.
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    // 1.5·2^23: adding it rounds to an integer and leaves that integer in the low bits.
    const ROUND: f32 = 12_582_912.0;
    let x = x.clamp(-87.0, 88.0);
    let k = x.mul_add(LOG2E, ROUND);
    let n = k - ROUND;
    let r = n.mul_add(-LN2_LO, n.mul_add(-LN2_HI, x));
    // Minimax polynomial for e^r on [-ln2/2, ln2/2] (Cephes expf).
    let mut p = 1.987_569_1e-4_f32;
    p = p.mul_add(r, 1.398_199_9e-3);
    p = p.mul_add(r, 8.333_452e-3);
    p = p.mul_add(r, 4.166_579_6e-2);
    p = p.mul_add(r, 1.666_666_5e-1);
    p = p.mul_add(r, 0.5);
    let er = (p * r).mul_add(r, r) + 1.0;
    // 2^n from the integer sitting in k's mantissa: n + 127 shifted into the exponent.
    let n_int = (k.to_bits() as i32).wrapping_sub(0x4B40_0000);
    let two_n = f32::from_bits(((n_int + 127) as u32) << 23);
    er * two_n
}

/// Logistic sigmoid 1 / (1 + e^-x), stable for all x (exp is clamped).
#[inline(always)]
pub fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + exp(-x))
}

/// tanh through the sigmoid: tanh x = 2σ(2x) − 1 (absolute error below 1e-7).
#[inline(always)]
pub fn tanh(x: f32) -> f32 {
    2.0 * sigmoid(2.0 * x) - 1.0
}

/// log(1 + e^x) without overflow or loss of precision for large |x|.
#[inline]
pub fn softplus(x: f32) -> f32 {
    if x > 0.0 {
        x + (-x).exp().ln_1p()
    } else {
        x.exp().ln_1p()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_sigmoid_tanh_match_libm() {
        let mut worst_exp = 0.0f64;
        let mut worst_tanh = 0.0f64;
        let mut x = -30.0f32;
        while x < 30.0 {
            let rel = ((exp(x) as f64 - (x as f64).exp()) / (x as f64).exp()).abs();
            worst_exp = worst_exp.max(rel);
            worst_tanh = worst_tanh.max((tanh(x) as f64 - (x as f64).tanh()).abs());
            x += 0.0137;
        }
        assert!(worst_exp < 3e-7, "exp rel err {worst_exp}");
        assert!(worst_tanh < 2e-7, "tanh abs err {worst_tanh}");
        assert_eq!(sigmoid(-200.0), sigmoid(-88.0));
        assert!(sigmoid(-200.0) >= 0.0 && sigmoid(200.0) == 1.0);
        assert!((softplus(100.0) - 100.0).abs() < 1e-6 && softplus(-100.0) > 0.0);
    }
}
