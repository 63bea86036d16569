//! `import`: data from outside mpeds becomes a canonical dataset (schemas/import.md).
//!
//! Two ways in. [`from_edited`]: a dataset whose tables were changed by polars,
//! pyarrow, DuckDB… (rows filtered, columns added, rewritten with other types or
//! codecs) is adopted again. [`from_files`]: trajectories made by other code, in the
//! minimal columns of schemas/import.md, get their episodes table derived. Both end
//! in [`write_dataset`], which enforces what `verify` checks and writes a manifest
//! whose `import` step names the sha256 of every file read.
//!
//! The rules, in short: the canonical columns are kept and every other column is
//! dropped (and listed); an edited dataset keeps the episodes present in both its
//! episodes and its steps table, and the pairs whose two episodes survive; data
//! from other code must be complete (every episode 26 steps, every pair's
//! episodes present), or the import fails naming what is missing.

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::array::{
    Array, ArrayRef, AsArray, BooleanArray, Float32Array, RecordBatch, UInt32Array,
};
use arrow::compute::{concat_batches, filter_record_batch, take_record_batch};
use arrow::datatypes::{
    ArrowPrimitiveType, DataType, Float32Type, UInt16Type, UInt32Type, UInt64Type, UInt8Type,
};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

use super::generate::fsl;
use super::manifest::{sha256_file, Counts, LineageStep, Manifest, Parent};
use super::schema::{self as col, Column, Dims, Ty};
use super::{
    read_parquet, DataError, Dataset, OutputDir, Result, TableWriter, EPISODES_FILE,
    EPISODES_ROW_GROUP, MANIFEST_FILE, PAIRS_FILE, STEPS_FILE, STEPS_ROW_GROUP,
};
use crate::env::{EnvKind, EnvSpec, TeamReturn, EPISODE_LEN};

/// The observation after a step, in a steps file from other code.
pub const NEXT_OBS: &str = "next_obs";

const fn column(name: &'static str, ty: Ty, nullable: bool) -> Column {
    Column { name, ty, nullable }
}

/// The columns of schemas/import.md; `nullable` here means optional (absent, or
/// present in every row).
pub const FOREIGN_STEPS: &[Column] = &[
    column(col::EPISODE, Ty::U32, false),
    column(col::T, Ty::U16, false),
    column(col::OBS, Ty::F32Obs, false),
    column(col::ACTION, Ty::U8PerAgent, false),
    column(col::TRUE_REWARD, Ty::F32, true),
    column(col::TRUE_AGENT_REWARD, Ty::F32PerAgent, true),
    column(NEXT_OBS, Ty::F32Obs, true),
];

pub const FOREIGN_EPISODES: &[Column] = &[
    column(col::EPISODE, Ty::U32, false),
    column(col::SOURCE, Ty::Str, true),
    column(col::POLICY, Ty::Str, true),
    column(col::SEED, Ty::U64, true),
    column(col::FINAL_OBS, Ty::F32Obs, true),
];

pub const FOREIGN_PAIRS: &[Column] = &[
    column(col::A, Ty::U32, false),
    column(col::B, Ty::U32, false),
    column(col::Y, Ty::F32, false),
    column(col::AGENT, Ty::U8, true),
    column(col::P, Ty::F32, true),
    column(col::STEEPNESS, Ty::F32, true),
    column(col::ANNOTATOR, Ty::Str, true),
    column(col::LABELLED_AT, Ty::TimestampMs, true),
];

/// What an import kept and what it left out.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct ImportSummary {
    pub path: String,
    pub env: String,
    pub episodes: u64,
    pub steps: u64,
    pub pairs: Option<u64>,
    /// Episodes of the episodes table with no steps (edited datasets).
    pub dropped_episodes: u64,
    /// Step rows of episodes not in the episodes table (edited datasets).
    pub dropped_step_rows: u64,
    /// Pairs with an episode that was not kept (edited datasets).
    pub dropped_pairs: u64,
    /// `file: column` for every column that is not part of the schema.
    pub dropped_columns: Vec<String>,
}

