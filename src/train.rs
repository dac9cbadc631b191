//! `biofacenet train`: the autoencoder (U-Net encoder + fixed physics decoder), Adam, per-epoch
//! metrics, atomic checkpoints and exact resume.
//!
//! Loss = w_appearance · Σ_masked (decoded − input)² (linear RGB in [0, 1], summed over the
//! masked pixels and 3 channels of each image, averaged over the batch: the scale the paper's
//! w1 = 1e-3 is applied to here) + w_camera_prior · ‖b‖² (averaged over the batch)
//! [+ w_specular · Σ|specular| in a photo scene].

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::store::ModuleRecord;
use burn::tensor::{Device, Tensor};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::backend::Backend;
use crate::data::{Dataset, Transfer};
use crate::decoder::{Decoder, DecoderInput, DecoderOutput, to_vec};
use crate::error::{Error, Result};
use crate::io::{write_atomic, write_json};
use crate::model::{ModelConfig, UNet};
use crate::scene::Scene;
use crate::simulate::{Simulator, fitzpatrick_group};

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
            include_str!("../configs/default.toml"),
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

/// The loss terms of one batch.
pub struct Loss {
    pub total: Tensor<1>,
    pub appearance: Tensor<1>,
}

pub fn loss(
    cfg: &OptimConfig,
    decoded: &DecoderOutput,
    target: Tensor<4>,
    mask: Tensor<4>,
) -> Loss {
    let n = target.dims()[0];
    let diff = (decoded.linear_srgb.clone() - target.clone()) * mask.clone();
    let per_image = diff.powi_scalar(2).sum_dims(&[1, 2, 3]); // [N, 1, 1, 1]
    let per_image = match cfg.appearance {
        Appearance::L2 => per_image,
        Appearance::RelativeL2 => {
            let energy = (target * mask.clone()).powi_scalar(2).sum_dims(&[1, 2, 3]);
            let count = mask.sum_dims(&[1, 2, 3]).mul_scalar(3.0).clamp_min(1.0);
            per_image / (energy / count).add_scalar(1e-6)
        }
    };
    let appearance = per_image.sum().div_scalar(n as f64);
    let n = n as f64;
    let mut total = appearance.clone().mul_scalar(cfg.w_appearance);
    if let Some(b) = &decoded.b {
        total = total
            + b.clone()
                .powi_scalar(2)
                .sum()
                .div_scalar(n)
                .mul_scalar(cfg.w_camera_prior);
    }
    if let Some(s) = &decoded.specular {
        total = total
            + s.clone()
                .abs()
                .sum()
                .div_scalar(n)
                .mul_scalar(cfg.w_specular);
    }
    Loss { total, appearance }
}

/// Mean over masked pixels of the squared table-coordinate error of both maps.
pub fn truth_term(
    input: &DecoderInput,
    truth: (Tensor<3>, Tensor<3>),
    mask: Tensor<4>,
) -> Tensor<1> {
    let [n, _, h, w] = mask.dims();
    let mask = mask.reshape([n, h, w]);
    let err = (input.u_mel.clone() - truth.0).powi_scalar(2)
        + (input.u_blood.clone() - truth.1).powi_scalar(2);
    (err * mask.clone()).sum() / mask.sum().clamp_min(1.0)
}

/// The light and camera heads against the simulated truth, averaged over the batch:
/// KL(w_true ‖ w_pred) of the mixture weights + w_D,true·((T − T_true)/21 000 K)² (the CCT
/// matters as much as daylight is in the mix) + Σ((b − b_true)/6)² where the camera is the PCA
/// model. Terms for a fixed light or camera are absent.
pub fn param_truth_term(
    enc: &crate::model::EncoderOutput,
    dec: &DecoderOutput,
    truth: &crate::data::ParamTruth,
) -> Option<Tensor<1>> {
    use crate::physics::light::{CCT_SPAN_K, N_ILLUMINANTS};
    use burn::tensor::activation::log_softmax;
    let mut total: Option<Tensor<1>> = None;
    let mut add = |t: Tensor<1>| {
        total = Some(match total.take() {
            Some(s) => s + t,
            None => t,
        })
    };
    if let (Some(z), Some(cct)) = (&enc.light_logits, &dec.cct) {
        let n = z.dims()[0] as f64;
        let w = truth.light_weights.clone();
        let log_p = log_softmax(z.clone().narrow(1, 0, N_ILLUMINANTS), 1);
        let kl = (w.clone() * (w.clone().clamp_min(1e-12).log() - log_p)).sum();
        let w_d = w.narrow(1, 1, 1);
        let cct_err = (((cct.clone() - truth.cct_k.clone()).div_scalar(CCT_SPAN_K)).powi_scalar(2)
            * w_d)
            .sum();
        add((kl + cct_err).div_scalar(n));
    }
    if let Some(b) = &dec.b {
        let n = b.dims()[0] as f64;
        let err = ((b.clone() - truth.camera_b.clone()).div_scalar(6.0)).powi_scalar(2)
            * truth.has_b.clone();
        add(err.sum().div_scalar(n));
    }
    total
}

