//! What every trainer shares, written once: errors and config checks, shuffling and
//! the split by episode, early stopping, the model card, and the learning-curve CSV.
//!
//! The trainers differ in their networks and objectives; the bookkeeping around them
//! is the same, so a change to it (how a split guards tiny datasets, what
//! `patience = 0` means, how a card serialises) lands in every trainer at once.

use std::fmt::Display;
use std::path::Path;

use serde::Serialize;

use crate::data::{atomic_write, DataError};
use crate::env::{EnvSpec, SpecFile};
use crate::nn::{self, NnError, Params};
use crate::rng::Rng;

// ================================================================================
// Errors and config checks
// ================================================================================

/// What can go wrong in a training run; each message names its file or its flag.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error(transparent)]
    Data(#[from] DataError),
    #[error(transparent)]
    Nn(#[from] NnError),
    /// An invalid setting, phrased as the flag a user would fix.
    #[error("{0}")]
    Config(String),
    /// An output other than a table or a checkpoint (a plot) could not be written; the
    /// message names the file.
    #[error("{0}")]
    Output(String),
}

pub type Result<T, E = TrainError> = std::result::Result<T, E>;

/// `Err(message)` unless `ok`: the building block of every `Config::validate`.
pub fn require(ok: bool, message: &str) -> Result<(), String> {
    if ok {
        Ok(())
    } else {
        Err(message.to_string())
    }
}

/// A positive, finite number (learning rates).
pub fn positive(x: f32) -> bool {
    x.is_finite() && x > 0.0
}

/// A finite number ≥ 0 (penalty weights).
pub fn non_negative(x: f32) -> bool {
    x.is_finite() && x >= 0.0
}

// ================================================================================
// Shuffling and the split by episode
// ================================================================================

/// Fisher–Yates with [`Rng::below`]: the one shuffle every trainer draws from.
pub fn shuffle<T>(items: &mut [T], rng: &mut Rng) {
    for i in (1..items.len()).rev() {
        let j = rng.below(i as u32 + 1) as usize;
        items.swap(i, j);
    }
}

/// Episodes held out for validation: `round(episodes · fraction)`, at least one when
/// the fraction is positive, and always leaving one to train on (none held out when
/// there are fewer than two episodes).
pub fn val_count(episodes: usize, fraction: f64) -> usize {
    if fraction <= 0.0 || episodes < 2 {
        return 0;
    }
    ((episodes as f64 * fraction).round() as usize).clamp(1, episodes - 1)
}

/// Episodes, split into training and held-out sets (both ascending). Whole episodes
/// are held out, never single steps, so no held-out step was seen in training.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EpisodeSplit {
    pub train: Vec<u32>,
    pub val: Vec<u32>,
    held_out: Vec<bool>,
}

impl EpisodeSplit {
    /// Holds out the first [`val_count`] episodes of a shuffle drawn from `rng`.
    pub fn new(episodes: usize, val_fraction: f64, rng: &mut Rng) -> EpisodeSplit {
        let mut order: Vec<u32> = (0..episodes as u32).collect();
        shuffle(&mut order, rng);
        let mut held_out = vec![false; episodes];
        for &e in &order[..val_count(episodes, val_fraction)] {
            held_out[e as usize] = true;
        }
        let (val, train) = (0..episodes as u32).partition(|&e| held_out[e as usize]);
        EpisodeSplit {
            train,
            val,
            held_out,
        }
    }

    pub fn is_held_out(&self, episode: u32) -> bool {
        self.held_out[episode as usize]
    }
}

// ================================================================================
// Early stopping
// ================================================================================

/// What an epoch's held-out loss means for the run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// A new best: keep this network.
    Improved,
    /// Not better; keep training.
    Worse,
    /// `patience` epochs in a row without a new best: stop.
    Stop,
}

/// Keeps the best held-out loss and counts the epochs since. `patience = 0` never
/// stops early. Without a held-out set every epoch counts as a new best, so the last
/// network is kept.
#[derive(Clone, Debug)]
pub struct EarlyStopping {
    patience: usize,
    best: f64,
    best_epoch: usize,
    since_best: usize,
}

impl EarlyStopping {
    /// `baseline` is the loss an epoch must beat first (the untrained network's, or
    /// +∞ to take epoch 1 whatever it scores).
    pub fn new(patience: usize, baseline: f64) -> EarlyStopping {
        EarlyStopping {
            patience,
            best: baseline,
            best_epoch: 0,
            since_best: 0,
        }
    }

