//! The training objective: 1 − r between prediction and label (`loss`), plus where the config
//! asks the spectral term (`spectral`) and 1 − r of the running sums, on chunks some of which
//! are replayed at other speeds (`augment`); and the validation pass that reports each term.

use burn::module::Module;
use burn::tensor::{Device, Tensor, TensorData};
use rand_chacha::ChaCha8Rng;

use crate::rppg::augment;
use crate::rppg::config::{RppgConfig, TrainSettings};
use crate::rppg::data::{Chunk, PrepConfig};
use crate::rppg::loss::{integrate_matrix, neg_pearson, neg_pearson_integrated};
use crate::rppg::net::RppgNet;
use crate::rppg::spectral::{Spectral, Target};

/// A batch of chunks as the network's input [B, 3, T, S, S] and labels [B, T].
pub fn batch(chunks: &[&Chunk], cfg: &PrepConfig, device: &Device) -> (Tensor<5>, Tensor<2>) {
    let (t, s) = (cfg.chunk, cfg.size);
    let mut x = Vec::with_capacity(chunks.len() * t * s * s * 3);
    let mut y = Vec::with_capacity(chunks.len() * t);
    for c in chunks {
        x.extend_from_slice(&c.input);
        y.extend_from_slice(&c.label);
    }
    let input = Tensor::<5>::from_data(TensorData::new(x, [chunks.len(), t, s, s, 3]), device)
        .permute([0, 4, 1, 2, 3]);
    let label = Tensor::<2>::from_data(TensorData::new(y, [chunks.len(), t]), device);
    (input, label)
}

/// A validation pass's losses: the objective (Pearson + the weighted spectral and integrated
/// terms), and its three terms.
#[derive(Debug, Clone, Copy)]
pub struct ValLoss {
    pub objective: f64,
    pub pearson: f64,
    pub spectral: f64,
    pub integrated: f64,
}

/// The mean losses of `model` over `chunks` (inference mode); NaN where there are none.
pub fn val_loss(
    model: &RppgNet,
    chunks: &[Chunk],
    targets: &[Option<Target>],
    cfg: &RppgConfig,
    device: &Device,
) -> ValLoss {
    if chunks.is_empty() {
        return ValLoss {
            objective: f64::NAN,
            pearson: f64::NAN,
            spectral: f64::NAN,
            integrated: f64::NAN,
        };
    }
    let m = model.valid();
    let sp = Spectral::new(cfg.data.chunk, device);
    let im = integrate_matrix(cfg.data.chunk, device);
    let (mut pe, mut spe, mut ie, mut n) = (0.0, 0.0, 0.0, 0usize);
    for (b, t) in chunks
        .chunks(cfg.train.batch_size)
        .zip(targets.chunks(cfg.train.batch_size))
    {
        let refs: Vec<&Chunk> = b.iter().collect();
        let (x, y) = batch(&refs, &cfg.data, device);
        let pred = m.forward(x);
        let k = b.len() as f64;
        let mean = |l: Tensor<1>| crate::decoder::to_vec(l)[0] as f64 * k;
        pe += mean(neg_pearson(pred.clone(), y.clone()));
        ie += mean(neg_pearson_integrated(pred.clone(), y, &im));
        spe += mean(sp.loss(pred, sp.weights(t, device)));
        n += b.len();
    }
    let n = n as f64;
    let (pearson, spectral, integrated) = (pe / n, spe / n, ie / n);
    ValLoss {
        objective: pearson
            + cfg.train.spectral_weight * spectral
            + cfg.train.integrated_weight * integrated,
        pearson,
        spectral,
        integrated,
    }
}

/// Each chunk's spectral target, read off its label.
pub fn targets(chunks: &[Chunk], fps: &[f64]) -> Vec<Option<Target>> {
    chunks
        .iter()
        .zip(fps)
        .map(|(c, &f)| Target::of_label(&c.label, f))
        .collect()
}

/// What a training step adds to 1 − r where the config asks: the spectral and integrated
/// terms, and the chunks replayed at other speeds.
pub struct Extras {
    cfg: TrainSettings,
    integrator: Option<Tensor<2>>,
    spectral: Option<Spectral>,
    targets: Vec<Option<Target>>,
    fps: Vec<f64>,
    hr: Vec<Option<f64>>,
    around: Vec<augment::Neighbours>,
    per: usize,
}

impl Extras {
    /// For the training chunks, the frame rate and the index of the video of each.
    pub fn new(
        cfg: &RppgConfig,
        chunks: &[Chunk],
        fps: &[f64],
        video: &[usize],
        device: &Device,
    ) -> Self {
        let t = &cfg.train;
        let chunk = cfg.data.chunk;
        let speed = t.speed_share > 0.0;
        Self {
            cfg: t.clone(),
            integrator: (t.integrated_weight > 0.0).then(|| integrate_matrix(chunk, device)),
            spectral: (t.spectral_weight > 0.0).then(|| Spectral::new(chunk, device)),
            targets: if t.spectral_weight > 0.0 {
                targets(chunks, fps)
            } else {
                Vec::new()
            },
            fps: fps.to_vec(),
            hr: if speed {
                (chunks.iter().zip(fps))
                    .map(|(c, &f)| crate::rppg::spectral::label_hr_bpm(&c.label, f))
                    .collect()
            } else {
                Vec::new()
            },
            around: if speed {
                augment::neighbours(video)
            } else {
                Vec::new()
            },
            per: cfg.data.size * cfg.data.size * 3,
        }
    }

    /// The batch's chunks replayed at another speed (their own frames and label, resampled)
    /// and given extra sensor noise, where the draws say; None keeps a chunk as it is.
    pub fn replay(
        &self,
        chunks: &[Chunk],
        b: &[usize],
        rng: &mut ChaCha8Rng,
    ) -> Vec<Option<Chunk>> {
        let t = &self.cfg;
        let band = (t.speed_hr_bpm[0], t.speed_hr_bpm[1]);
        let level = (t.noise_level[0], t.noise_level[1]);
        b.iter()
            .map(|&i| {
                let sped = (t.speed_share > 0.0)
                    .then(|| {
                        let (a, hr) = (&self.around[i], self.hr[i]);
                        augment::draw(chunks, a, i, hr, t.speed_share, band, self.per, rng)
                    })
                    .flatten();
                if t.noise_share <= 0.0 {
                    return sped;
                }
                let c = sped.as_ref().unwrap_or(&chunks[i]);
                augment::draw_noise(c, t.noise_share, level, self.per, rng).or(sped)
            })
            .collect()
    }

    /// The step's loss: 1 − r, plus the weighted terms the config asks for.
    pub fn loss(
        &self,
        pred: Tensor<2>,
        y: Tensor<2>,
        b: &[usize],
        replayed: &[Option<Chunk>],
        device: &Device,
    ) -> Tensor<1> {
        let mut loss = neg_pearson(pred.clone(), y.clone());
        if let Some(m) = &self.integrator {
            let li = neg_pearson_integrated(pred.clone(), y, m);
            loss = loss + li.mul_scalar(self.cfg.integrated_weight);
        }
        if let Some(sp) = &self.spectral {
            let t: Vec<Option<Target>> = b
                .iter()
                .zip(replayed)
                .map(|(&i, r)| match r {
                    Some(c) => Target::of_label(&c.label, self.fps[i]),
                    None => self.targets[i],
                })
                .collect();
            loss = loss
                + sp.loss(pred, sp.weights(&t, device))
                    .mul_scalar(self.cfg.spectral_weight);
        }
        loss
    }
}
