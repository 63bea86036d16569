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

mod coverage;
mod markdown;

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use arrow::array::AsArray;
use arrow::datatypes::{Float32Type, UInt32Type};

use super::returns::return_stats;
use super::schema as col;
use super::{atomic_write, DataError, Dataset, Result};
use super::{EPISODES_FILE, STEPS_FILE};
use crate::plot::{step_chart_svg, Series};
use coverage::coverage;
pub use coverage::{rounded_bits, row_key, Coverage, CoverageCounter};
use markdown::markdown;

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
pub(super) struct Episodes {
    pub(super) sources: Vec<String>,
    pub(super) of_episode: HashMap<u32, usize>,
    pub(super) returns: Vec<(usize, f32)>,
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

#[cfg(test)]
mod tests {
    use super::*;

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

    #[test]
    fn licenses_are_hub_identifiers() {
        assert!(check_license("cc-by-4.0").is_ok());
        assert!(check_license("a b").is_err());
        assert!(check_license("").is_err());
    }
}
