//! Single-layer GRU with the equations and tensor layout of `torch.nn.GRU`:
//!
//! ```text
//! r  = σ(W_ir x + b_ir + W_hr h + b_hr)
//! z  = σ(W_iz x + b_iz + W_hz h + b_hz)
//! n  = tanh(W_in x + b_in + r ⊙ (W_hn h + b_hn))
//! h' = (1 − z) ⊙ n + z ⊙ h
//! ```
//!
//! Sequences are time-major `[T, B, in]` and start from h = 0 (episodes start fresh).
//! Everything runs one step (B rows) at a time so that each product's block stays in L2:
//! a step costs the input projection `[B, in]·[in, 3H]`, one `[B, H]·[H, 3H]` product
//! and one fused loop over (B, H) for the gates. Backward (BPTT) mirrors it in reverse:
//! a fused loop per step, the step's weight-gradient products (accumulated in step
//! order) and one product each for ∂h_{t−1} and, when asked, ∂x_t.

use ndarray::{s, Array1, Array2, ArrayView2, ArrayView3, ArrayViewMut2};

use super::kernels::{matmul, matmul_at_b, with_packed, Epilogue, Init, Layout, PackedSet};
use super::math::{add_column_sums, ensure_shape, multiversion, sigmoid, tanh};
use super::{Params, Tensor, TensorMut};
use crate::rng::Rng;

#[derive(Clone, Debug, PartialEq)]
pub struct Gru {
    /// `[3H, in]`, row blocks r | z | n (`weight_ih_l0`).
    pub weight_ih: Array2<f32>,
    /// `[3H, H]` (`weight_hh_l0`).
    pub weight_hh: Array2<f32>,
    /// `[3H]` (`bias_ih_l0`).
    pub bias_ih: Array1<f32>,
    /// `[3H]` (`bias_hh_l0`); its n block sits inside r ⊙ (…), so it is not just added.
    pub bias_hh: Array1<f32>,
}

/// What a training forward keeps for BPTT. Reuse it across steps.
#[derive(Clone, Debug, Default)]
pub struct GruTape {
    steps: usize,
    batch: usize,
    /// A copy of the input, `[T·B, in]` (empty when the owner keeps the input).
    input: Array2<f32>,
    /// This step's `x·W_ihᵀ + b_ih`, `[B, 3H]`.
    gates_input: Array2<f32>,
    /// This step's `h·W_hhᵀ`, `[B, 3H]`.
    gates_hidden: Array2<f32>,
    /// Gate activations and `W_hn h + b_hn`, each `[T·B, H]`.
    reset: Array2<f32>,
    update: Array2<f32>,
    candidate: Array2<f32>,
    hidden_candidate: Array2<f32>,
    /// The outputs h_1..h_T, `[T·B, H]`.
    hidden: Array2<f32>,
    // Backward scratch.
    /// This step's ∂L/∂(gate pre-activations), input and hidden side, `[B, 3H]` each.
    d_gates_input: Array2<f32>,
    d_gates_hidden: Array2<f32>,
    d_hidden_carry: Array2<f32>,
    d_input: Array2<f32>,
}

/// Hidden state carried between single-step calls (rollouts), with the step's scratch.
#[derive(Clone, Debug)]
pub struct GruState {
    /// `[B, H]`.
    pub hidden: Array2<f32>,
    gates_input: Array2<f32>,
    gates_hidden: Array2<f32>,
    scratch: [Array2<f32>; 5],
}

impl Gru {
    /// PyTorch's init: every tensor ~ U(±1/√H), in the order weight_ih, weight_hh,
    /// bias_ih, bias_hh.
    pub fn new(inputs: usize, hidden: usize, rng: &mut Rng) -> Self {
        let bound = 1.0 / (hidden as f32).sqrt();
        let mut u = || rng.uniform_f32(-bound, bound);
        let weight_ih = Array2::from_shape_simple_fn((3 * hidden, inputs), &mut u);
        let weight_hh = Array2::from_shape_simple_fn((3 * hidden, hidden), &mut u);
        let bias_ih = Array1::from_shape_simple_fn(3 * hidden, &mut u);
        let bias_hh = Array1::from_shape_simple_fn(3 * hidden, &mut u);
        Gru {
            weight_ih,
            weight_hh,
            bias_ih,
            bias_hh,
        }
    }

