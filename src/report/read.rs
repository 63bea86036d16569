//! Reading a results directory into [`Results`]: every seed's return of every cell,
//! the reward models' held-out metrics and the normalisation anchors.
//!
//! A cell directory holds `seed-<k>/` directories, or one seed's files directly (the
//! one-seed layout of before seeds), read as seed 0. A missing file is no result; a
//! file that is there but unreadable stops the report with one line naming it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use serde::Deserialize;

use super::keys::{Agent, Cell, Env, Mix, Ratio, Seeds};
use crate::data::DataError;

/// The part of a [`crate::eval::EvalResult`] the paper's tables read. Not the whole
/// type: nothing else of an eval reaches a table, and result files written by hand
/// (the tests', an eval from elsewhere) carry `return_mean` alone.
#[derive(Deserialize)]
struct EvalReturn {
    return_mean: f64,
}

/// The reward model's held-out numbers the reports show, from its card's `metrics`;
/// `None` where missing or null. A view, not `reward::train::Metrics`: that type's
/// plain f64 fields are written as null when NaN (no held-out pairs) and would not
/// read back, and the report needs none of its other fields.
#[derive(Clone, Copy, Debug, Default, PartialEq, Deserialize)]
pub struct CardMetrics {
    pub val_pair_accuracy: Option<f64>,
    pub val_true_order_accuracy: Option<f64>,
    pub val_pearson: Option<f64>,
    pub val_spearman: Option<f64>,
}

/// The fields of a reward model's `card.json` (what `mpeds reward train` writes; the
/// results' `rm.json`) that the reports read.
#[derive(Clone, Debug, Default, Deserialize)]
pub struct RewardCard {
    metrics: Option<CardMetrics>,
    data: Option<CardData>,
}

#[derive(Clone, Debug, Default, Deserialize)]
struct CardData {
    pairs: Option<u64>,
}

impl RewardCard {
    pub fn metrics(&self) -> CardMetrics {
        self.metrics.unwrap_or_default()
    }

    /// Labelled pairs the model was trained with (training and held out).
    pub fn pairs(&self) -> Option<u64> {
        self.data.as_ref().and_then(|d| d.pairs)
    }
}

/// `path` as a `T`, `None` when there is no such file. JSON of the wrong shape is
/// told apart from text that is not JSON: `wrong_shape` says what was expected,
/// given what is wrong.
pub fn read_file<T: DeserializeOwned>(
    path: &Path,
    wrong_shape: impl FnOnce(&str) -> String,
) -> Result<Option<T>, DataError> {
    let bytes = match std::fs::read(path) {
        Ok(bytes) => bytes,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(DataError::new(path, format!("cannot read: {e}"))),
    };
    // Through a Value: its parse errors are the ones reports gave before, and serde's
    // derive would read an array as the fields in order, where only an object is a
    // result file.
    let value: serde_json::Value = serde_json::from_slice(&bytes)
        .map_err(|e| DataError::new(path, format!("not valid JSON: {e}")))?;
    if !value.is_object() {
        return Err(DataError::new(path, wrong_shape("not a JSON object")));
    }
    T::deserialize(value)
        .map(Some)
        .map_err(|e| DataError::new(path, wrong_shape(&e.to_string())))
}

/// A reward model's card at `path`, `None` when there is none.
pub fn read_card(path: &Path) -> Result<Option<RewardCard>, DataError> {
    read_file(path, |why| format!("not a reward model's card: {why}"))
}

/// The `return_mean` of a `mpeds eval --json` output at `path`.
pub(super) fn read_return(path: &Path) -> Result<Option<f64>, DataError> {
    // Only return_mean can be wrong here: the message says so, as it did before.
    let eval: Option<EvalReturn> = read_file(path, |_| {
        "no return_mean (not `mpeds eval --json` output?)".to_string()
    })?;
    Ok(eval.map(|e| e.return_mean))
}

