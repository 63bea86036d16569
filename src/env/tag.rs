//! simple_tag (`MPE_simple_tag_v3`): 3 slower adversaries chase a faster prey among
//! 2 obstacles.
//!
//! Three forms share this file:
//! - `tag-raw`, JaxMARL's 4-agent game, the prey controlled like any agent;
//! - `tag`, a cooperative game: the 3 adversaries are controlled and the prey follows
//!   [`evader_move`], a deterministic scripted policy inside the env (needs no file);
//! - `tag-paper`, the paper's cooperative game: the prey is the reference code's
//!   learned GRU policy ([`super::prey`]), which samples its moves; its weights are
//!   imported by the user (`mpeds prey import`), not shipped.

use super::prey::{PreyNet, PREY_INPUT};
use super::scene::{Entity, EntityKind, Scene, ADVERSARY_COLOUR, AGENT_COLOUR, OBS_COLOUR};
use super::world::{bound, dist, move_direction, State, World};
use super::{EnvKind, EnvSpec, RelativePositions, Scenario, TeamReturn};
use std::sync::Arc;

const ADVERSARIES: usize = 3;
const PREY: usize = 3;
const OBSTACLES: [usize; 2] = [4, 5];
const HIT_REWARD: f32 = 10.0;

pub struct Tag {
    spec: EnvSpec,
    world: World,
    prey: Prey,
}

/// Who moves the prey.
#[derive(Clone)]
pub enum Prey {
    /// The caller, as a fourth action (`tag-raw`).
    Controlled,
    /// [`evader_move`] (`tag`).
    Scripted,
    /// A learned policy with memory, run by the batch stepper, which passes its move
    /// as a fourth action (`tag-paper`); `None` until a prey is imported.
    Learned(Option<Arc<PreyNet>>),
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
            spec: EnvSpec::builtin(
                EnvKind::TagRaw,
                "MPE_simple_tag_v3",
                &["adversary_0", "adversary_1", "adversary_2", "agent_0"],
                vec![16, 16, 16, 14],
                5,
                TeamReturn::MeanOverFirst(ADVERSARIES),
                RelativePositions { from: 4, count: 5 },
                "JaxMARL's 4-agent tag: 3 adversaries and the prey, all controlled",
            ),
            world: Self::world(),
            prey: Prey::Controlled,
        }
    }

    /// Cooperative tag: 3 adversaries against the scripted evader.
    pub fn cooperative() -> Tag {
        Self::controlling_adversaries(
            EnvKind::Tag,
            "cooperative tag: 3 adversaries chase a scripted evader (+10 per hit)",
            Prey::Scripted,
        )
    }

    /// The paper's cooperative form: 3 adversaries against its learned prey (`None`:
    /// not imported yet; such an env describes itself but cannot step).
    pub fn paper(prey: Option<Arc<PreyNet>>) -> Tag {
        Self::controlling_adversaries(
            EnvKind::TagPaper,
            "cooperative tag: 3 adversaries chase the paper's learned prey (+10 per hit; needs `mpeds prey import`)",
            Prey::Learned(prey),
        )
    }

    /// A form in which only the adversaries are controlled.
    fn controlling_adversaries(kind: EnvKind, summary: &str, prey: Prey) -> Tag {
        Tag {
            spec: EnvSpec::builtin(
                kind,
                "MPE_simple_tag_v3",
                &["adversary_0", "adversary_1", "adversary_2"],
                vec![16; ADVERSARIES],
                5,
                TeamReturn::MeanOverAgents,
                RelativePositions { from: 4, count: 5 },
                summary,
            ),
            world: Self::world(),
            prey,
        }
    }
}

/// The prey's own observation (JaxMARL's `agent_0`: own velocity and position,
/// obstacles, then the adversaries relative to it; 14 values), zero-padded to 16 as
/// the reference code's wrapper feeds it.
pub fn prey_observation(s: &State) -> [f32; PREY_INPUT] {
    let mut o = [0.0f32; PREY_INPUT];
    let mut k = observe_self(s, PREY, &mut o);
    for a in 0..ADVERSARIES {
        o[k] = s.pos[a][0] - s.pos[PREY][0];
        o[k + 1] = s.pos[a][1] - s.pos[PREY][1];
        k += 2;
    }
    o
}

