//! `configs/rppg.toml`'s tables: the network, how videos become chunks (`[data]`) and how it
//! trains (`[train]`), checked as they are read.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::rppg::data::PrepConfig;
use crate::rppg::net::ModelKind;

/// `configs/rppg.toml`: the embedded default.
pub const DEFAULT_CONFIG: &str = include_str!("../../configs/rppg.toml");

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RppgConfig {
    pub seed: u64,
    /// The network: `physnet` (the default) or `prn`.
    #[serde(default)]
    pub model: ModelKind,
    #[serde(default)]
    pub data: PrepConfig,
    #[serde(default)]
    pub train: TrainSettings,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainSettings {
    pub epochs: usize,
    pub batch_size: usize,
    /// Adam's learning rate (the seed's 1e-4; 1e-3 left the loss's first plateau sooner here,
    /// `RPPG.md`).
    pub lr: f64,
    /// The last `final_epochs` epochs run at `final_lr` (a step decay; 0: none).
    pub final_epochs: usize,
    pub final_lr: f64,
    /// The spectral loss's weight beside the negative Pearson loss (`rppg::spectral`: −ln of the
    /// share of the prediction's power at the chunk's HR; 0: Pearson alone).
    pub spectral_weight: f64,
    /// The weight of 1 − r between the running sums (less their lines) of prediction and
    /// label, beside 1 − r itself (`loss::neg_pearson_integrated`; 0: none).
    pub integrated_weight: f64,
    /// The share of training chunks replayed faster or slower each epoch (`rppg::augment`), so
    /// their heart rates fall evenly in `speed_hr_bpm` (0: none).
    pub speed_share: f64,
    /// The band, BPM, that replayed chunks' heart rates are drawn from.
    pub speed_hr_bpm: [f64; 2],
    /// The share of training chunks given extra sensor noise each epoch (`augment::with_noise`;
    /// 0: none).
    pub noise_share: f64,
    /// The noise's level, drawn evenly from this range, in units of the chunk's own spread.
    pub noise_level: [f64; 2],
}

impl TrainSettings {
    /// The learning rate of epoch `epoch` (1-based).
    pub fn lr_at(&self, epoch: usize) -> f64 {
        if epoch + self.final_epochs > self.epochs {
            self.final_lr
        } else {
            self.lr
        }
    }
}

impl Default for TrainSettings {
    fn default() -> Self {
        Self {
            epochs: 10,
            batch_size: 4,
            lr: 1e-3,
            final_epochs: 0,
            final_lr: 1e-4,
            spectral_weight: 0.0,
            integrated_weight: 0.0,
            speed_share: 0.0,
            speed_hr_bpm: [40.0, 160.0],
            noise_share: 0.0,
            noise_level: [0.0, 2.0],
        }
    }
}

impl RppgConfig {
    pub fn from_toml(text: &str, origin: &Path) -> Result<Self> {
        let c: Self = toml::from_str(text).map_err(|e| Error::Config {
            path: origin.to_path_buf(),
            message: e.to_string(),
        })?;
        c.data.validate()?;
        let t = &c.train;
        let rate = |r: f64| r.is_finite() && r > 0.0 && r < 1.0;
        if t.epochs == 0 || t.batch_size == 0 || !rate(t.lr) || !rate(t.final_lr) {
            return Err(Error::invalid(
                "train",
                format!(
                    "epochs ≥ 1, batch_size ≥ 1, 0 < lr < 1, 0 < final_lr < 1, got {}, {}, {}, {}",
                    t.epochs, t.batch_size, t.lr, t.final_lr
                ),
            ));
        }
        if !(t.spectral_weight.is_finite() && (0.0..=100.0).contains(&t.spectral_weight)) {
            return Err(Error::invalid(
                "train.spectral_weight",
                format!("0..=100, got {}", t.spectral_weight),
            ));
        }
        if !(t.integrated_weight.is_finite() && (0.0..=100.0).contains(&t.integrated_weight)) {
            return Err(Error::invalid(
                "train.integrated_weight",
                format!("0..=100, got {}", t.integrated_weight),
            ));
        }
        if !(t.speed_share.is_finite() && (0.0..=1.0).contains(&t.speed_share)) {
            return Err(Error::invalid(
                "train.speed_share",
                format!("0..=1, got {}", t.speed_share),
            ));
        }
        let [lo, hi] = t.speed_hr_bpm;
        if !(lo.is_finite() && hi.is_finite() && 30.0 <= lo && lo < hi && hi <= 240.0) {
            return Err(Error::invalid(
                "train.speed_hr_bpm",
                format!("[low, high] with 30 ≤ low < high ≤ 240 BPM, got [{lo}, {hi}]"),
            ));
        }
        if !(t.noise_share.is_finite() && (0.0..=1.0).contains(&t.noise_share)) {
            return Err(Error::invalid(
                "train.noise_share",
                format!("0..=1, got {}", t.noise_share),
            ));
        }
        let [lo, hi] = t.noise_level;
        if !(lo.is_finite() && hi.is_finite() && 0.0 <= lo && lo <= hi && hi <= 10.0) {
            return Err(Error::invalid(
                "train.noise_level",
                format!("[low, high] with 0 ≤ low ≤ high ≤ 10, got [{lo}, {hi}]"),
            ));
        }
        if t.final_epochs >= t.epochs && t.final_epochs > 0 {
            return Err(Error::invalid(
                "train.final_epochs",
                format!("fewer than epochs ({}), got {}", t.epochs, t.final_epochs),
            ));
        }
        Ok(c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_last_epochs_run_at_the_final_rate() {
        let t = TrainSettings {
            epochs: 10,
            final_epochs: 3,
            ..TrainSettings::default()
        };
        let rates: Vec<f64> = (1..=10).map(|e| t.lr_at(e)).collect();
        assert_eq!(rates[..7], [1e-3; 7]);
        assert_eq!(rates[7..], [1e-4; 3]);
        let none = TrainSettings::default();
        assert!((1..=10).all(|e| none.lr_at(e) == 1e-3));
        let bad = "seed = 1\n[train]\nepochs = 3\nfinal_epochs = 3\n";
        let e = RppgConfig::from_toml(bad, Path::new("x.toml")).unwrap_err();
        assert!(e.to_string().contains("final_epochs"), "{e}");
        for w in ["-0.5", "nan", "1e3"] {
            let bad = format!("seed = 1\n[train]\nspectral_weight = {w}\n");
            let e = RppgConfig::from_toml(&bad, Path::new("x.toml")).unwrap_err();
            assert!(e.to_string().contains("train.spectral_weight"), "{w}: {e}");
        }
        for (field, bad) in [
            ("train.integrated_weight", "integrated_weight = -1.0"),
            ("train.speed_share", "speed_share = 1.5"),
            ("train.speed_share", "speed_share = -0.1"),
            ("train.speed_hr_bpm", "speed_hr_bpm = [160.0, 40.0]"),
            ("train.speed_hr_bpm", "speed_hr_bpm = [10.0, 160.0]"),
            ("train.noise_share", "noise_share = 2.0"),
            ("train.noise_level", "noise_level = [1.0, 0.5]"),
            ("train.noise_level", "noise_level = [0.0, 50.0]"),
        ] {
            let text = format!("seed = 1\n[train]\n{bad}\n");
            let e = RppgConfig::from_toml(&text, Path::new("x.toml")).unwrap_err();
            assert!(e.to_string().contains(field), "{bad}: {e}");
        }
        let ok = "seed = 1\n[train]\nspectral_weight = 0.5\n";
        assert_eq!(
            RppgConfig::from_toml(ok, Path::new("x.toml"))
                .unwrap()
                .train
                .spectral_weight,
            0.5
        );
    }
}
