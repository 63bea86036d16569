//! Finite-difference gradient checks for the tests, computed in f64.
//!
//! The layers are f32; each test also writes the same math as a plain f64 reference (the
//! `reference_*` functions below, straight from the equations), checks the f32 forward
//! against it, and compares the f32 analytic gradient with central differences of the f64
//! reference at the same point (the f32 parameters are exact in f64). In f64 the step can
//! be 1e-6, so the f32 rounding noise and ReLU kinks that plague f32 differences vanish.
//! Rule per scalar: where |analytic| or |numeric| > 1e-3 they must agree to 0.5 %
//! relative, below that to 1e-5 absolute. The f32 gradient's own rounding is ~1e-6
//! relative, so a 0.5 % bar leaves room while catching any wrong term;
//! `linear::tests::wrong_gradient_is_caught` shows a 5 % error in one entry fails.

use ndarray::{Array, Array2, Array3, ArrayView2, Dimension};

use super::Params;
use crate::rng::Rng;

const STEP: f64 = 1e-6;
const REL_TOL: f64 = 0.005;
const ABS_TOL: f64 = 1e-5;
const SMALL: f64 = 1e-3;

/// Asserts `‖a − b‖ < rel·‖a‖` over all parameters: two computations of the same
/// gradients or weights that differ only in the order of their sums.
pub fn assert_params_close<M: Params + Clone>(a: &M, b: &M, rel: f32) {
    let mut diff = b.clone();
    diff.scale(-1.0);
    diff.add_assign(a);
    assert!(
        diff.global_norm() < rel * a.global_norm(),
        "parameters differ by {} (norm {})",
        diff.global_norm(),
        a.global_norm()
    );
}

pub fn random_array<Sh: ndarray::ShapeBuilder>(shape: Sh, rng: &mut Rng) -> Array<f32, Sh::Dim> {
    Array::from_shape_simple_fn(shape, || rng.uniform_f32(-1.0, 1.0))
}

/// Outcome of comparing one set of gradients.
#[derive(Debug, Default)]
pub struct Report {
    pub compared: usize,
    pub compared_large: usize,
    pub failures: Vec<String>,
}

impl Report {
    fn check(&mut self, what: String, analytic: f64, numeric: f64) {
        self.compared += 1;
        let err = (analytic - numeric).abs();
        let magnitude = analytic.abs().max(numeric.abs());
        let ok = if magnitude > SMALL {
            self.compared_large += 1;
            err <= REL_TOL * magnitude
        } else {
            err <= ABS_TOL
        };
        if !ok {
            self.failures.push(format!(
                "{what}: analytic {analytic:.6e}, numeric {numeric:.6e}"
            ));
        }
    }

    pub fn assert_ok(&self) {
        assert!(
            self.failures.is_empty(),
            "gradient check failed ({} of {}):\n{}",
            self.failures.len(),
            self.compared,
            self.failures.join("\n")
        );
        // Guard against a vacuous pass (everything tiny); most entries must be sizeable.
        assert!(
            self.compared_large * 2 >= self.compared,
            "only {} of {} gradients above {SMALL}",
            self.compared_large,
            self.compared
        );
    }
}

/// Compares `analytic` with central differences of `loss` around `point`, entry by entry.
pub fn compare_flat(
    names: &str,
    analytic: &[f32],
    point: &[f64],
    mut loss: impl FnMut(&[f64]) -> f64,
    report: &mut Report,
) {
    assert_eq!(analytic.len(), point.len());
    let mut probe = point.to_vec();
    for (k, &g) in analytic.iter().enumerate() {
        probe[k] = point[k] + STEP;
        let up = loss(&probe);
        probe[k] = point[k] - STEP;
        let down = loss(&probe);
        probe[k] = point[k];
        report.check(
            format!("{names}[{k}]"),
            g as f64,
            (up - down) / (2.0 * STEP),
        );
    }
}

/// The model's tensors as f64 vectors, in `params()` order.
pub fn params_f64<M: Params>(model: &M) -> Vec<Vec<f64>> {
    model
        .params()
        .iter()
        .map(|t| t.data.iter().map(|&v| v as f64).collect())
        .collect()
}

/// Compares `grads` with finite differences of `loss`, an f64 reference of the model's
/// loss taking the tensors (in `params()` order) as f64 vectors.
pub fn compare_param_grads<M: Params>(
    model: &M,
    grads: &M,
    loss: impl Fn(&[Vec<f64>]) -> f64,
) -> Report {
    let mut report = Report::default();
    let point = params_f64(model);
    for (i, tensor) in grads.params().iter().enumerate() {
        let mut tensors = point.clone();
        compare_flat(
            &tensor.name,
            tensor.data,
            &point[i],
            |values| {
                tensors[i].copy_from_slice(values);
                loss(&tensors)
            },
            &mut report,
        );
    }
    report
}

