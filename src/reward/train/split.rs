//! The split: held-out episodes, the pairs that touch them, and each ensemble
//! member's seed.

use super::*;

/// Episodes and pairs, train and held out. Pairs touching a held-out episode are held out.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Split {
    pub train: Vec<u32>,
    pub val: Vec<u32>,
    pub train_pairs: Vec<u32>,
    pub val_pairs: Vec<u32>,
}

impl Split {
    pub fn new(episodes: usize, pairs: &Pairs, val_fraction: f64, seed: u64) -> Split {
        let split = EpisodeSplit::new(episodes, val_fraction, &mut Rng::stream(seed, 1));
        let (val_pairs, train_pairs): (Vec<u32>, Vec<u32>) =
            (0..pairs.len() as u32).partition(|&p| {
                split.is_held_out(pairs.a[p as usize]) || split.is_held_out(pairs.b[p as usize])
            });
        Split {
            train: split.train,
            val: split.val,
            train_pairs,
            val_pairs,
        }
    }

    /// Ensemble member `k`'s split: the same episodes and held-out pairs, and a bootstrap
    /// resample of the training pairs (as many draws, with replacement, from the stream
    /// of (`seed`, k); sorted, so a pair drawn twice counts twice).
    pub fn bootstrap(&self, seed: u64, k: usize) -> Split {
        let mut rng = Rng::stream(seed, BOOTSTRAP_STREAM + k as u64);
        let n = self.train_pairs.len();
        let mut train_pairs: Vec<u32> = (0..n)
            .map(|_| self.train_pairs[rng.below(n as u32) as usize])
            .collect();
        train_pairs.sort_unstable();
        Split {
            train_pairs,
            ..self.clone()
        }
    }
}

/// Streams of the run seed for ensemble members (far from the trainer's 0, 1, 2).
pub(super) const BOOTSTRAP_STREAM: u64 = 1 << 32;
pub(super) const MEMBER_STREAM: u64 = 2 << 32;

/// The seed of ensemble member `k`'s initialisation and minibatch order (K > 1; a
/// single model uses the run seed itself).
pub fn member_seed(seed: u64, k: usize) -> u64 {
    Rng::stream(seed, MEMBER_STREAM + k as u64).next_u64()
}
