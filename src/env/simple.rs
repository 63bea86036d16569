//! simple (`MPE_simple_v3`): one agent moves to one landmark. MPE's smallest world, a
//! check that a learner learns at all.

use super::scene::{landmark_frame, Entity, EntityKind, Scene, AGENT_COLOUR, OBS_COLOUR};
use super::world::{State, World};
use super::{EnvKind, EnvSpec, RelativePositions, Scenario, TeamReturn};

const AGENTS: usize = 1;
const LANDMARKS: usize = 1;
const OBS: usize = 4;

pub struct Simple {
    spec: EnvSpec,
    world: World,
}

impl Simple {
    pub fn new() -> Simple {
        let mut world = World::new(AGENTS, LANDMARKS);
        world.dim_c = 0;
        Simple {
            spec: EnvSpec::builtin(
                EnvKind::Simple,
                "MPE_simple_v3",
                &["agent_0"],
                vec![OBS],
                5,
                TeamReturn::MeanOverAgents,
                RelativePositions { from: 2, count: 1 },
                "1 agent reaches 1 landmark; reward −squared distance",
            ),
            world: world.finish(),
        }
    }
}

impl Default for Simple {
    fn default() -> Self {
        Self::new()
    }
}

impl Scenario for Simple {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn world(&self) -> &World {
        &self.world
    }

    fn step(&self, s: &mut State, actions: &[u8], rewards: &mut [f32]) {
        self.world.step(s, actions, &[]);
        // −Σ over the landmark's coordinates of the squared offset (not a distance).
        let dx = s.pos[0][0] - s.pos[AGENTS][0];
        let dy = s.pos[0][1] - s.pos[AGENTS][1];
        rewards[0] = -(dx * dx + dy * dy);
    }

    fn observe(&self, s: &State, obs: &mut [f32]) {
        obs[0] = s.vel[0][0];
        obs[1] = s.vel[0][1];
        obs[2] = s.pos[AGENTS][0] - s.pos[0][0];
        obs[3] = s.pos[AGENTS][1] - s.pos[0][1];
    }

    fn scene(&self, obs: &[f32]) -> Scene {
        let (agents, landmarks) = landmark_frame(&[&obs[2..4]]);
        let r = &self.world.radius;
        let mut entities = vec![Entity {
            kind: EntityKind::Agent,
            pos: agents[0],
            radius: r[0],
            colour: AGENT_COLOUR,
        }];
        entities.push(Entity {
            kind: EntityKind::Landmark,
            pos: landmarks[0],
            radius: r[AGENTS],
            colour: OBS_COLOUR,
        });
        Scene {
            entities,
            ..Scene::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::scene::tests::assert_scene_in_landmark_frame;
    use super::*;

    #[test]
    fn the_scene_holds_the_states_positions_in_the_landmarks_frame() {
        assert_scene_in_landmark_frame(&Simple::new(), AGENTS);
    }
}
