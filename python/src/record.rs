//! `mpeds.record`'s Rust half: episodes gathered in Python from any PettingZoo env
//! become a dataset through the same checks and writer as `mpeds import --spec`.

use numpy::{PyReadonlyArray3, PyReadonlyArray4, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use mpeds::data::import::{from_recorded, Recorded};
use mpeds::data::manifest::LineageStep;

use crate::{error, foreign_spec, guarded};

fn contiguous<T: Clone + numpy::Element, D: numpy::ndarray::Dimension>(
    what: &str,
    a: &numpy::PyReadonlyArray<'_, T, D>,
) -> PyResult<Vec<T>> {
    a.as_slice().map(<[T]>::to_vec).map_err(|_| {
        PyValueError::new_err(format!(
            "{what} must be C-contiguous (np.ascontiguousarray)"
        ))
    })
}

/// Writes the dataset `out` of a foreign spec (`spec`: its JSON text) from `obs`
/// (episodes, horizon, agents, max_obs_dim) float32, `actions` (episodes, horizon,
/// agents) uint8, per-agent `rewards` (episodes, horizon, agents) float32,
/// `final_obs` (episodes, agents, max_obs_dim) float32 and each episode's `source`,
/// `policy` and `seed`; `args` is the lineage's record of the call. Returns the import
/// summary as JSON text.
#[pyfunction]
#[pyo3(signature = (out, spec, obs, actions, rewards, final_obs, source, policy, seed, args, force))]
#[allow(clippy::too_many_arguments)]
pub fn write_recorded(
    py: Python<'_>,
    out: std::path::PathBuf,
    spec: &str,
    obs: PyReadonlyArray4<'_, f32>,
    actions: PyReadonlyArray3<'_, u8>,
    rewards: PyReadonlyArray3<'_, f32>,
    final_obs: PyReadonlyArray3<'_, f32>,
    source: Vec<String>,
    policy: Vec<String>,
    seed: Vec<u64>,
    args: Vec<String>,
    force: bool,
) -> PyResult<String> {
    let spec = foreign_spec(spec)?;
    let (e, h, n, d) = (
        source.len(),
        spec.horizon,
        spec.num_agents(),
        spec.max_obs_dim(),
    );
    for (what, got, want) in [
        ("obs", obs.shape().to_vec(), vec![e, h, n, d]),
        ("actions", actions.shape().to_vec(), vec![e, h, n]),
        ("rewards", rewards.shape().to_vec(), vec![e, h, n]),
        ("final_obs", final_obs.shape().to_vec(), vec![e, n, d]),
    ] {
        if got != want {
            return Err(PyValueError::new_err(format!(
                "{what} must have shape {want:?}, got {got:?}"
            )));
        }
    }
    let rec = Recorded {
        obs: contiguous("obs", &obs)?,
        actions: contiguous("actions", &actions)?,
        rewards: contiguous("rewards", &rewards)?,
        final_obs: contiguous("final_obs", &final_obs)?,
        source,
        policy,
        seed,
    };
    let step = LineageStep::new("record", &args, None, Vec::new());
    let summary = py
        .detach(|| {
            guarded("mpeds.record", || {
                from_recorded(&spec, rec, step, &out, force)
            })
        })?
        .map_err(error)?;
    Ok(serde_json::to_string(&summary).expect("a summary serialises"))
}
