//! simple_spread (`MPE_simple_spread_v3`): N agents cover N landmarks without colliding;
//! the paper's `spread` has 3, `spread:N` (N = 2, 4…8) is JaxMARL's `num_agents =
//! num_landmarks = N`. One type per N (a const parameter), so the paper's 3-agent
//! loops compile exactly as before.

use super::scene::{Entity, EntityKind, Scene, AGENT_COLOUR, OBS_COLOUR};
use super::world::{dist, State, World};
use super::{EnvKind, EnvSpec, RelativePositions, Scenario, TeamReturn};

const LOCAL_RATIO: f32 = 0.5;

/// The spread:N that mpeds simulates besides the paper's 3 agents.
pub const SPREAD_SIZES: [usize; 6] = [2, 4, 5, 6, 7, 8];

pub struct Spread<const N: usize = 3> {
    spec: EnvSpec,
    world: World,
}

impl<const N: usize> Spread<N> {
    const AGENTS: usize = N;
    const LANDMARKS: usize = N;
    /// vel(2) pos(2) landmarks(2N) other agents(2(N−1)) their comm(2(N−1)).
    const OBS: usize = 6 * N;

    pub fn new() -> Spread<N> {
        const { assert!(N >= 2 && N <= 8, "spread:N has 2 to 8 agents") };
        let (agents, landmarks) = (Self::AGENTS, Self::LANDMARKS);
        let mut world = World::new(agents, landmarks);
        for e in 0..agents {
            world.radius[e] = 0.15;
            world.collide[e] = true;
        }
        for e in agents..agents + landmarks {
            world.radius[e] = 0.05;
        }
        let names: Vec<String> = (0..agents).map(|i| format!("agent_{i}")).collect();
        let names: Vec<&str> = names.iter().map(String::as_str).collect();
        let kind = if N == 3 {
            EnvKind::Spread
        } else {
            EnvKind::SpreadN(N as u8)
        };
        let summary = if N == 3 {
            "3 agents cover 3 landmarks; shared distance reward, collision penalty".to_string()
        } else {
            format!("{N} agents cover {N} landmarks (JaxMARL's simple_spread, num_agents = {N})")
        };
        Spread {
            spec: EnvSpec::builtin(
                kind,
                "MPE_simple_spread_v3",
                &names,
                vec![Self::OBS; agents],
                5,
                TeamReturn::MeanOverAgents,
                RelativePositions {
                    from: 4,
                    count: landmarks + agents - 1,
                },
                &summary,
            ),
            world: world.finish(),
        }
    }
}

impl<const N: usize> Default for Spread<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> Scenario for Spread<N> {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn world(&self) -> &World {
        &self.world
    }

    fn step(&self, s: &mut State, actions: &[u8], rewards: &mut [f32]) {
        self.world.step(s, actions, &[]);
        // global = −Σ_landmarks min_agents ‖p_agent − p_landmark‖ (Euclidean, not squared)
        let (agents, landmarks) = (Self::AGENTS, Self::LANDMARKS);
        let mut global = 0.0f32;
        for l in agents..agents + landmarks {
            let nearest = (0..agents)
                .map(|a| dist(s.pos[a], s.pos[l]))
                .fold(f32::INFINITY, f32::min);
            global -= nearest;
        }
        for (i, r) in rewards.iter_mut().enumerate().take(agents) {
            let collisions = (0..agents)
                .filter(|&j| self.world.is_collision(s, i, j))
                .count() as f32;
            *r = LOCAL_RATIO * -collisions + (1.0 - LOCAL_RATIO) * global;
        }
    }

    fn observe(&self, s: &State, obs: &mut [f32]) {
        let (agents, landmarks, width) = (Self::AGENTS, Self::LANDMARKS, Self::OBS);
        for (i, o) in obs.chunks_exact_mut(width).enumerate().take(agents) {
            let [px, py] = s.pos[i];
            o[0] = s.vel[i][0];
            o[1] = s.vel[i][1];
            o[2] = px;
            o[3] = py;
            let mut k = 4;
            for l in agents..agents + landmarks {
                o[k] = s.pos[l][0] - px;
                o[k + 1] = s.pos[l][1] - py;
                k += 2;
            }
            for j in (0..agents).filter(|&j| j != i) {
                o[k] = s.pos[j][0] - px;
                o[k + 1] = s.pos[j][1] - py;
                k += 2;
            }
            // The other agents' comm: always zero, these agents are silent.
            o[k..width].fill(0.0);
        }
    }

    fn scene(&self, obs: &[f32]) -> Scene {
        let r = &self.world.radius;
        // Each agent observes its own position; landmarks are agent 0's position plus
        // their offsets from it.
        let (agents, width) = (Self::AGENTS, Self::OBS);
        let mut entities: Vec<Entity> = (0..agents)
            .map(|i| Entity {
                kind: EntityKind::Agent,
                pos: [obs[width * i + 2], obs[width * i + 3]],
                radius: r[i],
                colour: AGENT_COLOUR,
            })
            .collect();
        let me = [obs[2], obs[3]];
        for l in 0..Self::LANDMARKS {
            entities.push(Entity {
                kind: EntityKind::Landmark,
                pos: [me[0] + obs[4 + 2 * l], me[1] + obs[5 + 2 * l]],
                radius: r[agents + l],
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
        let sc = Spread::<3>::new();
        for s in random_states(&sc, 7) {
            let scene = scene_of(&sc, &s);
            assert_eq!(scene.entities.len(), 6);
            for (e, ent) in scene.entities.iter().enumerate() {
                assert_near(ent.pos, s.pos[e], &format!("entity {e}"));
                assert_eq!(ent.radius, sc.world.radius[e]);
            }
        }
    }
}
