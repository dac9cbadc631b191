//! `biofacenet rppg evaluate`: a trained PhysNet on videos it never saw. Per video, its chunks'
//! predictions joined and scored with the toolbox's post-processing (`post::per_video`: HR by
//! periodogram, SNR, MACC); over the videos and per Fitzpatrick group (where the videos' meta
//! says the type): MAE, RMSE, MAPE, Pearson and mean SNR. `--hr harmonic` reads every HR, the
//! label's too, by `video::pulse`'s harmonic rule instead of the toolbox's highest bin.

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::tensor::Device;
use serde::Serialize;

use crate::error::{Error, Result};
use crate::rppg::data::{Chunk, cached_chunks};
use crate::rppg::post::{HrRead, Metrics, VideoHr, metrics, per_video};
use crate::rppg::train::{RppgConfig, batch, load_model, split_videos};
use crate::video::pulse::HrEstimator;

#[derive(Debug, Serialize)]
pub struct VideoRow {
    pub video: PathBuf,
    pub skin_type: Option<u8>,
    pub group: Option<&'static str>,
    /// The video's true mean HR where it is ours (`meta.json`'s `dataset.draw.mean_hr_bpm`:
    /// the harmonic estimator on the PPG it was rendered with), else none.
    pub hr_true_bpm: Option<f64>,
    /// The rate the video was filmed at, and the one the network read it at (`rppg::rate`).
    pub source_fps: f64,
    pub fps: f64,
    #[serde(flatten)]
    pub hr: VideoHr,
    /// POS and CHROM on the same frames (the skin's mean colour per frame), through the same
    /// post-processing (with `--baselines`).
    pub pos: Option<VideoHr>,
    pub chrom: Option<VideoHr>,
}

#[derive(Debug, Serialize)]
pub struct Report {
    pub checkpoint: PathBuf,
    /// How each HR was read off the periodogram: `peak` (the toolbox's) or `harmonic`.
    pub hr_estimator: HrEstimator,
    /// The periodogram's bins, this many times finer than the toolbox's (1: its nfft).
    pub hr_pad: usize,
    pub videos: Vec<VideoRow>,
    pub overall: Metrics,
    pub groups: Vec<(String, Metrics)>,
    /// Per method (`physnet` or `prn`, and `pos`, `chrom` with baselines): overall and per
    /// group, against the label's HR (the toolbox's scoring).
    pub methods: Vec<MethodMetrics>,
    /// The same against each video's true HR, when every video has one (our own videos): the
    /// toolbox takes the label's HR from its periodogram's peak, which can be the PPG's 2nd
    /// harmonic.
    pub against_truth: Vec<MethodMetrics>,
}

#[derive(Debug, Serialize)]
pub struct MethodMetrics {
    pub method: &'static str,
    pub overall: Metrics,
    pub groups: Vec<(String, Metrics)>,
}

/// The model `source` names: a trained run (its `best/model.bpk` and `config.toml`), or an
/// rPPG-Toolbox PhysNet `.pth` (preprocessed as the toolbox trained it: 72 px, chunks of 128,
/// 30 fps).
pub fn open_model(
    source: &Path,
    device: &Device,
) -> Result<(crate::rppg::net::RppgNet, RppgConfig)> {
    if source.extension().and_then(|e| e.to_str()) == Some("pth") {
        let cfg = RppgConfig {
            seed: 0,
            model: crate::rppg::net::ModelKind::Physnet,
            data: crate::rppg::data::PrepConfig {
                size: 72,
                chunk: 128,
                box_coef: 1.5,
                fps: crate::rppg::rate::DEFAULT_FPS, // the toolbox's FS for PURE and UBFC-rPPG
            },
            train: Default::default(),
        };
        return Ok((
            crate::rppg::net::RppgNet::PhysNet(crate::rppg::weights::load_toolbox_physnet(
                source, device,
            )?)
            .valid(),
            cfg,
        ));
    }
    let cfg_path = source.join("config.toml");
    let text = std::fs::read_to_string(&cfg_path)
        .map_err(|e| Error::input(&cfg_path, format!("a trained rPPG run's config.toml ({e})")))?;
    let cfg = RppgConfig::from_toml(&text, &cfg_path)?;
    let model = load_model(cfg.model, &source.join("best").join("model.bpk"), device)?.valid();
    Ok((model, cfg))
}

