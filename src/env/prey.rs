//! The paper's learned prey for cooperative tag (`tag-paper`).
//!
//! The reference code's tag experiments run the three adversaries against a fixed,
//! learned prey: an `ActorRNN` (Dense 16→128 ReLU, flax `GRUCell` 128, Dense 128→128
//! ReLU, Dense 128→5 logits) fed its own current observation (14 values zero-padded
//! to 16), its hidden state zero at reset, its action **sampled** from the softmax of
//! the logits every step. This is that network at inference, on plain loops: one env's
//! prey is a few matrix-vector products, and every env runs its own (no batching, so
//! the prey's moves cannot depend on how a batch is split). Its weights come from
//! outside (`mpeds prey import`); the env only holds them.
//!
//! flax's GRUCell differs from torch's in one place: the reset and update gates have
//! no hidden-side bias (`hr`, `hz` are bias-free; `hn` has one):
//!
//! ```text
//! r  = σ(x·W_ir + b_ir + h·W_hr)
//! z  = σ(x·W_iz + b_iz + h·W_hz)
//! n  = tanh(x·W_in + b_in + r ⊙ (h·W_hn + b_hn))
//! h' = (1 − z) ⊙ n + z ⊙ h
//! ```

use std::sync::{Arc, Mutex};

use crate::nn::math::{multiversion, sigmoid, tanh};
use crate::rng::Rng;

/// The prey's input: its 14-value observation, zero-padded to the adversaries' 16.
pub const PREY_INPUT: usize = 16;
/// Width of the encoder, the GRU and the head.
pub const PREY_HIDDEN: usize = 128;
/// Move actions (no-op, left, right, down, up).
pub const PREY_ACTIONS: usize = 5;
/// Salt that separates the prey's sampling streams from the reset and action streams.
pub const PREY_STREAM: u64 = 0x5EED_0000_0000_00F1;

/// The weights, in flax's layout: every kernel `[in, out]` row-major (y = x·K + b).
#[derive(Clone, Debug, PartialEq)]
pub struct PreyNet {
    /// `Dense_0`: `[16, 128]`, `[128]`.
    pub encoder_kernel: Vec<f32>,
    pub encoder_bias: Vec<f32>,
    /// The GRU's input kernels side by side, `[128, 3·128]` (columns r | z | n), and
    /// their biases `[3·128]`.
    pub input_kernel: Vec<f32>,
    pub input_bias: Vec<f32>,
    /// The hidden kernels, `[128, 3·128]` (r | z | n); only n has a bias, `[128]`.
    pub hidden_kernel: Vec<f32>,
    pub hidden_bias_n: Vec<f32>,
    /// `Dense_1`: `[128, 128]`, `[128]`.
    pub head_kernel: Vec<f32>,
    pub head_bias: Vec<f32>,
    /// `Dense_2`: `[128, 5]`, `[5]`.
    pub logits_kernel: Vec<f32>,
    pub logits_bias: Vec<f32>,
}

/// One env's prey between steps: its GRU state and its own sampling stream.
#[derive(Clone, Debug)]
pub struct PreyMemory {
    pub hidden: [f32; PREY_HIDDEN],
    pub rng: Rng,
}

impl PreyMemory {
    /// The state at the start of episode `episode` of stream `seed`.
    pub fn start(seed: u64, episode: u64) -> Self {
        PreyMemory {
            hidden: [0.0; PREY_HIDDEN],
            rng: Rng::stream(seed ^ PREY_STREAM, episode),
        }
    }
}

/// The (name, shape) of each tensor, in the order of [`PreyNet::tensors`].
pub const TENSOR_SHAPES: [(&str, [usize; 2]); 10] = [
    ("encoder.kernel", [PREY_INPUT, PREY_HIDDEN]),
    ("encoder.bias", [1, PREY_HIDDEN]),
    ("gru.input_kernel", [PREY_HIDDEN, 3 * PREY_HIDDEN]),
    ("gru.input_bias", [1, 3 * PREY_HIDDEN]),
    ("gru.hidden_kernel", [PREY_HIDDEN, 3 * PREY_HIDDEN]),
    ("gru.hidden_bias_n", [1, PREY_HIDDEN]),
    ("head.kernel", [PREY_HIDDEN, PREY_HIDDEN]),
    ("head.bias", [1, PREY_HIDDEN]),
    ("logits.kernel", [PREY_HIDDEN, PREY_ACTIONS]),
    ("logits.bias", [1, PREY_ACTIONS]),
];

