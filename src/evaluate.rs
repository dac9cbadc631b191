//! `biofacenet evaluate`: a trained run against a simulated dataset's ground truth.

use std::path::Path;

use crate::backend::Backend;
use crate::data::Dataset;
use crate::decoder::Decoder;
use crate::error::{Error, Result};
use crate::train::{Metrics, RunPaths, TrainConfig, load_model};

/// Load a run (its config and best or last model) and score it on every image of `data`.
pub fn evaluate_run(run: &Path, data: &Path, last: bool, backend: Backend) -> Result<Metrics> {
    let paths = RunPaths {
        root: run.to_path_buf(),
    };
    let cfg = TrainConfig::load(&paths.config())?;
    let device = backend.device()?;
    let model_path = if last {
        let text =
            std::fs::read_to_string(paths.state()).map_err(|e| Error::io(paths.state(), e))?;
        let state: crate::train::CheckpointState = serde_json::from_str(&text)
            .map_err(|e| Error::input(paths.state(), format!("a checkpoint state ({e})")))?;
        run.join("checkpoint").join(state.model_file)
    } else {
        paths.best_model()
    };
    let model = load_model(&cfg, &model_path, &device)?;
    let dataset = Dataset::load(data, cfg.data.size, cfg.data.transfer)?;
    if dataset.items.iter().all(|i| i.truth.is_none()) {
        return Err(Error::input(
            data,
            "a simulated dataset with truth/ (made by `biofacenet simulate`)",
        ));
    }
    let decoder = Decoder::new(&cfg.scene, &device)?;
    let all: Vec<usize> = (0..dataset.items.len()).collect();
    crate::train::evaluate(&model, &decoder, &cfg.train, &dataset, &all, &device)
}
