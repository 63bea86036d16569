use super::Mode;
use std::arch::x86_64::*;

const ROWS: usize = 6;

/// `c = epilogue(init + a·b)` over the packed panels of `b` (see `with_packed`).
#[allow(clippy::too_many_arguments)]
#[target_feature(enable = "avx2,fma")]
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
        let ldb = width.div_ceil(16) * 16;
        let chunk = Mode {
            bias: mode.bias.map(|p| p.add(n0)),
            act: mode.act.map(|(p, ld)| (p.add(n0), ld)),
            ..mode
        };
        let c = c.add(n0);
        let mut m0 = 0;
        while m0 < m {
            let rows = (m - m0).min(ROWS);
            let at = Mode {
                act: chunk.act.map(|(p, ld)| (p.add(m0 * ld), ld)),
                ..chunk
            };
            let (a, c) = (a.add(m0 * lda), c.add(m0 * ldc));
            by_rows(rows, width, k, a, lda, 1, panel, ldb, c, ldc, at);
            m0 += ROWS;
        }
        panel = panel.add(k * ldb);
        n0 += 64;
    }
}

/// `c[O, I] += Σ_m a[m, o]·b[m, i]`: the same tiles with the roles of the strides
/// swapped (tile rows walk a's columns, the K loop walks its rows).
#[allow(clippy::too_many_arguments)]
#[target_feature(enable = "avx2,fma")]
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
    let mut o0 = 0;
    while o0 < o {
        let rows = (o - o0).min(ROWS);
        by_rows(
            rows,
            i,
            m,
            a.add(o0),
            1,
            lda,
            b,
            ldb,
            c.add(o0 * ldc),
            ldc,
            accumulate,
        );
        o0 += ROWS;
    }
}

/// `rows` (≤ 6) rows of output across `width` columns, in column blocks of 16.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn by_rows(
    rows: usize,
    width: usize,
    k: usize,
    a: *const f32,
    a_row: usize,
    a_k: usize,
    b: *const f32,
    ldb: usize,
    c: *mut f32,
    ldc: usize,
    mode: Mode,
) {
    macro_rules! columns {
        ($($r:literal)*) => {
            match rows {
                $($r => columns::<$r>(width, k, a, a_row, a_k, b, ldb, c, ldc, mode),)*
                _ => unreachable!("tiles are at most {ROWS} rows"),
            }
        };
    }
    columns!(1 2 3 4 5 6)
}

#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn columns<const R: usize>(
    width: usize,
    k: usize,
    a: *const f32,
    a_row: usize,
    a_k: usize,
    b: *const f32,
    ldb: usize,
    c: *mut f32,
    ldc: usize,
    mode: Mode,
) {
    let mut j = 0;
    while j < width {
        let columns = (width - j).min(16);
        let block = Mode {
            bias: mode.bias.map(|p| p.add(j)),
            act: mode.act.map(|(p, ld)| (p.add(j), ld)),
            ..mode
        };
        let (b, c) = (b.add(j), c.add(j));
        if columns > 8 {
            tile::<2, R>(
                k,
                a,
                a_row,
                a_k,
                b,
                ldb,
                c,
                ldc,
                lane_mask(columns - 8),
                block,
            );
        } else {
            tile::<1, R>(k, a, a_row, a_k, b, ldb, c, ldc, lane_mask(columns), block);
        }
        j += 16;
    }
}

/// The first `lanes` (1..=8) lanes on, for masked loads and stores.
#[inline(always)]
unsafe fn lane_mask(lanes: usize) -> __m256i {
    let index = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    _mm256_cmpgt_epi32(_mm256_set1_epi32(lanes as i32), index)
}

#[inline(always)]
unsafe fn load(p: *const f32, is_last: bool, last: __m256i) -> __m256 {
    if is_last {
        _mm256_maskload_ps(p, last)
    } else {
        _mm256_loadu_ps(p)
    }
}

#[inline(always)]
unsafe fn store(p: *mut f32, v: __m256, is_last: bool, last: __m256i) {
    if is_last {
        _mm256_maskstore_ps(p, last, v)
    } else {
        _mm256_storeu_ps(p, v)
    }
}

/// One R × (8·Z) tile of `c = epilogue(init + Σ_k a(r, k)·b[k, :])`, where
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
    last: __m256i,
    mode: Mode,
) {
    let mut acc = [[_mm256_setzero_ps(); Z]; R];
    if let Some(bias) = mode.bias {
        for z in 0..Z {
            let v = load(bias.add(8 * z), z + 1 == Z, last);
            for row in acc.iter_mut() {
                row[z] = v;
            }
        }
    } else if !mode.zero {
        for (r, row) in acc.iter_mut().enumerate() {
            for (z, v) in row.iter_mut().enumerate() {
                *v = load(c.add(r * ldc + 8 * z), z + 1 == Z, last);
            }
        }
    }
    for kk in 0..k {
        let bp = b.add(kk * ldb);
        let mut bv = [_mm256_setzero_ps(); Z];
        for (z, v) in bv.iter_mut().enumerate() {
            *v = load(bp.add(8 * z), z + 1 == Z, last);
        }
        let ap = a.add(kk * a_k);
        for (r, row) in acc.iter_mut().enumerate() {
            let av = _mm256_set1_ps(*ap.add(r * a_row));
            for z in 0..Z {
                row[z] = _mm256_fmadd_ps(av, bv[z], row[z]);
            }
        }
    }
    let zero = _mm256_setzero_ps();
    for (r, row) in acc.iter_mut().enumerate() {
        for (z, v) in row.iter_mut().enumerate() {
            let is_last = z + 1 == Z;
            if mode.relu {
                *v = _mm256_max_ps(*v, zero);
            }
            if let Some((act, ld)) = mode.act {
                let y = load(act.add(r * ld + 8 * z), is_last, last);
                let positive = _mm256_cmp_ps::<_CMP_GT_OQ>(y, zero);
                *v = _mm256_and_ps(positive, *v);
            }
            store(c.add(r * ldc + 8 * z), *v, is_last, last);
        }
    }
}
