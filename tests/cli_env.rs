//! The `mpeds` binary end to end: help, env list/check/bench, and bad input.

mod common;
use common::*;

use predicates::prelude::*;
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/jaxmarl")
        .join(name)
}

/// The names in the "Commands:" section of a `--help`, in order.
fn commands(help: &str) -> Vec<String> {
    help.lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .collect()
}

#[test]
fn help_lists_the_verbs() {
    let verbs = [
        "demo", "env", "generate", "mix", "concat", "import", "inspect", "label", "annotate",
        "reward", "query", "score", "filter", "vdn", "bc", "eval", "prey", "verify", "export",
        "card", "report", "help",
    ];
    assert_eq!(commands(&ok(mpeds().arg("--help"))), verbs);
    assert_eq!(
        commands(&ok(mpeds().args(["env", "--help"]))),
        ["list", "check", "bench", "help"]
    );
    mpeds()
        .args(["env", "bench", "--help"])
        .assert()
        .success()
        .stdout(predicate::str::contains("Example"));
}

#[test]
fn env_list_describes_every_env() {
    let v = json(&ok(mpeds().args(["env", "list", "--json"])));
    let rows = v["envs"].as_array().unwrap();
    let get = |name: &str| rows.iter().find(|r| r["name"] == name).unwrap().clone();
    assert_eq!(get("spread")["obs_dims"], serde_json::json!([18, 18, 18]));
    assert_eq!(get("reference")["num_actions"], 50);
    assert_eq!(get("tag")["agents"].as_array().unwrap().len(), 3);
    assert_eq!(
        get("tag-raw")["obs_dims"],
        serde_json::json!([16, 16, 16, 14])
    );
    assert!(rows.iter().all(|r| r["episode_len"] == 26));
    assert_eq!(
        get("speaker-listener")["actions"],
        serde_json::json!([3, 5])
    );
    assert_eq!(get("spread")["actions"], serde_json::json!([5, 5, 5]));
    assert_eq!(
        get("world-comm")["actions"],
        serde_json::json!([20, 5, 5, 5, 5, 5])
    );
    mpeds()
        .args(["env", "list"])
        .assert()
        .success()
        .stdout(predicate::str::contains("MPE_simple_reference_v3"));
}

#[test]
fn env_check_passes_the_jaxmarl_recordings() {
    mpeds()
        .args(["env", "check"])
        .arg(fixture("simple_spread.json"))
        .arg(fixture("chase/simple_tag.json"))
        .arg(fixture("simple_reference.json"))
        .assert()
        .success()
        .stdout(
            predicate::str::contains("all 3 recordings within tolerance")
                .and(predicate::str::contains("teacher  rewards")),
        );
}

#[test]
fn env_check_fails_on_a_deviating_recording() {
    let dir = tempfile::tempdir().unwrap();
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixture("simple_spread.json")).unwrap())
            .unwrap();
    v["episodes"][1]["steps"][4]["obs"][0][3] = serde_json::json!(0.5);
    let p = dir.path().join("off.json");
    std::fs::write(&p, v.to_string()).unwrap();
    let out = mpeds().args(["env", "check"]).arg(&p).output().unwrap();
    assert!(!out.status.success());
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert!(stdout.contains("FAIL"), "{stdout}");
    assert!(String::from_utf8(out.stderr)
        .unwrap()
        .contains("1 of 1 recordings deviate"));
}

