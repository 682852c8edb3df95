//! The object centre-field network (REFERENCE §3): a dense 3-D CNN encoder of a candidate's
//! occupancy grid ([`encoder`]), a decoder predicting `c(p) = p − centre` at every point
//! ([`decoder`]), and the geometric verification the reward server calls ([`verify`]).
//!
//! Checkpoints are safetensors files. The encoder's tensors sit at the root with TRELLIS's
//! names (`input_layer.*`, `blocks.N.*`, `middle_block.N.*`), the decoder's under `decoder.`;
//! files written by [`CenterField::save`] carry the [`CenterFieldConfig`] as JSON in the
//! safetensors metadata under `center_field_config`.

pub mod augment;
pub mod config;
pub mod decoder;
pub mod encoder;
pub mod error;
pub mod train;
pub mod verify;

use std::collections::HashMap;
use std::path::Path;

use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

pub use config::{CenterFieldConfig, FieldHead};
pub use error::{CenterFieldError, Result};
pub use verify::{Verification, VerifyParams};

use decoder::Decoder;
use encoder::Encoder;

/// The checkpoint shipped with the project (`assets/center_field/small.safetensors`), trained
/// by `foundobj train-center-field`; the reward server loads it by default.
pub fn default_checkpoint() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/center_field/small.safetensors")
}

/// Metadata key holding the configuration in checkpoints written by [`CenterField::save`].
pub const CONFIG_METADATA_KEY: &str = "center_field_config";

/// The centre-field network with its variables.
#[derive(Debug)]
pub struct CenterField {
    vs: nn::VarStore,
    config: CenterFieldConfig,
    encoder: Encoder,
    decoder: Decoder,
}

impl CenterField {
    /// A network with random weights drawn from `seed` (libtorch's generator is reseeded).
    pub fn new(config: CenterFieldConfig, seed: u64, device: Device) -> Result<Self> {
        config.validate()?;
        tch::manual_seed(seed as i64);
        Ok(Self::build(config, device))
    }

    /// A copy of this network with its own variables (libtorch's generator is not reseeded).
    pub fn duplicate(&self) -> Result<Self> {
        let mut copy = Self::build(self.config.clone(), self.device());
        copy.vs.copy(&self.vs)?;
        Ok(copy)
    }

    /// The variables and modules of a validated configuration.
    fn build(config: CenterFieldConfig, device: Device) -> Self {
        let vs = nn::VarStore::new(device);
        let root = vs.root();
        let encoder = Encoder::new(&root, &config);
        let decoder = Decoder::new(&(&root / "decoder"), &config);
        CenterField {
            vs,
            config,
            encoder,
            decoder,
        }
    }

    /// Loads a checkpoint written by [`CenterField::save`] (its configuration comes from the
    /// file's metadata).
    pub fn load(path: &Path, device: Device) -> Result<Self> {
        let config = read_config(path)?;
        Self::load_with_config(path, config, device)
    }

    /// Loads every tensor of the network from `path` under an explicit configuration; tensors
    /// in the file that the network lacks are ignored, missing ones are an error.
    pub fn load_with_config(
        path: &Path,
        config: CenterFieldConfig,
        device: Device,
    ) -> Result<Self> {
        let mut net = Self::new(config, 0, device)?;
        net.vs
            .load(path)
            .map_err(|e| checkpoint_error(path, e.to_string()))?;
        Ok(net)
    }

    /// Overwrites the encoder's weights from a file with TRELLIS's encoder names (for example
    /// `ss_enc_conv3d_16l8_fp16.safetensors`; fp16 is converted). Every encoder tensor must be
    /// present with the right shape; decoder tensors and `out_layer.*` in the file are ignored.
    pub fn load_encoder(&mut self, path: &Path) -> Result<()> {
        self.copy_tensors(path, |name| !name.starts_with("decoder."), true)
            .map(|_| ())
    }

    /// Overwrites every variable that `path` holds under the same name and shape (a warm
    /// start from a checkpoint of another configuration, for example another head) and
    /// returns the names of the variables left as they were.
    pub fn init_from(&mut self, path: &Path) -> Result<Vec<String>> {
        self.copy_tensors(path, |_| true, false)
    }

