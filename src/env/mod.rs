//! The Multi-Agent Particle Environment, ported from JaxMARL 0.2.0.
//!
//! One physics core ([`world`]), one file per scenario, and a batched stepper
//! ([`vec`]). Knows nothing of datasets or training.

pub mod adversary;
pub mod crypto;
pub mod prey;
pub mod push;
pub mod reference;
pub mod replay;
pub mod scene;
pub mod simple;
pub mod spread;
pub mod tag;
pub mod vec;
pub mod world;

use crate::rng::Rng;
pub use vec::{BatchEnv, VecEnv};
pub use world::{State, World, EPISODE_LEN};

/// What a user (or a dataset) needs to know about an environment.
#[derive(Clone, Debug)]
pub struct EnvSpec {
    /// mpeds' short name: `spread`, `reference`, `tag`, `tag-raw`.
    pub name: &'static str,
    /// The JaxMARL registry id whose semantics this follows.
    pub jaxmarl_id: &'static str,
    /// The controlled agents, in JaxMARL order.
    pub agents: Vec<&'static str>,
    /// Observation length of each controlled agent.
    pub obs_dims: Vec<usize>,
    /// Discrete actions per agent (the same for every agent here).
    pub num_actions: usize,
    /// How the per-agent returns become the one episode return the paper reports.
    pub team: TeamReturn,
    /// Where every agent's observation holds positions relative to that agent.
    pub relative_positions: RelativePositions,
    pub summary: &'static str,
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
    pub fn num_agents(&self) -> usize {
        self.agents.len()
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
            TeamReturn::MeanOverFirst(n) => n,
        };
        per_agent[..n].iter().sum::<f32>() / n as f32
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TeamReturn {
    /// spread, reference: the mean over all agents.
    MeanOverAgents,
    /// tag: the adversaries' (identical) return, the first n agents.
    MeanOverFirst(usize),
}

/// A scenario: reset, observations and rewards over the shared [`World`].
pub trait Scenario: Send + Sync {
    fn spec(&self) -> &EnvSpec;
    fn world(&self) -> &World;
    /// A fresh initial state (the spec's distributions, drawn from `rng`).
    fn reset(&self, rng: &mut Rng) -> State {
        self.world().uniform_reset(rng)
    }
    /// One transition with the controlled agents' `actions` (each < `num_actions`);
    /// writes their rewards, computed on the new state.
    fn step(&self, s: &mut State, actions: &[u8], rewards: &mut [f32]);
    /// The controlled agents' observations of `s`, concatenated (`obs_len` floats).
    fn observe(&self, s: &State, obs: &mut [f32]);
    /// What a person sees of the step whose observations are `obs` (as [`Scenario::observe`]
    /// writes them): the entities where the state has them (reference, which observes no
    /// absolute position, in a frame centred on the landmarks), in the env's colours.
    fn scene(&self, obs: &[f32]) -> scene::Scene;
    /// `Some` when a learned policy with memory moves a non-controlled agent (the prey
    /// of `tag-paper`; `Some(None)` while its weights are not imported). The batch
    /// stepper runs it and passes its move after the controlled agents' actions.
    fn learned_prey(&self) -> Option<Option<&prey::PreyNet>> {
        None
    }
    /// That policy's input in state `s`.
    fn prey_input(&self, _s: &State) -> [f32; prey::PREY_INPUT] {
        [0.0; prey::PREY_INPUT]
    }
}

/// The environments mpeds knows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum EnvKind {
    Spread,
    Reference,
    /// Cooperative tag: 3 adversaries against the built-in scripted evader.
    Tag,
    /// JaxMARL's 4-agent simple_tag, prey controlled too.
    TagRaw,
    /// The paper's cooperative tag: 3 adversaries against its learned prey, whose
    /// weights the user imports ([`prey::install`]).
    TagPaper,
    /// JaxMARL's simple: one agent, one landmark.
    Simple,
    /// JaxMARL's simple_push: an agent and an adversary, competitive.
    Push,
    /// JaxMARL's simple_adversary: two agents and an adversary, competitive.
    Adversary,
    /// JaxMARL's simple_crypto: words only, competitive.
    Crypto,
}

impl EnvKind {
    pub const ALL: [EnvKind; 9] = [
        EnvKind::Spread,
        EnvKind::Reference,
        EnvKind::Tag,
        EnvKind::TagRaw,
        EnvKind::TagPaper,
        EnvKind::Simple,
        EnvKind::Push,
        EnvKind::Adversary,
        EnvKind::Crypto,
    ];

    /// Any form of tag (the same world, observations and actions).
    pub fn is_tag(self) -> bool {
        matches!(self, EnvKind::Tag | EnvKind::TagRaw | EnvKind::TagPaper)
    }

