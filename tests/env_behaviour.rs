//! What users of the env rely on: 26-step episodes, auto-reset keeping the terminal
//! observation, seeded resets, thread-count independence, clear errors.

use mpeds::env::vec::StepError;
use mpeds::env::{EnvKind, EPISODE_LEN};
use mpeds::rng::Rng;

#[test]
fn episodes_are_26_transitions_and_auto_reset_keeps_the_terminal_obs() {
    // tag-paper steps only with an imported prey: tests/prey.rs covers it.
    for kind in EnvKind::ALL.into_iter().filter(|&k| k != EnvKind::TagPaper) {
        let mut env = kind.vec_env(5, 11);
        let na = env.spec().num_agents();
        let ol = env.spec().obs_len();
        let mut actions = vec![0u8; 5 * na];
        let mut states = env.states().to_vec();
        for t in 0..EPISODE_LEN {
            env.random_actions(&mut actions);
            // Replay env 2 by hand from its pre-step state.
            let sc = kind.scenario();
            let mut manual = states[2];
            let mut rew = vec![0.0; na];
            sc.step(&mut manual, &actions[2 * na..3 * na], &mut rew);
            env.step(&actions).unwrap();
            let done = t == EPISODE_LEN - 1;
            assert!(env.dones().iter().all(|&d| d == done), "{kind} t {t}");
            assert_eq!(&env.rewards()[2 * na..3 * na], &rew[..]);
            if done {
                let mut o = vec![0.0; ol];
                sc.observe(&manual, &mut o);
                assert_eq!(
                    &env.terminal_obs()[2 * ol..3 * ol],
                    &o[..],
                    "{kind}: terminal obs kept"
                );
                assert_eq!(
                    env.states()[2].step,
                    0,
                    "{kind}: reset after the 26th transition"
                );
                assert_eq!(
                    env.episodes()[2],
                    2 + 5,
                    "{kind}: env b's next episode is b + B"
                );
                let fresh = sc.reset(&mut Rng::stream(11, 7));
                assert_eq!(
                    env.states()[2],
                    fresh,
                    "{kind}: reset depends only on (seed, episode)"
                );
            } else {
                assert_eq!(env.states()[2], manual);
            }
            states = env.states().to_vec();
        }
    }
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut env = EnvKind::Tag.vec_env(1000, 3);
            let mut actions = vec![0u8; 1000 * 3];
            let mut trace = Vec::new();
            for _ in 0..60 {
                env.random_actions(&mut actions);
                env.step(&actions).unwrap();
                trace.extend_from_slice(env.rewards());
                trace.extend_from_slice(env.obs());
            }
            trace.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
        })
    };
    assert_eq!(run(1), run(2));
    assert_eq!(run(1), run(3));
}

#[test]
fn resets_sample_the_spec_distributions() {
    let sc = EnvKind::Reference.scenario();
    let mut rng = Rng::new(5);
    let mut goals = [[0u32; 3]; 2];
    let mut same = 0;
    for _ in 0..30_000 {
        let s = sc.reset(&mut rng);
        for e in 0..5 {
            assert!(s.pos[e].iter().all(|x| (-1.0..1.0).contains(x)));
            assert_eq!(s.vel[e], [0.0, 0.0]);
        }
        assert!(s.word.iter().all(|w| w.is_none()));
        goals[0][s.goal[0] as usize] += 1;
        goals[1][s.goal[1] as usize] += 1;
        same += (s.goal[0] == s.goal[1]) as u32;
    }
    for g in goals.iter().flatten() {
        assert!((9_500..10_500).contains(g), "{goals:?}");
    }
    // independent goals coincide a third of the time
    assert!((9_500..10_500).contains(&same), "{same}");
}

#[test]
fn bad_actions_are_errors_not_panics() {
    let mut env = EnvKind::Spread.vec_env(2, 0);
    assert_eq!(
        env.step(&[0, 1, 2, 3, 4, 5]),
        Err(StepError::OutOfRange {
            env: 1,
            agent: 2,
            action: 5,
            num_actions: 5
        })
    );
    assert!(matches!(
        env.step(&[0, 1]),
        Err(StepError::WrongLength { .. })
    ));
    assert_eq!(env.states()[0].step, 0, "a rejected step changes nothing");
}

