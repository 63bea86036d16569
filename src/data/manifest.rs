//! manifest.json: the dataset card. Schema version, env, counts, composition by
//! source, lineage (every verb that shaped the data, with its arguments, seeds and
//! parents' hashes) and the sha256 of each table.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::schema::{Dims, READABLE_VERSIONS, SCHEMA_VERSION};
use super::{atomic_write, At, DataError, Result};
use crate::env::{EnvKind, EnvSpec, RelativePositions, TeamReturn};

pub const FORMAT: &str = "mpeds-dataset";

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Manifest {
    pub format: String,
    pub schema_version: u32,
    pub mpeds_version: String,
    pub env: EnvInfo,
    pub counts: Counts,
    /// Episodes per source name.
    pub composition: BTreeMap<String, u64>,
    /// Oldest first: the verb that made the data, then each verb that changed it.
    pub lineage: Vec<LineageStep>,
    /// File name → rows, bytes, sha256.
    pub tables: BTreeMap<String, TableInfo>,
    /// People's answers per annotator as of the last `annotate --merge` (their skips
    /// are counted here and are not pairs).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub annotators: BTreeMap<String, AnnotatorCounts>,
}

#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct AnnotatorCounts {
    /// Answers that are labels (a, b or a tie).
    pub labels: u64,
    pub ties: u64,
    pub skips: u64,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct EnvInfo {
    pub name: String,
    pub jaxmarl_id: String,
    pub agents: Vec<String>,
    /// Each agent's own observation length; `obs` rows are padded to `obs_dim`.
    pub obs_dims: Vec<usize>,
    pub obs_dim: usize,
    /// The most actions of any agent (`action` values of agent i are below
    /// `actions[i]`).
    pub num_actions: usize,
    pub episode_len: usize,
    /// A foreign spec's (absent for a built-in env, whose name defines the rest):
    /// each agent's action count, the team-return rule, the relative positions.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub actions: Option<Vec<usize>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub team: Option<TeamReturn>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub relative_positions: Option<RelativePositions>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub summary: Option<String>,
}

impl EnvInfo {
    /// The record of `spec`. A built-in's is its name and sizes (as every dataset
    /// mpeds wrote before foreign specs, so their manifests and hashes stand); a
    /// foreign spec's holds everything.
    pub fn of(spec: &EnvSpec) -> EnvInfo {
        let foreign = spec.kind.is_none();
        EnvInfo {
            name: spec.name.clone(),
            jaxmarl_id: spec.jaxmarl_id.clone(),
            agents: spec.agents.clone(),
            obs_dims: spec.obs_dims.clone(),
            obs_dim: spec.max_obs_dim(),
            num_actions: spec.num_actions(),
            episode_len: spec.horizon,
            actions: foreign.then(|| spec.actions.clone()),
            team: foreign.then_some(spec.team),
            relative_positions: foreign.then_some(spec.relative_positions),
            summary: foreign.then(|| spec.summary.clone()),
        }
    }

