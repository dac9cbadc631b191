//! `biofacenet rppg evaluate`: a trained PhysNet on videos it never saw. Per video, its chunks'
//! predictions joined and scored with the toolbox's post-processing (`post::per_video`: HR by
//! periodogram, SNR, MACC); over the videos and per Fitzpatrick group (where the videos' meta
//! says the type): MAE, RMSE, MAPE, Pearson and mean SNR.

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::tensor::Device;
use serde::Serialize;

use crate::error::{Error, Result};
use crate::rppg::data::{Chunk, cached_chunks};
use crate::rppg::post::{Metrics, VideoHr, metrics, per_video};
use crate::rppg::train::{RppgConfig, batch, load_physnet, split_videos};

#[derive(Debug, Serialize)]
pub struct VideoRow {
    pub video: PathBuf,
    pub skin_type: Option<u8>,
    pub group: Option<&'static str>,
    #[serde(flatten)]
    pub hr: VideoHr,
}

#[derive(Debug, Serialize)]
pub struct Report {
    pub checkpoint: PathBuf,
    pub videos: Vec<VideoRow>,
    pub overall: Metrics,
    pub groups: Vec<(String, Metrics)>,
}

/// Evaluate the run `run` (its `best/model.bpk` and `config.toml`) on the `split` videos of
/// each data folder (`test` of a dataset; all videos of a plain folder with `all`).
pub fn evaluate(run: &Path, data: &[PathBuf], split: &str, cache: &Path) -> Result<Report> {
    let cfg_path = run.join("config.toml");
    let text = std::fs::read_to_string(&cfg_path)
        .map_err(|e| Error::input(&cfg_path, format!("a trained rPPG run's config.toml ({e})")))?;
    let cfg = RppgConfig::from_toml(&text, &cfg_path)?;
    let device = Device::flex();
    let model = load_physnet(&run.join("best").join("model.bpk"), &device)?.valid();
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
        let fps = crate::rppg::data::load_fps(&d);
        rows.push(VideoRow {
            video: d,
            skin_type: skin,
            group: skin.map(crate::simulate::fitzpatrick_group),
            hr: per_video(&pred, &label, fps, true)?,
        });
    }
    let overall = metrics(&rows.iter().map(|r| r.hr).collect::<Vec<_>>());
    let groups = ["I-II", "III-IV", "V-VI"]
        .iter()
        .filter_map(|g| {
            let v: Vec<VideoHr> = rows
                .iter()
                .filter(|r| r.group == Some(*g))
                .map(|r| r.hr)
                .collect();
            (!v.is_empty()).then(|| (g.to_string(), metrics(&v)))
        })
        .collect();
    Ok(Report {
        checkpoint: run.to_path_buf(),
        videos: rows,
        overall,
        groups,
    })
}

/// A markdown table of a report's overall and per-group metrics.
pub fn markdown(r: &Report) -> String {
    let mut s = String::from(
        "| videos | n | MAE (BPM) | RMSE | MAPE (%) | Pearson | SNR (dB) |\n|---|---|---|---|---|---|---|\n",
    );
    let row = |name: &str, m: &Metrics| {
        format!(
            "| {name} | {} | {:.2} | {:.2} | {:.2} | {:.3} | {:.2} |\n",
            m.videos, m.mae_bpm, m.rmse_bpm, m.mape_pct, m.pearson, m.snr_db
        )
    };
    s.push_str(&row("all", &r.overall));
    for (g, m) in &r.groups {
        s.push_str(&row(g, m));
    }
    s
}
