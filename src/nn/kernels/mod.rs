//! Matrix products for the shapes of these networks: many rows times a small weight
//! matrix (K, N ≤ a few hundred), and weight gradients that reduce over many rows.
//!
//! On x86-64 CPUs with AVX-512 or AVX2+FMA they run hand-blocked kernels: a tile of rows
//! × columns lives in registers while the K loop streams one row of the small matrix, so
//! the large operand is read once, unpacked (a general GEMM such as matrixmultiply copies
//! it into panels first, an extra pass over it on every product), and the bias, ReLU and
//! ReLU-mask passes are folded into the tile's load and store. Both kernel sets compute
//! every output element the same way — start from 0, the bias or the old value, then one
//! fused multiply-add per k in increasing k — so they give the same bits, and a dataset or
//! model made on an AVX-512 machine is made again byte for byte on an AVX2 one. Elsewhere
//! (no AVX2+FMA, other architectures, or `MPEDS_NN_PORTABLE=1`) the same functions fall
//! back to ndarray/matrixmultiply plus plain loops, whose rounding differs ([`kernels`]
//! picks the path). The result of a call never depends on threads.

use std::cell::RefCell;

use ndarray::{ArrayView2, ArrayViewMut2, Axis};

use super::math::{add_column_sums, gemm};

/// What the output starts from before `a·b` is added.
#[derive(Clone, Copy)]
pub(crate) enum Init<'a> {
    /// `c = a·b`.
    Zero,
    /// `c = bias + a·b`, the bias broadcast over rows.
    Bias(&'a [f32]),
    /// `c += a·b`.
    Accumulate,
}

/// What is applied to the finished output.
#[derive(Clone, Copy)]
pub(crate) enum Epilogue<'a> {
    None,
    /// `c = max(c, 0)` (a hidden layer's forward).
    Relu,
    /// `c = c · [act > 0]` for `act` of c's shape (ReLU backward, by the ReLU's output).
    ReluMask(ArrayView2<'a, f32>),
}

/// The matrix-product kernels a process runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Kernels {
    /// Hand-blocked AVX-512 tiles (16 lanes).
    Avx512,
    /// Hand-blocked AVX2+FMA tiles (8 lanes), the same bits as [`Kernels::Avx512`].
    Avx2,
    /// ndarray/matrixmultiply plus separate passes (other rounding).
    Portable,
}

/// Which kernels run (the two hand-blocked sets also keep inference allocation-free;
/// matrixmultiply allocates a packing buffer per product). Decided once per process: the
/// widest of AVX-512F and AVX2+FMA the CPU has, unless `MPEDS_NN_PORTABLE=1` forces the
/// portable path (so the fallback of other CPUs can be run on this one).
///
/// In the crate's unit tests, `paths` can also force a narrower path on one thread.
pub(crate) fn kernels() -> Kernels {
    #[cfg(test)]
    if let Some(forced) = paths::forced() {
        return forced;
    }
    static KERNELS: std::sync::OnceLock<Kernels> = std::sync::OnceLock::new();
    *KERNELS.get_or_init(|| {
        if portable_requested() {
            Kernels::Portable
        } else {
            widest_kernels()
        }
    })
}

fn portable_requested() -> bool {
    std::env::var_os("MPEDS_NN_PORTABLE").is_some_and(|v| v == "1")
}

/// The widest kernels this CPU can run, whatever `MPEDS_NN_PORTABLE` says.
fn widest_kernels() -> Kernels {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx512f") {
            return Kernels::Avx512;
        }
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            return Kernels::Avx2;
        }
    }
    Kernels::Portable
}

/// Whether weights are packed into panels (both hand-blocked kernel sets read them so).
fn packs() -> bool {
    kernels() != Kernels::Portable
}

/// Test support: run a test on every matrix-product path this CPU has.
///
/// Each path is what some CPU runs, so the layer tests must pass on all of them, not only
/// on the widest one of the machine that runs them. Forcing is per thread: it does not
/// reach rayon's worker threads.
#[cfg(test)]
pub(crate) mod paths {
    use std::cell::Cell;
    use std::io::Write;

    use super::Kernels;

    thread_local! {
        static FORCED: Cell<Option<Kernels>> = const { Cell::new(None) };
    }

