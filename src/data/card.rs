//! `card`: a Hugging Face dataset card for a dataset directory — `README.md` with
//! YAML front matter (license, tags, one `configs` entry per Parquet table, so that
//! `datasets.load_dataset(DIR, "steps")` loads it) and a body in the manner of
//! OG-MARL's dataset cards (env, spaces, lineage, episodes, transitions and returns
//! per source, joint state–action coverage), plus `returns.svg`, the return
//! distribution per source that the card embeds.
//!
//! The card is a pure function of the dataset (its manifest and tables) and of the
//! license: the same dataset gives the same bytes. It is not part of the dataset:
//! the manifest is left alone (its hashes identify the data, and the card quotes
//! them), so a card goes stale when `label` or `score` change the tables; run
//! `mpeds card` again.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::fmt::Write as _;
use std::path::Path;

use arrow::array::{Array, AsArray, FixedSizeListArray};
use arrow::datatypes::{Float32Type, UInt32Type, UInt8Type};

use super::returns::{return_stats, ReturnStats};
use super::schema::{self as col, Column};
use super::{atomic_write, DataError, Dataset, Result};
use super::{EPISODES_FILE, MANIFEST_FILE, PAIRS_FILE, STEPS_FILE};
use crate::env::TeamReturn;
use crate::plot::{step_chart_svg, Series};

pub const CARD_FILE: &str = "README.md";
pub const PLOT_FILE: &str = "returns.svg";
/// Marks the files `mpeds card` wrote (an HTML comment in README.md, an XML comment
/// in returns.svg): only such files are replaced without `--force`.
pub const MARKER: &str = "<!-- mpeds card -->";
/// The license when none is given: the Hub's "other" (no licence chosen).
pub const DEFAULT_LICENSE: &str = "other";
/// Decimals the observations are rounded to before counting unique pairs.
pub const COVERAGE_DECIMALS: i32 = 4;
/// Bins of the returns histogram, over the range of all returns.
pub const BINS: usize = 30;

#[derive(Clone, Debug)]
pub struct CardConfig {
    /// The Hub's license identifier (`mit`, `cc-by-4.0`, `other`, …).
    pub license: String,
    /// Replace a README.md or returns.svg that `mpeds card` did not write.
    pub force: bool,
}

impl Default for CardConfig {
    fn default() -> Self {
        CardConfig {
            license: DEFAULT_LICENSE.into(),
            force: false,
        }
    }
}

/// Unique (joint observation, joint action) pairs among `transitions` steps.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Coverage {
    pub unique: u64,
    pub transitions: u64,
}

impl Coverage {
    /// OG-MARL's joint SACo: unique pairs / transitions (0 for no transitions).
    pub fn saco(&self) -> f64 {
        if self.transitions == 0 {
            0.0
        } else {
            self.unique as f64 / self.transitions as f64
        }
    }
}

/// Counts unique (joint observation, joint action) rows, each hashed to 128 bits.
///
/// Each observation value x is rounded to 4 decimals as numpy's `np.round(x, 4)`
/// does (OG-MARL's `get_saco` rounds its (state, action) rows so before
/// `np.unique`): round half to even of x·10⁴. The product is taken in f64, exact
/// for every f32 input, where numpy multiplies in the array's f32; so a value within
/// an f32 rounding error of a half-way point can round the other way there. −0.0 and
/// 0.0 (and anything that rounds to either) are one value, as in numpy's
/// comparisons; every NaN is one value. A row's key is [`row_key`] of the rounded
/// values and the actions (blake3): with 128 bits, a collision among 10⁶ rows has a chance
/// of about 10¹²/2¹²⁹.
#[derive(Clone, Debug, Default)]
pub struct CoverageCounter {
    keys: HashSet<u128>,
    transitions: u64,
}

impl CoverageCounter {
    /// One transition: all agents' observations (padded, row-major) and actions.
    pub fn add(&mut self, obs: &[f32], action: &[u8]) {
        self.keys.insert(row_key(obs, action));
        self.transitions += 1;
    }

    pub fn coverage(&self) -> Coverage {
        Coverage {
            unique: self.keys.len() as u64,
            transitions: self.transitions,
        }
    }
}

