//! Fully connected layer `y = x·Wᵀ + b` (PyTorch layout, W is `[out, in]`) and ReLU.

use ndarray::{Array1, Array2, ArrayView2, ArrayViewMut2};

use super::kernels::{matmul, matmul_at_b, with_packed, Epilogue, Init, Layout};
use super::math::multiversion;
use super::{Params, Tensor, TensorMut};
use crate::rng::Rng;

/// `y = x·Wᵀ + b`. As a gradient holder it holds ∂L/∂W and ∂L/∂b.
#[derive(Clone, Debug, PartialEq)]
pub struct Linear {
    /// `[out, in]`.
    pub weight: Array2<f32>,
    /// `[out]`.
    pub bias: Array1<f32>,
}

impl Linear {
    /// PyTorch's default init: weight and bias ~ U(±1/√in), weight drawn first, row-major.
    pub fn new(inputs: usize, outputs: usize, rng: &mut Rng) -> Self {
        let bound = 1.0 / (inputs as f32).sqrt();
        let weight =
            Array2::from_shape_simple_fn((outputs, inputs), || rng.uniform_f32(-bound, bound));
        let bias = Array1::from_shape_simple_fn(outputs, || rng.uniform_f32(-bound, bound));
        Linear { weight, bias }
    }

    pub fn inputs(&self) -> usize {
        self.weight.ncols()
    }

    pub fn outputs(&self) -> usize {
        self.weight.nrows()
    }

    /// `out = x·Wᵀ + b` (overwrites `out`, `[rows, outputs]`).
    pub fn forward_into(&self, x: ArrayView2<f32>, out: ArrayViewMut2<f32>) {
        self.forward_fused(x, out, false);
    }

    /// `out = x·Wᵀ + b`, then ReLU if `relu` (fused into the product's store).
    pub(crate) fn forward_fused(&self, x: ArrayView2<f32>, out: ArrayViewMut2<f32>, relu: bool) {
        assert_eq!(x.ncols(), self.inputs(), "Linear input width");
        assert_eq!(
            out.dim(),
            (x.nrows(), self.outputs()),
            "Linear output shape"
        );
        let bias = self.bias.as_slice().expect("bias is contiguous");
        let epilogue = if relu { Epilogue::Relu } else { Epilogue::None };
        with_packed(self.weight.view(), Layout::Transposed, |w_t| {
            matmul(x, w_t, out, Init::Bias(bias), epilogue)
        });
    }

    pub fn forward(&self, x: ArrayView2<f32>) -> Array2<f32> {
        let mut out = Array2::zeros((x.nrows(), self.outputs()));
        self.forward_into(x, out.view_mut());
        out
    }

    /// Adds this batch's ∂L/∂W = d_outᵀ·x and ∂L/∂b = Σ_rows d_out to `grads`.
    pub fn accumulate_grads(&self, x: ArrayView2<f32>, d_out: ArrayView2<f32>, grads: &mut Linear) {
        assert_eq!(
            d_out.dim(),
            (x.nrows(), self.outputs()),
            "Linear d_out shape"
        );
        let bias = grads.bias.as_slice_mut().expect("bias is contiguous");
        matmul_at_b(d_out, x, grads.weight.view_mut(), Some(bias));
    }

    /// `d_x = d_out·W` (overwrites `d_x`, `[rows, inputs]`).
    pub fn input_grad_into(&self, d_out: ArrayView2<f32>, d_x: ArrayViewMut2<f32>) {
        assert_eq!(
            d_x.dim(),
            (d_out.nrows(), self.inputs()),
            "Linear d_x shape"
        );
        with_packed(self.weight.view(), Layout::AsIs, |w| {
            matmul(d_out, w, d_x, Init::Zero, Epilogue::None)
        });
    }

    /// Both halves of the backward pass; returns ∂L/∂x.
    pub fn backward(
        &self,
        x: ArrayView2<f32>,
        d_out: ArrayView2<f32>,
        grads: &mut Linear,
    ) -> Array2<f32> {
        self.accumulate_grads(x, d_out, grads);
        let mut d_x = Array2::zeros((d_out.nrows(), self.inputs()));
        self.input_grad_into(d_out, d_x.view_mut());
        d_x
    }
}

impl Params for Linear {
    fn params(&self) -> Vec<Tensor<'_>> {
        vec![
            Tensor {
                name: "weight".into(),
                shape: self.weight.shape().to_vec(),
                data: self.weight.as_slice().expect("weight is contiguous"),
            },
            Tensor {
                name: "bias".into(),
                shape: self.bias.shape().to_vec(),
                data: self.bias.as_slice().expect("bias is contiguous"),
            },
        ]
    }

    fn params_mut(&mut self) -> Vec<TensorMut<'_>> {
        let weight_shape = self.weight.shape().to_vec();
        let bias_shape = self.bias.shape().to_vec();
        vec![
            TensorMut {
                name: "weight".into(),
                shape: weight_shape,
                data: self.weight.as_slice_mut().expect("weight is contiguous"),
            },
            TensorMut {
                name: "bias".into(),
                shape: bias_shape,
                data: self.bias.as_slice_mut().expect("bias is contiguous"),
            },
        ]
    }
}

