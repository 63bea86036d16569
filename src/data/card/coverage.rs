//! Joint state–action coverage (OG-MARL's SACo): unique rounded (observation,
//! action) rows per transition, over a dataset and per source.

use std::collections::HashSet;

use arrow::array::{Array, AsArray, FixedSizeListArray};
use arrow::datatypes::{Float32Type, UInt32Type, UInt8Type};

use super::Episodes;
use super::COVERAGE_DECIMALS;
use crate::data::schema as col;
use crate::data::{DataError, Dataset, Result, EPISODES_FILE, STEPS_FILE};

/// Unique (joint observation, joint action) pairs among `transitions` steps.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Coverage {
    pub unique: u64,
    pub transitions: u64,
}

impl Coverage {
    /// OG-MARL's joint SACo: unique pairs / transitions (0 for no transitions).
    pub fn saco(&self) -> f64 {
        if self.transitions == 0 {
            0.0
        } else {
            self.unique as f64 / self.transitions as f64
        }
    }
}

/// Counts unique (joint observation, joint action) rows, each hashed to 128 bits.
///
/// Each observation value x is rounded to 4 decimals as numpy's `np.round(x, 4)`
/// does (OG-MARL's `get_saco` rounds its (state, action) rows so before
/// `np.unique`): round half to even of x·10⁴. The product is taken in f64, exact
/// for every f32 input, where numpy multiplies in the array's f32; so a value within
/// an f32 rounding error of a half-way point can round the other way there. −0.0 and
/// 0.0 (and anything that rounds to either) are one value, as in numpy's
/// comparisons; every NaN is one value. A row's key is [`row_key`] of the rounded
/// values and the actions (blake3): with 128 bits, a collision among 10⁶ rows has a chance
/// of about 10¹²/2¹²⁹.
#[derive(Clone, Debug, Default)]
pub struct CoverageCounter {
    keys: HashSet<u128>,
    transitions: u64,
}

impl CoverageCounter {
    /// One transition: all agents' observations (padded, row-major) and actions.
    pub fn add(&mut self, obs: &[f32], action: &[u8]) {
        self.keys.insert(row_key(obs, action));
        self.transitions += 1;
    }

    pub fn coverage(&self) -> Coverage {
        Coverage {
            unique: self.keys.len() as u64,
            transitions: self.transitions,
        }
    }
}

/// x rounded to [`COVERAGE_DECIMALS`], as the bits of round-half-even(x·10⁴):
/// equal for values numpy's rounding makes equal, −0.0 folded into 0.0.
pub fn rounded_bits(x: f32) -> u64 {
    let y = (x as f64 * 10f64.powi(COVERAGE_DECIMALS)).round_ties_even();
    if y == 0.0 {
        0
    } else if y.is_nan() {
        f64::NAN.to_bits()
    } else {
        y.to_bits()
    }
}

/// The 128-bit key of one joint (observation, action) row: blake3 of the rounded
/// values, a separator and the actions, so a row's two parts cannot trade places.
pub fn row_key(obs: &[f32], action: &[u8]) -> u128 {
    let mut h = blake3::Hasher::new();
    for &x in obs {
        h.update(&rounded_bits(x).to_le_bytes());
    }
    h.update(&u64::MAX.to_le_bytes());
    h.update(action);
    let mut key = [0u8; 16];
    h.finalize_xof().fill(&mut key);
    u128::from_le_bytes(key)
}