/// The `seed-<k>` directories in `dir`, by k (none when `dir` does not exist). Other
/// entries are not ours to judge; a `seed-` name that is not a seed is a mistake.
fn seed_dirs(dir: &Path) -> Result<Vec<(u64, PathBuf)>, DataError> {
    let entries = match std::fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(DataError::new(dir, format!("cannot read: {e}"))),
    };
    let mut seeds = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| DataError::new(dir, format!("cannot read: {e}")))?;
        let name = entry.file_name();
        let Some(suffix) = name.to_str().and_then(|n| n.strip_prefix("seed-")) else {
            continue;
        };
        let path = entry.path();
        if !path.is_dir() {
            continue;
        }
        // Digits only: u64's parser would take "+1" as well.
        let k = Some(suffix)
            .filter(|s| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit()))
            .and_then(|s| s.parse::<u64>().ok())
            .ok_or_else(|| {
                DataError::new(
                    &path,
                    "not a seed directory: the name must be seed-<k>, k a non-negative integer",
                )
            })?;
        seeds.push((k, path));
    }
    seeds.sort();
    if let Some(w) = seeds.windows(2).find(|w| w[0].0 == w[1].0) {
        return Err(DataError::new(
            &w[1].1,
            format!(
                "a second directory for seed {} (beside {})",
                w[0].0,
                w[0].1.display()
            ),
        ));
    }
    Ok(seeds)
}

/// `read(path)` of `file` for every seed of the cell directory `dir` that has it:
/// `dir/seed-<k>/file`, or `dir/file` as seed 0 where `dir` has no seed directories.
pub(super) fn read_seeds<T>(
    dir: &Path,
    file: &str,
    read: impl Fn(&Path) -> Result<Option<T>, DataError>,
) -> Result<Vec<(u64, T)>, DataError> {
    let seeds = seed_dirs(dir)?;
    let paths: Vec<(u64, PathBuf)> = if seeds.is_empty() {
        vec![(0, dir.join(file))]
    } else {
        seeds.into_iter().map(|(k, d)| (k, d.join(file))).collect()
    };
    let mut out = Vec::new();
    for (k, path) in paths {
        if let Some(v) = read(&path)? {
            out.push((k, v));
        }
    }
    Ok(out)
}

/// An env's normalisation anchors as found: the `return_mean` of
/// `<env>/anchors/random.json` (the uniform-random policy) and `expert.json` (the
/// shipped expert), `None` where the file is missing.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AnchorFiles {
    pub random: Option<f64>,
    pub expert: Option<f64>,
}

/// Everything a results directory holds for the paper's tables.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Results {
    /// Every seed's `return_mean` of every cell with at least one file.
    pub returns: BTreeMap<Cell, Seeds>,
    /// The reward models' held-out metrics of every (env, mix) with a card, by seed.
    pub cards: BTreeMap<(Env, Mix), Vec<CardMetrics>>,
    /// Every env's anchors (both `None` where it has no anchors directory).
    pub anchors: BTreeMap<Env, AnchorFiles>,
}

impl Results {
    /// The seeds of `cell`, empty without results.
    pub fn seeds(&self, cell: Cell) -> &[(u64, f64)] {
        self.returns.get(&cell).map(Vec::as_slice).unwrap_or(&[])
    }

    pub fn anchors(&self, env: Env) -> AnchorFiles {
        self.anchors.get(&env).copied().unwrap_or_default()
    }

    /// Whether `env` has any result file of `agents`.
    pub fn has_returns(&self, env: Env, agents: &[Agent]) -> bool {
        self.returns
            .keys()
            .any(|c| c.env == env && agents.contains(&c.agent))
    }

    /// Whether `env` has results: any agent's file or a reward model's card (anchors
    /// alone are none: they are there before any cell's run).
    pub fn has_results(&self, env: Env) -> bool {
        self.has_returns(env, &Agent::ALL) || self.cards.keys().any(|(e, _)| *e == env)
    }
}

