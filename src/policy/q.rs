//! A greedy policy over a parameter-shared Q network (VDN's agent network): each
//! agent's observation plus a one-hot agent id in, one Q value per action out.

use std::path::Path;

use ndarray::Array2;

use super::Policy;
use crate::env::EnvKind;
use crate::nn::{self, argmax_rows, Mlp, MlpWorkspace};
use crate::rng::Rng;

/// The `kind` a Q-network checkpoint's card carries.
pub const CARD_KIND: &str = "vdn-q";

pub struct QPolicy {
    pub net: Mlp,
    agents: usize,
    obs_dim: usize,
    name: String,
    input: Array2<f32>,
    workspace: MlpWorkspace,
    greedy: Vec<usize>,
}

impl QPolicy {
    pub fn new(net: Mlp, agents: usize, obs_dim: usize, name: impl Into<String>) -> Self {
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
        }
    }

    /// Load a checkpoint directory written by `mpeds vdn train`, checking it is a Q
    /// network for `kind`.
    pub fn load(dir: &Path, kind: EnvKind) -> Result<QPolicy, String> {
        let card_path = dir.join(nn::CARD_FILE);
        let (_, sizes) = super::read_checkpoint_card(dir, kind, CARD_KIND, "Q-network")?;
        let spec = kind.scenario().spec().clone();
        let (agents, obs_dim) = (spec.num_agents(), spec.max_obs_dim());
        if sizes.first() != Some(&(obs_dim + agents)) || sizes.last() != Some(&spec.num_actions) {
            return Err(format!(
                "{}: network sizes {sizes:?} do not fit {}",
                card_path.display(),
                kind.name()
            ));
        }
        let mut net = Mlp::new(&sizes, &mut Rng::new(0));
        nn::load(dir, &mut net).map_err(|e| e.to_string())?;
        Ok(QPolicy::new(
            net,
            agents,
            obs_dim,
            dir.display().to_string(),
        ))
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
    fn act(&mut self, obs: &[f32], _starts: &[bool], _rngs: &mut [Rng], out: &mut [u8]) {
        self.greedy.resize(out.len(), 0);
        let mut greedy = std::mem::take(&mut self.greedy);
        argmax_rows(self.q_values(obs), &mut greedy);
        for (o, &g) in out.iter_mut().zip(&greedy) {
            *o = g as u8;
        }
        self.greedy = greedy;
    }
}