/// y = b + x·K for a row-major `[in, out]` kernel: a sum over inputs of scaled kernel
/// rows, which vectorises along `out` and adds in one fixed order. Zero inputs (half of
/// a ReLU's outputs) are skipped: adding 0·K changes nothing.
#[inline(always)]
fn dense(x: &[f32], kernel: &[f32], bias: &[f32], y: &mut [f32]) {
    let out = y.len();
    y.copy_from_slice(bias);
    for (&xi, row) in x.iter().zip(kernel.chunks_exact(out)) {
        if xi != 0.0 {
            for (yo, &k) in y.iter_mut().zip(row) {
                *yo += xi * k;
            }
        }
    }
}

#[inline(always)]
fn relu(v: &mut [f32]) {
    for x in v {
        *x = x.max(0.0);
    }
}

impl PreyNet {
    /// A network of this architecture with every weight drawn from U(±scale) (tests).
    pub fn random(rng: &mut Rng, scale: f32) -> Self {
        let mut draw = |n: usize| (0..n).map(|_| rng.uniform_f32(-scale, scale)).collect();
        let [e, eb, ik, ib, hk, hb, dk, db, lk, lb] = TENSOR_SHAPES.map(|(_, [r, c])| draw(r * c));
        PreyNet {
            encoder_kernel: e,
            encoder_bias: eb,
            input_kernel: ik,
            input_bias: ib,
            hidden_kernel: hk,
            hidden_bias_n: hb,
            head_kernel: dk,
            head_bias: db,
            logits_kernel: lk,
            logits_bias: lb,
        }
    }

    /// The tensors in [`TENSOR_SHAPES`] order.
    pub fn tensors(&self) -> [&Vec<f32>; 10] {
        [
            &self.encoder_kernel,
            &self.encoder_bias,
            &self.input_kernel,
            &self.input_bias,
            &self.hidden_kernel,
            &self.hidden_bias_n,
            &self.head_kernel,
            &self.head_bias,
            &self.logits_kernel,
            &self.logits_bias,
        ]
    }

    pub fn tensors_mut(&mut self) -> [&mut Vec<f32>; 10] {
        [
            &mut self.encoder_kernel,
            &mut self.encoder_bias,
            &mut self.input_kernel,
            &mut self.input_bias,
            &mut self.hidden_kernel,
            &mut self.hidden_bias_n,
            &mut self.head_kernel,
            &mut self.head_bias,
            &mut self.logits_kernel,
            &mut self.logits_bias,
        ]
    }

    /// The first tensor whose length does not match its shape, as a message.
    pub fn check_shapes(&self) -> Result<(), String> {
        for ((name, [r, c]), t) in TENSOR_SHAPES.iter().zip(self.tensors()) {
            if t.len() != r * c {
                return Err(format!(
                    "tensor {name} has {} values, expected {r}×{c}",
                    t.len()
                ));
            }
        }
        Ok(())
    }

    /// One step: updates `hidden` from the padded observation and returns the logits.
    pub fn step(&self, hidden: &mut [f32; PREY_HIDDEN], input: &[f32; PREY_INPUT]) -> [f32; 5] {
        forward(self, hidden, input)
    }

    /// The prey's move for this step: a sample from the softmax of its logits.
    pub fn act(&self, memory: &mut PreyMemory, input: &[f32; PREY_INPUT]) -> u8 {
        let logits = self.step(&mut memory.hidden, input);
        sample_categorical(&logits, &mut memory.rng)
    }
}