/// Σ_pixels ‖Δu‖² / N, Δu = (JᵀJ + λI)⁻¹Jᵀr per pixel (see `OptimConfig::w_gauss_newton`).
pub fn gauss_newton_term(
    decoder: &Decoder,
    enc: &crate::model::EncoderOutput,
    decoded: &DecoderOutput,
    target: Tensor<4>,
    mask: Tensor<4>,
) -> Result<Tensor<1>> {
    let input = enc.decoder_input();
    let n = target.dims()[0];
    let h = 1e-3;
    let (um, ub) = (input.u_mel.clone().detach(), input.u_blood.clone().detach());
    let shifted = |dm: f64, db: f64| -> Result<Tensor<4>> {
        Ok(decoder
            .forward(DecoderInput {
                u_mel: um.clone().add_scalar(dm),
                u_blood: ub.clone().add_scalar(db),
                light_logits: input.light_logits.clone().map(|t| t.detach()),
                camera_logits: input.camera_logits.clone().map(|t| t.detach()),
                shading: input.shading.clone().map(|t| t.detach()),
                specular: input.specular.clone().map(|t| t.detach()),
            })?
            .linear_srgb
            .detach())
    };
    let base = decoded.linear_srgb.clone().detach();
    // One-sided differences, stepping inwards at the table's upper edge.
    let jm = (shifted(-h, 0.0)? - base.clone()).div_scalar(-h);
    let jb = (shifted(0.0, -h)? - base).div_scalar(-h);
    let r = (decoded.linear_srgb.clone() - target) * mask.clone();
    let a = jm.clone().powi_scalar(2).sum_dim(1);
    let b = (jm.clone() * jb.clone()).sum_dim(1);
    let d = jb.clone().powi_scalar(2).sum_dim(1);
    let lambda = (a.clone() + d.clone()).mul_scalar(1e-3).add_scalar(1e-12);
    let (a, d) = (a + lambda.clone(), d + lambda);
    let gm = (jm * r.clone()).sum_dim(1);
    let gb = (jb * r).sum_dim(1);
    let det = a.clone() * d.clone() - b.clone().powi_scalar(2);
    let dm = (d * gm.clone() - b.clone() * gb.clone()) / det.clone();
    let db = (a * gb - b * gm) / det;
    Ok(((dm.powi_scalar(2) + db.powi_scalar(2)) * mask)
        .sum()
        .div_scalar(n as f64))
}

/// Streaming Pearson correlation and mean absolute error.
#[derive(Debug, Clone, Default)]
pub struct Agreement {
    n: f64,
    sx: f64,
    sy: f64,
    sxx: f64,
    syy: f64,
    sxy: f64,
    sae: f64,
}

impl Agreement {
    pub fn add(&mut self, pred: f64, truth: f64) {
        self.n += 1.0;
        self.sx += pred;
        self.sy += truth;
        self.sxx += pred * pred;
        self.syy += truth * truth;
        self.sxy += pred * truth;
        self.sae += (pred - truth).abs();
    }

    pub fn mae(&self) -> f64 {
        self.sae / self.n
    }

    pub fn pearson(&self) -> f64 {
        let cov = self.sxy - self.sx * self.sy / self.n;
        let vx = self.sxx - self.sx * self.sx / self.n;
        let vy = self.syy - self.sy * self.sy / self.n;
        cov / (vx * vy).sqrt()
    }

    pub fn count(&self) -> usize {
        self.n as usize
    }
}