    pub fn inputs(&self) -> usize {
        self.weight_ih.ncols()
    }

    pub fn hidden_size(&self) -> usize {
        self.weight_hh.ncols()
    }

    /// Training forward over `x: [T, B, in]` from h = 0; read the outputs with
    /// [`GruTape::output`] (`[T, B, H]`).
    pub fn forward_train(&self, x: ArrayView3<f32>, tape: &mut GruTape) {
        let (steps, batch, inputs) = x.dim();
        let rows = x
            .to_shape((steps * batch, inputs))
            .expect("reshape [T,B,in]");
        ensure_shape(&mut tape.input, steps * batch, inputs);
        tape.input.assign(&rows);
        self.forward_rows(rows.view(), steps, tape);
    }

    /// BPTT for the last [`Gru::forward_train`]: `d_out` is ∂L/∂h_t for every step
    /// (`[T, B, H]`); adds parameter gradients to `grads`.
    pub fn backward(&self, tape: &mut GruTape, d_out: ArrayView3<f32>, grads: &mut Gru) {
        let input = std::mem::take(&mut tape.input);
        self.backward_rows(input.view(), tape, flatten(d_out).view(), grads, None);
        tape.input = input;
    }

    /// As [`Gru::backward`], and returns ∂L/∂x (`[T, B, in]`, a view into the tape).
    pub fn backward_with_input_grad<'t>(
        &self,
        tape: &'t mut GruTape,
        d_out: ArrayView3<f32>,
        grads: &mut Gru,
    ) -> ArrayView3<'t, f32> {
        let input = std::mem::take(&mut tape.input);
        self.backward_rows(input.view(), tape, flatten(d_out).view(), grads, Some(None));
        tape.input = input;
        let (steps, batch, inputs) = (tape.steps, tape.batch, self.inputs());
        tape.d_input
            .view()
            .into_shape_with_order((steps, batch, inputs))
            .expect("contiguous")
    }

    /// Forward over time-major rows `x: [T·B, in]` without keeping a copy of `x`.
    ///
    /// Everything runs one step (B rows) at a time, the input projection included, so each
    /// product works on a block that stays in L2; only the gate activations and the outputs
    /// that backward needs are written to the tape.
    pub(crate) fn forward_rows(&self, x: ArrayView2<f32>, steps: usize, tape: &mut GruTape) {
        assert_eq!(x.ncols(), self.inputs(), "GRU input width");
        assert!(steps > 0 && x.nrows() % steps == 0, "GRU rows must be T·B");
        let batch = x.nrows() / steps;
        self.begin_forward(steps, batch, tape);
        let weights = self.forward_weights();
        for t in 0..steps {
            self.forward_step(
                t,
                x.slice(s![t * batch..(t + 1) * batch, ..]),
                &weights,
                tape,
            );
        }
    }

    /// Sizes the tape for a `steps × batch` forward driven by [`Gru::forward_step`].
    pub(crate) fn begin_forward(&self, steps: usize, batch: usize, tape: &mut GruTape) {
        let h = self.hidden_size();
        tape.steps = steps;
        tape.batch = batch;
        ensure_shape(&mut tape.gates_input, batch, 3 * h);
        ensure_shape(&mut tape.gates_hidden, batch, 3 * h);
        for a in [
            &mut tape.reset,
            &mut tape.update,
            &mut tape.candidate,
            &mut tape.hidden_candidate,
            &mut tape.hidden,
        ] {
            ensure_shape(a, steps * batch, h);
        }
    }

    /// W_ihᵀ and W_hhᵀ packed for [`Gru::forward_step`].
    pub(crate) fn forward_weights(&self) -> PackedSet<'_> {
        PackedSet::new(
            [self.weight_ih.view(), self.weight_hh.view()],
            Layout::Transposed,
        )
    }

    /// Step `t` of the forward on this step's inputs `x_t: [B, in]` (steps in order).
    pub(crate) fn forward_step(
        &self,
        t: usize,
        x_t: ArrayView2<f32>,
        weights: &PackedSet,
        tape: &mut GruTape,
    ) {
        let (h, batch) = (self.hidden_size(), tape.batch);
        assert_eq!(x_t.dim(), (batch, self.inputs()), "GRU step input shape");
        let now = t * batch..(t + 1) * batch;
        let b_ih = self.bias_ih.as_slice().expect("contiguous");
        let b_hh = self.bias_hh.as_slice().expect("contiguous");
        matmul(
            x_t,
            &weights.get(0),
            tape.gates_input.view_mut(),
            Init::Bias(b_ih),
            Epilogue::None,
        );
        if t == 0 {
            tape.gates_hidden.fill(0.0); // h_0 = 0, so W_hh·h_0 = 0
        } else {
            let previous = tape.hidden.slice(s![(t - 1) * batch..t * batch, ..]);
            let gh = tape.gates_hidden.view_mut();
            matmul(previous, &weights.get(1), gh, Init::Zero, Epilogue::None);
        }
        let (done, current) = slice_of_mut(&mut tape.hidden).split_at_mut(t * batch * h);
        let previous = (t > 0).then(|| &done[(t - 1) * batch * h..]);
        gates_forward(
            slice_of(&tape.gates_input),
            slice_of(&tape.gates_hidden),
            b_hh,
            rows_of_mut(&mut tape.reset, now.clone()),
            rows_of_mut(&mut tape.update, now.clone()),
            rows_of_mut(&mut tape.candidate, now.clone()),
            rows_of_mut(&mut tape.hidden_candidate, now),
            previous,
            &mut current[..batch * h],
            h,
        );
    }

    /// BPTT given the forward's input rows `x`, one step at a time like the forward (the
    /// weight gradients accumulate step by step). Leaves ∂L/∂x in `tape.d_input` when
    /// `input_grad` asks for it: `Some(None)` as is, `Some(Some(y))` already multiplied by
    /// [y > 0] (for an input that came out of a ReLU with output `y`).
    pub(crate) fn backward_rows(
        &self,
        x: ArrayView2<f32>,
        tape: &mut GruTape,
        d_out: ArrayView2<f32>,
        grads: &mut Gru,
        input_grad: Option<Option<ArrayView2<f32>>>,
    ) {
        let (steps, batch) = (tape.steps, tape.batch);
        let rows = steps * batch;
        assert_eq!(x.dim(), (rows, self.inputs()), "GRU backward input shape");
        self.begin_backward(tape);
        let mut d_input = std::mem::take(&mut tape.d_input);
        if input_grad.is_some() {
            ensure_shape(&mut d_input, rows, self.inputs());
        }
        let weights = self.backward_weights();
        for t in (0..steps).rev() {
            let now = t * batch..(t + 1) * batch;
            let d_x = input_grad.map(|mask| {
                let mask = mask.map(|y| y.slice_move(s![now.clone(), ..]));
                (d_input.slice_mut(s![now.clone(), ..]), mask)
            });
            let d_out_t = d_out.slice(s![now.clone(), ..]);
            self.backward_step(t, x.slice(s![now, ..]), d_out_t, &weights, grads, tape, d_x);
        }
        tape.d_input = d_input;
    }

    /// Prepares the tape for [`Gru::backward_step`] over the last forward (steps in reverse).
    pub(crate) fn begin_backward(&self, tape: &mut GruTape) {
        let (h, batch) = (self.hidden_size(), tape.batch);
        assert_eq!(
            tape.hidden.nrows(),
            tape.steps * batch,
            "backward without forward"
        );
        ensure_shape(&mut tape.d_gates_input, batch, 3 * h);
        ensure_shape(&mut tape.d_gates_hidden, batch, 3 * h);
        ensure_shape(&mut tape.d_hidden_carry, batch, h);
        tape.d_hidden_carry.fill(0.0);
    }

    /// W_hh and W_ih packed for [`Gru::backward_step`].
    pub(crate) fn backward_weights(&self) -> PackedSet<'_> {
        PackedSet::new([self.weight_hh.view(), self.weight_ih.view()], Layout::AsIs)
    }

    /// Step `t` of BPTT: `x_t` is the step's input, `d_out_t` = ∂L/∂h_t from above. Adds
    /// the step's parameter gradients; with `d_x` = (buffer, mask) also writes ∂L/∂x_t
    /// (times [mask > 0] when a mask is given).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn backward_step(
        &self,
        t: usize,
        x_t: ArrayView2<f32>,
        d_out_t: ArrayView2<f32>,
        weights: &PackedSet,
        grads: &mut Gru,
        tape: &mut GruTape,
        d_x: Option<(ArrayViewMut2<f32>, Option<ArrayView2<f32>>)>,
    ) {
        let (h, batch) = (self.hidden_size(), tape.batch);
        assert_eq!(d_out_t.dim(), (batch, h), "GRU d_out shape");
        let d_out_t = d_out_t.as_standard_layout();
        let now = t * batch..(t + 1) * batch;
        // h_{t-1}; at t = 0 it is the zero start state.
        let previous = (t > 0).then(|| tape.hidden.slice(s![(t - 1) * batch..t * batch, ..]));
        gates_backward(
            d_out_t.as_slice().expect("standard layout"),
            previous.map(|p| p.to_slice().expect("contiguous")),
            rows_of(&tape.reset, now.clone()),
            rows_of(&tape.update, now.clone()),
            rows_of(&tape.candidate, now.clone()),
            rows_of(&tape.hidden_candidate, now),
            slice_of_mut(&mut tape.d_hidden_carry),
            slice_of_mut(&mut tape.d_gates_input),
            slice_of_mut(&mut tape.d_gates_hidden),
            h,
        );
        let (d_gi, d_gh) = (tape.d_gates_input.view(), tape.d_gates_hidden.view());
        let b_ih = grads.bias_ih.as_slice_mut().expect("contiguous");
        matmul_at_b(d_gi, x_t, grads.weight_ih.view_mut(), Some(b_ih));
        let b_hh = grads.bias_hh.as_slice_mut().expect("contiguous");
        if let Some(previous) = previous {
            matmul_at_b(d_gh, previous, grads.weight_hh.view_mut(), Some(b_hh));
            // ∂h_{t-1} += ∂gates_h · W_hh (the direct z ⊙ ∂h term is already in the carry).
            let carry = tape.d_hidden_carry.view_mut();
            matmul(
                d_gh,
                &weights.get(0),
                carry,
                Init::Accumulate,
                Epilogue::None,
            );
        } else {
            // h_0 = 0: only the bias sees this step's hidden-side gradient.
            add_column_sums(d_gh, b_hh);
        }
        if let Some((d_x, mask)) = d_x {
            let epilogue = mask.map_or(Epilogue::None, Epilogue::ReluMask);
            matmul(d_gi, &weights.get(1), d_x, Init::Zero, epilogue);
        }
    }

    /// A zero hidden state for `batch` parallel sequences.
    pub fn state(&self, batch: usize) -> GruState {
        let h = self.hidden_size();
        GruState {
            hidden: Array2::zeros((batch, h)),
            gates_input: Array2::zeros((batch, 3 * h)),
            gates_hidden: Array2::zeros((batch, 3 * h)),
            scratch: std::array::from_fn(|_| Array2::zeros((batch, h))),
        }
    }

    /// One step for inference: `state.hidden ← GRU(x, state.hidden)`; returns the new
    /// hidden state. Call [`GruState::reset`] first for rows whose episode starts now.
    pub fn step<'s>(&self, x: ArrayView2<f32>, state: &'s mut GruState) -> ArrayView2<'s, f32> {
        let h = self.hidden_size();
        assert_eq!(
            x.dim(),
            (state.hidden.nrows(), self.inputs()),
            "GRU step input shape"
        );
        let b_ih = self.bias_ih.as_slice().expect("contiguous");
        with_packed(self.weight_ih.view(), Layout::Transposed, |w_t| {
            matmul(
                x,
                w_t,
                state.gates_input.view_mut(),
                Init::Bias(b_ih),
                Epilogue::None,
            )
        });
        with_packed(self.weight_hh.view(), Layout::Transposed, |w_t| {
            let gh = state.gates_hidden.view_mut();
            matmul(state.hidden.view(), w_t, gh, Init::Zero, Epilogue::None)
        });
        let [r, z, n, hn, previous] = &mut state.scratch;
        previous.assign(&state.hidden);
        gates_forward(
            slice_of(&state.gates_input),
            slice_of(&state.gates_hidden),
            self.bias_hh.as_slice().expect("contiguous"),
            slice_of_mut(r),
            slice_of_mut(z),
            slice_of_mut(n),
            slice_of_mut(hn),
            Some(slice_of(previous)),
            slice_of_mut(&mut state.hidden),
            h,
        );
        state.hidden.view()
    }
}

