//! simple_adversary (`MPE_simple_adversary_v3`): two good agents know which of two
//! landmarks is the goal; one adversary does not and must infer it from where they go.
//! The good agents are rewarded for one of them being near the goal and the adversary
//! far from it; the adversary for being near it. The team return is the adversary's.

use super::scene::{
    landmark_frame, Entity, EntityKind, Scene, ADVERSARY_COLOUR, AGENT_COLOUR, OBS_COLOUR,
};
use super::world::{dist, State, World};
use super::{EnvKind, EnvSpec, RelativePositions, Scenario, TeamReturn};
use crate::rng::Rng;

const ADVERSARIES: usize = 1;
const AGENTS: usize = 3;
const LANDMARKS: usize = 2;
const ADV_OBS: usize = 8;
const GOOD_OBS: usize = 10;

pub struct Adversary {
    spec: EnvSpec,
    world: World,
}

impl Adversary {
    pub fn new() -> Adversary {
        let mut world = World::new(AGENTS, LANDMARKS);
        for e in AGENTS..AGENTS + LANDMARKS {
            world.radius[e] = 0.08;
        }
        Adversary {
            spec: EnvSpec::builtin(
                EnvKind::Adversary,
                "MPE_simple_adversary_v3",
                &["adversary_0", "agent_0", "agent_1"],
                vec![ADV_OBS, GOOD_OBS, GOOD_OBS],
                5,
                TeamReturn::MeanOverFirst(ADVERSARIES),
                RelativePositions { from: 0, count: 4 },
                "2 agents guard a goal landmark the adversary must guess (adversary's return)",
            ),
            world: world.finish(),
        }
    }

    fn goal(&self, s: &State) -> [f32; 2] {
        s.pos[AGENTS + s.goal[0] as usize]
    }

    /// Agent i's offsets to every other agent, in index order (JaxMARL's double roll).
    fn others(&self, s: &State, i: usize, out: &mut [f32]) {
        for (k, j) in (0..AGENTS).filter(|&j| j != i).enumerate() {
            out[2 * k] = s.pos[j][0] - s.pos[i][0];
            out[2 * k + 1] = s.pos[j][1] - s.pos[i][1];
        }
    }

    fn landmarks(&self, s: &State, i: usize, out: &mut [f32]) {
        for l in 0..LANDMARKS {
            out[2 * l] = s.pos[AGENTS + l][0] - s.pos[i][0];
            out[2 * l + 1] = s.pos[AGENTS + l][1] - s.pos[i][1];
        }
    }
}

impl Default for Adversary {
    fn default() -> Self {
        Self::new()
    }
}

impl Scenario for Adversary {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn world(&self) -> &World {
        &self.world
    }

    fn reset(&self, rng: &mut Rng) -> State {
        let mut s = self.world.uniform_reset(rng);
        s.goal = [rng.below(LANDMARKS as u32) as u8, 0];
        s
    }

    fn step(&self, s: &mut State, actions: &[u8], rewards: &mut [f32]) {
        self.world.step(s, actions, &[]);
        let goal = self.goal(s);
        let adversaries: f32 = (0..ADVERSARIES).map(|a| dist(s.pos[a], goal)).sum();
        let nearest = (ADVERSARIES..AGENTS)
            .map(|a| dist(s.pos[a], goal))
            .fold(f32::INFINITY, f32::min);
        let good = adversaries - nearest;
        for (a, r) in rewards.iter_mut().enumerate().take(AGENTS) {
            *r = if a < ADVERSARIES {
                -dist(s.pos[a], goal)
            } else {
                good
            };
        }
    }

    fn observe(&self, s: &State, obs: &mut [f32]) {
        let (adv, good) = obs.split_at_mut(ADV_OBS);
        self.landmarks(s, 0, &mut adv[0..4]);
        self.others(s, 0, &mut adv[4..8]);
        let goal = self.goal(s);
        for (k, o) in good.chunks_exact_mut(GOOD_OBS).enumerate() {
            let i = ADVERSARIES + k;
            o[0] = goal[0] - s.pos[i][0];
            o[1] = goal[1] - s.pos[i][1];
            self.landmarks(s, i, &mut o[2..6]);
            self.others(s, i, &mut o[6..10]);
        }
    }

    fn scene(&self, obs: &[f32]) -> Scene {
        let good = |k: usize| &obs[ADV_OBS + GOOD_OBS * k..ADV_OBS + GOOD_OBS * (k + 1)];
        let (agents, landmarks) = landmark_frame(&[&obs[0..4], &good(0)[2..6], &good(1)[2..6]]);
        let r = &self.world.radius;
        let mut entities: Vec<Entity> = agents
            .into_iter()
            .enumerate()
            .map(|(i, pos)| Entity {
                kind: if i < ADVERSARIES {
                    EntityKind::Adversary
                } else {
                    EntityKind::Agent
                },
                pos,
                radius: r[i],
                colour: if i < ADVERSARIES {
                    ADVERSARY_COLOUR
                } else {
                    AGENT_COLOUR
                },
            })
            .collect();
        for (l, pos) in landmarks.into_iter().enumerate() {
            entities.push(Entity {
                kind: EntityKind::Landmark,
                pos,
                radius: r[AGENTS + l],
                colour: OBS_COLOUR,
            });
        }
        // The good agents observe the goal's offset: the landmark with that offset.
        let g = good(0);
        let goal = ((g[0] - g[4]).abs() + (g[1] - g[5]).abs()
            < (g[0] - g[2]).abs() + (g[1] - g[3]).abs()) as u8;
        Scene {
            entities,
            goals: vec![goal],
            ..Scene::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::scene::tests::{assert_scene_in_landmark_frame, random_states, scene_of};
    use super::*;

    #[test]
    fn the_scene_holds_the_states_positions_and_goal() {
        let sc = Adversary::new();
        assert_scene_in_landmark_frame(&sc, AGENTS);
        for s in random_states(&sc, 4) {
            assert_eq!(scene_of(&sc, &s).goals, vec![s.goal[0]]);
        }
    }
}
