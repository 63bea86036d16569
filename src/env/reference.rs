//! simple_reference (`MPE_simple_reference_v3`): 2 agents, each knowing only the
//! other's goal landmark, guide each other there by speaking one of 10 words.

use super::scene::{hot, landmark_frame, Entity, EntityKind, Scene, AGENT_COLOUR};
use super::world::{dist, State, World};
use super::{EnvKind, EnvSpec, RelativePositions, Scenario, TeamReturn};
use crate::rng::Rng;

const AGENTS: usize = 2;
const LANDMARKS: usize = 3;
const DIM_C: usize = 10;
const LOCAL_RATIO: f32 = 0.5;
/// The landmarks' colours as the observation encodes a goal: 0.25 everywhere,
/// 0.75 at the goal's index (red, green, blue).
const GOAL_OFF: f32 = 0.25;
const GOAL_ON: f32 = 0.75;
/// JaxMARL's landmark colours: red, green, blue (the goal code above, times 255).
const LANDMARK_COLOURS: [[u8; 3]; LANDMARKS] = [[191, 64, 64], [64, 191, 64], [64, 64, 191]];

pub struct Reference {
    spec: EnvSpec,
    world: World,
}

impl Reference {
    pub fn new() -> Reference {
        let mut world = World::new(AGENTS, LANDMARKS);
        world.dim_c = DIM_C;
        world.silent = [false; super::world::MAX_AGENTS];
        Reference {
            spec: EnvSpec::builtin(
                EnvKind::Reference,
                "MPE_simple_reference_v3",
                &["agent_0", "agent_1"],
                vec![21; AGENTS],
                50,
                TeamReturn::MeanOverAgents,
                RelativePositions { from: 2, count: 3 },
                "2 agents reach goals only the other knows; 50 actions = 5 moves x 10 words",
            ),
            world: world.finish(),
        }
    }
}

impl Default for Reference {
    fn default() -> Self {
        Self::new()
    }
}

impl Scenario for Reference {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn world(&self) -> &World {
        &self.world
    }

    fn reset(&self, rng: &mut Rng) -> State {
        let mut s = self.world.uniform_reset(rng);
        s.goal = [rng.below(3) as u8, rng.below(3) as u8];
        s
    }

    fn step(&self, s: &mut State, actions: &[u8], rewards: &mut [f32]) {
        let moves = [actions[0] % 5, actions[1] % 5];
        let words = [Some(actions[0] / 5), Some(actions[1] / 5)];
        self.world.step(s, &moves, &words);
        // agent_rew[i] = −(distance of the *other* agent to the goal only i knows)
        let mut agent_rew = [0.0f32; AGENTS];
        for (i, r) in agent_rew.iter_mut().enumerate() {
            let j = 1 - i;
            *r = -dist(s.pos[j], s.pos[AGENTS + s.goal[j] as usize]);
        }
        let global = (agent_rew[0] + agent_rew[1]) / 2.0;
        for i in 0..AGENTS {
            rewards[i] = (1.0 - LOCAL_RATIO) * global + LOCAL_RATIO * agent_rew[i];
        }
    }

    fn observe(&self, s: &State, obs: &mut [f32]) {
        for (i, o) in obs.chunks_exact_mut(21).enumerate().take(AGENTS) {
            let j = 1 - i;
            let [px, py] = s.pos[i];
            o[0] = s.vel[i][0];
            o[1] = s.vel[i][1];
            for l in 0..LANDMARKS {
                o[2 + 2 * l] = s.pos[AGENTS + l][0] - px;
                o[3 + 2 * l] = s.pos[AGENTS + l][1] - py;
            }
            for g in 0..3 {
                o[8 + g] = if g == s.goal[j] as usize {
                    GOAL_ON
                } else {
                    GOAL_OFF
                };
            }
            self.world.comm_vector(s, j, &mut o[11..21]);
        }
    }

    fn scene(&self, obs: &[f32]) -> Scene {
        // No absolute position is observed, only the landmarks relative to each agent:
        // draw in the frame whose origin is the landmarks' centroid (they never move).
        let agent = |i: usize| &obs[21 * i..21 * (i + 1)];
        let seen: Vec<&[f32]> = (0..AGENTS)
            .map(|i| &agent(i)[2..2 + 2 * LANDMARKS])
            .collect();
        let (agents, landmarks) = landmark_frame(&seen);
        let r = &self.world.radius;
        let mut entities: Vec<Entity> = agents
            .into_iter()
            .enumerate()
            .map(|(i, pos)| Entity {
                kind: EntityKind::Agent,
                pos,
                radius: r[i],
                colour: AGENT_COLOUR,
            })
            .collect();
        for (l, pos) in landmarks.into_iter().enumerate() {
            entities.push(Entity {
                kind: EntityKind::Landmark,
                pos,
                radius: r[AGENTS + l],
                colour: LANDMARK_COLOURS[l],
            });
        }
        // Agent i observes its partner's goal (as a colour) and its partner's word.
        let partner = |i: usize| 1 - i;
        let mut goals = vec![0u8; AGENTS];
        let mut words = vec![None; AGENTS];
        for i in 0..AGENTS {
            let o = agent(i);
            goals[partner(i)] = hot(&o[8..11]).unwrap_or(0) as u8;
            words[partner(i)] = hot(&o[11..21]).map(|w| w as u8);
        }
        Scene {
            entities,
            words,
            goals,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::scene::tests::{assert_scene_in_landmark_frame, random_states, scene_of};
    use super::*;

    #[test]
    fn the_scene_holds_the_states_positions_in_the_landmarks_frame() {
        let sc = Reference::new();
        assert_scene_in_landmark_frame(&sc, AGENTS);
        for seed in 0..5 {
            for s in random_states(&sc, seed) {
                let scene = scene_of(&sc, &s);
                assert_eq!(scene.goals, vec![s.goal[0], s.goal[1]]);
                assert_eq!(scene.words, vec![s.word[0], s.word[1]]);
            }
        }
    }
}
