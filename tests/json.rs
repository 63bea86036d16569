//! `--json` on every verb that reports: one JSON object on stdout's last line, whose
//! keys are the ones its `--help` documents.

mod common;
use common::*;

use std::path::Path;

/// The keys `VERB --help` lists after "--json ... last line:" (top level only).
fn documented(verb: &[&str]) -> Vec<String> {
    let help = ok(mpeds().args(verb).arg("--help"));
    let start = help
        .find("stdout's last line: ")
        .unwrap_or_else(|| panic!("{verb:?}: no --json documentation in:\n{help}"));
    let rest = &help[start + "stdout's last line: ".len()..];
    // A flag's help is one line; a list of keys ends it or its "(instead ...)".
    let line = rest.lines().next().unwrap_or("");
    let end = line.find(" (instead").unwrap_or(line.len());
    let mut text = line[..end].trim_end_matches('.').to_string();
    // Drop what nested objects hold: {…} and the words after "a list of".
    while let (Some(a), Some(b)) = (text.find('{'), text.find('}')) {
        text.replace_range(a..=b, "");
    }
    text.split(", ")
        .flat_map(|part| part.split(';'))
        .map(|w| {
            w.trim()
                .trim_start_matches("with --merge:")
                .trim_start_matches("serving:")
                .split_whitespace()
                .next()
                .unwrap_or("")
                .trim_end_matches(|c: char| !c.is_alphanumeric() && c != '_')
                .to_string()
        })
        .filter(|w| !w.is_empty())
        .collect()
}

/// Runs `verb args --json`: its object, whose keys `--help` must all document.
fn run(verb: &[&str], args: &[&str]) -> serde_json::Value {
    let v = json(&ok(mpeds().args(verb).args(args).arg("--json")));
    let doc = documented(verb);
    for key in v.as_object().unwrap().keys() {
        assert!(
            doc.contains(key),
            "{verb:?} prints {key:?}, its --help documents {doc:?}"
        );
    }
    v
}

#[test]
fn every_json_output_is_one_documented_object() {
    let tmp = tempfile::tempdir().unwrap();
    let p = |name: &str| tmp.path().join(name).to_str().unwrap().to_string();
    let pol = repo("datasets/policies/spread");
    let pol = |n: &str| pol.join(n).to_str().unwrap().to_string();
    for (name, policy, seed) in [("e", pol("expert"), "1"), ("t", pol("trivial"), "2")] {
        run(
            &["generate"],
            &[
                "--env",
                "spread",
                "--policy",
                &policy,
                "--episodes",
                "60",
                "--seed",
                seed,
                "-o",
                &p(name),
            ],
        );
    }
    let v = run(
        &["mix"],
        &[
            "--ratios",
            "e=1,t=1",
            "--total",
            "80",
            "-o",
            &p("mix"),
            &format!("e={}", p("e")),
            &format!("t={}", p("t")),
        ],
    );
    assert_eq!(v["episodes"], 80);
    run(&["concat"], &[&p("e"), &p("t"), "-o", &p("both")]);
    run(&["label"], &[&p("mix"), "--seed", "3"]);
    run(
        &["reward", "train"],
        &[
            &p("mix"),
            "-o",
            &p("rm"),
            "--max-updates",
            "20",
            "--hidden",
            "8",
        ],
    );
    run(
        &["reward", "train"],
        &[
            &p("mix"),
            "-o",
            &p("ens"),
            "--max-updates",
            "10",
            "--hidden",
            "8",
            "--ensemble",
            "2",
        ],
    );
    run(&["score"], &[&p("mix"), "--reward-model", &p("rm")]);
    run(
        &["query"],
        &[
            &p("mix"),
            "--reward-model",
            &p("ens"),
            "--strategy",
            "disagreement",
            "--n",
            "5",
            "-o",
            &p("q.parquet"),
        ],
    );
    run(&["filter"], &[&p("mix"), "--ratio", "0.5", "-o", &p("top")]);
    run(
        &["bc", "train"],
        &[
            &p("top"),
            "-o",
            &p("bc"),
            "--epochs",
            "1",
            "--hidden",
            "8",
            "--head",
            "0",
        ],
    );
    run(
        &["vdn", "finetune"],
        &[
            &p("mix"),
            "--reward-model",
            &p("rm"),
            "--reference",
            &p("bc"),
            "--updates",
            "5",
            "-o",
            &p("vdn"),
        ],
    );
    let v = run(
        &["eval"],
        &["--env", "spread", "--policy", &p("bc"), "--episodes", "8"],
    );
    // The typed result the report reads back.
    let r: mpeds::eval::EvalResult = serde_json::from_value(v).unwrap();
    assert_eq!(r.agents.len(), 3);
    run(
        &["vdn", "train"],
        &[
            "--env",
            "spread",
            "--timesteps",
            "2000",
            "--num-envs",
            "8",
            "--test-episodes",
            "4",
            "-o",
            &p("online"),
        ],
    );
    run(&["inspect"], &[&p("mix")]);
    let v = run(&["verify"], &[&p("mix"), &p("top")]);
    assert_eq!(v["datasets"].as_array().unwrap().len(), 2);
    run(
        &["export"],
        &[&p("top"), "--format", "jsonl", "-o", &p("x")],
    );
    run(&["card"], &[&p("top")]);
    run(&["import"], &["--from", &p("top"), "-o", &p("adopted")]);
    std::fs::create_dir_all(tmp.path().join("mix/annotations")).unwrap();
    std::fs::write(
        tmp.path().join("mix/annotations/ann.jsonl"),
        "{\"query\":0,\"a\":3,\"b\":17,\"choice\":\"a\",\"annotator\":\"ann\",\"shown_at_ms\":1,\"answered_at_ms\":2}\n",
    )
    .unwrap();
    assert_eq!(run(&["annotate"], &[&p("mix"), "--merge"])["added"], 1);
    run(&["env", "list"], &[]);
    let rec = repo("tests/fixtures/jaxmarl/simple_spread.json");
    assert_eq!(
        run(&["env", "check"], &[rec.to_str().unwrap()])["passed"],
        true
    );
    run(&["env", "bench"], &["--batch", "8", "--seconds", "0.05"]);
    run(&["demo"], &["--episodes", "8"]);
    let prey = repo("tests/fixtures/prey/random_prey.msgpack");
    run(
        &["prey", "import"],
        &[prey.to_str().unwrap(), "--any", "-o", &p("prey")],
    );
    let results = tmp.path().join("results");
    std::fs::create_dir_all(&results).unwrap();
    let v = run(&["report"], &[results.to_str().unwrap()]);
    assert!(Path::new(v["tables"].as_str().unwrap()).is_file());
}
