//! The physics every MPE scenario shares: entities, contact forces, integration, comm.
//!
//! Follows JaxMARL 0.2.0's `SimpleMPE.step_env` operation by operation in f32
//! (docs/mpe.md §2.4), because the conformance tests compare against its
//! recordings to 1e-5.

/// Entities in the largest scenario (spread:8: 16).
pub const MAX_ENTITIES: usize = 16;
/// Agents in the largest scenario (spread:8: 8).
pub const MAX_AGENTS: usize = 8;
/// Transitions per episode: JaxMARL tests `step >= max_steps (25)` before incrementing.
pub const EPISODE_LEN: usize = 26;

/// The full simulator state of one environment; plain data, `Copy`, no heap.
///
/// Kept per environment (an array of small structs) rather than as one array per field
/// across the batch: a step reads and writes one env's entities together (the first
/// 6 entities, all the paper's envs have, in 100 bytes; spread:8's 16 in 280).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct State {
    /// Positions, agents first, then landmarks.
    pub pos: [[f32; 2]; MAX_ENTITIES],
    pub vel: [[f32; 2]; MAX_ENTITIES],
    /// Each agent's current utterance: `Some(w)` is the one-hot vector of word `w`,
    /// `None` the all-zero vector (silent agents, and every agent at reset).
    pub word: [Option<u8>; MAX_AGENTS],
    /// simple_reference only: `goal[j]` is the landmark agent j must reach.
    pub goal: [u8; 2],
    /// Transitions taken so far.
    pub step: u32,
    pub done: bool,
}

/// The constant parameters of one scenario's world (JaxMARL's per-entity arrays).
#[derive(Clone, Debug)]
pub struct World {
    pub num_agents: usize,
    pub num_entities: usize,
    pub radius: [f32; MAX_ENTITIES],
    pub mass: [f32; MAX_ENTITIES],
    /// Negative means no limit (JaxMARL's −1).
    pub max_speed: [f32; MAX_ENTITIES],
    pub movable: [bool; MAX_ENTITIES],
    pub collide: [bool; MAX_ENTITIES],
    pub accel: [f32; MAX_AGENTS],
    pub silent: [bool; MAX_AGENTS],
    pub dim_c: usize,
    pub dt: f32,
    pub damping: f32,
    pub contact_force: f32,
    pub contact_margin: f32,
    pub max_steps: u32,
    /// The colliding pairs (a < b), with the squared distance beyond which the contact
    /// force is exactly 0.0 in f32; computed once so a step skips far pairs without a sqrt.
    pairs: Vec<ContactPair>,
}

#[derive(Clone, Copy, Debug)]
struct ContactPair {
    a: usize,
    b: usize,
    dist_min: f32,
    zero_beyond_sq: f32,
}

impl World {
    /// A world with JaxMARL's defaults (docs/mpe.md §2.2); scenarios override fields.
    pub fn new(num_agents: usize, num_landmarks: usize) -> World {
        let num_entities = num_agents + num_landmarks;
        assert!(num_agents <= MAX_AGENTS && num_entities <= MAX_ENTITIES);
        let mut w = World {
            num_agents,
            num_entities,
            radius: [0.0; MAX_ENTITIES],
            mass: [1.0; MAX_ENTITIES],
            max_speed: [0.0; MAX_ENTITIES],
            movable: [false; MAX_ENTITIES],
            collide: [false; MAX_ENTITIES],
            accel: [5.0; MAX_AGENTS],
            silent: [true; MAX_AGENTS],
            dim_c: 2,
            dt: 0.1,
            damping: 0.25,
            contact_force: 100.0,
            contact_margin: 0.001,
            max_steps: 25,
            pairs: Vec::new(),
        };
        for e in 0..num_entities {
            let agent = e < num_agents;
            w.radius[e] = if agent { 0.15 } else { 0.2 };
            w.max_speed[e] = if agent { -1.0 } else { 0.0 };
            w.movable[e] = agent;
        }
        w
    }