    /// Copies the selected variables from a safetensors file (converted to f32). `strict`:
    /// a missing or differently shaped tensor is an error; otherwise it is skipped and named
    /// in the result.
    fn copy_tensors(
        &mut self,
        path: &Path,
        select: impl Fn(&str) -> bool,
        strict: bool,
    ) -> Result<Vec<String>> {
        let file =
            Tensor::read_safetensors(path).map_err(|e| checkpoint_error(path, e.to_string()))?;
        let file: HashMap<String, Tensor> = file.into_iter().collect();
        let mut vars = self.vs.variables();
        let mut names: Vec<&String> = vars.keys().filter(|n| select(n)).collect();
        names.sort();
        let mut skipped = Vec::new();
        let mut updates = Vec::new();
        for name in names {
            match file.get(name) {
                None => skipped.push(name.clone()),
                Some(src) if src.size() != vars[name].size() => {
                    if strict {
                        return Err(checkpoint_error(
                            path,
                            format!(
                                "tensor {name} has shape {:?}, the network expects {:?}",
                                src.size(),
                                vars[name].size()
                            ),
                        ));
                    }
                    skipped.push(name.clone());
                }
                Some(src) => updates.push((name.clone(), src.shallow_clone())),
            }
        }
        if strict && !skipped.is_empty() {
            return Err(checkpoint_error(
                path,
                format!("encoder tensors missing: {}", skipped.join(", ")),
            ));
        }
        tch::no_grad(|| {
            for (name, src) in updates {
                let dst = vars.get_mut(&name).expect("name comes from the var store");
                dst.copy_(&src.to_kind(Kind::Float).to_device(dst.device()));
            }
        });
        Ok(skipped)
    }

    /// Writes every tensor (f32) and the configuration to a safetensors file.
    pub fn save(&self, path: &Path) -> Result<()> {
        save_var_store(&self.vs, &self.config, path)
    }

    /// The sizes of this network.
    pub fn config(&self) -> &CenterFieldConfig {
        &self.config
    }

    /// The variables (for training and weight inspection).
    pub fn var_store(&self) -> &nn::VarStore {
        &self.vs
    }

    /// The variables, mutably (for loading optimiser states or freezing).
    pub fn var_store_mut(&mut self) -> &mut nn::VarStore {
        &mut self.vs
    }

    /// The device the weights live on.
    pub fn device(&self) -> Device {
        self.vs.device()
    }

    /// The latent grid `[B, C, S, S, S]` of an occupancy batch `[B, 1, G, G, G]` (float).
    pub fn encode(&self, occupancy: &Tensor) -> Tensor {
        self.encoder.forward(occupancy)
    }

    /// The predicted field `[B, N, 3]` at `queries [B, N, 3]` (normalised coordinates) for an
    /// occupancy batch `[B, 1, G, G, G]`. Records gradients unless called under `no_grad`.
    pub fn forward(&self, occupancy: &Tensor, queries: &Tensor) -> Tensor {
        self.decoder.forward(&self.encode(occupancy), queries)
    }
}

fn checkpoint_error(path: &Path, message: String) -> CenterFieldError {
    CenterFieldError::Checkpoint {
        path: path.to_path_buf(),
        message,
    }
}

/// Reads the configuration from a checkpoint's metadata.
pub fn read_config(path: &Path) -> Result<CenterFieldConfig> {
    let bytes = std::fs::read(path).map_err(|e| checkpoint_error(path, e.to_string()))?;
    let (_, meta) = safetensors::SafeTensors::read_metadata(&bytes)
        .map_err(|e| checkpoint_error(path, format!("not a safetensors file: {e}")))?;
    let json = meta
        .metadata()
        .as_ref()
        .and_then(|m| m.get(CONFIG_METADATA_KEY))
        .ok_or_else(|| {
            checkpoint_error(
                path,
                format!("no `{CONFIG_METADATA_KEY}` metadata (pass the configuration explicitly)"),
            )
        })?;
    serde_json::from_str(json)
        .map_err(|e| checkpoint_error(path, format!("bad configuration: {e}")))
}

/// Writes the tensors of `vs` (as f32, sorted by name) and `config` to a safetensors file.
pub fn save_var_store(vs: &nn::VarStore, config: &CenterFieldConfig, path: &Path) -> Result<()> {
    let json = serde_json::to_string(config).map_err(|e| checkpoint_error(path, e.to_string()))?;
    let meta = HashMap::from([(CONFIG_METADATA_KEY.to_string(), json)]);
    let bytes = crate::weights::encode(vs, "", Some(meta))
        .map_err(|e| checkpoint_error(path, e.to_string()))?;
    std::fs::write(path, bytes).map_err(|e| checkpoint_error(path, e.to_string()))
}
