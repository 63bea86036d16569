//! simple_world_comm (`MPE_simple_world_comm_v3`, docs/mpe.md §16): a lead adversary
//! who speaks and 3 adversaries hunt 2 faster good agents among an obstacle, 2 food
//! and 2 forests. Forests hide agents: who is in one is seen only from the same
//! forest, and who is in none only from outside them (the leader sees everyone). The
//! leader's 20 actions are 5 moves × 4 words (move = a mod 5, word = a div 5), every
//! other agent's 5 moves. Competitive: the team return is the adversaries' mean.

use super::scene::{Entity, EntityKind, Scene, ADVERSARY_COLOUR, AGENT_COLOUR, OBS_COLOUR};
use super::world::{bound, dist, State, World};
use super::{EnvKind, EnvSpec, RelativePositions, Scenario, TeamReturn};

const LEADER: usize = 0;
/// The leader and the 3 adversaries: agents 0..4; the good agents 4 and 5.
const ADVERSARIES: usize = 4;
const AGENTS: usize = 6;
const OBSTACLE: usize = 6;
const FOOD: [usize; 2] = [7, 8];
const FORESTS: [usize; 2] = [9, 10];
const LANDMARKS: usize = 5;
const WORDS: usize = 4;
const ADVERSARY_OBS: usize = 34;
const GOOD_OBS: usize = 28;
/// JaxMARL's colours: the leader's, the food's, the forests'.
const LEADER_COLOUR: [u8; 3] = [115, 40, 40];
const FOOD_COLOUR: [u8; 3] = [39, 39, 166];
const FOREST_COLOUR: [u8; 3] = [153, 230, 153];

pub struct WorldComm {
    spec: EnvSpec,
    world: World,
}

impl WorldComm {
    pub fn new() -> WorldComm {
        let mut w = World::new(AGENTS, LANDMARKS);
        for a in 0..AGENTS {
            let adversary = a < ADVERSARIES;
            w.radius[a] = if adversary { 0.075 } else { 0.045 };
            w.accel[a] = if adversary { 3.0 } else { 4.0 };
            w.max_speed[a] = if adversary { 1.0 } else { 1.3 };
            w.collide[a] = true;
        }
        w.radius[OBSTACLE] = 0.2;
        w.collide[OBSTACLE] = true;
        for f in FOOD {
            w.radius[f] = 0.03;
        }
        for f in FORESTS {
            w.radius[f] = 0.3;
        }
        w.silent[LEADER] = false;
        w.dim_c = WORDS;
        let mut spec = EnvSpec::builtin(
            EnvKind::WorldComm,
            "MPE_simple_world_comm_v3",
            &[
                "leadadversary_0",
                "adversary_0",
                "adversary_1",
                "adversary_2",
                "agent_0",
                "agent_1",
            ],
            vec![
                ADVERSARY_OBS,
                ADVERSARY_OBS,
                ADVERSARY_OBS,
                ADVERSARY_OBS,
                GOOD_OBS,
                GOOD_OBS,
            ],
            5,
            TeamReturn::MeanOverFirst(ADVERSARIES),
            // The 5 landmarks, then the 5 other agents (zero where hidden).
            RelativePositions { from: 4, count: 10 },
            "a speaking leader and 3 adversaries hunt 2 agents who eat food and hide in forests (adversaries' return)",
        );
        spec.actions[LEADER] = 5 * WORDS;
        WorldComm {
            spec,
            world: w.finish(),
        }
    }

    /// `inside[i][f]`: agent i overlaps forest f (distance < both radii).
    fn in_forests(&self, s: &State) -> [[bool; 2]; AGENTS] {
        let r = &self.world.radius;
        std::array::from_fn(|i| FORESTS.map(|f| dist(s.pos[f], s.pos[i]) < r[f] + r[i]))
    }
}

impl Default for WorldComm {
    fn default() -> Self {
        Self::new()
    }
}

impl Scenario for WorldComm {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn world(&self) -> &World {
        &self.world
    }

