//! The trained policies shipped in datasets/policies/ load and perform as their
//! cards say: the expert reaches the bar, the rookies sit between random
//! and expert, in order.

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

fn check(kind: EnvKind, expert_at_least: f32) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("datasets/policies")
        .join(kind.name());
    let path = |name: &str| root.join(name).to_str().unwrap().to_string();
    let expert = team_return(kind, &path("expert"));
    let rookies: Vec<f32> = ["rookie1", "rookie2", "rookie3"]
        .iter()
        .map(|r| team_return(kind, &path(r)))
        .collect();
    let random = team_return(kind, "random");
    println!("{kind}: expert {expert:.2}, rookies {rookies:?}, random {random:.2}");
    assert!(expert >= expert_at_least, "{kind} expert {expert}");
    assert!(
        expert > rookies[0]
            && rookies[0] > rookies[1]
            && rookies[1] > rookies[2]
            && rookies[2] > random,
        "{kind}: {rookies:?}"
    );
}

#[test]
fn spread_policies() {
    check(EnvKind::Spread, -11.0);
}