/// A classical method on the video's first `frames` frames, post-processed as the network's
/// output is (its raw trace: no integration), against the raw PPG.
/// POS or CHROM on a video's skin colour per frame, over its first `frames` frames at `fps`,
/// the rate the network read it at (a video filmed at `src` is resampled to it, as the
/// network's input was, so that all go through the post-processing at one rate).
fn baseline(
    dir: &Path,
    frames: usize,
    (src, fps): (f64, f64),
    method: crate::video::pulse::Method,
    est: HrRead,
) -> Result<VideoHr> {
    use crate::rppg::rate;
    let mask = dir.join("mask.png");
    let mut rgb = crate::video::trace::mean_rgb(dir, mask.is_file().then_some(mask.as_path()))?;
    let mut ppg = crate::rppg::data::load_video_ppg(dir)?;
    if !rate::same(src, fps) {
        let at = rate::taps(rgb.len().min(ppg.len()), src, fps);
        let flat: Vec<f64> = rgb.iter().flatten().copied().collect();
        rgb = rate::resample_f64(&flat, 3, &at)
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect();
        ppg = rate::resample_f64(&ppg, 1, &at);
    }
    let n = frames.min(rgb.len()).min(ppg.len());
    let tr = crate::video::pulse::trace(&rgb[..n], fps, method);
    per_video(&tr, &ppg[..n], fps, false, est)
}

/// Which of a row's results a table reads.
type Pick = fn(&VideoRow) -> Option<VideoHr>;

fn by_group(
    rows: &[VideoRow],
    pick: impl Fn(&VideoRow) -> Option<VideoHr>,
) -> (Metrics, Vec<(String, Metrics)>) {
    let all: Vec<VideoHr> = rows.iter().filter_map(&pick).collect();
    let groups = ["I-II", "III-IV", "V-VI"]
        .iter()
        .filter_map(|g| {
            let v: Vec<VideoHr> = rows
                .iter()
                .filter(|r| r.group == Some(*g))
                .filter_map(&pick)
                .collect();
            (!v.is_empty()).then(|| (g.to_string(), metrics(&v)))
        })
        .collect();
    (metrics(&all), groups)
}

