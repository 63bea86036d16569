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
    /// JaxMARL's simple_speaker_listener: a speaker (3 words) guides a listener (5
    /// moves), cooperative.
    SpeakerListener,
}

impl EnvKind {
    pub const ALL: [EnvKind; 10] = [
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
            EnvKind::SpeakerListener => "speaker-listener",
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
            EnvKind::SpeakerListener => Box::new(speaker_listener::SpeakerListener::new()),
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
            EnvKind::SpeakerListener => Box::new(VecEnv::starting_at(
                speaker_listener::SpeakerListener::new(),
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
            "simple_speaker_listener" => Some(EnvKind::SpeakerListener),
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
            "speaker-listener" | "simple_speaker_listener" | "MPE_simple_speaker_listener_v4" => {
                EnvKind::SpeakerListener
            }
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
