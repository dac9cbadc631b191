//! What a training run depends on (`configs/*.toml`): the data, the model, the optimiser and
//! the loss weights, and the scene the decoder is built from. User-facing TOML: every section
//! is a `#[serde(default)]` struct, unknown keys are errors naming the key.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::learn::data::Transfer;
use crate::learn::model::ModelConfig;
use crate::scene::Scene;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DataConfig {
    /// Image side the albedos are resized to.
    pub size: usize,
    /// Number of albedos `train` simulates when no `--data` is given.
    pub simulate_count: usize,
    pub val_fraction: f64,
    pub transfer: Transfer,
}

impl Default for DataConfig {
    fn default() -> Self {
        Self {
            size: 64,
            simulate_count: 600,
            val_fraction: 0.2,
            transfer: Transfer::Srgb,
        }
    }
}

/// How the appearance term weighs images.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Appearance {
    /// Σ_masked (decoded − input)²: the paper's L2 in linear RGB. Dark skin, whose linear values
    /// are 10–50× smaller, contributes 100–2500× less to the loss.
    #[default]
    L2,
    /// The same L2 divided by the image's own mean squared value (masked): every skin tone
    /// weighs the same (measured: fmel as good, fblood worse, as the camera then drifts).
    RelativeL2,
}

/// Learning-rate schedule over the whole run (a function of the global step, so a resumed run
/// follows the same schedule).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Schedule {
    /// As the paper.
    #[default]
    Constant,
    /// Cosine decay from `lr` to `lr · lr_final_factor` (no measured gain in 10 epochs).
    Cosine,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OptimConfig {
    pub appearance: Appearance,
    pub schedule: Schedule,
    pub lr_final_factor: f64,
    pub epochs: usize,
    pub batch_size: usize,
    pub lr: f64,
    pub w_appearance: f64,
    pub w_camera_prior: f64,
    pub w_specular: f64,
    /// Weight of the Gauss–Newton map term (0: off, the paper's loss): Σ‖Δu‖² with Δu the
    /// per-pixel Gauss–Newton step (JᵀJ + λI)⁻¹Jᵀr of the maps' table coordinates, J the
    /// decoder's Jacobian at the prediction (finite differences, not differentiated) and r
    /// the colour residual. Its gradient w.r.t. the maps is 2Δu: blood, whose colour direction
    /// is close to melanin's, is pulled at the rate melanin is.
    pub w_gauss_newton: f64,
    /// Adam's ε (burn's default 1e-5; PyTorch's is 1e-8). 1e-8 gave the same fblood r over
    /// 10 epochs of the default run (0.03 vs 0.04), so burn's default stays.
    pub adam_epsilon: f64,
    /// Weight of the simulated-truth map term (0: off, the paper's self-supervised loss):
    /// the mean over masked pixels of (u_mel − u_mel,true)² + (u_blood − u_blood,true)², u the
    /// maps' table coordinates. Used only on data that carry ground truth (`simulate`'s);
    /// on other data the loss is the paper's.
    pub w_truth: f64,
    /// The light and camera heads' share of the truth term (`param_truth_term`, × w_truth).
    pub w_truth_params: f64,
    /// Epochs of physics-only supervision first (`learn::teacher`: images the decoder makes
    /// from maps, lights and cameras drawn from the priors, and the encoder taught to invert
    /// them); their steps use the lesson's loss alone. 0: none, the paper's recipe.
    pub physics_epochs: usize,
    /// Steps that teach the per-pixel branch (`model.pixel_hidden`) alone on random pixels
    /// decoded under lights and cameras from the priors (`learn::teacher::pixel_lesson`),
    /// before the first epoch, with their own Adam. 0: none.
    pub pixel_steps: usize,
    /// The pixel lessons' starting learning rate, decayed by a cosine to 1 % (0: `lr`).
    pub pixel_lr: f64,
    /// In every epoch step, the weight of a pixel lesson's loss on the per-pixel branch added
    /// to the step's loss (0: none): it keeps the branch an inverse of the decoder while the
    /// paper's loss trains the rest.
    pub w_pixel: f64,
    /// After those epochs, the weight of a lesson's loss added to each step's paper loss
    /// (0: the paper's loss alone).
    pub w_physics: f64,
}

