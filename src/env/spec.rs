//! The env spec: what a dataset records of its env and every verb reads. The built-in
//! scenarios are named specs with a simulator; a foreign spec (`import --spec`,
//! Python's `mpeds.record`) describes data from an env mpeds does not simulate.

use super::{EnvKind, EPISODE_LEN};

/// What a user (or a dataset) needs to know about an environment: the record every
/// verb reads (a dataset's manifest holds it). The built-in scenarios are named specs
/// with a simulator ([`EnvSpec::kind`]); a foreign spec (`import --spec`, Python's
/// `mpeds.record`) describes data from an env mpeds does not simulate.
#[derive(Clone, Debug, PartialEq)]
pub struct EnvSpec {
    /// mpeds' short name (`spread`, `tag-raw`, …) or a foreign spec's own.
    pub name: String,
    /// The JaxMARL registry id whose semantics a built-in follows; a foreign spec's
    /// origin as its author gives it (may be empty).
    pub jaxmarl_id: String,
    /// The controlled agents, in the env's order (JaxMARL's, PettingZoo's
    /// `possible_agents`).
    pub agents: Vec<String>,
    /// Observation length of each controlled agent.
    pub obs_dims: Vec<usize>,
    /// Discrete actions of each agent: `0..actions[i]` are agent i's.
    pub actions: Vec<usize>,
    /// Steps in every episode.
    pub horizon: usize,
    /// How the per-agent returns become the one episode return the paper reports.
    pub team: TeamReturn,
    /// Where every agent's observation holds positions relative to that agent
    /// (`count` 0: none known, as for a foreign spec that does not say).
    pub relative_positions: RelativePositions,
    pub summary: String,
    /// The built-in simulator; `None` for a foreign spec, which has data but no
    /// simulator (the verbs that simulate refuse it: [`EnvSpec::simulator`]).
    pub kind: Option<EnvKind>,
}

/// `count` 2-D positions relative to the observing agent, in slots `from..from + 2·count`
/// of every controlled agent's observation (landmarks, then the other agents). MPE's
/// rewards are functions of these distances (coverage, collisions, contact), so the
/// reward model can take their lengths as input (`reward train --distances`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct RelativePositions {
    pub from: usize,
    pub count: usize,
}

/// Refuses recorded actions outside `0..num_actions` (damaged or foreign data: the
/// tables' reader checks types, not values), before a one-hot encoding or a logit
/// lookup indexes with them. The trainers and the reward model's scoring call it.
pub fn check_actions(actions: &[u8], num_actions: usize) -> Result<(), String> {
    match actions.iter().find(|&&a| a as usize >= num_actions) {
        Some(&a) => Err(format!("action {a} out of range 0..{num_actions}")),
        None => Ok(()),
    }
}