/// x rounded to [`COVERAGE_DECIMALS`], as the bits of round-half-even(x·10⁴):
/// equal for values numpy's rounding makes equal, −0.0 folded into 0.0.
pub fn rounded_bits(x: f32) -> u64 {
    let y = (x as f64 * 10f64.powi(COVERAGE_DECIMALS)).round_ties_even();
    if y == 0.0 {
        0
    } else if y.is_nan() {
        f64::NAN.to_bits()
    } else {
        y.to_bits()
    }
}

/// The 128-bit key of one joint (observation, action) row: blake3 of the rounded
/// values, a separator and the actions, so a row's two parts cannot trade places.
pub fn row_key(obs: &[f32], action: &[u8]) -> u128 {
    let mut h = blake3::Hasher::new();
    for &x in obs {
        h.update(&rounded_bits(x).to_le_bytes());
    }
    h.update(&u64::MAX.to_le_bytes());
    h.update(action);
    let mut key = [0u8; 16];
    h.finalize_xof().fill(&mut key);
    u128::from_le_bytes(key)
}

/// What `write_card` wrote, for the command line.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CardSummary {
    pub readme: String,
    pub plot: String,
    pub episodes: u64,
    pub transitions: u64,
    pub coverage: Coverage,
    pub saco: f64,
    /// Per source, in name order.
    pub sources: BTreeMap<String, Coverage>,
}

/// The card's two files, as text.
pub struct Card {
    pub readme: String,
    pub svg: String,
    pub coverage: Coverage,
    pub source_coverage: BTreeMap<String, Coverage>,
}

/// Write `DIR/README.md` and `DIR/returns.svg` (each atomically; the plot first).
/// Refuses, before reading any table, to replace either if `mpeds card` did not
/// write it, unless `cfg.force`.
pub fn write_card(ds: &Dataset, cfg: &CardConfig) -> Result<CardSummary> {
    let readme = ds.dir.join(CARD_FILE);
    let plot = ds.dir.join(PLOT_FILE);
    check_license(&cfg.license).map_err(|m| DataError::new(&readme, m))?;
    if !cfg.force {
        for path in [&readme, &plot] {
            refuse_foreign(path)?;
        }
    }
    let card = render(ds, &cfg.license)?;
    atomic_write(&plot, card.svg.as_bytes())?;
    atomic_write(&readme, card.readme.as_bytes())?;
    Ok(CardSummary {
        readme: readme.display().to_string(),
        plot: plot.display().to_string(),
        episodes: ds.manifest.counts.episodes,
        transitions: card.coverage.transitions,
        coverage: card.coverage,
        saco: card.coverage.saco(),
        sources: card.source_coverage,
    })
}

/// A file that exists and does not carry [`MARKER`] is someone else's.
fn refuse_foreign(path: &Path) -> Result<()> {
    if !path.exists() {
        return Ok(());
    }
    let bytes = std::fs::read(path).map_err(|e| DataError::new(path, e))?;
    let ours = String::from_utf8_lossy(&bytes).contains(MARKER);
    if ours {
        Ok(())
    } else {
        Err(DataError::new(
            path,
            "exists and was not written by `mpeds card` (use --force to replace it)",
        ))
    }
}

/// A Hub license identifier: a letter, then letters, digits, `.`, `-`, `+` (a plain
/// YAML string scalar).
fn check_license(license: &str) -> std::result::Result<(), String> {
    let ok = license.starts_with(|c: char| c.is_ascii_alphabetic())
        && license
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '+'));
    if ok {
        Ok(())
    } else {
        Err(format!(
            "license '{license}' is not a Hub license identifier (e.g. mit, apache-2.0, cc-by-4.0, other)"
        ))
    }
}

/// Each episode's source (an index into the sorted source names) and true return.
struct Episodes {
    sources: Vec<String>,
    of_episode: HashMap<u32, usize>,
    returns: Vec<(usize, f32)>,
}

