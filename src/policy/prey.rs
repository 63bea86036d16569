//! The paper's learned prey as a file: importing the reference code's flax checkpoint
//! (`fixed_good_agent.msgpack`), saving and loading mpeds' own copy of it, and making
//! it the prey of `tag-paper` ([`ensure`]).
//!
//! The reference repository carries no licence, so mpeds ships no prey weights: a user
//! fetches the file once and `mpeds prey import` converts it into
//! `datasets/external/tag-paper-prey/` (git-ignored) after checking its sha256.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use sha2::{Digest, Sha256};

use crate::env::prey::{self, PreyNet, PREY_ACTIONS, PREY_HIDDEN, PREY_INPUT, TENSOR_SHAPES};
use crate::env::EnvKind;
use crate::nn::{self, Params, Tensor, TensorMut};

/// sha256 of the reference code's `model/tag/fixed_good_agent.msgpack` (473,124 bytes).
pub const PAPER_PREY_SHA256: &str =
    "ce986360de6088127f1eead1307379d3d9cad0706c6a88f75e9404957a82707c";
/// Where `prey import` writes and `tag-paper` looks by default (relative to the
/// working directory: the repository root, like `datasets/policies`).
pub const DEFAULT_DIR: &str = "datasets/external/tag-paper-prey";
/// Overrides [`DEFAULT_DIR`] for every verb (`--prey DIR` sets the same).
pub const ENV_VAR: &str = "MPEDS_PREY";
/// The card's `kind`.
pub const CARD_KIND: &str = "prey-gru";
/// Where to get the file, for the messages.
pub const SOURCE_URL: &str =
    "https://github.com/NataliaZhang/Jax-MARLHF/raw/main/model/tag/fixed_good_agent.msgpack";

/// `--prey DIR` of the verb running now.
static DIR_OVERRIDE: Mutex<Option<PathBuf>> = Mutex::new(None);
/// The directory the installed prey was loaded from.
static LOADED_FROM: Mutex<Option<PathBuf>> = Mutex::new(None);

fn locked<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// `--prey DIR`: the prey checkpoint the `tag-paper` envs use from now on; `None`
/// returns to `$MPEDS_PREY` or the default. Every verb sets it (to `None` without
/// `--prey`), so one verb's `--prey` does not carry over to the next run in process.
pub fn set_dir(dir: Option<PathBuf>) {
    *locked(&DIR_OVERRIDE) = dir;
}

/// The checkpoint directory in effect: `--prey`, then `$MPEDS_PREY`, then the default.
pub fn dir() -> PathBuf {
    if let Some(d) = locked(&DIR_OVERRIDE).clone() {
        return d;
    }
    match std::env::var_os(ENV_VAR) {
        Some(d) if !d.is_empty() => PathBuf::from(d),
        _ => PathBuf::from(DEFAULT_DIR),
    }
}

/// Loads and installs the prey when `kind` needs one (`tag-paper`); a no-op otherwise,
/// and when the prey of [`dir`] is installed already. Every verb that steps an env
/// calls it first, so a missing prey is a clear error.
pub fn ensure(kind: EnvKind) -> Result<(), String> {
    if kind != EnvKind::TagPaper {
        return Ok(());
    }
    let dir = dir();
    let mut loaded_from = locked(&LOADED_FROM);
    if prey::installed().is_some() && loaded_from.as_deref() == Some(dir.as_path()) {
        return Ok(());
    }
    if !dir.join(nn::WEIGHTS_FILE).exists() {
        return Err(format!(
            "tag-paper needs the paper's prey, not found in {}: download {SOURCE_URL} and run \
             `mpeds prey import fixed_good_agent.msgpack` (or point --prey / ${ENV_VAR} at an imported prey)",
            dir.display()
        ));
    }
    let net = load(&dir)?;
    prey::install(net);
    *loaded_from = Some(dir);
    Ok(())
}

/// mpeds' copy: `dir/model.safetensors` (tensors named as [`TENSOR_SHAPES`]) and a card.
pub fn load(dir: &Path) -> Result<PreyNet, String> {
    let mut tensors = PreyTensors(zeros());
    let card = nn::load(dir, &mut tensors).map_err(|e| e.to_string())?;
    if card.get("kind").and_then(|k| k.as_str()) != Some(CARD_KIND) {
        return Err(format!(
            "{}: not a prey checkpoint (card kind is not \"{CARD_KIND}\")",
            dir.display()
        ));
    }
    Ok(tensors.0)
}