    pub(super) fn forced() -> Option<Kernels> {
        FORCED.with(Cell::get)
    }

    /// Runs `f` with `kernels` forced on the current thread (it must be one this CPU can
    /// run); the previous setting comes back afterwards, also when `f` panics.
    pub(crate) fn with_kernels<R>(kernels: Kernels, f: impl FnOnce() -> R) -> R {
        struct Restore(Option<Kernels>);
        impl Drop for Restore {
            fn drop(&mut self) {
                FORCED.with(|p| p.set(self.0));
            }
        }
        assert!(
            available().contains(&kernels),
            "{kernels:?} cannot run here"
        );
        let _restore = Restore(FORCED.with(|p| p.replace(Some(kernels))));
        f()
    }

    /// The paths this CPU can run, widest first; the portable one always.
    pub(crate) fn available() -> Vec<Kernels> {
        match super::widest_kernels() {
            Kernels::Avx512 => vec![Kernels::Avx512, Kernels::Avx2, Kernels::Portable],
            Kernels::Avx2 => vec![Kernels::Avx2, Kernels::Portable],
            Kernels::Portable => vec![Kernels::Portable],
        }
    }

    /// Runs `test(path)` on each path of [`available`], forced on this thread. The paths
    /// this CPU lacks are named on the test process's standard error, so that a machine
    /// without AVX-512 says what it did not check instead of passing silently.
    pub(crate) fn on_each(mut test: impl FnMut(Kernels)) {
        assert!(forced().is_none(), "on_each inside a forced section");
        let here = available();
        for missing in [Kernels::Avx512, Kernels::Avx2] {
            if !here.contains(&missing) {
                skipped(
                    &format!("{missing:?} pass"),
                    "this CPU lacks its instructions",
                );
            }
        }
        for kernels in here {
            with_kernels(kernels, || {
                assert_eq!(super::kernels(), kernels, "path not forced");
                // Captured by libtest, so shown only when the pass fails: which one it was.
                eprintln!("on the {kernels:?} path");
                test(kernels)
            });
        }
    }

    /// Reports a skipped part of the current test on the process's standard error.
    /// Written to the stream itself, not through `eprintln!`: libtest captures the
    /// latter and shows it only for failing tests, and a skip must be visible.
    pub(crate) fn skipped(what: &str, reason: &str) {
        let thread = std::thread::current();
        let test = thread.name().unwrap_or("an nn test");
        let _ = writeln!(std::io::stderr(), "{test}: {what} skipped: {reason}");
    }
}

fn rows_contiguous(a: &ArrayView2<f32>) -> bool {
    a.ncols() <= 1 || a.strides()[1] == 1
}

/// The small operand of [`matmul`], `[K, N]`: a view of it for the portable path and, for
/// the hand-blocked kernels, a copy packed into column panels of at most 64, each
/// `[K, width]` contiguous with the width rounded up to 16 (zero-filled). Contiguous panels
/// keep the K loop on consecutive cache lines; a weight row stride of 512 B would map a
/// 128-wide operand onto half of L1's sets.
pub(crate) struct Packed<'a> {
    view: ArrayView2<'a, f32>,
    panels: Option<&'a [f32]>,
}

/// How [`with_packed`] reads a weight matrix.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(crate) enum Layout {
    /// Use `w` as `[K, N]`.
    AsIs,
    /// Use `wᵀ` (the forward product `x·Wᵀ` with PyTorch's `[out, in]` weights).
    Transposed,
}

const PANEL: usize = 64;

fn panel_width(n: usize, start: usize) -> usize {
    (n - start).min(PANEL).div_ceil(16) * 16
}

thread_local! {
    /// Scratch for packed operands: a stack, so nested uses each get their own buffer.
    static PACK_BUFFERS: RefCell<Vec<Vec<f32>>> = const { RefCell::new(Vec::new()) };
}