/// Joint state–action coverage over all transitions and per source, streaming
/// steps.parquet (episode, obs, action only).
pub(super) fn coverage(ds: &Dataset, eps: &Episodes) -> Result<(Coverage, Vec<Coverage>)> {
    let path = ds.path(STEPS_FILE);
    let dims = ds.dims();
    let (obs_len, agents) = (dims.agents * dims.obs_dim, dims.agents);
    let mut all = CoverageCounter::default();
    let mut per: Vec<CoverageCounter> = vec![CoverageCounter::default(); eps.sources.len()];
    let mut last: Option<(u32, usize)> = None;
    let cols = [col::EPISODE, col::OBS, col::ACTION];
    for batch in ds.batches(STEPS_FILE, Some(&cols))? {
        let batch = batch?;
        let ids = batch
            .column_by_name(col::EPISODE)
            .expect("the reader gives canonical columns")
            .clone();
        let obs = batch
            .column_by_name(col::OBS)
            .expect("the reader gives canonical columns")
            .clone();
        let act = batch
            .column_by_name(col::ACTION)
            .expect("the reader gives canonical columns")
            .clone();
        let ids = ids.as_primitive::<UInt32Type>();
        let obs: &FixedSizeListArray = obs.as_fixed_size_list();
        let act: &FixedSizeListArray = act.as_fixed_size_list();
        // Offsets into the children: a sliced list starts past the child's start.
        let (obs_off, act_off) = (obs.offset(), act.offset());
        let obs_values = obs.values().as_primitive::<Float32Type>().values();
        let act_values = act.values().as_primitive::<UInt8Type>().values();
        for i in 0..batch.num_rows() {
            let e = ids.value(i);
            let k = match last {
                Some((le, k)) if le == e => k,
                _ => {
                    let k = *eps.of_episode.get(&e).ok_or_else(|| {
                        DataError::new(
                            &path,
                            format!("step of episode {e}, which {EPISODES_FILE} lacks; run `mpeds verify`"),
                        )
                    })?;
                    last = Some((e, k));
                    k
                }
            };
            let o = &obs_values[(obs_off + i) * obs_len..(obs_off + i + 1) * obs_len];
            let a = &act_values[(act_off + i) * agents..(act_off + i + 1) * agents];
            let key = row_key(o, a);
            all.keys.insert(key);
            all.transitions += 1;
            per[k].keys.insert(key);
            per[k].transitions += 1;
        }
    }
    Ok((
        all.coverage(),
        per.iter().map(CoverageCounter::coverage).collect(),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn coverage_of(rows: &[(&[f32], &[u8])]) -> Coverage {
        let mut c = CoverageCounter::default();
        for (o, a) in rows {
            c.add(o, a);
        }
        c.coverage()
    }

    #[test]
    fn coverage_counts_each_rounded_pair_once() {
        let rows: [(&[f32], &[u8]); 8] = [
            (&[0.1, 0.2], &[1, 2]),
            (&[0.1, 0.2], &[1, 2]),      // a duplicate
            (&[0.100_04, 0.2], &[1, 2]), // equal at 4 decimals
            (&[0.1, 0.2], &[2, 1]),      // another joint action
            (&[0.1001, 0.2], &[1, 2]),   // differs at the 4th decimal
            (&[0.0, 0.5], &[0, 0]),
            (&[-0.0, 0.5], &[0, 0]),      // −0.0 is 0.0
            (&[-0.000_01, 0.5], &[0, 0]), // rounds to −0.0
        ];
        let c = coverage_of(&rows);
        assert_eq!(
            c,
            Coverage {
                unique: 4,
                transitions: 8
            }
        );
        assert!((c.saco() - 0.5).abs() < 1e-12);
        assert_eq!(Coverage::default().saco(), 0.0);
    }

    #[test]
    fn rounding_is_numpy_round_half_even_at_four_decimals() {
        // Exact halves go to the even neighbour, as np.round does: 1/32 · 10⁴ = 312.5,
        // 3/32 · 10⁴ = 937.5.
        assert_eq!(rounded_bits(0.031_25), (312.0f64).to_bits());
        assert_eq!(rounded_bits(0.093_75), (938.0f64).to_bits());
        assert_eq!(rounded_bits(0.5), (5000.0f64).to_bits());
        assert_eq!(rounded_bits(0.123_44), (1234.0f64).to_bits());
        assert_eq!(rounded_bits(0.123_46), (1235.0f64).to_bits());
        assert_eq!(rounded_bits(-0.0), rounded_bits(0.0));
        assert_eq!(rounded_bits(-0.000_04), rounded_bits(0.0));
        assert_ne!(rounded_bits(0.000_1), rounded_bits(-0.000_1));
        assert_eq!(rounded_bits(f32::NAN), rounded_bits(-f32::NAN));
    }

    #[test]
    fn row_keys_separate_observations_from_actions() {
        assert_ne!(row_key(&[1.0], &[2]), row_key(&[1.0, 2.0], &[]));
        assert_ne!(row_key(&[0.1, 0.2], &[1, 2]), row_key(&[0.2, 0.1], &[1, 2]));
        assert_ne!(row_key(&[0.1, 0.2], &[1, 2]), row_key(&[0.1, 0.2], &[2, 1]));
        // Fixed: the same on every machine and run.
        assert_eq!(row_key(&[0.1, 0.2], &[1, 2]), row_key(&[0.1, 0.2], &[1, 2]));
    }
}
