//! What every integration test needs: the binary, a successful run's stdout, and the
//! one definition of a failure users see — a non-zero exit, exactly one line on
//! stderr, no panic.
#![allow(dead_code)] // each test crate uses its own share of these

use std::path::{Path, PathBuf};

pub use assert_cmd::Command;

/// The `mpeds` binary this test build made.
pub fn mpeds() -> Command {
    Command::cargo_bin("mpeds").unwrap()
}

/// Runs `cmd`, which must succeed; its stdout.
pub fn ok(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "command failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// Runs `cmd`, which must fail with exactly one line on stderr that names every
/// needle and is not a panic; that line.
pub fn fails(cmd: &mut Command, needles: &[&str]) -> String {
    let out = cmd.output().unwrap();
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(!out.status.success(), "should have failed: {err}");
    assert!(!err.contains("panicked"), "panic: {err}");
    assert_eq!(
        err.trim_end().lines().count(),
        1,
        "one line expected: {err}"
    );
    for needle in needles {
        assert!(err.contains(needle), "expected {needle:?} in: {err}");
    }
    err.trim_end().to_string()
}

/// The JSON object on the last line of a `--json` run's stdout.
pub fn json(stdout: &str) -> serde_json::Value {
    let last = stdout.trim_end().lines().last().unwrap_or("");
    let v: serde_json::Value =
        serde_json::from_str(last).unwrap_or_else(|e| panic!("not JSON ({e}): {stdout}"));
    assert!(v.is_object(), "not one JSON object: {last}");
    v
}

/// A path as the &str an argument list takes.
pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A file or directory of the repository.
pub fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// The greedy (or `extra`-flagged) test return of `policy` on 300 spread episodes.
pub fn eval_return(policy: &Path, extra: &[&str]) -> f64 {
    let out = ok(mpeds()
        .args([
            "eval",
            "--env",
            "spread",
            "--episodes",
            "300",
            "--json",
            "--policy",
        ])
        .arg(policy)
        .args(extra));
    let r: mpeds::eval::EvalResult = serde_json::from_value(json(&out)).unwrap();
    r.return_mean
}