/// Reads the results directory `results`: `<env>/<mix>/<ratio>/[seed-<k>/]<agent>.json`,
/// `<env>/<mix>/[seed-<k>/]rm.json` and `<env>/anchors/{random,expert}.json`.
pub fn read(results: &Path) -> Result<Results, DataError> {
    let mut out = Results::default();
    // Agent by agent, then env, then card and anchors: of several bad files, the
    // one named is the one reports named before.
    for agent in Agent::ALL {
        for env in Env::all() {
            for mix in Mix::ALL {
                for ratio in Ratio::ALL {
                    let dir = results.join(env.dir()).join(mix.dir()).join(ratio.dir());
                    let seeds = read_seeds(&dir, &agent.file(), read_return)?;
                    if !seeds.is_empty() {
                        out.returns.insert(Cell::new(env, mix, ratio, agent), seeds);
                    }
                }
            }
        }
    }
    for env in Env::all() {
        for mix in Mix::ALL {
            let dir = results.join(env.dir()).join(mix.dir());
            let cards = read_seeds(&dir, "rm.json", read_card)?;
            if !cards.is_empty() {
                let metrics = cards.iter().map(|(_, c)| c.metrics()).collect();
                out.cards.insert((env, mix), metrics);
            }
        }
        let anchor = |which: &str| {
            read_return(
                &results
                    .join(env.dir())
                    .join("anchors")
                    .join(format!("{which}.json")),
            )
        };
        let random = anchor("random")?;
        let expert = anchor("expert")?;
        out.anchors.insert(env, AnchorFiles { random, expert });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn put(path: &Path, text: &str) {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, text).unwrap();
    }

    #[test]
    fn grids_read_eval_output_and_name_a_bad_file() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("tag/mix-expert/0.8");
        put(&dir.join("bc.json"), r#"{"return_mean": 31.25}"#);
        let r = read(tmp.path()).unwrap();
        let cell = Cell::new(Env::Tag, Mix::MixExpert, Ratio::Keep80, Agent::Bc);
        assert_eq!(r.seeds(cell), [(0, 31.25)], "one seed, the old layout");
        assert_eq!(r.returns.len(), 1);
        put(&dir.join("vdn.json"), r#"{"mean": 1}"#);
        let err = read(tmp.path()).unwrap_err().to_string();
        assert!(
            err.contains("vdn.json") && err.contains("return_mean"),
            "{err}"
        );
        put(&dir.join("vdn.json"), r#"{"return_mean": 1"#);
        let err = read(tmp.path()).unwrap_err().to_string();
        assert!(err.contains("vdn.json: not valid JSON: EOF"), "{err}");
        // not the fields in order, as serde's derive would read an array
        put(&dir.join("vdn.json"), "[1.5]");
        let err = read(tmp.path()).unwrap_err().to_string();
        assert!(err.contains("vdn.json: no return_mean"), "{err}");
    }

    #[test]
    fn seed_directories_are_the_seeds_of_a_cell() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("spread/diversified/1.0");
        for (k, v) in [(10, -22.0), (2, -21.0), (0, -20.0)] {
            put(
                &dir.join(format!("seed-{k}/bc.json")),
                &format!(r#"{{"return_mean": {v}}}"#),
            );
        }
        // no bc.json in seed 5; a file beside the seed dirs and other entries do not count
        std::fs::create_dir_all(dir.join("seed-5")).unwrap();
        put(&dir.join("bc.json"), r#"{"return_mean": 99}"#);
        put(&dir.join("notes/bc.json"), r#"{"return_mean": 98}"#);
        put(&dir.join("seed-file"), "a file, not a seed directory");
        let r = read(tmp.path()).unwrap();
        let cell = Cell::new(Env::Spread, Mix::Diversified, Ratio::Keep100, Agent::Bc);
        assert_eq!(r.seeds(cell), [(0, -20.0), (2, -21.0), (10, -22.0)]);

        std::fs::create_dir_all(dir.join("seed-01")).unwrap();
        put(&dir.join("seed-01/bc.json"), r#"{"return_mean": 1}"#);
        std::fs::create_dir_all(dir.join("seed-1")).unwrap();
        let err = read(tmp.path()).unwrap_err().to_string();
        assert!(err.contains("seed-1") && err.contains("seed 1"), "{err}");
        std::fs::remove_dir_all(dir.join("seed-01")).unwrap();

        for bad in ["seed-x", "seed-", "seed-+3", "seed--1"] {
            std::fs::create_dir_all(dir.join(bad)).unwrap();
            let err = read(tmp.path()).unwrap_err().to_string();
            assert!(
                err.contains(&format!("1.0/{bad}")) && err.contains("seed-<k>"),
                "{bad}: {err}"
            );
            assert_eq!(err.lines().count(), 1);
            std::fs::remove_dir(dir.join(bad)).unwrap();
        }
    }

    #[test]
    fn cards_and_anchors_are_read_by_env() {
        let tmp = tempfile::tempdir().unwrap();
        let mix = tmp.path().join("reference/pure-expert");
        put(
            &mix.join("seed-0/rm.json"),
            r#"{"metrics": {"val_spearman": 0.5, "val_pearson": null}}"#,
        );
        put(&mix.join("seed-1/rm.json"), r#"{"data": {"pairs": 7}}"#);
        put(
            &tmp.path().join("reference/anchors/expert.json"),
            r#"{"return_mean": -10}"#,
        );
        let r = read(tmp.path()).unwrap();
        let cards = &r.cards[&(Env::Reference, Mix::PureExpert)];
        assert_eq!(cards[0].val_spearman, Some(0.5));
        assert_eq!(cards[0].val_pearson, None);
        assert_eq!(cards[1], CardMetrics::default());
        assert!(r.has_results(Env::Reference) && !r.has_results(Env::Spread));
        assert!(!r.has_returns(Env::Reference, &Agent::ALL));
        let a = r.anchors(Env::Reference);
        assert_eq!((a.random, a.expert), (None, Some(-10.0)));
        put(
            &mix.join("seed-1/rm.json"),
            r#"{"metrics": {"val_spearman": "high"}}"#,
        );
        let err = read(tmp.path()).unwrap_err().to_string();
        assert!(
            err.contains("seed-1/rm.json: not a reward model's card") && err.lines().count() == 1,
            "{err}"
        );
    }

    #[test]
    fn the_views_read_what_mpeds_writes() {
        let eval = crate::eval::EvalResult {
            agents: Vec::new(),
            env: "spread".into(),
            episodes: 10,
            policy: "random".into(),
            return_mean: -31.25,
            return_std: 2.5,
            sample: false,
            seed: 3,
        };
        let json = serde_json::to_string(&eval).unwrap();
        let view: EvalReturn = serde_json::from_str(&json).unwrap();
        assert_eq!(view.return_mean, eval.return_mean);

        // a card's metrics as `reward train` writes them; NaN is written as null
        let metrics = crate::reward::train::Metrics {
            val_loss: 0.5,
            val_preference_loss: 0.4,
            val_pair_accuracy: f64::NAN,
            train_pair_accuracy: 0.9,
            val_true_order_accuracy: Some(0.8),
            val_pearson: None,
            val_spearman: Some(0.7),
        };
        let card = serde_json::json!({ "metrics": metrics, "data": { "pairs": 120 } });
        let view: RewardCard = serde_json::from_value(card).unwrap();
        assert_eq!(
            view.metrics(),
            CardMetrics {
                val_pair_accuracy: None,
                val_true_order_accuracy: Some(0.8),
                val_pearson: None,
                val_spearman: Some(0.7),
            }
        );
        assert_eq!(view.pairs(), Some(120));
    }
}

#[cfg(test)]
impl Results {
    /// `self` with `values` as seeds 0, 1, … of `cell`.
    pub fn with(mut self, cell: Cell, values: &[f64]) -> Self {
        let seeds = values
            .iter()
            .enumerate()
            .map(|(k, &v)| (k as u64, v))
            .collect();
        self.returns.insert(cell, seeds);
        self
    }

    /// `self` with `env`'s anchors.
    pub fn with_anchors(mut self, env: Env, random: f64, expert: f64) -> Self {
        let files = AnchorFiles {
            random: Some(random),
            expert: Some(expert),
        };
        self.anchors.insert(env, files);
        self
    }
}