    pub fn observe(&mut self, epoch: usize, loss: f64, held_out: bool) -> Verdict {
        if !held_out || loss < self.best {
            self.best = loss;
            self.best_epoch = epoch;
            self.since_best = 0;
            return Verdict::Improved;
        }
        self.since_best += 1;
        if self.patience > 0 && self.since_best >= self.patience {
            Verdict::Stop
        } else {
            Verdict::Worse
        }
    }

    /// The epoch of the best loss (0: none beat the baseline).
    pub fn best_epoch(&self) -> usize {
        self.best_epoch
    }
}

// ================================================================================
// The model card
// ================================================================================

/// A trained model's `card.json`: the header its loader reads back, then the run's
/// config and metrics, then the trainer's own sections (data, lineage, history). Keys
/// are written sorted, so the card's text does not depend on field order.
#[derive(Serialize)]
pub struct Card<'a, H, C, M, X> {
    #[serde(flatten)]
    pub header: H,
    pub config: &'a C,
    pub metrics: &'a M,
    #[serde(flatten)]
    pub sections: X,
}

impl<H: Serialize, C: Serialize, M: Serialize, X: Serialize> Card<'_, H, C, M, X> {
    /// The card as JSON. Through text, so f32 settings keep their short form (1e-5,
    /// not 9.99999974e-6).
    pub fn to_json(&self) -> serde_json::Value {
        let text = serde_json::to_string(self).expect("a card serialises");
        serde_json::from_str(&text).expect("card text is JSON")
    }

    /// Writes `dir/model.safetensors` and `dir/card.json`.
    pub fn save(&self, dir: &Path, net: &impl Params) -> Result<(), NnError> {
        nn::save(dir, net, &self.to_json())
    }
}

/// The header of a policy checkpoint (`vdn-q`, `bc-gru`): what
/// [`crate::policy::load`] checks before it builds the network.
#[derive(Clone, Debug, Serialize)]
pub struct PolicyHeader {
    pub kind: &'static str,
    pub architecture: &'static str,
    /// Layer widths, input first.
    pub sizes: Vec<usize>,
    pub env: String,
    pub agents: Vec<String>,
    /// A foreign env's whole spec (a built-in's name says it), so the checkpoint can be
    /// loaded to act in that env from Python.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub spec: Option<SpecFile>,
    pub obs_dim: usize,
    /// The verb and what it optimised.
    pub trainer: &'static str,
    pub mpeds_version: &'static str,
}

impl PolicyHeader {
    pub fn new(
        kind: &'static str,
        architecture: &'static str,
        sizes: Vec<usize>,
        spec: &EnvSpec,
        trainer: &'static str,
    ) -> PolicyHeader {
        PolicyHeader {
            kind,
            architecture,
            sizes,
            env: spec.name.clone(),
            obs_dim: spec.max_obs_dim(),
            agents: spec.agents.clone(),
            spec: SpecFile::of(spec),
            trainer,
            mpeds_version: env!("CARGO_PKG_VERSION"),
        }
    }
}

/// A card with no sections beyond header, config and metrics.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct NoSections {}

// ================================================================================
// The learning curve
// ================================================================================

/// `curve.csv`: one row per evaluation of a run, columns as the trainer names them.
#[derive(Clone, Debug)]
pub struct CurveCsv {
    columns: usize,
    text: String,
}

impl CurveCsv {
    pub fn new(columns: &[&str]) -> CurveCsv {
        CurveCsv {
            columns: columns.len(),
            text: format!("{}\n", columns.join(",")),
        }
    }

    /// One row; each cell as its `Display` (use [`Fixed`] for a set number of decimals).
    pub fn row(&mut self, cells: &[&dyn Display]) {
        debug_assert_eq!(cells.len(), self.columns, "one cell per column");
        let cells: Vec<String> = cells.iter().map(|c| c.to_string()).collect();
        self.text.push_str(&cells.join(","));
        self.text.push('\n');
    }

    pub fn write(&self, path: &Path) -> Result<(), DataError> {
        atomic_write(path, self.text.as_bytes())
    }
}

/// A number with a fixed count of decimals, as a CSV cell.
pub struct Fixed(pub f64, pub usize);

impl Display for Fixed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:.*}", self.1, self.0)
    }
}