/// Copies `view` (`[K, N]`, read from `w` with `layout`) into `buffer` as panels.
fn pack_into(buffer: &mut Vec<f32>, w: ArrayView2<f32>, view: ArrayView2<f32>, layout: Layout) {
    let (k, n) = view.dim();
    let padded: usize = (0..n)
        .step_by(PANEL)
        .map(|start| k * panel_width(n, start))
        .sum();
    // Every element is written below (values or padding), so no zero-fill is needed.
    buffer.resize(padded, 0.0);
    let mut offset = 0;
    for start in (0..n).step_by(PANEL) {
        let width = panel_width(n, start);
        let columns = (n - start).min(PANEL);
        let panel = &mut buffer[offset..offset + k * width];
        if columns < width {
            for row in panel.chunks_exact_mut(width) {
                row[columns..].fill(0.0);
            }
        }
        match layout {
            Layout::AsIs => {
                for (kk, row) in view.rows().into_iter().enumerate() {
                    let dst = &mut panel[kk * width..kk * width + columns];
                    match row.as_slice() {
                        Some(src) => dst.copy_from_slice(&src[start..start + columns]),
                        None => dst
                            .iter_mut()
                            .zip(row.iter().skip(start))
                            .for_each(|(d, &s)| *d = s),
                    }
                }
            }
            Layout::Transposed => match w.as_slice() {
                // Column j of the panel is row start + j of w. Eight rows of w at a time:
                // eight sequential read streams, one contiguous 32-byte write per k.
                Some(w) => {
                    assert!(w.len() >= (start + columns) * k && panel.len() >= k * width);
                    for j0 in (0..columns).step_by(8) {
                        let rows = (columns - j0).min(8);
                        for kk in 0..k {
                            for jj in 0..rows {
                                // SAFETY: start + j0 + jj < start + columns and kk < k, so
                                // both indices are inside the bounds asserted above; the
                                // unchecked form keeps bounds checks out of this copy,
                                // which runs on every inference call.
                                unsafe {
                                    *panel.get_unchecked_mut(kk * width + j0 + jj) =
                                        *w.get_unchecked((start + j0 + jj) * k + kk);
                                }
                            }
                        }
                    }
                }
                None => {
                    for j in 0..columns {
                        for (kk, &v) in w.row(start + j).iter().enumerate() {
                            panel[kk * width + j] = v;
                        }
                    }
                }
            },
        }
        offset += k * width;
    }
}

fn take_buffer() -> Vec<f32> {
    PACK_BUFFERS
        .with(|b| b.borrow_mut().pop())
        .unwrap_or_default()
}

fn return_buffer(buffer: Vec<f32>) {
    PACK_BUFFERS.with(|b| b.borrow_mut().push(buffer));
}

/// Runs `f` with `w` (or `wᵀ`) ready for [`matmul`]. The packing buffer is thread-local and
/// reused, so this allocates nothing once warmed up; the copy is K·N floats, small next to
/// the product it serves.
pub(crate) fn with_packed<R>(
    w: ArrayView2<f32>,
    layout: Layout,
    f: impl FnOnce(&Packed) -> R,
) -> R {
    let view = if layout == Layout::Transposed {
        w.reversed_axes()
    } else {
        w
    };
    if !packs() {
        return f(&Packed { view, panels: None });
    }
    let mut buffer = take_buffer();
    pack_into(&mut buffer, w, view, layout);
    let result = f(&Packed {
        view: view.view(),
        panels: Some(&buffer),
    });
    return_buffer(buffer);
    result
}

