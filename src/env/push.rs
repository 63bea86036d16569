//! simple_push (`MPE_simple_push_v3`): a good agent heads for the goal landmark (which
//! only it knows, as a colour); an adversary, who does not know which landmark it is,
//! scores by keeping the good agent away from it while staying near it itself.
//! Competitive: the team return is the adversary's.

use super::scene::{landmark_frame, Entity, EntityKind, Scene, ADVERSARY_COLOUR, AGENT_COLOUR};
use super::world::{dist, State, World};
use super::{EnvKind, EnvSpec, RelativePositions, Scenario, TeamReturn};
use crate::rng::Rng;

const ADVERSARY: usize = 0;
const GOOD: usize = 1;
const AGENTS: usize = 2;
const LANDMARKS: usize = 2;
const ADV_OBS: usize = 8;
const GOOD_OBS: usize = 19;
/// The landmarks' colours as the good agent observes them (JaxMARL's OBS_COLOUR).
const LANDMARK_COLOUR_CODES: [f32; 6] = [0.1, 0.9, 0.1, 0.1, 0.1, 0.9];
const LANDMARK_COLOURS: [[u8; 3]; 2] = [[26, 230, 26], [26, 26, 230]];

pub struct Push {
    spec: EnvSpec,
    world: World,
}

impl Push {
    pub fn new() -> Push {
        let mut world = World::new(AGENTS, LANDMARKS);
        for e in 0..AGENTS {
            world.radius[e] = 0.05;
            world.collide[e] = true;
        }
        Push {
            spec: EnvSpec::builtin(
                EnvKind::Push,
                "MPE_simple_push_v3",
                &["adversary_0", "agent_0"],
                vec![ADV_OBS, GOOD_OBS],
                5,
                TeamReturn::MeanOverFirst(1),
                RelativePositions { from: 2, count: 3 },
                "an agent reaches its goal landmark; an adversary pushes it away (adversary's return)",
            ),
            world: world.finish(),
        }
    }

    fn goal(&self, s: &State) -> usize {
        AGENTS + s.goal[0] as usize
    }
}

impl Default for Push {
    fn default() -> Self {
        Self::new()
    }
}

impl Scenario for Push {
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
        let goal = s.pos[self.goal(s)];
        let good = dist(goal, s.pos[GOOD]);
        rewards[ADVERSARY] = good - dist(goal, s.pos[ADVERSARY]);
        rewards[GOOD] = -good;
    }

    fn observe(&self, s: &State, obs: &mut [f32]) {
        let (adv, good) = obs.split_at_mut(ADV_OBS);
        let rel =
            |from: usize, to: usize| [s.pos[to][0] - s.pos[from][0], s.pos[to][1] - s.pos[from][1]];
        // adversary: own velocity, the landmarks, the good agent
        adv[0..2].copy_from_slice(&s.vel[ADVERSARY]);
        adv[2..4].copy_from_slice(&rel(ADVERSARY, AGENTS));
        adv[4..6].copy_from_slice(&rel(ADVERSARY, AGENTS + 1));
        adv[6..8].copy_from_slice(&rel(ADVERSARY, GOOD));
        // good agent: own velocity, the goal, its colour, the landmarks, their colours,
        // the adversary
        good[0..2].copy_from_slice(&s.vel[GOOD]);
        good[2..4].copy_from_slice(&rel(GOOD, self.goal(s)));
        good[4..7].fill(0.25);
        good[4 + 1 + s.goal[0] as usize] = 0.75;
        good[7..9].copy_from_slice(&rel(GOOD, AGENTS));
        good[9..11].copy_from_slice(&rel(GOOD, AGENTS + 1));
        good[11..17].copy_from_slice(&LANDMARK_COLOUR_CODES);
        good[17..19].copy_from_slice(&rel(GOOD, ADVERSARY));
    }

    fn scene(&self, obs: &[f32]) -> Scene {
        let (adv, good) = obs.split_at(ADV_OBS);
        let (agents, landmarks) = landmark_frame(&[&adv[2..6], &good[7..11]]);
        let r = &self.world.radius;
        let mut entities = vec![
            Entity {
                kind: EntityKind::Adversary,
                pos: agents[ADVERSARY],
                radius: r[ADVERSARY],
                colour: ADVERSARY_COLOUR,
            },
            Entity {
                kind: EntityKind::Agent,
                pos: agents[GOOD],
                radius: r[GOOD],
                colour: AGENT_COLOUR,
            },
        ];
        for (l, pos) in landmarks.into_iter().enumerate() {
            entities.push(Entity {
                kind: EntityKind::Landmark,
                pos,
                radius: r[AGENTS + l],
                colour: LANDMARK_COLOURS[l],
            });
        }
        // The good agent's colour code names the goal: 0.75 at 1 + goal.
        let goal = (good[5] < good[6]) as u8;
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
        let sc = Push::new();
        assert_scene_in_landmark_frame(&sc, AGENTS);
        for s in random_states(&sc, 3) {
            assert_eq!(scene_of(&sc, &s).goals, vec![s.goal[0]]);
        }
    }
}