impl GruState {
    /// Zeroes the hidden state of the rows where `starts[row]` (a new episode begins).
    pub fn reset(&mut self, starts: &[bool]) {
        assert_eq!(starts.len(), self.hidden.nrows(), "one flag per row");
        for (mut row, &start) in self.hidden.rows_mut().into_iter().zip(starts) {
            if start {
                row.fill(0.0);
            }
        }
    }
}

impl GruTape {
    /// Outputs h_1..h_T of the last training forward, `[T, B, H]`.
    pub fn output(&self) -> ArrayView3<'_, f32> {
        let h = self.hidden.ncols();
        self.hidden
            .view()
            .into_shape_with_order((self.steps, self.batch, h))
            .expect("contiguous")
    }

    /// The same outputs as rows `[T·B, H]`.
    pub(crate) fn output_rows(&self) -> ArrayView2<'_, f32> {
        self.hidden.view()
    }
}

impl Params for Gru {
    fn params(&self) -> Vec<Tensor<'_>> {
        fn t<'a, D: ndarray::Dimension>(name: &str, a: &'a ndarray::Array<f32, D>) -> Tensor<'a> {
            Tensor {
                name: name.into(),
                shape: a.shape().to_vec(),
                data: a.as_slice().expect("contiguous"),
            }
        }
        vec![
            t("weight_ih_l0", &self.weight_ih),
            t("weight_hh_l0", &self.weight_hh),
            t("bias_ih_l0", &self.bias_ih),
            t("bias_hh_l0", &self.bias_hh),
        ]
    }

    fn params_mut(&mut self) -> Vec<TensorMut<'_>> {
        fn t<'a, D: ndarray::Dimension>(
            name: &str,
            a: &'a mut ndarray::Array<f32, D>,
        ) -> TensorMut<'a> {
            let shape = a.shape().to_vec();
            TensorMut {
                name: name.into(),
                shape,
                data: a.as_slice_mut().expect("contiguous"),
            }
        }
        vec![
            t("weight_ih_l0", &mut self.weight_ih),
            t("weight_hh_l0", &mut self.weight_hh),
            t("bias_ih_l0", &mut self.bias_ih),
            t("bias_hh_l0", &mut self.bias_hh),
        ]
    }
}