/// Several weight matrices packed at once (one per layer), for loops over row blocks that
/// run every layer per block. Any number of layers: the first [`INLINE_PACKED`] live in
/// fixed arrays, so that an inference call of a usual network allocates nothing; deeper
/// networks spill the rest into a Vec.
pub(crate) struct PackedSet<'w> {
    views: [Option<ArrayView2<'w, f32>>; INLINE_PACKED],
    buffers: [Vec<f32>; INLINE_PACKED],
    /// Layers from [`INLINE_PACKED`] on (empty, and unallocated, for most networks).
    spilled: Vec<(ArrayView2<'w, f32>, Vec<f32>)>,
    len: usize,
    packed: bool,
}

/// Weight matrices a [`PackedSet`] holds without allocating (the layers of one MLP).
const INLINE_PACKED: usize = 8;

impl<'w> PackedSet<'w> {
    pub(crate) fn new(
        weights: impl IntoIterator<Item = ArrayView2<'w, f32>>,
        layout: Layout,
    ) -> Self {
        let packed = packs();
        let mut set = PackedSet {
            views: [None; INLINE_PACKED],
            buffers: Default::default(),
            spilled: Vec::new(),
            len: 0,
            packed,
        };
        for w in weights {
            let view = if layout == Layout::Transposed {
                w.reversed_axes()
            } else {
                w
            };
            let mut buffer = Vec::new();
            if packed {
                buffer = take_buffer();
                pack_into(&mut buffer, w, view, layout);
            }
            if set.len < INLINE_PACKED {
                set.buffers[set.len] = buffer;
                set.views[set.len] = Some(view);
            } else {
                set.spilled.push((view, buffer));
            }
            set.len += 1;
        }
        set
    }

    pub(crate) fn get(&self, i: usize) -> Packed<'_> {
        assert!(i < self.len, "weight {i} of {}", self.len);
        let (view, buffer) = if i < INLINE_PACKED {
            (
                self.views[i].as_ref().expect("set above").view(),
                &self.buffers[i],
            )
        } else {
            let (view, buffer) = &self.spilled[i - INLINE_PACKED];
            (view.view(), buffer)
        };
        Packed {
            view,
            panels: self.packed.then(|| buffer.as_slice()),
        }
    }
}

impl Drop for PackedSet<'_> {
    fn drop(&mut self) {
        if !self.packed {
            return;
        }
        // Last first, so the next set of the same shapes pops each buffer back for the
        // same weight and never has to grow (and zero-fill) it.
        for (_, buffer) in self.spilled.iter_mut().rev() {
            return_buffer(std::mem::take(buffer));
        }
        let inline = self.len.min(INLINE_PACKED);
        for buffer in self.buffers[..inline].iter_mut().rev() {
            return_buffer(std::mem::take(buffer));
        }
    }
}

/// `c = epilogue(init + a·b)` with `a: [M, K]`, `b: [K, N]`, `c: [M, N]`.
pub(crate) fn matmul(
    a: ArrayView2<f32>,
    b: &Packed,
    mut c: ArrayViewMut2<f32>,
    init: Init,
    epilogue: Epilogue,
) {
    let (m, k) = a.dim();
    let n = b.view.ncols();
    assert_eq!(b.view.nrows(), k, "inner dimensions");
    assert_eq!(c.dim(), (m, n), "output shape");
    if let Init::Bias(bias) = init {
        assert_eq!(bias.len(), n, "bias length");
    }
    if let Epilogue::ReluMask(act) = epilogue {
        assert_eq!(act.dim(), (m, n), "mask shape");
    }
    if m == 0 || n == 0 {
        return;
    }
    let fast = rows_contiguous(&a)
        && rows_contiguous(&c.view())
        && match epilogue {
            Epilogue::ReluMask(act) => rows_contiguous(&act),
            _ => true,
        };
    #[cfg(target_arch = "x86_64")]
    if let (true, Some(panels)) = (fast, b.panels) {
        let act = match epilogue {
            Epilogue::ReluMask(act) => Some((act.as_ptr(), act.strides()[0].max(0) as usize)),
            _ => None,
        };
        let bias = match init {
            Init::Bias(bias) => Some(bias.as_ptr()),
            _ => None,
        };
        let mode = Mode {
            zero: matches!(init, Init::Zero),
            bias,
            relu: matches!(epilogue, Epilogue::Relu),
            act,
        };
        let (lda, ldc) = (
            a.strides()[0].max(0) as usize,
            c.strides()[0].max(0) as usize,
        );
        let (a, c) = (a.as_ptr(), c.as_mut_ptr());
        // SAFETY: panels exist only when `kernels()` chose a hand-blocked set, whose CPU
        // features were detected; the pointers, strides and sizes describe the views
        // checked above, which outlive the call.
        unsafe {
            match kernels() {
                Kernels::Avx512 => avx512::matmul(m, k, n, a, lda, panels.as_ptr(), c, ldc, mode),
                _ => avx2::matmul(m, k, n, a, lda, panels.as_ptr(), c, ldc, mode),
            }
        }
        return;
    }
    let _ = fast;
    matmul_portable(a, b.view, c.view_mut(), init, epilogue);
}

