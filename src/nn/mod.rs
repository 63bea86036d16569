//! Small hand-written neural layers on ndarray (f32) for the mpeds trainers: Linear, ReLU MLP,
//! GRU with BPTT, losses with their gradients, Adam/AdamW, and safetensors checkpoints.
//!
//! # The parameter interface
//! Every model implements [`Params`]: it lists its tensors, in a fixed order, as named flat
//! `f32` slices (`0.weight`, `gru.weight_hh_l0`: PyTorch's names and layouts). **Gradients are stored in a
//! value of the model's own type** (`let mut grads = model.zeros_like()`), so optimisers,
//! clipping, zero-grad, target-network copies, gradient sums across batch shards and
//! save/load are each written once, for any model:
//!
//! ```
//! use mpeds::nn::{Adam, Mlp, MlpTape, Params, softmax_cross_entropy};
//! use mpeds::rng::Rng;
//! use ndarray::Array2;
//!
//! let mut rng = Rng::new(0);
//! let mut model = Mlp::new(&[21, 64, 64, 5], &mut rng);
//! let mut grads = model.zeros_like();
//! let mut adam = Adam::new(1e-5);
//! let mut tape = MlpTape::default();
//! let x = Array2::<f32>::zeros((8, 21));
//! let targets = [0usize; 8];
//!
//! model.forward_train(x.view(), &mut tape);
//! let mut d_logits = Array2::zeros((8, 5));
//! let loss = softmax_cross_entropy(tape.output(), &targets, d_logits.view_mut(), 8);
//! grads.set_zero();
//! model.backward(&mut tape, d_logits.view(), &mut grads);
//! grads.clip_global_norm(25.0);
//! adam.step(&mut model, &grads, 1e-3);
//! assert!(loss.is_finite());
//! ```
//!
//! # Conventions
//! * Batches are rows: `[rows, features]`; sequences are time-major `[T, B, features]`
//!   (flattened to `[T·B, features]`, row `t·B + b`), so each step's rows are contiguous.
//! * Training forwards write into a reusable *tape* (`MlpTape`, `GruTape`, …) that keeps
//!   what backward needs; backward accumulates (`+=`) into the gradient model, so call
//!   [`Params::set_zero`] first. Inference paths (`infer`, `step`) use a reusable
//!   workspace and allocate nothing once warmed up.
//! * Initialisation is PyTorch's: U(±1/√fan_in) for Linear weight and bias, U(±1/√hidden)
//!   for every GRU tensor, drawn from [`crate::rng::Rng`] in parameter order.
//! * No threads inside a layer; [`Shards`] splits a batch into fixed row ranges on rayon
//!   and sums the gradients in a fixed order, so results do not depend on the thread count.
//!   Matrix products run single-threaded on hand-blocked AVX-512 or AVX2+FMA kernels
//!   (`kernels.rs`, the same bits on either), or on matrixmultiply where neither is there
//!   or `MPEDS_NN_PORTABLE=1` is set. The unit tests run the layers on every path the CPU has.
//! * A model made of layers implements [`Params`] by concatenating its parts' tensors
//!   with a prefix, e.g. `self.encoder.params().into_iter().map(|t| t.prefixed("encoder"))`
//!   (see [`GruNet`]). The trainers (`mpeds::train`) put these pieces together into
//!   complete VDN, BC and reward-model updates.
//!
//! # Files
//! Each file uses only the files before it in this chain, so there are no import cycles:
//! `math` (portable matrix product, `exp`, CPU dispatch, array helpers) ← `kernels`
//! (matrix products for these shapes) ← `linear` ← `mlp` ← `gru` ← `gru_net`. Beside
//! the chain, `loss`, `optim`, `io` and `shard` (and the tests' `gradcheck`) use at most
//! `math` and the [`Params`] interface defined here.

mod gru;
mod gru_net;
mod io;
mod kernels;
mod linear;
mod loss;
pub(crate) mod math;
mod mlp;
mod optim;
mod shard;

#[cfg(test)]
pub(crate) mod gradcheck;

pub use gru::{Gru, GruState, GruTape};
pub use gru_net::{GruNet, GruNetState, GruNetTape};
pub use io::{load, load_weights, save, save_weights, NnError, CARD_FILE, WEIGHTS_FILE};
pub use linear::{relu_backward_inplace, relu_inplace, Linear};
pub use loss::{
    bradley_terry, log_sigmoid, mse, softmax_cross_entropy, softplus, step_smoothness, variance,
};
pub use mlp::{argmax_rows, argmax_rows_within, Mlp, MlpTape, MlpWorkspace};
pub use optim::{Adam, LrSchedule};
pub use shard::{shard_ranges, Shards};

/// A read-only view of one named parameter tensor (row-major, PyTorch layout).
pub struct Tensor<'a> {
    pub name: String,
    pub shape: Vec<usize>,
    pub data: &'a [f32],
}

/// A mutable view of one named parameter tensor.
pub struct TensorMut<'a> {
    pub name: String,
    pub shape: Vec<usize>,
    pub data: &'a mut [f32],
}

impl<'a> Tensor<'a> {
    /// Puts `prefix.` in front of the name, for nesting a layer inside a model.
    pub fn prefixed(mut self, prefix: &str) -> Self {
        self.name = format!("{prefix}.{}", self.name);
        self
    }
}

