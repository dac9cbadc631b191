//! Scoring a model: the validation pass that `train` runs every epoch and `biofacenet
//! evaluate` runs on a whole simulated set (reconstruction PSNR, and against the ground truth
//! where the data has it: map MAE and Pearson r across and within images, per Fitzpatrick
//! group, CCT and camera-b errors).

use std::path::Path;

use burn::module::Module;
use burn::tensor::{Device, Tensor};
use serde::Serialize;

use crate::backend::Backend;
use crate::decoder::{Decoder, DecoderInput, to_vec};
use crate::error::{Error, Result};
use crate::learn::checkpoint::{RunPaths, load_model};
use crate::learn::config::{OptimConfig, TrainConfig};
use crate::learn::data::{Dataset, Item, ItemTruth};
use crate::learn::loss::{loss, truth_term};
use crate::learn::model::UNet;
use crate::learn::refine::{Steps, refine_all};
use crate::simulate::{Simulator, fitzpatrick_group, manifest_seed_scene};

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
    /// Per subset of the images (all; each Fitzpatrick group; PCA / database cameras), what
    /// can be told apart: agreement across and within images, and the per-image
    /// affine-invariant blood error.
    pub breakdown: Vec<SubsetMetrics>,
}

/// The maps against the truth over one subset of the images.
#[derive(Debug, Clone, Default, Serialize)]
pub struct SubsetMetrics {
    pub subset: String,
    pub images: usize,
    pub pixels: usize,
    pub fmel_r: f64,
    pub fmel_mae: f64,
    pub fblood_r: f64,
    pub fblood_mae: f64,
    /// Pearson r after removing each image's own means.
    pub fmel_r_within: f64,
    pub fblood_r_within: f64,
    /// Mean over images of the RMSE of the true fblood against the best a·predicted + c fitted
    /// per image: the error left once each image's blood level and gain are forgiven.
    pub fblood_affine_rmse: f64,
    /// The share of skin pixels where blood's effect on the colour exceeds one 8-bit code:
    /// lowering the pixel's blood by 20 % (`BLOOD_VISIBLE_FACTOR`) under the image's true light
    /// and camera changes its sRGB colour by more than one 8-bit code in some channel
    /// (`evaluate` on a set `simulate` wrote; re-rendered from its manifest).
    pub blood_visible_share: Option<f64>,
}

/// Running sums of one subset.
#[derive(Debug, Clone, Default)]
struct Subset {
    images: usize,
    fmel: Agreement,
    fblood: Agreement,
    fmel_w: Agreement,
    fblood_w: Agreement,
    affine_rmse_sum: f64,
    /// Blood-visible and skin pixels over the images whose visibility is known.
    visible: usize,
    visible_of: usize,
}

impl Subset {
    fn finish(&self, name: &str) -> SubsetMetrics {
        SubsetMetrics {
            subset: name.to_string(),
            images: self.images,
            pixels: self.fmel.count(),
            fmel_r: self.fmel.pearson(),
            fmel_mae: self.fmel.mae(),
            fblood_r: self.fblood.pearson(),
            fblood_mae: self.fblood.mae(),
            fmel_r_within: self.fmel_w.pearson(),
            fblood_r_within: self.fblood_w.pearson(),
            fblood_affine_rmse: self.affine_rmse_sum / self.images.max(1) as f64,
            blood_visible_share: (self.visible_of > 0)
                .then(|| self.visible as f64 / self.visible_of as f64),
        }
    }
}

/// The subsets an image belongs to: all, its Fitzpatrick group, its camera kind.
const SUBSETS: [&str; 6] = [
    "all",
    "I-II",
    "III-IV",
    "V-VI",
    "PCA camera",
    "database camera",
];

