//! `bench --only video` (RGB table vs full spectral decode: error and frames per second) and
//! `bench --only pulse` (synthesize → POS/CHROM/GREEN round trips per Fitzpatrick group).

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use crate::error::{Error, Result};
use crate::physics::skin::Preset;
use crate::scene::{Scene, VideoEffects};
use crate::simulate::{FITZPATRICK_NAMES, Simulator, fitzpatrick_group};
use crate::video::pulse::{HrEstimator, METHODS, Method};
use crate::video::synthesize::colour::{RgbTable, Spectral};
use crate::video::synthesize::effects::Plan;
use crate::video::synthesize::plan::{Job, Modulation};
use crate::video::synthesize::sources::Source;

#[derive(Debug, Clone, Serialize)]
pub struct SpeedRow {
    pub size: usize,
    pub path: String,
    pub build_ms: f64,
    pub frames: usize,
    pub fps: f64,
    /// Max |table − full| over the masked pixels of the timed frames (linear RGB).
    pub max_abs_err: Option<f64>,
}

/// A face sample of Fitzpatrick type III at `size` px, its per-frame blood scale over `frames`.
fn bench_source(size: usize) -> Result<Source> {
    let scene = Scene::default();
    let sim = Simulator::new(size, &scene)?;
    Source::from_sample(&sim.sample(11, 2)?, size, &scene)
}

fn max_err(source: &Source, scales: &[f64], a: &dyn Fn(f64, f64) -> [f64; 3], b: &Spectral) -> f64 {
    let mut e: f64 = 0.0;
    for &s in scales {
        for k in (0..source.fmel.len()).filter(|&k| source.mask[k]) {
            let (x, y) = (
                a(source.fmel[k], source.fblood[k] * s),
                b.rgb(source.fmel[k], source.fblood[k] * s),
            );
            e = (0..3).fold(e, |acc, c| acc.max((x[c] - y[c]).abs()));
        }
    }
    e
}

/// Table vs full decode at 64, 128 and 256 px (table 128), then table sizes at 128 px.
pub fn video_speed(quick: bool) -> Result<(Vec<SpeedRow>, Vec<SpeedRow>)> {
    let effects = VideoEffects::default();
    let mut by_size = Vec::new();
    let mut by_table = Vec::new();
    for size in [64usize, 128, 256] {
        let source = bench_source(size)?;
        let spectral = Spectral::new(&source, Default::default())?;
        let frames_table = if quick { 60 } else { 300 };
        let frames_full = match (size, quick) {
            (64, false) => 6,
            (128, false) | (64, true) => 2,
            _ => 1,
        };
        let scale: Vec<f64> = (0..frames_table)
            .map(|k| 1.0 + 0.05 * (k as f64 * 0.2).sin())
            .collect();
        let plan = Plan::new(&source, &scale, 30.0, &effects, 0);
        let t0 = Instant::now();
        let (m, b) = crate::video::synthesize::colour::map_ranges(&source, &scale);
        let table = RgbTable::build(&spectral, 128, m, b)?;
        let build_ms = t0.elapsed().as_secs_f64() * 1e3;
        let look = |m: f64, b: f64| table.rgb(m, b);
        let t0 = Instant::now();
        let mut sink = 0f32;
        for k in 0..frames_table {
            sink += plan.frame(k, &look).0[0];
        }
        let fps_table = frames_table as f64 / t0.elapsed().as_secs_f64();
        let full = |m: f64, b: f64| spectral.rgb(m, b);
        let t0 = Instant::now();
        for k in 0..frames_full {
            sink += plan.frame(k, &full).0[0];
        }
        let fps_full = frames_full as f64 / t0.elapsed().as_secs_f64();
        std::hint::black_box(sink);
        let err = max_err(&source, &scale[..frames_full.max(3)], &look, &spectral);
        by_size.push(SpeedRow {
            size,
            path: "table 128".into(),
            build_ms,
            frames: frames_table,
            fps: fps_table,
            max_abs_err: Some(err),
        });
        by_size.push(SpeedRow {
            size,
            path: "full".into(),
            build_ms: 0.0,
            frames: frames_full,
            fps: fps_full,
            max_abs_err: None,
        });
        if size == 128 {
            for n in [16usize, 32, 64, 128, 256, 512] {
                let t0 = Instant::now();
                let t = RgbTable::build(&spectral, n, m, b)?;
                let build_ms = t0.elapsed().as_secs_f64() * 1e3;
                let look = |m: f64, b: f64| t.rgb(m, b);
                let frames = if quick { 30 } else { 150 };
                let t0 = Instant::now();
                for k in 0..frames {
                    sink += plan.frame(k, &look).0[0];
                }
                let fps = frames as f64 / t0.elapsed().as_secs_f64();
                std::hint::black_box(sink);
                let err = max_err(&source, &scale[..3], &look, &spectral);
                by_table.push(SpeedRow {
                    size,
                    path: format!("table {n}"),
                    build_ms,
                    frames,
                    fps,
                    max_abs_err: Some(err),
                });
            }
        }
    }
    Ok((by_size, by_table))
}

