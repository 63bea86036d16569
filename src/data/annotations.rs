//! Human labels as they are given: one JSON line per answer in
//! `DIR/annotations/<annotator>.jsonl`, appended and synced to disk before the
//! labelling page moves on (`mpeds annotate`). The journals are the record; `mpeds
//! annotate --merge` folds their answers into pairs.parquet.
//!
//! A journal is only ever appended to, so a crash can leave at most one partial last
//! line (the answer in flight): readers skip it and say so; any other bad line is an
//! error naming the file and the line.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::array::{
    Array, ArrayRef, AsArray, Float32Array, RecordBatch, StringArray, TimestampMillisecondArray,
    UInt32Array, UInt8Array,
};
use arrow::datatypes::{Float32Type, TimestampMillisecondType, UInt32Type};
use serde::{Deserialize, Serialize};

use super::label::{true_returns, write_pairs};
use super::manifest::{sha256_file, AnnotatorCounts, LineageStep, Parent};
use super::schema as col;
use super::{At, DataError, Dataset, Result, MANIFEST_FILE, PAIRS_FILE};

/// The directory of a dataset that holds the journals.
pub const ANNOTATIONS_DIR: &str = "annotations";

/// A person's answer to "which of these two episodes is better?".
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Choice {
    /// Episode `a` (shown on the left) is better.
    A,
    /// Episode `b` (shown on the right) is better.
    B,
    /// Equally good.
    Tie,
    /// Not answered: counted, never a label.
    Skip,
}

impl Choice {
    /// The preference target y = P(a ≻ b) this answer stands for (None for a skip).
    pub fn target(self) -> Option<f32> {
        match self {
            Choice::A => Some(1.0),
            Choice::B => Some(0.0),
            Choice::Tie => Some(0.5),
            Choice::Skip => None,
        }
    }
}

/// One line of a journal.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Answer {
    /// The query's id within the set being labelled (the `pair` column of a queries
    /// file, or the index of a drawn pair).
    pub query: u32,
    /// Episode ids: `a` was shown on the left, `b` on the right.
    pub a: u32,
    pub b: u32,
    pub choice: Choice,
    pub annotator: String,
    /// When the pair was shown and when it was answered, in ms since the Unix epoch.
    pub shown_at_ms: i64,
    pub answered_at_ms: i64,
    /// A gold pair's answer ([`super::gold`]): measures the annotator, never a label.
    /// Written only when true, so journals without gold read and write as before.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub gold: bool,
}

/// An annotator name is a file name: letters, digits, `-`, `_` and `.`, not leading.
pub fn check_annotator(name: &str) -> std::result::Result<(), String> {
    let ok = !name.is_empty()
        && name.len() <= 64
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
        && !name.starts_with('.');
    if ok {
        Ok(())
    } else {
        Err(format!(
            "annotator name '{name}' must be 1–64 letters, digits, '-', '_' or '.' (not leading)"
        ))
    }
}

pub fn journal_path(dataset: &Path, annotator: &str) -> PathBuf {
    dataset
        .join(ANNOTATIONS_DIR)
        .join(format!("{annotator}.jsonl"))
}

/// An open journal: each [`Journal::append`] is on disk when it returns.
pub struct Journal {
    path: PathBuf,
    file: File,
    /// Set when a failed append could not be undone: the file may end in a fragment
    /// or an unacknowledged line, so nothing more is written to it.
    broken: bool,
}

