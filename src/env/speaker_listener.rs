//! simple_speaker_listener (`MPE_simple_speaker_listener_v4`): a speaker who cannot
//! move sees the goal landmark's colour and says one of 3 words; a silent listener
//! hears the word and must reach the goal. Cooperative: both get −(squared distance
//! of the listener to the goal). Heterogeneous actions: the speaker's 3 are words,
//! the listener's 5 moves (§2.3).

use super::scene::{landmark_frame, Entity, EntityKind, Scene, ADVERSARY_COLOUR, AGENT_COLOUR};
use super::world::{State, World};
use super::{EnvKind, EnvSpec, RelativePositions, Scenario, TeamReturn};
use crate::rng::Rng;

const SPEAKER: usize = 0;
const LISTENER: usize = 1;
const AGENTS: usize = 2;
const LANDMARKS: usize = 3;
const WORDS: usize = 3;
const SPEAKER_OBS: usize = 3;
const LISTENER_OBS: usize = 11;
/// JaxMARL's OBS_COLOURS for this scenario's landmarks.
const LANDMARK_COLOURS: [[u8; 3]; LANDMARKS] = [[166, 38, 38], [38, 166, 38], [38, 38, 166]];
/// Where the scene draws the speaker: nothing observes its position (it never moves).
const SPEAKER_AT: [f32; 2] = [-1.2, 1.2];

pub struct SpeakerListener {
    spec: EnvSpec,
    world: World,
}

impl SpeakerListener {
    pub fn new() -> SpeakerListener {
        let mut world = World::new(AGENTS, LANDMARKS);
        for a in 0..AGENTS {
            world.radius[a] = 0.075;
        }
        for l in AGENTS..AGENTS + LANDMARKS {
            world.radius[l] = 0.04;
        }
        world.movable[SPEAKER] = false;
        world.silent[SPEAKER] = false;
        world.dim_c = WORDS;
        let mut spec = EnvSpec::builtin(
            EnvKind::SpeakerListener,
            "MPE_simple_speaker_listener_v4",
            &["speaker_0", "listener_0"],
            vec![SPEAKER_OBS, LISTENER_OBS],
            5,
            TeamReturn::MeanOverAgents,
            // The listener's landmarks; the speaker's slots are its padding.
            RelativePositions { from: 2, count: 3 },
            "a speaker names the goal landmark in 3 words; a listener reaches it",
        );
        spec.actions = vec![WORDS, 5];
        SpeakerListener {
            spec,
            world: world.finish(),
        }
    }
}

impl Default for SpeakerListener {
    fn default() -> Self {
        Self::new()
    }
}

impl Scenario for SpeakerListener {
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

    /// `actions`: the speaker's word (0..3), the listener's move (0..5).
    fn step(&self, s: &mut State, actions: &[u8], rewards: &mut [f32]) {
        self.world
            .step(s, &[0, actions[LISTENER]], &[Some(actions[SPEAKER]), None]);
        let goal = AGENTS + s.goal[0] as usize;
        let dx = s.pos[LISTENER][0] - s.pos[goal][0];
        let dy = s.pos[LISTENER][1] - s.pos[goal][1];
        let r = -(dx * dx + dy * dy);
        rewards[SPEAKER] = r;
        rewards[LISTENER] = r;
    }

    fn observe(&self, s: &State, obs: &mut [f32]) {
        let (speaker, listener) = obs.split_at_mut(SPEAKER_OBS);
        // speaker: the goal's colour code, 0.65 at the goal and 0.15 elsewhere
        speaker.fill(0.15);
        speaker[s.goal[0] as usize] = 0.65;
        // listener: own velocity, the landmarks relative to it, the speaker's word
        listener[0..2].copy_from_slice(&s.vel[LISTENER]);
        for l in 0..LANDMARKS {
            let p = s.pos[AGENTS + l];
            listener[2 + 2 * l] = p[0] - s.pos[LISTENER][0];
            listener[3 + 2 * l] = p[1] - s.pos[LISTENER][1];
        }
        self.world.comm_vector(s, SPEAKER, &mut listener[8..]);
    }

    fn scene(&self, obs: &[f32]) -> Scene {
        let (speaker, listener) = obs.split_at(SPEAKER_OBS);
        let (agents, landmarks) = landmark_frame(&[&listener[2..8]]);
        let r = &self.world.radius;
        let mut entities = vec![
            Entity {
                kind: EntityKind::Agent,
                pos: SPEAKER_AT,
                radius: r[SPEAKER],
                colour: ADVERSARY_COLOUR,
            },
            Entity {
                kind: EntityKind::Agent,
                pos: agents[0],
                radius: r[LISTENER],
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
        let goal = super::scene::hot(speaker).unwrap_or(0) as u8;
        let word = super::scene::hot(&listener[8..]).map(|w| w as u8);
        Scene {
            entities,
            words: vec![word, None],
            goals: vec![goal],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::scene::tests::{assert_scene_in_landmark_frame_but, random_states, scene_of};
    use super::*;

    #[test]
    fn the_scene_holds_the_listeners_view_the_word_and_the_goal() {
        let sc = SpeakerListener::new();
        assert_scene_in_landmark_frame_but(&sc, AGENTS, &[SPEAKER]);
        for s in random_states(&sc, 3).into_iter().skip(1) {
            let scene = scene_of(&sc, &s);
            assert_eq!(scene.goals, vec![s.goal[0]]);
            assert_eq!(scene.words, vec![s.word[SPEAKER], None]);
        }
    }

    #[test]
    fn the_speaker_speaks_and_stays_put_the_listener_moves() {
        let sc = SpeakerListener::new();
        let mut s = sc.reset(&mut Rng::new(1));
        let start = s;
        let mut r = [0.0; AGENTS];
        sc.step(&mut s, &[2, 2], &mut r);
        sc.step(&mut s, &[1, 2], &mut r);
        assert_eq!(s.pos[SPEAKER], start.pos[SPEAKER]);
        assert_eq!(s.word[..2], [Some(1), None]);
        assert!(s.pos[LISTENER][0] > start.pos[LISTENER][0]);
        assert_eq!(r[SPEAKER], r[LISTENER]);
        let mut obs = [0.0; SPEAKER_OBS + LISTENER_OBS];
        sc.observe(&s, &mut obs);
        assert_eq!(&obs[SPEAKER_OBS + 8..], &[0.0, 1.0, 0.0]);
    }
}
