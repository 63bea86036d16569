//! Gold pairs: the quality control of people's labels. A share of an annotation
//! session's queue is pairs whose true returns differ clearly, so that each
//! annotator's answers to them measure how careful they are.
//!
//! With `label` (the simulated human), this is the only labelling-side reader of
//! ground truth, and it reads it for two things only: which pairs are gold, and which
//! side of each is better. Nothing of it reaches the page (a gold pair is sent like
//! any other), and gold answers never become labels: `annotate --merge` leaves them
//! out, and only the quality report reads them against this file.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use arrow::array::Array;
use serde::{Deserialize, Serialize};

use super::annotations::{Choice, ANNOTATIONS_DIR};
use super::label::true_returns;
use super::{atomic_write, DataError, Dataset, Result};
use crate::prefs::{normalize, unordered, Normalize};
use crate::rng::Rng;

/// The gold set's file in a dataset's annotations directory.
pub const GOLD_FILE: &str = "gold.json";
/// The default margin: |z_a − z_b| ≥ 1 standard deviation of the true returns, where
/// the steepness-5 simulated teacher would agree with the true order 99.3 % of the
/// time (σ(5)): a pair nobody careful gets wrong.
pub const DEFAULT_MARGIN: f64 = 1.0;
/// Draws per wanted pair before giving up (a dataset whose returns are all alike).
const ATTEMPTS_PER_PAIR: usize = 1000;
/// The rng stream of the draw (stream 0 is `annotate`'s own pairs).
const STREAM: u64 = 1;

/// Which side of a gold pair is better.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Better {
    A,
    B,
}

/// One gold pair: episodes `a` (shown left) and `b`, and the better one.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoldPair {
    pub id: u32,
    pub a: u32,
    pub b: u32,
    pub better: Better,
}

impl GoldPair {
    /// Whether `choice`, given with `a` shown left and `b` right, names the better
    /// episode: `None` for a skip (no answer); a tie is wrong (the pair differs clearly).
    pub fn correct(&self, a: u32, b: u32, choice: Choice) -> Option<bool> {
        let better = match self.better {
            Better::A => self.a,
            Better::B => self.b,
        };
        match choice {
            Choice::Skip => None,
            Choice::Tie => Some(false),
            Choice::A => Some(a == better),
            Choice::B => Some(b == better),
        }
    }
}

/// The gold pairs of a session, picked once and kept in `annotations/gold.json`, so a
/// restarted server, the merge and `inspect` read the same set without ground truth.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoldSet {
    pub seed: u64,
    /// In standard deviations of the true team returns.
    pub margin: f64,
    pub pairs: Vec<GoldPair>,
}

impl GoldSet {
    /// The path of a dataset's gold set.
    pub fn path(dataset: &Path) -> PathBuf {
        dataset.join(ANNOTATIONS_DIR).join(GOLD_FILE)
    }

    /// The gold pair of episodes `a` and `b`, in either order.
    pub fn get(&self, a: u32, b: u32) -> Option<&GoldPair> {
        self.pairs
            .iter()
            .find(|p| unordered(p.a, p.b) == unordered(a, b))
    }

    /// The dataset's gold set, `None` when it has none.
    pub fn read(dataset: &Path) -> Result<Option<GoldSet>> {
        let path = Self::path(dataset);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(DataError::new(&path, e)),
        };
        let set: GoldSet = serde_json::from_str(&text)
            .map_err(|e| DataError::new(&path, format!("not a gold set: {e}")))?;
        let mut seen = HashSet::new();
        for p in &set.pairs {
            if p.a == p.b || !seen.insert(unordered(p.a, p.b)) {
                return Err(DataError::new(
                    &path,
                    format!(
                        "gold pair {} ({}, {}) repeats a pair or an episode",
                        p.id, p.a, p.b
                    ),
                ));
            }
        }
        Ok(Some(set))
    }

    /// Writes it to the dataset's annotations directory (a temporary file, renamed).
    pub fn write(&self, dataset: &Path) -> Result<()> {
        let path = Self::path(dataset);
        std::fs::create_dir_all(path.parent().expect("annotations dir"))
            .map_err(|e| DataError::new(&path, e))?;
        let text = serde_json::to_string_pretty(self).expect("a gold set serialises");
        atomic_write(&path, format!("{text}\n").as_bytes())
    }
}

