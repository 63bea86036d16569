//! A greedy policy over a parameter-shared Q network (VDN's agent network): each
//! agent's observation plus a one-hot agent id in, one Q value per action out; a
//! fine-tuned checkpoint also limits its argmax to its BC reference's support.

use std::path::Path;

use ndarray::Array2;

use super::bc::{check_support_actions, support_bits, BcPolicy};
use super::Policy;
use crate::env::EnvSpec;
use crate::nn::{self, argmax_rows_within, Mlp, MlpWorkspace};
use crate::rng::Rng;

/// The `kind` a Q-network checkpoint's card carries.
pub const CARD_KIND: &str = "vdn-q";

/// The first maximum of `row` among the set bits of `allowed` (all if none is set).
pub fn masked_argmax(row: ndarray::ArrayView1<f32>, allowed: u64) -> usize {
    let allowed = if allowed == 0 { u64::MAX } else { allowed };
    let mut best = (0, f32::NEG_INFINITY);
    for (j, &v) in row.iter().enumerate() {
        if (allowed >> j) & 1 == 1 && v > best.1 {
            best = (j, v);
        }
    }
    best.0
}

/// A behaviour-cloned policy that limits the argmax to the actions it finds plausible
/// ([`super::bc::support_bits`]): how `vdn finetune` checkpoints act, as they were
/// trained (discrete BCQ). Stored in the checkpoint's `support/` directory.
pub struct Support {
    pub policy: BcPolicy,
    pub threshold: f32,
}

/// Where a checkpoint keeps its [`Support`] policy.
pub const SUPPORT_DIR: &str = "support";

impl Support {
    /// Refuses a policy with more actions than a support mask holds
    /// ([`super::bc::MAX_SUPPORT_ACTIONS`]).
    pub fn new(policy: BcPolicy, threshold: f32) -> Result<Self, String> {
        check_support_actions(policy.net.outputs())?;
        Ok(Support { policy, threshold })
    }
}

pub struct QPolicy {
    pub net: Mlp,
    agents: usize,
    obs_dim: usize,
    name: String,
    input: Array2<f32>,
    workspace: MlpWorkspace,
    greedy: Vec<usize>,
    /// Restricts the argmax when set (fine-tuned checkpoints).
    pub support: Option<Support>,
    /// Each agent's action count (the argmax never reaches past it).
    pub actions: Vec<usize>,
}

impl QPolicy {
    pub fn new(net: Mlp, agents: usize, obs_dim: usize, name: impl Into<String>) -> Self {
        let net_outputs = net.outputs();
        assert_eq!(
            net.inputs(),
            obs_dim + agents,
            "Q net input = obs + one-hot agent id"
        );
        QPolicy {
            net,
            agents,
            obs_dim,
            name: name.into(),
            input: Array2::zeros((0, obs_dim + agents)),
            workspace: MlpWorkspace::default(),
            greedy: Vec::new(),
            support: None,
            actions: vec![net_outputs; agents],
        }
    }

    /// Load a checkpoint directory written by `mpeds vdn train`, checking it is a Q
    /// network for `kind`.
    pub fn load(dir: &Path, spec: &EnvSpec) -> Result<QPolicy, String> {
        let card_path = dir.join(nn::CARD_FILE);
        let (card, sizes) = super::read_checkpoint_card(dir, spec, CARD_KIND, "Q-network")?;
        let (agents, obs_dim) = (spec.num_agents(), spec.max_obs_dim());
        if sizes.first() != Some(&(obs_dim + agents)) || sizes.last() != Some(&spec.num_actions()) {
            return Err(format!(
                "{}: network sizes {sizes:?} do not fit {}",
                card_path.display(),
                spec.name
            ));
        }
        let mut net = Mlp::new(&sizes, &mut Rng::new(0));
        nn::load(dir, &mut net).map_err(|e| e.to_string())?;
        let mut policy = QPolicy::new(net, agents, obs_dim, dir.display().to_string());
        policy.actions = spec.actions.clone();
        if let Some(support) = card.get("support").filter(|v| !v.is_null()) {
            let threshold = support["threshold"].as_f64().ok_or_else(|| {
                format!(
                    "{}: support.threshold must be a number",
                    card_path.display()
                )
            })? as f32;
            let bc = BcPolicy::load(&dir.join(SUPPORT_DIR), spec, false)?;
            policy.support = Some(Support::new(bc, threshold)?);
        }
        Ok(policy)
    }

    /// Q values for `[B, agents, obs_dim]` observations: `[B·agents, actions]`.
    pub fn q_values(&mut self, obs: &[f32]) -> ndarray::ArrayView2<'_, f32> {
        let (n, d) = (self.agents, self.obs_dim);
        let rows = obs.len() / d;
        if self.input.nrows() != rows {
            self.input = Array2::zeros((rows, d + n));
        }
        let input = self.input.as_slice_mut().expect("contiguous");
        super::with_agent_ids(obs, d, n, input);
        self.net.infer(self.input.view(), &mut self.workspace)
    }
}

impl Policy for QPolicy {
    fn name(&self) -> String {
        self.name.clone()
    }
    fn act(&mut self, obs: &[f32], starts: &[bool], _rngs: &mut [Rng], out: &mut [u8]) {
        self.greedy.resize(out.len(), 0);
        let mut greedy = std::mem::take(&mut self.greedy);
        if let Some(mut support) = self.support.take() {
            let ln_tau = support.threshold.ln();
            let logits = support.policy.step_logits(obs, starts);
            let counts = std::mem::take(&mut self.actions);
            let q = self.q_values(obs);
            for (r, ((g, q_row), logit_row)) in greedy
                .iter_mut()
                .zip(q.rows())
                .zip(logits.rows())
                .enumerate()
            {
                let within = ndarray::s![..counts[r % counts.len()]];
                *g = masked_argmax(
                    q_row.slice(within),
                    support_bits(logit_row.slice(within), ln_tau),
                );
            }
            self.actions = counts;
            self.support = Some(support);
        } else {
            let counts = std::mem::take(&mut self.actions);
            argmax_rows_within(self.q_values(obs), &counts, &mut greedy);
            self.actions = counts;
        }
        for (o, &g) in out.iter_mut().zip(&greedy) {
            *o = g as u8;
        }
        self.greedy = greedy;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::arr1;

    #[test]
    fn the_support_keeps_actions_near_the_most_likely() {
        // π ∝ exp(logits) = [1, 0.5, 0.25, 1]·e^2: τ = 0.6 keeps 0 and 3, τ = 0.4 also 1.
        let logits = arr1(&[2.0f32, 2.0 - 2f32.ln(), 2.0 - 4f32.ln(), 2.0]);
        assert_eq!(support_bits(logits.view(), 0.6f32.ln()), 0b1001);
        assert_eq!(support_bits(logits.view(), 0.4f32.ln()), 0b1011);
        assert_eq!(support_bits(logits.view(), 0f32.ln()), 0b1111);
        let q = arr1(&[0.0f32, 5.0, 9.0, 1.0]);
        assert_eq!(masked_argmax(q.view(), 0b1001), 3);
        assert_eq!(masked_argmax(q.view(), 0b1011), 1);
        assert_eq!(
            masked_argmax(q.view(), 0),
            2,
            "an empty mask allows everything"
        );
    }
}
