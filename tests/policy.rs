//! The built-in policies (`random`, `heuristic`) and their composition (ε-noise,
//! unilateral, rollouts). The checkpoints shipped in datasets/policies/ are tested in
//! tests/shipped_policies.rs.

use mpeds::env::EnvKind;
use mpeds::policy::rollout::rollout;
use mpeds::policy::{builtin, EpsilonNoise, RandomPolicy, Unilateral};

fn mean_team_return(kind: EnvKind, policy: &mut dyn mpeds::policy::Policy) -> f32 {
    let spec = kind.scenario().spec().clone();
    let ep = rollout(kind, policy, 1, 0, 400);
    (0..ep.count)
        .map(|k| spec.team_return(&ep.agent_returns(k)))
        .sum::<f32>()
        / ep.count as f32
}

#[test]
fn heuristics_beat_random_in_every_env() {
    for kind in [
        EnvKind::Spread,
        EnvKind::Reference,
        EnvKind::Tag,
        EnvKind::SpeakerListener,
        EnvKind::WorldComm,
    ] {
        let h = mean_team_return(
            kind,
            builtin("heuristic", kind.scenario().spec())
                .unwrap()
                .unwrap()
                .as_mut(),
        );
        let r = mean_team_return(
            kind,
            builtin("random", kind.scenario().spec())
                .unwrap()
                .unwrap()
                .as_mut(),
        );
        println!("{kind}: heuristic {h:.2}, random {r:.2}");
        assert!(h > r + 1.0, "{kind}: heuristic {h} vs random {r}");
    }
}

#[test]
fn unilateral_swaps_exactly_one_agent() {
    let kind = EnvKind::Spread;
    let spec = kind.scenario().spec().clone();
    let main = rollout(
        kind,
        builtin("heuristic", kind.scenario().spec())
            .unwrap()
            .unwrap()
            .as_mut(),
        3,
        0,
        8,
    );
    let mut uni = Unilateral::new(
        builtin("heuristic", kind.scenario().spec())
            .unwrap()
            .unwrap(),
        Box::new(RandomPolicy::new(&spec)),
        1,
        &spec,
    );
    let mixed = rollout(kind, &mut uni, 3, 0, 8);
    // step 0 sees the same observations: agents 0 and 2 act as the main policy
    for b in 0..8 {
        let row = b * 26;
        assert_eq!(mixed.actions[row * 3], main.actions[row * 3]);
        assert_eq!(mixed.actions[row * 3 + 2], main.actions[row * 3 + 2]);
    }
    assert_ne!(mixed.actions, main.actions);
}

#[test]
fn epsilon_noise_replaces_about_epsilon_of_the_actions() {
    let kind = EnvKind::Reference; // 50 actions: a random draw rarely equals the greedy one
    let spec = kind.scenario().spec().clone();
    let clean = rollout(
        kind,
        builtin("heuristic", kind.scenario().spec())
            .unwrap()
            .unwrap()
            .as_mut(),
        5,
        0,
        500,
    );
    let mut noisy = EpsilonNoise::new(
        builtin("heuristic", kind.scenario().spec())
            .unwrap()
            .unwrap(),
        &spec,
        0.2,
        Some(0),
    );
    let ep = rollout(kind, &mut noisy, 5, 0, 500);
    // compare step 0 only (later steps diverge through the dynamics)
    let (mut changed, mut changed_exempt) = (0, 0);
    for b in 0..500 {
        let i = b * 26 * 2;
        changed_exempt += (ep.actions[i] != clean.actions[i]) as u32;
        changed += (ep.actions[i + 1] != clean.actions[i + 1]) as u32;
    }
    assert_eq!(changed_exempt, 0, "the exempt agent is never noised");
    assert!(
        (70..130).contains(&changed),
        "{changed} of 500 changed at ε = 0.2"
    );
    let mut zero = EpsilonNoise::new(
        builtin("heuristic", kind.scenario().spec())
            .unwrap()
            .unwrap(),
        &spec,
        0.0,
        None,
    );
    assert_eq!(
        rollout(kind, &mut zero, 5, 0, 50).actions,
        rollout(
            kind,
            builtin("heuristic", kind.scenario().spec())
                .unwrap()
                .unwrap()
                .as_mut(),
            5,
            0,
            50
        )
        .actions
    );
}

#[test]
fn rollouts_split_into_blocks_give_the_same_episodes() {
    let kind = EnvKind::Tag;
    let whole = rollout(
        kind,
        builtin("random", kind.scenario().spec())
            .unwrap()
            .unwrap()
            .as_mut(),
        9,
        0,
        10,
    );
    let tail = rollout(
        kind,
        builtin("random", kind.scenario().spec())
            .unwrap()
            .unwrap()
            .as_mut(),
        9,
        6,
        4,
    );
    let per = 26 * 3 * 16;
    assert_eq!(&whole.obs[6 * per..], &tail.obs[..]);
    assert_eq!(&whole.final_obs[6 * 48..], &tail.final_obs[..]);
}
