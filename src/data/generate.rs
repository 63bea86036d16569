//! `generate`: roll a policy out for N episodes and stream them to a new dataset.
//!
//! Episodes are produced in blocks of [`BLOCK`] (simulated in parallel over the
//! cores) while a writer thread compresses the previous block, so memory stays
//! bounded whatever N and the two cores both work. Episode e depends only on
//! (seed, e): the output is identical for any thread count.

use std::path::Path;
use std::sync::mpsc::sync_channel;
use std::sync::Arc;

use arrow::array::{
    ArrayRef, FixedSizeListArray, Float32Array, RecordBatch, UInt16Array, UInt32Array, UInt8Array,
};
use arrow::datatypes::{DataType, Field};

use super::manifest::{LineageStep, Manifest};
use super::schema::{self, Dims};
use super::{
    OutputDir, Result, TableWriter, EPISODES_FILE, EPISODES_ROW_GROUP, MANIFEST_FILE, STEPS_FILE,
    STEPS_ROW_GROUP,
};
use crate::env::{EnvKind, EnvSpec, EPISODE_LEN};
use crate::policy::rollout::{rollout, Episodes};
use crate::policy::Policy;

/// Episodes simulated together: large enough to keep both cores busy, small enough
/// that a block (~6 MB for spread) stays in memory cheaply.
pub const BLOCK: usize = 1024;

pub struct GenerateConfig {
    pub env: EnvKind,
    pub episodes: u64,
    pub seed: u64,
    /// The `source` label of every episode (e.g. expert, rookie, random).
    pub source: String,
    /// The deviating agent of unilateral data, and a description of its policy.
    pub deviator: Option<(u8, String)>,
    /// The command line, recorded in the lineage.
    pub args: Vec<String>,
    pub force: bool,
    /// `(i, n)`: only the i-th of n contiguous parts of the `episodes` episodes, with
    /// their global ids (`concat` joins the parts into the unsharded dataset).
    pub shard: Option<(u64, u64)>,
}

