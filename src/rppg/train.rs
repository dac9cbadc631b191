//! `biofacenet rppg train`: PhysNet on DiffNormalized chunks with the negative Pearson loss and
//! Adam, epoch by epoch: `metrics.csv` (train and validation loss), atomic checkpoints of the
//! model and the optimizer after every epoch (`checkpoint/`), the best validation model
//! (`best/model.bpk`), and `--resume` from the last checkpoint.
//!
//! Videos: each `--data` folder is a `dataset` folder (its `dataset.csv` splits it: `train`
//! videos train, `val` videos validate, `test` videos are left for `rppg evaluate`), or any
//! folder of videos (all train).

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::store::ModuleRecord;
use burn::tensor::Device;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::io::{write_atomic, write_json};
use crate::rppg::data::{Chunk, PrepConfig, cached_chunks, video_dirs};
use crate::rppg::net::{ModelKind, RppgNet};
use crate::rppg::objective::{Extras, targets, val_loss};

pub use crate::rppg::config::{DEFAULT_CONFIG, RppgConfig, TrainSettings};
pub use crate::rppg::objective::batch;

/// Which videos of `dir` train and which validate.
pub fn split_videos(dir: &Path, want: &[&str]) -> Result<Vec<PathBuf>> {
    let csv = dir.join("dataset.csv");
    if !csv.is_file() {
        return if want.contains(&"train") || want.contains(&"all") {
            video_dirs(dir)
        } else {
            Ok(Vec::new())
        };
    }
    let text = std::fs::read_to_string(&csv).map_err(|e| Error::io(&csv, e))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .ok_or_else(|| Error::data(csv.display().to_string(), 1, format!("a `{name}` column")))
    };
    let (subject, split) = (col("subject")?, col("split")?);
    let mut out = Vec::new();
    for (i, l) in lines.enumerate() {
        let f: Vec<&str> = l.split(',').collect();
        let (s, sp) = match (f.get(subject), f.get(split)) {
            (Some(s), Some(sp)) => (*s, *sp),
            _ => {
                return Err(Error::data(
                    csv.display().to_string(),
                    i + 2,
                    "a row with subject and split",
                ));
            }
        };
        if want.contains(&sp) || want.contains(&"all") {
            let own = dir.join("videos").join(s);
            out.push(if own.is_dir() {
                own
            } else {
                dir.join("ubfc").join(s)
            });
        }
    }
    Ok(out)
}

/// Options of one training run.
pub struct TrainOptions {
    pub data: Vec<PathBuf>,
    pub out: PathBuf,
    pub config: RppgConfig,
    pub cache: PathBuf,
    pub resume: bool,
    pub force: bool,
    pub progress: bool,
    /// Where it trains (`--backend`: flex on the CPU; wgpu or cuda with their features).
    pub backend: crate::backend::Backend,
}

#[derive(Debug, Default, Serialize, Deserialize)]
struct State {
    epoch: usize,
    best_val_loss: Option<f64>,
    rows: Vec<String>,
}

const HEADER: &str =
    "epoch,train_loss,val_loss,steps,seconds,val_pearson,val_spectral,val_integrated";

/// Every chunk of some videos, with the frame rate and the index of the video each came from.
pub struct Loaded {
    pub chunks: Vec<Chunk>,
    pub fps: Vec<f64>,
    pub video: Vec<usize>,
}

/// Load every chunk of `dirs` (through the cache), each video's in order.
pub fn load_chunks(dirs: &[PathBuf], cache: &Path, cfg: &PrepConfig) -> Result<Loaded> {
    let mut out = Loaded {
        chunks: Vec::new(),
        fps: Vec::new(),
        video: Vec::new(),
    };
    for (v, d) in dirs.iter().enumerate() {
        let cs = cached_chunks(d, cache, cfg)?.0;
        out.fps.extend(std::iter::repeat_n(
            crate::rppg::rate::network_fps(d, cfg.fps),
            cs.len(),
        ));
        out.video.extend(std::iter::repeat_n(v, cs.len()));
        out.chunks.extend(cs);
    }
    Ok(out)
}