pub fn assert_grads_match<M: Params>(model: &M, grads: &M, loss: impl Fn(&[Vec<f64>]) -> f64) {
    compare_param_grads(model, grads, loss).assert_ok();
}

/// Compares an input gradient with finite differences of an f64 reference `loss(x)`.
pub fn assert_input_grad_matches<D: Dimension>(
    x: &Array<f32, D>,
    d_x: &Array<f32, D>,
    loss: impl Fn(&Array<f64, D>) -> f64,
) {
    assert_eq!(x.shape(), d_x.shape());
    let x64 = x.mapv(|v| v as f64);
    let point: Vec<f64> = x64.iter().copied().collect();
    let analytic: Vec<f32> = d_x.iter().copied().collect();
    let mut report = Report::default();
    let mut probe = x64.clone();
    compare_flat(
        "input",
        &analytic,
        &point,
        |values| {
            probe.iter_mut().zip(values).for_each(|(p, &v)| *p = v);
            loss(&probe)
        },
        &mut report,
    );
    report.assert_ok();
}

// ---- f64 references, written from the equations, unoptimised -------------------------

pub fn to_f64<D: Dimension>(a: &Array<f32, D>) -> Array<f64, D> {
    a.mapv(|v| v as f64)
}

/// `x·Wᵀ + b` with W `[out, in]` row-major in `w`.
pub fn reference_linear(x: &Array2<f64>, w: &[f64], b: &[f64]) -> Array2<f64> {
    let (rows, inputs) = x.dim();
    let outputs = b.len();
    assert_eq!(w.len(), outputs * inputs);
    Array2::from_shape_fn((rows, outputs), |(r, o)| {
        b[o] + (0..inputs)
            .map(|k| w[o * inputs + k] * x[[r, k]])
            .sum::<f64>()
    })
}

/// Linear layers from consecutive (weight, bias) tensors, ReLU between them.
pub fn reference_mlp(x: &Array2<f64>, tensors: &[Vec<f64>]) -> Array2<f64> {
    let layers = tensors.len() / 2;
    let mut a = x.clone();
    for l in 0..layers {
        a = reference_linear(&a, &tensors[2 * l], &tensors[2 * l + 1]);
        if l + 1 < layers {
            a.mapv_inplace(|v| v.max(0.0));
        }
    }
    a
}

/// torch.nn.GRU from h = 0 over `x: [T, B, in]`; tensors weight_ih, weight_hh, bias_ih, bias_hh.
pub fn reference_gru(x: &Array3<f64>, tensors: &[Vec<f64>]) -> Array3<f64> {
    let (steps, batch, inputs) = x.dim();
    let (w_ih, w_hh, b_ih, b_hh) = (&tensors[0], &tensors[1], &tensors[2], &tensors[3]);
    let h = b_ih.len() / 3;
    let sig = |v: f64| 1.0 / (1.0 + (-v).exp());
    let mut out = Array3::zeros((steps, batch, h));
    let mut state = Array2::<f64>::zeros((batch, h));
    for t in 0..steps {
        let mut next = state.clone();
        for b in 0..batch {
            let from_input = |row: usize| {
                b_ih[row]
                    + (0..inputs)
                        .map(|k| w_ih[row * inputs + k] * x[[t, b, k]])
                        .sum::<f64>()
            };
            let from_hidden = |row: usize| {
                b_hh[row]
                    + (0..h)
                        .map(|k| w_hh[row * h + k] * state[[b, k]])
                        .sum::<f64>()
            };
            for j in 0..h {
                let r = sig(from_input(j) + from_hidden(j));
                let z = sig(from_input(h + j) + from_hidden(h + j));
                let n = (from_input(2 * h + j) + r * from_hidden(2 * h + j)).tanh();
                next[[b, j]] = (1.0 - z) * n + z * state[[b, j]];
            }
        }
        state = next;
        out.slice_mut(ndarray::s![t, .., ..]).assign(&state);
    }
    out
}

/// Mean softmax cross-entropy.
pub fn reference_cross_entropy(logits: ArrayView2<f64>, targets: &[usize]) -> f64 {
    logits
        .rows()
        .into_iter()
        .zip(targets)
        .map(|(row, &t)| row.iter().map(|v| v.exp()).sum::<f64>().ln() - row[t])
        .sum::<f64>()
        / targets.len() as f64
}