/// A table read whole, in canonical form, with the columns that were not read.
struct Table {
    batch: RecordBatch,
    path: PathBuf,
    /// Columns of the file that are not among the canonical ones.
    extra: Vec<String>,
    /// Optional columns present in the file.
    present: HashSet<String>,
}

fn read_table(path: &Path, columns: &[Column], dims: Dims) -> Result<Table> {
    let file = std::fs::File::open(path).map_err(|e| {
        DataError::new(
            path,
            if e.kind() == std::io::ErrorKind::NotFound {
                "no such file".to_string()
            } else {
                e.to_string()
            },
        )
    })?;
    let names: Vec<String> = ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(|e| DataError::new(path, format!("not a readable Parquet file: {e}")))?
        .schema()
        .fields()
        .iter()
        .map(|f| f.name().clone())
        .collect();
    let batches: Vec<RecordBatch> =
        read_parquet(path, columns, dims, None)?.collect::<Result<_>>()?;
    let schema = col::arrow_schema(columns, dims);
    let batch = concat_batches(&schema, &batches).map_err(|e| DataError::new(path, e))?;
    let known: HashSet<&str> = columns.iter().map(|c| c.name).collect();
    let extra = names
        .iter()
        .filter(|n| !known.contains(n.as_str()))
        .cloned()
        .collect();
    let present = names
        .into_iter()
        .filter(|n| known.contains(n.as_str()))
        .collect();
    Ok(Table {
        batch,
        path: path.to_path_buf(),
        extra,
        present,
    })
}

impl Table {
    fn has(&self, name: &str) -> bool {
        self.present.contains(name)
    }

    fn array(&self, name: &str) -> &ArrayRef {
        self.batch.column_by_name(name).expect("a canonical column")
    }

    fn ids(&self, name: &str) -> &[u32] {
        self.array(name).as_primitive::<UInt32Type>().values()
    }

    /// An optional column given in the file must be complete.
    fn require_full(&self, name: &str) -> Result<()> {
        let a = self.array(name);
        if self.has(name) && a.null_count() > 0 {
            let i = (0..a.len()).find(|&i| a.is_null(i)).unwrap_or(0);
            return Err(DataError::new(
                &self.path,
                format!(
                    "column '{name}' row {i} is null; give it in every row or leave the column out"
                ),
            ));
        }
        Ok(())
    }

    fn dropped_columns(&self, out: &mut Vec<String>) {
        let file = self.path.file_name().unwrap_or_default().to_string_lossy();
        out.extend(self.extra.iter().map(|c| format!("{file}: {c}")));
    }
}

/// A primitive column of a canonical batch (the normaliser made it that type).
fn values<'a, T: ArrowPrimitiveType>(batch: &'a RecordBatch, name: &str) -> &'a [T::Native] {
    batch
        .column_by_name(name)
        .expect("a canonical column")
        .as_primitive::<T>()
        .values()
}

fn bad<T>(path: &Path, msg: impl std::fmt::Display) -> Result<T> {
    Err(DataError::new(path, msg))
}

/// Steps sorted by (episode, t); duplicates refused.
fn sort_steps(steps: &RecordBatch, path: &Path) -> Result<RecordBatch> {
    let e = values::<UInt32Type>(steps, col::EPISODE);
    let t = values::<UInt16Type>(steps, col::T);
    let key = |i: usize| (e[i], t[i]);
    if (1..steps.num_rows()).all(|i| key(i - 1) < key(i)) {
        return Ok(steps.clone());
    }
    let mut order: Vec<u32> = (0..steps.num_rows() as u32).collect();
    order.sort_by_key(|&i| (key(i as usize), i));
    if let Some(w) = order
        .windows(2)
        .find(|w| key(w[0] as usize) == key(w[1] as usize))
    {
        let (ep, tt) = key(w[0] as usize);
        return bad(
            path,
            format!(
                "episode {ep}: t = {tt} appears in rows {} and {}",
                w[0], w[1]
            ),
        );
    }
    take_record_batch(steps, &UInt32Array::from(order)).map_err(|e| DataError::new(path, e))
}