fn flatten(a: ArrayView3<f32>) -> Array2<f32> {
    let (t, b, f) = a.dim();
    a.to_shape((t * b, f)).expect("reshape").into_owned()
}

fn slice_of(a: &Array2<f32>) -> &[f32] {
    a.as_slice().expect("tape arrays are contiguous")
}

fn slice_of_mut(a: &mut Array2<f32>) -> &mut [f32] {
    a.as_slice_mut().expect("tape arrays are contiguous")
}

fn rows_of(a: &Array2<f32>, rows: std::ops::Range<usize>) -> &[f32] {
    let w = a.ncols();
    &slice_of(a)[rows.start * w..rows.end * w]
}

fn rows_of_mut(a: &mut Array2<f32>, rows: std::ops::Range<usize>) -> &mut [f32] {
    let w = a.ncols();
    &mut slice_of_mut(a)[rows.start * w..rows.end * w]
}

multiversion! {
    /// The fused gate loop of one step over all B rows: h_t into `hidden` from
    /// `previous` = h_{t-1} (None: the zero start state); `gates_input` = x·W_ihᵀ + b_ih, `gates_hidden` = h·W_hhᵀ (no bias).
    #[allow(clippy::too_many_arguments)]
    fn gates_forward(
        gates_input: &[f32],
        gates_hidden: &[f32],
        bias_hh: &[f32],
        reset: &mut [f32],
        update: &mut [f32],
        candidate: &mut [f32],
        hidden_candidate: &mut [f32],
        previous: Option<&[f32]>,
        hidden: &mut [f32],
        h: usize,
    ) {
        let (b_r, b_z, b_n) = (&bias_hh[..h], &bias_hh[h..2 * h], &bias_hh[2 * h..3 * h]);
        let rows = hidden.len() / h;
        for b in 0..rows {
            let gi = &gates_input[b * 3 * h..(b + 1) * 3 * h];
            let gh = &gates_hidden[b * 3 * h..(b + 1) * 3 * h];
            let (gi_r, gi_z, gi_n) = (&gi[..h], &gi[h..2 * h], &gi[2 * h..3 * h]);
            let (gh_r, gh_z, gh_n) = (&gh[..h], &gh[h..2 * h], &gh[2 * h..3 * h]);
            let span = b * h..(b + 1) * h;
            let r_out = &mut reset[span.clone()];
            let z_out = &mut update[span.clone()];
            let n_out = &mut candidate[span.clone()];
            let hn_out = &mut hidden_candidate[span.clone()];
            let prev = previous.map(|p| &p[span.clone()]);
            let h_out = &mut hidden[span];
            for j in 0..h {
                let r = sigmoid(gi_r[j] + gh_r[j] + b_r[j]);
                let z = sigmoid(gi_z[j] + gh_z[j] + b_z[j]);
                let hn = gh_n[j] + b_n[j];
                let n = tanh(gi_n[j] + r * hn);
                let h_prev = match prev {
                    Some(p) => p[j],
                    None => 0.0,
                };
                r_out[j] = r;
                z_out[j] = z;
                n_out[j] = n;
                hn_out[j] = hn;
                h_out[j] = n + z * (h_prev - n);
            }
        }
    }
}

