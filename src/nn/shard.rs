//! Data parallelism over batch shards with results independent of the thread count.
//!
//! A batch is cut into a *fixed* number of row ranges (chosen by the trainer, not by the
//! pool size); each shard runs forward/backward single-threaded on its own tape and
//! gradient buffer, and the gradients are summed in shard order. Rayon only decides which
//! core runs which shard, so 1, 2 or 16 threads give bit-identical results.

use std::ops::Range;

use rayon::prelude::*;

use super::Params;

/// `shards` contiguous ranges covering `0..rows`; the first `rows % shards` are one longer.
pub fn shard_ranges(rows: usize, shards: usize) -> Vec<Range<usize>> {
    assert!(shards > 0, "at least one shard");
    let (base, extra) = (rows / shards, rows % shards);
    let mut start = 0;
    (0..shards)
        .map(|i| {
            let len = base + usize::from(i < extra);
            let range = start..start + len;
            start += len;
            range
        })
        .collect()
}

/// Per-shard state (tapes, gradient buffers, scratch) kept across steps.
pub struct Shards<S> {
    states: Vec<S>,
}

impl<S: Send> Shards<S> {
    /// `count` shards, each state built by `make(shard_index)`.
    pub fn new(count: usize, make: impl FnMut(usize) -> S) -> Self {
        assert!(count > 0, "at least one shard");
        Shards {
            states: (0..count).map(make).collect(),
        }
    }

    pub fn len(&self) -> usize {
        self.states.len()
    }

    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// Runs `work(shard_index, state)` for every shard on the current rayon pool and
    /// returns the results in shard order.
    pub fn run<R: Send>(&mut self, work: impl Fn(usize, &mut S) -> R + Sync) -> Vec<R> {
        self.states
            .par_iter_mut()
            .enumerate()
            .map(|(i, state)| work(i, state))
            .collect()
    }

    pub fn states(&self) -> &[S] {
        &self.states
    }

    pub fn states_mut(&mut self) -> &mut [S] {
        &mut self.states
    }

    /// `total = Σ_shards grads_of(shard)`, summed in shard order (deterministic).
    pub fn sum_into<M: Params>(&self, total: &mut M, grads_of: impl Fn(&S) -> &M) {
        let mut shards = self.states.iter();
        total.copy_from(grads_of(shards.next().expect("at least one shard")));
        for state in shards {
            total.add_assign(grads_of(state));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::assert_params_close;
    use crate::nn::{softmax_cross_entropy, Mlp, MlpTape};
    use crate::rng::Rng;
    use ndarray::{s, Array2};

    #[test]
    fn shard_gradients_sum_to_the_batch_gradient_on_any_thread_count() {
        // 37 rows through an MLP with a mean cross-entropy, as 1 shard and as 3; each
        // shard divides by the whole batch's row count (`mean_over`), so the sums agree
        // up to rounding, and the same shards on 1 or 2 threads agree bit for bit.
        let mut rng = Rng::new(81);
        let mlp = Mlp::new(&[6, 8, 4], &mut rng);
        let x = Array2::from_shape_simple_fn((37, 6), || rng.uniform_f32(-1.0, 1.0));
        let targets: Vec<usize> = (0..37).map(|i| i % 4).collect();
        struct State {
            tape: MlpTape,
            d_logits: Array2<f32>,
            grads: Mlp,
        }
        let run = |shards: usize, threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let ranges = shard_ranges(x.nrows(), shards);
                let mut states = Shards::new(shards, |_| State {
                    tape: MlpTape::default(),
                    d_logits: Array2::zeros((0, 0)),
                    grads: mlp.zeros_like(),
                });
                let losses = states.run(|i, state| {
                    let rows = ranges[i].clone();
                    state.d_logits = Array2::zeros((rows.len(), mlp.outputs()));
                    mlp.forward_train(x.slice(s![rows.clone(), ..]), &mut state.tape);
                    let loss = softmax_cross_entropy(
                        state.tape.output(),
                        &targets[rows],
                        state.d_logits.view_mut(),
                        x.nrows(),
                    );
                    state.grads.set_zero();
                    mlp.backward(&mut state.tape, state.d_logits.view(), &mut state.grads);
                    loss
                });
                let mut total = mlp.zeros_like();
                states.sum_into(&mut total, |state| &state.grads);
                (losses.iter().sum::<f32>(), total)
            })
        };
        let (loss_whole, whole) = run(1, 1);
        let (loss_sharded, sharded) = run(3, 1);
        assert_eq!(run(3, 2), (loss_sharded, sharded.clone()));
        assert!((loss_whole - loss_sharded).abs() < 1e-6 * loss_whole.abs());
        assert_params_close(&whole, &sharded, 1e-5);
    }

    #[test]
    fn ranges_cover_rows_in_order() {
        assert_eq!(shard_ranges(10, 3), vec![0..4, 4..7, 7..10]);
        assert_eq!(shard_ranges(2, 4), vec![0..1, 1..2, 2..2, 2..2]);
        assert_eq!(shard_ranges(768, 2), vec![0..384, 384..768]);
    }
}
