//! The card's README.md text: YAML front matter for the Hub, then the body.

use std::collections::{BTreeMap, HashMap};
use std::fmt::Write as _;

use super::{Coverage, BINS, COVERAGE_DECIMALS, DEFAULT_LICENSE, MARKER};
use crate::data::returns::ReturnStats;
use crate::data::schema::{self as col, Column};
use crate::data::{Dataset, EPISODES_FILE, MANIFEST_FILE, PAIRS_FILE, STEPS_FILE};
use crate::env::TeamReturn;

/// The Hub's size category of `n` rows.
fn size_category(n: u64) -> &'static str {
    const CATS: [(u64, &str); 10] = [
        (1_000, "n<1K"),
        (10_000, "1K<n<10K"),
        (100_000, "10K<n<100K"),
        (1_000_000, "100K<n<1M"),
        (10_000_000, "1M<n<10M"),
        (100_000_000, "10M<n<100M"),
        (1_000_000_000, "100M<n<1B"),
        (10_000_000_000, "1B<n<10B"),
        (100_000_000_000, "10B<n<100B"),
        (1_000_000_000_000, "100B<n<1T"),
    ];
    CATS.iter()
        .find(|(limit, _)| n < *limit)
        .map(|c| c.1)
        .unwrap_or("n>1T")
}

/// A YAML scalar for any string: JSON's double-quoted form is valid YAML.
fn yaml_str(s: &str) -> String {
    serde_json::to_string(s).expect("a string serialises")
}

/// Inline code that survives backticks in `s`.
fn code(s: &str) -> String {
    let mut run = 0;
    let mut longest = 0;
    for c in s.chars() {
        run = if c == '`' { run + 1 } else { 0 };
        longest = longest.max(run);
    }
    let fence = "`".repeat(longest + 1);
    let pad = if s.starts_with('`') || s.ends_with('`') {
        " "
    } else {
        ""
    };
    format!("{fence}{pad}{s}{pad}{fence}")
}

/// A table cell: pipes escaped, one line.
fn cell(s: &str) -> String {
    s.replace('|', "\\|").replace(['\n', '\r'], " ")
}