pub fn speed_markdown(rows: &[SpeedRow]) -> String {
    let mut s = String::from(
        "| size | path | build ms | frames timed | frames/s (1 thread) | max abs err vs full (linear) |\n|---|---|---|---|---|---|\n",
    );
    for r in rows {
        s += &format!(
            "| {} | {} | {:.1} | {} | {:.2} | {} |\n",
            r.size,
            r.path,
            r.build_ms,
            r.frames,
            r.fps,
            r.max_abs_err
                .map(|e| format!("{e:.1e}"))
                .unwrap_or_else(|| "—".into())
        );
    }
    s
}

#[derive(Debug, Clone, Serialize)]
pub struct PulseRow {
    pub case: String,
    pub skin_type: String,
    pub group: String,
    pub ppg: String,
    pub scene: String,
    pub method: Method,
    pub hr_mae_bpm: f64,
    pub hr_rmse_bpm: f64,
    pub waveform_r: Option<f64>,
    pub snr_db: Option<f64>,
    pub clip_hr_bpm: Option<f64>,
    pub gt_clip_hr_bpm: Option<f64>,
    /// The skin's mean blue level in the frames, 0–255.
    pub mean_blue_255: f64,
    pub preset: Preset,
}

struct TempDir(PathBuf);
impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn run_job(
    job: &Job,
    case: &str,
    (skin, preset): (u8, Preset),
    scene_name: &str,
    rows: &mut Vec<PulseRow>,
) -> Result<()> {
    crate::video::synthesize::synthesize(job, true, crate::backend::Backend::Flex, false)?;
    let rgb = crate::video::trace::mean_rgb(&job.out, None)?;
    let mean_blue_255 = 255.0 * rgb.iter().map(|c| c[2]).sum::<f64>() / rgb.len() as f64;
    let gt = crate::video::ppg::PpgSource::Csv {
        path: job.out.join("ppg.csv"),
        rate_hz: None,
    }
    .at_rate(job.fps, rgb.len())?;
    let gt_bp = crate::video::pulse::bandpass(&gt, job.fps)?;
    let ppg_name = Path::new(&job.ppg)
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_else(|| job.ppg.clone());
    for m in METHODS {
        let r = crate::video::pulse::analyse(&rgb, job.fps, m, Some(&gt), HrEstimator::Harmonic)?;
        let met = r
            .metrics
            .ok_or_else(|| Error::Internal("metrics with a ground truth".into()))?;
        rows.push(PulseRow {
            case: case.into(),
            skin_type: FITZPATRICK_NAMES[skin as usize - 1].into(),
            group: fitzpatrick_group(skin).into(),
            ppg: ppg_name.clone(),
            scene: scene_name.into(),
            method: m,
            hr_mae_bpm: met.hr_mae_bpm,
            hr_rmse_bpm: met.hr_rmse_bpm,
            waveform_r: met.waveform_pearson_r,
            snr_db: met.snr_db_mean,
            clip_hr_bpm: r.clip_hr_bpm,
            gt_clip_hr_bpm: crate::video::pulse::heart_rate(&gt_bp, job.fps),
            mean_blue_255,
            preset,
        });
    }
    std::fs::remove_dir_all(&job.out).map_err(|e| Error::io(&job.out, e))?;
    Ok(())
}

