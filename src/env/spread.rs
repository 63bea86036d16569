//! simple_spread (`MPE_simple_spread_v3`): 3 agents cover 3 landmarks without colliding.

use super::scene::{Entity, EntityKind, Scene, AGENT_COLOUR, OBS_COLOUR};
use super::world::{dist, State, World};
use super::{EnvKind, EnvSpec, RelativePositions, Scenario, TeamReturn};

const AGENTS: usize = 3;
const LANDMARKS: usize = 3;
const LOCAL_RATIO: f32 = 0.5;

pub struct Spread {
    spec: EnvSpec,
    world: World,
}

impl Spread {
    pub fn new() -> Spread {
        let mut world = World::new(AGENTS, LANDMARKS);
        for e in 0..AGENTS {
            world.radius[e] = 0.15;
            world.collide[e] = true;
        }
        for e in AGENTS..AGENTS + LANDMARKS {
            world.radius[e] = 0.05;
        }
        Spread {
            spec: EnvSpec::builtin(
                EnvKind::Spread,
                "MPE_simple_spread_v3",
                &["agent_0", "agent_1", "agent_2"],
                vec![18; AGENTS],
                5,
                TeamReturn::MeanOverAgents,
                RelativePositions { from: 4, count: 5 },
                "3 agents cover 3 landmarks; shared distance reward, collision penalty",
            ),
            world: world.finish(),
        }
    }
}

impl Default for Spread {
    fn default() -> Self {
        Self::new()
    }
}

impl Scenario for Spread {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn world(&self) -> &World {
        &self.world
    }

    fn step(&self, s: &mut State, actions: &[u8], rewards: &mut [f32]) {
        self.world.step(s, actions, &[]);
        // global = −Σ_landmarks min_agents ‖p_agent − p_landmark‖ (Euclidean, not squared)
        let mut global = 0.0f32;
        for l in AGENTS..AGENTS + LANDMARKS {
            let nearest = (0..AGENTS)
                .map(|a| dist(s.pos[a], s.pos[l]))
                .fold(f32::INFINITY, f32::min);
            global -= nearest;
        }
        for (i, r) in rewards.iter_mut().enumerate().take(AGENTS) {
            let collisions = (0..AGENTS)
                .filter(|&j| self.world.is_collision(s, i, j))
                .count() as f32;
            *r = LOCAL_RATIO * -collisions + (1.0 - LOCAL_RATIO) * global;
        }
    }

    fn observe(&self, s: &State, obs: &mut [f32]) {
        for (i, o) in obs.chunks_exact_mut(18).enumerate().take(AGENTS) {
            let [px, py] = s.pos[i];
            o[0] = s.vel[i][0];
            o[1] = s.vel[i][1];
            o[2] = px;
            o[3] = py;
            let mut k = 4;
            for l in AGENTS..AGENTS + LANDMARKS {
                o[k] = s.pos[l][0] - px;
                o[k + 1] = s.pos[l][1] - py;
                k += 2;
            }
            for j in (0..AGENTS).filter(|&j| j != i) {
                o[k] = s.pos[j][0] - px;
                o[k + 1] = s.pos[j][1] - py;
                k += 2;
            }
            // The other agents' comm: always zero, these agents are silent.
            o[k..18].fill(0.0);
        }
    }

    fn scene(&self, obs: &[f32]) -> Scene {
        let r = &self.world.radius;
        // Each agent observes its own position; landmarks are agent 0's position plus
        // their offsets from it.
        let mut entities: Vec<Entity> = (0..AGENTS)
            .map(|i| Entity {
                kind: EntityKind::Agent,
                pos: [obs[18 * i + 2], obs[18 * i + 3]],
                radius: r[i],
                colour: AGENT_COLOUR,
            })
            .collect();
        let me = [obs[2], obs[3]];
        for l in 0..LANDMARKS {
            entities.push(Entity {
                kind: EntityKind::Landmark,
                pos: [me[0] + obs[4 + 2 * l], me[1] + obs[5 + 2 * l]],
                radius: r[AGENTS + l],
                colour: OBS_COLOUR,
            });
        }
        Scene {
            entities,
            ..Scene::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::scene::tests::{assert_near, random_states, scene_of};
    use super::*;

    #[test]
    fn the_scene_holds_the_states_positions() {
        let sc = Spread::new();
        for s in random_states(&sc, 7) {
            let scene = scene_of(&sc, &s);
            assert_eq!(scene.entities.len(), AGENTS + LANDMARKS);
            for (e, ent) in scene.entities.iter().enumerate() {
                assert_near(ent.pos, s.pos[e], &format!("entity {e}"));
                assert_eq!(ent.radius, sc.world.radius[e]);
            }
        }
    }
}