/// Each episode's row range in sorted steps, checked to be t = 0..EPISODE_LEN-1.
fn episode_ranges(steps: &RecordBatch, path: &Path) -> Result<Vec<(u32, usize)>> {
    let e = values::<UInt32Type>(steps, col::EPISODE);
    let t = values::<UInt16Type>(steps, col::T);
    let mut out = Vec::new();
    let mut start = 0;
    while start < e.len() {
        let id = e[start];
        let end = (start..e.len()).find(|&i| e[i] != id).unwrap_or(e.len());
        if end - start != EPISODE_LEN || (start..end).any(|i| t[i] as usize != i - start) {
            let ts: Vec<u16> = t[start..end].to_vec();
            let shown = if ts.len() > 8 {
                format!("{:?}…", &ts[..8])
            } else {
                format!("{ts:?}")
            };
            return bad(
                path,
                format!(
                    "episode {id} has steps t = {shown} ({} rows); every episode needs t = 0..{} (JaxMARL MPE: 26 transitions)",
                    end - start,
                    EPISODE_LEN - 1
                ),
            );
        }
        out.push((id, start));
        start = end;
    }
    Ok(out)
}

fn check_actions(steps: &RecordBatch, spec: &EnvSpec, path: &Path) -> Result<()> {
    let actions = steps
        .column_by_name(col::ACTION)
        .expect("canonical")
        .as_fixed_size_list();
    let values = actions.values().as_primitive::<UInt8Type>().values();
    if let Some(j) = values.iter().position(|&a| a as usize >= spec.num_actions) {
        return bad(
            path,
            format!(
                "column 'action' row {}: action {} is out of range 0..{} for {}",
                j / spec.num_agents(),
                values[j],
                spec.num_actions,
                spec.name
            ),
        );
    }
    Ok(())
}

fn keep_mask(ids: &[u32], keep: &HashSet<u32>) -> BooleanArray {
    BooleanArray::from_iter(ids.iter().map(|id| Some(keep.contains(id))))
}

fn filter(batch: &RecordBatch, mask: &BooleanArray, path: &Path) -> Result<RecordBatch> {
    filter_record_batch(batch, mask).map_err(|e| DataError::new(path, e))
}

/// Pairs restricted to kept episodes, with `pair` renumbered 0..P−1 in order of
/// first appearance (so per-agent rows of one pair stay together).
fn keep_pairs(pairs: &RecordBatch, keep: &HashSet<u32>, path: &Path) -> Result<(RecordBatch, u64)> {
    let a = pairs
        .column_by_name(col::A)
        .expect("a canonical column")
        .as_primitive::<UInt32Type>();
    let b = pairs
        .column_by_name(col::B)
        .expect("a canonical column")
        .as_primitive::<UInt32Type>();
    let mask = BooleanArray::from_iter(
        (0..pairs.num_rows())
            .map(|i| Some(keep.contains(&a.value(i)) && keep.contains(&b.value(i)))),
    );
    let kept = filter(pairs, &mask, path)?;
    let dropped = (pairs.num_rows() - kept.num_rows()) as u64;
    let old = kept
        .column_by_name(col::PAIR)
        .expect("a canonical column")
        .as_primitive::<UInt32Type>();
    let mut ids = HashMap::new();
    let renumbered: Vec<u32> = old
        .values()
        .iter()
        .map(|p| {
            let next = ids.len() as u32;
            *ids.entry(*p).or_insert(next)
        })
        .collect();
    let mut columns = kept.columns().to_vec();
    let i = kept.schema().index_of(col::PAIR).expect("canonical");
    columns[i] = Arc::new(UInt32Array::from(renumbered));
    let batch =
        RecordBatch::try_new(kept.schema(), columns).map_err(|e| DataError::new(path, e))?;
    Ok((batch, dropped))
}