/// Synthesize and recover: one simulated albedo per Fitzpatrick type (128 px, seed 2027), the
/// two shipped recordings, the `webcam` and `noise` scenes, a negative control (no modulation)
/// per type, and, with a checkpoint, the round trip through `decompose` (in the webcam scene and
/// in `video_fitted_camera`, the same effects recorded by the decomposition's fitted camera).
pub fn pulse_round_trip(
    quick: bool,
    checkpoint: Option<&Path>,
    preset: Preset,
) -> Result<Vec<PulseRow>> {
    let root = TempDir(
        std::env::temp_dir().join(format!("biofacenet-bench-pulse-{}", std::process::id())),
    );
    let size = if quick { 64 } else { 128 };
    let seconds = if quick { 40.0 } else { 70.0 };
    let sim_dir = root.0.join("sim");
    let mut sim_scene = Scene::default();
    sim_scene.spectral.preset = preset;
    let truths = crate::simulate::simulate(
        &sim_dir,
        &sim_scene,
        &crate::simulate::SimulateOptions {
            count: 6,
            size,
            seed: 2027,
            force: true,
            progress: false,
            layout: Default::default(),
        },
    )?;
    let data = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("data")
        .join("ppg");
    let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
    let recordings = ["heartpy_data2_117hz.csv", "heartpy_data3_100hz.csv"];
    let scenes: &[&str] = if quick {
        &["video_webcam"]
    } else {
        &["video_webcam", "video_noise"]
    };
    let mut rows = Vec::new();
    let job = |out: PathBuf, ppg: String, scene: &str, seed: u64, modulation: Modulation| Job {
        scene: Some(configs.join(format!("{scene}.toml"))),
        seed: Some(seed),
        seconds,
        modulation,
        ..Job::new(out, ppg)
    };
    // The preset's default depth (the truth's manifest names the preset).
    let depth = Modulation::DefaultDepth;
    for (i, t) in truths.iter().enumerate() {
        for scene in scenes {
            for rec in recordings {
                let mut j = job(
                    root.0.join("v"),
                    data.join(rec).display().to_string(),
                    scene,
                    i as u64,
                    depth,
                );
                j.truth = Some(sim_dir.join(&t.id));
                run_job(&j, "pulse", (t.skin_type, preset), scene, &mut rows)?;
            }
        }
        let mut j = job(
            root.0.join("v"),
            data.join(recordings[0]).display().to_string(),
            scenes[0],
            i as u64,
            Modulation::None,
        );
        j.truth = Some(sim_dir.join(&t.id));
        run_job(
            &j,
            "negative control",
            (t.skin_type, preset),
            scenes[0],
            &mut rows,
        )?;
        // Through `decompose`: under the decomposition's light, recorded by a real sensor (the
        // webcam scene's default) and by the camera the decomposition fitted.
        let decomposed: &[&str] = if checkpoint.is_some() {
            &[scenes[0], "video_fitted_camera"]
        } else {
            &[]
        };
        for (scene, run) in decomposed
            .iter()
            .zip(std::iter::repeat(checkpoint).flatten())
        {
            let mut j = job(
                root.0.join("v"),
                data.join(recordings[0]).display().to_string(),
                scene,
                i as u64,
                depth,
            );
            j.albedo = Some(sim_dir.join("albedo").join(format!("{}.png", t.id)));
            j.checkpoint = Some(run.to_path_buf());
            j.size = Some(size);
            run_job(&j, "via decompose", (t.skin_type, preset), scene, &mut rows)?;
        }
    }
    Ok(rows)
}

/// Per (case, group, ppg, scene, method): mean MAE, mean |r|, mean SNR over the group's types.
pub fn pulse_markdown(rows: &[PulseRow]) -> String {
    let mut keys: Vec<(String, String, String, String, Method)> = Vec::new();
    for r in rows {
        let k = (
            r.case.clone(),
            r.scene.clone(),
            r.ppg.clone(),
            r.group.clone(),
            r.method,
        );
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    let mut s = String::from(
        "| preset | case | scene | PPG | group | method | HR MAE (BPM) | max MAE in group | mean \\|r\\| | mean SNR (dB) | lowest mean blue (/255) |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for k in keys {
        let sel: Vec<&PulseRow> = rows
            .iter()
            .filter(|r| {
                (
                    r.case.clone(),
                    r.scene.clone(),
                    r.ppg.clone(),
                    r.group.clone(),
                    r.method,
                ) == k
            })
            .collect();
        let n = sel.len() as f64;
        let mae = sel.iter().map(|r| r.hr_mae_bpm).sum::<f64>() / n;
        let max_mae = sel.iter().map(|r| r.hr_mae_bpm).fold(0.0, f64::max);
        let rr: Vec<f64> = sel
            .iter()
            .filter_map(|r| r.waveform_r.map(f64::abs))
            .collect();
        let snr: Vec<f64> = sel.iter().filter_map(|r| r.snr_db).collect();
        let avg = |v: &[f64]| {
            if v.is_empty() {
                "—".to_string()
            } else {
                format!("{:.2}", v.iter().sum::<f64>() / v.len() as f64)
            }
        };
        let blue = sel.iter().map(|r| r.mean_blue_255).fold(f64::MAX, f64::min);
        s += &format!(
            "| {:?} | {} | {} | {} | {} | {:?} | {:.2} | {:.2} | {} | {} | {:.1} |\n",
            sel[0].preset,
            k.0,
            k.1,
            k.2,
            k.3,
            k.4,
            mae,
            max_mae,
            avg(&rr),
            avg(&snr),
            blue
        );
    }
    s
}
