//! `biofacenet train`: the autoencoder (U-Net encoder + fixed physics decoder), Adam, per-epoch
//! metrics, atomic checkpoints and exact resume. The loss is `learn::loss`; the run's files
//! are `learn::checkpoint`.

use std::path::{Path, PathBuf};

use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use crate::backend::Backend;
use crate::decoder::{Decoder, to_vec};
use crate::error::{Error, Result};
use crate::io::{write_atomic, write_json};
use crate::learn::checkpoint::{
    CheckpointState, METRICS_HEADER, RunPaths, load_model, record_bytes,
};
use crate::learn::config::TrainConfig;
use crate::learn::data::Dataset;
use crate::learn::evaluate::{Metrics, evaluate};
use crate::learn::export::export;
use crate::learn::loss::{gauss_newton_term, loss, param_truth_term, truth_term};
use crate::learn::model::UNet;
use crate::learn::refine::Steps;
use crate::learn::teacher::{lesson, lesson_term, pixel_lesson, pixel_term};
use crate::simulate::Simulator;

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

fn opt(v: Option<f64>) -> String {
    v.map_or(String::new(), |x| format!("{x:.6}"))
}

/// One `metrics.csv` row (`METRICS_HEADER`'s columns).
pub fn metrics_row(epoch: usize, train_loss: f64, m: &Metrics, seconds: f64) -> String {
    format!(
        "{epoch},{train_loss:.6},{:.6},{:.3},{},{},{},{},{},{},{seconds:.1}",
        m.loss,
        m.psnr_db,
        opt(m.fmel_mae),
        opt(m.fmel_r),
        opt(m.fblood_mae),
        opt(m.fblood_r),
        opt(m.cct_mae_k),
        opt(m.camera_b_mae),
    )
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

/// The config a run uses: on resume the run's own (a different one given is an error);
/// otherwise the given one, after clearing the output folder (`--force`) or refusing an
/// existing one.
fn run_config(opts: &TrainOptions, paths: &RunPaths) -> Result<TrainConfig> {
    if opts.resume && paths.config().is_file() {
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
        return Ok(saved);
    }
    if !opts.resume {
        crate::io::check_output_dir(&opts.out, opts.force)?;
        if opts.out.exists() && opts.force {
            std::fs::remove_dir_all(&opts.out).map_err(|e| Error::io(&opts.out, e))?;
        }
    }
    // (--resume of a run killed before it wrote its config starts it afresh.)
    Ok(opts.config.clone())
}

/// The last checkpoint's model, optimizer record and state, when resuming a run that has one.
fn resume_from(
    paths: &RunPaths,
    cfg: &TrainConfig,
    device: &Device,
) -> Result<(UNet, burn::optim::OptimizerRecord, CheckpointState)> {
    let state = paths.read_state()?;
    let ckpt = paths.checkpoint_dir();
    let model = load_model(cfg, &ckpt.join(&state.model_file), device)?;
    let optim_path = ckpt.join(&state.optim_file);
    let bytes = std::fs::read(&optim_path).map_err(|e| Error::io(&optim_path, e))?;
    let record =
        burn::optim::OptimizerRecord::from_bytes(burn::tensor::Bytes::from_bytes_vec(bytes))
            .map_err(|e| Error::input(&optim_path, format!("an optimizer record ({e})")))?;
    Ok((model, record, state))
}

/// The loss of one training batch: the configured terms summed. In the first
/// `physics_epochs` epochs, a lesson's loss alone (`learn::teacher`, shaped by the batch's
/// masks, drawn from stream `stream` of the seed); later the paper's loss, plus
/// `w_physics` × a lesson's loss.
#[allow(clippy::too_many_arguments)]
fn batch_loss(
    cfg: &TrainConfig,
    model: &UNet,
    decoder: &Decoder,
    data: &Dataset,
    batch: &[usize],
    device: &Device,
    epoch: usize,
    stream: u64,
) -> Result<Tensor<1>> {
    let (x, mask) = data.batch(batch, device);
    let t = &cfg.train;
    let lesson_loss = |mask: Tensor<4>| -> Result<Tensor<1>> {
        let lesson = lesson(decoder, mask, cfg.seed, stream)?;
        Ok(lesson_term(&model.forward(lesson.x.clone()), &lesson))
    };
    if epoch <= t.physics_epochs {
        return lesson_loss(mask);
    }
    let enc = model.forward(x.clone());
    let dec = decoder.forward(enc.decoder_input())?;
    let mut total = loss(t, &dec, x.clone(), mask.clone()).total;
    if t.w_physics > 0.0 {
        total = total + lesson_loss(mask.clone())?.mul_scalar(t.w_physics);
    }
    if let (true, Some(branch)) = (t.w_pixel > 0.0, model.pixel_branch()) {
        let lesson = pixel_lesson(decoder, cfg.seed, (t.pixel_steps as u64) + stream, device)?;
        total = total + pixel_term(branch, &lesson).mul_scalar(t.w_pixel);
    }
    if t.w_gauss_newton > 0.0 {
        let gn = gauss_newton_term(decoder, &enc, &dec, x, mask.clone())?;
        total = total + gn.mul_scalar(t.w_gauss_newton);
    }
    if t.w_truth > 0.0 {
        if let Some(truth) = data.truth_batch(batch, device) {
            let term = truth_term(&enc.decoder_input(), truth, mask.clone());
            total = total + term.mul_scalar(t.w_truth);
        }
        let params = (t.w_truth_params > 0.0)
            .then(|| data.truth_params(batch, device))
            .flatten()
            .and_then(|truth| param_truth_term(&enc, &dec, &truth));
        if let Some(term) = params {
            total = total + term.mul_scalar(t.w_truth * t.w_truth_params);
        }
    }
    Ok(total)
}

/// Teach the per-pixel branch alone (`OptimConfig::pixel_steps` steps of pixel lessons, its
/// own Adam, the learning rate `pixel_lr` decayed by a cosine to 1 %); the rest of the model
/// is untouched.
fn teach_pixels(
    cfg: &TrainConfig,
    paths: &RunPaths,
    model: UNet,
    decoder: &Decoder,
    device: &Device,
    progress: bool,
) -> Result<UNet> {
    let t = &cfg.train;
    if t.pixel_steps == 0 || model.pixel_branch().is_none() {
        return Ok(model);
    }
    let started = std::time::Instant::now();
    let mut losses = Vec::new();
    let mut optim = AdamConfig::new().with_epsilon(t.adam_epsilon as f32).init();
    let bar = crate::progress::bar(t.pixel_steps as u64, "pixel lessons", progress);
    let mut model = model;
    for step in 0..t.pixel_steps {
        let lesson = pixel_lesson(decoder, cfg.seed, step as u64, device)?;
        let branch = model.pixel_branch().expect("checked above");
        let term = pixel_term(branch, &lesson);
        let value = to_vec(term.clone())[0] as f64;
        if !value.is_finite() {
            return Err(Error::Diverged(format!(
                "training diverged: pixel lesson loss is {value} at step {}",
                step + 1
            )));
        }
        let grads = GradientsParams::from_grads(term.backward(), &model);
        // Cosine decay to 1 % over the lessons: a fast start, then the precision a
        // small step size gives.
        let lr0 = if t.pixel_lr > 0.0 { t.pixel_lr } else { t.lr };
        let frac = step as f64 / t.pixel_steps as f64;
        let lr = lr0 * (0.01 + 0.99 * 0.5 * (1.0 + (std::f64::consts::PI * frac).cos()));
        model = optim.step(lr, model, grads);
        if step == 0 || (step + 1) % 100 == 0 {
            losses.push((step + 1, value));
        }
        bar.set_message(format!("loss {value:.5}"));
        bar.inc(1);
    }
    bar.finish_and_clear();
    write_json(
        &paths.root.join("pixel_lessons.json"),
        &serde_json::json!({ "steps": t.pixel_steps, "loss_at_step": losses,
                             "seconds": started.elapsed().as_secs_f64() }),
    )?;
    Ok(model)
}

/// What an epoch's optimisation steps need.
struct EpochSteps<'a> {
    cfg: &'a TrainConfig,
    decoder: &'a Decoder,
    data: &'a Dataset,
    device: &'a Device,
    steps_per_epoch: usize,
}

