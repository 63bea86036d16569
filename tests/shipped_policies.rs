//! The trained policies shipped in datasets/policies/ load and perform as their
//! cards say: the expert reaches the bar, the rookies sit between random
//! and expert, in order, and the trivial checkpoint is where the reference code's is
//! (below random on spread and reference, between random and the rookies on tag).

use std::path::Path;

use mpeds::env::EnvKind;
use mpeds::policy::{load, rollout::evaluate};

fn team_return(kind: EnvKind, policy: &str) -> f32 {
    let spec = kind.scenario().spec().clone();
    let mut p = load(policy, kind).unwrap();
    let r = evaluate(kind, p.as_mut(), 1000, 77);
    r.chunks_exact(spec.num_agents())
        .map(|row| spec.team_return(row))
        .sum::<f32>()
        / 1000.0
}

fn check(kind: EnvKind, expert_at_least: f32, rookie_names: &[&str], trivial_below_random: bool) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("datasets/policies")
        .join(kind.name());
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

#[test]
fn spread_policies() {
    check(EnvKind::Spread, -11.0, &ROOKIES, true);
}

#[test]
fn tag_policies() {
    // against the scripted evader; the released experts reach +42.9 against their learned prey
    check(EnvKind::Tag, 30.0, &ROOKIES, false);
}

/// The reference expert: `vdn train --guide heuristic` (half of the episodes from the
/// scripted heuristic), then continued with `--init` at a tenth of the learning rate;
/// −10.7, the issue asks for −11.5.
#[test]
fn reference_policies() {
    check(EnvKind::Reference, -11.5, &ROOKIES, true);
}