pub fn save(dir: &Path, net: &PreyNet, card: &serde_json::Value) -> Result<(), String> {
    nn::save(dir, &PreyTensors(net.clone()), card).map_err(|e| e.to_string())
}

/// A network of the right shapes for [`load`] to fill (it overwrites every value).
fn zeros() -> PreyNet {
    PreyNet::random(&mut crate::rng::Rng::new(0), 0.0)
}

/// The prey's tensors under their checkpoint names (biases stored as `[1, n]`).
struct PreyTensors(PreyNet);

impl Params for PreyTensors {
    fn params(&self) -> Vec<Tensor<'_>> {
        TENSOR_SHAPES
            .iter()
            .zip(self.0.tensors())
            .map(|((name, shape), data)| Tensor {
                name: name.to_string(),
                shape: shape.to_vec(),
                data: data.as_slice(),
            })
            .collect()
    }
    fn params_mut(&mut self) -> Vec<TensorMut<'_>> {
        TENSOR_SHAPES
            .iter()
            .zip(self.0.tensors_mut())
            .map(|((name, shape), data)| TensorMut {
                name: name.to_string(),
                shape: shape.to_vec(),
                data: data.as_mut_slice(),
            })
            .collect()
    }
}

/// A flax checkpoint read into a [`PreyNet`], with what the import reports.
pub struct Imported {
    pub net: PreyNet,
    pub sha256: String,
    pub bytes: usize,
}

/// Reads a flax `serialization.to_bytes` file of the reference `ActorRNN`. `any`: skip
/// the check that it is the paper's prey (other prey of the same architecture).
pub fn import_flax(path: &Path, any: bool) -> Result<Imported, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
    let sha256 = format!("{:x}", Sha256::digest(&bytes));
    if !any && sha256 != PAPER_PREY_SHA256 {
        return Err(format!(
            "{}: sha256 {sha256} is not the paper's prey ({PAPER_PREY_SHA256}); \
             pass --any to import another prey of the same architecture",
            path.display()
        ));
    }
    let fail = |m: String| format!("{}: {m}", path.display());
    let value = msgpack::decode(&bytes).map_err(fail)?;
    let net = actor_rnn(&value).map_err(fail)?;
    Ok(Imported {
        net,
        sha256,
        bytes: bytes.len(),
    })
}

/// The reference `ActorRNN`'s parameter tree → the prey's tensors.
fn actor_rnn(root: &msgpack::Value) -> Result<PreyNet, String> {
    let params = root.get("params").unwrap_or(root);
    let rnn = params
        .get("ScannedRNN_0")
        .ok_or("no ScannedRNN_0 in the parameters (not an ActorRNN checkpoint)")?;
    // flax names the cell GRUCell_1 (ScannedRNN's initialize_carry builds a GRUCell_0
    // first); take whichever cell is there.
    let cell = match rnn {
        msgpack::Value::Map(m) => m
            .iter()
            .find(|(k, _)| k.starts_with("GRUCell"))
            .map(|(_, v)| v)
            .ok_or("no GRUCell inside ScannedRNN_0")?,
        _ => return Err("ScannedRNN_0 is not a map".into()),
    };
    let h = PREY_HIDDEN;
    let get = |node: &msgpack::Value, path: &str, shape: &[usize]| -> Result<Vec<f32>, String> {
        let mut v = node;
        for part in path.split('/') {
            v = v
                .get(part)
                .ok_or_else(|| format!("parameter {path} is missing"))?;
        }
        v.f32_array(shape)
            .map_err(|e| format!("parameter {path}: {e}"))
    };
    let (ir, iz, inn) = (
        get(cell, "ir/kernel", &[h, h])?,
        get(cell, "iz/kernel", &[h, h])?,
        get(cell, "in/kernel", &[h, h])?,
    );
    let (hr, hz, hn) = (
        get(cell, "hr/kernel", &[h, h])?,
        get(cell, "hz/kernel", &[h, h])?,
        get(cell, "hn/kernel", &[h, h])?,
    );
    let side_by_side = |a: &[f32], b: &[f32], c: &[f32]| -> Vec<f32> {
        (0..h)
            .flat_map(|row| {
                let r = row * h..(row + 1) * h;
                a[r.clone()]
                    .iter()
                    .chain(&b[r.clone()])
                    .chain(&c[r])
                    .copied()
                    .collect::<Vec<_>>()
            })
            .collect()
    };
    let mut input_bias = get(cell, "ir/bias", &[h])?;
    input_bias.extend(get(cell, "iz/bias", &[h])?);
    input_bias.extend(get(cell, "in/bias", &[h])?);
    let net = PreyNet {
        encoder_kernel: get(params, "Dense_0/kernel", &[PREY_INPUT, h])?,
        encoder_bias: get(params, "Dense_0/bias", &[h])?,
        input_kernel: side_by_side(&ir, &iz, &inn),
        input_bias,
        hidden_kernel: side_by_side(&hr, &hz, &hn),
        hidden_bias_n: get(cell, "hn/bias", &[h])?,
        head_kernel: get(params, "Dense_1/kernel", &[h, h])?,
        head_bias: get(params, "Dense_1/bias", &[h])?,
        logits_kernel: get(params, "Dense_2/kernel", &[h, PREY_ACTIONS])?,
        logits_bias: get(params, "Dense_2/bias", &[PREY_ACTIONS])?,
    };
    if cell.get("hr").and_then(|n| n.get("bias")).is_some()
        || cell.get("hz").and_then(|n| n.get("bias")).is_some()
    {
        return Err("the GRU's hr/hz have biases: not flax's GRUCell".into());
    }
    net.check_shapes()?;
    Ok(net)
}