    /// Must be called after the scenario has set radius/collide.
    pub fn finish(mut self) -> World {
        self.pairs.clear();
        for a in 0..self.num_entities {
            for b in a + 1..self.num_entities {
                if self.collide[a] && self.collide[b] {
                    let dist_min = self.radius[a] + self.radius[b];
                    // softplus(x) underflows to exactly 0.0 in f32 once x < −104, i.e. once
                    // the gap exceeds 104·margin; 110·margin leaves room for rounding.
                    let zero_beyond = dist_min + 110.0 * self.contact_margin;
                    self.pairs.push(ContactPair {
                        a,
                        b,
                        dist_min,
                        zero_beyond_sq: zero_beyond * zero_beyond,
                    });
                }
            }
        }
        self
    }

    /// JaxMARL's `is_collision`: strict overlap of two colliding, distinct entities.
    #[inline]
    pub fn is_collision(&self, s: &State, a: usize, b: usize) -> bool {
        a != b
            && self.collide[a]
            && self.collide[b]
            && dist(s.pos[a], s.pos[b]) < self.radius[a] + self.radius[b]
    }

    /// One transition (docs/mpe.md §2.4, steps 1–5) for all agents. `moves[i]` ∈ 0..5 is
    /// agent i's movement index; `words[i]` its utterance (ignored for silent agents).
    #[inline]
    pub fn step(&self, s: &mut State, moves: &[u8], words: &[Option<u8>]) {
        // The force scratch as small as the scenario allows: the paper's envs (at most
        // 6 entities) zero no more of it than before spread:8 grew the state.
        if self.num_entities <= 6 {
            self.step_with::<6>(s, moves, words)
        } else {
            self.step_with::<MAX_ENTITIES>(s, moves, words)
        }
    }

    #[inline(always)]
    fn step_with<const E: usize>(&self, s: &mut State, moves: &[u8], words: &[Option<u8>]) {
        let mut force = [[0.0f32; 2]; E];
        let k = self.contact_margin;
        for p in &self.pairs {
            let dx = s.pos[p.a][0] - s.pos[p.b][0];
            let dy = s.pos[p.a][1] - s.pos[p.b][1];
            let d2 = dx * dx + dy * dy;
            if d2 > p.zero_beyond_sq {
                continue;
            }
            let d = d2.sqrt();
            // Guard (documented): JaxMARL yields NaN for two bodies at the same point.
            if d == 0.0 {
                continue;
            }
            let penetration = k * softplus(-(d - p.dist_min) / k);
            let fx = self.contact_force * dx / d * penetration;
            let fy = self.contact_force * dy / d * penetration;
            if self.movable[p.a] {
                force[p.a][0] += fx;
                force[p.a][1] += fy;
            }
            if self.movable[p.b] {
                force[p.b][0] -= fx;
                force[p.b][1] -= fy;
            }
        }
        for (i, &m) in moves.iter().enumerate().take(self.num_agents) {
            if self.movable[i] {
                let [ux, uy] = move_direction(m);
                force[i][0] += ux * self.accel[i];
                force[i][1] += uy * self.accel[i];
            }
        }
        let keep = 1.0 - self.damping;
        for e in 0..self.num_entities {
            // Immovable entities keep zero velocity and their position exactly.
            if !self.movable[e] {
                continue;
            }
            let [vx, vy] = s.vel[e];
            s.pos[e][0] += vx * self.dt;
            s.pos[e][1] += vy * self.dt;
            let mut v = [vx * keep, vy * keep];
            v[0] += force[e][0] / self.mass[e] * self.dt;
            v[1] += force[e][1] / self.mass[e] * self.dt;
            let cap = self.max_speed[e];
            if cap >= 0.0 {
                let speed = (v[0] * v[0] + v[1] * v[1]).sqrt();
                if speed > cap {
                    v = [v[0] / speed * cap, v[1] / speed * cap];
                }
            }
            s.vel[e] = v;
        }
        for i in 0..self.num_agents {
            s.word[i] = if self.silent[i] {
                None
            } else {
                words.get(i).copied().flatten()
            };
        }
        s.done = s.step >= self.max_steps;
        s.step += 1;
    }

    /// The comm vector of `agent` as JaxMARL stores it (`dim_c` floats).
    pub fn comm_vector(&self, s: &State, agent: usize, out: &mut [f32]) {
        out[..self.dim_c].fill(0.0);
        if let Some(w) = s.word[agent] {
            out[w as usize] = 1.0;
        }
    }