    /// `actions`: the leader's word · 5 + move (0..20), the others' moves (0..5).
    fn step(&self, s: &mut State, actions: &[u8], rewards: &mut [f32]) {
        let mut moves = [0u8; AGENTS];
        moves.copy_from_slice(&actions[..AGENTS]);
        moves[LEADER] = actions[LEADER] % 5;
        self.world.step(
            s,
            &moves,
            &[Some(actions[LEADER] / 5), None, None, None, None, None],
        );
        let r = &self.world.radius;
        let touch = |a: usize, b: usize| dist(s.pos[b], s.pos[a]) < r[a] + r[b];
        let hits = (ADVERSARIES..AGENTS)
            .map(|g| (0..ADVERSARIES).filter(|&a| touch(g, a)).count())
            .sum::<usize>() as f32;
        for (a, r) in rewards.iter_mut().enumerate().take(ADVERSARIES) {
            let near = (ADVERSARIES..AGENTS)
                .map(|g| dist(s.pos[g], s.pos[a]))
                .fold(f32::INFINITY, f32::min);
            *r = -(0.1 * near) + 5.0 * hits;
        }
        for (g, r) in rewards
            .iter_mut()
            .enumerate()
            .take(AGENTS)
            .skip(ADVERSARIES)
        {
            let caught = (0..ADVERSARIES).filter(|&a| touch(g, a)).count() as f32;
            let [x, y] = s.pos[g];
            let eaten = FOOD.iter().filter(|&&f| touch(g, f)).count() as f32;
            let food = FOOD
                .iter()
                .map(|&f| dist(s.pos[f], s.pos[g]))
                .fold(f32::INFINITY, f32::min);
            *r =
                -5.0 * caught - 2.0 * (bound(x.abs()) + bound(y.abs())) + 2.0 * eaten - 0.05 * food;
        }
    }

    fn observe(&self, s: &State, obs: &mut [f32]) {
        let inside = self.in_forests(s);
        let mut k = 0;
        for i in 0..AGENTS {
            let leader = i == LEADER;
            let ego_in = inside[i][0] || inside[i][1];
            // JaxMARL's other_mask: the same forest, or neither in any forest, or the
            // leader looking; a hidden agent's position and velocity read 0.
            let seen = |j: usize| {
                let same = (inside[i][0] && inside[j][0]) || (inside[i][1] && inside[j][1]);
                let none = !inside[j][0] && !inside[j][1] && !ego_in;
                (same || none || leader) as u8 as f32
            };
            let d = if i < ADVERSARIES {
                ADVERSARY_OBS
            } else {
                GOOD_OBS
            };
            let o = &mut obs[k..k + d];
            k += d;
            let [px, py] = s.pos[i];
            o[..2].copy_from_slice(&s.vel[i]);
            o[2..4].copy_from_slice(&s.pos[i]);
            for l in 0..LANDMARKS {
                o[4 + 2 * l] = s.pos[AGENTS + l][0] - px;
                o[5 + 2 * l] = s.pos[AGENTS + l][1] - py;
            }
            for (n, j) in (0..AGENTS).filter(|&j| j != i).enumerate() {
                let m = seen(j);
                o[14 + 2 * n] = (s.pos[j][0] - px) * m;
                o[15 + 2 * n] = (s.pos[j][1] - py) * m;
            }
            let flags = inside[i].map(|f| if f { 1.0 } else { -1.0 });
            if i < ADVERSARIES {
                // the good agents' velocities (the last two others), forests, the
                // leader's word
                for (n, g) in (ADVERSARIES..AGENTS).enumerate() {
                    let m = seen(g);
                    o[24 + 2 * n] = s.vel[g][0] * m;
                    o[25 + 2 * n] = s.vel[g][1] * m;
                }
                o[28..30].copy_from_slice(&flags);
                self.world.comm_vector(s, LEADER, &mut o[30..34]);
            } else {
                // forests, then the last other's velocity: the other good agent's
                o[24..26].copy_from_slice(&flags);
                let g = if i == AGENTS - 1 {
                    AGENTS - 2
                } else {
                    AGENTS - 1
                };
                let m = seen(g);
                o[26] = s.vel[g][0] * m;
                o[27] = s.vel[g][1] * m;
            }
        }
    }