/// Check what `verify` checks of episodes against their steps: 26 steps each (done by
/// [`episode_ranges`]), Σ true_reward = true_return, unique ids in the order of steps.
fn check_returns(
    episodes: &RecordBatch,
    steps: &RecordBatch,
    ranges: &[(u32, usize)],
    path: &Path,
) -> Result<()> {
    let ids = episodes
        .column_by_name(col::EPISODE)
        .expect("a canonical column")
        .as_primitive::<UInt32Type>();
    let lens = episodes
        .column_by_name(col::LENGTH)
        .expect("a canonical column")
        .as_primitive::<UInt16Type>();
    let rets = episodes
        .column_by_name(col::TRUE_RETURN)
        .expect("a canonical column")
        .as_primitive::<Float32Type>();
    let rew = steps
        .column_by_name(col::TRUE_REWARD)
        .expect("a canonical column")
        .as_primitive::<Float32Type>();
    for (i, &(id, start)) in ranges.iter().enumerate() {
        debug_assert_eq!(ids.value(i), id);
        if lens.value(i) as usize != EPISODE_LEN {
            return bad(
                path,
                format!(
                    "episode {id} has length {}, expected {EPISODE_LEN}",
                    lens.value(i)
                ),
            );
        }
        let sum: f32 = rew.values()[start..start + EPISODE_LEN].iter().sum();
        let r = rets.value(i);
        if (sum - r).abs() > 1e-4 * sum.abs().max(r.abs()).max(1.0) {
            return bad(
                path,
                format!("episode {id}: sum of true_reward = {sum} but true_return = {r}"),
            );
        }
    }
    Ok(())
}

/// The canonical tables of a new dataset, checked.
struct Canonical {
    episodes: RecordBatch,
    steps: RecordBatch,
    pairs: Option<RecordBatch>,
}

/// Write a checked dataset: canonical types, zstd, the project's row groups.
fn write_dataset(
    spec: &EnvSpec,
    data: Canonical,
    lineage: Vec<LineageStep>,
    out: &Path,
    force: bool,
    mut summary: ImportSummary,
) -> Result<ImportSummary> {
    let dir = OutputDir::create(out, force)?;
    let dims = Dims {
        agents: spec.num_agents(),
        obs_dim: spec.max_obs_dim(),
    };
    let write =
        |name: &str, columns: &[Column], batch: &RecordBatch, row_group: usize| -> Result<u64> {
            let mut w =
                TableWriter::create(&dir.file(name), col::arrow_schema(columns, dims), row_group)?;
            let mut offset = 0;
            while offset < batch.num_rows() {
                let len = row_group.min(batch.num_rows() - offset);
                w.write(&batch.slice(offset, len))?;
                offset += len;
            }
            w.finish()
        };
    let mut m = Manifest::new(spec);
    let sources = data
        .episodes
        .column_by_name(col::SOURCE)
        .expect("canonical")
        .as_string::<i32>();
    for s in sources.iter().flatten() {
        *m.composition.entry(s.to_string()).or_default() += 1;
    }
    let episodes = write(
        EPISODES_FILE,
        col::EPISODES,
        &data.episodes,
        EPISODES_ROW_GROUP,
    )?;
    let steps = write(STEPS_FILE, col::STEPS, &data.steps, STEPS_ROW_GROUP)?;
    m.counts = Counts {
        episodes,
        steps,
        pairs: None,
        skipped: None,
    };
    m.record_table(&dir.tmp, EPISODES_FILE, episodes)?;
    m.record_table(&dir.tmp, STEPS_FILE, steps)?;
    if let Some(pairs) = &data.pairs {
        let n = write(PAIRS_FILE, col::PAIRS, pairs, 1 << 20)?;
        m.counts.pairs = Some(n);
        m.record_table(&dir.tmp, PAIRS_FILE, n)?;
    }
    m.lineage = lineage;
    m.write(&dir.file(MANIFEST_FILE))?;
    summary.path = dir.commit()?.display().to_string();
    summary.env = spec.name.into();
    summary.episodes = m.counts.episodes;
    summary.steps = m.counts.steps;
    summary.pairs = m.counts.pairs;
    Ok(summary)
}

