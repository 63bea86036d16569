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
pub mod speaker_listener;
pub mod spec;
pub mod spread;
pub mod tag;
pub mod vec;
pub mod world;
pub mod world_comm;

use crate::rng::Rng;
pub use spec::{check_actions, EnvSpec, RelativePositions, SpecFile, TeamReturn};
pub use vec::{BatchEnv, VecEnv};
pub use world::{State, World, EPISODE_LEN};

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

/// The environments mpeds knows. The derived order is [`EnvKind::ALL`]'s, so a report
/// lists them as `env list` does.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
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
    /// JaxMARL's simple_speaker_listener: a speaker (3 words) guides a listener (5
    /// moves), cooperative.
    SpeakerListener,
    /// spread with N agents and N landmarks (`spread:N`, N = 2, 4…8; N = 3 is
    /// [`EnvKind::Spread`]), the scaling the reference code studied.
    SpreadN(u8),
    /// JaxMARL's simple_world_comm: a speaking leader (20 actions = 5 moves x 4 words)
    /// and 3 adversaries hunt 2 good agents who eat food and hide in forests.
    WorldComm,
}

/// The names of spread:N, by N.
const SPREAD_NAMES: [&str; 9] = [
    "", "", "spread:2", "spread", "spread:4", "spread:5", "spread:6", "spread:7", "spread:8",
];
/// Their directories: a path holds no colon.
const SPREAD_DIRS: [&str; 9] = [
    "", "", "spread-2", "spread", "spread-4", "spread-5", "spread-6", "spread-7", "spread-8",
];

impl EnvKind {
    pub const ALL: [EnvKind; 17] = [
        EnvKind::Spread,
        EnvKind::Reference,
        EnvKind::Tag,
        EnvKind::TagRaw,
        EnvKind::TagPaper,
        EnvKind::Simple,
        EnvKind::Push,
        EnvKind::Adversary,
        EnvKind::Crypto,
        EnvKind::SpeakerListener,
        EnvKind::SpreadN(2),
        EnvKind::SpreadN(4),
        EnvKind::SpreadN(5),
        EnvKind::SpreadN(6),
        EnvKind::SpreadN(7),
        EnvKind::SpreadN(8),
        EnvKind::WorldComm,
    ];

    /// spread with `n` agents: the paper's `spread` for 3, else `spread:n` (2..=8).
    pub fn spread(n: usize) -> Option<EnvKind> {
        match n {
            3 => Some(EnvKind::Spread),
            2 | 4..=8 => Some(EnvKind::SpreadN(n as u8)),
            _ => None,
        }
    }

    /// JaxMARL 0.2.0's return of the first agent (agent_0, adversary_0, speaker_0,
    /// eve_0) under uniform random actions, mean and std over 4096 episodes
    /// (speaker-listener: 65,536; docs/mpe.md §7.2; spread:N and world-comm from
    /// `python tools/jaxmarl_fixtures.py --returns 4096`; world-comm's first agent is
    /// the leader, JaxMARL made with `action_type="Discrete"`): what `mpeds demo` shows beside
    /// mpeds' and the conformance test compares with. None where JaxMARL has no such
    /// game (tag against mpeds' evader or the paper's prey).
    pub fn jaxmarl_random_return(self) -> Option<(f64, f64)> {
        match self {
            EnvKind::Spread => Some((-27.6, 8.3)),
            EnvKind::Reference => Some((-29.3, 10.7)),
            EnvKind::TagRaw => Some((4.49, 10.9)),
            EnvKind::Simple => Some((-41.81, 35.1)),
            EnvKind::Push => Some((-0.36, 18.21)),
            EnvKind::Adversary => Some((-29.59, 13.52)),
            EnvKind::Crypto => Some((-1687354.5, 1147.2)),
            EnvKind::SpeakerListener => Some((-41.66, 34.45)),
            EnvKind::SpreadN(2) => Some((-21.98, 8.12)),
            EnvKind::SpreadN(4) => Some((-32.43, 8.47)),
            EnvKind::SpreadN(5) => Some((-36.82, 8.56)),
            EnvKind::SpreadN(6) => Some((-41.09, 8.56)),
            EnvKind::SpreadN(7) => Some((-45.23, 8.59)),
            EnvKind::SpreadN(8) => Some((-49.36, 8.79)),
            EnvKind::WorldComm => Some((3.50, 8.98)),
            EnvKind::Tag | EnvKind::TagPaper | EnvKind::SpreadN(_) => None,
        }
    }