fn read_episodes(ds: &Dataset) -> Result<Episodes> {
    let path = ds.path(EPISODES_FILE);
    let cols = [col::EPISODE, col::SOURCE, col::TRUE_RETURN];
    let mut rows: Vec<(u32, String, f32)> = Vec::new();
    for batch in ds.batches(EPISODES_FILE, Some(&cols))? {
        let batch = batch?;
        let ids = batch
            .column_by_name(col::EPISODE)
            .expect("the reader gives canonical columns")
            .clone();
        let src = batch
            .column_by_name(col::SOURCE)
            .expect("the reader gives canonical columns")
            .clone();
        let ret = batch
            .column_by_name(col::TRUE_RETURN)
            .expect("the reader gives canonical columns")
            .clone();
        let (ids, src, ret) = (
            ids.as_primitive::<UInt32Type>(),
            src.as_string::<i32>(),
            ret.as_primitive::<Float32Type>(),
        );
        for i in 0..batch.num_rows() {
            rows.push((ids.value(i), src.value(i).to_string(), ret.value(i)));
        }
    }
    let sources: Vec<String> = rows
        .iter()
        .map(|r| r.1.clone())
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();
    let index: HashMap<&str, usize> = sources
        .iter()
        .enumerate()
        .map(|(i, s)| (s.as_str(), i))
        .collect();
    let mut of_episode = HashMap::with_capacity(rows.len());
    let mut returns = Vec::with_capacity(rows.len());
    for (e, s, r) in &rows {
        let k = index[s.as_str()];
        if of_episode.insert(*e, k).is_some() {
            return Err(DataError::new(
                &path,
                format!("episode id {e} appears twice; run `mpeds verify`"),
            ));
        }
        returns.push((k, *r));
    }
    Ok(Episodes {
        sources,
        of_episode,
        returns,
    })
}

/// Joint state–action coverage over all transitions and per source, streaming
/// steps.parquet (episode, obs, action only).
fn coverage(ds: &Dataset, eps: &Episodes) -> Result<(Coverage, Vec<Coverage>)> {
    let path = ds.path(STEPS_FILE);
    let dims = ds.dims();
    let (obs_len, agents) = (dims.agents * dims.obs_dim, dims.agents);
    let mut all = CoverageCounter::default();
    let mut per: Vec<CoverageCounter> = vec![CoverageCounter::default(); eps.sources.len()];
    let mut last: Option<(u32, usize)> = None;
    let cols = [col::EPISODE, col::OBS, col::ACTION];
    for batch in ds.batches(STEPS_FILE, Some(&cols))? {
        let batch = batch?;
        let ids = batch
            .column_by_name(col::EPISODE)
            .expect("the reader gives canonical columns")
            .clone();
        let obs = batch
            .column_by_name(col::OBS)
            .expect("the reader gives canonical columns")
            .clone();
        let act = batch
            .column_by_name(col::ACTION)
            .expect("the reader gives canonical columns")
            .clone();
        let ids = ids.as_primitive::<UInt32Type>();
        let obs: &FixedSizeListArray = obs.as_fixed_size_list();
        let act: &FixedSizeListArray = act.as_fixed_size_list();
        // Offsets into the children: a sliced list starts past the child's start.
        let (obs_off, act_off) = (obs.offset(), act.offset());
        let obs_values = obs.values().as_primitive::<Float32Type>().values();
        let act_values = act.values().as_primitive::<UInt8Type>().values();
        for i in 0..batch.num_rows() {
            let e = ids.value(i);
            let k = match last {
                Some((le, k)) if le == e => k,
                _ => {
                    let k = *eps.of_episode.get(&e).ok_or_else(|| {
                        DataError::new(
                            &path,
                            format!("step of episode {e}, which {EPISODES_FILE} lacks; run `mpeds verify`"),
                        )
                    })?;
                    last = Some((e, k));
                    k
                }
            };
            let o = &obs_values[(obs_off + i) * obs_len..(obs_off + i + 1) * obs_len];
            let a = &act_values[(act_off + i) * agents..(act_off + i + 1) * agents];
            let key = row_key(o, a);
            all.keys.insert(key);
            all.transitions += 1;
            per[k].keys.insert(key);
            per[k].transitions += 1;
        }
    }
    Ok((
        all.coverage(),
        per.iter().map(CoverageCounter::coverage).collect(),
    ))
}