impl Journal {
    pub fn open(dataset: &Path, annotator: &str) -> Result<Journal> {
        check_annotator(annotator).map_err(|e| DataError::new(dataset, e))?;
        let path = journal_path(dataset, annotator);
        let dir = path.parent().expect("journal has a parent");
        std::fs::create_dir_all(dir).at(dir)?;
        // A partial last line is an answer a crash cut short, never acknowledged to
        // the page (append returns after the sync): drop it so the next one is whole.
        if let Ok(bytes) = std::fs::read(&path) {
            if bytes.last().is_some_and(|&b| b != b'\n') {
                let keep = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
                let f = OpenOptions::new().write(true).open(&path).at(&path)?;
                f.set_len(keep as u64).at(&path)?;
                f.sync_data().at(&path)?;
            }
        }
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .at(&path)?;
        Ok(Journal {
            path,
            file,
            broken: false,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Append one answer and sync it to disk. On failure the journal is cut back to
    /// where it was, so a retried answer is neither written twice nor written after
    /// a fragment; if even that fails, the journal refuses every later append.
    pub fn append(&mut self, answer: &Answer) -> Result<()> {
        if self.broken {
            return Err(DataError::new(
                &self.path,
                "a failed write could not be undone: nothing more is written here until mpeds annotate restarts",
            ));
        }
        let mut line = serde_json::to_string(answer).expect("answer serialises");
        line.push('\n');
        let before = self.file.metadata().at(&self.path)?.len();
        let written = self
            .file
            .write_all(line.as_bytes())
            .and_then(|()| self.file.sync_data());
        if let Err(e) = written {
            let undone = self
                .file
                .set_len(before)
                .and_then(|()| self.file.sync_data());
            self.broken = undone.is_err();
            return Err(DataError::new(&self.path, e));
        }
        Ok(())
    }
}

/// The answers of one journal, in the order given. A partial last line is skipped
/// (returned as `true` in the second field).
pub fn read_journal(path: &Path) -> Result<(Vec<Answer>, bool)> {
    let text = std::fs::read_to_string(path).at(path)?;
    // Only the last line can be one a crash cut short: it has no newline.
    let (whole, cut) = match text.rfind('\n') {
        Some(i) => (&text[..=i], &text[i + 1..]),
        None => ("", text.as_str()),
    };
    let mut answers = Vec::new();
    for (i, line) in whole.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let answer = serde_json::from_str::<Answer>(line)
            .map_err(|e| DataError::new(path, format!("line {} is not an answer: {e}", i + 1)))?;
        answers.push(answer);
    }
    // A whole answer whose newline was lost is still an answer.
    let partial = match cut.trim() {
        "" => false,
        last => match serde_json::from_str::<Answer>(last) {
            Ok(answer) => {
                answers.push(answer);
                false
            }
            Err(_) => true,
        },
    };
    Ok((answers, partial))
}

/// Every journal of a dataset, sorted by file name (so merges are deterministic).
pub fn journals(dataset: &Path) -> Result<Vec<PathBuf>> {
    let dir = dataset.join(ANNOTATIONS_DIR);
    if !dir.is_dir() {
        return Ok(Vec::new());
    }
    let mut out: Vec<PathBuf> = std::fs::read_dir(&dir)
        .at(&dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "jsonl"))
        .collect();
    out.sort();
    Ok(out)
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct MergeSummary {
    pub path: String,
    /// Journals read.
    pub journals: usize,
    /// Labels added to pairs.parquet by this merge (0 when merged before).
    pub added: u64,
    /// Labels in the journals that pairs.parquet already held.
    pub already_merged: u64,
    /// Skips in the journals (counted in the manifest, never pairs).
    pub skips: u64,
    /// Journals whose last line a crash had cut short (that answer is not merged).
    pub cut_lines: usize,
    pub total_rows: u64,
    /// Annotators whose answers this merge left out (`--min-gold`), and why.
    pub left_out: Vec<LeftOut>,
}

/// The bar an annotator's gold answers must clear for their labels to be merged
/// (`annotate --merge --min-gold`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MinGold {
    /// Gold accuracy at least this (0–1).
    pub accuracy: f64,
    /// Decided gold answers at least this many: fewer say too little of a person.
    pub answers: u64,
}

impl MinGold {
    /// Why the bar makes no sense, if it does not.
    pub fn check(&self) -> std::result::Result<(), String> {
        if (0.0..=1.0).contains(&self.accuracy) {
            Ok(())
        } else {
            Err(format!(
                "--min-gold must be within 0 and 1, not {}",
                self.accuracy
            ))
        }
    }
}

/// The default of [`MinGold::answers`].
pub const DEFAULT_MIN_GOLD_ANSWERS: u64 = 5;

/// An annotator `merge` left out.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LeftOut {
    pub annotator: String,
    pub reason: String,
    pub gold_answered: u64,
    pub gold_correct: u64,
    /// Labels of theirs that an earlier merge had already added (a merge only appends:
    /// they stay in pairs.parquet).
    pub already_merged: u64,
}

