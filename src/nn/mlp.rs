//! Multi-layer perceptron: Linear layers with ReLU between them (none after the last),
//! e.g. the shared Q-net 21-64-64-5 and the reward model 23-128-128-1.

use ndarray::{s, Array2, ArrayView2, ArrayViewMut2};

use super::kernels::{matmul, matmul_at_b, Epilogue, Init, Layout, PackedSet};
use super::linear::Linear;
use super::math::ensure_shape;
use super::{Params, Tensor, TensorMut};
use crate::rng::Rng;

#[derive(Clone, Debug, PartialEq)]
pub struct Mlp {
    /// Tensors are named `{i}.weight`, `{i}.bias`, as in a PyTorch `nn.Sequential` without
    /// the ReLU slots (which hold no parameters).
    pub layers: Vec<Linear>,
}

/// What a training forward keeps for backward: a copy of the input and every layer's
/// output, plus scratch for the backward pass. Reuse one tape across steps: buffers are
/// reallocated only when the batch size changes.
#[derive(Clone, Debug, Default)]
pub struct MlpTape {
    input: Array2<f32>,
    /// `outputs[i]` is the (post-ReLU) output of layer i; the last one the network output.
    outputs: Vec<Array2<f32>>,
    /// `block_grads[i]`: ∂L/∂(input of layer i) for one row block (i ≥ 1).
    block_grads: Vec<Array2<f32>>,
    /// ∂L/∂input for all rows, when asked for.
    input_grad: Array2<f32>,
    /// Whether the first layer's output was left out of `outputs` (see [`recompute_first`]);
    /// `first_block` then holds it for one row block at a time.
    first_recomputed: bool,
    first_block: Array2<f32>,
}

/// Whether a training forward should drop the first layer's output and backward recompute
/// it block by block. With a narrow input (≤ 32 features, e.g. the reward model's 23) the
/// first layer is cheap (a sixth of the 23-128-128-1 network's FLOPs), while storing its
/// output for a large batch writes and later rereads a whole-batch array (10 MB at
/// 19 968 × 128), and memory bandwidth is the scarce resource on this kind of machine.
fn recompute_first(mlp: &Mlp, rows: usize) -> bool {
    mlp.layers.len() >= 2 && mlp.inputs() <= 32 && rows * mlp.layers[0].outputs() >= 1 << 20
}

/// Reusable buffers for [`Mlp::infer`]: after the first call with a given batch size an
/// inference allocates nothing.
#[derive(Clone, Debug, Default)]
pub struct MlpWorkspace {
    /// One row block of each hidden layer's output.
    hidden: Vec<Array2<f32>>,
    out: Array2<f32>,
}

/// Rows per block: forward and backward run all layers on one block of rows before the
/// next, so a block's activations and gradients (≤ 256 × 128 floats each) stay in L2
/// instead of streaming whole-batch intermediates through memory between layers.
const ROW_BLOCK: usize = 256;

fn row_blocks(rows: usize) -> impl Iterator<Item = std::ops::Range<usize>> {
    (0..rows)
        .step_by(ROW_BLOCK)
        .map(move |start| start..(start + ROW_BLOCK).min(rows))
}

impl Mlp {
    /// `sizes = [in, hidden…, out]`, layers initialised in order from `rng`.
    pub fn new(sizes: &[usize], rng: &mut Rng) -> Self {
        assert!(
            sizes.len() >= 2,
            "an MLP needs at least an input and an output size"
        );
        let layers = sizes
            .windows(2)
            .map(|w| Linear::new(w[0], w[1], rng))
            .collect();
        Mlp { layers }
    }

    pub fn inputs(&self) -> usize {
        self.layers[0].inputs()
    }

    pub fn outputs(&self) -> usize {
        self.layers[self.layers.len() - 1].outputs()
    }

    /// `[in, hidden…, out]`, as [`Mlp::new`] takes them.
    pub fn sizes(&self) -> Vec<usize> {
        std::iter::once(self.inputs())
            .chain(self.layers.iter().map(|l| l.outputs()))
            .collect()
    }

    /// Training forward: fills `tape` (read the result with [`MlpTape::output`]).
    pub fn forward_train(&self, x: ArrayView2<f32>, tape: &mut MlpTape) {
        ensure_shape(&mut tape.input, x.nrows(), self.inputs());
        tape.input.assign(&x);
        self.forward_keeping(x, tape);
    }