/// The subset of MessagePack that flax's `msgpack_serialize` writes: maps with string
/// keys, and arrays as extension type 1 holding (shape, dtype name, raw bytes).
mod msgpack {
    use super::BTreeMap;

    // Every payload is kept: a value's Debug form names it in error messages.
    #[allow(dead_code)]
    #[derive(Debug, Clone)]
    pub enum Value {
        Nil,
        Bool(bool),
        Int(i64),
        Float(f64),
        Str(String),
        Bin(Vec<u8>),
        Array(Vec<Value>),
        Map(BTreeMap<String, Value>),
        Ext(i8, Vec<u8>),
    }

    /// flax's extension code for a numpy array.
    const NDARRAY: i8 = 1;

    impl Value {
        pub fn get(&self, key: &str) -> Option<&Value> {
            match self {
                Value::Map(m) => m.get(key),
                _ => None,
            }
        }

        /// A float32 array of exactly `shape`, as flat row-major values.
        pub fn f32_array(&self, shape: &[usize]) -> Result<Vec<f32>, String> {
            let Value::Ext(NDARRAY, payload) = self else {
                return Err("not a flax array".into());
            };
            let inner = decode(payload)?;
            let Value::Array(parts) = inner else {
                return Err("array header is not (shape, dtype, data)".into());
            };
            let [Value::Array(dims), Value::Str(dtype), Value::Bin(data)] = parts.as_slice() else {
                return Err("array header is not (shape, dtype, data)".into());
            };
            let dims: Vec<usize> = dims
                .iter()
                .map(|d| match d {
                    Value::Int(n) if *n >= 0 => Ok(*n as usize),
                    _ => Err("bad array shape".to_string()),
                })
                .collect::<Result<_, _>>()?;
            if dims != shape {
                return Err(format!("shape {dims:?}, expected {shape:?}"));
            }
            if dtype != "float32" {
                return Err(format!("dtype {dtype}, expected float32"));
            }
            let n: usize = shape.iter().product();
            if data.len() != 4 * n {
                return Err(format!("{} bytes for {n} float32 values", data.len()));
            }
            Ok(data
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect())
        }
    }

    pub fn decode(bytes: &[u8]) -> Result<Value, String> {
        let mut r = Reader { bytes, at: 0 };
        let v = r.value(0)?;
        if r.at != bytes.len() {
            return Err(format!(
                "{} trailing bytes after the msgpack value",
                bytes.len() - r.at
            ));
        }
        Ok(v)
    }

