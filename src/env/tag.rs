//! simple_tag (`MPE_simple_tag_v3`): 3 slower adversaries chase a faster prey among
//! 2 obstacles.
//!
//! Two forms share this file:
//! - `tag-raw`, JaxMARL's 4-agent game, the prey controlled like any agent;
//! - `tag`, the paper's cooperative game: the 3 adversaries are controlled and the
//!   prey follows [`evader_move`], a deterministic scripted policy inside the env.
//!   The paper's learned prey was never released; a fixed rule keeps the task
//!   stationary and every result reproducible.

use super::world::{dist, move_direction, State, World};
use super::{EnvSpec, Scenario, TeamReturn};

const ADVERSARIES: usize = 3;
const PREY: usize = 3;
const OBSTACLES: [usize; 2] = [4, 5];
const HIT_REWARD: f32 = 10.0;

pub struct Tag {
    spec: EnvSpec,
    world: World,
    /// true: the prey is scripted and only the adversaries are controlled.
    scripted_prey: bool,
}

impl Tag {
    fn world() -> World {
        let mut w = World::new(4, 2);
        for e in 0..6 {
            w.collide[e] = true;
        }
        for a in 0..ADVERSARIES {
            w.radius[a] = 0.075;
            w.accel[a] = 3.0;
            w.max_speed[a] = 1.0;
        }
        w.radius[PREY] = 0.05;
        w.accel[PREY] = 4.0;
        w.max_speed[PREY] = 1.3;
        for o in OBSTACLES {
            w.radius[o] = 0.2;
        }
        w.finish()
    }

    /// The 4-agent JaxMARL game.
    pub fn raw() -> Tag {
        Tag {
            spec: EnvSpec {
                name: "tag-raw",
                jaxmarl_id: "MPE_simple_tag_v3",
                agents: vec!["adversary_0", "adversary_1", "adversary_2", "agent_0"],
                obs_dims: vec![16, 16, 16, 14],
                num_actions: 5,
                team: TeamReturn::MeanOverFirst(ADVERSARIES),
                summary: "JaxMARL's 4-agent tag: 3 adversaries and the prey, all controlled",
            },
            world: Self::world(),
            scripted_prey: false,
        }
    }

    /// The paper's cooperative form: 3 adversaries against the scripted evader.
    pub fn cooperative() -> Tag {
        Tag {
            spec: EnvSpec {
                name: "tag",
                jaxmarl_id: "MPE_simple_tag_v3",
                agents: vec!["adversary_0", "adversary_1", "adversary_2"],
                obs_dims: vec![16; ADVERSARIES],
                num_actions: 5,
                team: TeamReturn::MeanOverAgents,
                summary: "cooperative tag: 3 adversaries chase a scripted evader (+10 per hit)",
            },
            world: Self::world(),
            scripted_prey: true,
        }
    }
}

/// How far ahead the evader looks, in steps (0.3 s).
const LOOKAHEAD: usize = 3;
/// Weight of the boundary penalty against the threat of the chasers.
const WALL_WEIGHT: f32 = 10.0;
/// Gap (beyond touching) below which an obstacle counts as in the way.
const OBSTACLE_CLEARANCE: f32 = 0.05;

/// The scripted evader's move (0..5): a greedy look-ahead, a pure function of the state.
///
/// For each of the 5 moves it predicts where holding that move for 3 steps takes the
/// prey (the env's own damping, acceleration and speed cap; contacts ignored) and
/// where the adversaries will be if they keep their velocity, then scores the spot:
/// − Σ_adversaries 1 / max(gap, 0.01)  (gap = distance − both radii: flee the
///   nearest chasers most)
/// − 10 · (bound(|x|) + bound(|y|))    (the env's own boundary penalty: stay inside)
/// − 20 · Σ_obstacles overlap with a 0.05 clearance (steer off obstacles).
/// It takes the best-scoring move, the lowest index on ties. Cornered, this slides
/// along the wall away from the chasers.
pub fn evader_move(w: &World, s: &State) -> u8 {
    let horizon = LOOKAHEAD as f32 * w.dt;
    let chasers: [[f32; 2]; ADVERSARIES] = std::array::from_fn(|a| {
        [s.pos[a][0] + s.vel[a][0] * horizon, s.pos[a][1] + s.vel[a][1] * horizon]
    });
    let keep = 1.0 - w.damping;
    let (accel, cap, r_prey) = (w.accel[PREY], w.max_speed[PREY], w.radius[PREY]);
    let mut best = (0u8, f32::NEG_INFINITY);
    for m in 0..5u8 {
        let [ux, uy] = move_direction(m);
        let (mut p, mut v) = (s.pos[PREY], s.vel[PREY]);
        for _ in 0..LOOKAHEAD {
            p = [p[0] + v[0] * w.dt, p[1] + v[1] * w.dt];
            v = [v[0] * keep + ux * accel * w.dt, v[1] * keep + uy * accel * w.dt];
            let speed = (v[0] * v[0] + v[1] * v[1]).sqrt();
            if speed > cap {
                v = [v[0] / speed * cap, v[1] / speed * cap];
            }
        }
        let mut score = 0.0f32;
        for (a, c) in chasers.iter().enumerate() {
            let gap = dist(p, *c) - w.radius[a] - r_prey;
            score -= 1.0 / gap.max(0.01);
        }
        score -= WALL_WEIGHT * (bound(p[0].abs()) + bound(p[1].abs()));
        for o in OBSTACLES {
            let overlap = w.radius[o] + r_prey + OBSTACLE_CLEARANCE - dist(p, s.pos[o]);
            score -= 20.0 * overlap.max(0.0);
        }
        if score > best.1 {
            best = (m, score);
        }
    }
    best.0
}