    /// Backward of the last [`Mlp::forward_train`]: adds parameter gradients to `grads`.
    pub fn backward(&self, tape: &mut MlpTape, d_out: ArrayView2<f32>, grads: &mut Mlp) {
        let input = std::mem::take(&mut tape.input);
        self.backward_from(input.view(), tape, d_out, grads, false);
        tape.input = input;
    }

    /// As [`Mlp::backward`], and also returns ∂L/∂input (a view into the tape).
    pub fn backward_with_input_grad<'t>(
        &self,
        tape: &'t mut MlpTape,
        d_out: ArrayView2<f32>,
        grads: &mut Mlp,
    ) -> ArrayView2<'t, f32> {
        let input = std::mem::take(&mut tape.input);
        self.backward_from(input.view(), tape, d_out, grads, true);
        tape.input = input;
        tape.input_grad.view()
    }

    /// Training forward that does not copy the input: for models that keep it themselves
    /// and pass the same `x` to [`Mlp::backward_from`].
    pub(crate) fn forward_keeping(&self, x: ArrayView2<f32>, tape: &mut MlpTape) {
        let rows = x.nrows();
        assert_eq!(x.ncols(), self.inputs(), "MLP input width");
        let depth = self.layers.len();
        let skip_first = recompute_first(self, rows);
        tape.first_recomputed = skip_first;
        tape.outputs.resize_with(depth, Default::default);
        for (i, (out, layer)) in tape.outputs.iter_mut().zip(&self.layers).enumerate() {
            if i == 0 && skip_first {
                ensure_shape(&mut tape.first_block, ROW_BLOCK.min(rows), layer.outputs());
            } else {
                ensure_shape(out, rows, layer.outputs());
            }
        }
        let weights = PackedSet::new(
            self.layers.iter().map(|l| l.weight.view()),
            Layout::Transposed,
        );
        let MlpTape {
            outputs,
            first_block,
            ..
        } = tape;
        let epilogue = |i: usize| {
            if i + 1 < depth {
                Epilogue::Relu
            } else {
                Epilogue::None
            }
        };
        let bias = |i: usize| self.layers[i].bias.as_slice().expect("contiguous");
        for block in row_blocks(rows) {
            let len = block.len();
            let x_block = x.slice(s![block.clone(), ..]);
            // With `skip_first`, a block-sized buffer that layer 1 reads right away, from L2.
            let first_out = if skip_first {
                first_block.slice_mut(s![..len, ..])
            } else {
                outputs[0].slice_mut(s![block.clone(), ..])
            };
            matmul(
                x_block,
                &weights.get(0),
                first_out,
                Init::Bias(bias(0)),
                epilogue(0),
            );
            for i in 1..depth {
                let (done, rest) = outputs.split_at_mut(i);
                let input = if i == 1 && skip_first {
                    first_block.slice(s![..len, ..])
                } else {
                    done[i - 1].slice(s![block.clone(), ..])
                };
                let out = rest[0].slice_mut(s![block.clone(), ..]);
                matmul(
                    input,
                    &weights.get(i),
                    out,
                    Init::Bias(bias(i)),
                    epilogue(i),
                );
            }
        }
    }

    /// Backward given the forward's input `x`; with `want_input_grad` leaves ∂L/∂x in the
    /// tape (read it with [`MlpTape::input_grad`]).
    pub(crate) fn backward_from(
        &self,
        x: ArrayView2<f32>,
        tape: &mut MlpTape,
        d_out: ArrayView2<f32>,
        grads: &mut Mlp,
        want_input_grad: bool,
    ) {
        let depth = self.layers.len();
        assert_eq!(tape.outputs.len(), depth, "backward without forward_train");
        assert_eq!(
            grads.layers.len(),
            depth,
            "gradient model has another depth"
        );
        let rows = x.nrows();
        assert_eq!(d_out.dim(), (rows, self.outputs()), "MLP d_out shape");
        tape.block_grads.resize_with(depth, Default::default);
        for (i, layer) in self.layers.iter().enumerate().skip(1) {
            ensure_shape(
                &mut tape.block_grads[i],
                ROW_BLOCK.min(rows),
                layer.inputs(),
            );
        }
        if want_input_grad {
            ensure_shape(&mut tape.input_grad, rows, self.inputs());
        }
        let first = usize::from(!want_input_grad);
        let weights = PackedSet::new(
            self.layers.iter().skip(first).map(|l| l.weight.view()),
            Layout::AsIs,
        );
        let recomputed = tape.first_recomputed;
        // Only needed to rebuild the first layer's output when the forward dropped it.
        let first_layer =
            recomputed.then(|| PackedSet::new([self.layers[0].weight.view()], Layout::Transposed));
        let MlpTape {
            outputs,
            block_grads,
            input_grad,
            first_block,
            ..
        } = tape;
        for block in row_blocks(rows) {
            let len = block.len();
            if let Some(first_layer) = &first_layer {
                // The same kernel on the same rows as in the forward: bit-identical.
                let bias = self.layers[0].bias.as_slice().expect("contiguous");
                let out = first_block.slice_mut(s![..len, ..]);
                matmul(
                    x.slice(s![block.clone(), ..]),
                    &first_layer.get(0),
                    out,
                    Init::Bias(bias),
                    Epilogue::Relu,
                );
            }
            for i in (0..depth).rev() {
                let input = match i {
                    0 => x.slice(s![block.clone(), ..]),
                    1 if recomputed => first_block.slice(s![..len, ..]),
                    _ => outputs[i - 1].slice(s![block.clone(), ..]),
                };
                let (lower, upper) = block_grads.split_at_mut(i + 1);
                let d_here = if i + 1 == depth {
                    d_out.slice(s![block.clone(), ..])
                } else {
                    upper[0].slice(s![..len, ..])
                };
                let layer_grads = &mut grads.layers[i];
                let bias = layer_grads.bias.as_slice_mut().expect("contiguous");
                matmul_at_b(d_here, input, layer_grads.weight.view_mut(), Some(bias));
                if i > 0 {
                    // ∂L/∂(this layer's input), through the ReLU that produced it.
                    let d_input = lower[i].slice_mut(s![..len, ..]);
                    matmul(
                        d_here,
                        &weights.get(i - first),
                        d_input,
                        Init::Zero,
                        Epilogue::ReluMask(input),
                    );
                } else if want_input_grad {
                    let d_input = input_grad.slice_mut(s![block.clone(), ..]);
                    matmul(d_here, &weights.get(0), d_input, Init::Zero, Epilogue::None);
                }
            }
        }
    }

    /// No-grad forward for rollouts; the result lives in `ws` until its next use.
    pub fn infer<'w>(&self, x: ArrayView2<f32>, ws: &'w mut MlpWorkspace) -> ArrayView2<'w, f32> {
        ensure_shape(&mut ws.out, x.nrows(), self.outputs());
        let MlpWorkspace { hidden, out } = ws;
        self.infer_blocks(x, hidden, out.view_mut());
        ws.out.view()
    }

    /// No-grad forward writing the output into a caller buffer `[rows, outputs]`.
    pub fn infer_into(&self, x: ArrayView2<f32>, ws: &mut MlpWorkspace, out: ArrayViewMut2<f32>) {
        self.infer_blocks(x, &mut ws.hidden, out);
    }

    fn infer_blocks(
        &self,
        x: ArrayView2<f32>,
        hidden: &mut Vec<Array2<f32>>,
        mut out: ArrayViewMut2<f32>,
    ) {
        let depth = self.layers.len();
        let rows = x.nrows();
        assert_eq!(x.ncols(), self.inputs(), "MLP input width");
        assert_eq!(out.dim(), (rows, self.outputs()), "MLP output shape");
        hidden.resize_with(depth - 1, Default::default);
        for (buffer, layer) in hidden.iter_mut().zip(&self.layers) {
            ensure_shape(buffer, ROW_BLOCK.min(rows), layer.outputs());
        }
        let weights = PackedSet::new(
            self.layers.iter().map(|l| l.weight.view()),
            Layout::Transposed,
        );
        for block in row_blocks(rows) {
            let len = block.len();
            for (i, layer) in self.layers.iter().enumerate() {
                let bias = layer.bias.as_slice().expect("contiguous");
                let (done, rest) = hidden.split_at_mut(i);
                let input = if i == 0 {
                    x.slice(s![block.clone(), ..])
                } else {
                    done[i - 1].slice(s![..len, ..])
                };
                if i + 1 == depth {
                    let out = out.slice_mut(s![block.clone(), ..]);
                    matmul(
                        input,
                        &weights.get(i),
                        out,
                        Init::Bias(bias),
                        Epilogue::None,
                    );
                } else {
                    let h = rest[0].slice_mut(s![..len, ..]);
                    matmul(input, &weights.get(i), h, Init::Bias(bias), Epilogue::Relu);
                }
            }
        }
    }

    /// Allocating forward, for tests and one-off evaluations.
    pub fn forward(&self, x: ArrayView2<f32>) -> Array2<f32> {
        let mut ws = MlpWorkspace::default();
        self.infer(x, &mut ws).to_owned()
    }
}

