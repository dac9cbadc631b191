//! `biofacenet evaluate`: a trained run against a simulated dataset's ground truth.

use std::path::Path;

use crate::backend::Backend;
use crate::data::Dataset;
use crate::decoder::Decoder;
use crate::error::{Error, Result};
use crate::train::{Metrics, RunPaths, TrainConfig, load_model};

/// Load a run (its config and best or last model) and score it on every image of `data`.
/// What `evaluate_run` may change from the run's own settings.
#[derive(Debug, Clone, Default)]
pub struct EvalOptions {
    /// Use the last checkpoint instead of the best one.
    pub last: bool,
    /// Per-pixel refinement steps (default: the run's `model.refine_steps`).
    pub refine: Option<usize>,
    /// Joint scene refinement steps (default: the run's `model.refine_scene_steps`).
    pub refine_scene: Option<usize>,
    /// Decode under this scene instead of the run's: a scene that fixes the light and / or
    /// camera (a calibrated capture) replaces what the encoder predicts for them.
    pub scene: Option<crate::scene::Scene>,
}

pub fn evaluate_run(
    run: &Path,
    data: &Path,
    opts: &EvalOptions,
    backend: Backend,
) -> Result<Metrics> {
    let last = opts.last;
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
    let scene = opts.scene.clone().unwrap_or_else(|| cfg.scene.clone());
    if scene.kind != cfg.scene.kind {
        return Err(Error::invalid(
            "scene",
            format!("a scene of the run's kind ({:?})", cfg.scene.kind),
        ));
    }
    let decoder = Decoder::new(&scene, &device)?;
    let all: Vec<usize> = (0..dataset.items.len()).collect();
    crate::train::evaluate(
        &model,
        &decoder,
        &cfg.train,
        &dataset,
        &all,
        &device,
        crate::refine::Steps {
            scene: opts.refine_scene.unwrap_or(cfg.model.refine_scene_steps),
            maps: opts.refine.unwrap_or(cfg.model.refine_steps),
        },
    )
}
