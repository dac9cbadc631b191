//! A run's folder: where its files are, the checkpoint state that names the last complete
//! epoch's files, the `metrics.csv` rows, and loading a model record back.

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::store::ModuleRecord;
use burn::tensor::Device;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::learn::config::TrainConfig;
use crate::learn::model::UNet;

/// Where a run keeps its files.
pub struct RunPaths {
    pub root: PathBuf,
}

impl RunPaths {
    pub fn config(&self) -> PathBuf {
        self.root.join("config.toml")
    }
    pub fn state(&self) -> PathBuf {
        self.root.join("checkpoint").join("state.json")
    }
    pub fn metrics(&self) -> PathBuf {
        self.root.join("metrics.csv")
    }
    pub fn best_model(&self) -> PathBuf {
        self.root.join("best").join("model.bpk")
    }
    pub fn checkpoint_dir(&self) -> PathBuf {
        self.root.join("checkpoint")
    }
    /// The last completed epoch's state.
    pub fn read_state(&self) -> Result<CheckpointState> {
        let text = std::fs::read_to_string(self.state()).map_err(|e| Error::io(self.state(), e))?;
        serde_json::from_str(&text)
            .map_err(|e| Error::input(self.state(), format!("a checkpoint state ({e})")))
    }
}

/// The last completed epoch, as `checkpoint/state.json` records it (written after the files
/// it names, so it always points at complete files).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CheckpointState {
    pub epoch: usize,
    pub model_file: String,
    pub optim_file: String,
    pub best_val_loss: f64,
    pub best_epoch: usize,
    pub metrics_rows: Vec<String>,
}

impl Default for CheckpointState {
    /// Before the first epoch: nothing saved, no best yet.
    fn default() -> Self {
        Self {
            epoch: 0,
            model_file: String::new(),
            optim_file: String::new(),
            best_val_loss: f64::INFINITY,
            best_epoch: 0,
            metrics_rows: Vec::new(),
        }
    }
}

pub const METRICS_HEADER: &str = "epoch,train_loss,val_loss,val_psnr_db,fmel_mae,fmel_r,fblood_mae,fblood_r,cct_mae_k,camera_b_mae,seconds";

/// A model's record as burnpack bytes.
pub fn record_bytes(model: &UNet) -> Result<Vec<u8>> {
    let bytes = model
        .clone()
        .into_record()
        .into_bytes()
        .map_err(|e| Error::Internal(format!("serialising the model: {e}")))?;
    Ok(bytes.to_vec())
}

/// Load a model's parameters from a burnpack file into a freshly built model.
pub fn load_model(cfg: &TrainConfig, path: &Path, device: &Device) -> Result<UNet> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let record = ModuleRecord::from_bytes(burn::tensor::Bytes::from_bytes_vec(bytes))
        .map_err(|e| Error::input(path, format!("a burnpack model record ({e})")))?;
    let fresh = cfg.model.init(&cfg.scene, device);
    let expected = fresh.num_params();
    let model = fresh.try_load_record(record).map_err(|e| {
        Error::input(
            path,
            format!("a checkpoint of this model configuration ({e})"),
        )
    })?;
    // A record replaces tensors whole, shapes included: check it fits the configured model.
    let got = model.num_params();
    if got != expected {
        return Err(Error::input(
            path,
            format!(
                "a checkpoint of the configured model (filters {:?}, head_hidden {}: {expected} parameters), got one with {got} parameters",
                cfg.model.filters, cfg.model.head_hidden
            ),
        ));
    }
    Ok(model)
}
