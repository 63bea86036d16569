//! Multi-layer perceptron: Linear layers with ReLU between them (none after the last),
//! e.g. the shared Q-net 21-64-64-5 and the reward model 23-128-128-1.

use ndarray::{Array2, ArrayView2, ArrayViewMut2};

use super::linear::Linear;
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
    scratch: [Array2<f32>; 2],
}

/// Reusable buffers for [`Mlp::infer`]: after the first call with a given batch size an
/// inference allocates nothing.
#[derive(Clone, Debug, Default)]
pub struct MlpWorkspace {
    hidden: [Array2<f32>; 2],
    out: Array2<f32>,
}

/// Resizes `a` to `rows × cols` if it is not already; contents are then unspecified.
pub(crate) fn ensure_shape(a: &mut Array2<f32>, rows: usize, cols: usize) {
    if a.dim() != (rows, cols) {
        *a = Array2::zeros((rows, cols));
    }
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
        let slot = self.backward_from(input.view(), tape, d_out, grads, true);
        tape.input = input;
        tape.scratch[slot.expect("input gradient requested")].view()
    }

    /// Training forward that does not copy the input: for models that keep it themselves
    /// and pass the same `x` to [`Mlp::backward_from`].
    pub(crate) fn forward_keeping(&self, x: ArrayView2<f32>, tape: &mut MlpTape) {
        let rows = x.nrows();
        tape.outputs
            .resize_with(self.layers.len(), Default::default);
        for (i, layer) in self.layers.iter().enumerate() {
            let (done, rest) = tape.outputs.split_at_mut(i);
            let out = &mut rest[0];
            let input = if i == 0 { x.view() } else { done[i - 1].view() };
            ensure_shape(out, rows, layer.outputs());
            layer.forward_fused(input, out.view_mut(), i + 1 < self.layers.len());
        }
    }

    /// Backward given the forward's input `x`. Returns which scratch slot holds ∂L/∂x, if
    /// it was asked for.
    pub(crate) fn backward_from(
        &self,
        x: ArrayView2<f32>,
        tape: &mut MlpTape,
        d_out: ArrayView2<f32>,
        grads: &mut Mlp,
        want_input_grad: bool,
    ) -> Option<usize> {
        let depth = self.layers.len();
        assert_eq!(tape.outputs.len(), depth, "backward without forward_train");
        assert_eq!(
            grads.layers.len(),
            depth,
            "gradient model has another depth"
        );
        let rows = x.nrows();
        assert_eq!(d_out.dim(), (rows, self.outputs()), "MLP d_out shape");
        let MlpTape {
            outputs, scratch, ..
        } = tape;
        let mut current: Option<usize> = None; // scratch slot holding ∂L/∂(output of layer i)
        for i in (0..depth).rev() {
            let layer = &self.layers[i];
            let input = if i == 0 {
                x.view()
            } else {
                outputs[i - 1].view()
            };
            let (slot_a, slot_b) = scratch.split_at_mut(1);
            let (d_in_buf, d_here) = match current {
                Some(0) => (&mut slot_b[0], Some(&slot_a[0])),
                Some(_) => (&mut slot_a[0], Some(&slot_b[0])),
                None => (&mut slot_a[0], None),
            };
            let d_here = d_here.map_or(d_out.view(), |d| d.view());
            layer.accumulate_grads(input, d_here, &mut grads.layers[i]);
            if i == 0 && !want_input_grad {
                return None;
            }
            ensure_shape(d_in_buf, rows, layer.inputs());
            if i > 0 {
                layer.input_grad_through_relu(d_here, d_in_buf.view_mut(), input);
            } else {
                layer.input_grad_into(d_here, d_in_buf.view_mut());
            }
            current = Some(match current {
                Some(0) => 1,
                _ => 0,
            });
        }
        current
    }

    pub(crate) fn scratch_view(tape: &MlpTape, slot: usize) -> ArrayView2<'_, f32> {
        tape.scratch[slot].view()
    }

    /// No-grad forward for rollouts; the result lives in `ws` until its next use.
    pub fn infer<'w>(&self, x: ArrayView2<f32>, ws: &'w mut MlpWorkspace) -> ArrayView2<'w, f32> {
        ensure_shape(&mut ws.out, x.nrows(), self.outputs());
        self.infer_hidden_then(x, &mut ws.hidden, ws.out.view_mut());
        ws.out.view()
    }

    /// No-grad forward writing the output into a caller buffer `[rows, outputs]`.
    pub fn infer_into(&self, x: ArrayView2<f32>, ws: &mut MlpWorkspace, out: ArrayViewMut2<f32>) {
        self.infer_hidden_then(x, &mut ws.hidden, out);
    }

    fn infer_hidden_then(
        &self,
        x: ArrayView2<f32>,
        hidden: &mut [Array2<f32>; 2],
        out: ArrayViewMut2<f32>,
    ) {
        let depth = self.layers.len();
        let rows = x.nrows();
        let mut out = Some(out);
        for (i, layer) in self.layers.iter().enumerate() {
            let (slot_a, slot_b) = hidden.split_at_mut(1);
            let (write, read) = if i % 2 == 0 {
                (&mut slot_a[0], &slot_b[0])
            } else {
                (&mut slot_b[0], &slot_a[0])
            };
            let input = if i == 0 { x.view() } else { read.view() };
            if i + 1 == depth {
                layer.forward_into(input, out.take().expect("one output"));
            } else {
                ensure_shape(write, rows, layer.outputs());
                layer.forward_fused(input, write.view_mut(), true);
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
        assert_grads_match, assert_input_grad_matches, params_f64, random_array, reference_mlp,
        to_f64,
    };

    #[test]
    fn mlp_gradients_match_finite_differences() {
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
    }

    #[test]
    fn inference_paths_agree_with_training_forward() {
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
