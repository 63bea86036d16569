//! The command line's documentation: docs/cli.md is what the clap definitions
//! generate, and every verb's help follows the grammar (src/cli/mod.rs).

mod common;
use common::*;

use clap::CommandFactory;

#[test]
fn docs_cli_md_is_generated_from_the_definitions() {
    let path = repo("docs/cli.md");
    let want = mpeds::cli::markdown();
    if std::env::var_os("MPEDS_UPDATE_DOCS").is_some() {
        std::fs::write(&path, &want).unwrap();
    }
    let have = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        have == want,
        "docs/cli.md is stale: MPEDS_UPDATE_DOCS=1 cargo test --release --test cli_docs rewrites it"
    );
}

/// Every verb, as its argument list (`["reward", "train"]`).
fn verbs() -> Vec<Vec<String>> {
    fn walk(cmd: &clap::Command, path: Vec<String>, out: &mut Vec<Vec<String>>) {
        for sub in cmd.get_subcommands().filter(|s| s.get_name() != "help") {
            let mut p = path.clone();
            p.push(sub.get_name().to_string());
            if sub.has_subcommands() {
                walk(sub, p, out);
            } else {
                out.push(p);
            }
        }
    }
    let mut out = Vec::new();
    walk(&mpeds::cli::Cli::command(), Vec::new(), &mut out);
    out
}

#[test]
fn every_verb_follows_the_grammar() {
    let verbs = verbs();
    assert!(verbs.len() >= 24, "{verbs:?}");
    for verb in &verbs {
        let mut root = mpeds::cli::Cli::command();
        root.build();
        let mut cmd = &root;
        for name in verb {
            cmd = cmd.find_subcommand(name).unwrap();
        }
        let help = cmd.clone().render_long_help().to_string();
        let args: Vec<&clap::Arg> = cmd.get_arguments().collect();
        let long = |name: &str| args.iter().find(|a| a.get_long() == Some(name));
        // --json: one documented object.
        if let Some(a) = long("json") {
            let doc = a.get_help().map(|h| h.to_string()).unwrap_or_default();
            assert!(
                doc.starts_with("Print one JSON object on stdout's last line"),
                "{verb:?} --json: {doc}"
            );
        }
        // -o is --output, wherever a verb writes a new directory or file.
        if let Some(a) = args.iter().find(|a| a.get_short() == Some('o')) {
            assert_eq!(a.get_long(), Some("output"), "{verb:?}");
        }
        // One name per concept: a reward model is --reward-model, a policy --policy.
        for old in ["model", "out", "greedy", "with-actions", "updates-budget"] {
            assert!(long(old).is_none(), "{verb:?} still has --{old}");
        }
        // The help says what a flag does, not the history of measuring it.
        for history in [" s against ", "measured", "results/README"] {
            assert!(
                !help.contains(history),
                "{verb:?}'s help has {history:?}:\n{help}"
            );
        }
        assert!(help.contains("Example"), "{verb:?}'s help has no example");
    }
}

#[test]
fn prey_is_an_option_only_where_an_env_runs() {
    let root = mpeds::cli::Cli::command();
    assert!(root.get_arguments().all(|a| a.get_long() != Some("prey")));
    for verb in verbs() {
        let mut cmd = &root;
        for name in &verb {
            cmd = cmd.find_subcommand(name).unwrap();
        }
        let has = cmd.get_arguments().any(|a| a.get_long() == Some("prey"));
        let runs_env = matches!(
            verb.join(" ").as_str(),
            "demo" | "generate" | "eval" | "vdn train" | "env bench"
        );
        assert_eq!(has, runs_env, "{verb:?}");
    }
}

#[test]
fn usage_errors_are_one_line() {
    fails(mpeds().args(["filter", "--ratio"]), &["--ratio"]);
    fails(
        mpeds().args(["reward", "train", "--arch", "cnn", "x"]),
        &["cnn", "mlp, gru, linear"],
    );
    fails(mpeds().arg("frobnicate"), &["frobnicate"]);
}