impl MlpTape {
    /// ∂L/∂input of the last backward that computed it.
    pub(crate) fn input_grad(&self) -> ArrayView2<'_, f32> {
        self.input_grad.view()
    }

    /// The network output of the last training forward.
    pub fn output(&self) -> ArrayView2<'_, f32> {
        self.outputs
            .last()
            .expect("forward_train fills the tape")
            .view()
    }
}

impl Params for Mlp {
    fn params(&self) -> Vec<Tensor<'_>> {
        let mut all = Vec::with_capacity(2 * self.layers.len());
        for (i, layer) in self.layers.iter().enumerate() {
            all.extend(
                layer
                    .params()
                    .into_iter()
                    .map(|t| t.prefixed(&i.to_string())),
            );
        }
        all
    }

    fn params_mut(&mut self) -> Vec<TensorMut<'_>> {
        let mut all = Vec::with_capacity(2 * self.layers.len());
        for (i, layer) in self.layers.iter_mut().enumerate() {
            all.extend(
                layer
                    .params_mut()
                    .into_iter()
                    .map(|t| t.prefixed(&i.to_string())),
            );
        }
        all
    }
}

/// As [`argmax_rows`] over the first `counts[row % counts.len()]` values of each row:
/// the greedy action of agents with fewer actions than the padded width (row r is
/// agent r mod agents).
pub fn argmax_rows_within(values: ArrayView2<f32>, counts: &[usize], out: &mut [usize]) {
    assert_eq!(
        values.nrows(),
        out.len(),
        "argmax_rows_within output length"
    );
    for (r, (row, best)) in values.rows().into_iter().zip(out.iter_mut()).enumerate() {
        let count = counts[r % counts.len()];
        let mut best_index = 0;
        let mut best_value = f32::NEG_INFINITY;
        for (j, &v) in row.iter().take(count).enumerate() {
            if v > best_value {
                best_value = v;
                best_index = j;
            }
        }
        *best = best_index;
    }
}

