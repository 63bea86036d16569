//! `verify`: recompute a dataset's hashes and check every structural invariant.
//!
//! Catches what offline-RL datasets get wrong most (D4RL's episode-boundary bugs):
//! ids unique, t = 0..len−1 in order with no gaps, 26 steps per episode, every
//! step row belongs to an episode, actions in range, Σ true_reward = true_return.

use std::collections::HashMap;

use arrow::array::{Array, AsArray, FixedSizeListArray, RecordBatch};
use arrow::datatypes::{Float32Type, UInt16Type, UInt32Type, UInt8Type};

use super::manifest::sha256_file;
use super::pairs::PairRows;
use super::schema as col;
use super::{DataError, Dataset, Result, EPISODES_FILE, PAIRS_FILE, STEPS_FILE};

#[derive(Debug, Clone, serde::Serialize)]
pub struct VerifyReport {
    pub path: String,
    pub env: String,
    pub episodes: u64,
    pub steps: u64,
    pub pairs: Option<u64>,
    pub tables_checked: Vec<String>,
}

fn bad<T>(path: &std::path::Path, msg: String) -> Result<T> {
    Err(DataError::new(path, msg))
}

/// Σ of f32 rewards in step order can differ from another writer's sum by rounding.
fn close(a: f32, b: f32) -> bool {
    (a - b).abs() <= 1e-4 * a.abs().max(b.abs()).max(1.0)
}

