//! The `mpeds` binary end to end: help, env list/check/bench, and bad input.

use assert_cmd::Command;
use predicates::prelude::*;
use std::path::{Path, PathBuf};

fn mpeds() -> Command {
    Command::cargo_bin("mpeds").unwrap()
}

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/jaxmarl")
        .join(name)
}

/// A failing command: non-zero exit, exactly one line on stderr naming `needle`, no panic.
fn fails_with_one_line(cmd: &mut Command, needle: &str) {
    let out = cmd.output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(!err.contains("panicked"), "panic: {err}");
    let first = err.lines().next().unwrap_or("");
    assert!(
        first.contains(needle),
        "expected {needle:?} in the first line of: {err}"
    );
    // clap adds a usage hint after its error line; our own errors are one line.
    let lines: Vec<&str> = err
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with("For more information"))
        .collect();
    assert!(lines.len() <= 2, "too much on stderr: {err}");
}

#[test]
fn help_lists_the_verbs() {
    mpeds()
        .arg("--help")
        .assert()
        .success()
        .stdout(predicate::str::contains("demo").and(predicate::str::contains("env")));
    mpeds().args(["env", "--help"]).assert().success().stdout(
        predicate::str::contains("list")
            .and(predicate::str::contains("check"))
            .and(predicate::str::contains("bench")),
    );
    mpeds()
        .args(["env", "bench", "--help"])
        .assert()
        .success()
        .stdout(predicate::str::contains("Example"));
}

#[test]
fn env_list_describes_every_env() {
    let out = mpeds().args(["env", "list", "--json"]).output().unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let rows = v.as_array().unwrap();
    let get = |name: &str| rows.iter().find(|r| r["name"] == name).unwrap().clone();
    assert_eq!(get("spread")["obs_dims"], serde_json::json!([18, 18, 18]));
    assert_eq!(get("reference")["num_actions"], 50);
    assert_eq!(get("tag")["agents"].as_array().unwrap().len(), 3);
    assert_eq!(
        get("tag-raw")["obs_dims"],
        serde_json::json!([16, 16, 16, 14])
    );
    assert!(rows.iter().all(|r| r["episode_len"] == 26));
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
    fails_with_one_line(
        mpeds().args(["env", "check"]).arg(&truncated),
        "truncated.json: not valid JSON",
    );

    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["format"] = serde_json::json!("something-else/v9");
    let unknown = dir.path().join("unknown.json");
    std::fs::write(&unknown, v.to_string()).unwrap();
    fails_with_one_line(
        mpeds().args(["env", "check"]).arg(&unknown),
        "unknown recording format",
    );

    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["scenario"] = serde_json::json!("simple_push");
    let scen = dir.path().join("push.json");
    std::fs::write(&scen, v.to_string()).unwrap();
    fails_with_one_line(
        mpeds().args(["env", "check"]).arg(&scen),
        "unknown scenario",
    );

    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["episodes"][0]["initial_state"]["p_pos"]
        .as_array_mut()
        .unwrap()
        .pop();
    let shape = dir.path().join("shape.json");
    std::fs::write(&shape, v.to_string()).unwrap();
    fails_with_one_line(
        mpeds().args(["env", "check"]).arg(&shape),
        "shape.json: malformed recording",
    );

    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["episodes"][2]["steps"][0]
        .as_object_mut()
        .unwrap()
        .remove("rewards");
    let missing = dir.path().join("missing.json");
    std::fs::write(&missing, v.to_string()).unwrap();
    fails_with_one_line(
        mpeds().args(["env", "check"]).arg(&missing),
        "missing field `rewards`",
    );

    fails_with_one_line(
        mpeds().args(["env", "check", "/nonexistent/rec.json"]),
        "/nonexistent/rec.json: cannot read",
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
    fails_with_one_line(
        mpeds().args(["env", "bench", "--env", "pong"]),
        "unknown env 'pong'",
    );
    fails_with_one_line(mpeds().args(["env", "bench", "--batch", "0"]), "--batch");
    fails_with_one_line(
        mpeds().args(["env", "bench", "--batch", "many"]),
        "invalid value 'many'",
    );
    fails_with_one_line(mpeds().args(["env", "bench", "--seconds=-1"]), "--seconds");
}

#[test]
fn demo_runs_on_a_small_budget() {
    mpeds()
        .args(["demo", "--episodes", "64"])
        .assert()
        .success()
        .stdout(predicate::str::contains("spread").and(predicate::str::contains("tag-raw")));
}