    /// JaxMARL's base reset: agents and landmarks uniform in [−1, 1)², at rest, silent.
    pub fn uniform_reset(&self, rng: &mut crate::rng::Rng) -> State {
        let mut s = State::default();
        for e in 0..self.num_entities {
            s.pos[e] = [rng.uniform_f32(-1.0, 1.0), rng.uniform_f32(-1.0, 1.0)];
        }
        s
    }

    /// Rebuild a state from recorded arrays (a JaxMARL recording, a replay), checking
    /// shapes and that every comm vector is zero or one-hot, which is all this world
    /// can produce.
    pub fn state_from_arrays(
        &self,
        pos: &[[f32; 2]],
        vel: &[[f32; 2]],
        comm: &[Vec<f32>],
        goal: Option<[u8; 2]>,
        step: u32,
        done: bool,
    ) -> Result<State, String> {
        if pos.len() != self.num_entities || vel.len() != self.num_entities {
            return Err(format!(
                "expected {} entities in p_pos/p_vel, found {}/{}",
                self.num_entities,
                pos.len(),
                vel.len()
            ));
        }
        if comm.len() != self.num_agents {
            return Err(format!(
                "expected {} comm rows, found {}",
                self.num_agents,
                comm.len()
            ));
        }
        let mut s = State {
            step,
            done,
            goal: goal.unwrap_or([0, 0]),
            ..State::default()
        };
        s.pos[..self.num_entities].copy_from_slice(pos);
        s.vel[..self.num_entities].copy_from_slice(vel);
        for (i, c) in comm.iter().enumerate() {
            if c.len() != self.dim_c {
                return Err(format!(
                    "expected comm of length {}, found {}",
                    self.dim_c,
                    c.len()
                ));
            }
            let ones: Vec<usize> = (0..c.len()).filter(|&j| c[j] != 0.0).collect();
            s.word[i] = match ones.as_slice() {
                [] => None,
                [w] if c[*w] == 1.0 => Some(*w as u8),
                _ => {
                    return Err(format!(
                        "comm of agent {i} is neither zero nor one-hot: {c:?}"
                    ))
                }
            };
        }
        Ok(s)
    }
}

/// Movement index → unit direction (docs/mpe.md §2.3; JaxMARL's README order is wrong).
#[inline]
pub fn move_direction(m: u8) -> [f32; 2] {
    match m {
        1 => [-1.0, 0.0],
        2 => [1.0, 0.0],
        3 => [0.0, -1.0],
        4 => [0.0, 1.0],
        _ => [0.0, 0.0],
    }
}

/// log(1 + eˣ) as JAX's `logaddexp(0, x)` computes it.
#[inline]
pub fn softplus(x: f32) -> f32 {
    x.max(0.0) + (-x.abs()).exp().ln_1p()
}

#[inline]
pub fn dist(a: [f32; 2], b: [f32; 2]) -> f32 {
    let dx = a[0] - b[0];
    let dy = a[1] - b[1];
    (dx * dx + dy * dy).sqrt()
}

/// JaxMARL's boundary penalty on one |coordinate| (tag's prey, world-comm's good
/// agents): nothing inside 0.9, linear to 1, then exponential, capped at 10.
pub fn bound(x: f32) -> f32 {
    if x < 0.9 {
        0.0
    } else if x < 1.0 {
        (x - 0.9) * 10.0
    } else {
        (2.0 * x - 2.0).exp().min(10.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn far_pairs_skipped_only_where_the_force_is_exactly_zero() {
        let k = 0.001f32;
        // At the skip threshold the exact formula already gives 0.0 in f32.
        assert_eq!(k * softplus(-110.0), 0.0);
        assert!(k * softplus(-90.0) > 0.0);
    }

    #[test]
    fn holding_a_direction_settles_at_terminal_speed_two() {
        let w = World::new(1, 0).finish();
        let mut s = State::default();
        for _ in 0..200 {
            s.step = 0;
            w.step(&mut s, &[2], &[None]);
        }
        assert!((s.vel[0][0] - 2.0).abs() < 1e-4, "{:?}", s.vel[0]);
    }
}