/// The card and its plot, without writing anything.
pub fn render(ds: &Dataset, license: &str) -> Result<Card> {
    let readme_path = ds.dir.join(CARD_FILE);
    check_license(license).map_err(|m| DataError::new(&readme_path, m))?;
    let stats = return_stats(ds)?;
    let eps = read_episodes(ds)?;
    let (all, per) = coverage(ds, &eps)?;
    let steps_path = ds.path(STEPS_FILE);
    // The stats count transitions from the episodes' lengths, the coverage from the
    // step rows: a dataset where they differ is broken.
    for s in &stats {
        let c = match eps.sources.iter().position(|n| *n == s.source) {
            Some(k) => per[k],
            None if s.source == "(all)" => all,
            None => continue,
        };
        if c.transitions != s.steps {
            return Err(DataError::new(
                &steps_path,
                format!(
                    "{} step rows for '{}', its episodes' lengths sum to {}; run `mpeds verify`",
                    c.transitions, s.source, s.steps
                ),
            ));
        }
    }
    let source_coverage: BTreeMap<String, Coverage> = eps
        .sources
        .iter()
        .cloned()
        .zip(per.iter().copied())
        .collect();
    let svg = plot(ds, &eps)?;
    let readme = markdown(ds, license, &stats, all, &source_coverage);
    Ok(Card {
        readme,
        svg,
        coverage: all,
        source_coverage,
    })
}

/// The corners of a histogram's outline: from (edge 0, 0) up and along each bin
/// and back down to (last edge, 0).
fn stairs(edges: &[f64], counts: &[u64]) -> Vec<(f64, f64)> {
    let mut p = Vec::with_capacity(2 * counts.len() + 2);
    p.push((edges[0], 0.0));
    for (i, &c) in counts.iter().enumerate() {
        p.push((edges[i], c as f64));
        p.push((edges[i + 1], c as f64));
    }
    p.push((edges[counts.len()], 0.0));
    p
}

fn plot(ds: &Dataset, eps: &Episodes) -> Result<String> {
    let path = ds.dir.join(PLOT_FILE);
    let finite = eps.returns.iter().map(|r| r.1).filter(|r| r.is_finite());
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for r in finite {
        (lo, hi) = (lo.min(r as f64), hi.max(r as f64));
    }
    if lo > hi {
        (lo, hi) = (0.0, 1.0);
    }
    if hi - lo < 1e-9 {
        (lo, hi) = (lo - 0.5, hi + 0.5);
    }
    let width = (hi - lo) / BINS as f64;
    let edges: Vec<f64> = (0..=BINS).map(|i| lo + i as f64 * width).collect();
    let mut counts = vec![vec![0u64; BINS]; eps.sources.len()];
    for &(k, r) in &eps.returns {
        if r.is_finite() {
            let bin = (((r as f64 - lo) / width) as usize).min(BINS - 1);
            counts[k][bin] += 1;
        }
    }
    let series: Vec<Series> = eps
        .sources
        .iter()
        .zip(&counts)
        .map(|(name, c)| Series {
            name: format!("{name} ({} episodes)", c.iter().sum::<u64>()),
            points: stairs(&edges, c),
            dashed: false,
        })
        .collect();
    let title = format!(
        "{}: episode return per source ({BINS} bins)",
        ds.manifest.env.jaxmarl_id
    );
    let svg = step_chart_svg(&path, &title, "true_return", "episodes", &series)
        .map_err(|m| DataError::new(&path, m))?;
    // The marker goes just inside the root element (a comment there is valid SVG).
    Ok(match svg.find('>') {
        Some(end) => format!("{}\n{MARKER}{}", &svg[..=end], &svg[end + 1..]),
        None => format!("{MARKER}\n{svg}"),
    })
}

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
        STEPS_FILE => include_str!("../../schemas/steps.md"),
        EPISODES_FILE => include_str!("../../schemas/episodes.md"),
        _ => include_str!("../../schemas/pairs.md"),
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