/// Every journal of `dataset` with its annotator (the file stem, which merge insists
/// equals each line's annotator), in [`journals`]' order; a cut last line is skipped.
pub fn read_journals(dataset: &Path) -> Result<Vec<(String, Vec<Answer>)>> {
    journals(dataset)?
        .iter()
        .map(|path| {
            let name = path
                .file_stem()
                .map(|s| s.to_string_lossy().to_string())
                .unwrap_or_default();
            Ok((name, read_journal(path)?.0))
        })
        .collect()
}

/// The lock file a merge holds while it rewrites pairs.parquet and the manifest.
pub const MERGE_LOCK: &str = ".merge.lock";

/// Waits for, then holds, the dataset's merge lock (released when the file is
/// dropped or the process ends): a merge and an active round's snapshot of the
/// dataset never interleave, so a snapshot never pairs one merge's pairs.parquet
/// with another's manifest.
pub fn merge_lock(dataset: &Path) -> Result<std::fs::File> {
    let dir = dataset.join(ANNOTATIONS_DIR);
    std::fs::create_dir_all(&dir).map_err(|e| DataError::new(&dir, e))?;
    let path = dir.join(MERGE_LOCK);
    let file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .map_err(|e| DataError::new(&path, e))?;
    file.lock().map_err(|e| DataError::new(&path, e))?;
    Ok(file)
}

/// The annotators below `bar` on the dataset's gold set, by name, with why.
fn below_the_bar(ds: &Dataset, bar: MinGold) -> Result<BTreeMap<String, LeftOut>> {
    let gold_path = super::gold::GoldSet::path(&ds.dir);
    bar.check().map_err(|e| DataError::new(&gold_path, e))?;
    let Some(gold) = super::gold::GoldSet::read(&ds.dir)? else {
        return Err(DataError::new(
            &gold_path,
            "--min-gold scores annotators on gold pairs, and this dataset has no gold set",
        ));
    };
    let report = super::quality::QualityReport::of_answers(&read_journals(&ds.dir)?, Some(&gold));
    let mut out = BTreeMap::new();
    for q in report.annotators {
        // An empty journal (someone who opened the page and left) has nothing to
        // leave out.
        if q.answers == 0 {
            continue;
        }
        let (n, k) = (q.gold_answered, q.gold_correct);
        let reason = if n < bar.answers.max(1) {
            format!("answered {n} gold pairs, fewer than {}", bar.answers)
        } else {
            let acc = k as f64 / n as f64;
            if acc >= bar.accuracy {
                continue;
            }
            format!("gold accuracy {acc:.2} ({k} of {n}) below {}", bar.accuracy)
        };
        out.insert(
            q.annotator.clone(),
            LeftOut {
                annotator: q.annotator,
                reason,
                gold_answered: n,
                gold_correct: k,
                already_merged: 0,
            },
        );
    }
    Ok(out)
}

/// What makes a human label the same label on a second merge.
type LabelKey = (String, u32, u32, i64);

/// The human labels pairs.parquet holds already, and the next free pair id.
fn merged_keys(batches: &[RecordBatch]) -> (HashSet<LabelKey>, u32) {
    let mut keys = HashSet::new();
    let mut next = 0u32;
    for b in batches {
        let column = |name: &str| b.column_by_name(name).expect("a canonical column");
        let pair = column(col::PAIR).as_primitive::<UInt32Type>();
        let (a, bb) = (
            column(col::A).as_primitive::<UInt32Type>(),
            column(col::B).as_primitive::<UInt32Type>(),
        );
        let who = column(col::ANNOTATOR).as_string::<i32>();
        let at = column(col::LABELLED_AT).as_primitive::<TimestampMillisecondType>();
        for i in 0..b.num_rows() {
            next = next.max(pair.value(i) + 1);
            if who.is_valid(i) && at.is_valid(i) {
                keys.insert((
                    who.value(i).to_string(),
                    a.value(i),
                    bb.value(i),
                    at.value(i),
                ));
            }
        }
    }
    (keys, next)
}

