//! What a person sees of one step: each entity's position, size, colour and kind,
//! decoded from the controlled agents' observations alone (the steps table holds
//! observations, not simulator states). Each scenario decodes its own layout
//! ([`super::Scenario::scene`]); the labelling page draws the result.

/// JaxMARL's colours (`default_params.py`): good agents, adversaries, grey landmarks.
pub const AGENT_COLOUR: [u8; 3] = [115, 243, 115];
pub const ADVERSARY_COLOUR: [u8; 3] = [243, 115, 115];
pub const OBS_COLOUR: [u8; 3] = [64, 64, 64];

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EntityKind {
    Agent,
    Adversary,
    Prey,
    Landmark,
    Obstacle,
}

impl EntityKind {
    pub fn name(self) -> &'static str {
        match self {
            EntityKind::Agent => "agent",
            EntityKind::Adversary => "adversary",
            EntityKind::Prey => "prey",
            EntityKind::Landmark => "landmark",
            EntityKind::Obstacle => "obstacle",
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Entity {
    pub kind: EntityKind,
    pub pos: [f32; 2],
    pub radius: f32,
    pub colour: [u8; 3],
}

/// One step as drawn. Entities are in the simulator's order (agents, then landmarks).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Scene {
    pub entities: Vec<Entity>,
    /// reference: each agent's current word (None before it has spoken).
    pub words: Vec<Option<u8>>,
    /// reference: the landmark each agent must reach.
    pub goals: Vec<u8>,
}

/// A steps-table row (`[agent][k]` padded to the widest agent's `obs_dim`) as the
/// concatenated observation [`super::Scenario::observe`] writes.
pub fn unpad(row: &[f32], obs_dims: &[usize], obs_dim: usize) -> Vec<f32> {
    obs_dims
        .iter()
        .enumerate()
        .flat_map(|(i, &d)| &row[i * obs_dim..i * obs_dim + d])
        .copied()
        .collect()
}

/// The index of the largest value (a one-hot or a colour code), None if all are zero.
pub(crate) fn hot(v: &[f32]) -> Option<usize> {
    let (i, &m) = v.iter().enumerate().max_by(|x, y| x.1.total_cmp(y.1))?;
    (m > 0.0).then_some(i)
}

/// Positions in the frame whose origin is the landmarks' centroid, for scenarios that
/// observe no absolute position (landmarks never move, so the frame is fixed).
/// `landmarks_seen[i]` is agent i's observation of every landmark's offset from
/// itself (x, y per landmark). Returns the agents' and the landmarks' positions.
pub fn landmark_frame(landmarks_seen: &[&[f32]]) -> (Vec<[f32; 2]>, Vec<[f32; 2]>) {
    let centroid = |o: &[f32]| {
        let n = (o.len() / 2) as f32;
        let (x, y) = o
            .chunks_exact(2)
            .fold((0.0, 0.0), |(x, y), p| (x + p[0], y + p[1]));
        [x / n, y / n]
    };
    let agents = landmarks_seen
        .iter()
        .map(|o| {
            let c = centroid(o);
            [-c[0], -c[1]]
        })
        .collect();
    let first = landmarks_seen[0];
    let c = centroid(first);
    let landmarks = first
        .chunks_exact(2)
        .map(|p| [p[0] - c[0], p[1] - c[1]])
        .collect();
    (agents, landmarks)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::super::{Scenario, State};
    use crate::rng::Rng;

    /// States along a random-action episode, for the per-scenario decoding tests.
    pub fn random_states(sc: &dyn Scenario, seed: u64) -> Vec<State> {
        let mut rng = Rng::new(seed);
        let mut s = sc.reset(&mut rng);
        let n = sc.spec().num_agents();
        let mut rewards = vec![0.0; n];
        let mut out = vec![s];
        for _ in 0..25 {
            let actions: Vec<u8> = (0..n)
                .map(|i| rng.below(sc.spec().actions[i] as u32) as u8)
                .collect();
            sc.step(&mut s, &actions, &mut rewards);
            out.push(s);
        }
        out
    }

    pub fn scene_of(sc: &dyn Scenario, s: &State) -> super::Scene {
        let mut obs = vec![0.0; sc.spec().obs_len()];
        sc.observe(s, &mut obs);
        sc.scene(&obs)
    }

    pub fn assert_near(got: [f32; 2], want: [f32; 2], what: &str) {
        let err = (got[0] - want[0]).abs().max((got[1] - want[1]).abs());
        assert!(err < 1e-5, "{what}: decoded {got:?}, state {want:?}");
    }

    /// The scene of every state along random episodes holds the state's positions in
    /// the landmarks' frame ([`super::landmark_frame`]).
    pub fn assert_scene_in_landmark_frame(sc: &dyn Scenario, agents: usize) {
        assert_scene_in_landmark_frame_but(sc, agents, &[]);
    }

    /// As [`assert_scene_in_landmark_frame`], except the entities in `unobserved`,
    /// whose positions no observation holds (speaker-listener's speaker).
    pub fn assert_scene_in_landmark_frame_but(
        sc: &dyn Scenario,
        agents: usize,
        unobserved: &[usize],
    ) {
        for seed in 0..5 {
            for s in random_states(sc, seed) {
                let scene = scene_of(sc, &s);
                let n = sc.world().num_entities;
                assert_eq!(scene.entities.len(), n);
                let mut c = [0.0f32; 2];
                for l in agents..n {
                    c[0] += s.pos[l][0] / (n - agents) as f32;
                    c[1] += s.pos[l][1] / (n - agents) as f32;
                }
                for (e, ent) in scene.entities.iter().enumerate() {
                    assert_eq!(ent.radius, sc.world().radius[e]);
                    if unobserved.contains(&e) {
                        continue;
                    }
                    let want = [s.pos[e][0] - c[0], s.pos[e][1] - c[1]];
                    assert_near(ent.pos, want, &format!("entity {e}"));
                }
            }
        }
    }

    #[test]
    fn unpad_drops_the_padding() {
        let row = [1.0, 2.0, 3.0, 4.0, 5.0, 0.0];
        assert_eq!(
            super::unpad(&row, &[3, 2], 3),
            vec![1.0, 2.0, 3.0, 4.0, 5.0]
        );
        assert_eq!(super::hot(&[0.25, 0.75, 0.25]), Some(1));
        assert_eq!(super::hot(&[0.0, 0.0]), None);
    }
}