fn file_parent(path: &Path) -> Result<Parent> {
    Ok(Parent {
        name: path.file_name().map(|n| n.to_string_lossy().into_owned()),
        path: path.display().to_string(),
        sha256: sha256_file(path)?,
    })
}

/// Adopt a dataset whose tables were edited outside mpeds.
pub fn from_edited(dir: &Path, out: &Path, args: &[String], force: bool) -> Result<ImportSummary> {
    let old = Dataset::open_edited(dir).map_err(|e| {
        DataError::new(
            e.path.clone(),
            format!(
                "{}; for files without an mpeds manifest use `mpeds import --env ENV --steps FILE`",
                e.msg
            ),
        )
    })?;
    let spec = old.env().scenario().spec().clone();
    let dims = old.dims();
    let mut summary = ImportSummary::default();

    let eps_table = read_table(&old.path(EPISODES_FILE), col::EPISODES, dims)?;
    let steps_table = read_table(&old.path(STEPS_FILE), col::STEPS, dims)?;
    let pairs_path = old.path(PAIRS_FILE);
    let pairs_table = if pairs_path.is_file() {
        Some(read_table(&pairs_path, col::PAIRS, dims)?)
    } else {
        None
    };
    for t in [Some(&eps_table), Some(&steps_table), pairs_table.as_ref()]
        .into_iter()
        .flatten()
    {
        t.dropped_columns(&mut summary.dropped_columns);
    }

    // episodes: unique ids, sorted
    let eps_path = &eps_table.path;
    let ids = eps_table.ids(col::EPISODE);
    let mut order: Vec<u32> = (0..ids.len() as u32).collect();
    order.sort_by_key(|&i| (ids[i as usize], i));
    if let Some(w) = order
        .windows(2)
        .find(|w| ids[w[0] as usize] == ids[w[1] as usize])
    {
        return bad(
            eps_path,
            format!(
                "episode id {} appears in rows {} and {}",
                ids[w[0] as usize], w[0], w[1]
            ),
        );
    }
    let episodes = take_record_batch(&eps_table.batch, &UInt32Array::from(order))
        .map_err(|e| DataError::new(eps_path, e))?;

    // steps: rows of listed episodes, sorted, 26 per episode
    let listed: HashSet<u32> = eps_table.ids(col::EPISODE).iter().copied().collect();
    let steps_path = &steps_table.path;
    let mask = keep_mask(steps_table.ids(col::EPISODE), &listed);
    let steps = filter(&steps_table.batch, &mask, steps_path)?;
    summary.dropped_step_rows = (steps_table.batch.num_rows() - steps.num_rows()) as u64;
    let steps = sort_steps(&steps, steps_path)?;
    let ranges = episode_ranges(&steps, steps_path)?;
    check_actions(&steps, &spec, steps_path)?;
    let with_steps: HashSet<u32> = ranges.iter().map(|r| r.0).collect();
    let episode_ids = episodes
        .column_by_name(col::EPISODE)
        .expect("a canonical column")
        .as_primitive::<UInt32Type>();
    let episodes = filter(
        &episodes,
        &keep_mask(episode_ids.values(), &with_steps),
        eps_path,
    )?;
    summary.dropped_episodes = (listed.len() - with_steps.len()) as u64;
    if episodes.num_rows() == 0 {
        return bad(
            dir,
            "no episode has both its episodes row and its steps: nothing to import",
        );
    }
    check_returns(&episodes, &steps, &ranges, steps_path)?;

    let pairs = match &pairs_table {
        Some(t) => {
            let (kept, dropped) = keep_pairs(&t.batch, &with_steps, &t.path)?;
            check_pairs(&kept, &t.path)?;
            summary.dropped_pairs = dropped;
            Some(kept)
        }
        None => None,
    };

    let mut parents = Vec::new();
    for t in [Some(&eps_table), Some(&steps_table), pairs_table.as_ref()]
        .into_iter()
        .flatten()
    {
        parents.push(file_parent(&t.path)?);
    }
    parents.push(Parent {
        name: Some("manifest".into()),
        path: old.path(MANIFEST_FILE).display().to_string(),
        sha256: sha256_file(&old.path(MANIFEST_FILE))?,
    });
    let mut lineage = old.manifest.lineage.clone();
    lineage.push(LineageStep::new("import", args, None, parents));
    write_dataset(
        &spec,
        Canonical {
            episodes,
            steps,
            pairs,
        },
        lineage,
        out,
        force,
        summary,
    )
}