pub fn verify(ds: &Dataset) -> Result<VerifyReport> {
    let m = &ds.manifest;
    let horizon = ds.spec().horizon;
    // Hashes first: a corrupt file is named as such before any decoding error.
    for (name, info) in &m.tables {
        let path = ds.path(name);
        if !path.is_file() {
            return Err(DataError::new(
                &path,
                "missing table listed in the manifest",
            ));
        }
        let h = sha256_file(&path)?;
        if h != info.sha256 {
            return Err(DataError::new(
                &path,
                format!(
                    "sha256 {h} does not match the manifest ({}): the table changed since the manifest was written; run `mpeds import --from {} -o NEW` to adopt it",
                    info.sha256,
                    ds.dir.display()
                ),
            ));
        }
    }
    for required in [EPISODES_FILE, STEPS_FILE] {
        if !m.tables.contains_key(required) {
            return Err(DataError::new(
                ds.path(required),
                "table not listed in the manifest",
            ));
        }
    }
    let dims = ds.dims();
    let eps_path = ds.path(EPISODES_FILE);

    // episodes: unique ids, 26 steps each, remembered for the steps pass
    let mut returns: HashMap<u32, f32> = HashMap::new();
    let mut order = Vec::new();
    let mut composition: std::collections::BTreeMap<String, u64> = Default::default();
    for batch in ds.read_all(EPISODES_FILE)? {
        let ids = batch
            .column_by_name(col::EPISODE)
            .unwrap()
            .as_primitive::<UInt32Type>();
        let lens = batch
            .column_by_name(col::LENGTH)
            .unwrap()
            .as_primitive::<UInt16Type>();
        let rets = batch
            .column_by_name(col::TRUE_RETURN)
            .unwrap()
            .as_primitive::<Float32Type>();
        let sources = batch
            .column_by_name(col::SOURCE)
            .unwrap()
            .as_string::<i32>();
        for i in 0..batch.num_rows() {
            let e = ids.value(i);
            if lens.value(i) as usize != horizon {
                return bad(
                    &eps_path,
                    format!(
                        "episode {e} has length {}, expected {horizon}",
                        lens.value(i)
                    ),
                );
            }
            if returns.insert(e, rets.value(i)).is_some() {
                return bad(&eps_path, format!("episode id {e} appears twice"));
            }
            order.push(e);
            *composition.entry(sources.value(i).to_string()).or_default() += 1;
        }
    }
    if returns.is_empty() {
        return bad(&eps_path, "dataset has no episodes".into());
    }
    if returns.len() as u64 != m.counts.episodes {
        return bad(
            &eps_path,
            format!(
                "{} episodes, the manifest says {}",
                returns.len(),
                m.counts.episodes
            ),
        );
    }
    if composition != m.composition {
        return bad(
            &eps_path,
            format!(
                "sources {composition:?} differ from the manifest's composition {:?}",
                m.composition
            ),
        );
    }

    // steps: sorted by (episode, t), t = 0..25 without gaps, known episodes, sums
    let steps_path = ds.path(STEPS_FILE);
    let mut rows = 0u64;
    let mut current: Option<(u32, u16, f32)> = None; // (episode, next t, reward sum)
    let mut seen = 0usize;
    // Close the episode whose rows just ended: 26 steps, the right sum, in order.
    let finish = |cur: Option<(u32, u16, f32)>, seen: &mut usize| -> Result<()> {
        if let Some((e, next_t, sum)) = cur {
            if next_t as usize != horizon {
                return bad(
                    &steps_path,
                    format!("episode {e} has {next_t} steps, expected {horizon}"),
                );
            }
            let r = returns[&e];
            if !close(sum, r) {
                return bad(
                    &steps_path,
                    format!("episode {e}: sum of true_reward = {sum} but true_return = {r}"),
                );
            }
            if order.get(*seen) != Some(&e) {
                return bad(
                    &steps_path,
                    format!("episode {e} is out of order (steps must follow the episodes table)"),
                );
            }
            *seen += 1;
        }
        Ok(())
    };
    for batch in ds.batches(STEPS_FILE, None)? {
        let batch: RecordBatch = batch?;
        let ids = batch
            .column_by_name(col::EPISODE)
            .unwrap()
            .as_primitive::<UInt32Type>();
        let ts = batch
            .column_by_name(col::T)
            .unwrap()
            .as_primitive::<UInt16Type>();
        let rew = batch
            .column_by_name(col::TRUE_REWARD)
            .unwrap()
            .as_primitive::<Float32Type>();
        let actions: &FixedSizeListArray = batch
            .column_by_name(col::ACTION)
            .unwrap()
            .as_fixed_size_list();
        let obs: &FixedSizeListArray = batch.column_by_name(col::OBS).unwrap().as_fixed_size_list();
        if obs.value_length() as usize != dims.agents * dims.obs_dim || obs.null_count() > 0 {
            return bad(
                &steps_path,
                format!("obs rows must hold {}x{} floats", dims.agents, dims.obs_dim),
            );
        }
        let acts = actions.values().as_primitive::<UInt8Type>();
        if let Some(a) = acts
            .values()
            .iter()
            .find(|&&a| a as usize >= m.env.num_actions)
        {
            return bad(
                &steps_path,
                format!("action {a} out of range 0..{}", m.env.num_actions),
            );
        }
        for i in 0..batch.num_rows() {
            let (e, t) = (ids.value(i), ts.value(i));
            match current {
                Some((ce, next_t, ref mut sum)) if ce == e => {
                    if t != next_t {
                        return bad(
                            &steps_path,
                            format!("episode {e}: t = {t} where {next_t} was expected"),
                        );
                    }
                    *sum += rew.value(i);
                    current = Some((ce, next_t + 1, *sum));
                }
                _ => {
                    finish(current, &mut seen)?;
                    if !returns.contains_key(&e) {
                        return bad(
                            &steps_path,
                            format!("step row of episode {e}, which is not in the episodes table"),
                        );
                    }
                    if t != 0 {
                        return bad(&steps_path, format!("episode {e} starts at t = {t}, not 0"));
                    }
                    current = Some((e, 1, rew.value(i)));
                }
            }
        }
        rows += batch.num_rows() as u64;
    }
    finish(current, &mut seen)?;
    if seen != order.len() {
        return bad(
            &steps_path,
            format!("{} episodes have no steps", order.len() - seen),
        );
    }
    if rows != m.counts.steps {
        return bad(
            &steps_path,
            format!("{rows} step rows, the manifest says {}", m.counts.steps),
        );
    }

    let mut pairs = None;
    if ds.has_pairs() {
        let path = ds.path(PAIRS_FILE);
        let mut n = 0u64;
        for batch in ds.read_all(PAIRS_FILE)? {
            let rows = PairRows::of(&batch);
            for i in 0..batch.num_rows() {
                let (ea, eb) = (rows.a.value(i), rows.b.value(i));
                if !returns.contains_key(&ea) || !returns.contains_key(&eb) {
                    return bad(
                        &path,
                        format!(
                            "pair {} compares episodes {ea} and {eb}: both must exist",
                            n + i as u64
                        ),
                    );
                }
                if let Err(e) = rows.check(i) {
                    return bad(&path, format!("pair {}: {e}", n + i as u64));
                }
            }
            n += batch.num_rows() as u64;
        }
        if Some(n) != m.counts.pairs {
            return bad(
                &path,
                format!("{n} pairs, the manifest says {:?}", m.counts.pairs),
            );
        }
        pairs = Some(n);
    }
    Ok(VerifyReport {
        path: ds.dir.display().to_string(),
        env: m.env.name.clone(),
        episodes: m.counts.episodes,
        steps: rows,
        pairs,
        tables_checked: m.tables.keys().cloned().collect(),
    })
}