/// Index of the largest value in each row (the first one on ties, like `argmax` in
/// PyTorch and JAX), written into `out[row]`.
pub fn argmax_rows(values: ArrayView2<f32>, out: &mut [usize]) {
    assert_eq!(values.nrows(), out.len(), "argmax_rows output length");
    for (row, best) in values.rows().into_iter().zip(out.iter_mut()) {
        let mut best_index = 0;
        let mut best_value = f32::NEG_INFINITY;
        for (j, &v) in row.iter().enumerate() {
            if v > best_value {
                best_value = v;
                best_index = j;
            }
        }
        *best = best_index;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::{
        assert_grads_match, assert_input_grad_matches, assert_params_close, params_f64,
        random_array, reference_mlp, to_f64,
    };
    use crate::nn::kernels::paths::on_each;
    use crate::nn::kernels::Kernels;
    use ndarray::s;

    #[test]
    fn mlp_gradients_match_finite_differences() {
        on_each(|_path| {
            let mut rng = Rng::new(3);
            let mlp = Mlp::new(&[4, 6, 5, 3], &mut rng);
            let x = random_array((7, 4), &mut rng);
            let probe = random_array((7, 3), &mut rng);
            let probe64 = to_f64(&probe);
            let loss = |t: &[Vec<f64>], x: &Array2<f64>| (reference_mlp(x, t) * &probe64).sum();
            let point = params_f64(&mlp);
            let worst = (to_f64(&mlp.forward(x.view())) - reference_mlp(&to_f64(&x), &point))
                .fold(0.0f64, |m, d| m.max(d.abs()));
            assert!(worst < 1e-6, "forward deviates by {worst}");

            let mut tape = MlpTape::default();
            mlp.forward_train(x.view(), &mut tape);
            let mut grads = mlp.zeros_like();
            let d_x = mlp
                .backward_with_input_grad(&mut tape, probe.view(), &mut grads)
                .to_owned();
            assert_grads_match(&mlp, &grads, |t| loss(t, &to_f64(&x)));
            assert_input_grad_matches(&x, &d_x, |x| loss(&point, x));

            // backward without the input gradient gives the same parameter gradients, and a
            // second backward accumulates.
            let mut again = mlp.zeros_like();
            mlp.backward(&mut tape, probe.view(), &mut again);
            assert_eq!(again, grads);
            mlp.backward(&mut tape, probe.view(), &mut again);
            let doubled = &grads.layers[1].weight * 2.0;
            assert!(again.layers[1]
                .weight
                .iter()
                .zip(&doubled)
                .all(|(a, b)| (a - b).abs() < 1e-6));
        });
    }

    #[test]
    fn recomputing_the_first_layer_gives_the_same_gradients() {
        on_each(|_path| {
            // 8 200 rows × 128 crosses the recompute threshold; each half stays below it.
            let mut rng = Rng::new(8);
            let mlp = Mlp::new(&[23, 128, 3], &mut rng);
            let x = random_array((8200, 23), &mut rng);
            let d = random_array((8200, 3), &mut rng);
            assert!(recompute_first(&mlp, 8200) && !recompute_first(&mlp, 4100));
            let mut tape = MlpTape::default();
            mlp.forward_train(x.view(), &mut tape);
            assert_eq!(tape.output(), mlp.forward(x.view()));
            let mut whole = mlp.zeros_like();
            mlp.backward(&mut tape, d.view(), &mut whole);
            let mut halves = mlp.zeros_like();
            for rows in [s![..4100, ..], s![4100.., ..]] {
                mlp.forward_train(x.slice(rows), &mut tape);
                mlp.backward(&mut tape, d.slice(rows), &mut halves);
            }
            assert_params_close(&whole, &halves, 1e-5);
        });
    }

    #[test]
    fn deep_mlps_work_like_shallow_ones() {
        // 11 layers: more than a PackedSet holds inline (`vdn train --hidden` with 10
        // widths used to panic there). Inference equals the training forward, and the
        // gradients match finite differences.
        on_each(|_path| {
            let mut rng = Rng::new(8);
            let mut mlp = Mlp::new(&[4, 5, 6, 5, 4, 5, 6, 5, 4, 5, 6, 3], &mut rng);
            // PyTorch's init shrinks the signal layer by layer; scaled up (≈ He init),
            // 11 layers still have gradients worth checking.
            for layer in &mut mlp.layers {
                layer.weight *= 2.5;
            }
            let x = random_array((7, 4), &mut rng);
            let probe = random_array((7, 3), &mut rng);
            let probe64 = to_f64(&probe);
            let mut tape = MlpTape::default();
            mlp.forward_train(x.view(), &mut tape);
            let mut ws = MlpWorkspace::default();
            assert_eq!(mlp.infer(x.view(), &mut ws), tape.output());
            let mut grads = mlp.zeros_like();
            mlp.backward(&mut tape, probe.view(), &mut grads);
            assert_grads_match(&mlp, &grads, |t| {
                (reference_mlp(&to_f64(&x), t) * &probe64).sum()
            });
        });
    }

    #[test]
    fn inference_paths_agree_with_training_forward() {
        on_each(|_path| {
            let mut rng = Rng::new(4);
            let mlp = Mlp::new(&[21, 64, 64, 5], &mut rng);
            let x = random_array((192, 21), &mut rng);
            let mut tape = MlpTape::default();
            mlp.forward_train(x.view(), &mut tape);
            let mut ws = MlpWorkspace::default();
            assert_eq!(mlp.infer(x.view(), &mut ws), tape.output());
            let mut out = Array2::zeros((192, 5));
            mlp.infer_into(x.view(), &mut ws, out.view_mut());
            assert_eq!(out.view(), tape.output());
            // A smaller batch through the same workspace.
            let head = x.slice(ndarray::s![..10, ..]);
            assert_eq!(
                mlp.infer(head, &mut ws),
                tape.output().slice(ndarray::s![..10, ..])
            );
        });
    }

    /// Counts this thread's heap allocations, to check the inference path's promise.
    mod counting {
        use std::alloc::{GlobalAlloc, Layout, System};
        use std::cell::Cell;

        thread_local! {
            static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
        }

        pub struct Counting;

        // SAFETY: forwards to the system allocator; the counter is a const-initialised
        // thread-local Cell, which itself never allocates.
        unsafe impl GlobalAlloc for Counting {
            unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
                let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
                System.alloc(layout)
            }
            unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
                System.dealloc(ptr, layout)
            }
        }

        #[global_allocator]
        static GLOBAL: Counting = Counting;

        pub fn allocations() -> usize {
            ALLOCATIONS.with(|c| c.get())
        }
    }

    /// Heap allocations of each of `calls` calls of `f`, after one warm-up call.
    fn allocations_per_call(calls: usize, mut f: impl FnMut()) -> Vec<usize> {
        f();
        (0..calls)
            .map(|_| {
                let before = counting::allocations();
                f();
                counting::allocations() - before
            })
            .collect()
    }

    #[test]
    fn warm_inference_allocates_nothing() {
        // The rollout's Q inference (what `QPolicy::act` runs): the shared Q-net
        // 21-64-64-5 on 64 envs × 3 agents, one row each, and the greedy argmax.
        let q_net = Mlp::new(&[21, 64, 64, 5], &mut Rng::new(5));
        let q_input = random_array((64 * 3, 21), &mut Rng::new(6));
        let mut q_ws = MlpWorkspace::default();
        let mut greedy = vec![0; 64 * 3];
        // The reward model 23-128-128-1 scoring 600 rows: three row blocks.
        let reward_net = Mlp::new(&[23, 128, 128, 1], &mut Rng::new(7));
        let reward_input = random_array((600, 23), &mut Rng::new(8));
        let mut reward_out = Array2::zeros((600, 1));
        let mut reward_ws = MlpWorkspace::default();
        on_each(|path| {
            let q_calls = allocations_per_call(10, || {
                argmax_rows(q_net.infer(q_input.view(), &mut q_ws), &mut greedy);
            });
            let reward_calls = allocations_per_call(10, || {
                reward_net.infer_into(reward_input.view(), &mut reward_ws, reward_out.view_mut());
            });
            match path {
                Kernels::Avx512 | Kernels::Avx2 => {
                    assert!(
                        q_calls.iter().all(|&n| n == 0),
                        "Q inference allocated: {q_calls:?}"
                    );
                    assert!(
                        reward_calls.iter().all(|&n| n == 0),
                        "blocked inference allocated: {reward_calls:?}"
                    );
                }
                Kernels::Portable => {
                    // matrixmultiply (0.3) allocates one packing buffer in every product,
                    // so what holds here is that those are the only allocations: exactly
                    // one per product (layers × row blocks) on every warm call, none for
                    // the layers' own buffers.
                    for (calls, products) in [(&q_calls, 3), (&reward_calls, 3 * 3)] {
                        assert!(
                            calls.iter().all(|&n| n == products),
                            "{calls:?} allocations for {products} products"
                        );
                    }
                }
            }
        });
        assert!(greedy.iter().all(|&a| a < 5));
    }

    #[test]
    fn argmax_takes_first_of_ties() {
        let q =
            Array2::from_shape_vec((3, 3), vec![1.0, 3.0, 3.0, -1.0, -2.0, -3.0, 0.0, 0.0, 0.5])
                .unwrap();
        let mut a = [9; 3];
        argmax_rows(q.view(), &mut a);
        assert_eq!(a, [1, 0, 2]);
    }

    #[test]
    fn init_is_seeded_and_pytorch_scaled() {
        let a = Mlp::new(&[23, 128, 1], &mut Rng::new(9));
        let b = Mlp::new(&[23, 128, 1], &mut Rng::new(9));
        assert_eq!(a, b);
        let bound = 1.0 / 23f32.sqrt();
        assert!(a.layers[0].weight.iter().all(|w| w.abs() <= bound));
        let max = a.layers[0].weight.iter().fold(0f32, |m, w| m.max(w.abs()));
        assert!(max > 0.95 * bound);
        assert_ne!(a, Mlp::new(&[23, 128, 1], &mut Rng::new(10)));
    }
}
