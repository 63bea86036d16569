//! Recurrent policy / Q-network: Linear → ReLU → GRU → MLP head, the shape of both
//! reference networks (VDN `AgentRNN`: Dense64-ReLU → GRU64 → Dense(|A|); BC `ActorRNN`:
//! Dense128-ReLU → GRU128 → Dense128-ReLU → Dense(|A|)).

use ndarray::{Array2, ArrayView2, ArrayView3};

use ndarray::s;

use super::gru::{Gru, GruState, GruTape};
use super::kernels::{matmul, Epilogue, Init, Layout, PackedSet};
use super::linear::Linear;
use super::math::ensure_shape;
use super::mlp::{Mlp, MlpTape, MlpWorkspace};
use super::{Params, Tensor, TensorMut};
use crate::rng::Rng;

/// Tensors: `encoder.{weight,bias}`, `gru.{weight_ih_l0,…}`, `head.{i}.{weight,bias}`.
#[derive(Clone, Debug, PartialEq)]
pub struct GruNet {
    pub encoder: Linear,
    pub gru: Gru,
    pub head: Mlp,
}

/// Training forward state of a [`GruNet`]; reuse it across steps.
///
/// The encoder output is kept for one time step only (`[B, embed]`) and recomputed in
/// backward: the encoder is the cheapest layer (21 inputs), while a whole-batch copy of
/// its output would be written once and read three times through memory.
#[derive(Clone, Debug, Default)]
pub struct GruNetTape {
    input: Array2<f32>,
    embedded: Array2<f32>,
    d_embedded: Array2<f32>,
    gru: GruTape,
    head: MlpTape,
}

/// Per-rollout state: the GRU hidden state of each row plus inference scratch.
#[derive(Clone, Debug)]
pub struct GruNetState {
    pub gru: GruState,
    embedded: Array2<f32>,
    head: MlpWorkspace,
}

impl GruNet {
    /// `head_sizes` continue after the GRU: `[5]` for AgentRNN-64, `[128, 5]` for ActorRNN.
    /// Initialised in the order encoder, GRU, head.
    pub fn new(
        inputs: usize,
        embed: usize,
        hidden: usize,
        head_sizes: &[usize],
        rng: &mut Rng,
    ) -> Self {
        let encoder = Linear::new(inputs, embed, rng);
        let gru = Gru::new(embed, hidden, rng);
        let mut sizes = vec![hidden];
        sizes.extend_from_slice(head_sizes);
        let head = Mlp::new(&sizes, rng);
        GruNet { encoder, gru, head }
    }

    pub fn inputs(&self) -> usize {
        self.encoder.inputs()
    }

    pub fn outputs(&self) -> usize {
        self.head.outputs()
    }

    /// Training forward over `x: [T, B, in]`; outputs via [`GruNetTape::output`].
    pub fn forward_train(&self, x: ArrayView3<f32>, tape: &mut GruNetTape) {
        let (steps, batch, inputs) = x.dim();
        let rows = steps * batch;
        assert_eq!(inputs, self.inputs(), "GruNet input width");
        ensure_shape(&mut tape.input, rows, inputs);
        tape.input
            .assign(&x.to_shape((rows, inputs)).expect("reshape [T,B,in]"));
        ensure_shape(&mut tape.embedded, batch, self.encoder.outputs());
        self.gru.begin_forward(steps, batch, &mut tape.gru);
        let gru_weights = self.gru.forward_weights();
        let encoder = PackedSet::new([self.encoder.weight.view()], Layout::Transposed);
        for t in 0..steps {
            self.embed_step(
                &encoder,
                tape.input.slice(s![t * batch..(t + 1) * batch, ..]),
                &mut tape.embedded,
            );
            self.gru
                .forward_step(t, tape.embedded.view(), &gru_weights, &mut tape.gru);
        }
        self.head
            .forward_keeping(tape.gru.output_rows(), &mut tape.head);
    }

