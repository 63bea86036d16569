//! Scripted, observation-only policies: a competent but imperfect baseline for each
//! env, useful as a data source before any network is trained, and as a sanity
//! check that a learner beats something better than random.
//!
//! - spread, spread:N: agent i heads for landmark i (no coordination beyond the fixed
//!   assignment, no collision avoidance);
//! - reference: say the partner's goal (its colour is observed), walk toward the
//!   landmark the partner names;
//! - tag, tag-raw: adversaries head for the prey; tag-raw's prey runs from the
//!   nearest adversary and turns back before the boundary;
//! - simple: head for the landmark; push: the agent heads for its goal, the adversary
//!   marks the agent; adversary: both agents head for the goal, the adversary follows
//!   their midpoint; crypto: alice says the goal, bob and eve repeat her word;
//!   speaker-listener: the speaker says the goal's index, the listener heads for the
//!   landmark the word names;
//! - world-comm: the adversaries chase the nearest good agent they see (else the
//!   forest the leader names, else the nearest forest), the leader naming the forest
//!   that hides its quarry (word 1 + forest, 0 when in the open); the good agents head
//!   for the nearest food, and run from an adversary closer than 0.4.

use crate::env::EnvKind;
use crate::rng::Rng;

use super::Policy;

pub struct Heuristic {
    kind: EnvKind,
    agents: usize,
    obs_dim: usize,
}

impl Heuristic {
    pub fn new(kind: EnvKind) -> Self {
        let spec = kind.scenario().spec().clone();
        Heuristic {
            kind,
            agents: spec.num_agents(),
            obs_dim: spec.max_obs_dim(),
        }
    }
}

/// The move (0..5) that accelerates along the larger component of `(dx, dy)`,
/// braking with the velocity so agents settle instead of orbiting.
fn toward(dx: f32, dy: f32, vx: f32, vy: f32) -> u8 {
    // Aim at where we would stop: damping 0.25 and dt 0.1 coast v·dt/0.25 further.
    let (ax, ay) = (dx - 0.4 * vx, dy - 0.4 * vy);
    if ax.abs().max(ay.abs()) < 0.02 {
        0
    } else if ax.abs() > ay.abs() {
        if ax > 0.0 {
            2
        } else {
            1
        }
    } else if ay > 0.0 {
        4
    } else {
        3
    }
}

fn argmax(xs: &[f32]) -> Option<usize> {
    let (mut best, mut at) = (0.0f32, None);
    for (i, &x) in xs.iter().enumerate() {
        if x > best {
            best = x;
            at = Some(i);
        }
    }
    at
}

impl Policy for Heuristic {
    fn name(&self) -> String {
        "heuristic".into()
    }

    fn act(&mut self, obs: &[f32], _starts: &[bool], _rngs: &mut [Rng], out: &mut [u8]) {
        let d = self.obs_dim;
        for (env_obs, acts) in obs
            .chunks_exact(self.agents * d)
            .zip(out.chunks_exact_mut(self.agents))
        {
            for (i, a) in acts.iter_mut().enumerate() {
                let o = &env_obs[i * d..(i + 1) * d];
                *a = match self.kind {
                    // o = vel(2) pos(2) landmarks(6) ...: landmark i at o[4 + 2i]
                    k if k.is_spread() => toward(o[4 + 2 * i], o[5 + 2 * i], o[0], o[1]),
                    // o = vel(2) landmarks(6) partner-goal colour(3) partner comm(10)
                    EnvKind::Reference => {
                        let word = argmax(&o[8..11]).unwrap_or(0) as u8;
                        let mv = match argmax(&o[11..21]) {
                            Some(l) if l < 3 => toward(o[2 + 2 * l], o[3 + 2 * l], o[0], o[1]),
                            _ => 0,
                        };
                        mv + 5 * word
                    }
                    // o = vel(2) landmark(2)
                    EnvKind::Simple => toward(o[2], o[3], o[0], o[1]),
                    // adversary o = vel(2) landmarks(4) agent(2): mark the agent;
                    // agent o = vel(2) goal(2) ...: head for the goal
                    EnvKind::Push if i == 0 => toward(o[6], o[7], o[0], o[1]),
                    EnvKind::Push => toward(o[2], o[3], o[0], o[1]),
                    // adversary o = landmarks(4) agents(4), no velocity: follow the
                    // agents' midpoint; agents o = goal(2) ...: both head for the goal
                    EnvKind::Adversary if i == 0 => {
                        toward((o[4] + o[6]) / 2.0, (o[5] + o[7]) / 2.0, 0.0, 0.0)
                    }
                    EnvKind::Adversary => toward(o[0], o[1], 0.0, 0.0),
                    // alice o = goal colour(4) key(4): say the goal; bob o = key(4)
                    // alice's word(4) and eve o = alice's word(4): repeat alice
                    EnvKind::Crypto if i == 1 => argmax(&o[0..4]).unwrap_or(0) as u8,
                    EnvKind::Crypto if i == 2 => argmax(&o[4..8]).unwrap_or(0) as u8,
                    EnvKind::Crypto => argmax(&o[0..4]).unwrap_or(0) as u8,
                    // speaker o = goal colour(3): say the goal; listener o = vel(2)
                    // landmarks(6) word(3): head for the landmark named (wait for one)
                    EnvKind::SpeakerListener if i == 0 => argmax(&o[0..3]).unwrap_or(0) as u8,
                    EnvKind::SpeakerListener => match argmax(&o[8..11]) {
                        Some(l) => toward(o[2 + 2 * l], o[3 + 2 * l], o[0], o[1]),
                        None => 0,
                    },
                    EnvKind::WorldComm => world_comm(i, o),
                    // adversary o = vel(2) pos(2) obstacles(4) others(6, prey last) prey vel(2)
                    k if k.is_tag() && i < 3 => {
                        toward(o[12] + 0.2 * o[14], o[13] + 0.2 * o[15], 0.0, 0.0)
                    }
                    // tag-raw prey o = vel(2) pos(2) obstacles(4) adversaries(6)
                    _ => {
                        let nearest = (0..3)
                            .min_by(|&x, &y| {
                                let n = |k: usize| o[8 + 2 * k].hypot(o[9 + 2 * k]);
                                n(x).total_cmp(&n(y))
                            })
                            .unwrap_or(0);
                        // away from it, turning back inside before the 0.9 penalty line
                        let inward = |x: f32| {
                            if x.abs() > 0.7 {
                                -x.signum() * 4.0 * (x.abs() - 0.7)
                            } else {
                                0.0
                            }
                        };
                        let (dx, dy) = (-o[8 + 2 * nearest], -o[9 + 2 * nearest]);
                        let r = dx.hypot(dy).max(1e-3);
                        toward(dx / r + inward(o[2]), dy / r + inward(o[3]), 0.0, 0.0)
                    }
                };
            }
        }
    }
}

