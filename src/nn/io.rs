//! Checkpoints: weights as safetensors (PyTorch tensor names, F32, little-endian) and a
//! JSON "card" beside them (architecture, hyper-parameters, data lineage, metrics, as the
//! caller chooses). Every file is written to a temporary file in the same directory and
//! renamed into place, so a reader never sees half a file. Loading checks every name,
//! dtype and shape before it changes the model, and reports the file and the tensor.

use std::collections::{BTreeMap, HashMap};
use std::io::Write;
use std::path::{Path, PathBuf};

use safetensors::tensor::{Dtype, SafeTensors, TensorView};

use super::Params;

/// The weights file inside a model directory.
pub const WEIGHTS_FILE: &str = "model.safetensors";
/// The card file inside a model directory.
pub const CARD_FILE: &str = "card.json";

#[derive(Debug, thiserror::Error)]
pub enum NnError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not a valid safetensors file: {reason}")]
    Format { path: PathBuf, reason: String },
    #[error("{path}: tensor `{name}` is missing (the model expects shape {expected:?})")]
    MissingTensor {
        path: PathBuf,
        name: String,
        expected: Vec<usize>,
    },
    #[error("{path}: tensor `{name}` is not part of this model (wrong architecture?)")]
    UnexpectedTensor { path: PathBuf, name: String },
    #[error("{path}: tensor `{name}` has shape {found:?}, the model expects {expected:?}")]
    ShapeMismatch {
        path: PathBuf,
        name: String,
        found: Vec<usize>,
        expected: Vec<usize>,
    },
    #[error("{path}: tensor `{name}` has dtype {found}, expected F32")]
    DtypeMismatch {
        path: PathBuf,
        name: String,
        found: String,
    },
    #[error("{path}: card is not valid JSON: {source}")]
    Card {
        path: PathBuf,
        source: serde_json::Error,
    },
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> NnError + '_ {
    move |source| NnError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes `bytes` to `path` through a temporary file in the same directory and a rename.
fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), NnError> {
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let file_name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let temp = dir.join(format!(".{file_name}.tmp-{}", std::process::id()));
    let result = (|| {
        let mut file = std::fs::File::create(&temp)?;
        file.write_all(bytes)?;
        file.sync_all()?;
        std::fs::rename(&temp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&temp);
    }
    result.map_err(io_error(path))
}

/// Saves the model's tensors to one safetensors file.
pub fn save_weights(path: &Path, model: &impl Params) -> Result<(), NnError> {
    let tensors = model.params();
    let bytes: Vec<(String, Vec<usize>, Vec<u8>)> = tensors
        .iter()
        .map(|t| {
            (
                t.name.clone(),
                t.shape.clone(),
                t.data.iter().flat_map(|v| v.to_le_bytes()).collect(),
            )
        })
        .collect();
    let views = bytes
        .iter()
        .map(|(name, shape, data)| {
            TensorView::new(Dtype::F32, shape.clone(), data).map(|v| (name.as_str(), v))
        })
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| NnError::Format {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
    let metadata = HashMap::from([("format".to_string(), "mpeds-nn".to_string())]);
    let file = safetensors::serialize(views, Some(metadata)).map_err(|e| NnError::Format {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    write_atomically(path, &file)
}

/// Loads a safetensors file into `model`. The file must hold exactly the model's tensors,
/// as F32 with the model's shapes; on any error the model is left unchanged.
pub fn load_weights(path: &Path, model: &mut impl Params) -> Result<(), NnError> {
    let bytes = std::fs::read(path).map_err(io_error(path))?;
    let file = SafeTensors::deserialize(&bytes).map_err(|e| NnError::Format {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    let stored: BTreeMap<String, TensorView<'_>> = file.tensors().into_iter().collect();
    let err_path = || path.to_path_buf();

    // Validate everything first.
    let expected = model.params();
    for t in &expected {
        let view = stored.get(&t.name).ok_or_else(|| NnError::MissingTensor {
            path: err_path(),
            name: t.name.clone(),
            expected: t.shape.clone(),
        })?;
        if view.dtype() != Dtype::F32 {
            return Err(NnError::DtypeMismatch {
                path: err_path(),
                name: t.name.clone(),
                found: format!("{:?}", view.dtype()),
            });
        }
        if view.shape() != t.shape.as_slice() {
            return Err(NnError::ShapeMismatch {
                path: err_path(),
                name: t.name.clone(),
                found: view.shape().to_vec(),
                expected: t.shape.clone(),
            });
        }
    }
    if let Some(extra) = stored
        .keys()
        .find(|name| !expected.iter().any(|t| &t.name == *name))
    {
        return Err(NnError::UnexpectedTensor {
            path: err_path(),
            name: extra.clone(),
        });
    }
    drop(expected);

    for t in model.params_mut() {
        let data = stored[&t.name].data();
        for (dst, chunk) in t.data.iter_mut().zip(data.chunks_exact(4)) {
            *dst = f32::from_le_bytes([chunk[0], chunk[1], chunk[2], chunk[3]]);
        }
    }
    Ok(())
}

/// Saves `dir/model.safetensors` and `dir/card.json` (pretty-printed), creating `dir`.
pub fn save(dir: &Path, model: &impl Params, card: &serde_json::Value) -> Result<(), NnError> {
    std::fs::create_dir_all(dir).map_err(io_error(dir))?;
    save_weights(&dir.join(WEIGHTS_FILE), model)?;
    let card_path = dir.join(CARD_FILE);
    let mut text = serde_json::to_vec_pretty(card).map_err(|source| NnError::Card {
        path: card_path.clone(),
        source,
    })?;
    text.push(b'\n');
    write_atomically(&card_path, &text)
}

/// Loads `dir/model.safetensors` into `model` and returns the parsed `dir/card.json`.
pub fn load(dir: &Path, model: &mut impl Params) -> Result<serde_json::Value, NnError> {
    let card_path = dir.join(CARD_FILE);
    let text = std::fs::read(&card_path).map_err(io_error(&card_path))?;
    let card = serde_json::from_slice(&text).map_err(|source| NnError::Card {
        path: card_path,
        source,
    })?;
    load_weights(&dir.join(WEIGHTS_FILE), model)?;
    Ok(card)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::{GruNet, Mlp};
    use crate::rng::Rng;
    use ndarray::Array3;
    use serde_json::json;

    #[test]
    fn save_then_load_gives_identical_outputs() {
        let dir = tempfile::tempdir().unwrap();
        let net = GruNet::new(21, 8, 8, &[5], &mut Rng::new(61));
        let card =
            json!({"architecture": "gru_net", "hyper": {"lr": 1e-3}, "metrics": {"ce": 0.7}});
        save(dir.path(), &net, &card).unwrap();
        let mut loaded = GruNet::new(21, 8, 8, &[5], &mut Rng::new(62));
        assert_ne!(loaded, net);
        assert_eq!(load(dir.path(), &mut loaded).unwrap(), card);
        assert_eq!(loaded, net);
        let x = Array3::from_shape_simple_fn((3, 2, 21), {
            let mut rng = Rng::new(63);
            move || rng.uniform_f32(-1.0, 1.0)
        });
        let (mut a, mut b) = (Default::default(), Default::default());
        net.forward_train(x.view(), &mut a);
        loaded.forward_train(x.view(), &mut b);
        assert_eq!(a.output(), b.output());
        // No temporary files are left behind.
        let mut names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        names.sort();
        assert_eq!(names, [CARD_FILE, WEIGHTS_FILE]);
        // Names are PyTorch-style.
        let bytes = std::fs::read(dir.path().join(WEIGHTS_FILE)).unwrap();
        let file = SafeTensors::deserialize(&bytes).unwrap();
        assert_eq!(file.tensor("gru.weight_hh_l0").unwrap().shape(), [24, 8]);
        assert_eq!(file.tensor("head.0.bias").unwrap().shape(), [5]);
    }

    #[test]
    fn loading_a_wrong_or_corrupt_file_is_a_clear_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.safetensors");
        save_weights(&path, &Mlp::new(&[21, 64, 5], &mut Rng::new(1))).unwrap();

        let mut wider = Mlp::new(&[21, 128, 5], &mut Rng::new(2));
        let before = wider.clone();
        let err = load_weights(&path, &mut wider).unwrap_err();
        assert!(
            matches!(&err, NnError::ShapeMismatch { name, .. } if name == "0.weight"),
            "{err}"
        );
        assert!(
            err.to_string().contains("m.safetensors") && err.to_string().contains("[64, 21]"),
            "{err}"
        );
        assert_eq!(wider, before, "a failed load must not change the model");

        let mut deeper = Mlp::new(&[21, 64, 64, 5], &mut Rng::new(3));
        let err = load_weights(&path, &mut deeper).unwrap_err();
        assert!(
            matches!(
                &err,
                NnError::ShapeMismatch { .. } | NnError::MissingTensor { .. }
            ),
            "{err}"
        );
        let mut shallower = Mlp::new(&[21, 5], &mut Rng::new(3));
        assert!(matches!(
            load_weights(&path, &mut shallower),
            Err(NnError::ShapeMismatch { .. } | NnError::UnexpectedTensor { .. })
        ));

        let mut right = Mlp::new(&[21, 64, 5], &mut Rng::new(4));
        let bytes = std::fs::read(&path).unwrap();
        for corrupt in [
            &bytes[..bytes.len() / 2],
            &bytes[..5],
            &b"not a tensor file at all"[..],
        ] {
            std::fs::write(&path, corrupt).unwrap();
            let err = load_weights(&path, &mut right).unwrap_err();
            assert!(matches!(err, NnError::Format { .. }), "{err}");
        }
        let missing = load_weights(&dir.path().join("absent.safetensors"), &mut right).unwrap_err();
        assert!(
            matches!(missing, NnError::Io { .. })
                && missing.to_string().contains("absent.safetensors")
        );
        std::fs::write(dir.path().join(CARD_FILE), "{not json").unwrap();
        assert!(matches!(
            load(dir.path(), &mut right),
            Err(NnError::Card { .. })
        ));
    }
}