/// Validation metrics (with ground truth where the data has it).
#[derive(Debug, Clone, Default, Serialize)]
pub struct Metrics {
    pub loss: f64,
    pub appearance: f64,
    /// Reconstruction PSNR in linear RGB over masked pixels (peak 1).
    pub psnr_db: f64,
    pub fmel_mae: Option<f64>,
    pub fmel_r: Option<f64>,
    pub fblood_mae: Option<f64>,
    pub fblood_r: Option<f64>,
    /// Pearson r after removing each image's own mean (the spatial pattern alone).
    pub fmel_r_within: Option<f64>,
    pub fblood_r_within: Option<f64>,
    /// |CCT error| (K) over images whose dominant true illuminant is daylight.
    pub cct_mae_k: Option<f64>,
    /// Mean |b error| over images rendered with the PCA camera.
    pub camera_b_mae: Option<f64>,
    /// Per Fitzpatrick group: (group, fmel MAE, fmel r, fblood MAE, fblood r, pixels).
    pub groups: Vec<(String, f64, f64, f64, f64, usize)>,
    /// Over the images rendered with the PCA camera (a scene predicting light and camera):
    /// the reconstruction PSNR, and the PSNR of decoding their *true* maps, light and camera
    /// (what the decoder makes of the truth; the render used a finer spectral grid).
    pub pca_psnr_db: Option<f64>,
    pub truth_psnr_db: Option<f64>,
}

/// The true maps, light and camera of `chunk` as decoder input, and which images have them
/// (rendered with the PCA camera); `None` unless the scene predicts both light and camera.
fn truth_input(
    decoder: &Decoder,
    data: &Dataset,
    chunk: &[usize],
    device: &Device,
) -> Option<(DecoderInput, Vec<bool>)> {
    use crate::physics::light::{CCT_MIN_K, CCT_SPAN_K, N_ILLUMINANTS, N_LIGHT_PARAMS};
    use crate::physics::skin::U_MIN;
    use burn::tensor::TensorData;
    let scene = &decoder.scene;
    if scene.light.mode != crate::scene::Mode::Predicted
        || scene.camera.mode != crate::scene::Mode::Predicted
    {
        return None;
    }
    let (um, ub) = data.truth_batch(chunk, device)?;
    let n = chunk.len();
    use crate::decoder::logit;
    let (mut light, mut camera, mut has) = (
        vec![0f32; n * N_LIGHT_PARAMS],
        vec![0f32; n * 2],
        vec![false; n],
    );
    for (j, &i) in chunk.iter().enumerate() {
        let t = &data.items[i].truth.as_ref()?.meta;
        for (k, w) in t.light_weights.iter().enumerate().take(N_ILLUMINANTS) {
            light[j * N_LIGHT_PARAMS + k] = w.max(1e-30).ln() as f32;
        }
        light[j * N_LIGHT_PARAMS + N_ILLUMINANTS] = logit((t.cct_k - CCT_MIN_K) / CCT_SPAN_K);
        if let Some(b) = t.camera_b {
            has[j] = true;
            for k in 0..2 {
                camera[j * 2 + k] = logit((b[k] + 3.0) / 6.0);
            }
        }
    }
    Some((
        DecoderInput {
            u_mel: um.clamp_min(U_MIN),
            u_blood: ub.clamp_min(U_MIN),
            light_logits: Some(Tensor::from_data(
                TensorData::new(light, [n, N_LIGHT_PARAMS]),
                device,
            )),
            camera_logits: Some(Tensor::from_data(TensorData::new(camera, [n, 2]), device)),
            shading: None,
            specular: None,
        },
        has,
    ))
}