    /// `out = ReLU(x_t·W_encᵀ + b_enc)` for one step's rows.
    fn embed_step(&self, encoder: &PackedSet, x_t: ArrayView2<f32>, out: &mut Array2<f32>) {
        let bias = self.encoder.bias.as_slice().expect("contiguous");
        matmul(
            x_t,
            &encoder.get(0),
            out.view_mut(),
            Init::Bias(bias),
            Epilogue::Relu,
        );
    }

    /// Backward of the last forward; `d_out: [T, B, out]`. Adds to `grads`.
    pub fn backward(&self, tape: &mut GruNetTape, d_out: ArrayView3<f32>, grads: &mut GruNet) {
        let (steps, batch, outputs) = d_out.dim();
        let d_out = d_out
            .to_shape((steps * batch, outputs))
            .expect("reshape d_out");
        self.backward_rows(tape, d_out.view(), grads);
    }

    /// Backward with `d_out` as rows `[T·B, out]` (the layout of [`GruNetTape::output_rows`]).
    pub fn backward_rows(&self, tape: &mut GruNetTape, d_out: ArrayView2<f32>, grads: &mut GruNet) {
        let GruNetTape {
            input,
            embedded,
            d_embedded,
            gru,
            head,
        } = tape;
        self.head
            .backward_from(gru.output_rows(), head, d_out, &mut grads.head, true);
        let d_hidden = head.input_grad();
        let (steps, batch) = (d_hidden.nrows() / embedded.nrows(), embedded.nrows());
        ensure_shape(d_embedded, batch, self.encoder.outputs());
        self.gru.begin_backward(gru);
        let gru_weights = self.gru.backward_weights();
        let encoder = PackedSet::new([self.encoder.weight.view()], Layout::Transposed);
        for t in (0..steps).rev() {
            let now = t * batch..(t + 1) * batch;
            let x_t = input.slice(s![now.clone(), ..]);
            // The same kernel on the same rows as in the forward: bit-identical.
            self.embed_step(&encoder, x_t, embedded);
            // ∂L/∂(encoder pre-activation): the GRU's input gradient masked by the ReLU.
            let d_x = Some((d_embedded.view_mut(), Some(embedded.view())));
            let d_hidden_t = d_hidden.slice(s![now, ..]);
            self.gru.backward_step(
                t,
                embedded.view(),
                d_hidden_t,
                &gru_weights,
                &mut grads.gru,
                gru,
                d_x,
            );
            self.encoder
                .accumulate_grads(x_t, d_embedded.view(), &mut grads.encoder);
        }
    }

    /// A zero recurrent state for `batch` rows.
    pub fn state(&self, batch: usize) -> GruNetState {
        GruNetState {
            gru: self.gru.state(batch),
            embedded: Array2::zeros((batch, self.encoder.outputs())),
            head: MlpWorkspace::default(),
        }
    }

    /// One inference step `x: [B, in]` → `[B, out]`, carrying the hidden state.
    pub fn step<'s>(&self, x: ArrayView2<f32>, state: &'s mut GruNetState) -> ArrayView2<'s, f32> {
        self.encoder
            .forward_fused(x, state.embedded.view_mut(), true);
        let hidden = self.gru.step(state.embedded.view(), &mut state.gru);
        self.head.infer(hidden, &mut state.head)
    }
}

impl GruNetTape {
    /// Outputs of the last forward, `[T, B, out]`.
    pub fn output(&self) -> ArrayView3<'_, f32> {
        let out = self.head.output();
        let (steps, batch) = (self.gru.output().dim().0, self.gru.output().dim().1);
        out.into_shape_with_order((steps, batch, out.ncols()))
            .expect("contiguous")
    }

    /// The same outputs as rows `[T·B, out]`, row `t·B + b`.
    pub fn output_rows(&self) -> ArrayView2<'_, f32> {
        self.head.output()
    }
}

impl GruNetState {
    /// Zeroes the hidden state of rows whose episode starts now.
    pub fn reset(&mut self, starts: &[bool]) {
        self.gru.reset(starts);
    }
}

