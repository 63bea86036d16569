//! Tests of the shipped artifacts: the checkpoints committed in datasets/policies/
//! (ENV/expert, rookie1..3, trivial), not of the trainer that made them. Each
//! checkpoint must load, and over 1,000 eval episodes (seed 77) its mean team return
//! must sit where datasets/policies/README.md says:
//! - the expert reaches at least spread −11.0, reference −11.5, tag +30.0, tag-paper
//!   +40.0 (against the paper's prey, when it is imported), and beyond the paper
//!   speaker-listener −10.0 and spread:4 −16.5;
//! - expert > rookie1 > rookie2 > rookie3 > uniform random, strictly;
//! - trivial is where the reference code's weak checkpoint is: below uniform random
//!   on spread and reference (and speaker-listener, spread:4), between random and
//!   rookie3 on tag.

use std::path::Path;

use mpeds::env::EnvKind;
use mpeds::policy::{load, rollout::evaluate};

fn team_return(kind: EnvKind, policy: &str) -> f32 {
    let spec = kind.scenario().spec().clone();
    let mut p = load(policy, kind.scenario().spec()).unwrap();
    let r = evaluate(kind, p.as_mut(), 1000, 77);
    r.chunks_exact(spec.num_agents())
        .map(|row| spec.team_return(row))
        .sum::<f32>()
        / 1000.0
}

/// The criteria of the module doc for the checkpoints committed under
/// datasets/policies/ENV/.
fn check(kind: EnvKind, expert_at_least: f32, rookie_names: &[&str], trivial_below_random: bool) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("datasets/policies")
        .join(kind.dir());
    let path = |name: &str| root.join(name).to_str().unwrap().to_string();
    let expert = team_return(kind, &path("expert"));
    let rookies: Vec<f32> = rookie_names
        .iter()
        .map(|r| team_return(kind, &path(r)))
        .collect();
    let random = team_return(kind, "random");
    let trivial = team_return(kind, &path("trivial"));
    println!(
        "{kind}: expert {expert:.2}, rookies {rookies:?}, random {random:.2}, trivial {trivial:.2}"
    );
    if trivial_below_random {
        assert!(
            trivial < random,
            "{kind}: trivial {trivial}, random {random}"
        );
    } else {
        assert!(
            random < trivial && trivial < rookies[rookies.len() - 1],
            "{kind}: trivial {trivial}, random {random}, rookies {rookies:?}"
        );
    }
    assert!(expert >= expert_at_least, "{kind} expert {expert}");
    let mut ladder = vec![expert];
    ladder.extend(&rookies);
    ladder.push(random);
    assert!(
        ladder.windows(2).all(|w| w[0] > w[1]),
        "{kind}: expert, rookies, random = {ladder:?}"
    );
}

const ROOKIES: [&str; 3] = ["rookie1", "rookie2", "rookie3"];

/// The committed spread checkpoints: expert ≥ −11.0, the ladder, trivial below random.
#[test]
fn shipped_spread_checkpoints() {
    check(EnvKind::Spread, -11.0, &ROOKIES, true);
}

/// The committed tag checkpoints, against the scripted evader: expert ≥ +30.0, the
/// ladder, trivial between random and rookie3.
#[test]
fn shipped_tag_checkpoints() {
    check(EnvKind::Tag, 30.0, &ROOKIES, false);
}

/// The committed tag-paper checkpoints (adversaries trained against the paper's prey)
/// load without the prey.
#[test]
fn shipped_tag_paper_checkpoints_load() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("datasets/policies/tag-paper");
    for name in ["expert", "rookie1", "rookie2", "rookie3", "trivial"] {
        let dir = root.join(name);
        load(dir.to_str().unwrap(), EnvKind::TagPaper.scenario().spec())
            .unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    }
}

/// Against the paper's prey: expert ≥ +40.0 (the reference code's expert: +42.9), the
/// ladder, trivial between random and rookie3. The prey is not ours to ship.
#[test]
#[ignore = "needs the paper's prey in datasets/external/tag-paper-prey (mpeds prey import --help); .ci/run runs it where it is"]
fn shipped_tag_paper_checkpoints_against_the_paper_prey() {
    let prey = Path::new(env!("CARGO_MANIFEST_DIR")).join(mpeds::policy::prey::DEFAULT_DIR);
    assert!(
        prey.join("model.safetensors").exists(),
        "the paper's prey is not imported into {} (mpeds prey import --help)",
        prey.display()
    );
    mpeds::env::prey::install(mpeds::policy::prey::load(&prey).unwrap());
    check(EnvKind::TagPaper, 40.0, &ROOKIES, false);
}

/// The committed reference checkpoints: expert ≥ −11.5, the ladder, trivial below
/// random. The expert was made by `vdn train --guide heuristic` (half of the episodes
/// from the scripted heuristic), then continued with `--init` at a tenth of the
/// learning rate (datasets/policies/README.md).
#[test]
fn shipped_reference_checkpoints() {
    check(EnvKind::Reference, -11.5, &ROOKIES, true);
}

/// The checkpoints beyond the paper, the sources of `make quick ENVS="speaker-listener
/// spread-4"`: expert ≥ −10.0 (the guided expert) and ≥ −16.5 (spread:4's measures
/// −16.18 on these episodes), the ladder, trivial below random.
#[test]
fn shipped_speaker_listener_and_spread_4_checkpoints() {
    check(EnvKind::SpeakerListener, -10.0, &ROOKIES, true);
    check(EnvKind::SpreadN(4), -16.5, &ROOKIES, true);
}