impl GenerateConfig {
    /// The global episode ids this run makes.
    pub fn episode_range(&self) -> std::ops::Range<u64> {
        match self.shard {
            None => 0..self.episodes,
            Some((i, n)) => self.episodes * i / n..self.episodes * (i + 1) / n,
        }
    }
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct GenerateSummary {
    pub path: String,
    pub env: String,
    pub episodes: u64,
    pub steps: u64,
    pub mean_return: f64,
    pub steps_bytes: u64,
    pub seconds: f64,
}

/// Arrow arrays for a fixed-size list column.
pub fn fsl(values: ArrayRef, inner: DataType, size: usize) -> FixedSizeListArray {
    FixedSizeListArray::new(
        Arc::new(Field::new("item", inner, false)),
        size as i32,
        values,
        None,
    )
}

/// The steps rows of a block: `episode`, `t`, obs, actions, rewards (team and per agent).
pub fn steps_batch(spec: &EnvSpec, dims: Dims, block: &Episodes, ids: &[u32]) -> RecordBatch {
    let (n, d) = (dims.agents, dims.obs_dim);
    let rows = block.count * EPISODE_LEN;
    let episode: Vec<u32> = ids
        .iter()
        .flat_map(|&e| std::iter::repeat_n(e, EPISODE_LEN))
        .collect();
    let t: Vec<u16> = (0..rows).map(|r| (r % EPISODE_LEN) as u16).collect();
    let team: Vec<f32> = block
        .rewards
        .chunks_exact(n)
        .map(|r| spec.team_return(r))
        .collect();
    let columns: Vec<ArrayRef> = vec![
        Arc::new(UInt32Array::from(episode)),
        Arc::new(UInt16Array::from(t)),
        Arc::new(fsl(
            Arc::new(Float32Array::from(block.obs.clone())),
            DataType::Float32,
            n * d,
        )),
        Arc::new(fsl(
            Arc::new(UInt8Array::from(block.actions.clone())),
            DataType::UInt8,
            n,
        )),
        Arc::new(Float32Array::from(team)),
        Arc::new(fsl(
            Arc::new(Float32Array::from(block.rewards.clone())),
            DataType::Float32,
            n,
        )),
        Arc::new(Float32Array::new_null(rows)),
        Arc::new(Float32Array::new_null(rows)),
    ];
    RecordBatch::try_new(schema::arrow_schema(schema::STEPS, dims), columns)
        .expect("columns match the schema")
}

/// Per-episode sums in step order: `true_return` = Σ_t true_reward exactly as
/// `verify` recomputes it.
pub fn episode_returns(spec: &EnvSpec, block: &Episodes) -> (Vec<f32>, Vec<f32>) {
    let n = block.agents;
    let mut team = vec![0.0f32; block.count];
    let mut agent = vec![0.0f32; block.count * n];
    for k in 0..block.count {
        for t in 0..EPISODE_LEN {
            let r = &block.rewards[(k * EPISODE_LEN + t) * n..][..n];
            team[k] += spec.team_return(r);
            for (a, x) in agent[k * n..(k + 1) * n].iter_mut().zip(r) {
                *a += x;
            }
        }
    }
    (team, agent)
}

fn episodes_batch(
    spec: &EnvSpec,
    dims: Dims,
    cfg: &GenerateConfig,
    policy: &str,
    block: &Episodes,
) -> RecordBatch {
    let c = block.count;
    let ids: Vec<u32> = (0..c as u64)
        .map(|k| (block.first_episode + k) as u32)
        .collect();
    let (team, agent) = episode_returns(spec, block);
    let (deviator, deviator_policy) = match &cfg.deviator {
        Some((a, p)) => (Some(*a), Some(p.clone())),
        None => (None, None),
    };
    schema::EpisodeColumns {
        episode: ids.clone(),
        source: vec![cfg.source.clone(); c],
        policy: vec![policy.to_string(); c],
        deviator: vec![deviator; c],
        deviator_policy: vec![deviator_policy; c],
        seed: vec![cfg.seed; c],
        stream_episode: (0..c as u64).map(|k| block.first_episode + k).collect(),
        origin_episode: ids,
        length: vec![EPISODE_LEN as u16; c],
        true_return: team,
        true_agent_return: agent,
        final_obs: block.final_obs.clone(),
        pred_return: None,
        pred_return_std: None,
    }
    .batch(dims)
    .expect("columns match the schema")
}

/// Generate `cfg.episodes` episodes of `policy` into the new dataset `out`.
/// `progress` is called with the episodes done so far.
pub fn generate(
    out: &Path,
    cfg: &GenerateConfig,
    policy: &mut dyn Policy,
    progress: &mut dyn FnMut(u64),
) -> Result<GenerateSummary> {
    let start = std::time::Instant::now();
    if cfg.episodes == 0 {
        return Err(super::DataError::new(out, "--episodes must be at least 1"));
    }
    if cfg.episodes > u32::MAX as u64 {
        return Err(super::DataError::new(
            out,
            "--episodes must fit in u32 episode ids",
        ));
    }
    if let Some((i, n)) = cfg.shard {
        if n == 0 || i >= n || n > cfg.episodes {
            return Err(super::DataError::new(
                out,
                format!(
                    "--shard {i}/{n}: need 0 ≤ I < N ≤ --episodes ({})",
                    cfg.episodes
                ),
            ));
        }
    }
    let range = cfg.episode_range();
    let dir = OutputDir::create(out, cfg.force)?;
    let spec = cfg.env.scenario().spec().clone();
    let dims = Dims {
        agents: spec.num_agents(),
        obs_dim: spec.max_obs_dim(),
    };
    let policy_name = policy.name();
    let mut steps_w = TableWriter::create(
        &dir.file(STEPS_FILE),
        schema::arrow_schema(schema::STEPS, dims),
        STEPS_ROW_GROUP,
    )?;
    let mut eps_w = TableWriter::create(
        &dir.file(EPISODES_FILE),
        schema::arrow_schema(schema::EPISODES, dims),
        EPISODES_ROW_GROUP,
    )?;

    // Simulate on this thread (rayon inside), compress on a writer thread.
    let (tx, rx) = sync_channel::<(RecordBatch, RecordBatch)>(1);
    let mut return_sum = 0.0f64;
    let written = std::thread::scope(|s| -> Result<(u64, u64)> {
        let writer = s.spawn(move || -> Result<(u64, u64)> {
            for (eps, steps) in rx {
                eps_w.write(&eps)?;
                steps_w.write(&steps)?;
            }
            Ok((eps_w.finish()?, steps_w.finish()?))
        });
        let mut done = range.start;
        while done < range.end {
            let count = BLOCK.min((range.end - done) as usize);
            let block = rollout(cfg.env, policy, cfg.seed, done, count);
            let eps = episodes_batch(&spec, dims, cfg, &policy_name, &block);
            let ids: Vec<u32> = (done..done + count as u64).map(|e| e as u32).collect();
            let steps = steps_batch(&spec, dims, &block, &ids);
            return_sum += episode_returns(&spec, &block)
                .0
                .iter()
                .map(|&r| r as f64)
                .sum::<f64>();
            done += count as u64;
            if tx.send((eps, steps)).is_err() {
                break; // the writer failed; its error is reported below
            }
            progress(done - range.start);
        }
        drop(tx);
        writer.join().expect("writer thread does not panic")
    })?;

    let mut manifest = Manifest::new(&spec);
    manifest.counts.episodes = written.0;
    manifest.counts.steps = written.1;
    manifest.composition.insert(cfg.source.clone(), written.0);
    manifest.lineage.push(LineageStep::new(
        "generate",
        &cfg.args,
        Some(cfg.seed),
        Vec::new(),
    ));
    manifest.record_table(&dir.tmp, EPISODES_FILE, written.0)?;
    manifest.record_table(&dir.tmp, STEPS_FILE, written.1)?;
    manifest.write(&dir.file(MANIFEST_FILE))?;
    let steps_bytes = manifest.tables[STEPS_FILE].bytes;
    let path = dir.commit()?;
    Ok(GenerateSummary {
        path: path.display().to_string(),
        env: spec.name.into(),
        episodes: written.0,
        steps: written.1,
        mean_return: return_sum / written.0 as f64,
        steps_bytes,
        seconds: start.elapsed().as_secs_f64(),
    })
}