/// `n` gold pairs of `dataset`: uniform draws of distinct episodes whose z-scored true
/// team returns differ by at least `margin`, none of them in `exclude` (either order:
/// the session's own pairs).
pub fn pick(
    dataset: &Dataset,
    n: usize,
    margin: f64,
    exclude: &HashSet<(u32, u32)>,
    seed: u64,
) -> Result<GoldSet> {
    let episodes = dataset.path(super::EPISODES_FILE);
    for b in dataset.read_all(super::EPISODES_FILE)? {
        let nulls = b
            .column_by_name(super::schema::TRUE_RETURN)
            .map_or(b.num_rows(), |c| c.null_count());
        if nulls > 0 {
            return Err(DataError::new(
                &episodes,
                "gold pairs need every episode's true_return, and some are null",
            ));
        }
    }
    let (ids, team, _) = true_returns(dataset)?;
    let pairs = pick_from(&ids, &team, n, margin, exclude, seed)
        .map_err(|e| DataError::new(&dataset.dir, e))?;
    Ok(GoldSet {
        seed,
        margin,
        pairs,
    })
}

/// [`pick`] over episode `ids` and their true team `returns`.
pub fn pick_from(
    ids: &[u32],
    returns: &[f32],
    n: usize,
    margin: f64,
    exclude: &HashSet<(u32, u32)>,
    seed: u64,
) -> std::result::Result<Vec<GoldPair>, String> {
    if !(margin.is_finite() && margin > 0.0) {
        return Err(format!("the gold margin must be above 0, not {margin}"));
    }
    if ids.len() < 2 {
        return Err("gold pairs need at least 2 episodes".into());
    }
    let z = normalize(returns, Normalize::Zscore);
    let exclude: HashSet<(u32, u32)> = exclude.iter().map(|&(a, b)| unordered(a, b)).collect();
    let mut rng = Rng::stream(seed, STREAM);
    let mut taken = HashSet::new();
    let mut pairs = Vec::with_capacity(n);
    for _ in 0..n.saturating_mul(ATTEMPTS_PER_PAIR) {
        if pairs.len() == n {
            break;
        }
        let (i, j) = crate::prefs::draw_pairs(ids.len(), 1, &mut rng)[0];
        let (i, j) = (i as usize, j as usize);
        let key = unordered(ids[i], ids[j]);
        if (z[i] - z[j]).abs() < margin || exclude.contains(&key) || !taken.insert(key) {
            continue;
        }
        pairs.push(GoldPair {
            id: pairs.len() as u32,
            a: ids[i],
            b: ids[j],
            better: if returns[i] > returns[j] {
                Better::A
            } else {
                Better::B
            },
        });
    }
    if pairs.len() < n {
        return Err(format!(
            "only {} of {n} gold pairs found whose true returns differ by {margin} standard \
             deviations or more (a smaller --gold-margin, or fewer gold pairs)",
            pairs.len()
        ));
    }
    Ok(pairs)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn returns(n: usize) -> (Vec<u32>, Vec<f32>) {
        let ids: Vec<u32> = (0..n as u32).map(|i| 100 + i).collect();
        let r = (0..n).map(|i| ((i * 37) % n) as f32 * 0.5 - 3.0).collect();
        (ids, r)
    }

    #[test]
    fn gold_pairs_differ_clearly_and_say_which_side_is_better() {
        let (ids, r) = returns(60);
        let z = normalize(&r, Normalize::Zscore);
        // Given in either order, kept as unordered pairs.
        let exclude: HashSet<(u32, u32)> = [(100, 101), (105, 140)].into();
        let pairs = pick_from(&ids, &r, 40, 1.0, &[(101, 100), (105, 140)].into(), 7).unwrap();
        assert_eq!(pairs.len(), 40);
        let index = |id: u32| (id - 100) as usize;
        let mut seen = HashSet::new();
        for (k, p) in pairs.iter().enumerate() {
            assert_eq!(p.id, k as u32);
            let (i, j) = (index(p.a), index(p.b));
            assert!((z[i] - z[j]).abs() >= 1.0, "{p:?}");
            assert!(seen.insert(unordered(p.a, p.b)), "a pair twice: {p:?}");
            assert!(!exclude.contains(&unordered(p.a, p.b)), "{p:?}");
            let better = if r[i] > r[j] { p.a } else { p.b };
            assert_eq!(p.correct(p.a, p.b, Choice::A), Some(better == p.a));
            // the same answer shown the other way round
            assert_eq!(p.correct(p.b, p.a, Choice::B), Some(better == p.a));
            assert_eq!(p.correct(p.a, p.b, Choice::Tie), Some(false));
            assert_eq!(p.correct(p.a, p.b, Choice::Skip), None);
        }
        // both sides are better somewhere: the draw decides the order, not the return
        assert!(pairs.iter().any(|p| p.better == Better::A));
        assert!(pairs.iter().any(|p| p.better == Better::B));
        assert_eq!(pick_from(&ids, &r, 40, 1.0, &exclude, 7).unwrap(), pairs);
        assert_ne!(pick_from(&ids, &r, 40, 1.0, &exclude, 8).unwrap(), pairs);
        // Where the exclusion decides: of three clear pairs two are excluded (one
        // given the other way round), so the third is the only pick.
        let few: HashSet<(u32, u32)> = [(1, 0), (1, 2)].into();
        let only = pick_from(&[0, 1, 2], &[-1.0, 0.0, 1.0], 1, 1.0, &few, 3).unwrap();
        assert_eq!(unordered(only[0].a, only[0].b), (0, 2));
        assert!(pick_from(&[0, 1, 2], &[-1.0, 0.0, 1.0], 2, 1.0, &few, 3).is_err());
    }

    #[test]
    fn too_few_clear_pairs_is_an_error_that_says_so() {
        let ids = [0, 1, 2];
        let flat = [1.0, 1.0, 1.0];
        let err = pick_from(&ids, &flat, 2, 1.0, &HashSet::new(), 0).unwrap_err();
        assert!(err.contains("only 0 of 2 gold pairs"), "{err}");
        assert!(pick_from(&ids, &[0.0, 5.0, 10.0], 4, 0.5, &HashSet::new(), 0).is_err());
        assert!(
            pick_from(&ids, &[0.0, 5.0, 10.0], 1, 0.0, &HashSet::new(), 0)
                .unwrap_err()
                .contains("above 0")
        );
        assert!(pick_from(&[0], &[1.0], 1, 1.0, &HashSet::new(), 0).is_err());
    }

    #[test]
    fn a_gold_set_is_written_read_and_refused_when_damaged() {
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(GoldSet::read(dir.path()).unwrap(), None);
        let (ids, r) = returns(30);
        let set = GoldSet {
            seed: 3,
            margin: 1.0,
            pairs: pick_from(&ids, &r, 5, 1.0, &HashSet::new(), 3).unwrap(),
        };
        set.write(dir.path()).unwrap();
        assert_eq!(GoldSet::read(dir.path()).unwrap(), Some(set.clone()));
        let p = set.pairs[2];
        assert_eq!(set.get(p.b, p.a), Some(&p));
        assert_eq!(set.get(p.a, p.a), None);

        let path = GoldSet::path(dir.path());
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::write(&path, text.replace("\"margin\"", "\"margins\"")).unwrap();
        let err = GoldSet::read(dir.path()).unwrap_err().to_string();
        assert!(
            err.contains("gold.json") && err.contains("not a gold set"),
            "{err}"
        );
        let mut twice = set.clone();
        twice.pairs[1] = GoldPair {
            id: 1,
            ..set.pairs[0]
        };
        twice.write(dir.path()).unwrap();
        let err = GoldSet::read(dir.path()).unwrap_err().to_string();
        assert!(err.contains("repeats a pair"), "{err}");
    }
}