impl EpochSteps<'_> {
    /// One epoch of Adam steps over `order` (batches in that order; the learning rate of each
    /// global step). Returns the model and the summed per-image training loss; a non-finite
    /// loss stops with `Error::Diverged` naming the epoch and step.
    fn run(
        &self,
        mut model: UNet,
        optim: &mut ModuleOptimizer,
        order: &[usize],
        epoch: usize,
        bar: &indicatif::ProgressBar,
    ) -> Result<(UNet, f64)> {
        let t = &self.cfg.train;
        let mut train_loss = 0.0;
        for (step, batch) in order.chunks(t.batch_size).enumerate() {
            let global = (epoch - 1) * self.steps_per_epoch + step;
            let total = batch_loss(
                self.cfg,
                &model,
                self.decoder,
                self.data,
                batch,
                self.device,
                epoch,
                global as u64,
            )?;
            let value = to_vec(total.clone())[0] as f64;
            if !value.is_finite() {
                return Err(Error::Diverged(format!(
                    "training diverged: loss is {value} at epoch {epoch}, step {}",
                    step + 1,
                )));
            }
            train_loss += value * batch.len() as f64;
            let grads = GradientsParams::from_grads(total.backward(), &model);
            model = optim.step(
                t.lr_at(global, t.epochs * self.steps_per_epoch),
                model,
                grads,
            );
            bar.set_message(format!("loss {value:.5}"));
            bar.inc(1);
        }
        Ok((model, train_loss))
    }
}