impl<'a> TensorMut<'a> {
    pub fn prefixed(mut self, prefix: &str) -> Self {
        self.name = format!("{prefix}.{}", self.name);
        self
    }
}

/// A model (or its gradient, which has the same type): a fixed, ordered list of named f32
/// tensors. Implementors write `params` and `params_mut` (same names, same order); all
/// the rest is provided.
pub trait Params {
    fn params(&self) -> Vec<Tensor<'_>>;
    fn params_mut(&mut self) -> Vec<TensorMut<'_>>;

    /// Total number of scalars.
    fn num_params(&self) -> usize {
        self.params().iter().map(|t| t.data.len()).sum()
    }

    /// A zero-filled copy with the same shapes: the gradient holder for this model.
    fn zeros_like(&self) -> Self
    where
        Self: Clone,
    {
        let mut g = self.clone();
        g.set_zero();
        g
    }

    /// Fills every tensor with 0 (zero-grad).
    fn set_zero(&mut self) {
        for t in self.params_mut() {
            t.data.fill(0.0);
        }
    }

    /// Multiplies every tensor by `factor`.
    fn scale(&mut self, factor: f32) {
        for t in self.params_mut() {
            t.data.iter_mut().for_each(|x| *x *= factor);
        }
    }

    /// `self += other`, tensor by tensor (summing gradients of batch shards).
    fn add_assign(&mut self, other: &Self)
    where
        Self: Sized,
    {
        zip_params(self, other, |dst, src| {
            dst.iter_mut().zip(src).for_each(|(d, s)| *d += s);
        });
    }

    /// Hard copy of `other`'s values (target network update).
    fn copy_from(&mut self, other: &Self)
    where
        Self: Sized,
    {
        zip_params(self, other, |dst, src| dst.copy_from_slice(src));
    }

    /// Polyak averaging: `self ← (1 − tau)·self + tau·other`; `tau = 1` is a hard copy.
    fn polyak_from(&mut self, other: &Self, tau: f32)
    where
        Self: Sized,
    {
        zip_params(self, other, |dst, src| {
            dst.iter_mut()
                .zip(src)
                .for_each(|(d, s)| *d += tau * (s - *d));
        });
    }

    /// ‖all tensors‖₂, accumulated in f64 so the result does not depend on tensor sizes.
    fn global_norm(&self) -> f32 {
        let sum_sq: f64 = self
            .params()
            .iter()
            .map(|t| t.data.iter().map(|&x| (x as f64) * (x as f64)).sum::<f64>())
            .sum();
        sum_sq.sqrt() as f32
    }

    /// Scales all tensors so the global norm is at most `max_norm` (optax
    /// `clip_by_global_norm`: unchanged when already below). Returns the norm before.
    fn clip_global_norm(&mut self, max_norm: f32) -> f32 {
        let norm = self.global_norm();
        if norm > max_norm {
            self.scale(max_norm / norm);
        }
        norm
    }
}

/// Calls `f(dst, src)` for each pair of same-named tensors of two models of one type.
/// Panics if the layouts differ, which only a bug (two differently built models) can cause.
pub(crate) fn zip_params<M: Params>(dst: &mut M, src: &M, mut f: impl FnMut(&mut [f32], &[f32])) {
    let src = src.params();
    let dst = dst.params_mut();
    assert_eq!(
        dst.len(),
        src.len(),
        "models have different numbers of tensors"
    );
    for (d, s) in dst.into_iter().zip(src) {
        assert!(
            d.name == s.name && d.shape == s.shape,
            "tensor mismatch: {} {:?} vs {} {:?}",
            d.name,
            d.shape,
            s.name,
            s.shape
        );
        f(d.data, s.data);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    #[test]
    fn parameter_interface_names_copies_and_averages() {
        let online = GruNet::new(21, 8, 8, &[5], &mut Rng::new(1));
        let names: Vec<String> = online.params().into_iter().map(|t| t.name).collect();
        assert_eq!(
            names,
            [
                "encoder.weight",
                "encoder.bias",
                "gru.weight_ih_l0",
                "gru.weight_hh_l0",
                "gru.bias_ih_l0",
                "gru.bias_hh_l0",
                "head.0.weight",
                "head.0.bias"
            ]
        );
        assert_eq!(
            online.num_params(),
            21 * 8 + 8 + 3 * 8 * 8 * 2 + 2 * 24 + 8 * 5 + 5
        );

        let mut target = GruNet::new(21, 8, 8, &[5], &mut Rng::new(2));
        let before = target.clone();
        target.polyak_from(&online, 0.25);
        let (o, b, t) = (
            &online.gru.weight_hh,
            &before.gru.weight_hh,
            &target.gru.weight_hh,
        );
        for ((&o, &b), &t) in o.iter().zip(b).zip(t) {
            assert!((t - (0.75 * b + 0.25 * o)).abs() < 1e-6);
        }
        target.copy_from(&online);
        assert_eq!(target, online);

        let mut sum = online.zeros_like();
        assert_eq!(sum.global_norm(), 0.0);
        sum.add_assign(&online);
        sum.add_assign(&online);
        sum.scale(0.5);
        assert_eq!(sum, online);
    }

    #[test]
    #[should_panic(expected = "tensor mismatch")]
    fn copying_between_different_architectures_panics() {
        let mut small = Mlp::new(&[4, 8, 2], &mut Rng::new(1));
        small.copy_from(&Mlp::new(&[4, 9, 2], &mut Rng::new(1)));
    }
}