/// Test helper: `ok` validates, and each case's change makes `validate` fail with a
/// message naming the flag.
#[cfg(test)]
pub(crate) fn assert_refused<C: Clone>(
    ok: &C,
    validate: fn(&C) -> Result<(), String>,
    cases: &[(fn(&mut C), &str)],
) {
    assert_eq!(validate(ok), Ok(()));
    for (change, flag) in cases {
        let mut bad = ok.clone();
        change(&mut bad);
        let err = validate(&bad).expect_err(flag);
        assert!(err.contains(flag), "{flag}: {err}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validation_split_sizes() {
        assert_eq!(val_count(400, 0.1), 40);
        assert_eq!(val_count(5, 0.1), 1);
        assert_eq!(val_count(1, 0.5), 0);
        assert_eq!(val_count(0, 0.5), 0);
        assert_eq!(val_count(10, 0.0), 0);
        assert_eq!(val_count(3, 0.99), 2);
    }

    #[test]
    fn a_split_partitions_the_episodes_and_survives_tiny_datasets() {
        for episodes in [0, 1, 2, 7, 100] {
            let split = EpisodeSplit::new(episodes, 0.3, &mut Rng::new(3));
            let mut all: Vec<u32> = split.train.iter().chain(&split.val).copied().collect();
            all.sort_unstable();
            assert_eq!(all, (0..episodes as u32).collect::<Vec<_>>());
            assert_eq!(split.val.len(), val_count(episodes, 0.3));
            assert!(split.train.windows(2).all(|w| w[0] < w[1]));
            assert!(split.val.iter().all(|&e| split.is_held_out(e)));
            assert!(split.train.iter().all(|&e| !split.is_held_out(e)));
        }
        // Same seed, same split.
        let a = EpisodeSplit::new(50, 0.2, &mut Rng::new(9));
        assert_eq!(a, EpisodeSplit::new(50, 0.2, &mut Rng::new(9)));
        assert_ne!(a, EpisodeSplit::new(50, 0.2, &mut Rng::new(10)));
    }

    #[test]
    fn early_stopping_counts_epochs_since_the_best() {
        let mut stop = EarlyStopping::new(2, f64::INFINITY);
        assert_eq!(stop.observe(1, 1.0, true), Verdict::Improved);
        assert_eq!(stop.observe(2, 1.5, true), Verdict::Worse);
        assert_eq!(stop.observe(3, 0.5, true), Verdict::Improved);
        assert_eq!(
            stop.observe(4, 0.5, true),
            Verdict::Worse,
            "equal is not better"
        );
        assert_eq!(stop.observe(5, 0.9, true), Verdict::Stop);
        assert_eq!(stop.best_epoch(), 3);
        // patience 0 never stops; a baseline that nothing beats keeps epoch 0.
        let mut never = EarlyStopping::new(0, 0.1);
        for epoch in 1..100 {
            assert_eq!(never.observe(epoch, 1.0, true), Verdict::Worse);
        }
        assert_eq!(never.best_epoch(), 0);
        // Nothing held out: every epoch is the newest best.
        let mut blind = EarlyStopping::new(1, f64::INFINITY);
        assert_eq!(blind.observe(1, f64::NAN, false), Verdict::Improved);
        assert_eq!(blind.observe(2, f64::NAN, false), Verdict::Improved);
        assert_eq!(blind.best_epoch(), 2);
    }

    #[test]
    fn cards_sort_their_keys_and_keep_short_floats() {
        #[derive(Serialize)]
        struct Header {
            zeta: u8,
            alpha: u8,
        }
        #[derive(Serialize)]
        struct Extra {
            middle: &'static str,
        }
        #[derive(Serialize)]
        struct Settings {
            lr: f32,
        }
        let card = Card {
            header: Header { zeta: 1, alpha: 2 },
            config: &Settings { lr: 1e-5 },
            metrics: &0.5f32,
            sections: Extra { middle: "m" },
        };
        let text = serde_json::to_string(&card.to_json()).unwrap();
        assert_eq!(
            text,
            r#"{"alpha":2,"config":{"lr":0.00001},"metrics":0.5,"middle":"m","zeta":1}"#
        );
    }

    #[test]
    fn curve_rows_follow_the_header() {
        let mut curve = CurveCsv::new(&["epoch", "loss", "seconds"]);
        curve.row(&[&1, &0.25f32, &Fixed(1.0 / 3.0, 2)]);
        curve.row(&[&2, &f64::NAN, &Fixed(2.0, 2)]);
        assert_eq!(curve.text, "epoch,loss,seconds\n1,0.25,0.33\n2,NaN,2.00\n");
    }
}