/// The reference path: ndarray's GEMM and separate passes.
pub(crate) fn matmul_portable(
    a: ArrayView2<f32>,
    b: ArrayView2<f32>,
    mut c: ArrayViewMut2<f32>,
    init: Init,
    epilogue: Epilogue,
) {
    let beta = match init {
        Init::Zero => 0.0,
        Init::Bias(bias) => {
            for mut row in c.rows_mut() {
                row.iter_mut().zip(bias).for_each(|(c, &b)| *c = b);
            }
            1.0
        }
        Init::Accumulate => 1.0,
    };
    gemm(1.0, a, b, beta, &mut c);
    match epilogue {
        Epilogue::None => {}
        Epilogue::Relu => c.mapv_inplace(|v| v.max(0.0)),
        Epilogue::ReluMask(act) => c.zip_mut_with(&act, |c, &y| {
            if y <= 0.0 {
                *c = 0.0;
            }
        }),
    }
}

/// Rows per block of the weight-gradient reduction: both operands' blocks stay in L2.
const REDUCTION_BLOCK: usize = 512;

/// Weight gradients: `c += aᵀ·b` and, if given, `col_sums += Σ_rows a`, with
/// `a: [M, O]` (∂L/∂output), `b: [M, I]` (the layer input), `c: [O, I]`.
pub(crate) fn matmul_at_b(
    a: ArrayView2<f32>,
    b: ArrayView2<f32>,
    mut c: ArrayViewMut2<f32>,
    mut col_sums: Option<&mut [f32]>,
) {
    let (m, o) = a.dim();
    let i = b.ncols();
    assert_eq!(b.nrows(), m, "row counts");
    assert_eq!(c.dim(), (o, i), "gradient shape");
    if let Some(sums) = &col_sums {
        assert_eq!(sums.len(), o, "bias gradient length");
    }
    let kernels = kernels();
    let fast = kernels != Kernels::Portable
        && rows_contiguous(&a)
        && rows_contiguous(&b)
        && c.is_standard_layout();
    let mut start = 0;
    while start < m {
        let end = (start + REDUCTION_BLOCK).min(m);
        let a_block = a.slice_axis(Axis(0), (start..end).into());
        let b_block = b.slice_axis(Axis(0), (start..end).into());
        #[cfg(target_arch = "x86_64")]
        if fast {
            let (lda, ldb) = (
                a.strides()[0].max(0) as usize,
                b.strides()[0].max(0) as usize,
            );
            let (a, b, c) = (a_block.as_ptr(), b_block.as_ptr(), c.as_mut_ptr());
            // SAFETY: `fast` only with a hand-blocked set whose CPU features were detected;
            // pointers and strides describe the checked views.
            unsafe {
                match kernels {
                    Kernels::Avx512 => avx512::matmul_at_b(end - start, o, i, a, lda, b, ldb, c, i),
                    _ => avx2::matmul_at_b(end - start, o, i, a, lda, b, ldb, c, i),
                }
            }
        }
        if !fast {
            gemm(1.0, a_block.t(), b_block, 1.0, &mut c);
        }
        if let Some(sums) = col_sums.as_deref_mut() {
            add_column_sums(a_block, sums);
        }
        start = end;
    }
}

/// Init and epilogue as raw pointers for the hand-blocked kernels; `act` is (pointer, row
/// stride) of the mask.
#[derive(Clone, Copy)]
struct Mode {
    zero: bool,
    bias: Option<*const f32>,
    relu: bool,
    act: Option<(*const f32, usize)>,
}

#[cfg(target_arch = "x86_64")]
mod avx512;

/// The AVX2+FMA kernels: the AVX-512 ones' arithmetic at half the width. A tile is up to
/// 6 rows × 16 columns (12 accumulators, 2 for the row of `b`, 1 broadcast: 15 of the 16
/// ymm registers); a 64-wide panel is four such column blocks, run while the tile's rows
/// of `a` are in L1. Each output element still gets its init, then one FMA per k in
/// increasing k, so the bits match the AVX-512 kernels'.
#[cfg(target_arch = "x86_64")]
mod avx2;

#[cfg(test)]
mod tests;
