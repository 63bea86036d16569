//! `label`: simulated preferences over pairs of episodes → pairs.parquet.
//!
//! The one verb that reads ground truth (true returns): it plays the human.

use std::sync::Arc;

use arrow::array::{
    Array, ArrayRef, AsArray, FixedSizeListArray, Float32Array, RecordBatch, UInt32Array,
    UInt8Array,
};
use arrow::datatypes::{Float32Type, UInt32Type};

use super::manifest::LineageStep;
use super::schema::{self as col};
use super::{DataError, Dataset, Result, TableWriter, EPISODES_FILE, MANIFEST_FILE, PAIRS_FILE};
use crate::prefs::{self, Normalize};
use crate::rng::Rng;

pub struct LabelConfig {
    pub pairs_per_episode: u32,
    pub steepness: f64,
    pub normalize: Normalize,
    pub seed: u64,
    /// One label per agent, from each agent's own return.
    pub per_agent: bool,
    pub args: Vec<String>,
    pub force: bool,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct LabelSummary {
    pub path: String,
    pub pairs: u64,
    pub rows: u64,
    /// Share of labels that agree with the noiseless comparison R_a > R_b.
    pub agreement_with_true_order: f64,
}

/// Episode ids, team returns and per-agent returns `[episodes][agents]`, table order.
pub fn true_returns(ds: &Dataset) -> Result<(Vec<u32>, Vec<f32>, Vec<Vec<f32>>)> {
    let (mut ids, mut team, mut agents) = (Vec::new(), Vec::new(), Vec::new());
    let n = ds.dims().agents;
    for b in ds.read_all(EPISODES_FILE)? {
        ids.extend_from_slice(
            b.column_by_name(col::EPISODE)
                .unwrap()
                .as_primitive::<UInt32Type>()
                .values(),
        );
        team.extend_from_slice(
            b.column_by_name(col::TRUE_RETURN)
                .unwrap()
                .as_primitive::<Float32Type>()
                .values(),
        );
        let per: &FixedSizeListArray = b
            .column_by_name(col::TRUE_AGENT_RETURN)
            .unwrap()
            .as_fixed_size_list();
        let vals = per.values().as_primitive::<Float32Type>();
        for row in vals.values().chunks_exact(n) {
            agents.push(row.to_vec());
        }
    }
    Ok((ids, team, agents))
}

pub fn label(ds: &Dataset, cfg: &LabelConfig) -> Result<LabelSummary> {
    let pairs_path = ds.path(PAIRS_FILE);
    if ds.has_pairs() && !cfg.force {
        return Err(DataError::new(
            &pairs_path,
            "dataset is already labelled (use --force to draw new pairs)",
        ));
    }
    if cfg.pairs_per_episode == 0 {
        return Err(DataError::new(
            &ds.dir,
            "--pairs-per-episode must be at least 1",
        ));
    }
    if !(cfg.steepness.is_finite() && cfg.steepness >= 0.0) {
        return Err(DataError::new(
            &ds.dir,
            "--steepness must be a finite number ≥ 0",
        ));
    }
    let (ids, team, per_agent) = true_returns(ds)?;
    if ids.len() < 2 {
        return Err(DataError::new(
            ds.path(EPISODES_FILE),
            "labelling needs at least 2 episodes",
        ));
    }
    let count = ids.len() * cfg.pairs_per_episode as usize;
    let pairs = prefs::draw_pairs(ids.len(), count, &mut Rng::stream(cfg.seed, 0));
    // Which returns decide: the team's, or each agent's own.
    let agents: Vec<Option<u8>> = if cfg.per_agent {
        (0..ds.dims().agents as u8).map(Some).collect()
    } else {
        vec![None]
    };
    let scores: Vec<Vec<f64>> = agents
        .iter()
        .map(|a| match a {
            None => prefs::normalize(&team, cfg.normalize),
            Some(k) => prefs::normalize(
                &per_agent.iter().map(|r| r[*k as usize]).collect::<Vec<_>>(),
                cfg.normalize,
            ),
        })
        .collect();
    let raw: Vec<Vec<f32>> = agents
        .iter()
        .map(|a| match a {
            None => team.clone(),
            Some(k) => per_agent.iter().map(|r| r[*k as usize]).collect(),
        })
        .collect();
    let mut label_rng = Rng::stream(cfg.seed, 1);
    let rows = count * agents.len();
    let (mut pair, mut a_ids, mut b_ids, mut agent_col, mut ys, mut ps) = (
        Vec::with_capacity(rows),
        Vec::with_capacity(rows),
        Vec::with_capacity(rows),
        Vec::with_capacity(rows),
        Vec::with_capacity(rows),
        Vec::with_capacity(rows),
    );
    let (mut agree, mut decided) = (0u64, 0u64);
    for (i, &(a, b)) in pairs.iter().enumerate() {
        for (k, agent) in agents.iter().enumerate() {
            let (p, y) = prefs::label(
                scores[k][a as usize],
                scores[k][b as usize],
                cfg.steepness,
                &mut label_rng,
            );
            let (ra, rb) = (raw[k][a as usize], raw[k][b as usize]);
            if ra != rb {
                decided += 1;
                agree += ((ra > rb) == (y == 1)) as u64;
            }
            pair.push(i as u32);
            a_ids.push(ids[a as usize]);
            b_ids.push(ids[b as usize]);
            agent_col.push(*agent);
            ys.push(y);
            ps.push(p as f32);
        }
    }
    let dims = ds.dims();
    let columns: Vec<ArrayRef> = vec![
        Arc::new(UInt32Array::from(pair)),
        Arc::new(UInt32Array::from(a_ids)),
        Arc::new(UInt32Array::from(b_ids)),
        Arc::new(UInt8Array::from(agent_col)),
        Arc::new(UInt8Array::from(ys)),
        Arc::new(Float32Array::from(ps)),
        Arc::new(Float32Array::from(vec![cfg.steepness as f32; rows])),
    ];
    let batch =
        RecordBatch::try_new(col::arrow_schema(col::PAIRS, dims), columns).expect("pairs schema");
    debug_assert_eq!(
        batch.column(3).null_count(),
        if cfg.per_agent { 0 } else { rows }
    );
    let tmp = pairs_path.with_extension(format!("parquet.tmp-{}", std::process::id()));
    let mut w = TableWriter::create(&tmp, col::arrow_schema(col::PAIRS, dims), 1 << 20)?;
    w.write(&batch)?;
    let written = w.finish()?;
    std::fs::rename(&tmp, &pairs_path).map_err(|e| DataError::new(&pairs_path, e))?;
    let mut m = ds.manifest.clone();
    m.counts.pairs = Some(written);
    m.record_table(&ds.dir, PAIRS_FILE, written)?;
    m.lineage.push(LineageStep::new(
        "label",
        &cfg.args,
        Some(cfg.seed),
        Vec::new(),
    ));
    m.write(&ds.path(MANIFEST_FILE))?;
    Ok(LabelSummary {
        path: pairs_path.display().to_string(),
        pairs: count as u64,
        rows: written,
        agreement_with_true_order: agree as f64 / decided.max(1) as f64,
    })
}
