//! The mutation test: no input makes a verb panic. A labelled, scored dataset is
//! damaged in one random way per case (tests/mutation/harness.rs) and one random verb
//! runs on it; each must succeed or refuse with one line, leaving nothing behind.
//! Longer runs: `cargo run --release --example mutation -- --cases 2000 --seed 1`.

#[path = "mutation/harness.rs"]
mod harness;

use std::path::Path;

const SEED: u64 = 20260101;
const CASES: u64 = 60;

#[test]
fn no_damage_makes_a_verb_panic_or_leave_debris() {
    let start = std::time::Instant::now();
    let fx = harness::Fixture::build(Path::new(env!("CARGO_BIN_EXE_mpeds"))).unwrap();
    let cases: Vec<u64> = (0..CASES).collect();
    let outcomes = harness::run_cases(&fx, SEED, &cases, 2);
    let summary = harness::summary(&outcomes);
    eprintln!(
        "{CASES} cases of seed {SEED} in {:.1} s\n{summary}",
        start.elapsed().as_secs_f64()
    );
    let failed: Vec<String> = outcomes
        .iter()
        .filter(|o| matches!(o.verdict, harness::Verdict::Failed(_)))
        .map(|o| o.to_string())
        .collect();
    assert!(
        failed.is_empty(),
        "{} of {CASES} cases failed (replay one: cargo run --release --example mutation -- --seed {SEED} --case N):\n{}",
        failed.len(),
        failed.join("\n")
    );
    // The cases reach every verb and most end in a real refusal or success.
    assert!(outcomes
        .iter()
        .any(|o| o.verdict == harness::Verdict::Refused));
    assert!(outcomes
        .iter()
        .any(|o| o.verdict == harness::Verdict::Success));
}

#[test]
fn panics_the_mutation_runs_found_stay_fixed() {
    let fx = harness::Fixture::build(Path::new(env!("CARGO_BIN_EXE_mpeds"))).unwrap();
    use harness::{Damage, Verb, Verdict};
    // An action outside 0..5 in steps.parquet: the reward model's one-hot encoding
    // (score, and vdn finetune's scoring) indexed past its block.
    let bad_action = |which| Damage::Values {
        table: "steps.parquet",
        column: "action".into(),
        rows: vec![30],
        which,
        rehash: true,
    };
    let cases = [
        (bad_action(3), Verb::Score, "action 50 out of range 0..5"),
        (
            bad_action(5),
            Verb::Finetune,
            "action 255 out of range 0..5",
        ),
        (
            bad_action(2),
            Verb::RewardTrain,
            "action 5 out of range 0..5",
        ),
        (
            bad_action(4),
            Verb::BcTrain,
            "action 254 of agent agent_2 out of range 0..5",
        ),
    ];
    for (i, (damage, verb, message)) in cases.iter().enumerate() {
        let o = harness::run_given(&fx, i as u64, damage, *verb);
        assert_eq!(o.verdict, Verdict::Refused, "{o}");
        assert!(o.stderr.contains(message), "{o}");
    }
}