/// How far ahead the evader looks, in steps (0.3 s).
const LOOKAHEAD: usize = 3;
/// Distance within which the evader notices an adversary.
const SENSING_RANGE: f32 = 0.3;
/// Weight of the boundary penalty against the threat of the chasers.
const WALL_WEIGHT: f32 = 10.0;
/// Gap (beyond touching) below which an obstacle counts as in the way.
const OBSTACLE_CLEARANCE: f32 = 0.05;

/// The scripted evader's move (0..5): a greedy look-ahead, a pure function of the state.
///
/// For each of the 5 moves it predicts where holding that move for 3 steps takes the
/// prey (the env's damping and acceleration in closed form; contacts and the speed
/// cap ignored) and where the adversaries will be if they keep their velocity, then
/// scores the spot:
/// − 1 / max(gap, 0.01) for the nearest adversary there (gap = distance − both
///   radii: flee the nearest chaser; two chasers can therefore trap it)
/// − 10 · (bound(|x|) + bound(|y|))    (the env's own boundary penalty: stay inside)
/// − 20 · Σ_obstacles overlap with a 0.05 clearance (steer off obstacles).
/// The chaser term counts only while some adversary is within 0.3 of the prey (its
/// sensing range): unaware, it minds only walls and obstacles, so it mostly stands
/// still. It takes the best-scoring move, the lowest index on ties. Cornered, it
/// slides along the wall away from the chasers.
pub fn evader_move(w: &World, s: &State) -> u8 {
    let horizon = LOOKAHEAD as f32 * w.dt;
    let chasers: [[f32; 2]; ADVERSARIES] = std::array::from_fn(|a| {
        [
            s.pos[a][0] + s.vel[a][0] * horizon,
            s.pos[a][1] + s.vel[a][1] * horizon,
        ]
    });
    // Holding force u for 3 steps from (p, v), with keep = 1 − damping and
    // dv = u·dt/mass: p₃ = p + dt·(1 + keep + keep²)·v + dt·(2 + keep)·dv.
    let keep = 1.0 - w.damping;
    let drift = w.dt * (1.0 + keep + keep * keep);
    let push = w.dt * (2.0 + keep) * w.accel[PREY] * w.dt / w.mass[PREY];
    let (p, v) = (s.pos[PREY], s.vel[PREY]);
    let base = [p[0] + drift * v[0], p[1] + drift * v[1]];
    let r_prey = w.radius[PREY];
    // It notices chasers only within its sensing range; unaware, it only minds
    // walls and obstacles (and so mostly stands still).
    let aware = (0..ADVERSARIES).any(|a| dist(p, s.pos[a]) < SENSING_RANGE);
    let mut best = (0u8, f32::NEG_INFINITY);
    for m in 0..5u8 {
        let [ux, uy] = move_direction(m);
        let q = [base[0] + push * ux, base[1] + push * uy];
        let mut score = -WALL_WEIGHT * (bound(q[0].abs()) + bound(q[1].abs()));
        let mut nearest = f32::INFINITY;
        for (a, c) in chasers.iter().enumerate() {
            nearest = nearest.min(dist(q, *c) - w.radius[a] - r_prey);
        }
        if aware {
            score -= 1.0 / nearest.max(0.01);
        }
        for o in OBSTACLES {
            let reach = w.radius[o] + r_prey + OBSTACLE_CLEARANCE;
            let (dx, dy) = (q[0] - s.pos[o][0], q[1] - s.pos[o][1]);
            let d2 = dx * dx + dy * dy;
            if d2 < reach * reach {
                score -= 20.0 * (reach - d2.sqrt());
            }
        }
        if score > best.1 {
            best = (m, score);
        }
    }
    best.0
}

impl Scenario for Tag {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn world(&self) -> &World {
        &self.world
    }