fn check_pairs(pairs: &RecordBatch, path: &Path) -> Result<()> {
    let rows = super::pairs::PairRows::of(pairs);
    for i in 0..pairs.num_rows() {
        rows.check(i)
            .map_err(|e| DataError::new(path, format!("pair row {i}: {e}")))?;
    }
    Ok(())
}

/// Where trajectories made by other code are.
#[derive(Debug, Clone)]
pub struct ForeignFiles {
    pub env: EnvKind,
    pub steps: PathBuf,
    pub episodes: Option<PathBuf>,
    pub pairs: Option<PathBuf>,
    /// `source` of every episode when the episodes file gives none.
    pub source: String,
}

/// Build a dataset from trajectories made by other code.
pub fn from_files(
    files: &ForeignFiles,
    out: &Path,
    args: &[String],
    force: bool,
) -> Result<ImportSummary> {
    let spec = files.env.scenario().spec().clone();
    let dims = Dims {
        agents: spec.num_agents(),
        obs_dim: spec.max_obs_dim(),
    };
    let (n, d) = (dims.agents, dims.obs_dim);
    let mut summary = ImportSummary::default();
    let steps_table = read_table(&files.steps, FOREIGN_STEPS, dims)?;
    steps_table.dropped_columns(&mut summary.dropped_columns);
    let path = steps_table.path.clone();
    for c in [col::TRUE_REWARD, col::TRUE_AGENT_REWARD, NEXT_OBS] {
        steps_table.require_full(c)?;
    }
    let (has_team, has_agent) = (
        steps_table.has(col::TRUE_REWARD),
        steps_table.has(col::TRUE_AGENT_REWARD),
    );
    if !has_team && !has_agent {
        return bad(&path, "needs a reward: a 'true_agent_reward' column (one per agent) or 'true_reward' (the team's, spread and reference only)");
    }
    if !has_agent && matches!(spec.team, TeamReturn::MeanOverFirst(_)) {
        return bad(
            &path,
            format!("{}: the team reward alone does not give the prey's reward; add a 'true_agent_reward' column (one per agent)", spec.name),
        );
    }
    let steps = sort_steps(&steps_table.batch, &path)?;
    let ranges = episode_ranges(&steps, &path)?;
    check_actions(&steps, &spec, &path)?;
    let rows = steps.num_rows();
    let get = |name: &str| steps.column_by_name(name).expect("canonical");

    // Rewards: per agent as given or the team's broadcast; team as given or derived.
    let agent_rewards: Vec<f32> = if has_agent {
        get(col::TRUE_AGENT_REWARD)
            .as_fixed_size_list()
            .values()
            .as_primitive::<Float32Type>()
            .values()
            .to_vec()
    } else {
        let team = get(col::TRUE_REWARD).as_primitive::<Float32Type>().values();
        team.iter()
            .flat_map(|&r| std::iter::repeat_n(r, n))
            .collect()
    };
    let team: Vec<f32> = if has_team {
        let given = get(col::TRUE_REWARD)
            .as_primitive::<Float32Type>()
            .values()
            .to_vec();
        if has_agent {
            for (i, (g, r)) in given.iter().zip(agent_rewards.chunks_exact(n)).enumerate() {
                let derived = spec.team_return(r);
                if (g - derived).abs() > 1e-4 * g.abs().max(derived.abs()).max(1.0) {
                    return bad(
                        &path,
                        format!("row {i} (sorted by episode, t): true_reward {g} is not the team reward of true_agent_reward ({derived}); give one of the two columns"),
                    );
                }
            }
        }
        given
    } else {
        agent_rewards
            .chunks_exact(n)
            .map(|r| spec.team_return(r))
            .collect()
    };
    let ids: Vec<u32> = ranges.iter().map(|r| r.0).collect();
    let known: HashSet<u32> = ids.iter().copied().collect();

    // The optional episodes file: final_obs, source, policy, seed by episode id.
    let eps_table = match &files.episodes {
        Some(p) => {
            let t = read_table(p, FOREIGN_EPISODES, dims)?;
            for c in [col::SOURCE, col::POLICY, col::SEED, col::FINAL_OBS] {
                t.require_full(c)?;
            }
            t.dropped_columns(&mut summary.dropped_columns);
            Some(t)
        }
        None => None,
    };
    let mut row_of: HashMap<u32, usize> = HashMap::new();
    if let Some(t) = &eps_table {
        for (i, &e) in t.ids(col::EPISODE).iter().enumerate() {
            if !known.contains(&e) {
                return bad(
                    &t.path,
                    format!("episode {e} (row {i}) has no steps in {}", path.display()),
                );
            }
            if row_of.insert(e, i).is_some() {
                return bad(&t.path, format!("episode {e} appears twice"));
            }
        }
    }
    let from_file = |name: &str| eps_table.as_ref().filter(|t| t.has(name));
    let final_obs: Vec<f32> = if let Some(t) = from_file(col::FINAL_OBS) {
        let v = t
            .array(col::FINAL_OBS)
            .as_fixed_size_list()
            .values()
            .as_primitive::<Float32Type>()
            .values();
        let mut out = Vec::with_capacity(ids.len() * n * d);
        for &e in &ids {
            let i = *row_of.get(&e).ok_or_else(|| {
                DataError::new(&t.path, format!("episode {e} has no row, so no final_obs"))
            })?;
            out.extend_from_slice(&v[i * n * d..(i + 1) * n * d]);
        }
        out
    } else if steps_table.has(NEXT_OBS) {
        let v = get(NEXT_OBS)
            .as_fixed_size_list()
            .values()
            .as_primitive::<Float32Type>()
            .values();
        ranges
            .iter()
            .flat_map(|&(_, start)| {
                let last = start + EPISODE_LEN - 1;
                v[last * n * d..(last + 1) * n * d].iter().copied()
            })
            .collect()
    } else {
        return bad(
            &path,
            "no final observation: add a 'final_obs' column to --episodes (the observation after each episode's last step) or a 'next_obs' column to the steps",
        );
    };
    let strings = |name: &str, default: &str| -> Vec<String> {
        match from_file(name) {
            Some(t) => {
                let a = t.array(name).as_string::<i32>();
                ids.iter()
                    .map(|e| {
                        row_of
                            .get(e)
                            .map_or(default.to_string(), |&i| a.value(i).to_string())
                    })
                    .collect()
            }
            None => vec![default.to_string(); ids.len()],
        }
    };
    let sources = strings(col::SOURCE, &files.source);
    let policies = strings(col::POLICY, "imported");
    let seeds: Vec<u64> = match from_file(col::SEED) {
        Some(t) => {
            let a = t.array(col::SEED).as_primitive::<UInt64Type>();
            ids.iter()
                .map(|e| row_of.get(e).map_or(0, |&i| a.value(i)))
                .collect()
        }
        None => vec![0; ids.len()],
    };
    let mut returns = vec![0f32; ids.len()];
    let mut agent_returns = vec![0f32; ids.len() * n];
    for (k, &(_, start)) in ranges.iter().enumerate() {
        for r in start..start + EPISODE_LEN {
            returns[k] += team[r];
            for a in 0..n {
                agent_returns[k * n + a] += agent_rewards[r * n + a];
            }
        }
    }
    let c = ids.len();
    let episodes = col::EpisodeColumns {
        episode: ids.clone(),
        source: sources,
        policy: policies,
        deviator: vec![None; c],
        deviator_policy: vec![None; c],
        seed: seeds,
        stream_episode: ids.iter().map(|&e| e as u64).collect(),
        origin_episode: ids.clone(),
        length: vec![EPISODE_LEN as u16; c],
        true_return: returns,
        true_agent_return: agent_returns,
        final_obs,
        pred_return: None,
        pred_return_std: None,
    }
    .batch(dims)
    .map_err(|e| DataError::new(&path, e))?;
    let steps = RecordBatch::try_new(
        col::arrow_schema(col::STEPS, dims),
        vec![
            get(col::EPISODE).clone(),
            get(col::T).clone(),
            get(col::OBS).clone(),
            get(col::ACTION).clone(),
            Arc::new(Float32Array::from(team)),
            Arc::new(fsl(
                Arc::new(Float32Array::from(agent_rewards)),
                DataType::Float32,
                n,
            )),
            Arc::new(Float32Array::new_null(rows)),
            Arc::new(Float32Array::new_null(rows)),
        ],
    )
    .map_err(|e| DataError::new(&path, e))?;

    let pairs = match &files.pairs {
        Some(p) => Some(foreign_pairs(p, dims, &known, &mut summary)?),
        None => None,
    };

    let mut parents = vec![file_parent(&files.steps)?];
    for p in [&files.episodes, &files.pairs].into_iter().flatten() {
        parents.push(file_parent(p)?);
    }
    let lineage = vec![LineageStep::new("import", args, None, parents)];
    write_dataset(
        &spec,
        Canonical {
            episodes,
            steps,
            pairs,
        },
        lineage,
        out,
        force,
        summary,
    )
}