/// The RMSE of `t` against the least-squares a·p + c (p, t: one image's masked values).
fn affine_rmse(p: &[f64], t: &[f64]) -> f64 {
    let n = p.len().max(1) as f64;
    let (mp, mt) = (p.iter().sum::<f64>() / n, t.iter().sum::<f64>() / n);
    let (mut spp, mut spt, mut stt) = (0.0, 0.0, 0.0);
    for (a, b) in p.iter().zip(t) {
        let (da, db) = (a - mp, b - mt);
        spp += da * da;
        spt += da * db;
        stt += db * db;
    }
    let explained = if spp > 0.0 { spt * spt / spp } else { 0.0 };
    ((stt - explained).max(0.0) / n).sqrt()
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

/// The running sums of one evaluation, in the order the images come.
struct Scores {
    loss_sum: f64,
    app_sum: f64,
    /// Reconstruction squared error and count, all images.
    sq: f64,
    count: f64,
    /// PCA-camera images: the fit's and the decoded truth's squared error, and their count.
    pca_sq: f64,
    truth_sq: f64,
    pca_count: f64,
    cct_err: f64,
    cct_n: f64,
    b_err: f64,
    b_n: f64,
    fmel: Agreement,
    fblood: Agreement,
    fmel_w: Agreement,
    fblood_w: Agreement,
    /// Per Fitzpatrick group: (group, fmel, fblood).
    groups: Vec<(String, Agreement, Agreement)>,
    /// `SUBSETS`, in order.
    subsets: Vec<Subset>,
}

/// One batch's decoded values, flattened: the reconstruction, the input, the maps, CCT and b.
struct BatchValues {
    pred: Vec<f32>,
    xs: Vec<f32>,
    pm: Vec<f32>,
    pb: Vec<f32>,
    cct: Option<Vec<f32>>,
    b: Option<Vec<f32>>,
}

impl Scores {
    fn new() -> Self {
        Self {
            loss_sum: 0.0,
            app_sum: 0.0,
            sq: 0.0,
            count: 0.0,
            pca_sq: 0.0,
            truth_sq: 0.0,
            pca_count: 0.0,
            cct_err: 0.0,
            cct_n: 0.0,
            b_err: 0.0,
            b_n: 0.0,
            fmel: Agreement::default(),
            fblood: Agreement::default(),
            fmel_w: Agreement::default(),
            fblood_w: Agreement::default(),
            groups: ["I-II", "III-IV", "V-VI"]
                .iter()
                .map(|g| (g.to_string(), Agreement::default(), Agreement::default()))
                .collect(),
            subsets: vec![Subset::default(); SUBSETS.len()],
        }
    }

    /// The fit's and the decoded truth's error on the PCA-camera images (`has`) of a batch.
    fn add_truth_decode(&mut self, v: &BatchValues, t_rgb: &[f32], items: &[&Item], has: &[bool]) {
        let n_px = items.first().map_or(0, |i| i.mask.len());
        for (j, item) in items.iter().enumerate() {
            if !has[j] {
                continue;
            }
            for k in (0..n_px).filter(|&k| item.mask[k] > 0.5) {
                for c in 0..3 {
                    let q = (j * 3 + c) * n_px + k;
                    self.pca_sq += ((v.pred[q] - v.xs[q]) as f64).powi(2);
                    self.truth_sq += ((t_rgb[q] - v.xs[q]) as f64).powi(2);
                    self.pca_count += 1.0;
                }
            }
        }
    }

    /// Image `j` of the batch: its reconstruction error, and its truth where it has one.
    fn add_image(&mut self, v: &BatchValues, j: usize, item: &Item) {
        let n_px = item.mask.len();
        for k in 0..n_px {
            if item.mask[k] > 0.5 {
                for c in 0..3 {
                    let e = v.pred[(j * 3 + c) * n_px + k] - v.xs[(j * 3 + c) * n_px + k];
                    self.sq += (e * e) as f64;
                    self.count += 1.0;
                }
            }
        }
        if let Some(t) = &item.truth {
            self.add_maps(v, j, item, t);
            self.add_params(v, j, t);
        }
    }

    /// The maps against the truth: overall, per group, and within the image (means removed).
    fn add_maps(&mut self, v: &BatchValues, j: usize, item: &Item, t: &ItemTruth) {
        let n_px = item.mask.len();
        let (pm, pb) = (
            &v.pm[j * n_px..(j + 1) * n_px],
            &v.pb[j * n_px..(j + 1) * n_px],
        );
        let g = self
            .groups
            .iter_mut()
            .find(|g| g.0 == fitzpatrick_group(t.meta.skin_type))
            .expect("three groups");
        let inside: Vec<usize> = (0..n_px).filter(|&k| item.mask[k] > 0.5).collect();
        for &k in &inside {
            let (a, b) = (pm[k] as f64, t.fmel[k] as f64);
            self.fmel.add(a, b);
            g.1.add(a, b);
            let (a, b) = (pb[k] as f64, t.fblood[k] as f64);
            self.fblood.add(a, b);
            g.2.add(a, b);
        }
        if inside.is_empty() {
            return;
        }
        let mean = |v: &dyn Fn(usize) -> f64| {
            inside.iter().map(|&k| v(k)).sum::<f64>() / inside.len() as f64
        };
        let (mp, mt) = (mean(&|k| pm[k] as f64), mean(&|k| t.fmel[k] as f64));
        let (bp, bt) = (mean(&|k| pb[k] as f64), mean(&|k| t.fblood[k] as f64));
        for &k in &inside {
            self.fmel_w.add(pm[k] as f64 - mp, t.fmel[k] as f64 - mt);
            self.fblood_w
                .add(pb[k] as f64 - bp, t.fblood[k] as f64 - bt);
        }
        self.add_subsets(t, &inside, (pm, pb), (mp, mt, bp, bt));
    }

    /// The image's pixels into every subset it belongs to (`SUBSETS`).
    fn add_subsets(
        &mut self,
        t: &ItemTruth,
        inside: &[usize],
        (pm, pb): (&[f32], &[f32]),
        (mp, mt, bp, bt): (f64, f64, f64, f64),
    ) {
        let group = fitzpatrick_group(t.meta.skin_type);
        let camera = if t.meta.camera_b.is_some() {
            "PCA camera"
        } else {
            "database camera"
        };
        let (pbv, tbv): (Vec<f64>, Vec<f64>) = inside
            .iter()
            .map(|&k| (pb[k] as f64, t.fblood[k] as f64))
            .unzip();
        let affine = affine_rmse(&pbv, &tbv);
        for (s, name) in self.subsets.iter_mut().zip(SUBSETS) {
            if name != "all" && name != group && name != camera {
                continue;
            }
            s.images += 1;
            s.affine_rmse_sum += affine;
            if let Some((v, of)) = t.blood_visible {
                s.visible += v;
                s.visible_of += of;
            }
            for &k in inside {
                s.fmel.add(pm[k] as f64, t.fmel[k] as f64);
                s.fblood.add(pb[k] as f64, t.fblood[k] as f64);
                s.fmel_w.add(pm[k] as f64 - mp, t.fmel[k] as f64 - mt);
                s.fblood_w.add(pb[k] as f64 - bp, t.fblood[k] as f64 - bt);
            }
        }
    }

    /// CCT error where the dominant true illuminant is daylight; b error for a PCA camera.
    fn add_params(&mut self, v: &BatchValues, j: usize, t: &ItemTruth) {
        let dominant = t
            .meta
            .light_weights
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map(|(i, _)| i);
        if let (Some(c), Some(1)) = (&v.cct, dominant) {
            self.cct_err += (c[j] as f64 - t.meta.cct_k).abs();
            self.cct_n += 1.0;
        }
        if let (Some(bp), Some(bt)) = (&v.b, t.meta.camera_b) {
            self.b_err +=
                ((bp[j * 2] as f64 - bt[0]).abs() + (bp[j * 2 + 1] as f64 - bt[1]).abs()) / 2.0;
            self.b_n += 1.0;
        }
    }

    fn finish(self, images: usize) -> Metrics {
        let mut m = Metrics::default();
        let n = images.max(1) as f64;
        m.loss = self.loss_sum / n;
        m.appearance = self.app_sum / n;
        m.psnr_db = 10.0 * (1.0 / (self.sq / self.count.max(1.0))).log10();
        if self.fmel.count() > 1 {
            m.fmel_mae = Some(self.fmel.mae());
            m.fmel_r = Some(self.fmel.pearson());
            m.fblood_mae = Some(self.fblood.mae());
            m.fblood_r = Some(self.fblood.pearson());
            m.fmel_r_within = Some(self.fmel_w.pearson());
            m.fblood_r_within = Some(self.fblood_w.pearson());
            m.groups = self
                .groups
                .into_iter()
                .filter(|g| g.1.count() > 1)
                .map(|(name, a, b)| (name, a.mae(), a.pearson(), b.mae(), b.pearson(), a.count()))
                .collect();
            m.breakdown = self
                .subsets
                .iter()
                .zip(SUBSETS)
                .filter(|(s, _)| s.fmel.count() > 1)
                .map(|(s, name)| s.finish(name))
                .collect();
        }
        m.cct_mae_k = (self.cct_n > 0.0).then(|| self.cct_err / self.cct_n);
        m.camera_b_mae = (self.b_n > 0.0).then(|| self.b_err / self.b_n);
        let pca_count = self.pca_count;
        let psnr = |sq: f64| 10.0 * (pca_count / sq.max(1e-30)).log10();
        m.pca_psnr_db = (pca_count > 0.0).then(|| psnr(self.pca_sq));
        m.truth_psnr_db = (pca_count > 0.0).then(|| psnr(self.truth_sq));
        m
    }
}

/// One batch's decoded values, losses and truth decode, before they are scored.
struct ChunkOut {
    loss: f64,
    appearance: f64,
    values: BatchValues,
    truth: Option<(Vec<f32>, Vec<bool>)>,
}

/// Encode, refine and decode one batch.
fn evaluate_chunk(
    model: &UNet,
    decoder: &Decoder,
    cfg: &OptimConfig,
    data: &Dataset,
    chunk: &[usize],
    device: &Device,
    refine_steps: Steps,
) -> Result<ChunkOut> {
    let (x, mask) = data.batch(chunk, device);
    let enc = model.forward(x.clone());
    let (input, dec) = refine_all(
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
    let values = BatchValues {
        pred: to_vec(dec.linear_srgb),
        xs: to_vec(x),
        pm: to_vec(dec.fmel),
        pb: to_vec(dec.fblood),
        cct: dec.cct.map(to_vec),
        b: dec.b.map(to_vec),
    };
    let truth = match truth_input(decoder, data, chunk, device) {
        Some((t, has)) => Some((to_vec(decoder.forward(t)?.linear_srgb), has)),
        None => None,
    };
    Ok(ChunkOut {
        loss: to_vec(l.total)[0] as f64 * chunk.len() as f64,
        appearance: to_vec(l.appearance)[0] as f64 * chunk.len() as f64,
        values,
        truth,
    })
}

/// Evaluate `model` on `indices` of `data` (inference mode, plain device). Batches are
/// encoded, refined and decoded on every core (rayon), then scored in order: the metrics do
/// not depend on the threads.
pub fn evaluate(
    model: &UNet,
    decoder: &Decoder,
    cfg: &OptimConfig,
    data: &Dataset,
    indices: &[usize],
    device: &Device,
    refine_steps: Steps,
) -> Result<Metrics> {
    use rayon::prelude::*;
    let model = model.valid();
    let chunks: Vec<&[usize]> = indices.chunks(cfg.batch_size.max(1)).collect();
    let outs = chunks
        .par_iter()
        .map(|chunk| evaluate_chunk(&model, decoder, cfg, data, chunk, device, refine_steps))
        .collect::<Result<Vec<ChunkOut>>>()?;
    let mut s = Scores::new();
    for (chunk, out) in chunks.iter().zip(outs) {
        s.loss_sum += out.loss;
        s.app_sum += out.appearance;
        let items: Vec<&Item> = chunk.iter().map(|&i| &data.items[i]).collect();
        if let Some((t_rgb, has)) = &out.truth {
            s.add_truth_decode(&out.values, t_rgb, &items, has);
        }
        for (j, item) in items.iter().enumerate() {
            s.add_image(&out.values, j, item);
        }
    }
    Ok(s.finish(indices.len()))
}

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

/// The change in each pixel's blood whose visibility `blood_visible_share` reports: 20 % less.
/// (On the held-out set a 10 % change stays under one 8-bit code on types IV–VI; halving the
/// blood shows on nearly every pixel of every type.)
pub const BLOOD_VISIBLE_FACTOR: f64 = 0.8;

/// The same draw, up to the decimal round trip of the truth file's numbers.
fn same_truth(a: &crate::simulate::Truth, b: &crate::simulate::Truth) -> bool {
    let close = |x: f64, y: f64| (x - y).abs() <= 1e-9 * x.abs().max(y.abs()).max(1.0);
    a.id == b.id
        && a.skin_type == b.skin_type
        && a.camera_name == b.camera_name
        && close(a.fmel_base, b.fmel_base)
        && close(a.fblood_base, b.fblood_base)
        && close(a.cct_k, b.cct_k)
        && a.light_weights.len() == b.light_weights.len()
        && a.light_weights
            .iter()
            .zip(&b.light_weights)
            .all(|(x, y)| close(*x, *y))
        && match (a.camera_b, b.camera_b) {
            (Some(x), Some(y)) => close(x[0], y[0]) && close(x[1], y[1]),
            (None, None) => true,
            _ => false,
        }
}

/// An item's index and its (blood-visible, skin) pixel counts where known.
type Visibility = (usize, Option<(usize, usize)>);

/// Re-render each image of a simulated set (its manifest's seed and scene) to count the skin
/// pixels where a 20 % change of blood shows in 8 bits (`Simulator::blood_visible`), on every
/// core.
/// An image whose re-rendered truth differs from its stored one is left without a count.
fn fill_blood_visibility(dir: &Path, data: &mut Dataset) -> Result<()> {
    let Some((seed, scene, size, layout)) = manifest_seed_scene(dir)? else {
        return Ok(());
    };
    let sim = Simulator::new(size, &scene)?.with_layout(layout)?;
    let jobs: Vec<(usize, usize)> = data
        .items
        .iter()
        .enumerate()
        .filter(|(_, it)| it.truth.is_some())
        .filter_map(|(j, it)| Some((j, it.id.strip_prefix("sim_")?.parse().ok()?)))
        .collect();
    use rayon::prelude::*;
    let counts = jobs
        .par_iter()
        .map(|&(j, index)| {
            let sample = sim.sample(seed, index)?;
            let same = data.items[j]
                .truth
                .as_ref()
                .is_some_and(|t| same_truth(&t.meta, &sample.truth));
            let visible = if same {
                Some(sim.blood_visible(&sample, BLOOD_VISIBLE_FACTOR)?)
            } else {
                None
            };
            Ok((j, visible))
        })
        .collect::<Result<Vec<Visibility>>>()?;
    for (j, v) in counts {
        if let Some(t) = data.items[j].truth.as_mut() {
            t.blood_visible = v;
        }
    }
    Ok(())
}

/// Load a run (its config and best or last model) and score it on every image of `data`.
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
        paths.checkpoint_dir().join(paths.read_state()?.model_file)
    } else {
        paths.best_model()
    };
    let model = load_model(&cfg, &model_path, &device)?;
    let mut dataset = Dataset::load(data, cfg.data.size, cfg.data.transfer)?;
    if dataset.items.iter().all(|i| i.truth.is_none()) {
        return Err(Error::input(
            data,
            "a simulated dataset with truth/ (made by `biofacenet simulate`)",
        ));
    }
    fill_blood_visibility(data, &mut dataset)?;
    let scene = opts.scene.clone().unwrap_or_else(|| cfg.scene.clone());
    if scene.kind != cfg.scene.kind {
        return Err(Error::invalid(
            "scene",
            format!("a scene of the run's kind ({:?})", cfg.scene.kind),
        ));
    }
    let decoder = Decoder::new(&scene, &device)?;
    let all: Vec<usize> = (0..dataset.items.len()).collect();
    evaluate(
        &model,
        &decoder,
        &cfg.train,
        &dataset,
        &all,
        &device,
        Steps {
            scene: opts.refine_scene.unwrap_or(cfg.model.refine_scene_steps),
            maps: opts.refine.unwrap_or(cfg.model.refine_steps),
            search: cfg.model.search,
            fit: Default::default(),
        },
    )
}
