//! Var-store weights as safetensors bytes (f32, sorted by name): written to checkpoint files
//! and sent to actors as one `[u8]` payload, and loaded back into a matching var store.

use std::collections::HashMap;

use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

/// Why weights could not be encoded or loaded.
#[derive(Debug, thiserror::Error)]
pub enum WeightsError {
    /// The bytes are not a safetensors file.
    #[error("not a safetensors file: {0}")]
    Format(String),
    /// A variable of the var store is missing from the file.
    #[error("weights lack variable `{0}`")]
    Missing(String),
    /// A variable has another shape or dtype in the file.
    #[error("variable `{name}`: {message}")]
    Mismatch {
        /// The variable.
        name: String,
        /// What differs.
        message: String,
    },
    /// A libtorch error.
    #[error(transparent)]
    Torch(#[from] tch::TchError),
}

/// The variables of `vars` whose name starts with `prefix` (all when empty), sorted by name.
fn selected(vars: &VarStore, prefix: &str) -> Vec<(String, Tensor)> {
    let mut named: Vec<(String, Tensor)> = vars
        .variables()
        .into_iter()
        .filter(|(name, _)| name.starts_with(prefix))
        .collect();
    named.sort_by(|a, b| a.0.cmp(&b.0));
    named
}

/// Encodes the variables of `vars` under `prefix` (every variable when empty) as f32
/// safetensors bytes with `metadata`. The same weights give the same bytes.
pub fn encode(
    vars: &VarStore,
    prefix: &str,
    metadata: Option<HashMap<String, String>>,
) -> Result<Vec<u8>, WeightsError> {
    let data: Vec<(String, Vec<usize>, Vec<u8>)> = selected(vars, prefix)
        .into_iter()
        .map(|(name, t)| {
            let shape: Vec<usize> = t.size().iter().map(|&d| d as usize).collect();
            let flat = t
                .detach()
                .to_kind(Kind::Float)
                .to_device(Device::Cpu)
                .contiguous()
                .view([-1]);
            let values: Vec<f32> = Vec::try_from(&flat)?;
            Ok((
                name,
                shape,
                values.iter().flat_map(|v| v.to_le_bytes()).collect(),
            ))
        })
        .collect::<Result<_, WeightsError>>()?;
    let views = data
        .iter()
        .map(|(name, shape, bytes)| {
            safetensors::tensor::TensorView::new(safetensors::Dtype::F32, shape.clone(), bytes)
                .map(|v| (name.clone(), v))
                .map_err(|e| WeightsError::Format(e.to_string()))
        })
        .collect::<Result<Vec<_>, _>>()?;
    safetensors::serialize(views, metadata).map_err(|e| WeightsError::Format(e.to_string()))
}

/// Copies the f32 tensors of safetensors `bytes` into the variables of `vars` under `prefix`
/// (every variable when empty). Every such variable must be present with its shape; extra
/// tensors in `bytes` are ignored.
pub fn load(vars: &VarStore, prefix: &str, bytes: &[u8]) -> Result<(), WeightsError> {
    let file = safetensors::SafeTensors::deserialize(bytes)
        .map_err(|e| WeightsError::Format(e.to_string()))?;
    tch::no_grad(|| {
        for (name, mut var) in selected(vars, prefix) {
            let view = file
                .tensor(&name)
                .map_err(|_| WeightsError::Missing(name.clone()))?;
            let mismatch = |message: String| WeightsError::Mismatch {
                name: name.clone(),
                message,
            };
            if view.dtype() != safetensors::Dtype::F32 {
                return Err(mismatch(format!("dtype {:?}, expected F32", view.dtype())));
            }
            let shape: Vec<i64> = view.shape().iter().map(|&d| d as i64).collect();
            if shape != var.size() {
                return Err(mismatch(format!(
                    "shape {shape:?}, expected {:?}",
                    var.size()
                )));
            }
            let values: Vec<f32> = view
                .data()
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            let source = Tensor::from_slice(&values)
                .view(shape.as_slice())
                .to_device(var.device())
                .to_kind(var.kind());
            var.copy_(&source);
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::nn;

    fn store(seed: i64) -> VarStore {
        tch::manual_seed(seed);
        let vars = VarStore::new(Device::Cpu);
        let root = vars.root();
        let _ = nn::linear(&root / "policy" / "a", 3, 4, Default::default());
        let _ = nn::linear(&root / "backbone" / "b", 2, 2, Default::default());
        vars
    }

    #[test]
    fn round_trip_of_a_prefix() {
        let from = store(1);
        let to = store(2);
        let bytes = encode(&from, "policy.", None).unwrap();
        load(&to, "policy.", &bytes).unwrap();
        for (name, t) in from.variables() {
            let other = &to.variables()[&name];
            let same = t.equal(other);
            assert_eq!(same, name.starts_with("policy."), "{name}");
        }
        assert_eq!(bytes, encode(&from, "policy.", None).unwrap());
    }

    #[test]
    fn missing_and_mismatched_variables_are_named() {
        let from = store(1);
        let bytes = encode(&from, "policy.", None).unwrap();
        let err = load(&store(2), "", &bytes).unwrap_err();
        assert!(
            matches!(err, WeightsError::Missing(ref n) if n.starts_with("backbone.")),
            "{err}"
        );
        let other = VarStore::new(Device::Cpu);
        let _ = nn::linear(&other.root() / "policy" / "a", 3, 5, Default::default());
        let err = load(&other, "policy.", &bytes).unwrap_err();
        assert!(err.to_string().contains("shape"), "{err}");
        assert!(matches!(
            load(&other, "", b"junk"),
            Err(WeightsError::Format(_))
        ));
    }
}
