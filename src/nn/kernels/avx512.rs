use super::Mode;
use std::arch::x86_64::*;

/// Column panels of 64 (4 zmm); rows per tile chosen so a tile fills ~24 registers.
/// `b` holds the packed panels (see `with_packed`), zero-padded to whole registers.
#[allow(clippy::too_many_arguments)]
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn matmul(
    m: usize,
    k: usize,
    n: usize,
    a: *const f32,
    lda: usize,
    b: *const f32,
    c: *mut f32,
    ldc: usize,
    mode: Mode,
) {
    let mut n0 = 0;
    let mut panel = b;
    while n0 < n {
        let width = (n - n0).min(64);
        let registers = width.div_ceil(16);
        let last = lane_mask(width - 16 * (registers - 1));
        let chunk = Mode {
            bias: mode.bias.map(|p| p.add(n0)),
            act: mode.act.map(|(p, ld)| (p.add(n0), ld)),
            ..mode
        };
        let (ldb, c) = (16 * registers, c.add(n0));
        match registers {
            4 => row_tiles::<4, 6>(m, k, a, lda, panel, ldb, c, ldc, last, chunk),
            3 => row_tiles::<3, 8>(m, k, a, lda, panel, ldb, c, ldc, last, chunk),
            2 => row_tiles::<2, 12>(m, k, a, lda, panel, ldb, c, ldc, last, chunk),
            _ => row_tiles::<1, 12>(m, k, a, lda, panel, ldb, c, ldc, last, chunk),
        }
        panel = panel.add(k * ldb);
        n0 += 64;
    }
}

/// `c[O, I] += Σ_m a[m, o]·b[m, i]`: the same tiles with the roles of the strides
/// swapped (tile rows walk a's columns, the K loop walks its rows).
#[allow(clippy::too_many_arguments)]
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn matmul_at_b(
    m: usize,
    o: usize,
    i: usize,
    a: *const f32,
    lda: usize,
    b: *const f32,
    ldb: usize,
    c: *mut f32,
    ldc: usize,
) {
    let accumulate = Mode {
        zero: false,
        bias: None,
        relu: false,
        act: None,
    };
    let mut i0 = 0;
    while i0 < i {
        let width = (i - i0).min(64);
        let registers = width.div_ceil(16);
        let last = lane_mask(width - 16 * (registers - 1));
        let (b, c) = (b.add(i0), c.add(i0));
        let mut o0 = 0;
        macro_rules! tiles {
            ($z:literal, $r:literal) => {{
                while o0 + $r <= o {
                    tile::<$z, $r>(
                        m,
                        a.add(o0),
                        1,
                        lda,
                        b,
                        ldb,
                        c.add(o0 * ldc),
                        ldc,
                        last,
                        accumulate,
                    );
                    o0 += $r;
                }
                if o0 < o {
                    tail::<$z>(
                        o - o0,
                        m,
                        a.add(o0),
                        1,
                        lda,
                        b,
                        ldb,
                        c.add(o0 * ldc),
                        ldc,
                        last,
                        accumulate,
                    );
                }
            }};
        }
        match registers {
            4 => tiles!(4, 6),
            3 => tiles!(3, 8),
            2 => tiles!(2, 12),
            _ => tiles!(1, 12),
        }
        i0 += 64;
    }
}

#[inline(always)]
fn lane_mask(lanes: usize) -> __mmask16 {
    if lanes >= 16 {
        0xFFFF
    } else {
        ((1u32 << lanes) - 1) as __mmask16
    }
}

#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn row_tiles<const Z: usize, const R: usize>(
    m: usize,
    k: usize,
    a: *const f32,
    lda: usize,
    b: *const f32,
    ldb: usize,
    c: *mut f32,
    ldc: usize,
    last: __mmask16,
    mode: Mode,
) {
    let mut m0 = 0;
    let at = |mode: Mode, m0: usize| Mode {
        act: mode.act.map(|(p, ld)| (p.add(m0 * ld), ld)),
        ..mode
    };
    while m0 + R <= m {
        tile::<Z, R>(
            k,
            a.add(m0 * lda),
            lda,
            1,
            b,
            ldb,
            c.add(m0 * ldc),
            ldc,
            last,
            at(mode, m0),
        );
        m0 += R;
    }
    if m0 < m {
        tail::<Z>(
            m - m0,
            k,
            a.add(m0 * lda),
            lda,
            1,
            b,
            ldb,
            c.add(m0 * ldc),
            ldc,
            last,
            at(mode, m0),
        );
    }
}