#[test]
fn each_agent_acts_within_its_own_actions() {
    // speaker-listener: the speaker has 3 words, the listener 5 moves.
    let mut env = EnvKind::SpeakerListener.vec_env(300, 0);
    assert_eq!(env.step(&[[2u8, 4]; 300].concat()), Ok(()));
    let mut bad = [[0u8, 4]; 300].concat();
    bad[2 * 7] = 3;
    assert_eq!(
        env.step(&bad),
        Err(StepError::OutOfRange {
            env: 7,
            agent: 0,
            action: 3,
            num_actions: 3
        })
    );
    let mut actions = vec![0u8; 600];
    for _ in 0..20 {
        env.random_actions(&mut actions);
        assert!(actions.chunks(2).all(|a| a[0] < 3 && a[1] < 5));
    }
    assert!(actions.chunks(2).any(|a| a[1] == 4));
}

#[test]
fn world_comms_leader_has_20_actions_the_others_5() {
    let mut env = EnvKind::WorldComm.vec_env(200, 0);
    assert_eq!(env.step(&[[19u8, 4, 4, 4, 4, 4]; 200].concat()), Ok(()));
    let mut bad = [[0u8; 6]; 200].concat();
    bad[6 * 3 + 4] = 5;
    assert_eq!(
        env.step(&bad),
        Err(StepError::OutOfRange {
            env: 3,
            agent: 4,
            action: 5,
            num_actions: 5
        })
    );
    let mut actions = vec![0u8; 1200];
    env.random_actions(&mut actions);
    assert!(actions
        .chunks(6)
        .all(|a| a[0] < 20 && a[1..].iter().all(|&m| m < 5)));
    assert!(
        actions.chunks(6).any(|a| a[0] >= 15),
        "the leader's 4th word"
    );
}

#[test]
fn the_scripted_evader_escapes_random_chasers() {
    // Random adversaries score far less against the evader than against a random prey.
    let raw = mpeds::env::vec::random_policy_returns(EnvKind::TagRaw, 2048, 9, 512);
    let coop = mpeds::env::vec::random_policy_returns(EnvKind::Tag, 2048, 9, 512);
    let mean = |v: &[f32], n: usize| v.iter().step_by(n).sum::<f32>() / 2048.0;
    assert!(
        mean(&coop, 3) < 0.5 * mean(&raw, 4),
        "{} vs {}",
        mean(&coop, 3),
        mean(&raw, 4)
    );
}

/// Chasers that head straight for the prey must beat random chasers against the
/// evader: the cooperative task is learnable, not a wall of zeros.
#[test]
fn greedy_chasers_catch_the_evader_more_than_random_ones() {
    let sc = EnvKind::Tag.scenario();
    let (mut greedy, mut rng) = (0.0f32, Rng::new(4));
    let mut rewards = [0.0f32; 3];
    for _ in 0..500 {
        let mut s = sc.reset(&mut rng);
        for _ in 0..EPISODE_LEN {
            let actions: Vec<u8> = (0..3)
                .map(|a| {
                    let (dx, dy) = (s.pos[3][0] - s.pos[a][0], s.pos[3][1] - s.pos[a][1]);
                    if dx.abs() > dy.abs() {
                        if dx > 0.0 {
                            2
                        } else {
                            1
                        }
                    } else if dy > 0.0 {
                        4
                    } else {
                        3
                    }
                })
                .collect();
            sc.step(&mut s, &actions, &mut rewards);
            greedy += rewards[0];
        }
    }
    let random = mpeds::env::vec::random_policy_returns(EnvKind::Tag, 500, 4, 100);
    let random = random.iter().step_by(3).sum::<f32>();
    assert!(
        greedy > 2.0 * random + 100.0,
        "greedy {greedy} vs random {random} over 500 episodes"
    );
    println!(
        "greedy chasers: {:.2} per episode; random: {:.2}",
        greedy / 500.0,
        random / 500.0
    );
}
