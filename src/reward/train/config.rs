//! The trainer's settings: [`Config`], its per-env defaults and its checks.

use super::*;
use crate::env::EnvSpec;

/// Every hyper-parameter of a reward-model run; saved into the model card. Defaults
/// ([`Config::for_env`]) are the reference code's (`train/reward_model.py`,
/// `scripts/train_all_*.sh`) unless a field says otherwise.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Config {
    /// `mlp` (paper and reference code for spread and reference) or `gru` (tag).
    pub model: ModelKind,
    /// `joint`: one r̂ of all agents' observations and actions (the default: it ranks
    /// held-out episodes a little better, at a third of the compute); `per-agent`:
    /// r̂(o_i, a_i) for each agent, summed over agents (the reference code's choice).
    pub input: InputKind,
    /// Hidden width: 128 for spread, 64 for reference and tag (`ff_layer_dim`).
    pub hidden: usize,
    /// α, the weight of the temporal smoothness term (paper and scripts: 1).
    pub alpha: f32,
    /// Divide α by Var(r̂) as the paper's eq. 1 does; false (the default everywhere) is
    /// the reference code's plain α. On reference and tag α/Var(r̂) with α = 1
    /// over-smooths until held-out pairs are at chance; on spread's quick Diversified
    /// mix, trained to convergence, plain α ranked held-out episodes better (Spearman
    /// 0.875 against 0.868).
    pub var_scale: bool,
    /// Peak AdamW learning rate (1e-3).
    pub lr: f32,
    /// The cosine schedule restarts every this many updates (200).
    pub lr_period: u64,
    /// AdamW's decoupled weight decay (1e-4).
    pub weight_decay: f32,
    /// Adam's epsilon (1e-5).
    pub adam_eps: f32,
    /// Global gradient-norm clip (0.5).
    pub max_grad_norm: f32,
    /// Episodes per minibatch (256), each with every training pair that touches it.
    pub batch_episodes: usize,
    /// The budget: at most this many updates (10⁴). Training is budgeted by updates and
    /// stopped by the held-out loss, not by a count of passes: a 3,840-episode mix has
    /// 14 minibatches per pass and a 38,400-episode one 135, and a fixed 60 passes left
    /// the small one stopping while still improving.
    pub updates: u64,
    /// Updates between held-out evaluations (200: one cycle of the learning-rate
    /// schedule, so every evaluation sees the network at the cycle's lowest rate).
    pub eval_every: u64,
    /// Stop after this many evaluations without a lower held-out loss (0: never).
    pub patience: usize,
    /// At most this many passes over the training episodes as well (none by default).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub epochs: Option<usize>,
    /// Share of episodes held out (0.1); every pair touching one of them is held out.
    pub val_fraction: f64,
    /// Seeds the initialisation, the split and the minibatch order.
    pub seed: u64,
    /// Fixed batch shards run in parallel: results depend on this, never on the thread
    /// count.
    pub shards: usize,
    /// Members of an ensemble (`--ensemble`, default 1: the single model, bit for bit).
    /// With K > 1, member k trains on a bootstrap resample of the training pairs with
    /// its own initialisation and minibatch order ([`member_seed`]); the held-out split
    /// is the run seed's for every member. Members train side by side on the rayon pool.
    /// Left out of the card when 1, so a single model's card is what it always was.
    #[serde(
        default = "crate::reward::model::one",
        skip_serializing_if = "crate::reward::model::is_one"
    )]
    pub ensemble: usize,
    /// Train on observations normalised over the training episodes (per feature, zero
    /// mean and unit variance; folded into the first layer afterwards, so the saved
    /// model reads raw observations: [`super::reward_input`]). Left out of the card
    /// when false, as in cards written before it existed.
    #[serde(default, skip_serializing_if = "is_false")]
    pub normalize_input: bool,
    /// Whether the actions are input beside the observations. A reward of the state
    /// alone cannot tell the behaviour policies apart by how they act, only by what
    /// happens. Left out of the card when true (the default of older cards).
    #[serde(
        default = "crate::reward::model::yes",
        skip_serializing_if = "crate::reward::model::is_true"
    )]
    pub actions: bool,
    /// Input the lengths of the env's relative positions (agent to landmark, agent to
    /// agent) after each observation (`--distances`). MPE's rewards are functions of
    /// these distances; from a few thousand labelled episodes the networks do not find
    /// them in the raw coordinates (docs/measurements.md). Left out of the card when
    /// off.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distances: Option<RelativePositions>,
}