/// The model's record bytes: the inner network's record, so a PhysNet checkpoint reads the
/// same whether or not it was written through [`RppgNet`]. Taken from `valid()`, which first
/// folds in BatchNorm's last running-statistics update (burn holds it per thread until a sync;
/// a record taken from the training model directly lags one batch behind).
pub fn model_bytes(model: &RppgNet) -> Result<Vec<u8>> {
    let record = match model.valid() {
        RppgNet::PhysNet(m) => m.into_record(),
        RppgNet::Prn(m) => m.into_record(),
    };
    Ok(record
        .into_bytes()
        .map_err(|e| Error::Internal(format!("serialising the model: {e}")))?
        .to_vec())
}

/// Load a `kind` network from burnpack bytes at `path`.
pub fn load_model(kind: ModelKind, path: &Path, device: &Device) -> Result<RppgNet> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let record = ModuleRecord::from_bytes(burn::tensor::Bytes::from_bytes_vec(bytes))
        .map_err(|e| Error::input(path, format!("a burnpack {} record ({e})", kind.name())))?;
    let bad = |e| Error::input(path, format!("a {} checkpoint ({e})", kind.name()));
    Ok(match RppgNet::new(kind, device) {
        RppgNet::PhysNet(m) => RppgNet::PhysNet(m.try_load_record(record).map_err(bad)?),
        RppgNet::Prn(m) => RppgNet::Prn(m.try_load_record(record).map_err(bad)?),
    })
}