    fn learned_prey(&self) -> Option<Option<&PreyNet>> {
        match &self.prey {
            Prey::Learned(net) => Some(net.as_deref()),
            _ => None,
        }
    }

    fn prey_input(&self, s: &State) -> [f32; PREY_INPUT] {
        prey_observation(s)
    }

    fn step(&self, s: &mut State, actions: &[u8], rewards: &mut [f32]) {
        let mut moves = [0u8; 4];
        moves[..ADVERSARIES].copy_from_slice(&actions[..ADVERSARIES]);
        // The scripted prey decides on the state before the step, as a policy would.
        moves[PREY] = match self.prey {
            Prey::Scripted => evader_move(&self.world, s),
            Prey::Controlled | Prey::Learned(_) => actions[PREY],
        };
        self.world.step(s, &moves, &[]);
        let hits = (0..ADVERSARIES)
            .filter(|&a| self.world.is_collision(s, PREY, a))
            .count() as f32;
        rewards[..ADVERSARIES].fill(HIT_REWARD * hits);
        if matches!(self.prey, Prey::Controlled) {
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
        if matches!(self.prey, Prey::Controlled) {
            obs[48..62].copy_from_slice(&prey_observation(s)[..14]);
        }
    }

    fn scene(&self, obs: &[f32]) -> Scene {
        self.decode(obs)
    }
}

impl Tag {
    /// The scene of either form: adversary 0's observation alone places everything
    /// (own position; obstacles, the other adversaries and the prey relative to it).
    fn decode(&self, obs: &[f32]) -> Scene {
        let o = &obs[..16];
        let me = [o[2], o[3]];
        let at = |k: usize| [me[0] + o[k], me[1] + o[k + 1]];
        // Positions in entity order: adversaries 0..3, the prey, the obstacles.
        let pos = [me, at(8), at(10), at(12), at(4), at(6)];
        let entities = pos
            .iter()
            .enumerate()
            .map(|(e, &p)| {
                let (kind, colour) = match e {
                    e if e < ADVERSARIES => (EntityKind::Adversary, ADVERSARY_COLOUR),
                    PREY => (EntityKind::Prey, AGENT_COLOUR),
                    _ => (EntityKind::Obstacle, OBS_COLOUR),
                };
                Entity {
                    kind,
                    pos: p,
                    radius: self.world.radius[e],
                    colour,
                }
            })
            .collect();
        Scene {
            entities,
            ..Scene::default()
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
    use super::super::scene::tests::{assert_near, random_states, scene_of};
    use super::*;

    #[test]
    fn the_scene_holds_the_states_positions() {
        for sc in [Tag::cooperative(), Tag::raw()] {
            for s in random_states(&sc, 11) {
                let scene = scene_of(&sc, &s);
                assert_eq!(scene.entities.len(), 6);
                for (e, ent) in scene.entities.iter().enumerate() {
                    assert_near(ent.pos, s.pos[e], &format!("{} entity {e}", sc.spec.name));
                    assert_eq!(ent.radius, sc.world.radius[e]);
                }
                assert_eq!(scene.entities[PREY].kind, EntityKind::Prey);
                assert_eq!(scene.entities[4].kind, EntityKind::Obstacle);
            }
        }
    }

    #[test]
    fn evader_runs_from_a_near_chaser_and_slides_along_the_wall() {
        let w = Tag::world();
        let mut s = State::default();
        s.pos[..6].copy_from_slice(&[
            [-0.25, 0.0],
            [-5.0, 5.0],
            [-5.0, -5.0],
            [0.0, 0.0],
            [5.0, 5.0],
            [5.0, -5.0],
        ]);
        // chaser close on the left (others far away): run right (+x)
        assert_eq!(evader_move(&w, &s), 2);
        // the same chaser beyond the sensing range goes unnoticed: stand still
        s.pos[0] = [-0.5, 0.0];
        assert_eq!(evader_move(&w, &s), 0);
        // pinned against the right wall with the chaser behind: slide along the wall
        s.pos[3] = [0.98, 0.05];
        s.pos[0] = [0.75, 0.0];
        assert_eq!(evader_move(&w, &s), 4);
    }
}