/// Checkpoint a finished epoch: new files first, then the state that names them (and
/// `metrics.csv`, `best/`), then remove the old ones.
fn save_epoch(
    paths: &RunPaths,
    state: &mut CheckpointState,
    epoch: usize,
    (model, optim): (&UNet, &ModuleOptimizer),
    m: &Metrics,
    row: String,
) -> Result<()> {
    let model_bytes = &record_bytes(model)?;
    let optim_bytes = &optim
        .to_record()
        .into_bytes()
        .map_err(|e| Error::Internal(format!("serialising the optimizer: {e}")))?;
    let ckpt = paths.checkpoint_dir();
    let (model_file, optim_file) = (
        format!("model-e{epoch:04}.bpk"),
        format!("optim-e{epoch:04}.bpk"),
    );
    write_atomic(&ckpt.join(&model_file), model_bytes)?;
    write_atomic(&ckpt.join(&optim_file), optim_bytes)?;
    if m.loss.is_finite() && m.loss < state.best_val_loss {
        write_atomic(&paths.best_model(), model_bytes)?;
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
    write_json(&paths.state(), state)?;
    for old in [old_model, old_optim] {
        if !old.is_empty() {
            let _ = std::fs::remove_file(ckpt.join(old));
        }
    }
    Ok(())
}

/// `run.json`: what made the run (versions, seed, backend, data, split sizes).
fn write_run_json(
    opts: &TrainOptions,
    paths: &RunPaths,
    cfg: &TrainConfig,
    train_images: usize,
    val_images: usize,
) -> Result<()> {
    write_json(
        &paths.root.join("run.json"),
        &serde_json::json!({ "versions": crate::io::versions(), "seed": cfg.seed, "backend": opts.backend,
                             "data": opts.data.as_ref().map(|p| p.display().to_string()).unwrap_or_else(|| "simulated (config data.simulate_count, seed)".into()),
                             "train_images": train_images, "val_images": val_images }),
    )
}

/// The training images in epoch `epoch`'s order: a function of the seed and the epoch alone,
/// so a resumed run shuffles as the uninterrupted one did.
fn epoch_order(train_idx: &[usize], seed: u64, epoch: usize) -> Vec<usize> {
    let mut order = train_idx.to_vec();
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(
        seed.wrapping_add(epoch as u64),
    ));
    order
}

/// Train (or resume) a run. Returns the final validation metrics.
pub fn train(opts: &TrainOptions) -> Result<Metrics> {
    let paths = RunPaths {
        root: opts.out.clone(),
    };
    let cfg = run_config(opts, &paths)?;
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
    // Built before a resume replaces it, as the device's seeded stream has always been drawn.
    let fresh = cfg.model.init(&cfg.scene, &device);
    let optim = AdamConfig::new()
        .with_epsilon(cfg.train.adam_epsilon as f32)
        .init();
    let (mut model, mut optim, mut state) = if opts.resume && paths.state().is_file() {
        let (model, record, state) = resume_from(&paths, &cfg, &device)?;
        (model, optim.load_record(record), state)
    } else {
        write_run_json(opts, &paths, &cfg, train_idx.len(), val_idx.len())?;
        let taught = teach_pixels(&cfg, &paths, fresh, &decoder, &device, opts.progress)?;
        (taught, optim, CheckpointState::default())
    };

    let mut last = Metrics::default();
    let steps_per_epoch = train_idx.len().div_ceil(cfg.train.batch_size);
    let steps = EpochSteps {
        cfg: &cfg,
        decoder: &decoder,
        data: &data,
        device: &device,
        steps_per_epoch,
    };
    for (epochs_run, epoch) in (state.epoch + 1..=cfg.train.epochs).enumerate() {
        if opts.stop_after.is_some_and(|k| epochs_run >= k) {
            break;
        }
        let started = std::time::Instant::now();
        let order = epoch_order(&train_idx, cfg.seed, epoch);
        let bar = crate::progress::bar(
            steps_per_epoch as u64,
            &format!("epoch {epoch}/{}", cfg.train.epochs),
            opts.progress,
        );
        let (trained, mut train_loss) =
            steps
                .run(model, &mut optim, &order, epoch, &bar)
                .map_err(|e| match e {
                    Error::Diverged(msg) => Error::Diverged(format!(
                        "{msg}; the last good checkpoint (epoch {}) is kept in {}",
                        state.epoch,
                        paths.checkpoint_dir().display()
                    )),
                    other => other,
                })?;
        model = trained;
        bar.finish_and_clear();
        train_loss /= train_idx.len() as f64;
        let val = if val_idx.is_empty() {
            &train_idx
        } else {
            &val_idx
        };
        let m = evaluate(
            &model,
            &val_decoder,
            &cfg.train,
            &data,
            val,
            &plain,
            Steps::default(),
        )?;
        let row = metrics_row(epoch, train_loss, &m, started.elapsed().as_secs_f64());
        if opts.progress {
            eprintln!("{row}");
        }
        save_epoch(&paths, &mut state, epoch, (&model, &optim), &m, row)?;
        last = m;
    }
    if state.epoch == cfg.train.epochs && paths.best_model().is_file() {
        let best = load_model(&cfg, &paths.best_model(), &plain)?;
        export(&best, &cfg, &paths.root.join("model.safetensors"))?;
    }
    Ok(last)
}