impl Default for OptimConfig {
    fn default() -> Self {
        Self {
            appearance: Appearance::L2,
            schedule: Schedule::Constant,
            lr_final_factor: 0.01,
            epochs: 30,
            batch_size: 16,
            lr: 1e-3,
            w_appearance: 1e-3,
            w_camera_prior: 1e-4,
            w_specular: 1e-5,
            w_gauss_newton: 0.0,
            adam_epsilon: 1e-5,
            w_truth: 0.0,
            w_truth_params: 0.0,
            physics_epochs: 0,
            pixel_steps: 0,
            pixel_lr: 0.0,
            w_pixel: 0.0,
            w_physics: 0.0,
        }
    }
}

impl OptimConfig {
    /// The learning rate at global step `step` of `total`.
    pub fn lr_at(&self, step: usize, total: usize) -> f64 {
        match self.schedule {
            Schedule::Constant => self.lr,
            Schedule::Cosine => {
                let lo = self.lr * self.lr_final_factor;
                let t = step as f64 / total.max(1) as f64;
                lo + 0.5 * (self.lr - lo) * (1.0 + (std::f64::consts::PI * t).cos())
            }
        }
    }
}

/// Everything a training run depends on (`configs/*.toml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    pub seed: u64,
    pub data: DataConfig,
    pub model: ModelConfig,
    pub train: OptimConfig,
    pub scene: Scene,
}

impl TrainConfig {
    pub fn from_toml(text: &str, origin: &Path) -> Result<Self> {
        let cfg: TrainConfig = toml::from_str(text).map_err(|e| Error::Config {
            path: origin.to_path_buf(),
            message: e.to_string(),
        })?;
        cfg.validate().map_err(|e| Error::Config {
            path: origin.to_path_buf(),
            message: e.to_string(),
        })?;
        Ok(cfg)
    }

    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::from_toml(&text, path)
    }

    /// `configs/default.toml`, embedded so `train` runs from any directory.
    pub fn embedded_default() -> Result<Self> {
        Self::from_toml(
            include_str!("../../configs/default.toml"),
            Path::new("configs/default.toml (embedded)"),
        )
    }

    pub fn validate(&self) -> Result<()> {
        self.scene.validate()?;
        self.model.validate(self.data.size)?;
        let t = &self.train;
        if t.epochs == 0 || t.batch_size == 0 {
            return Err(Error::invalid(
                "train.epochs / train.batch_size",
                "positive integers",
            ));
        }
        if !(t.lr.is_finite() && t.lr > 0.0) {
            return Err(Error::invalid(
                "train.lr",
                format!("a positive learning rate, got {}", t.lr),
            ));
        }
        if !(t.adam_epsilon.is_finite() && t.adam_epsilon > 0.0) {
            return Err(Error::invalid(
                "train.adam_epsilon",
                format!("a positive epsilon, got {}", t.adam_epsilon),
            ));
        }
        for (name, w) in [
            ("train.w_appearance", t.w_appearance),
            ("train.w_camera_prior", t.w_camera_prior),
            ("train.w_specular", t.w_specular),
            ("train.w_gauss_newton", t.w_gauss_newton),
            ("train.w_physics", t.w_physics),
            ("train.w_pixel", t.w_pixel),
            ("train.pixel_lr", t.pixel_lr),
        ] {
            if !(w.is_finite() && w >= 0.0) {
                return Err(Error::invalid(
                    name,
                    format!("a non-negative weight, got {w}"),
                ));
            }
        }
        if !(0.0..1.0).contains(&self.data.val_fraction) {
            return Err(Error::invalid(
                "data.val_fraction",
                format!("a fraction in [0, 1), got {}", self.data.val_fraction),
            ));
        }
        if self.data.simulate_count < 2 {
            return Err(Error::invalid("data.simulate_count", "at least 2"));
        }
        Ok(())
    }

    pub fn to_toml(&self) -> Result<String> {
        toml::to_string_pretty(self).map_err(|e| Error::Internal(e.to_string()))
    }
}