multiversion! {
    fn relu_slice(x: &mut [f32]) {
        x.iter_mut().for_each(|v| *v = v.max(0.0));
    }
}

multiversion! {
    fn relu_backward_slice(d: &mut [f32], y: &[f32]) {
        d.iter_mut().zip(y).for_each(|(d, &y)| {
            if y <= 0.0 {
                *d = 0.0;
            }
        });
    }
}

/// `x ← max(x, 0)`.
pub fn relu_inplace(mut x: ArrayViewMut2<f32>) {
    match x.as_slice_mut() {
        Some(s) => relu_slice(s),
        None => x.mapv_inplace(|v| v.max(0.0)),
    }
}

/// Backward of ReLU given its *output* `y`: `d ← d · [y > 0]` (the subgradient at 0 is 0,
/// as in PyTorch).
pub fn relu_backward_inplace(mut d: ArrayViewMut2<f32>, y: ArrayView2<f32>) {
    assert_eq!(d.dim(), y.dim(), "ReLU backward shapes");
    match (d.as_slice_mut(), y.as_slice()) {
        (Some(d), Some(y)) => relu_backward_slice(d, y),
        (_, _) => d.zip_mut_with(&y, |d, &y| {
            if y <= 0.0 {
                *d = 0.0;
            }
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::{
        assert_grads_match, assert_input_grad_matches, compare_param_grads, params_f64,
        random_array, reference_linear, to_f64,
    };
    use crate::nn::kernels::paths::on_each;

    #[test]
    fn linear_gradients_match_finite_differences() {
        on_each(|_path| {
            let mut rng = Rng::new(11);
            let layer = Linear::new(4, 3, &mut rng);
            let x = random_array((5, 4), &mut rng);
            let probe = random_array((5, 3), &mut rng);
            let probe64 = to_f64(&probe);
            // L = Σ probe ⊙ (x·Wᵀ + b): a loss whose gradient reaches every output.
            let loss = |t: &[Vec<f64>], x: &Array2<f64>| {
                (reference_linear(x, &t[0], &t[1]) * &probe64).sum()
            };
            let worst = (to_f64(&layer.forward(x.view()))
                - reference_linear(&to_f64(&x), &params_f64(&layer)[0], &params_f64(&layer)[1]))
            .fold(0.0f64, |m, d| m.max(d.abs()));
            assert!(worst < 1e-6, "forward deviates by {worst}");
            let mut grads = layer.zeros_like();
            let d_x = layer.backward(x.view(), probe.view(), &mut grads);
            assert_grads_match(&layer, &grads, |t| loss(t, &to_f64(&x)));
            let point = params_f64(&layer);
            assert_input_grad_matches(&x, &d_x, |x| loss(&point, x));
        });
    }

    #[test]
    fn wrong_gradient_is_caught() {
        // The gradient check itself: it passes the true gradient and fails wrong ones.
        on_each(|_path| {
            let mut rng = Rng::new(5);
            let layer = Linear::new(3, 2, &mut rng);
            let x: Array2<f32> = random_array((4, 3), &mut rng);
            let x64 = to_f64(&x);
            let loss = |t: &[Vec<f64>]| reference_linear(&x64, &t[0], &t[1]).mapv(|v| v * v).sum();
            let mut grads = layer.zeros_like();
            let d_out = layer.forward(x.view()) * 2.0;
            layer.accumulate_grads(x.view(), d_out.view(), &mut grads);
            compare_param_grads(&layer, &grads, loss).assert_ok();

            // A 5 % error in one weight's gradient, and a bias gradient that forgot a row.
            let mut off_by_5_percent = grads.clone();
            off_by_5_percent.weight[[1, 2]] *= 1.05;
            let report = compare_param_grads(&layer, &off_by_5_percent, loss);
            assert_eq!(report.failures.len(), 1, "{:?}", report.failures);
            let mut missing_row = grads.clone();
            missing_row.bias -= &d_out.row(3);
            assert_eq!(
                compare_param_grads(&layer, &missing_row, loss)
                    .failures
                    .len(),
                2
            );
        });
    }

    #[test]
    fn relu_backward_masks_by_output() {
        let mut y = Array2::from_shape_vec((1, 4), vec![-1.0, 0.0, 2.0, 3.0]).unwrap();
        relu_inplace(y.view_mut());
        assert_eq!(y.as_slice().unwrap(), &[0.0, 0.0, 2.0, 3.0]);
        let mut d = Array2::from_elem((1, 4), 5.0);
        relu_backward_inplace(d.view_mut(), y.view());
        assert_eq!(d.as_slice().unwrap(), &[0.0, 0.0, 5.0, 5.0]);
    }
}