/// Evaluate `model` on `indices` of `data` (inference mode, plain device).
pub fn evaluate(
    model: &UNet,
    decoder: &Decoder,
    cfg: &OptimConfig,
    data: &Dataset,
    indices: &[usize],
    device: &Device,
    refine_steps: crate::refine::Steps,
) -> Result<Metrics> {
    let model = model.valid();
    let mut m = Metrics::default();
    let (mut fmel, mut fblood) = (Agreement::default(), Agreement::default());
    let (mut fmel_w, mut fblood_w) = (Agreement::default(), Agreement::default());
    let mut groups: Vec<(String, Agreement, Agreement)> = ["I-II", "III-IV", "V-VI"]
        .iter()
        .map(|g| (g.to_string(), Agreement::default(), Agreement::default()))
        .collect();
    let (mut sq, mut count) = (0.0f64, 0.0f64);
    let (mut cct_err, mut cct_n, mut b_err, mut b_n) = (0.0, 0.0, 0.0, 0.0);
    let (mut loss_sum, mut app_sum) = (0.0, 0.0);
    let (mut pca_sq, mut truth_sq, mut pca_count) = (0.0f64, 0.0f64, 0.0f64);
    let n_px = data.size * data.size;
    for chunk in indices.chunks(cfg.batch_size.max(1)) {
        let (x, mask) = data.batch(chunk, device);
        let enc = model.forward(x.clone());
        let (input, dec) = crate::refine::refine_all(
            decoder,
            decoder.accept(enc.decoder_input()),
            x.clone(),
            mask.clone(),
            refine_steps,
        )?;
        let mut l = loss(cfg, &dec, x.clone(), mask.clone());
        let truth = (cfg.w_truth > 0.0)
            .then(|| data.truth_batch(chunk, device))
            .flatten();
        if let Some(t) = truth {
            let term = truth_term(&input, t, mask.clone());
            l.total = l.total + term.mul_scalar(cfg.w_truth);
        }
        loss_sum += to_vec(l.total)[0] as f64 * chunk.len() as f64;
        app_sum += to_vec(l.appearance)[0] as f64 * chunk.len() as f64;
        let pred = to_vec(dec.linear_srgb);
        let xs = to_vec(x.clone());
        if let Some((truth, has)) = truth_input(decoder, data, chunk, device) {
            let t_rgb = to_vec(decoder.forward(truth)?.linear_srgb);
            for (j, &i) in chunk.iter().enumerate() {
                if !has[j] {
                    continue;
                }
                for k in (0..n_px).filter(|&k| data.items[i].mask[k] > 0.5) {
                    for c in 0..3 {
                        let q = (j * 3 + c) * n_px + k;
                        pca_sq += ((pred[q] - xs[q]) as f64).powi(2);
                        truth_sq += ((t_rgb[q] - xs[q]) as f64).powi(2);
                        pca_count += 1.0;
                    }
                }
            }
        }
        let pm = to_vec(dec.fmel);
        let pb = to_vec(dec.fblood);
        let cct = dec.cct.map(to_vec);
        let b = dec.b.map(to_vec);
        for (j, &i) in chunk.iter().enumerate() {
            let item = &data.items[i];
            for k in 0..n_px {
                if item.mask[k] > 0.5 {
                    for c in 0..3 {
                        let e = pred[(j * 3 + c) * n_px + k] - xs[(j * 3 + c) * n_px + k];
                        sq += (e * e) as f64;
                        count += 1.0;
                    }
                }
            }
            if let Some(t) = &item.truth {
                let g = groups
                    .iter_mut()
                    .find(|g| g.0 == fitzpatrick_group(t.meta.skin_type))
                    .expect("three groups");
                for k in 0..n_px {
                    if item.mask[k] > 0.5 {
                        let (a, b) = (pm[j * n_px + k] as f64, t.fmel[k] as f64);
                        fmel.add(a, b);
                        g.1.add(a, b);
                        let (a, b) = (pb[j * n_px + k] as f64, t.fblood[k] as f64);
                        fblood.add(a, b);
                        g.2.add(a, b);
                    }
                }
                // Per-image means, for the within-image agreement.
                let inside: Vec<usize> = (0..n_px).filter(|&k| item.mask[k] > 0.5).collect();
                if !inside.is_empty() {
                    let mean = |v: &dyn Fn(usize) -> f64| {
                        inside.iter().map(|&k| v(k)).sum::<f64>() / inside.len() as f64
                    };
                    let (mp, mt) = (
                        mean(&|k| pm[j * n_px + k] as f64),
                        mean(&|k| t.fmel[k] as f64),
                    );
                    let (bp, bt) = (
                        mean(&|k| pb[j * n_px + k] as f64),
                        mean(&|k| t.fblood[k] as f64),
                    );
                    for &k in &inside {
                        fmel_w.add(pm[j * n_px + k] as f64 - mp, t.fmel[k] as f64 - mt);
                        fblood_w.add(pb[j * n_px + k] as f64 - bp, t.fblood[k] as f64 - bt);
                    }
                }
                let dominant = t
                    .meta
                    .light_weights
                    .iter()
                    .enumerate()
                    .max_by(|a, b| a.1.total_cmp(b.1))
                    .map(|(i, _)| i);
                if let (Some(c), Some(1)) = (&cct, dominant) {
                    cct_err += (c[j] as f64 - t.meta.cct_k).abs();
                    cct_n += 1.0;
                }
                if let (Some(bp), Some(bt)) = (&b, t.meta.camera_b) {
                    b_err += ((bp[j * 2] as f64 - bt[0]).abs()
                        + (bp[j * 2 + 1] as f64 - bt[1]).abs())
                        / 2.0;
                    b_n += 1.0;
                }
            }
        }
    }
    let n = indices.len().max(1) as f64;
    m.loss = loss_sum / n;
    m.appearance = app_sum / n;
    m.psnr_db = 10.0 * (1.0 / (sq / count.max(1.0))).log10();
    if fmel.count() > 1 {
        m.fmel_mae = Some(fmel.mae());
        m.fmel_r = Some(fmel.pearson());
        m.fblood_mae = Some(fblood.mae());
        m.fblood_r = Some(fblood.pearson());
        m.fmel_r_within = Some(fmel_w.pearson());
        m.fblood_r_within = Some(fblood_w.pearson());
        m.groups = groups
            .into_iter()
            .filter(|g| g.1.count() > 1)
            .map(|(name, a, b)| (name, a.mae(), a.pearson(), b.mae(), b.pearson(), a.count()))
            .collect();
    }
    m.cct_mae_k = (cct_n > 0.0).then(|| cct_err / cct_n);
    m.camera_b_mae = (b_n > 0.0).then(|| b_err / b_n);
    let psnr = |sq: f64| 10.0 * (pca_count / sq.max(1e-30)).log10();
    m.pca_psnr_db = (pca_count > 0.0).then(|| psnr(pca_sq));
    m.truth_psnr_db = (pca_count > 0.0).then(|| psnr(truth_sq));
    Ok(m)
}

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