pub(super) fn is_false(b: &bool) -> bool {
    !*b
}

impl Config {
    /// The paper's and reference code's settings for `env`, with the distances as
    /// input everywhere and, on tag, a per-agent MLP without the smoothness term: tag's
    /// reward is a sum over adversaries of a contact indicator, one step on and the
    /// next off, which the per-agent decomposition matches and the smoothness term
    /// fights (docs/measurements.md has the sweep).
    pub fn for_env(env: &EnvSpec) -> Config {
        let (model, input, hidden, alpha) = match env.kind {
            Some(EnvKind::Spread) => (ModelKind::Mlp, InputKind::Joint, 128, 1.0),
            // Not tuned: spread's.
            Some(EnvKind::SpreadN(_)) => (ModelKind::Mlp, InputKind::Joint, 128, 1.0),
            // Not tuned: the paper's settings for its cooperative envs (and a foreign
            // spec's).
            None
            | Some(
                EnvKind::Reference
                | EnvKind::Simple
                | EnvKind::Push
                | EnvKind::Adversary
                | EnvKind::Crypto
                | EnvKind::SpeakerListener
                | EnvKind::WorldComm,
            ) => (ModelKind::Mlp, InputKind::Joint, 64, 1.0),
            Some(EnvKind::Tag | EnvKind::TagRaw | EnvKind::TagPaper) => {
                (ModelKind::Mlp, InputKind::PerAgent, 64, 0.0)
            }
        };
        Config {
            model,
            input,
            hidden,
            alpha,
            var_scale: false,
            lr: 1e-3,
            lr_period: 200,
            weight_decay: 1e-4,
            adam_eps: 1e-5,
            max_grad_norm: 0.5,
            batch_episodes: 256,
            updates: 10_000,
            eval_every: 200,
            patience: 4,
            epochs: None,
            val_fraction: 0.1,
            seed: 0,
            shards: 2,
            ensemble: 1,
            normalize_input: false,
            actions: true,
            distances: Some(env.relative_positions),
        }
    }

    /// The first invalid setting, as the flag a user would fix.
    pub fn validate(&self) -> Result<(), String> {
        require(self.hidden > 0, "--hidden must be at least 1")?;
        require(
            non_negative(self.alpha),
            "--alpha must be a finite number ≥ 0",
        )?;
        require(positive(self.lr), "--lr must be a positive number")?;
        require(
            self.batch_episodes > 0,
            "--batch-episodes must be at least 1",
        )?;
        require(self.updates > 0, "--max-updates must be at least 1")?;
        require(self.eval_every > 0, "--eval-every must be at least 1")?;
        require(self.epochs != Some(0), "--epochs must be at least 1")?;
        require(self.ensemble > 0, "--ensemble must be at least 1")?;
        // The distances are lengths of raw positions; normalising the coordinates first
        // would make training and scoring disagree.
        require(
            !(self.normalize_input && self.distances.is_some()),
            "--distances and --normalize-input cannot be combined",
        )?;
        require(
            (0.0..1.0).contains(&self.val_fraction),
            "--val-fraction must be in [0, 1)",
        )?;
        require(
            self.shards > 0 && self.lr_period > 0,
            "shards and lr_period must be at least 1",
        )?;
        require(
            positive(self.adam_eps) && non_negative(self.weight_decay),
            "adam_eps must be positive and weight_decay ≥ 0",
        )?;
        require(
            positive(self.max_grad_norm),
            "max_grad_norm must be positive",
        )
    }

    /// The settings one update uses.
    pub fn update(&self) -> UpdateConfig {
        UpdateConfig {
            lr: self.lr,
            lr_period: self.lr_period,
            weight_decay: self.weight_decay,
            adam_eps: self.adam_eps,
            max_grad_norm: self.max_grad_norm,
            alpha: self.alpha,
            var_scale: self.var_scale,
            shards: self.shards,
        }
    }
}
