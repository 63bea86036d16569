//! The tables' columns, defined once. Every other module names columns through the
//! constants here; schemas/*.md documents the same tables for humans, and a test
//! keeps the two in step.

use std::collections::HashMap;
use std::sync::Arc;

use arrow::datatypes::{DataType, Field, Schema, TimeUnit};

/// Bumped whenever a column changes meaning or type. Version 2: pairs carry human
/// labels (`y` a float target with ties at 0.5, `annotator`, `labelled_at`, `p` and
/// `steepness` nullable) and scores an ensemble's spread (`pred_*_std`).
pub const SCHEMA_VERSION: u32 = 2;

/// The versions this mpeds reads: a version-1 dataset reads as version 2 (the
/// normaliser turns its 0/1 `y` into floats and reads the columns it lacks as nulls).
pub const READABLE_VERSIONS: std::ops::RangeInclusive<u32> = 1..=SCHEMA_VERSION;

pub const EPISODE: &str = "episode";
pub const SOURCE: &str = "source";
pub const POLICY: &str = "policy";
pub const DEVIATOR: &str = "deviator";
pub const DEVIATOR_POLICY: &str = "deviator_policy";
pub const SEED: &str = "seed";
pub const STREAM_EPISODE: &str = "stream_episode";
pub const ORIGIN_EPISODE: &str = "origin_episode";
pub const LENGTH: &str = "length";
pub const TRUE_RETURN: &str = "true_return";
pub const TRUE_AGENT_RETURN: &str = "true_agent_return";
pub const PRED_RETURN: &str = "pred_return";
pub const PRED_RETURN_STD: &str = "pred_return_std";
pub const FINAL_OBS: &str = "final_obs";

pub const T: &str = "t";
pub const OBS: &str = "obs";
pub const ACTION: &str = "action";
pub const TRUE_REWARD: &str = "true_reward";
pub const TRUE_AGENT_REWARD: &str = "true_agent_reward";
pub const PRED_REWARD: &str = "pred_reward";
pub const PRED_REWARD_STD: &str = "pred_reward_std";

pub const PAIR: &str = "pair";
pub const A: &str = "a";
pub const B: &str = "b";
pub const AGENT: &str = "agent";
pub const Y: &str = "y";
pub const P: &str = "p";
pub const STEEPNESS: &str = "steepness";
pub const ANNOTATOR: &str = "annotator";
pub const LABELLED_AT: &str = "labelled_at";

/// Field-metadata keys carrying the shape of flattened per-agent columns.
pub const META_SHAPE: &str = "mpeds.shape";

/// A column's type, with list lengths named symbolically so that one definition
/// serves every env (and the docs can say `f32[agents*obs_dim]`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ty {
    U8,
    U16,
    U32,
    U64,
    F32,
    Str,
    /// Milliseconds since the Unix epoch, UTC.
    TimestampMs,
    /// f32 list of `agents` values.
    F32PerAgent,
    /// u8 list of `agents` values.
    U8PerAgent,
    /// f32 list of `agents * obs_dim` values, row-major `[agent][k]`.
    F32Obs,
}

impl Ty {
    /// The label schemas/*.md uses.
    pub fn label(self) -> &'static str {
        match self {
            Ty::U8 => "u8",
            Ty::U16 => "u16",
            Ty::U32 => "u32",
            Ty::U64 => "u64",
            Ty::F32 => "f32",
            Ty::Str => "string",
            Ty::TimestampMs => "timestamp[ms, UTC]",
            Ty::F32PerAgent => "f32[agents]",
            Ty::U8PerAgent => "u8[agents]",
            Ty::F32Obs => "f32[agents*obs_dim]",
        }
    }
}

#[derive(Clone, Copy, Debug)]
pub struct Column {
    pub name: &'static str,
    pub ty: Ty,
    pub nullable: bool,
}

const fn col(name: &'static str, ty: Ty, nullable: bool) -> Column {
    Column { name, ty, nullable }
}

pub const EPISODES: &[Column] = &[
    col(EPISODE, Ty::U32, false),
    col(SOURCE, Ty::Str, false),
    col(POLICY, Ty::Str, false),
    col(DEVIATOR, Ty::U8, true),
    col(DEVIATOR_POLICY, Ty::Str, true),
    col(SEED, Ty::U64, false),
    col(STREAM_EPISODE, Ty::U64, false),
    col(ORIGIN_EPISODE, Ty::U32, false),
    col(LENGTH, Ty::U16, false),
    col(TRUE_RETURN, Ty::F32, false),
    col(TRUE_AGENT_RETURN, Ty::F32PerAgent, false),
    col(PRED_RETURN, Ty::F32, true),
    col(FINAL_OBS, Ty::F32Obs, false),
    col(PRED_RETURN_STD, Ty::F32, true),
];

pub const STEPS: &[Column] = &[
    col(EPISODE, Ty::U32, false),
    col(T, Ty::U16, false),
    col(OBS, Ty::F32Obs, false),
    col(ACTION, Ty::U8PerAgent, false),
    col(TRUE_REWARD, Ty::F32, false),
    col(TRUE_AGENT_REWARD, Ty::F32PerAgent, false),
    col(PRED_REWARD, Ty::F32, true),
    col(PRED_REWARD_STD, Ty::F32, true),
];

pub const PAIRS: &[Column] = &[
    col(PAIR, Ty::U32, false),
    col(A, Ty::U32, false),
    col(B, Ty::U32, false),
    col(AGENT, Ty::U8, true),
    col(Y, Ty::F32, false),
    col(P, Ty::F32, true),
    col(STEEPNESS, Ty::F32, true),
    col(ANNOTATOR, Ty::Str, true),
    col(LABELLED_AT, Ty::TimestampMs, true),
];