    pub fn name(self) -> &'static str {
        match self {
            EnvKind::Spread => "spread",
            EnvKind::Reference => "reference",
            EnvKind::Tag => "tag",
            EnvKind::TagRaw => "tag-raw",
            EnvKind::TagPaper => "tag-paper",
            EnvKind::Simple => "simple",
            EnvKind::Push => "push",
            EnvKind::Adversary => "adversary",
            EnvKind::Crypto => "crypto",
        }
    }

    pub fn scenario(self) -> Box<dyn Scenario> {
        match self {
            EnvKind::Spread => Box::new(spread::Spread::new()),
            EnvKind::Reference => Box::new(reference::Reference::new()),
            EnvKind::Tag => Box::new(tag::Tag::cooperative()),
            EnvKind::TagRaw => Box::new(tag::Tag::raw()),
            EnvKind::TagPaper => Box::new(tag::Tag::paper(prey::installed())),
            EnvKind::Simple => Box::new(simple::Simple::new()),
            EnvKind::Push => Box::new(push::Push::new()),
            EnvKind::Adversary => Box::new(adversary::Adversary::new()),
            EnvKind::Crypto => Box::new(crypto::Crypto::new()),
        }
    }

    /// A batch of `batch` environments of this kind, monomorphised for speed.
    pub fn vec_env(self, batch: usize, seed: u64) -> Box<dyn BatchEnv> {
        self.vec_env_at(batch, seed, 0)
    }

    /// As [`EnvKind::vec_env`], env b starting episode `first_episode + b` of stream `seed`.
    pub fn vec_env_at(self, batch: usize, seed: u64, first_episode: u64) -> Box<dyn BatchEnv> {
        match self {
            EnvKind::Spread => Box::new(VecEnv::starting_at(
                spread::Spread::new(),
                batch,
                seed,
                first_episode,
            )),
            EnvKind::Reference => Box::new(VecEnv::starting_at(
                reference::Reference::new(),
                batch,
                seed,
                first_episode,
            )),
            EnvKind::Tag => Box::new(VecEnv::starting_at(
                tag::Tag::cooperative(),
                batch,
                seed,
                first_episode,
            )),
            EnvKind::TagRaw => Box::new(VecEnv::starting_at(
                tag::Tag::raw(),
                batch,
                seed,
                first_episode,
            )),
            EnvKind::TagPaper => Box::new(VecEnv::starting_at(
                tag::Tag::paper(prey::installed()),
                batch,
                seed,
                first_episode,
            )),
            EnvKind::Simple => Box::new(VecEnv::starting_at(
                simple::Simple::new(),
                batch,
                seed,
                first_episode,
            )),
            EnvKind::Push => Box::new(VecEnv::starting_at(
                push::Push::new(),
                batch,
                seed,
                first_episode,
            )),
            EnvKind::Adversary => Box::new(VecEnv::starting_at(
                adversary::Adversary::new(),
                batch,
                seed,
                first_episode,
            )),
            EnvKind::Crypto => Box::new(VecEnv::starting_at(
                crypto::Crypto::new(),
                batch,
                seed,
                first_episode,
            )),
        }
    }

    /// The kind a JaxMARL recording's `scenario` field names (the raw game for tag).
    pub fn from_jaxmarl_scenario(name: &str) -> Option<EnvKind> {
        match name {
            "simple_spread" => Some(EnvKind::Spread),
            "simple_reference" => Some(EnvKind::Reference),
            "simple_tag" => Some(EnvKind::TagRaw),
            "simple" => Some(EnvKind::Simple),
            "simple_push" => Some(EnvKind::Push),
            "simple_adversary" => Some(EnvKind::Adversary),
            "simple_crypto" => Some(EnvKind::Crypto),
            _ => None,
        }
    }
}

impl std::fmt::Display for EnvKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for EnvKind {
    type Err = String;
    /// Accepts mpeds names and JaxMARL's (`simple_spread`, `MPE_simple_spread_v3`).
    fn from_str(s: &str) -> Result<EnvKind, String> {
        let kind = match s {
            "spread" | "simple_spread" | "MPE_simple_spread_v3" => EnvKind::Spread,
            "reference" | "simple_reference" | "MPE_simple_reference_v3" => EnvKind::Reference,
            "tag" => EnvKind::Tag,
            "tag-raw" | "simple_tag" | "MPE_simple_tag_v3" => EnvKind::TagRaw,
            "tag-paper" => EnvKind::TagPaper,
            "simple" | "MPE_simple_v3" => EnvKind::Simple,
            "push" | "simple_push" | "MPE_simple_push_v3" => EnvKind::Push,
            "adversary" | "simple_adversary" | "MPE_simple_adversary_v3" => EnvKind::Adversary,
            "crypto" | "simple_crypto" | "MPE_simple_crypto_v3" => EnvKind::Crypto,
            _ => {
                let names: Vec<&str> = EnvKind::ALL.iter().map(|k| k.name()).collect();
                return Err(format!(
                    "unknown env '{s}': expected one of {}",
                    names.join(", ")
                ));
            }
        };
        Ok(kind)
    }
}