#[test]
fn env_check_rejects_bad_recordings_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(fixture("simple_tag.json")).unwrap();
    let truncated = dir.path().join("truncated.json");
    std::fs::write(&truncated, &text[..text.len() / 2]).unwrap();
    fails(
        mpeds().args(["env", "check"]).arg(&truncated),
        &["truncated.json: not valid JSON"],
    );

    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["format"] = serde_json::json!("something-else/v9");
    let unknown = dir.path().join("unknown.json");
    std::fs::write(&unknown, v.to_string()).unwrap();
    fails(
        mpeds().args(["env", "check"]).arg(&unknown),
        &["unknown recording format"],
    );

    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["scenario"] = serde_json::json!("simple_facmac");
    let scen = dir.path().join("push.json");
    std::fs::write(&scen, v.to_string()).unwrap();
    fails(
        mpeds().args(["env", "check"]).arg(&scen),
        &["unknown scenario"],
    );

    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["episodes"][0]["initial_state"]["p_pos"]
        .as_array_mut()
        .unwrap()
        .pop();
    let shape = dir.path().join("shape.json");
    std::fs::write(&shape, v.to_string()).unwrap();
    fails(
        mpeds().args(["env", "check"]).arg(&shape),
        &["shape.json: malformed recording"],
    );

    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["episodes"][2]["steps"][0]
        .as_object_mut()
        .unwrap()
        .remove("rewards");
    let missing = dir.path().join("missing.json");
    std::fs::write(&missing, v.to_string()).unwrap();
    fails(
        mpeds().args(["env", "check"]).arg(&missing),
        &["missing field `rewards`"],
    );

    fails(
        mpeds().args(["env", "check", "/nonexistent/rec.json"]),
        &["/nonexistent/rec.json: cannot read"],
    );
}

#[test]
fn env_bench_prints_the_rate_last() {
    let out = mpeds()
        .args([
            "env",
            "bench",
            "--env",
            "tag",
            "--batch",
            "64",
            "--seconds",
            "0.2",
        ])
        .output()
        .unwrap();
    assert!(out.status.success());
    let stdout = String::from_utf8(out.stdout).unwrap();
    let last = stdout.lines().last().unwrap();
    let rate: f64 = last.strip_suffix(" env-steps/s").unwrap().parse().unwrap();
    assert!(rate > 0.0);
}

#[test]
fn env_bench_rejects_bad_arguments() {
    fails(
        mpeds().args(["env", "bench", "--env", "pong"]),
        &[
            "invalid value 'pong'",
            "spread, reference, tag, tag-raw, tag-paper",
        ],
    );
    fails(mpeds().args(["env", "bench", "--batch", "0"]), &["--batch"]);
    fails(
        mpeds().args(["env", "bench", "--batch", "many"]),
        &["invalid value 'many'"],
    );
    fails(
        mpeds().args(["env", "bench", "--seconds=-1"]),
        &["--seconds"],
    );
}

#[test]
fn demo_runs_on_a_small_budget() {
    mpeds()
        .args(["demo", "--episodes", "64"])
        .assert()
        .success()
        .stdout(predicate::str::contains("spread").and(predicate::str::contains("tag-raw")));
    let v = json(&ok(mpeds()
        .args(["demo", "--episodes", "64", "--json"])
        .env_remove("MPEDS_PREY")));
    let envs = v["envs"].as_array().unwrap();
    assert_eq!(envs.len(), mpeds::env::EnvKind::ALL.len());
    assert_eq!(envs[0]["env"], "spread");
    assert!(envs[0]["team_return"]["mean"].as_f64().unwrap() < 0.0);
}

#[test]
fn every_env_flag_lists_every_env() {
    for verb in [
        &["generate"][..],
        &["eval"],
        &["vdn", "train"],
        &["env", "bench"],
        &["import"],
    ] {
        let help = ok(mpeds().args(verb).arg("--help"));
        assert!(
            help.contains("spread, reference, tag, tag-raw, tag-paper"),
            "{verb:?}: {help}"
        );
    }
}

#[test]
fn a_closed_pipe_ends_the_program_quietly() {
    use std::os::unix::process::ExitStatusExt;
    use std::process::{Command, Stdio};
    // `mpeds env list | head -0`: the reader is gone before the first line is written.
    let (reader, writer) = std::io::pipe().expect("a pipe");
    drop(reader);
    let out = Command::new(env!("CARGO_BIN_EXE_mpeds"))
        .args(["env", "list"])
        .stdout(Stdio::from(writer))
        .stderr(Stdio::piped())
        .output()
        .expect("mpeds runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(
        out.status.signal(),
        Some(13),
        "ended by SIGPIPE, as coreutils are: {:?}",
        out.status
    );
}