pub const METRICS_HEADER: &str = "epoch,train_loss,val_loss,val_psnr_db,fmel_mae,fmel_r,fblood_mae,fblood_r,cct_mae_k,camera_b_mae,seconds";

fn opt(v: Option<f64>) -> String {
    v.map_or(String::new(), |x| format!("{x:.6}"))
}

/// Options of `biofacenet train`.
pub struct TrainOptions {
    pub config: TrainConfig,
    pub data: Option<PathBuf>,
    pub out: PathBuf,
    pub resume: bool,
    pub force: bool,
    pub backend: Backend,
    pub progress: bool,
    /// Stop after this many epochs of this invocation (to test resume); None = run to the end.
    pub stop_after: Option<usize>,
}

/// The dataset a run trains on: `--data`, or the config's simulated default.
pub fn training_data(cfg: &TrainConfig, data: Option<&Path>, progress: bool) -> Result<Dataset> {
    match data {
        Some(dir) => Dataset::load(dir, cfg.data.size, cfg.data.transfer),
        None => {
            let sim = Simulator::new(cfg.data.size, &cfg.scene)?;
            let bar = crate::progress::bar(cfg.data.simulate_count as u64, "simulate", progress);
            let mut samples = Vec::with_capacity(cfg.data.simulate_count);
            sim.for_each_sample(cfg.seed, cfg.data.simulate_count, |s| {
                samples.push(s);
                bar.inc(1);
                Ok(())
            })?;
            bar.finish_and_clear();
            Ok(Dataset::from_samples(
                samples,
                cfg.data.size,
                cfg.data.transfer,
            ))
        }
    }
}