    /// The spec this record describes: mpeds' own for a built-in name (the record
    /// must agree with it), else the foreign spec it spells out.
    pub fn spec(&self) -> std::result::Result<EnvSpec, String> {
        if let Ok(kind) = self.name.parse::<EnvKind>() {
            let spec = kind.scenario().spec().clone();
            if EnvInfo::of(&spec) != *self {
                return Err(format!(
                    "env description does not match mpeds' '{}'",
                    self.name
                ));
            }
            return Ok(spec);
        }
        let n = self.agents.len();
        let spec = EnvSpec {
            name: self.name.clone(),
            jaxmarl_id: self.jaxmarl_id.clone(),
            agents: self.agents.clone(),
            obs_dims: self.obs_dims.clone(),
            actions: self
                .actions
                .clone()
                .unwrap_or_else(|| vec![self.num_actions; n]),
            horizon: self.episode_len,
            team: self.team.unwrap_or(TeamReturn::MeanOverAgents),
            relative_positions: self
                .relative_positions
                .unwrap_or(RelativePositions { from: 0, count: 0 }),
            summary: self.summary.clone().unwrap_or_default(),
            kind: None,
        };
        spec.validate()
            .map_err(|e| format!("env '{}': {e}", self.name))?;
        if spec.max_obs_dim() != self.obs_dim || spec.num_actions() != self.num_actions {
            return Err(format!(
                "env '{}': obs_dim {} and num_actions {} are not the widest of obs_dims and actions",
                self.name, self.obs_dim, self.num_actions
            ));
        }
        Ok(spec)
    }
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Counts {
    pub episodes: u64,
    pub steps: u64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pairs: Option<u64>,
    /// Queries a teacher (simulated or human) was asked and did not answer: counted
    /// here, never a label.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub skipped: Option<u64>,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct LineageStep {
    pub verb: String,
    pub args: Vec<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    pub mpeds_version: String,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub parents: Vec<Parent>,
}

impl LineageStep {
    pub fn new(verb: &str, args: &[String], seed: Option<u64>, parents: Vec<Parent>) -> Self {
        LineageStep {
            verb: verb.into(),
            args: args.to_vec(),
            seed,
            mpeds_version: env!("CARGO_PKG_VERSION").into(),
            parents,
        }
    }
}

/// An input of a verb: a dataset (its manifest's hash) or a model (its weights' hash).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Parent {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    pub path: String,
    pub sha256: String,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct TableInfo {
    pub rows: u64,
    pub bytes: u64,
    pub sha256: String,
    /// What every read checks (fast); sha256 is for `sha256sum` and `verify`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub blake3: Option<String>,
}

impl Manifest {
    pub fn new(spec: &EnvSpec) -> Manifest {
        Manifest {
            format: FORMAT.into(),
            schema_version: SCHEMA_VERSION,
            mpeds_version: env!("CARGO_PKG_VERSION").into(),
            env: EnvInfo::of(spec),
            counts: Counts {
                episodes: 0,
                steps: 0,
                pairs: None,
                skipped: None,
            },
            composition: BTreeMap::new(),
            lineage: Vec::new(),
            tables: BTreeMap::new(),
            annotators: BTreeMap::new(),
        }
    }

    pub fn read(path: &Path) -> Result<Manifest> {
        let text = std::fs::read_to_string(path).map_err(|e| {
            DataError::new(
                path,
                if e.kind() == std::io::ErrorKind::NotFound {
                    "missing manifest".to_string()
                } else {
                    e.to_string()
                },
            )
        })?;
        let value: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| DataError::new(path, format!("not valid JSON: {e}")))?;
        if value.get("format").and_then(|f| f.as_str()) != Some(FORMAT) {
            return Err(DataError::new(
                path,
                format!("not an mpeds dataset manifest (format should be \"{FORMAT}\")"),
            ));
        }
        match value.get("schema_version").and_then(|v| v.as_u64()) {
            Some(v) if v <= u32::MAX as u64 && READABLE_VERSIONS.contains(&(v as u32)) => {}
            Some(v) => {
                return Err(DataError::new(
                    path,
                    format!(
                    "schema version {v} is not supported (this mpeds reads versions {} to {}{})",
                    READABLE_VERSIONS.start(),
                    READABLE_VERSIONS.end(),
                    if v > SCHEMA_VERSION as u64 {
                        ": a newer mpeds wrote it"
                    } else {
                        ""
                    }
                ),
                ))
            }
            None => return Err(DataError::new(path, "missing schema_version")),
        }
        let m: Manifest = serde_json::from_value(value)
            .map_err(|e| DataError::new(path, format!("malformed manifest: {e}")))?;
        m.check_counts().map_err(|e| DataError::new(path, e))?;
        m.env.spec().map_err(|e| DataError::new(path, e))?;
        Ok(m)
    }