/// The per-env sizes that fix list lengths.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Dims {
    pub agents: usize,
    pub obs_dim: usize,
}

fn arrow_field(c: &Column, dims: Dims) -> Field {
    let list = |inner: DataType, n: usize| {
        DataType::FixedSizeList(Arc::new(Field::new("item", inner, false)), n as i32)
    };
    let dt = match c.ty {
        Ty::U8 => DataType::UInt8,
        Ty::U16 => DataType::UInt16,
        Ty::U32 => DataType::UInt32,
        Ty::U64 => DataType::UInt64,
        Ty::F32 => DataType::Float32,
        Ty::Str => DataType::Utf8,
        Ty::TimestampMs => DataType::Timestamp(TimeUnit::Millisecond, Some("UTC".into())),
        Ty::F32PerAgent => list(DataType::Float32, dims.agents),
        Ty::U8PerAgent => list(DataType::UInt8, dims.agents),
        Ty::F32Obs => list(DataType::Float32, dims.agents * dims.obs_dim),
    };
    let f = Field::new(c.name, dt, c.nullable);
    match c.ty {
        Ty::F32Obs => f.with_metadata(HashMap::from([(
            META_SHAPE.to_string(),
            format!("[{},{}]", dims.agents, dims.obs_dim),
        )])),
        Ty::F32PerAgent | Ty::U8PerAgent => f.with_metadata(HashMap::from([(
            META_SHAPE.to_string(),
            format!("[{}]", dims.agents),
        )])),
        _ => f,
    }
}

pub fn arrow_schema(columns: &[Column], dims: Dims) -> Arc<Schema> {
    Arc::new(Schema::new(
        columns
            .iter()
            .map(|c| arrow_field(c, dims))
            .collect::<Vec<_>>(),
    ))
}

/// The episodes table's columns by name, for the verbs that make episodes (generate,
/// import): [`EpisodeColumns::batch`] puts each where [`EPISODES`] says, so no caller
/// depends on the column order. Per-agent and observation columns are flat, episode
/// by episode; `None` in an optional column is a null.
#[derive(Clone, Debug, Default)]
pub struct EpisodeColumns {
    pub episode: Vec<u32>,
    pub source: Vec<String>,
    pub policy: Vec<String>,
    pub deviator: Vec<Option<u8>>,
    pub deviator_policy: Vec<Option<String>>,
    pub seed: Vec<u64>,
    pub stream_episode: Vec<u64>,
    pub origin_episode: Vec<u32>,
    pub length: Vec<u16>,
    pub true_return: Vec<f32>,
    pub true_agent_return: Vec<f32>,
    pub final_obs: Vec<f32>,
    /// Unscored episodes: `None` (all null).
    pub pred_return: Option<Vec<f32>>,
    pub pred_return_std: Option<Vec<f32>>,
}

impl EpisodeColumns {
    /// The episodes as one record batch of the [`EPISODES`] schema.
    pub fn batch(self, dims: Dims) -> Result<arrow::array::RecordBatch, arrow::error::ArrowError> {
        use arrow::array::{
            ArrayRef, FixedSizeListArray, Float32Array, StringArray, UInt16Array, UInt32Array,
            UInt64Array, UInt8Array,
        };
        let rows = self.episode.len();
        let list = |values: Vec<f32>, size: usize| -> ArrayRef {
            Arc::new(FixedSizeListArray::new(
                Arc::new(Field::new("item", DataType::Float32, false)),
                size as i32,
                Arc::new(Float32Array::from(values)),
                None,
            ))
        };
        let optional = |values: Option<Vec<f32>>| -> ArrayRef {
            match values {
                Some(v) => Arc::new(Float32Array::from(v)),
                None => Arc::new(Float32Array::new_null(rows)),
            }
        };
        let mut s = self;
        let columns: Vec<ArrayRef> = EPISODES
            .iter()
            .map(|c| -> ArrayRef {
                match c.name {
                    EPISODE => Arc::new(UInt32Array::from(std::mem::take(&mut s.episode))),
                    SOURCE => Arc::new(StringArray::from(std::mem::take(&mut s.source))),
                    POLICY => Arc::new(StringArray::from(std::mem::take(&mut s.policy))),
                    DEVIATOR => Arc::new(UInt8Array::from(std::mem::take(&mut s.deviator))),
                    DEVIATOR_POLICY => {
                        Arc::new(StringArray::from(std::mem::take(&mut s.deviator_policy)))
                    }
                    SEED => Arc::new(UInt64Array::from(std::mem::take(&mut s.seed))),
                    STREAM_EPISODE => {
                        Arc::new(UInt64Array::from(std::mem::take(&mut s.stream_episode)))
                    }
                    ORIGIN_EPISODE => {
                        Arc::new(UInt32Array::from(std::mem::take(&mut s.origin_episode)))
                    }
                    LENGTH => Arc::new(UInt16Array::from(std::mem::take(&mut s.length))),
                    TRUE_RETURN => Arc::new(Float32Array::from(std::mem::take(&mut s.true_return))),
                    TRUE_AGENT_RETURN => {
                        list(std::mem::take(&mut s.true_agent_return), dims.agents)
                    }
                    FINAL_OBS => list(std::mem::take(&mut s.final_obs), dims.agents * dims.obs_dim),
                    PRED_RETURN => optional(s.pred_return.take()),
                    PRED_RETURN_STD => optional(s.pred_return_std.take()),
                    other => unreachable!("EpisodeColumns has no column {other}"),
                }
            })
            .collect();
        arrow::array::RecordBatch::try_new(arrow_schema(EPISODES, dims), columns)
    }
}