    /// Any form of spread (the same scenario with its own number of agents).
    pub fn is_spread(self) -> bool {
        matches!(self, EnvKind::Spread | EnvKind::SpreadN(_))
    }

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
            EnvKind::SpeakerListener => "speaker-listener",
            EnvKind::SpreadN(n) => SPREAD_NAMES.get(n as usize).copied().unwrap_or(""),
            EnvKind::WorldComm => "world-comm",
        }
    }

    /// Its directory under the experiment's runs and results (and datasets/policies):
    /// the name, spread:N as spread-N.
    pub fn dir(self) -> &'static str {
        match self {
            EnvKind::SpreadN(n) => SPREAD_DIRS.get(n as usize).copied().unwrap_or(""),
            _ => self.name(),
        }
    }

    pub fn scenario(self) -> Box<dyn Scenario> {
        match self {
            EnvKind::Spread => Box::new(spread::Spread::<3>::new()),
            EnvKind::Reference => Box::new(reference::Reference::new()),
            EnvKind::Tag => Box::new(tag::Tag::cooperative()),
            EnvKind::TagRaw => Box::new(tag::Tag::raw()),
            EnvKind::TagPaper => Box::new(tag::Tag::paper(prey::installed())),
            EnvKind::Simple => Box::new(simple::Simple::new()),
            EnvKind::Push => Box::new(push::Push::new()),
            EnvKind::Adversary => Box::new(adversary::Adversary::new()),
            EnvKind::Crypto => Box::new(crypto::Crypto::new()),
            EnvKind::SpeakerListener => Box::new(speaker_listener::SpeakerListener::new()),
            EnvKind::SpreadN(n) => match n {
                2 => Box::new(spread::Spread::<2>::new()),
                3 => Box::new(spread::Spread::<3>::new()),
                4 => Box::new(spread::Spread::<4>::new()),
                5 => Box::new(spread::Spread::<5>::new()),
                6 => Box::new(spread::Spread::<6>::new()),
                7 => Box::new(spread::Spread::<7>::new()),
                8 => Box::new(spread::Spread::<8>::new()),
                _ => panic!("spread:{n} is not simulated (2 to 8 agents)"),
            },
            EnvKind::WorldComm => Box::new(world_comm::WorldComm::new()),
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
                spread::Spread::<3>::new(),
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
            EnvKind::SpeakerListener => Box::new(VecEnv::starting_at(
                speaker_listener::SpeakerListener::new(),
                batch,
                seed,
                first_episode,
            )),
            EnvKind::SpreadN(n) => {
                fn vec<const N: usize>(batch: usize, seed: u64, first: u64) -> Box<dyn BatchEnv> {
                    Box::new(VecEnv::starting_at(
                        spread::Spread::<N>::new(),
                        batch,
                        seed,
                        first,
                    ))
                }
                match n {
                    2 => vec::<2>(batch, seed, first_episode),
                    3 => vec::<3>(batch, seed, first_episode),
                    4 => vec::<4>(batch, seed, first_episode),
                    5 => vec::<5>(batch, seed, first_episode),
                    6 => vec::<6>(batch, seed, first_episode),
                    7 => vec::<7>(batch, seed, first_episode),
                    8 => vec::<8>(batch, seed, first_episode),
                    _ => panic!("spread:{n} is not simulated (2 to 8 agents)"),
                }
            }
            EnvKind::WorldComm => Box::new(VecEnv::starting_at(
                world_comm::WorldComm::new(),
                batch,
                seed,
                first_episode,
            )),
        }
    }

    /// The kind a JaxMARL recording's `scenario` field names (the raw game for tag),
    /// with its `num_agents` (spread's).
    pub fn from_jaxmarl_scenario(name: &str, num_agents: usize) -> Option<EnvKind> {
        match name {
            "simple_spread" => EnvKind::spread(num_agents),
            "simple_reference" => Some(EnvKind::Reference),
            "simple_tag" => Some(EnvKind::TagRaw),
            "simple" => Some(EnvKind::Simple),
            "simple_push" => Some(EnvKind::Push),
            "simple_adversary" => Some(EnvKind::Adversary),
            "simple_crypto" => Some(EnvKind::Crypto),
            "simple_speaker_listener" => Some(EnvKind::SpeakerListener),
            "simple_world_comm" => Some(EnvKind::WorldComm),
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
    /// Accepts mpeds names and JaxMARL's (`simple_spread`, `MPE_simple_spread_v3`), and
    /// `spread:N` (`spread:3` is `spread`).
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
            "speaker-listener" | "simple_speaker_listener" | "MPE_simple_speaker_listener_v4" => {
                EnvKind::SpeakerListener
            }
            "world-comm" | "simple_world_comm" | "MPE_simple_world_comm_v3" => EnvKind::WorldComm,
            _ if s.starts_with("spread:") => s["spread:".len()..]
                .parse()
                .ok()
                .and_then(EnvKind::spread)
                .ok_or_else(|| format!("unknown env '{s}': spread:N has N = 2 to 8 agents"))?,
            _ => {
                let names: Vec<&str> = EnvKind::ALL.iter().map(|k| k.name()).collect();
                return Err(format!(
                    "unknown env '{s}': expected one of {} (an env mpeds does not simulate runs from Python: mpeds.record, mpeds.evaluate)",
                    names.join(", ")
                ));
            }
        };
        Ok(kind)
    }
}