fn record_bytes(model: &UNet) -> Result<Vec<u8>> {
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

/// Train (or resume) a run. Returns the final validation metrics.
pub fn train(opts: &TrainOptions) -> Result<Metrics> {
    let paths = RunPaths {
        root: opts.out.clone(),
    };
    let cfg = if opts.resume && paths.config().is_file() {
        let saved = TrainConfig::load(&paths.config())?;
        if saved != opts.config {
            // The run's own config wins on resume; a different one on the command line is an error.
            return Err(Error::invalid(
                "config",
                format!(
                    "the config the run was started with ({}); omit --config to resume",
                    paths.config().display()
                ),
            ));
        }
        saved
    } else {
        if !opts.resume {
            crate::io::check_output_dir(&opts.out, opts.force)?;
            if opts.out.exists() && opts.force {
                std::fs::remove_dir_all(&opts.out).map_err(|e| Error::io(&opts.out, e))?;
            }
        }
        // (--resume of a run killed before it wrote its config starts it afresh.)
        opts.config.clone()
    };
    cfg.validate()?;
    let data = training_data(&cfg, opts.data.as_deref(), opts.progress)?;
    if !paths.state().is_file() {
        // The config is the run's first file (after its data loaded: bad data leaves nothing),
        // so a run killed at any later point can be resumed.
        crate::io::create_output_dir(&opts.out, &opts.out)?;
        write_atomic(&paths.config(), cfg.to_toml()?.as_bytes())?;
    }
    let (train_idx, val_idx) = data.split(cfg.data.val_fraction, cfg.seed);
    if train_idx.is_empty() {
        return Err(Error::invalid(
            "data",
            "at least one training image after the validation split",
        ));
    }
    let device = opts.backend.autodiff_device()?;
    let plain = opts.backend.device()?;
    device.seed(cfg.seed);
    let decoder = Decoder::new(&cfg.scene, &device)?;
    let val_decoder = Decoder::new(&cfg.scene, &plain)?;

    for dir in ["checkpoint", "best"] {
        crate::io::create_output_dir(&paths.root.join(dir), &opts.out)?;
    }
    let mut model = cfg.model.init(&cfg.scene, &device);
    let mut optim = AdamConfig::new()
        .with_epsilon(cfg.train.adam_epsilon as f32)
        .init();
    let mut state = CheckpointState {
        epoch: 0,
        model_file: String::new(),
        optim_file: String::new(),
        best_val_loss: f64::INFINITY,
        best_epoch: 0,
        metrics_rows: Vec::new(),
    };
    if opts.resume && paths.state().is_file() {
        let text =
            std::fs::read_to_string(paths.state()).map_err(|e| Error::io(paths.state(), e))?;
        state = serde_json::from_str(&text)
            .map_err(|e| Error::input(paths.state(), format!("a checkpoint state ({e})")))?;
        let ckpt = paths.root.join("checkpoint");
        model = load_model(&cfg, &ckpt.join(&state.model_file), &device)?;
        let optim_path = ckpt.join(&state.optim_file);
        let bytes = std::fs::read(&optim_path).map_err(|e| Error::io(&optim_path, e))?;
        let record =
            burn::optim::OptimizerRecord::from_bytes(burn::tensor::Bytes::from_bytes_vec(bytes))
                .map_err(|e| Error::input(&optim_path, format!("an optimizer record ({e})")))?;
        optim = optim.load_record(record);
    } else {
        write_json(
            &paths.root.join("run.json"),
            &serde_json::json!({ "versions": crate::io::versions(), "seed": cfg.seed, "backend": opts.backend,
                                 "data": opts.data.as_ref().map(|p| p.display().to_string()).unwrap_or_else(|| "simulated (config data.simulate_count, seed)".into()),
                                 "train_images": train_idx.len(), "val_images": val_idx.len() }),
        )?;
    }

    let mut last = Metrics::default();
    let steps_per_epoch = train_idx.len().div_ceil(cfg.train.batch_size);
    let mut epochs_run = 0;
    for epoch in state.epoch + 1..=cfg.train.epochs {
        if opts.stop_after.is_some_and(|k| epochs_run >= k) {
            break;
        }
        let started = std::time::Instant::now();
        let mut order = train_idx.clone();
        order.shuffle(&mut ChaCha8Rng::seed_from_u64(
            cfg.seed.wrapping_add(epoch as u64),
        ));
        let bar = crate::progress::bar(
            steps_per_epoch as u64,
            &format!("epoch {epoch}/{}", cfg.train.epochs),
            opts.progress,
        );
        let mut train_loss = 0.0;
        for (step, batch) in order.chunks(cfg.train.batch_size).enumerate() {
            let (x, mask) = data.batch(batch, &device);
            let enc = model.forward(x.clone());
            let dec = decoder.forward(enc.decoder_input())?;
            let mut l = loss(&cfg.train, &dec, x.clone(), mask.clone());
            if cfg.train.w_gauss_newton > 0.0 {
                let gn = gauss_newton_term(&decoder, &enc, &dec, x, mask.clone())?;
                l.total = l.total + gn.mul_scalar(cfg.train.w_gauss_newton);
            }
            if cfg.train.w_truth > 0.0 {
                if let Some(t) = data.truth_batch(batch, &device) {
                    let term = truth_term(&enc.decoder_input(), t, mask.clone());
                    l.total = l.total + term.mul_scalar(cfg.train.w_truth);
                }
                let params = (cfg.train.w_truth_params > 0.0)
                    .then(|| data.truth_params(batch, &device))
                    .flatten()
                    .and_then(|t| param_truth_term(&enc, &dec, &t));
                if let Some(term) = params {
                    l.total =
                        l.total + term.mul_scalar(cfg.train.w_truth * cfg.train.w_truth_params);
                }
            }
            let value = to_vec(l.total.clone())[0] as f64;
            if !value.is_finite() {
                return Err(Error::Diverged(format!(
                    "training diverged: loss is {value} at epoch {epoch}, step {}; the last good checkpoint (epoch {}) is kept in {}",
                    step + 1,
                    state.epoch,
                    paths.root.join("checkpoint").display()
                )));
            }
            train_loss += value * batch.len() as f64;
            let grads = GradientsParams::from_grads(l.total.backward(), &model);
            let global = (epoch - 1) * steps_per_epoch + step;
            model = optim.step(
                cfg.train.lr_at(global, cfg.train.epochs * steps_per_epoch),
                model,
                grads,
            );
            bar.set_message(format!("loss {value:.5}"));
            bar.inc(1);
        }
        bar.finish_and_clear();
        train_loss /= train_idx.len() as f64;
        let m = evaluate(
            &model,
            &val_decoder,
            &cfg.train,
            &data,
            if val_idx.is_empty() {
                &train_idx
            } else {
                &val_idx
            },
            &plain,
            crate::refine::Steps::default(),
        )?;
        let row = format!(
            "{epoch},{train_loss:.6},{:.6},{:.3},{},{},{},{},{},{},{:.1}",
            m.loss,
            m.psnr_db,
            opt(m.fmel_mae),
            opt(m.fmel_r),
            opt(m.fblood_mae),
            opt(m.fblood_r),
            opt(m.cct_mae_k),
            opt(m.camera_b_mae),
            started.elapsed().as_secs_f64()
        );
        if opts.progress {
            eprintln!("{row}");
        }
        // Checkpoint: new files first, then the state that names them, then remove the old ones.
        let ckpt = paths.root.join("checkpoint");
        let (model_file, optim_file) = (
            format!("model-e{epoch:04}.bpk"),
            format!("optim-e{epoch:04}.bpk"),
        );
        let model_bytes = record_bytes(&model)?;
        write_atomic(&ckpt.join(&model_file), &model_bytes)?;
        let optim_bytes = optim
            .to_record()
            .into_bytes()
            .map_err(|e| Error::Internal(format!("serialising the optimizer: {e}")))?;
        write_atomic(&ckpt.join(&optim_file), &optim_bytes)?;
        if m.loss.is_finite() && m.loss < state.best_val_loss {
            write_atomic(&paths.best_model(), &model_bytes)?;
            state.best_val_loss = m.loss;
            state.best_epoch = epoch;
            write_json(
                &paths.root.join("best").join("metrics.json"),
                &serde_json::json!({ "epoch": epoch, "metrics": m }),
            )?;
        }
        let (old_model, old_optim) = (state.model_file.clone(), state.optim_file.clone());
        state.epoch = epoch;
        state.model_file = model_file;
        state.optim_file = optim_file;
        state.metrics_rows.push(row);
        let csv = std::iter::once(METRICS_HEADER.to_string())
            .chain(state.metrics_rows.iter().cloned())
            .collect::<Vec<_>>()
            .join("\n")
            + "\n";
        write_atomic(&paths.metrics(), csv.as_bytes())?;
        write_json(&paths.state(), &state)?;
        for old in [old_model, old_optim] {
            if !old.is_empty() {
                let _ = std::fs::remove_file(ckpt.join(old));
            }
        }
        last = m;
        epochs_run += 1;
    }
    if state.epoch == cfg.train.epochs && paths.best_model().is_file() {
        let best = load_model(&cfg, &paths.best_model(), &plain)?;
        crate::export::export(&best, &cfg, &paths.root.join("model.safetensors"))?;
    }
    Ok(last)
}