/// Append every journal's labels that pairs.parquet does not hold yet (skips are
/// counted in the manifest), so merging twice adds nothing twice. Simulated pairs
/// stay as they are; answers to gold pairs are never merged.
pub fn merge(ds: &Dataset, args: &[String], min_gold: Option<MinGold>) -> Result<MergeSummary> {
    let _lock = merge_lock(&ds.dir)?;
    // Read again under the lock: another merge may have finished since `ds` was
    // opened, and its manifest is the one to extend.
    let reopened = Dataset::open(&ds.dir)?;
    let ds = &reopened;
    let files = journals(&ds.dir)?;
    let annotations = ds.dir.join(ANNOTATIONS_DIR);
    if files.is_empty() {
        return Err(DataError::new(
            &annotations,
            "no journals to merge: label with `mpeds annotate DIR --annotator NAME` first",
        ));
    }
    let known: HashSet<u32> = ds.episode_ids()?.into_iter().collect();
    let old = if ds.has_pairs() {
        ds.read_all(PAIRS_FILE)?
    } else {
        Vec::new()
    };
    let (mut keys, mut next) = merged_keys(&old);
    let mut left_out = match min_gold {
        Some(bar) => below_the_bar(ds, bar)?,
        None => BTreeMap::new(),
    };
    let mut summary = MergeSummary {
        path: ds.path(PAIRS_FILE).display().to_string(),
        journals: files.len(),
        ..Default::default()
    };
    let mut counts: BTreeMap<String, AnnotatorCounts> = BTreeMap::new();
    let mut parents = Vec::new();
    let (mut pair, mut a, mut b, mut y, mut who, mut at) =
        (vec![], vec![], vec![], vec![], vec![], vec![]);
    for file in &files {
        let name = file
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default();
        let (answers, cut) = read_journal(file)?;
        summary.cut_lines += cut as usize;
        let c = counts.entry(name.clone()).or_default();
        for (line, ans) in answers.iter().enumerate() {
            let bad = |msg: String| DataError::new(file, format!("answer {}: {msg}", line + 1));
            if ans.annotator != name {
                return Err(bad(format!(
                    "annotator '{}' in the journal of '{name}'",
                    ans.annotator
                )));
            }
            for e in [ans.a, ans.b] {
                if !known.contains(&e) {
                    return Err(bad(format!("episode {e} is not in the dataset")));
                }
            }
            if ans.a == ans.b {
                return Err(bad(format!("compares episode {} with itself", ans.a)));
            }
            // A gold answer measures the annotator (data::quality), never a label.
            if ans.gold {
                continue;
            }
            if let Some(out) = left_out.get_mut(&name) {
                let key = (name.clone(), ans.a, ans.b, ans.answered_at_ms);
                out.already_merged += keys.contains(&key) as u64;
                continue;
            }
            let Some(target) = ans.choice.target() else {
                c.skips += 1;
                summary.skips += 1;
                continue;
            };
            c.labels += 1;
            c.ties += (ans.choice == Choice::Tie) as u64;
            if !keys.insert((name.clone(), ans.a, ans.b, ans.answered_at_ms)) {
                summary.already_merged += 1;
                continue;
            }
            pair.push(next);
            next += 1;
            a.push(ans.a);
            b.push(ans.b);
            y.push(target);
            who.push(name.clone());
            at.push(ans.answered_at_ms);
        }
        parents.push(Parent {
            name: Some(name),
            path: file.display().to_string(),
            sha256: sha256_file(file)?,
        });
    }
    // A left-out annotator's counts stay what earlier merges made them.
    for name in left_out.keys() {
        match ds.manifest.annotators.get(name) {
            Some(before) => counts.insert(name.clone(), before.clone()),
            None => counts.remove(name),
        };
    }
    summary.left_out = left_out.into_values().collect();
    let rows = y.len();
    summary.added = rows as u64;
    let old_rows: u64 = old.iter().map(|b| b.num_rows() as u64).sum();
    summary.total_rows = old_rows + summary.added;
    if rows == 0 && ds.manifest.annotators == counts {
        return Ok(summary); // nothing new: the dataset stays byte for byte
    }
    let mut all = old;
    if rows > 0 {
        let columns: Vec<ArrayRef> = vec![
            Arc::new(UInt32Array::from(pair)),
            Arc::new(UInt32Array::from(a)),
            Arc::new(UInt32Array::from(b)),
            Arc::new(UInt8Array::new_null(rows)),
            Arc::new(Float32Array::from(y)),
            Arc::new(Float32Array::new_null(rows)),
            Arc::new(Float32Array::new_null(rows)),
            Arc::new(StringArray::from(who)),
            Arc::new(TimestampMillisecondArray::from(at).with_timezone("UTC")),
        ];
        all.push(
            RecordBatch::try_new(col::arrow_schema(col::PAIRS, ds.dims()), columns)
                .expect("pairs schema"),
        );
    }
    let mut m = ds.manifest.clone();
    if rows > 0 || !ds.has_pairs() {
        let written = write_pairs(ds, &all)?;
        m.counts.pairs = Some(written);
        m.record_table(&ds.dir, PAIRS_FILE, written)?;
    }
    m.annotators = counts;
    m.lineage
        .push(LineageStep::new("annotate --merge", args, None, parents));
    m.write(&ds.path(MANIFEST_FILE))?;
    Ok(summary)
}