impl Params for GruNet {
    fn params(&self) -> Vec<Tensor<'_>> {
        let mut all: Vec<Tensor<'_>> = self
            .encoder
            .params()
            .into_iter()
            .map(|t| t.prefixed("encoder"))
            .collect();
        all.extend(self.gru.params().into_iter().map(|t| t.prefixed("gru")));
        all.extend(self.head.params().into_iter().map(|t| t.prefixed("head")));
        all
    }

    fn params_mut(&mut self) -> Vec<TensorMut<'_>> {
        let mut all: Vec<TensorMut<'_>> = self
            .encoder
            .params_mut()
            .into_iter()
            .map(|t| t.prefixed("encoder"))
            .collect();
        all.extend(self.gru.params_mut().into_iter().map(|t| t.prefixed("gru")));
        all.extend(
            self.head
                .params_mut()
                .into_iter()
                .map(|t| t.prefixed("head")),
        );
        all
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::{
        assert_grads_match, params_f64, random_array, reference_cross_entropy, reference_gru,
        reference_linear, reference_mlp, to_f64,
    };
    use crate::nn::kernels::paths::on_each;
    use crate::nn::softmax_cross_entropy;
    use ndarray::{s, Array3};

    #[test]
    fn gru_net_gradients_match_finite_differences() {
        on_each(|_path| {
            let mut rng = Rng::new(31);
            let net = GruNet::new(4, 5, 4, &[6, 3], &mut rng);
            let (steps, batch) = (4, 2);
            let x: Array3<f32> = random_array((steps, batch, 4), &mut rng);
            let targets: Vec<usize> = (0..steps * batch).map(|i| i % 3).collect();
            // f64 reference: tensors are encoder (2), GRU (4), head (4), in params() order.
            let x64 = to_f64(&x)
                .into_shape_with_order((steps * batch, 4))
                .unwrap();
            let loss = |t: &[Vec<f64>]| {
                let embedded = reference_linear(&x64, &t[0], &t[1]).mapv(|v| v.max(0.0));
                let hidden = reference_gru(
                    &embedded.into_shape_with_order((steps, batch, 5)).unwrap(),
                    &t[2..6],
                );
                let logits = reference_mlp(
                    &hidden.into_shape_with_order((steps * batch, 4)).unwrap(),
                    &t[6..],
                );
                // Summed over rows (mean_over = 1 below) so the gradients are well above f32 noise.
                reference_cross_entropy(logits.view(), &targets) * (steps * batch) as f64
            };
            assert!(
                (loss(&params_f64(&net)) - {
                    let mut tape = GruNetTape::default();
                    net.forward_train(x.view(), &mut tape);
                    let mut d = Array2::zeros((steps * batch, 3));
                    softmax_cross_entropy(tape.output_rows(), &targets, d.view_mut(), 1) as f64
                })
                .abs()
                    < 1e-5
            );
            let mut tape = GruNetTape::default();
            net.forward_train(x.view(), &mut tape);
            let mut d_logits = Array2::zeros((steps * batch, 3));
            softmax_cross_entropy(tape.output_rows(), &targets, d_logits.view_mut(), 1);
            let mut grads = net.zeros_like();
            net.backward_rows(&mut tape, d_logits.view(), &mut grads);
            assert_grads_match(&net, &grads, loss);
        });
    }

    #[test]
    fn stepping_matches_the_sequence_forward() {
        on_each(|_path| {
            let mut rng = Rng::new(32);
            let net = GruNet::new(21, 16, 16, &[5], &mut rng);
            let x: Array3<f32> = random_array((5, 3, 21), &mut rng);
            let mut tape = GruNetTape::default();
            net.forward_train(x.view(), &mut tape);
            let mut state = net.state(3);
            for t in 0..5 {
                let q = net.step(x.slice(s![t, .., ..]), &mut state);
                assert_eq!(q, tape.output().slice(s![t, .., ..]));
            }
        });
    }
}
