//! Adam / AdamW and learning-rate schedules, matching optax (the reference code's stack).

use serde::{Deserialize, Serialize};

use super::math::multiversion;
use super::Params;

/// Adam with optional decoupled weight decay (AdamW, Loshchilov & Hutter):
/// `p ← p − lr·(m̂ / (√v̂ + eps) + weight_decay·p)`, as optax `adamw` and torch `AdamW`.
/// The moment buffers are created on the first step to the model's layout.
#[derive(Clone, Debug)]
pub struct Adam {
    pub beta1: f32,
    pub beta2: f32,
    /// Added to √v̂. The reference uses 1e-5 (reward model, BC) and 1e-3 (VDN); torch's
    /// default is 1e-8.
    pub eps: f32,
    /// Decoupled weight decay; 0 is plain Adam.
    pub weight_decay: f32,
    updates: u64,
    moments: Vec<Moments>,
}

#[derive(Clone, Debug)]
struct Moments {
    name: String,
    first: Vec<f32>,
    second: Vec<f32>,
}

impl Adam {
    /// Adam with betas (0.9, 0.999).
    pub fn new(eps: f32) -> Self {
        Adam {
            beta1: 0.9,
            beta2: 0.999,
            eps,
            weight_decay: 0.0,
            updates: 0,
            moments: Vec::new(),
        }
    }

    /// AdamW with betas (0.9, 0.999); the reference reward model uses eps 1e-5, decay 1e-4.
    pub fn adamw(eps: f32, weight_decay: f32) -> Self {
        Adam {
            weight_decay,
            ..Adam::new(eps)
        }
    }

    /// Updates taken so far (the `t` of the bias correction).
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// One update of `model` from `grads` (a value of the model's type) at rate `lr`.
    pub fn step<M: Params>(&mut self, model: &mut M, grads: &M, lr: f32) {
        let grads = grads.params();
        let params = model.params_mut();
        assert_eq!(
            params.len(),
            grads.len(),
            "gradient model has another layout"
        );
        if self.moments.is_empty() {
            self.moments = grads
                .iter()
                .map(|g| Moments {
                    name: g.name.clone(),
                    first: vec![0.0; g.data.len()],
                    second: vec![0.0; g.data.len()],
                })
                .collect();
        }
        assert_eq!(
            self.moments.len(),
            params.len(),
            "optimiser was used with another model"
        );
        self.updates += 1;
        let t = self.updates as i32;
        let correction1 = 1.0 - self.beta1.powi(t);
        let correction2 = 1.0 - self.beta2.powi(t);
        let hyper = AdamStep {
            lr,
            beta1: self.beta1,
            beta2: self.beta2,
            eps: self.eps,
            weight_decay: self.weight_decay,
            step_size: lr / correction1,
            inv_sqrt_correction2: 1.0 / correction2.sqrt(),
        };
        for ((p, g), m) in params.into_iter().zip(&grads).zip(&mut self.moments) {
            assert!(
                p.name == g.name && p.name == m.name && p.data.len() == m.first.len(),
                "tensor {} does not match the optimiser state",
                p.name
            );
            adam_update(p.data, g.data, &mut m.first, &mut m.second, hyper);
        }
    }
}

#[derive(Clone, Copy)]
struct AdamStep {
    lr: f32,
    beta1: f32,
    beta2: f32,
    eps: f32,
    weight_decay: f32,
    step_size: f32,
    inv_sqrt_correction2: f32,
}

multiversion! {
    fn adam_update(p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], s: AdamStep) {
        let n = p.len();
        let (g, m, v) = (&g[..n], &mut m[..n], &mut v[..n]);
        for i in 0..n {
            let gi = g[i];
            let mi = s.beta1 * m[i] + (1.0 - s.beta1) * gi;
            let vi = s.beta2 * v[i] + (1.0 - s.beta2) * gi * gi;
            m[i] = mi;
            v[i] = vi;
            let denom = vi.sqrt() * s.inv_sqrt_correction2 + s.eps;
            p[i] -= s.step_size * mi / denom + s.lr * s.weight_decay * p[i];
        }
    }
}

/// Learning rate as a function of the update count (0-based), as the optax schedules.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum LrSchedule {
    Constant {
        lr: f32,
    },
    /// From `start` to `end` linearly over `steps` updates, then `end` (optax
    /// `linear_schedule`; the reference BC uses 1e-3 → 1e-4 over the whole run).
    Linear {
        start: f32,
        end: f32,
        steps: u64,
    },
    /// Half a cosine from `peak` to `end` over `steps` updates, then `end` (optax
    /// `cosine_decay_schedule` with `alpha = end / peak`).
    Cosine {
        peak: f32,
        end: f32,
        steps: u64,
    },
    /// The same cosine, restarted every `period` updates (the reference reward model:
    /// `lr · cosine(count % 200 / 200)`).
    CosineRestarts {
        peak: f32,
        end: f32,
        period: u64,
    },
}

impl LrSchedule {
    pub fn at(&self, update: u64) -> f32 {
        match *self {
            LrSchedule::Constant { lr } => lr,
            LrSchedule::Linear { start, end, steps } => {
                let frac = update.min(steps) as f64 / steps.max(1) as f64;
                // Written as a weighted mean so that the last update gives `end` exactly.
                (start as f64 * (1.0 - frac) + end as f64 * frac) as f32
            }
            LrSchedule::Cosine { peak, end, steps } => cosine(peak, end, update.min(steps), steps),
            LrSchedule::CosineRestarts { peak, end, period } => {
                cosine(peak, end, update % period.max(1), period)
            }
        }
    }
}