impl EnvSpec {
    /// A built-in scenario's spec: every agent has `num_actions` actions, the
    /// episodes JaxMARL's [`EPISODE_LEN`] steps.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn builtin(
        kind: EnvKind,
        jaxmarl_id: &str,
        agents: &[&str],
        obs_dims: Vec<usize>,
        num_actions: usize,
        team: TeamReturn,
        relative_positions: RelativePositions,
        summary: &str,
    ) -> EnvSpec {
        EnvSpec {
            name: kind.name().into(),
            jaxmarl_id: jaxmarl_id.into(),
            agents: agents.iter().map(|a| a.to_string()).collect(),
            obs_dims,
            actions: vec![num_actions; agents.len()],
            horizon: EPISODE_LEN,
            team,
            relative_positions,
            summary: summary.into(),
            kind: Some(kind),
        }
    }

    /// A foreign spec: `agents` with their observation widths and action counts,
    /// episodes of `horizon` steps, the team's return the mean over agents, no
    /// relative positions known (set the fields to say otherwise), then
    /// [`EnvSpec::validate`].
    pub fn foreign(
        name: &str,
        agents: Vec<String>,
        obs_dims: Vec<usize>,
        actions: Vec<usize>,
        horizon: usize,
    ) -> EnvSpec {
        EnvSpec {
            name: name.into(),
            jaxmarl_id: String::new(),
            agents,
            obs_dims,
            actions,
            horizon,
            team: TeamReturn::MeanOverAgents,
            relative_positions: RelativePositions { from: 0, count: 0 },
            summary: String::new(),
            kind: None,
        }
    }

    /// The built-in simulator, or the one-line reason there is none.
    pub fn simulator(&self) -> Result<EnvKind, String> {
        self.kind.ok_or_else(|| {
            format!(
                "'{}' is a foreign spec: mpeds has data for it but no simulator; \
                 run its env from Python (mpeds.record, mpeds.evaluate)",
                self.name
            )
        })
    }

    pub fn num_agents(&self) -> usize {
        self.agents.len()
    }
    /// The most actions of any agent: the width of padded action tensors.
    pub fn num_actions(&self) -> usize {
        self.actions.iter().copied().max().unwrap_or(0)
    }
    /// True when some agent has fewer actions than [`EnvSpec::num_actions`]: the
    /// trainers then mask the padded actions out of their losses and argmaxes.
    pub fn heterogeneous_actions(&self) -> bool {
        self.actions.iter().any(|&a| a != self.num_actions())
    }
    /// Refuses recorded `[.., agents]` actions outside each agent's own range.
    pub fn check_actions(&self, actions: &[u8]) -> Result<(), String> {
        let n = self.num_agents().max(1);
        for (row, step) in actions.chunks_exact(n).enumerate() {
            for (i, (&a, &count)) in step.iter().zip(&self.actions).enumerate() {
                if a as usize >= count {
                    return Err(format!(
                        "action {a} of agent {} out of range 0..{count} (row {row})",
                        self.agents[i]
                    ));
                }
            }
        }
        Ok(())
    }
    /// Checks a spec from outside mpeds is self-consistent, as every reader assumes.
    pub fn validate(&self) -> Result<(), String> {
        let n = self.agents.len();
        if n == 0 || n > 255 {
            return Err(format!("{n} agents: a spec has 1 to 255"));
        }
        if self.obs_dims.len() != n || self.actions.len() != n {
            return Err(format!(
                "{n} agents but {} obs_dims and {} actions counts",
                self.obs_dims.len(),
                self.actions.len()
            ));
        }
        if let Some(i) = (0..n).find(|&i| self.obs_dims[i] == 0) {
            return Err(format!("agent {} has an empty observation", self.agents[i]));
        }
        if let Some(i) = (0..n).find(|&i| !(1..=256).contains(&self.actions[i])) {
            return Err(format!(
                "agent {} has {} actions: 1 to 256 are supported",
                self.agents[i], self.actions[i]
            ));
        }
        if !(1..=u16::MAX as usize).contains(&self.horizon) {
            return Err(format!("horizon {} out of range 1..65535", self.horizon));
        }
        let mut seen = std::collections::HashSet::new();
        if let Some(a) = self.agents.iter().find(|a| !seen.insert(a.as_str())) {
            return Err(format!("agent name '{a}' appears twice"));
        }
        if let TeamReturn::MeanOverFirst(k) = self.team {
            if k == 0 || k > n {
                return Err(format!("team rule mean_over_first {k} with {n} agents"));
            }
        }
        let rp = self.relative_positions;
        if rp.count > 0 && self.obs_dims.iter().any(|&d| rp.from + 2 * rp.count > d) {
            return Err("relative_positions run past an agent's observation".into());
        }
        Ok(())
    }
    /// Floats in one env's observation: all controlled agents, concatenated.
    pub fn obs_len(&self) -> usize {
        self.obs_dims.iter().sum()
    }
    /// The widest agent observation (a rectangular [agents, obs] layout pads to it).
    pub fn max_obs_dim(&self) -> usize {
        self.obs_dims.iter().copied().max().unwrap_or(0)
    }
    /// The episode return (docs/mpe.md §7.1): per-agent returns → one number.
    pub fn team_return(&self, per_agent: &[f32]) -> f32 {
        let n = match self.team {
            TeamReturn::MeanOverAgents => per_agent.len(),
            TeamReturn::SumOverAgents => return per_agent.iter().sum(),
            TeamReturn::MeanOverFirst(n) => n,
        };
        per_agent[..n].iter().sum::<f32>() / n as f32
    }
}