multiversion! {
    /// The network's step, compiled for the best vector unit this CPU has (the same
    /// arithmetic on every path: no fused multiply-adds are introduced).
    fn forward(net: &PreyNet, hidden: &mut [f32; PREY_HIDDEN], input: &[f32; PREY_INPUT]) -> [f32; PREY_ACTIONS] {
        const H: usize = PREY_HIDDEN;
        let mut x = [0.0f32; H];
        dense(input, &net.encoder_kernel, &net.encoder_bias, &mut x);
        relu(&mut x);
        let mut gi = [0.0f32; 3 * H];
        dense(&x, &net.input_kernel, &net.input_bias, &mut gi);
        let mut gh = [0.0f32; 3 * H];
        let mut no_bias = [0.0f32; 3 * H];
        no_bias[2 * H..].copy_from_slice(&net.hidden_bias_n);
        dense(hidden, &net.hidden_kernel, &no_bias, &mut gh);
        for j in 0..H {
            let r = sigmoid(gi[j] + gh[j]);
            let z = sigmoid(gi[H + j] + gh[H + j]);
            let n = tanh(gi[2 * H + j] + r * gh[2 * H + j]);
            hidden[j] = (1.0 - z) * n + z * hidden[j];
        }
        let mut y = [0.0f32; H];
        dense(hidden, &net.head_kernel, &net.head_bias, &mut y);
        relu(&mut y);
        let mut logits = [0.0f32; PREY_ACTIONS];
        dense(&y, &net.logits_kernel, &net.logits_bias, &mut logits);
        logits
    }
}

/// Index i with probability softmax(logits)_i: inverse CDF of one uniform draw, in f64.
/// (BC's sampler in policy/bc.rs is the f32 twin; the env cannot call up into policy,
/// and moving either to the other's arithmetic would change committed results.)
pub fn sample_categorical(logits: &[f32; PREY_ACTIONS], rng: &mut Rng) -> u8 {
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    // Runs once per env step: a stack array, no allocation.
    let weights = logits.map(|l| ((l - max) as f64).exp());
    let total: f64 = weights.iter().sum();
    let mut u = rng.unit_f64() * total;
    for (i, w) in weights.iter().enumerate() {
        if u < *w {
            return i as u8;
        }
        u -= w;
    }
    (logits.len() - 1) as u8
}

static INSTALLED: Mutex<Option<Arc<PreyNet>>> = Mutex::new(None);

/// Makes `net` the prey of every `tag-paper` env built from now on (an env built
/// before keeps the prey it was built with); returns it.
pub fn install(net: PreyNet) -> Arc<PreyNet> {
    let net = Arc::new(net);
    *INSTALLED.lock().unwrap_or_else(|e| e.into_inner()) = Some(net.clone());
    net
}

/// The installed prey, if any.
pub fn installed() -> Option<Arc<PreyNet>> {
    INSTALLED.lock().unwrap_or_else(|e| e.into_inner()).clone()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sampler_draws_each_action_with_its_softmax_probability() {
        let logits = [0.3f32, -1.2, 2.0, 0.0, -0.4];
        let max = 2.0f64;
        let w: Vec<f64> = logits.iter().map(|&l| (l as f64 - max).exp()).collect();
        let total: f64 = w.iter().sum();
        let mut rng = Rng::new(7);
        let n = 200_000;
        let mut counts = [0usize; 5];
        for _ in 0..n {
            counts[sample_categorical(&logits, &mut rng) as usize] += 1;
        }
        for i in 0..5 {
            let p = w[i] / total;
            let sd = (p * (1.0 - p) / n as f64).sqrt();
            let freq = counts[i] as f64 / n as f64;
            assert!(
                (freq - p).abs() < 4.0 * sd,
                "action {i}: frequency {freq:.4}, softmax {p:.4}"
            );
        }
    }

    #[test]
    fn a_step_resets_nothing_and_depends_only_on_hidden_and_input() {
        let net = PreyNet::random(&mut Rng::new(1), 0.2);
        net.check_shapes().unwrap();
        let input = [0.1f32; PREY_INPUT];
        let (mut h1, mut h2) = ([0.0; PREY_HIDDEN], [0.0; PREY_HIDDEN]);
        let a = net.step(&mut h1, &input);
        let b = net.step(&mut h2, &input);
        assert_eq!(a, b);
        assert_eq!(h1, h2);
        let c = net.step(&mut h1, &input);
        assert_ne!(a, c, "the hidden state carries over between steps");
    }
}