/// One annotator's labels as pairs.parquet holds them ("simulated" for `mpeds label`).
#[derive(Debug, Clone, Default, Serialize)]
pub struct AnnotatorStats {
    pub annotator: String,
    pub labels: u64,
    pub ties: u64,
    /// From the manifest (skips are not pairs); null for simulated labels.
    pub skips: Option<u64>,
    /// Share of this annotator's decided labels (ties left out) whose preferred
    /// episode has the higher true return; null without decided labels.
    pub agrees_with_true_return: Option<f64>,
}

/// Two annotators on the pairs both labelled (either order).
#[derive(Debug, Clone, Serialize)]
pub struct Agreement {
    pub first: String,
    pub second: String,
    pub shared_pairs: u64,
    /// Share of shared pairs given the same answer (a, b or tie).
    pub agreement: f64,
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct LabelStats {
    pub annotators: Vec<AnnotatorStats>,
    pub agreement: Vec<Agreement>,
}

/// Who labelled what, how often they agree with each other and with the true
/// returns (inspect only: this reads ground truth, no trainer does).
pub fn label_stats(ds: &Dataset) -> Result<LabelStats> {
    const SIMULATED: &str = "simulated";
    let (ids, team, _) = true_returns(ds)?;
    let truth: HashMap<u32, f32> = ids.into_iter().zip(team).collect();
    // Per annotator: (unordered pair → answer as seen from the smaller id).
    let mut by: BTreeMap<String, (AnnotatorStats, u64, u64, HashMap<(u32, u32), i8>)> =
        BTreeMap::new();
    for batch in ds.batches(PAIRS_FILE, Some(&[col::A, col::B, col::Y, col::ANNOTATOR]))? {
        let batch = batch?;
        let column = |name: &str| batch.column_by_name(name).expect("projected column");
        let (a, b) = (
            column(col::A).as_primitive::<UInt32Type>(),
            column(col::B).as_primitive::<UInt32Type>(),
        );
        let y = column(col::Y).as_primitive::<Float32Type>();
        let who = column(col::ANNOTATOR).as_string::<i32>();
        for i in 0..batch.num_rows() {
            let name = if who.is_valid(i) {
                who.value(i)
            } else {
                SIMULATED
            };
            let entry = by.entry(name.to_string()).or_insert_with(|| {
                (
                    AnnotatorStats {
                        annotator: name.to_string(),
                        ..Default::default()
                    },
                    0,
                    0,
                    HashMap::new(),
                )
            });
            let (ea, eb, yv) = (a.value(i), b.value(i), y.value(i));
            entry.0.labels += 1;
            // +1: a preferred, −1: b, 0: a tie.
            let sign: i8 = if yv > 0.5 {
                1
            } else if yv < 0.5 {
                -1
            } else {
                0
            };
            if sign == 0 {
                entry.0.ties += 1;
            } else if let (Some(&ra), Some(&rb)) = (truth.get(&ea), truth.get(&eb)) {
                if ra != rb {
                    entry.2 += 1;
                    entry.1 += ((ra > rb) == (sign > 0)) as u64;
                }
            }
            let (key, seen) = if ea < eb {
                ((ea, eb), sign)
            } else {
                ((eb, ea), -sign)
            };
            entry.3.insert(key, seen);
        }
    }
    let mut out = LabelStats::default();
    for (name, (stats, agree, decided, _)) in &by {
        let mut stats = stats.clone();
        stats.skips = if name == SIMULATED {
            ds.manifest.counts.skipped
        } else {
            ds.manifest.annotators.get(name).map(|c| c.skips)
        };
        stats.agrees_with_true_return = (*decided > 0).then(|| *agree as f64 / *decided as f64);
        out.annotators.push(stats);
    }
    let names: Vec<&String> = by.keys().collect();
    for (i, x) in names.iter().enumerate() {
        for y in &names[i + 1..] {
            let (ax, ay) = (&by[*x].3, &by[*y].3);
            let (mut shared, mut same) = (0u64, 0u64);
            for (k, v) in ax {
                if let Some(w) = ay.get(k) {
                    shared += 1;
                    same += (v == w) as u64;
                }
            }
            if shared > 0 {
                out.agreement.push(Agreement {
                    first: x.to_string(),
                    second: y.to_string(),
                    shared_pairs: shared,
                    agreement: same as f64 / shared as f64,
                });
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_failed_append_is_undone_or_stops_the_journal() {
        let dir = tempfile::tempdir().unwrap();
        let mut j = super::Journal::open(dir.path(), "alice").unwrap();
        let answer = super::Answer {
            query: 0,
            a: 1,
            b: 2,
            choice: super::Choice::A,
            annotator: "alice".into(),
            shown_at_ms: 1,
            answered_at_ms: 2,
            gold: false,
        };
        j.append(&answer).unwrap();
        let path = j.path().to_path_buf();
        // A handle that cannot write: the append fails, and so does the undo.
        j.file = std::fs::File::open(&path).unwrap();
        assert!(j.append(&answer).is_err());
        let err = j.append(&answer).unwrap_err().to_string();
        assert!(
            err.contains("alice.jsonl") && err.contains("nothing more is written"),
            "{err}"
        );
        assert_eq!(std::fs::read_to_string(&path).unwrap().lines().count(), 1);
    }

    use super::*;

    fn answer(query: u32, choice: Choice) -> Answer {
        Answer {
            query,
            a: 10 + query,
            b: 20 + query,
            choice,
            annotator: "ann".into(),
            shown_at_ms: 1_000,
            answered_at_ms: 2_000 + query as i64,
            gold: false,
        }
    }

    #[test]
    fn append_then_read_back_and_survive_a_cut_line() {
        let dir = tempfile::tempdir().unwrap();
        let mut j = Journal::open(dir.path(), "ann").unwrap();
        j.append(&answer(0, Choice::A)).unwrap();
        j.append(&answer(1, Choice::Tie)).unwrap();
        drop(j);
        // A crash in the middle of the third answer.
        let path = journal_path(dir.path(), "ann");
        let mut f = OpenOptions::new().append(true).open(&path).unwrap();
        f.write_all(br#"{"query":2,"a":1"#).unwrap();
        drop(f);
        let (got, partial) = read_journal(&path).unwrap();
        assert!(partial);
        assert_eq!(got, vec![answer(0, Choice::A), answer(1, Choice::Tie)]);
        // Reopening drops the cut line, so the next answer is whole.
        let mut j = Journal::open(dir.path(), "ann").unwrap();
        j.append(&answer(2, Choice::Skip)).unwrap();
        let (got, partial) = read_journal(&path).unwrap();
        assert!(!partial);
        assert_eq!(got.len(), 3);
        assert_eq!(got[2], answer(2, Choice::Skip));
        // Any other bad line is an error naming it.
        std::fs::write(&path, "{\"query\":1}\n").unwrap();
        let err = read_journal(&path).unwrap_err().to_string();
        assert!(err.contains("line 1 is not an answer"), "{err}");
    }

    #[test]
    fn names_are_file_names() {
        assert!(check_annotator("alice-2").is_ok());
        for bad in ["", "../x", "a/b", ".hidden", "a b"] {
            assert!(check_annotator(bad).is_err(), "{bad}");
        }
        assert_eq!(Choice::Tie.target(), Some(0.5));
        assert_eq!(Choice::Skip.target(), None);
    }
}