/// Pairs from other code: `a`, `b`, `y` (1 `a` preferred, 0 `b`, 0.5 a tie); the
/// optional columns are read as given, null where absent (a human's label has no
/// simulated probability).
fn foreign_pairs(
    path: &Path,
    dims: Dims,
    known: &HashSet<u32>,
    summary: &mut ImportSummary,
) -> Result<RecordBatch> {
    let t = read_table(path, FOREIGN_PAIRS, dims)?;
    t.dropped_columns(&mut summary.dropped_columns);
    let (a, b) = (t.ids(col::A), t.ids(col::B));
    for i in 0..t.batch.num_rows() {
        for e in [a[i], b[i]] {
            if !known.contains(&e) {
                return bad(
                    path,
                    format!("row {i} refers to episode {e}, which has no steps"),
                );
            }
        }
    }
    let rows = t.batch.num_rows();
    let batch = RecordBatch::try_new(
        col::arrow_schema(col::PAIRS, dims),
        vec![
            Arc::new(UInt32Array::from_iter_values(0..rows as u32)),
            t.array(col::A).clone(),
            t.array(col::B).clone(),
            t.array(col::AGENT).clone(),
            t.array(col::Y).clone(),
            t.array(col::P).clone(),
            t.array(col::STEEPNESS).clone(),
            t.array(col::ANNOTATOR).clone(),
            t.array(col::LABELLED_AT).clone(),
        ],
    )
    .map_err(|e| DataError::new(path, e))?;
    check_pairs(&batch, path)?;
    Ok(batch)
}