    struct Reader<'a> {
        bytes: &'a [u8],
        at: usize,
    }

    impl<'a> Reader<'a> {
        fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
            let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len());
            let end = end.ok_or_else(|| format!("msgpack truncated at byte {}", self.at))?;
            let s = &self.bytes[self.at..end];
            self.at = end;
            Ok(s)
        }
        fn uint(&mut self, n: usize) -> Result<u64, String> {
            Ok(self
                .take(n)?
                .iter()
                .fold(0u64, |acc, &b| (acc << 8) | b as u64))
        }
        fn len(&mut self, n: usize) -> Result<usize, String> {
            Ok(self.uint(n)? as usize)
        }
        fn value(&mut self, depth: usize) -> Result<Value, String> {
            if depth > 64 {
                return Err("msgpack nested too deeply".into());
            }
            let tag = self.take(1)?[0];
            Ok(match tag {
                0x00..=0x7f => Value::Int(tag as i64),
                0x80..=0x8f => self.map((tag & 0x0f) as usize, depth)?,
                0x90..=0x9f => self.array((tag & 0x0f) as usize, depth)?,
                0xa0..=0xbf => self.str((tag & 0x1f) as usize)?,
                0xc0 => Value::Nil,
                0xc2 => Value::Bool(false),
                0xc3 => Value::Bool(true),
                0xc4 | 0xc5 | 0xc6 => {
                    let n = self.len(1 << (tag - 0xc4))?;
                    Value::Bin(self.take(n)?.to_vec())
                }
                0xc7 | 0xc8 | 0xc9 => {
                    let n = self.len(1 << (tag - 0xc7))?;
                    self.ext(n)?
                }
                0xca => Value::Float(f32::from_bits(self.uint(4)? as u32) as f64),
                0xcb => Value::Float(f64::from_bits(self.uint(8)?)),
                0xcc..=0xcf => Value::Int(self.uint(1 << (tag - 0xcc))? as i64),
                0xd0 => Value::Int(self.uint(1)? as u8 as i8 as i64),
                0xd1 => Value::Int(self.uint(2)? as u16 as i16 as i64),
                0xd2 => Value::Int(self.uint(4)? as u32 as i32 as i64),
                0xd3 => Value::Int(self.uint(8)? as i64),
                0xd4..=0xd8 => self.ext(1 << (tag - 0xd4))?,
                0xd9 | 0xda | 0xdb => {
                    let n = self.len(1 << (tag - 0xd9))?;
                    self.str(n)?
                }
                0xdc | 0xdd => {
                    let n = self.len(2 << (tag - 0xdc))?;
                    self.array(n, depth)?
                }
                0xde | 0xdf => {
                    let n = self.len(2 << (tag - 0xde))?;
                    self.map(n, depth)?
                }
                0xe0..=0xff => Value::Int(tag as i8 as i64),
                0xc1 => return Err(format!("invalid msgpack byte 0xc1 at {}", self.at - 1)),
            })
        }
        fn str(&mut self, n: usize) -> Result<Value, String> {
            let s =
                std::str::from_utf8(self.take(n)?).map_err(|_| "msgpack string is not UTF-8")?;
            Ok(Value::Str(s.to_string()))
        }
        fn ext(&mut self, n: usize) -> Result<Value, String> {
            let code = self.take(1)?[0] as i8;
            Ok(Value::Ext(code, self.take(n)?.to_vec()))
        }
        fn array(&mut self, n: usize, depth: usize) -> Result<Value, String> {
            let mut items = Vec::with_capacity(n.min(1024));
            for _ in 0..n {
                items.push(self.value(depth + 1)?);
            }
            Ok(Value::Array(items))
        }
        fn map(&mut self, n: usize, depth: usize) -> Result<Value, String> {
            let mut m = BTreeMap::new();
            for _ in 0..n {
                let key = match self.value(depth + 1)? {
                    Value::Str(s) => s,
                    other => return Err(format!("msgpack map key {other:?} is not a string")),
                };
                m.insert(key, self.value(depth + 1)?);
            }
            Ok(Value::Map(m))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_saved_prey_loads_back_bit_for_bit() {
        let net = PreyNet::random(&mut crate::rng::Rng::new(3), 0.3);
        let dir = tempfile::tempdir().unwrap();
        let card = serde_json::json!({"kind": CARD_KIND});
        save(dir.path(), &net, &card).unwrap();
        assert_eq!(load(dir.path()).unwrap(), net);
    }

    #[test]
    fn truncated_msgpack_is_an_error_not_a_panic() {
        for bytes in [
            &[0xdeu8, 0xff][..],
            &[0x81, 0xa1][..],
            &[0xc1][..],
            &[0xc6, 0xff, 0xff, 0xff, 0xff][..],
        ] {
            assert!(msgpack::decode(bytes).is_err());
        }
    }
}