/// Train (or resume) a run.
pub fn train(opts: &TrainOptions) -> Result<serde_json::Value> {
    let started = std::time::Instant::now();
    let cfg = &opts.config;
    let state_path = opts.out.join("state.json");
    let resuming = opts.resume && state_path.is_file();
    if !resuming {
        crate::io::check_output_dir(&opts.out, opts.force)?;
    }
    let mut train_dirs = Vec::new();
    let mut val_dirs = Vec::new();
    for d in &opts.data {
        train_dirs.extend(split_videos(d, &["train"])?);
        val_dirs.extend(split_videos(d, &["val"])?);
    }
    if train_dirs.is_empty() {
        return Err(Error::invalid("--data", "at least one training video"));
    }
    let train = load_chunks(&train_dirs, &opts.cache, &cfg.data)?;
    let train_chunks = &train.chunks;
    let val = load_chunks(&val_dirs, &opts.cache, &cfg.data)?;
    let (val_chunks, val_fps) = (&val.chunks, &val.fps);
    if train_chunks
        .iter()
        .chain(val_chunks)
        .any(|c| c.input.iter().any(|v| !v.is_finite()))
    {
        return Err(Error::invalid(
            "--data",
            "finite frames (a chunk holds NaN or infinity)",
        ));
    }
    for dir in ["checkpoint", "best"] {
        crate::io::create_output_dir(&opts.out.join(dir), &opts.out)?;
    }
    let device = opts.backend.autodiff_device()?;
    device.seed(cfg.seed);
    let optim = AdamConfig::new().init();
    let (mut model, mut optim, mut state) = if resuming {
        let state: State = serde_json::from_str(
            &std::fs::read_to_string(&state_path).map_err(|e| Error::io(&state_path, e))?,
        )
        .map_err(|e| Error::input(&state_path, e.to_string()))?;
        let ck = opts.out.join("checkpoint");
        let model = load_model(cfg.model, &ck.join("model.bpk"), &device)?;
        let op = ck.join("optim.bpk");
        let bytes = std::fs::read(&op).map_err(|e| Error::io(&op, e))?;
        let record =
            burn::optim::OptimizerRecord::from_bytes(burn::tensor::Bytes::from_bytes_vec(bytes))
                .map_err(|e| Error::input(&op, format!("an optimizer record ({e})")))?;
        (model, optim.load_record(record), state)
    } else {
        let text = toml::to_string(cfg).map_err(|e| Error::Internal(e.to_string()))?;
        write_atomic(&opts.out.join("config.toml"), text.as_bytes())?;
        write_json(
            &opts.out.join("run.json"),
            &serde_json::json!({ "command": "rppg train", "config": cfg, "seed": cfg.seed,
                "train_videos": train_dirs, "val_videos": val_dirs,
                "train_chunks": train_chunks.len(), "val_chunks": val_chunks.len(),
                "versions": crate::io::versions() }),
        )?;
        (RppgNet::new(cfg.model, &device), optim, State::default())
    };
    let inner = device.clone().inner();
    let extras = Extras::new(cfg, &train.chunks, &train.fps, &train.video, &device);
    let val_targets = targets(val_chunks, val_fps);
    let steps_per_epoch = train_chunks.len().div_ceil(cfg.train.batch_size);
    let bar = crate::progress::bar(
        ((cfg.train.epochs.saturating_sub(state.epoch)) * steps_per_epoch) as u64,
        "rppg train",
        opts.progress,
    );
    for epoch in state.epoch + 1..=cfg.train.epochs {
        let t0 = std::time::Instant::now();
        let mut order: Vec<usize> = (0..train_chunks.len()).collect();
        order.shuffle(&mut ChaCha8Rng::seed_from_u64(cfg.seed ^ epoch as u64));
        let mut sum = 0.0;
        let mut aug_rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ ((epoch as u64) << 32) ^ 0x5eed);
        for b in order.chunks(cfg.train.batch_size) {
            let replayed = extras.replay(train_chunks, b, &mut aug_rng);
            let refs: Vec<&Chunk> = b
                .iter()
                .zip(&replayed)
                .map(|(&i, r)| r.as_ref().unwrap_or(&train_chunks[i]))
                .collect();
            let (x, y) = batch(&refs, &cfg.data, &device);
            let loss = extras.loss(model.forward(x), y, b, &replayed, &device);
            let l = crate::decoder::to_vec(loss.clone())[0] as f64;
            if !l.is_finite() {
                return Err(Error::Diverged(format!(
                    "epoch {epoch}: the loss is {l}; the last checkpoint (epoch {}) is kept",
                    state.epoch
                )));
            }
            sum += l * b.len() as f64;
            let grads = GradientsParams::from_grads(loss.backward(), &model);
            model = optim.step(cfg.train.lr_at(epoch), model, grads);
            bar.inc(1);
        }
        let train_loss = sum / train_chunks.len() as f64;
        let v = val_loss(&model, val_chunks, &val_targets, cfg, &inner);
        let vl = v.objective;
        let ck = opts.out.join("checkpoint");
        let mb = model_bytes(&model)?;
        write_atomic(&ck.join("model.bpk"), &mb)?;
        write_atomic(
            &ck.join("optim.bpk"),
            &optim
                .to_record()
                .into_bytes()
                .map_err(|e| Error::Internal(format!("serialising the optimizer: {e}")))?,
        )?;
        let score = if vl.is_finite() { vl } else { train_loss };
        if state.best_val_loss.is_none_or(|b| score < b) {
            state.best_val_loss = Some(score);
            write_atomic(&opts.out.join("best").join("model.bpk"), &mb)?;
        }
        state.epoch = epoch;
        state.rows.push(format!(
            "{epoch},{train_loss:.6},{vl:.6},{steps_per_epoch},{:.1},{:.6},{:.6},{:.6}",
            t0.elapsed().as_secs_f64(),
            v.pearson,
            v.spectral,
            v.integrated
        ));
        let csv = std::iter::once(HEADER.to_string())
            .chain(state.rows.iter().cloned())
            .collect::<Vec<_>>()
            .join("\n")
            + "\n";
        write_atomic(&opts.out.join("metrics.csv"), csv.as_bytes())?;
        write_json(&state_path, &state)?;
    }
    bar.finish_and_clear();
    Ok(serde_json::json!({
        "out": opts.out, "epochs": state.epoch, "train_chunks": train_chunks.len(),
        "val_chunks": val_chunks.len(), "best_loss": state.best_val_loss,
        "seconds_taken": started.elapsed().as_secs_f64(),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rppg::loss::neg_pearson;

    #[test]
    fn tiny_networks_learn_a_synthetic_pulse() {
        // 4 clips of 32 frames at 16 px whose green channel carries a 1.5 Hz pulse.
        let cfg = RppgConfig {
            seed: 3,
            model: ModelKind::Physnet,
            data: PrepConfig {
                size: 16,
                chunk: 32,
                ..PrepConfig::default()
            },
            train: TrainSettings {
                epochs: 1,
                batch_size: 2,
                lr: 3e-3,
                ..TrainSettings::default()
            },
        };
        let chunks: Vec<Chunk> = (0..4)
            .map(|k| {
                let phase = k as f64;
                let ppg: Vec<f64> = (0..33)
                    .map(|t| (std::f64::consts::TAU * 1.5 * t as f64 / 30.0 + phase).sin())
                    .collect();
                let frames: Vec<f32> = (0..33)
                    .flat_map(|t| {
                        let p = ppg[t];
                        (0..16 * 16).flat_map(move |_| [100.0, 100.0 + 2.0 * p as f32, 90.0])
                    })
                    .collect();
                let x = crate::rppg::data::diff_normalize(&frames, 16 * 16 * 3);
                let y = crate::rppg::data::diff_normalize_label(&ppg);
                Chunk {
                    input: x[..32 * 16 * 16 * 3].to_vec(),
                    label: y[..32].to_vec(),
                }
            })
            .collect();
        for kind in [ModelKind::Physnet, ModelKind::Prn] {
            let device = Device::flex().autodiff();
            device.seed(3);
            let mut model = RppgNet::new(kind, &device);
            let mut optim = AdamConfig::new().init();
            let refs: Vec<&Chunk> = chunks.iter().collect();
            let mut losses = Vec::new();
            for _ in 0..8 {
                let (x, y) = batch(&refs, &cfg.data, &device);
                let loss = neg_pearson(model.forward(x), y);
                losses.push(crate::decoder::to_vec(loss.clone())[0]);
                let g = GradientsParams::from_grads(loss.backward(), &model);
                model = optim.step(cfg.train.lr, model, g);
            }
            assert!(losses.iter().all(|l| l.is_finite()), "{kind:?} {losses:?}");
            assert!(losses[7] < 0.5 * losses[0], "{kind:?} {losses:?}");
            // The checkpoint round trip gives the same network.
            let dir =
                std::env::temp_dir().join(format!("bfn_ck_{}_{}", kind.name(), std::process::id()));
            std::fs::create_dir_all(&dir).unwrap();
            let path = dir.join("model.bpk");
            std::fs::write(&path, model_bytes(&model).unwrap()).unwrap();
            let back = load_model(kind, &path, &device).unwrap();
            let (x, _) = batch(&refs, &cfg.data, &device);
            let (a, b) = (
                crate::decoder::to_vec(model.valid().forward(x.clone().inner())),
                crate::decoder::to_vec(back.valid().forward(x.inner())),
            );
            assert_eq!(a, b, "{kind:?}");
            let other = match kind {
                ModelKind::Physnet => ModelKind::Prn,
                ModelKind::Prn => ModelKind::Physnet,
            };
            let e = load_model(other, &path, &device).unwrap_err().to_string();
            assert!(e.contains("model.bpk") && e.contains(other.name()), "{e}");
            std::fs::remove_dir_all(&dir).ok();
        }
    }
}