multiversion! {
    /// The fused backward of one step. `d_carry` holds ∂L/∂h_t from step t+1 on entry and
    /// the direct part z ⊙ ∂h_t of ∂L/∂h_{t-1} on exit; `d_gates_*` get ∂L/∂(pre-activations).
    #[allow(clippy::too_many_arguments)]
    fn gates_backward(
        d_out: &[f32],
        previous: Option<&[f32]>,
        reset: &[f32],
        update: &[f32],
        candidate: &[f32],
        hidden_candidate: &[f32],
        d_carry: &mut [f32],
        d_gates_input: &mut [f32],
        d_gates_hidden: &mut [f32],
        h: usize,
    ) {
        let rows = d_carry.len() / h;
        for b in 0..rows {
            let span = b * h..(b + 1) * h;
            let d_out = &d_out[span.clone()];
            let prev = previous.map(|p| &p[span.clone()]);
            let (r, z, n, hn) = (&reset[span.clone()], &update[span.clone()], &candidate[span.clone()], &hidden_candidate[span.clone()]);
            let carry = &mut d_carry[span];
            let dgi = &mut d_gates_input[b * 3 * h..(b + 1) * 3 * h];
            let (dgi_r, rest) = dgi.split_at_mut(h);
            let (dgi_z, dgi_n) = rest.split_at_mut(h);
            let dgh = &mut d_gates_hidden[b * 3 * h..(b + 1) * 3 * h];
            let (dgh_r, rest) = dgh.split_at_mut(h);
            let (dgh_z, dgh_n) = rest.split_at_mut(h);
            for j in 0..h {
                let dh = d_out[j] + carry[j];
                let hp = match prev {
                    Some(p) => p[j],
                    None => 0.0,
                };
                let (r, z, n) = (r[j], z[j], n[j]);
                let dn_pre = dh * (1.0 - z) * (1.0 - n * n);
                let dz_pre = dh * (hp - n) * z * (1.0 - z);
                let dr_pre = dn_pre * hn[j] * r * (1.0 - r);
                dgi_r[j] = dr_pre;
                dgi_z[j] = dz_pre;
                dgi_n[j] = dn_pre;
                dgh_r[j] = dr_pre;
                dgh_z[j] = dz_pre;
                dgh_n[j] = dn_pre * r;
                carry[j] = dh * z;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::{
        assert_grads_match, assert_input_grad_matches, params_f64, random_array, reference_gru,
        to_f64,
    };
    use crate::nn::kernels::paths::on_each;
    use ndarray::Array3;

    #[test]
    fn forward_matches_torch_equations() {
        on_each(|_path| {
            let mut rng = Rng::new(21);
            let gru = Gru::new(3, 5, &mut rng);
            let x = random_array((4, 2, 3), &mut rng) * 2.0;
            let mut tape = GruTape::default();
            gru.forward_train(x.view(), &mut tape);
            let reference = reference_gru(&to_f64(&x), &params_f64(&gru));
            let worst = (tape.output().mapv(|v| v as f64) - &reference)
                .iter()
                .fold(0.0f64, |m, d| m.max(d.abs()));
            assert!(worst < 2e-6, "max deviation {worst}");
        });
    }

    #[test]
    fn bptt_gradients_match_finite_differences() {
        on_each(|_path| {
            let mut rng = Rng::new(22);
            let gru = Gru::new(3, 4, &mut rng);
            let (steps, batch) = (5, 3);
            let x = random_array((steps, batch, 3), &mut rng);
            // A loss on every step's output, so gradients flow both out and through time.
            let probe = random_array((steps, batch, 4), &mut rng);
            let probe64 = to_f64(&probe);
            let loss = |t: &[Vec<f64>], x: &Array3<f64>| (reference_gru(x, t) * &probe64).sum();
            let point = params_f64(&gru);
            let mut tape = GruTape::default();
            gru.forward_train(x.view(), &mut tape);
            let mut grads = gru.zeros_like();
            let d_x = gru
                .backward_with_input_grad(&mut tape, probe.view(), &mut grads)
                .to_owned();
            for name in ["weight_ih_l0", "weight_hh_l0", "bias_ih_l0", "bias_hh_l0"] {
                let norm: f32 = grads
                    .params()
                    .iter()
                    .filter(|t| t.name == name)
                    .flat_map(|t| t.data.iter())
                    .map(|g| g * g)
                    .sum();
                assert!(norm > 1e-4, "{name} got no gradient");
            }
            assert_grads_match(&gru, &grads, |t| loss(t, &to_f64(&x)));
            assert_input_grad_matches(&x, &d_x, |x| loss(&point, x));

            // A loss on the last step only: everything must flow back through time.
            let mut last_only = Array3::zeros((steps, batch, 4));
            last_only
                .slice_mut(s![steps - 1, .., ..])
                .assign(&probe.slice(s![0, .., ..]));
            let last_only64 = to_f64(&last_only);
            let loss_last = |t: &[Vec<f64>]| (reference_gru(&to_f64(&x), t) * &last_only64).sum();
            let mut grads = gru.zeros_like();
            gru.backward(&mut tape, last_only.view(), &mut grads);
            assert_grads_match(&gru, &grads, loss_last);
        });
    }

    #[test]
    fn single_steps_reproduce_the_sequence_and_reset_rows() {
        on_each(|_path| {
            let mut rng = Rng::new(23);
            let gru = Gru::new(3, 4, &mut rng);
            let x = random_array((6, 2, 3), &mut rng);
            let mut tape = GruTape::default();
            gru.forward_train(x.view(), &mut tape);
            let mut state = gru.state(2);
            for t in 0..6 {
                let h = gru.step(x.slice(s![t, .., ..]), &mut state);
                assert_eq!(h, tape.output().slice(s![t, .., ..]));
            }
            // Row 1 starts a new episode: it must equal a fresh sequence's first step.
            state.reset(&[false, true]);
            let h = gru.step(x.slice(s![0, .., ..]), &mut state).to_owned();
            assert_eq!(h.row(1), tape.output().slice(s![0, 1, ..]));
            assert_ne!(h.row(0), tape.output().slice(s![0, 0, ..]));
        });
    }
}