/// Evaluate the run `run` (its `best/model.bpk` and `config.toml`) on the `split` videos of
/// each data folder (`test` of a dataset; all videos of a plain folder with `all`).
pub fn evaluate(
    run: &Path,
    data: &[PathBuf],
    split: &str,
    cache: &Path,
    baselines: bool,
    est: HrRead,
    backend: crate::backend::Backend,
) -> Result<Report> {
    let device = backend.device()?;
    let (model, cfg) = open_model(run, &device)?;
    let mut dirs = Vec::new();
    for d in data {
        dirs.extend(split_videos(d, &[split])?);
    }
    if dirs.is_empty() {
        return Err(Error::invalid(
            "--data",
            format!("at least one `{split}` video (a dataset's split, or `--split all`)"),
        ));
    }
    let mut rows = Vec::new();
    for d in dirs {
        let (chunks, skin) = cached_chunks(&d, cache, &cfg.data)?;
        let (mut pred, mut label) = (Vec::new(), Vec::new());
        for b in chunks.chunks(cfg.train.batch_size) {
            let refs: Vec<&Chunk> = b.iter().collect();
            let (x, _) = batch(&refs, &cfg.data, &device);
            pred.extend(
                crate::decoder::to_vec(model.forward(x))
                    .iter()
                    .map(|&v| v as f64),
            );
            label.extend(b.iter().flat_map(|c| c.label.iter().map(|&v| v as f64)));
        }
        let src = crate::rppg::rate::source_fps(&d);
        let fps = crate::rppg::rate::read_at(src, cfg.data.fps);
        let (pos, chrom) = if baselines {
            use crate::video::pulse::Method;
            (
                Some(baseline(&d, pred.len(), (src, fps), Method::Pos, est)?),
                Some(baseline(&d, pred.len(), (src, fps), Method::Chrom, est)?),
            )
        } else {
            (None, None)
        };
        rows.push(VideoRow {
            hr_true_bpm: true_hr(&d),
            source_fps: src,
            fps,
            skin_type: skin,
            group: skin.map(crate::simulate::fitzpatrick_group),
            hr: per_video(&pred, &label, fps, true, est)?,
            pos,
            chrom,
            video: d,
        });
    }
    let (overall, groups) = by_group(&rows, |r| Some(r.hr));
    let mut methods = vec![MethodMetrics {
        method: cfg.model.name(),
        overall: overall.clone(),
        groups: groups.clone(),
    }];
    if baselines {
        let picks: [(&'static str, Pick); 2] = [("pos", |r| r.pos), ("chrom", |r| r.chrom)];
        for (name, pick) in picks {
            let (o, g) = by_group(&rows, pick);
            methods.push(MethodMetrics {
                method: name,
                overall: o,
                groups: g,
            });
        }
    }
    let against_truth = if rows.iter().all(|r| r.hr_true_bpm.is_some()) {
        methods
            .iter()
            .map(|m| {
                let (o, g) = by_group(&rows, |r| {
                    let pick: Option<VideoHr> = match m.method {
                        "pos" => r.pos,
                        "chrom" => r.chrom,
                        _ => Some(r.hr),
                    };
                    pick.map(|h| VideoHr {
                        hr_label_bpm: r.hr_true_bpm.unwrap_or(f64::NAN),
                        ..h
                    })
                });
                MethodMetrics {
                    method: m.method,
                    overall: o,
                    groups: g,
                }
            })
            .collect()
    } else {
        Vec::new()
    };
    Ok(Report {
        checkpoint: run.to_path_buf(),
        hr_estimator: est.estimator,
        hr_pad: est.pad,
        videos: rows,
        overall,
        groups,
        methods,
        against_truth,
    })
}

/// A video's true mean HR from its `meta.json` (`dataset.draw.mean_hr_bpm`, else a
/// `synthesize` video's `ppg_mean_hr_bpm`), if finite.
fn true_hr(dir: &Path) -> Option<f64> {
    let text = std::fs::read_to_string(dir.join("meta.json")).ok()?;
    let meta: serde_json::Value = serde_json::from_str(&text).ok()?;
    meta.pointer("/dataset/draw/mean_hr_bpm")
        .or_else(|| meta.get("ppg_mean_hr_bpm"))
        .and_then(|v| v.as_f64())
        .filter(|v| v.is_finite() && *v > 0.0)
}

/// A markdown table of a report's metrics, per method, overall and per group.
pub fn markdown(r: &Report) -> String {
    let how = match r.hr_estimator {
        HrEstimator::Peak => "the periodogram's peak (the toolbox's)",
        HrEstimator::Harmonic => "the harmonic rule (`--hr harmonic`)",
    };
    let mut s = if r.hr_pad > 1 {
        format!(
            "HR read at {how}, on bins {}× finer than the toolbox's:\n\n",
            r.hr_pad
        )
    } else {
        format!("HR read at {how}:\n\n")
    };
    s.push_str(&table(&r.methods));
    if !r.against_truth.is_empty() {
        s.push_str(
            "\nAgainst each video's true HR (meta.json) instead of the label's periodogram:\n\n",
        );
        s.push_str(&table(&r.against_truth));
    }
    s
}

fn table(methods: &[MethodMetrics]) -> String {
    let mut s = String::from(
        "| method | videos | n | MAE (BPM) | RMSE | MAPE (%) | Pearson | SNR (dB) |\n|---|---|---|---|---|---|---|---|\n",
    );
    for m in methods {
        let row = |name: &str, x: &Metrics| {
            format!(
                "| {} | {name} | {} | {:.2} | {:.2} | {:.2} | {:.3} | {:.2} |\n",
                m.method, x.videos, x.mae_bpm, x.rmse_bpm, x.mape_pct, x.pearson, x.snr_db
            )
        };
        s.push_str(&row("all", &m.overall));
        for (g, x) in &m.groups {
            s.push_str(&row(g, x));
        }
    }
    s
}