    /// The counts agree with the tables' rows and with the horizon's steps per
    /// episode (readers size buffers from them).
    fn check_counts(&self) -> std::result::Result<(), String> {
        let c = &self.counts;
        let len = self.env.episode_len;
        if c.steps != c.episodes.saturating_mul(len as u64) {
            return Err(format!(
                "counts disagree: {} steps for {} episodes of {len} steps",
                c.steps, c.episodes
            ));
        }
        for (name, rows) in [
            (super::EPISODES_FILE, Some(c.episodes)),
            (super::STEPS_FILE, Some(c.steps)),
            (super::PAIRS_FILE, c.pairs),
        ] {
            if let (Some(t), Some(rows)) = (self.tables.get(name), rows) {
                if t.rows != rows {
                    return Err(format!(
                        "counts say {rows} rows for {name}, its table entry {}",
                        t.rows
                    ));
                }
            }
        }
        Ok(())
    }

    pub fn write(&self, path: &Path) -> Result<()> {
        let mut text = serde_json::to_string_pretty(self).expect("manifest serialises");
        text.push('\n');
        atomic_write(path, text.as_bytes())
    }

    /// The env spec the manifest records (checked when it was read).
    pub fn spec(&self) -> EnvSpec {
        self.env.spec().expect("checked when the manifest was read")
    }

    pub fn dims(&self) -> Dims {
        Dims {
            agents: self.env.agents.len(),
            obs_dim: self.env.obs_dim,
        }
    }

    /// Records freshly written episodes and steps tables (a verb that builds a new
    /// dataset from others): every table is new, of this schema version, and without
    /// the inputs' labellers.
    pub fn record_new_tables(&mut self, dir: &Path, episodes: u64, steps: u64) -> Result<()> {
        self.schema_version = SCHEMA_VERSION;
        self.annotators.clear();
        self.tables.clear();
        self.record_table(dir, super::EPISODES_FILE, episodes)?;
        self.record_table(dir, super::STEPS_FILE, steps)
    }

    /// Record a table's row count, size and hash (after it is written). Writing
    /// pairs.parquet, the one table whose columns changed type in version 2, makes
    /// the dataset current; the other tables only gained nullable columns.
    pub fn record_table(&mut self, dir: &Path, name: &str, rows: u64) -> Result<()> {
        if name == super::PAIRS_FILE {
            self.schema_version = SCHEMA_VERSION;
        }
        let path = dir.join(name);
        let bytes = std::fs::metadata(&path).at(&path)?.len();
        self.tables.insert(
            name.into(),
            TableInfo {
                rows,
                bytes,
                sha256: sha256_file(&path)?,
                blake3: Some(blake3_file(&path)?),
            },
        );
        Ok(())
    }
}

pub fn sha256_file(path: &Path) -> Result<String> {
    let mut f = std::fs::File::open(path).at(path)?;
    let mut hasher = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = f.read(&mut buf).at(path)?;
        if n == 0 {
            break;
        }
        hasher.update(&buf[..n]);
    }
    Ok(hex(&hasher.finalize()))
}

pub fn blake3_file(path: &Path) -> Result<String> {
    let mut f = std::fs::File::open(path).at(path)?;
    let mut hasher = blake3::Hasher::new();
    // Large reads: blake3 hashes many 1 KiB chunks at once with SIMD.
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = f.read(&mut buf).at(path)?;
        if n == 0 {
            break;
        }
        hasher.update(&buf[..n]);
    }
    Ok(hasher.finalize().to_hex().to_string())
}

pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// A parent entry for a dataset directory: its manifest's hash, which covers the
/// hashes of all its tables.
pub fn dataset_parent(name: Option<&str>, dir: &Path) -> Result<Parent> {
    file_parent(name, dir, super::MANIFEST_FILE)
}

/// A parent entry for the directory `dir`, identified by the hash of its file `file`
/// (a model's weights, a dataset's manifest).
pub fn file_parent(name: Option<&str>, dir: &Path, file: &str) -> Result<Parent> {
    Ok(Parent {
        name: name.map(String::from),
        path: dir.display().to_string(),
        sha256: sha256_file(&dir.join(file))?,
    })
}