fn cosine(peak: f32, end: f32, done: u64, total: u64) -> f32 {
    let frac = done as f64 / total.max(1) as f64;
    let decay = 0.5 * (1.0 + (std::f64::consts::PI * frac).cos());
    (end as f64 * (1.0 - decay) + peak as f64 * decay) as f32
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::kernels::paths::on_each;
    use crate::nn::{mse, Linear, Mlp, MlpTape};
    use crate::rng::Rng;
    use ndarray::Array2;

    #[test]
    fn adam_reduces_a_regression_loss() {
        on_each(|_path| {
            let mut rng = Rng::new(51);
            let mut model = Mlp::new(&[3, 16, 1], &mut rng);
            let x = Array2::from_shape_simple_fn((64, 3), || rng.uniform_f32(-1.0, 1.0));
            let y: Vec<f32> = x
                .rows()
                .into_iter()
                .map(|r| r[0] * 2.0 - r[1] + 0.5 * r[2] * r[2])
                .collect();
            let mut grads = model.zeros_like();
            let mut adam = Adam::new(1e-8);
            let mut tape = MlpTape::default();
            let mut d = Array2::zeros((64, 1));
            let mut losses = Vec::new();
            for _ in 0..300 {
                model.forward_train(x.view(), &mut tape);
                let loss = mse(
                    tape.output().as_slice().unwrap(),
                    &y,
                    d.as_slice_mut().unwrap(),
                    64,
                );
                losses.push(loss);
                grads.set_zero();
                model.backward(&mut tape, d.view(), &mut grads);
                adam.step(&mut model, &grads, 1e-2);
            }
            assert!(
                losses[299] < 0.05 * losses[0],
                "{} → {}",
                losses[0],
                losses[299]
            );
            assert_eq!(adam.updates(), 300);
        });
    }

    #[test]
    fn first_adam_step_moves_each_weight_by_lr() {
        // With bias correction, step 1 is lr·g/(|g| + eps): a sign step of size lr.
        let mut model = Linear::new(2, 1, &mut Rng::new(1));
        let before = model.clone();
        let mut grads = model.zeros_like();
        grads.weight[[0, 0]] = 0.3;
        grads.weight[[0, 1]] = -2.0;
        Adam::new(1e-8).step(&mut model, &grads, 0.01);
        assert!((before.weight[[0, 0]] - model.weight[[0, 0]] - 0.01).abs() < 1e-6);
        assert!((model.weight[[0, 1]] - before.weight[[0, 1]] - 0.01).abs() < 1e-6);
        assert_eq!(model.bias, before.bias);
    }

    #[test]
    fn adamw_decays_weights_without_gradient() {
        let mut model = Linear::new(2, 2, &mut Rng::new(2));
        let before = model.clone();
        let grads = model.zeros_like();
        Adam::adamw(1e-5, 0.1).step(&mut model, &grads, 0.5);
        // Zero gradient: only the decoupled decay p ← p·(1 − lr·wd) acts.
        for (a, b) in model.weight.iter().zip(before.weight.iter()) {
            assert!((a - b * 0.95).abs() < 1e-7);
        }
    }

    #[test]
    fn clipping_caps_the_global_norm() {
        let mut grads = Mlp::new(&[4, 8, 2], &mut Rng::new(3));
        grads.scale(10.0);
        let before = grads.global_norm();
        assert!(before > 1.0);
        let reported = grads.clip_global_norm(0.5);
        assert_eq!(reported, before);
        assert!((grads.global_norm() - 0.5).abs() < 1e-5);
        let unchanged = grads.clone();
        grads.clip_global_norm(25.0);
        assert_eq!(grads, unchanged);
    }

    #[test]
    fn schedules_hit_their_endpoints() {
        let linear = LrSchedule::Linear {
            start: 1e-3,
            end: 1e-4,
            steps: 100,
        };
        assert_eq!(linear.at(0), 1e-3);
        assert!((linear.at(50) - 5.5e-4).abs() < 1e-9);
        assert_eq!(linear.at(100), 1e-4);
        assert_eq!(linear.at(1000), 1e-4);
        let cosine = LrSchedule::Cosine {
            peak: 1e-3,
            end: 0.0,
            steps: 200,
        };
        assert_eq!(cosine.at(0), 1e-3);
        assert!((cosine.at(100) - 5e-4).abs() < 1e-9);
        assert_eq!(cosine.at(200), 0.0);
        assert_eq!(cosine.at(500), 0.0);
        let restarts = LrSchedule::CosineRestarts {
            peak: 1e-3,
            end: 0.0,
            period: 200,
        };
        assert_eq!(restarts.at(0), 1e-3);
        assert!(restarts.at(199) < 1e-6);
        assert_eq!(restarts.at(200), 1e-3);
        assert_eq!(restarts.at(300), cosine.at(100));
        assert_eq!(LrSchedule::Constant { lr: 5e-3 }.at(12345), 5e-3);
        let json = serde_json::to_string(&restarts).unwrap();
        assert_eq!(serde_json::from_str::<LrSchedule>(&json).unwrap(), restarts);
    }
}