fn markdown(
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
    let scenario = ds.env().scenario();
    let spec = scenario.spec();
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
    let _ = writeln!(
        w,
        "Offline multi-agent trajectories: {} episodes ({} transitions) of `{}`, \
         mpeds' port of JaxMARL 0.2.0's `{}` ({}), from {} source{}: {}.{pairs} \
         Made for offline multi-agent RL from human feedback; the tables are plain Parquet \
         (columns below).\n",
        m.counts.episodes,
        m.counts.steps,
        env.name,
        env.jaxmarl_id,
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
    let scenario = ds.env().scenario();
    let spec = scenario.spec();
    let _ = writeln!(w, "## Environment\n");
    let _ = writeln!(w, "| | |\n|---|---|");
    let _ = writeln!(w, "| env | `{}` (mpeds) |", env.name);
    let _ = writeln!(
        w,
        "| JaxMARL id | `{}` (JaxMARL 0.2.0 semantics) |",
        env.jaxmarl_id
    );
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
    let _ = writeln!(
        w,
        "| action space | discrete, per agent `Discrete({})`; `action` is u8[{}] (one per agent) |",
        env.num_actions,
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

fn lineage(w: &mut String, m: &super::Manifest) {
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

    fn coverage_of(rows: &[(&[f32], &[u8])]) -> Coverage {
        let mut c = CoverageCounter::default();
        for (o, a) in rows {
            c.add(o, a);
        }
        c.coverage()
    }

    #[test]
    fn coverage_counts_each_rounded_pair_once() {
        let rows: [(&[f32], &[u8]); 8] = [
            (&[0.1, 0.2], &[1, 2]),
            (&[0.1, 0.2], &[1, 2]),      // a duplicate
            (&[0.100_04, 0.2], &[1, 2]), // equal at 4 decimals
            (&[0.1, 0.2], &[2, 1]),      // another joint action
            (&[0.1001, 0.2], &[1, 2]),   // differs at the 4th decimal
            (&[0.0, 0.5], &[0, 0]),
            (&[-0.0, 0.5], &[0, 0]),      // −0.0 is 0.0
            (&[-0.000_01, 0.5], &[0, 0]), // rounds to −0.0
        ];
        let c = coverage_of(&rows);
        assert_eq!(
            c,
            Coverage {
                unique: 4,
                transitions: 8
            }
        );
        assert!((c.saco() - 0.5).abs() < 1e-12);
        assert_eq!(Coverage::default().saco(), 0.0);
    }

    #[test]
    fn rounding_is_numpy_round_half_even_at_four_decimals() {
        // Exact halves go to the even neighbour, as np.round does: 1/32 · 10⁴ = 312.5,
        // 3/32 · 10⁴ = 937.5.
        assert_eq!(rounded_bits(0.031_25), (312.0f64).to_bits());
        assert_eq!(rounded_bits(0.093_75), (938.0f64).to_bits());
        assert_eq!(rounded_bits(0.5), (5000.0f64).to_bits());
        assert_eq!(rounded_bits(0.123_44), (1234.0f64).to_bits());
        assert_eq!(rounded_bits(0.123_46), (1235.0f64).to_bits());
        assert_eq!(rounded_bits(-0.0), rounded_bits(0.0));
        assert_eq!(rounded_bits(-0.000_04), rounded_bits(0.0));
        assert_ne!(rounded_bits(0.000_1), rounded_bits(-0.000_1));
        assert_eq!(rounded_bits(f32::NAN), rounded_bits(-f32::NAN));
    }

    #[test]
    fn row_keys_separate_observations_from_actions() {
        assert_ne!(row_key(&[1.0], &[2]), row_key(&[1.0, 2.0], &[]));
        assert_ne!(row_key(&[0.1, 0.2], &[1, 2]), row_key(&[0.2, 0.1], &[1, 2]));
        assert_ne!(row_key(&[0.1, 0.2], &[1, 2]), row_key(&[0.1, 0.2], &[2, 1]));
        // Fixed: the same on every machine and run.
        assert_eq!(row_key(&[0.1, 0.2], &[1, 2]), row_key(&[0.1, 0.2], &[1, 2]));
    }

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
        assert!(check_license("cc-by-4.0").is_ok());
        assert!(check_license("a b").is_err());
        assert!(check_license("").is_err());
    }

    #[test]
    fn stairs_outline_every_bin() {
        let p = stairs(&[0.0, 1.0, 2.0], &[3, 1]);
        assert_eq!(
            p,
            vec![
                (0.0, 0.0),
                (0.0, 3.0),
                (1.0, 3.0),
                (1.0, 1.0),
                (2.0, 1.0),
                (2.0, 0.0)
            ]
        );
    }
}
