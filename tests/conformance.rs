//! The port against real JaxMARL 0.2.0: every recording in tests/fixtures/jaxmarl
//! replays within tolerance, and the port's own resets reproduce JaxMARL's
//! random-policy returns.

use std::path::{Path, PathBuf};

use mpeds::env::replay::{check_file, TOL_FREE_CHASE, TOL_FREE_RANDOM, TOL_TEACHER};
use mpeds::env::vec::random_policy_returns;
use mpeds::env::EnvKind;

fn fixtures() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/jaxmarl");
    let mut files = Vec::new();
    for dir in [root.clone(), root.join("chase")] {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let p = entry.unwrap().path();
            if p.extension().is_some_and(|e| e == "json") {
                files.push(p);
            }
        }
    }
    files.sort();
    files
}

#[test]
fn every_recording_replays_within_tolerance() {
    let files = fixtures();
    assert_eq!(
        files.len(),
        23,
        "expected 9 scenarios and spread:2, 4, 7 x (random, chase), but spread:7's chase"
    );
    for f in files {
        let r = check_file(&f).unwrap();
        assert_eq!(r.episodes, 8);
        assert_eq!(r.steps, 8 * 26);
        assert!(
            r.mismatches.is_empty(),
            "{}: {:?}",
            f.display(),
            r.mismatches
        );
        let free_tol = if r.policy == "chase" {
            TOL_FREE_CHASE
        } else {
            TOL_FREE_RANDOM
        };
        // 1 reset row + 5 fields in each of the two replays, each within its tolerance.
        assert_eq!(r.deviations.len(), 11, "{}", f.display());
        for d in &r.deviations {
            let tol = if d.mode == "free" {
                free_tol
            } else {
                TOL_TEACHER
            };
            assert!(
                d.worst <= tol,
                "{}: {} {} deviates by {:e}",
                f.display(),
                d.mode,
                d.field,
                d.worst
            );
        }
        assert!(r.passed());
    }
}

/// The check must be able to fail: perturb one recorded number and it must notice.
#[test]
fn replay_detects_a_perturbed_recording() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/jaxmarl/simple_tag.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(src).unwrap()).unwrap();
    let dir = tempfile::tempdir().unwrap();

    let mut reward = v.clone();
    let r = &mut reward["episodes"][3]["steps"][10]["rewards"][0];
    *r = serde_json::json!(r.as_f64().unwrap() + 1e-4);
    let p = dir.path().join("reward.json");
    std::fs::write(&p, reward.to_string()).unwrap();
    let rep = check_file(&p).unwrap();
    assert!(!rep.passed());
    let bad: Vec<_> = rep
        .deviations
        .iter()
        .filter(|d| !d.ok())
        .map(|d| (d.mode, d.field))
        .collect();
    assert_eq!(
        bad,
        vec![("teacher", "rewards")],
        "only the teacher-forced reward is off by more than 1e-5"
    );

    v["episodes"][0]["steps"][25]["next_state"]["done"] = serde_json::json!(false);
    let p = dir.path().join("done.json");
    std::fs::write(&p, v.to_string()).unwrap();
    let rep = check_file(&p).unwrap();
    assert!(!rep.passed());
    assert!(
        rep.mismatches
            .iter()
            .any(|m| m.contains("episode 0 t 25 done")),
        "{:?}",
        rep.mismatches
    );
}

fn mean_std(xs: impl Iterator<Item = f32>) -> (f64, f64) {
    let v: Vec<f64> = xs.map(|x| x as f64).collect();
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    (
        m,
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n).sqrt(),
    )
}

/// JaxMARL 0.2.0, 4096 random episodes (speaker-listener 65,536; docs/mpe.md §7.2): the
/// first agent's return.
/// Our resets draw the same distributions with our own RNG, so the statistics, not
/// the episodes, must agree: the mean within ±1 of JaxMARL's, the std within ±0.6,
/// and tag-raw's prey mean within ±1.5.
#[test]
fn random_policy_returns_match_jaxmarl() {
    let anchored: Vec<(EnvKind, f64, f64)> = EnvKind::ALL
        .iter()
        .filter_map(|&k| k.jaxmarl_random_return().map(|(m, s)| (k, m, s)))
        .collect();
    assert_eq!(
        anchored.len(),
        15,
        "every env JaxMARL also runs has its anchor"
    );
    for (kind, mean, std) in anchored {
        let na = kind.scenario().spec().num_agents();
        let r = random_policy_returns(kind, 4096, 2024, 1024);
        let (m, s) = mean_std(r.iter().step_by(na).copied());
        // Four standard errors of two samples of 4096 (σ√(2/n) for the mean,
        // σ/√n for the std), at least the ±1 and ±0.6 the paper's envs always met.
        let (mean_tol, std_tol) = (
            (4.0 * std * (2.0f64 / 4096.0).sqrt()).max(1.0),
            (4.0 * std / 64.0f64).max(0.6),
        );
        assert!(
            (m - mean).abs() <= mean_tol,
            "{kind}: mean {m:.2} vs JaxMARL {mean}"
        );
        assert!(
            (s - std).abs() <= std_tol,
            "{kind}: std {s:.2} vs JaxMARL {std}"
        );
    }
    // tag-raw's prey: −16.7 ± 21.3.
    let r = random_policy_returns(EnvKind::TagRaw, 4096, 2024, 1024);
    let (m, _) = mean_std(r.iter().skip(3).step_by(4).copied());
    assert!((m + 16.7).abs() <= 1.5, "prey mean {m:.2}");
}