    /// The leader sees everyone: its observation alone places every entity.
    fn scene(&self, obs: &[f32]) -> Scene {
        let o = &obs[..ADVERSARY_OBS];
        let me = [o[2], o[3]];
        let at = |k: usize| [me[0] + o[k], me[1] + o[k + 1]];
        let mut pos = vec![me];
        pos.extend((0..AGENTS - 1).map(|n| at(14 + 2 * n)));
        pos.extend((0..LANDMARKS).map(|l| at(4 + 2 * l)));
        let entities = pos
            .into_iter()
            .enumerate()
            .map(|(e, pos)| {
                let (kind, colour) = match e {
                    LEADER => (EntityKind::Adversary, LEADER_COLOUR),
                    e if e < ADVERSARIES => (EntityKind::Adversary, ADVERSARY_COLOUR),
                    e if e < AGENTS => (EntityKind::Agent, AGENT_COLOUR),
                    OBSTACLE => (EntityKind::Obstacle, OBS_COLOUR),
                    e if FOOD.contains(&e) => (EntityKind::Landmark, FOOD_COLOUR),
                    _ => (EntityKind::Landmark, FOREST_COLOUR),
                };
                Entity {
                    kind,
                    pos,
                    radius: self.world.radius[e],
                    colour,
                }
            })
            .collect();
        let mut words = vec![None; AGENTS];
        words[LEADER] = super::scene::hot(&o[30..34]).map(|w| w as u8);
        Scene {
            entities,
            words,
            goals: Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::scene::tests::{assert_near, random_states, scene_of};
    use super::*;
    use crate::rng::Rng;

    #[test]
    fn the_scene_holds_the_states_positions_and_the_leaders_word() {
        let sc = WorldComm::new();
        for seed in 0..5 {
            for s in random_states(&sc, seed) {
                let scene = scene_of(&sc, &s);
                assert_eq!(scene.entities.len(), 11);
                for (e, ent) in scene.entities.iter().enumerate() {
                    assert_near(ent.pos, s.pos[e], &format!("entity {e}"));
                    assert_eq!(ent.radius, sc.world.radius[e]);
                }
                assert_eq!(scene.words[LEADER], s.word[LEADER]);
                assert_eq!(scene.entities[4].kind, EntityKind::Agent);
                assert_eq!(scene.entities[OBSTACLE].kind, EntityKind::Obstacle);
            }
        }
    }

    #[test]
    fn forests_hide_agents_from_outside_and_the_leader_sees_all() {
        let sc = WorldComm::new();
        let mut s = sc.reset(&mut Rng::new(4));
        // agent_0 (4) and adversary_0 (1) in forest 0; everyone else far from both
        s.pos[FORESTS[0]] = [0.5, 0.5];
        s.pos[FORESTS[1]] = [-0.5, -0.5];
        s.pos[4] = [0.55, 0.5];
        s.pos[1] = [0.45, 0.5];
        for (a, p) in [
            (0, [-0.9, 0.9]),
            (2, [0.9, -0.9]),
            (3, [0.0, -0.9]),
            (5, [-0.9, 0.0]),
        ] {
            s.pos[a] = p;
        }
        let mut obs = vec![0.0; sc.spec.obs_len()];
        sc.observe(&s, &mut obs);
        let o = |i: usize| &obs[ADVERSARY_OBS * i.min(4) + GOOD_OBS * i.saturating_sub(4)..];
        // adversary_0 sees agent_0 (others 3 = agent 4) in its forest, not agent_1
        assert!((o(1)[14 + 2 * 3] - 0.1).abs() < 1e-6);
        assert_eq!(&o(1)[14 + 2 * 4..14 + 2 * 5], &[0.0, 0.0]);
        assert_eq!(&o(1)[28..30], &[1.0, -1.0]);
        // adversary_1, outside every forest, sees agent_1 (outside too) but not agent_0
        assert_eq!(&o(2)[14 + 2 * 3..14 + 2 * 4], &[0.0, 0.0]);
        assert!(o(2)[14 + 2 * 4] != 0.0);
        // the leader sees agent_0 in the forest
        assert!(o(0)[14 + 2 * 3] != 0.0);
        // agent_1 cannot see into the forest: adversary_0 (others 1) hidden
        assert_eq!(&o(5)[14 + 2..14 + 4], &[0.0, 0.0]);
    }

    #[test]
    fn the_leader_moves_and_speaks_in_one_action() {
        let sc = WorldComm::new();
        let mut s = sc.reset(&mut Rng::new(1));
        let start = s;
        let mut r = [0.0; AGENTS];
        sc.step(&mut s, &[17, 0, 0, 0, 0, 0], &mut r);
        assert_eq!(s.word[..AGENTS], [Some(3), None, None, None, None, None]);
        assert!(s.vel[LEADER][0] > 0.0 && s.pos[LEADER] == start.pos[LEADER]);
        let mut obs = vec![0.0; sc.spec.obs_len()];
        sc.observe(&s, &mut obs);
        assert_eq!(
            &obs[ADVERSARY_OBS + 30..ADVERSARY_OBS + 34],
            &[0.0, 0.0, 0.0, 1.0]
        );
        assert_eq!(sc.spec.actions, vec![20, 5, 5, 5, 5, 5]);
    }
}
