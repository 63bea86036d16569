//! docs/cli.md, generated from the clap definitions (tests/cli_docs.rs keeps it current).

use clap::CommandFactory;

/// The reference of every verb: a table of the verbs, then each verb's `--help`.
pub fn markdown() -> String {
    let mut root = super::Cli::command();
    root.build();
    let mut out = String::from(
        "# mpeds command reference\n\n\
         Generated from the command-line definitions by `tests/cli_docs.rs`; do not edit by\n\
         hand (`MPEDS_UPDATE_DOCS=1 cargo test --release --test cli_docs` rewrites it).\n\
         Every verb's `--help` prints the same text.\n\n\
         | verb | what it does |\n|---|---|\n",
    );
    let mut verbs = Vec::new();
    collect(&root, &mut verbs);
    for cmd in &verbs {
        let about = cmd.get_about().map(|a| a.to_string()).unwrap_or_default();
        out.push_str(&format!(
            "| [`{}`](#{}) | {} |\n",
            name(cmd),
            anchor(&name(cmd)),
            about.replace('|', "\\|")
        ));
    }
    for cmd in &mut verbs {
        out.push_str(&format!("\n## {}\n\n```text\n", name(cmd)));
        let help = cmd.render_long_help().to_string();
        for line in help.lines() {
            out.push_str(line.trim_end());
            out.push('\n');
        }
        out.push_str("```\n");
    }
    out
}

/// The verbs that do the work: leaves of the command tree, in the order of `--help`.
fn collect(cmd: &clap::Command, out: &mut Vec<clap::Command>) {
    for sub in cmd.get_subcommands() {
        if sub.get_name() == "help" {
            continue;
        }
        if sub.has_subcommands() {
            collect(sub, out);
        } else {
            out.push(sub.clone());
        }
    }
}

/// `mpeds reward train` from the built command's binary name `mpeds-reward-train`.
fn name(cmd: &clap::Command) -> String {
    cmd.get_bin_name()
        .unwrap_or_else(|| cmd.get_name())
        .to_string()
}

/// GitHub's anchor of a heading: lower case, spaces to '-', other punctuation dropped.
fn anchor(heading: &str) -> String {
    heading
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c.to_ascii_lowercase()),
            _ => None,
        })
        .collect()
}