/// The last `rows` (< 12) rows as one tile of exactly that height, so tails keep as
/// many independent accumulators as the shape allows (single-row tiles would leave
/// the FMA units waiting on their 4-cycle latency).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn tail<const Z: usize>(
    rows: usize,
    k: usize,
    a: *const f32,
    a_row: usize,
    a_k: usize,
    b: *const f32,
    ldb: usize,
    c: *mut f32,
    ldc: usize,
    last: __mmask16,
    mode: Mode,
) {
    macro_rules! by_rows {
        ($($r:literal)*) => {
            match rows {
                $($r => tile::<Z, $r>(k, a, a_row, a_k, b, ldb, c, ldc, last, mode),)*
                _ => unreachable!("tails are shorter than the widest tile"),
            }
        };
    }
    by_rows!(1 2 3 4 5 6 7 8 9 10 11)
}

#[inline(always)]
unsafe fn load(p: *const f32, is_last: bool, last: __mmask16) -> __m512 {
    if is_last {
        _mm512_maskz_loadu_ps(last, p)
    } else {
        _mm512_loadu_ps(p)
    }
}

#[inline(always)]
unsafe fn store(p: *mut f32, v: __m512, is_last: bool, last: __mmask16) {
    if is_last {
        _mm512_mask_storeu_ps(p, last, v)
    } else {
        _mm512_storeu_ps(p, v)
    }
}

/// One R × (16·Z) tile of `c = epilogue(init + Σ_k a(r, k)·b[k, :])`, where
/// a(r, k) = `a[r·a_row + k·a_k]`. The last register column is masked to `last`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn tile<const Z: usize, const R: usize>(
    k: usize,
    a: *const f32,
    a_row: usize,
    a_k: usize,
    b: *const f32,
    ldb: usize,
    c: *mut f32,
    ldc: usize,
    last: __mmask16,
    mode: Mode,
) {
    let mut acc = [[_mm512_setzero_ps(); Z]; R];
    if let Some(bias) = mode.bias {
        for z in 0..Z {
            let v = load(bias.add(16 * z), z + 1 == Z, last);
            for row in acc.iter_mut() {
                row[z] = v;
            }
        }
    } else if !mode.zero {
        for (r, row) in acc.iter_mut().enumerate() {
            for (z, v) in row.iter_mut().enumerate() {
                *v = load(c.add(r * ldc + 16 * z), z + 1 == Z, last);
            }
        }
    }
    for kk in 0..k {
        let bp = b.add(kk * ldb);
        let mut bv = [_mm512_setzero_ps(); Z];
        for (z, v) in bv.iter_mut().enumerate() {
            *v = load(bp.add(16 * z), z + 1 == Z, last);
        }
        let ap = a.add(kk * a_k);
        for (r, row) in acc.iter_mut().enumerate() {
            let av = _mm512_set1_ps(*ap.add(r * a_row));
            for z in 0..Z {
                row[z] = _mm512_fmadd_ps(av, bv[z], row[z]);
            }
        }
    }
    let zero = _mm512_setzero_ps();
    for (r, row) in acc.iter_mut().enumerate() {
        for (z, v) in row.iter_mut().enumerate() {
            let is_last = z + 1 == Z;
            if mode.relu {
                *v = _mm512_max_ps(*v, zero);
            }
            if let Some((act, ld)) = mode.act {
                let y = load(act.add(r * ld + 16 * z), is_last, last);
                let positive = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(y, zero);
                *v = _mm512_maskz_mov_ps(positive, *v);
            }
            store(c.add(r * ldc + 16 * z), *v, is_last, last);
        }
    }
}