/// A shell word: bare when it is plain, single-quoted otherwise.
fn shell_word(s: &str) -> String {
    let plain = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=:,+@%".contains(c));
    if plain {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// The (table, config) pairs the card describes: steps first (the default).
fn tables(ds: &Dataset) -> Vec<(&'static str, &'static str, &'static [Column])> {
    let mut t = vec![
        (STEPS_FILE, "steps", col::STEPS),
        (EPISODES_FILE, "episodes", col::EPISODES),
    ];
    if ds.has_pairs() && ds.path(PAIRS_FILE).is_file() {
        t.push((PAIRS_FILE, "pairs", col::PAIRS));
    }
    t
}

/// schemas/*.md, the tables' documentation, with headings moved under the card's.
fn schema_doc(file: &str) -> String {
    let text = match file {
        STEPS_FILE => include_str!("../../../schemas/steps.md"),
        EPISODES_FILE => include_str!("../../../schemas/episodes.md"),
        _ => include_str!("../../../schemas/pairs.md"),
    };
    text.lines()
        .map(|l| {
            if l.starts_with('#') {
                format!("##{l}")
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn front_matter(ds: &Dataset, license: &str, sources: &[&str]) -> String {
    let m = &ds.manifest;
    let mut y = String::new();
    let w = &mut y;
    let _ = writeln!(w, "---");
    let _ = writeln!(w, "license: {license}");
    let _ = writeln!(
        w,
        "pretty_name: {}",
        yaml_str(&format!(
            "mpeds {} ({}): {}",
            m.env.name,
            m.env.jaxmarl_id,
            sources.join(", ")
        ))
    );
    let _ = writeln!(w, "task_categories:\n- reinforcement-learning");
    let _ = writeln!(w, "tags:");
    let mut tags: Vec<String> = [
        "multi-agent-reinforcement-learning",
        "offline-reinforcement-learning",
        "reinforcement-learning",
        "rlhf",
        "mpe",
        "multi-agent-particle-environment",
        "jaxmarl",
        "mpeds",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    if ds.has_pairs() {
        tags.push("preference-learning".into());
    }
    tags.push(m.env.name.clone());
    tags.push(m.env.jaxmarl_id.clone());
    for t in &tags {
        let _ = writeln!(w, "- {}", yaml_str(t));
    }
    let _ = writeln!(
        w,
        "size_categories:\n- {}",
        yaml_str(size_category(m.counts.steps))
    );
    let _ = writeln!(w, "configs:");
    for (i, (file, name, _)) in tables(ds).iter().enumerate() {
        let _ = writeln!(w, "- config_name: {name}");
        let _ = writeln!(w, "  data_files:");
        let _ = writeln!(w, "  - split: train");
        let _ = writeln!(w, "    path: {file}");
        if i == 0 {
            let _ = writeln!(w, "  default: true");
        }
    }
    let _ = writeln!(w, "---");
    y
}

pub(super) fn markdown(
    ds: &Dataset,
    license: &str,
    stats: &[ReturnStats],
    all: Coverage,
    per: &BTreeMap<String, Coverage>,
) -> String {
    let sources: Vec<&str> = per.keys().map(String::as_str).collect();
    let mut s = front_matter(ds, license, &sources);
    intro(&mut s, ds, &sources);
    environment(&mut s, ds);
    returns(&mut s, stats, all, per);
    coverage_note(&mut s, all);
    lineage(&mut s, &ds.manifest);
    files(&mut s, ds);
    loading(&mut s, ds);
    let _ = writeln!(
        s,
        "## License\n\n`{license}`{}.",
        if license == DEFAULT_LICENSE {
            " (none chosen: `mpeds card --license ID` sets one)"
        } else {
            ""
        }
    );
    s
}

fn intro(w: &mut String, ds: &Dataset, sources: &[&str]) {
    let m = &ds.manifest;
    let env = &m.env;
    let spec = ds.spec();
    let _ = writeln!(w, "{MARKER}");
    let _ = writeln!(
        w,
        "<!-- Written by `mpeds card` from {MANIFEST_FILE} and the tables; `mpeds card DIR` rewrites it. -->\n"
    );
    let _ = writeln!(w, "# mpeds dataset: {} ({})\n", env.name, env.jaxmarl_id);
    let pairs = match m.counts.pairs {
        Some(p) if ds.has_pairs() => format!(
            " It carries {p} simulated preference labels over pairs of episodes \
             (`{PAIRS_FILE}`, from `mpeds label`)."
        ),
        _ => String::new(),
    };
    // A foreign spec's env is not mpeds' port of anything: say where it comes from.
    let what = match spec.kind {
        Some(_) => format!("mpeds' port of JaxMARL 0.2.0's `{}`", env.jaxmarl_id),
        None if env.jaxmarl_id.is_empty() => "an env mpeds does not simulate".to_string(),
        None => format!("an env mpeds does not simulate (`{}`)", env.jaxmarl_id),
    };
    let _ = writeln!(
        w,
        "Offline multi-agent trajectories: {} episodes ({} transitions) of `{}`, \
         {what} ({}), from {} source{}: {}.{pairs} \
         Made for offline multi-agent RL from human feedback; the tables are plain Parquet \
         (columns below).\n",
        m.counts.episodes,
        m.counts.steps,
        env.name,
        spec.summary,
        sources.len(),
        if sources.len() == 1 { "" } else { "s" },
        sources
            .iter()
            .map(|s| code(s))
            .collect::<Vec<_>>()
            .join(", "),
    );
}

fn environment(w: &mut String, ds: &Dataset) {
    let env = &ds.manifest.env;
    let spec = ds.spec();
    let _ = writeln!(w, "## Environment\n");
    let _ = writeln!(w, "| | |\n|---|---|");
    let _ = writeln!(w, "| env | `{}` (mpeds) |", env.name);
    if spec.kind.is_some() {
        let _ = writeln!(
            w,
            "| JaxMARL id | `{}` (JaxMARL 0.2.0 semantics) |",
            env.jaxmarl_id
        );
    } else {
        let _ = writeln!(
            w,
            "| origin | `{}` (a foreign spec: mpeds has its data, not a simulator) |",
            env.jaxmarl_id
        );
    }
    let _ = writeln!(
        w,
        "| agents | {}: {} |",
        env.agents.len(),
        env.agents
            .iter()
            .map(|a| code(a))
            .collect::<Vec<_>>()
            .join(", ")
    );
    // Each agent's own count where they differ (speaker-listener, world-comm).
    let counts = if spec.heterogeneous_actions() {
        let each: Vec<String> = spec
            .actions
            .iter()
            .map(|a| format!("`Discrete({a})`"))
            .collect();
        format!("per agent {}", each.join(", "))
    } else {
        format!("per agent `Discrete({})`", env.num_actions)
    };
    let _ = writeln!(
        w,
        "| action space | discrete, {counts}; `action` is u8[{}] (one per agent) |",
        env.agents.len()
    );
    let dims: Vec<String> = env.obs_dims.iter().map(|d| d.to_string()).collect();
    let _ = writeln!(
        w,
        "| observation space | per agent `Box(float32)`, obs_dims [{}]; `obs` is f32[{}·{}]: \
         each agent's observation zero-padded to obs_dim {}, row-major [agent][k] |",
        dims.join(", "),
        env.agents.len(),
        env.obs_dim,
        env.obs_dim
    );
    let _ = writeln!(
        w,
        "| episode length | {} transitions (a time limit: truncation, not termination) |",
        env.episode_len
    );
    let team = match spec.team {
        TeamReturn::MeanOverAgents => "the mean over agents of their returns".to_string(),
        TeamReturn::SumOverAgents => "the sum over agents of their returns".to_string(),
        TeamReturn::MeanOverFirst(n) => {
            format!("the mean over the first {n} agents (the adversaries) of their returns")
        }
    };
    let _ = writeln!(
        w,
        "| return | `true_return`: Σ over the episode of `true_reward`, {team} |\n"
    );
}

fn returns(w: &mut String, stats: &[ReturnStats], all: Coverage, per: &BTreeMap<String, Coverage>) {
    let _ = writeln!(w, "## Episodes, transitions and returns per source\n");
    let scored = stats.iter().any(|s| s.pred_mean.is_some());
    let _ = write!(
        w,
        "| source | episodes | transitions | return mean ± std | min | max | joint SACo |"
    );
    let _ = writeln!(w, "{}", if scored { " pred_return mean |" } else { "" });
    let _ = writeln!(
        w,
        "|---|---:|---:|---:|---:|---:|---:|{}",
        if scored { "---:|" } else { "" }
    );
    for st in stats {
        let (name, cov) = if st.source == "(all)" {
            ("**all**".to_string(), all)
        } else {
            (
                cell(&code(&st.source)),
                per.get(&st.source).copied().unwrap_or_default(),
            )
        };
        let _ = write!(
            w,
            "| {name} | {} | {} | {:.3} ± {:.3} | {:.3} | {:.3} | {:.4} |",
            st.episodes,
            st.steps,
            st.mean,
            st.std,
            st.min,
            st.max,
            cov.saco()
        );
        if scored {
            let p = st
                .pred_mean
                .map(|p| format!("{p:.3}"))
                .unwrap_or_else(|| "–".into());
            let _ = write!(w, " {p} |");
        }
        let _ = writeln!(w);
    }
    let _ = writeln!(
        w,
        "\nReturns are ground truth (`true_return`, the per-agent team return); std is the \
         population standard deviation (ddof 0). The numbers are `mpeds inspect`'s.\n"
    );
    let _ = writeln!(
        w,
        "![Episode return per source: a histogram of {BINS} bins over the range of all returns](returns.svg)\n"
    );
}

fn coverage_note(w: &mut String, all: Coverage) {
    let _ = writeln!(w, "## Joint state–action coverage\n");
    let _ = writeln!(
        w,
        "Joint SACo (OG-MARL's `get_saco`): unique (joint observation, joint action) pairs \
         over all transitions, divided by the number of transitions: {} / {} = **{:.4}**. \
         The joint observation (all agents' `obs`, padded) stands in for OG-MARL's global \
         state, which these tables do not store. Observations are rounded to {COVERAGE_DECIMALS} \
         decimals as `np.round` does (round half to even of x·10⁴; mpeds scales in f64, \
         numpy in f32, so values within an f32 rounding error of a half-way point may round \
         differently), and −0.0 counts as 0.0. Pairs are counted by a 128-bit hash of the \
         rounded row (collisions: about n²/2¹²⁹). Per source, the same over that source's \
         transitions (the table above).\n",
        all.unique,
        all.transitions,
        all.saco()
    );
}

fn lineage(w: &mut String, m: &crate::data::Manifest) {
    let _ = writeln!(w, "## How the data was generated\n");
    let _ = writeln!(
        w,
        "The lineage in `{MANIFEST_FILE}`, oldest first: every mpeds verb that made or \
         changed the data, with its arguments and seed (commands as they were typed; \
         paths are the machine's where they ran).\n"
    );
    for (i, step) in m.lineage.iter().enumerate() {
        let seed = step
            .seed
            .map(|s| format!("seed {s}"))
            .unwrap_or_else(|| "no seed".into());
        let _ = writeln!(
            w,
            "{}. `{}` — {seed}, mpeds {}\n",
            i + 1,
            step.verb,
            step.mpeds_version
        );
        let line = std::iter::once("mpeds".to_string())
            .chain(step.args.iter().map(|a| shell_word(a)))
            .collect::<Vec<_>>()
            .join(" ");
        let ticks = line
            .split(|c| c != '`')
            .map(str::len)
            .max()
            .unwrap_or(0)
            .max(2)
            + 1;
        let fence = "`".repeat(ticks);
        let _ = writeln!(w, "   {fence}sh\n   {line}\n   {fence}\n");
        if !step.parents.is_empty() {
            let parents: Vec<String> = step
                .parents
                .iter()
                .map(|p| {
                    let name = p
                        .name
                        .as_deref()
                        .map(|n| format!("{} = ", code(n)))
                        .unwrap_or_default();
                    let short: String = p.sha256.chars().take(16).collect();
                    format!("{name}{} (sha256 `{short}…`)", code(&p.path))
                })
                .collect();
            let _ = writeln!(w, "   Inputs: {}.\n", parents.join("; "));
        }
    }
}

fn files(w: &mut String, ds: &Dataset) {
    let m = &ds.manifest;
    let env = &m.env;
    let _ = writeln!(w, "## Files\n");
    let _ = writeln!(
        w,
        "| file | config | rows | bytes | sha256 |\n|---|---|---:|---:|---|"
    );
    let configs: HashMap<&str, &str> = tables(ds).iter().map(|t| (t.0, t.1)).collect();
    for (name, t) in &m.tables {
        let _ = writeln!(
            w,
            "| `{}` | {} | {} | {} | `{}` |",
            cell(name),
            configs.get(name.as_str()).copied().unwrap_or("–"),
            t.rows,
            t.bytes,
            t.sha256
        );
    }
    let _ = writeln!(
        w,
        "| `{MANIFEST_FILE}` | – | – | – | env, counts, composition, lineage, these hashes |\n"
    );
    let _ = writeln!(
        w,
        "`mpeds verify DIR` recomputes the hashes and checks the invariants (ids, t = 0..{}, \
         sums, ranges).\n",
        env.episode_len - 1
    );
}

fn loading(w: &mut String, ds: &Dataset) {
    let m = &ds.manifest;
    let env = &m.env;
    let _ = writeln!(w, "## Loading\n");
    let _ = writeln!(w, "```python");
    let _ = writeln!(w, "from datasets import load_dataset");
    for (_, name, _) in tables(ds) {
        let _ = writeln!(
            w,
            "{name} = load_dataset(\"path/to/this/directory\", \"{name}\", split=\"train\")"
        );
    }
    let _ = writeln!(w, "\nimport polars as pl");
    let _ = writeln!(
        w,
        "steps = pl.scan_parquet(\"{STEPS_FILE}\")  # obs: Array(Float32, {})",
        env.agents.len() * env.obs_dim
    );
    let _ = writeln!(w, "```\n");
    let _ = writeln!(
        w,
        "Steps are sorted by (`episode`, `t`); an episode's rows are t = 0..{}, and the \
         observation after its last step is the episode's `final_obs`. Columns named \
         `true_*` are ground truth: offline learners from feedback should read `obs`, \
         `action` and the pairs only.\n",
        env.episode_len - 1
    );

    // Columns.
    let _ = writeln!(w, "## Columns\n");
    let _ = writeln!(
        w,
        "Here `agents` = {} and `obs_dim` = {}. Schema version {}.\n",
        env.agents.len(),
        env.obs_dim,
        m.schema_version
    );
    for (file, _, _) in tables(ds) {
        let _ = writeln!(w, "{}\n", schema_doc(file).trim_end());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaml_and_markdown_quoting() {
        assert_eq!(yaml_str("a: b"), "\"a: b\"");
        assert_eq!(code("x"), "`x`");
        assert_eq!(code("a`b"), "``a`b``");
        assert_eq!(cell("a|b"), "a\\|b");
        assert_eq!(shell_word("--seed"), "--seed");
        assert_eq!(shell_word("a b"), "'a b'");
        assert_eq!(shell_word("it's"), "'it'\\''s'");
        assert_eq!(size_category(999), "n<1K");
        assert_eq!(size_category(7800), "1K<n<10K");
        assert_eq!(size_category(998_400), "100K<n<1M");
    }
}