/// JaxMARL's boundary penalty on one |coordinate|.
fn bound(x: f32) -> f32 {
    if x < 0.9 {
        0.0
    } else if x < 1.0 {
        (x - 0.9) * 10.0
    } else {
        (2.0 * x - 2.0).exp().min(10.0)
    }
}

impl Scenario for Tag {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn world(&self) -> &World {
        &self.world
    }

    fn step(&self, s: &mut State, actions: &[u8], rewards: &mut [f32]) {
        let mut moves = [0u8; 4];
        moves[..ADVERSARIES].copy_from_slice(&actions[..ADVERSARIES]);
        // The scripted prey decides on the state before the step, as a policy would.
        moves[PREY] = if self.scripted_prey { evader_move(&self.world, s) } else { actions[PREY] };
        self.world.step(s, &moves, &[]);
        let hits = (0..ADVERSARIES).filter(|&a| self.world.is_collision(s, PREY, a)).count() as f32;
        rewards[..ADVERSARIES].fill(HIT_REWARD * hits);
        if !self.scripted_prey {
            let [x, y] = s.pos[PREY];
            rewards[PREY] = -HIT_REWARD * hits - (bound(x.abs()) + bound(y.abs()));
        }
    }

    fn observe(&self, s: &State, obs: &mut [f32]) {
        for a in 0..ADVERSARIES {
            let o = &mut obs[16 * a..16 * (a + 1)];
            let k = observe_self(s, a, o);
            let mut k = k;
            for j in (0..4).filter(|&j| j != a) {
                o[k] = s.pos[j][0] - s.pos[a][0];
                o[k + 1] = s.pos[j][1] - s.pos[a][1];
                k += 2;
            }
            o[k] = s.vel[PREY][0];
            o[k + 1] = s.vel[PREY][1];
        }
        if !self.scripted_prey {
            let o = &mut obs[48..62];
            let mut k = observe_self(s, PREY, o);
            for a in 0..ADVERSARIES {
                o[k] = s.pos[a][0] - s.pos[PREY][0];
                o[k + 1] = s.pos[a][1] - s.pos[PREY][1];
                k += 2;
            }
        }
    }
}

/// Own velocity, own position, obstacles relative to self; returns the next index.
fn observe_self(s: &State, i: usize, o: &mut [f32]) -> usize {
    let [px, py] = s.pos[i];
    o[0] = s.vel[i][0];
    o[1] = s.vel[i][1];
    o[2] = px;
    o[3] = py;
    for (n, &l) in OBSTACLES.iter().enumerate() {
        o[4 + 2 * n] = s.pos[l][0] - px;
        o[5 + 2 * n] = s.pos[l][1] - py;
    }
    8
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn evader_runs_from_a_lone_chaser_and_turns_at_the_wall() {
        let w = Tag::world();
        let mut s = State::default();
        s.pos = [[-0.3, 0.0], [-5.0, 5.0], [-5.0, -5.0], [0.0, 0.0], [5.0, 5.0], [5.0, -5.0]];
        // chaser to the left (others far away): run right (+x)
        assert_eq!(evader_move(&w, &s), 2);
        // pinned against the right wall with the chaser behind: slide along the wall
        s.pos[3] = [0.98, 0.05];
        s.pos[0] = [0.7, 0.0];
        assert_eq!(evader_move(&w, &s), 4);
    }
}