/// Away from the boundary: a push inward growing past |x| = 0.7, inside the 0.9 line
/// where the penalty starts.
fn inward(x: f32) -> f32 {
    if x.abs() > 0.7 {
        -x.signum() * 4.0 * (x.abs() - 0.7)
    } else {
        0.0
    }
}

/// world-comm's heuristic for agent `i` (docs/mpe.md §16). Adversary o = vel(2) pos(2)
/// landmarks(10: obstacle, food ×2, forest ×2) others(10, the good agents last)
/// good agents' vel(4) in-forest(2) leader's word(4); good agent o = vel(2) pos(2)
/// landmarks(10) others(10, the 4 adversaries first) in-forest(2) other's vel(2).
/// A hidden agent reads (0, 0).
fn world_comm(i: usize, o: &[f32]) -> u8 {
    let seen = |k: usize| o[k] != 0.0 || o[k + 1] != 0.0;
    let len = |k: usize| o[k].hypot(o[k + 1]);
    let nearest = |ks: &mut dyn Iterator<Item = usize>| {
        ks.filter(|&k| seen(k))
            .min_by(|&a, &b| len(a).total_cmp(&len(b)))
    };
    if i < 4 {
        // the good agents at others 3 and 4 (slots 20, 22), their velocities at 24, 26
        let target = nearest(&mut [20usize, 22].into_iter());
        let mv = match target {
            Some(k) => toward(o[k] + 0.2 * o[k + 4], o[k + 1] + 0.2 * o[k + 5], 0.0, 0.0),
            None => {
                let named = crate::env::scene::hot(&o[30..34]).filter(|&w| (1..=2).contains(&w));
                let forest = match named {
                    Some(w) => 10 + 2 * (w - 1),
                    None => nearest(&mut [10usize, 12].into_iter()).unwrap_or(10),
                };
                toward(o[forest], o[forest + 1], o[0], o[1])
            }
        };
        if i > 0 {
            return mv;
        }
        // the leader sees everyone: name the forest its quarry is in (radii 0.3 + 0.045)
        let word = target
            .and_then(|k| {
                (0..2).find(|&f| (o[k] - o[10 + 2 * f]).hypot(o[k + 1] - o[11 + 2 * f]) < 0.345)
            })
            .map_or(0, |f| f as u8 + 1);
        return mv + 5 * word;
    }
    // good agent: flee an adversary closer than 0.4, else head for the nearest food
    match nearest(&mut [14usize, 16, 18, 20].into_iter()).filter(|&k| len(k) < 0.4) {
        Some(k) => {
            let r = len(k).max(1e-3);
            toward(
                -o[k] / r + inward(o[2]),
                -o[k + 1] / r + inward(o[3]),
                0.0,
                0.0,
            )
        }
        None => {
            let food = if len(6) <= len(8) { 6 } else { 8 };
            toward(o[food], o[food + 1], o[0], o[1])
        }
    }
}