/// Written in a foreign spec as `"mean_over_agents"`, `"sum_over_agents"` or
/// `{"mean_over_first": 3}`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TeamReturn {
    /// spread, reference: the mean over all agents.
    MeanOverAgents,
    /// The sum over all agents (a foreign env whose return is the team's total).
    SumOverAgents,
    /// tag: the adversaries' (identical) return, the first n agents.
    MeanOverFirst(usize),
}

/// A foreign spec as a user writes it (`mpeds import --spec SPEC.json`): the agents
/// in the env's order, each one's observation width and action count, the horizon,
/// and optionally the team-return rule, the relative positions and a description.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpecFile {
    pub name: String,
    pub agents: Vec<String>,
    pub obs_dims: Vec<usize>,
    pub actions: Vec<usize>,
    pub horizon: usize,
    #[serde(default = "mean_over_agents")]
    pub team: TeamReturn,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub relative_positions: Option<RelativePositions>,
    /// Where the env comes from (an MPE2 or JaxMARL id, a repository).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub origin: String,
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub summary: String,
}

fn mean_over_agents() -> TeamReturn {
    TeamReturn::MeanOverAgents
}

impl SpecFile {
    /// The file a foreign spec would be read from; `None` for a built-in env (its
    /// name says everything).
    pub fn of(spec: &EnvSpec) -> Option<SpecFile> {
        spec.kind.is_none().then(|| SpecFile {
            name: spec.name.clone(),
            agents: spec.agents.clone(),
            obs_dims: spec.obs_dims.clone(),
            actions: spec.actions.clone(),
            horizon: spec.horizon,
            team: spec.team,
            relative_positions: (spec.relative_positions.count > 0)
                .then_some(spec.relative_positions),
            origin: spec.jaxmarl_id.clone(),
            summary: spec.summary.clone(),
        })
    }

    /// The foreign spec this file describes, checked ([`EnvSpec::validate`]); a name of
    /// mpeds' own envs is refused (their specs are mpeds', not a file's).
    pub fn spec(&self) -> Result<EnvSpec, String> {
        if let Ok(kind) = self.name.parse::<EnvKind>() {
            return Err(format!(
                "'{}' names mpeds' built-in env {kind}: give a foreign spec a name of its own, or import with --env {kind}",
                self.name
            ));
        }
        if self.name.is_empty() || self.name.chars().any(|c| c.is_control()) {
            return Err("a spec needs a name (printable, not empty)".into());
        }
        let spec = EnvSpec {
            name: self.name.clone(),
            jaxmarl_id: self.origin.clone(),
            agents: self.agents.clone(),
            obs_dims: self.obs_dims.clone(),
            actions: self.actions.clone(),
            horizon: self.horizon,
            team: self.team,
            relative_positions: self
                .relative_positions
                .unwrap_or(RelativePositions { from: 0, count: 0 }),
            summary: self.summary.clone(),
            kind: None,
        };
        spec.validate()?;
        Ok(spec)
    }

    /// Reads and checks a spec file; errors name the file.
    pub fn read(path: &std::path::Path) -> Result<EnvSpec, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let file: SpecFile = serde_json::from_str(&text)
            .map_err(|e| format!("{}: not an env spec: {e}", path.display()))?;
        file.spec().map_err(|e| format!("{}: {e}", path.display()))
    }
}
