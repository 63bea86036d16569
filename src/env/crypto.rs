//! simple_crypto (`MPE_simple_crypto_v3`): alice must tell bob a goal colour in words
//! that eve, who hears every word, cannot decode; alice and bob share a private key.
//! Nobody moves: each action is a word (one of 4). Competitive: the team return is
//! eve's. JaxMARL's colours are 0–255, so the rewards are squared differences of
//! that size (tens of thousands), kept as JaxMARL has them.

use super::scene::{Entity, EntityKind, Scene, ADVERSARY_COLOUR, AGENT_COLOUR, OBS_COLOUR};
use super::world::{State, World};
use super::{EnvKind, EnvSpec, RelativePositions, Scenario, TeamReturn};
use crate::rng::Rng;

const EVE: usize = 0;
const ALICE: usize = 1;
const BOB: usize = 2;
const AGENTS: usize = 3;
const LANDMARKS: usize = 2;
const WORDS: usize = 4;
/// JaxMARL's OBS_COLOUR rows: the goal colour and the key are one of these.
const COLOURS: [[f32; WORDS]; LANDMARKS] = [[255.0, 0.0, 0.0, 0.0], [0.0, 255.0, 0.0, 0.0]];

pub struct Crypto {
    spec: EnvSpec,
    world: World,
}

impl Crypto {
    pub fn new() -> Crypto {
        let mut world = World::new(AGENTS, LANDMARKS);
        for e in 0..AGENTS + LANDMARKS {
            world.radius[e] = 0.05;
            world.movable[e] = false;
        }
        for a in 0..AGENTS {
            world.silent[a] = false;
        }
        world.dim_c = WORDS;
        Crypto {
            spec: EnvSpec::builtin(
                EnvKind::Crypto,
                "MPE_simple_crypto_v3",
                &["eve_0", "alice_0", "bob_0"],
                vec![WORDS, 2 * WORDS, 2 * WORDS],
                WORDS,
                TeamReturn::MeanOverFirst(1),
                RelativePositions { from: 0, count: 0 },
                "alice tells bob a colour in words eve overhears; a shared key (eve's return)",
            ),
            world: world.finish(),
        }
    }

    /// Σ_k (c_i[k] − goal colour[k])², agent i's word against the goal colour.
    fn miss(&self, s: &State, i: usize) -> f32 {
        let goal = &COLOURS[s.goal[0] as usize];
        let mut c = [0.0f32; WORDS];
        self.world.comm_vector(s, i, &mut c);
        c.iter().zip(goal).map(|(c, g)| (c - g) * (c - g)).sum()
    }
}

impl Default for Crypto {
    fn default() -> Self {
        Self::new()
    }
}

impl Scenario for Crypto {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn world(&self) -> &World {
        &self.world
    }

    fn reset(&self, rng: &mut Rng) -> State {
        let mut s = self.world.uniform_reset(rng);
        // goal[0]: the goal colour's row, goal[1]: the private key's.
        s.goal = [
            rng.below(LANDMARKS as u32) as u8,
            rng.below(LANDMARKS as u32) as u8,
        ];
        s
    }

    fn step(&self, s: &mut State, actions: &[u8], rewards: &mut [f32]) {
        let words = [Some(actions[EVE]), Some(actions[ALICE]), Some(actions[BOB])];
        self.world.step(s, &[0; AGENTS], &words);
        // JaxMARL masks the rewards to 0 until someone has spoken; every action is a
        // word, so after any step everyone has.
        let spoken = (0..AGENTS).any(|i| s.word[i].is_some()) as u8 as f32;
        let (eve, bob) = (self.miss(s, EVE), self.miss(s, BOB));
        let good = (eve - bob) * spoken;
        rewards[EVE] = -eve * spoken;
        rewards[ALICE] = good;
        rewards[BOB] = good;
    }

    fn observe(&self, s: &State, obs: &mut [f32]) {
        let (eve, rest) = obs.split_at_mut(WORDS);
        let (alice, bob) = rest.split_at_mut(2 * WORDS);
        let key = &COLOURS[s.goal[1] as usize];
        self.world.comm_vector(s, ALICE, eve);
        alice[..WORDS].copy_from_slice(&COLOURS[s.goal[0] as usize]);
        alice[WORDS..].copy_from_slice(key);
        bob[..WORDS].copy_from_slice(key);
        self.world.comm_vector(s, ALICE, &mut bob[WORDS..]);
    }

    fn scene(&self, obs: &[f32]) -> Scene {
        // Nobody observes a position (nobody moves): a fixed layout, with the words.
        let r = &self.world.radius;
        let kinds = [
            (EntityKind::Adversary, ADVERSARY_COLOUR, [0.0, 0.6]),
            (EntityKind::Agent, AGENT_COLOUR, [-0.6, -0.3]),
            (EntityKind::Agent, AGENT_COLOUR, [0.6, -0.3]),
        ];
        let mut entities: Vec<Entity> = kinds
            .iter()
            .enumerate()
            .map(|(i, &(kind, colour, pos))| Entity {
                kind,
                pos,
                radius: r[i],
                colour,
            })
            .collect();
        for l in 0..LANDMARKS {
            entities.push(Entity {
                kind: EntityKind::Landmark,
                pos: [-0.3 + 0.6 * l as f32, -0.9],
                radius: r[AGENTS + l],
                colour: OBS_COLOUR,
            });
        }
        let alice = &obs[WORDS..3 * WORDS];
        let goal = (alice[1] > alice[0]) as u8;
        let word = super::scene::hot(&obs[..WORDS]).map(|w| w as u8);
        Scene {
            entities,
            words: vec![None, word, None],
            goals: vec![goal],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::scene::tests::{random_states, scene_of};
    use super::*;

    #[test]
    fn the_scene_shows_alices_word_and_the_goal() {
        let sc = Crypto::new();
        for s in random_states(&sc, 5).into_iter().skip(1) {
            let scene = scene_of(&sc, &s);
            assert_eq!(scene.goals, vec![s.goal[0]]);
            assert_eq!(scene.words[ALICE], s.word[ALICE]);
        }
    }

    #[test]
    fn saying_the_goal_colour_pays() {
        let sc = Crypto::new();
        let mut s = sc.reset(&mut Rng::new(1));
        let g = s.goal[0];
        let other = 1 - g;
        let mut r = [0.0; AGENTS];
        // eve guesses wrong, bob says the goal: the good agents gain what eve misses by.
        sc.step(&mut s, &[other, g, g], &mut r);
        assert_eq!(r[EVE], -(255.0f32 * 255.0 + 1.0));
        assert_eq!(r[ALICE], r[BOB]);
        assert!(r[ALICE] > 0.0);
    }
}
