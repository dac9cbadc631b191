//! The command line: parses arguments and calls the library. Exit codes: 0 ok, 2 bad input,
//! 1 internal failure.

use std::path::Path;

use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::learn::config::TrainConfig;
use crate::scene::Scene;
use crate::video::synthesize::plan::{Job, Manifest, Modulation, parse_shard};

mod args;
mod dataset;
mod inspect;
pub use args::*;
pub use dataset::{DatasetArgs, RppgCmd};
use dataset::{dataset, rppg};
pub use inspect::InspectCmd;
use inspect::inspect_cmd;

fn is_tty() -> bool {
    use std::io::IsTerminal;
    std::io::stderr().is_terminal()
}

fn to_json(v: &impl serde::Serialize) -> Result<serde_json::Value> {
    serde_json::to_value(v).map_err(|e| Error::Internal(e.to_string()))
}

pub(crate) fn print_json(v: &serde_json::Value) -> Result<()> {
    println!(
        "{}",
        serde_json::to_string_pretty(v).map_err(|e| Error::Internal(e.to_string()))?
    );
    Ok(())
}

/// Run a parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    let backend = cli.backend;
    match cli.command {
        Command::Inspect { what } => inspect_cmd(what),
        Command::Simulate(a) => simulate(a),
        Command::Train(a) => train(a, backend),
        Command::Evaluate(a) => evaluate(a, backend),
        Command::Decompose(a) => decompose(a, backend),
        Command::Export(a) => export(a, backend),
        Command::Synthesize(a) => synthesize(a, backend),
        Command::Dataset(a) => dataset(a, backend),
        Command::Rppg { what } => rppg(what, backend),
        Command::Pulse(a) => pulse(a, backend),
        Command::Bench(a) => bench(a, backend),
        Command::Unwrap(a) => unwrap(a),
    }
}

fn simulate(a: SimulateArgs) -> Result<()> {
    let mut scene = match a.scene {
        Some(p) => Scene::load(&p)?,
        None => Scene::default(),
    };
    if let Some(p) = a.preset {
        scene.spectral.preset = p;
    }
    let opts = crate::simulate::SimulateOptions {
        count: a.count,
        size: a.size,
        seed: a.seed,
        force: a.force,
        progress: is_tty(),
        layout: a.layout,
    };
    let truths = crate::simulate::simulate(&a.out, &scene, &opts)?;
    eprintln!("wrote {} samples to {}", truths.len(), a.out.display());
    Ok(())
}

/// The config `train` runs: `--config`, the run's own on `--resume`, or the embedded default.
fn train_config(config: Option<&Path>, out: &Path, resume: bool) -> Result<TrainConfig> {
    match (config, resume) {
        (Some(path), _) => TrainConfig::load(path),
        (None, true) => {
            let path = out.join("config.toml");
            if !path.is_file() {
                return Err(Error::input(
                    out,
                    "a run folder with config.toml to resume (none there: the run never started; run it with --config, or without --resume)",
                ));
            }
            TrainConfig::load(&path)
        }
        (None, false) => TrainConfig::embedded_default(),
    }
}

fn train(a: TrainArgs, backend: Backend) -> Result<()> {
    let mut config = train_config(a.config.as_deref(), &a.out, a.resume)?;
    if let Some(p) = &a.scene {
        config.scene = Scene::load(p)?;
    }
    let opts = crate::learn::train::TrainOptions {
        config,
        data: a.data,
        out: a.out.clone(),
        resume: a.resume,
        force: a.force,
        backend,
        progress: is_tty(),
        stop_after: a.stop_after,
    };
    let m = crate::learn::train::train(&opts)?;
    print_json(&serde_json::json!({ "run": a.out.display().to_string(), "final_validation": m }))
}

fn evaluate(a: EvaluateArgs, backend: Backend) -> Result<()> {
    let d = a.decode;
    let opts = crate::learn::evaluate::EvalOptions {
        last: a.last,
        refine: d.refine,
        refine_scene: d.refine_scene,
        scene: d.scene.as_deref().map(Scene::load).transpose()?,
    };
    let m = crate::learn::evaluate::evaluate_run(&a.checkpoint, &a.data, &opts, backend)?;
    print_json(&to_json(&m)?)
}

fn decompose(a: DecomposeArgs, backend: Backend) -> Result<()> {
    let n = crate::learn::decompose::decompose(
        &a.checkpoint,
        &a.input,
        &a.out,
        a.force,
        crate::learn::decompose::Overrides {
            maps: a.decode.refine,
            scene_steps: a.decode.refine_scene,
            scene: a.decode.scene.as_deref().map(Scene::load).transpose()?,
            exposure_rounds: a.exposure,
            luminance_weight: a.luminance_weight,
            camera_prior: a.camera_prior,
        },
        backend,
        is_tty(),
    )?;
    eprintln!("decomposed {n} image(s) into {}", a.out.display());
    Ok(())
}

fn export(a: ExportArgs, backend: Backend) -> Result<()> {
    let out = a
        .out
        .unwrap_or_else(|| a.checkpoint.join("model.safetensors"));
    crate::learn::export::export_run(&a.checkpoint, &out, a.force, &backend.device()?)?;
    eprintln!("wrote {}", out.display());
    Ok(())
}

/// The jobs `synthesize` runs: this shard of `--manifest`, or the one the flags describe.
fn synthesize_jobs(a: SynthesizeArgs) -> Result<Vec<Job>> {
    if let Some(m) = a.manifest {
        let (i, n) = match a.shard {
            Some(s) => parse_shard(&s)?,
            None => (0, 1),
        };
        return Ok(Manifest::load(&m)?
            .into_iter()
            .enumerate()
            .filter(|(k, _)| k % n == i)
            .map(|(_, j)| j)
            .collect());
    }
    if a.landmarks.is_some() && a.photo.is_none() && a.video.is_none() {
        return Err(Error::invalid(
            "--landmarks",
            "with --photo (a CSV) or --video (a folder of CSVs)",
        ));
    }
    let modulation = match a.modulation {
        ModulationArg::Depth => match a.depth {
            Some(depth) => Modulation::Depth { depth },
            None => Modulation::DefaultDepth,
        },
        ModulationArg::Ratio => Modulation::Ratio,
        ModulationArg::None => Modulation::None,
    };
    Ok(vec![Job {
        out: a
            .out
            .ok_or_else(|| Error::invalid("--out", "an output folder"))?,
        ppg: a
            .ppg
            .ok_or_else(|| Error::invalid("--ppg", "a PPG source"))?,
        ppg_rate: a.ppg_rate,
        truth: a.truth,
        albedo: a.albedo,
        checkpoint: a.checkpoint,
        exposure: (a.photo.is_some() || a.video.is_some()).then_some(a.exposure),
        photo_fit: a.photo_fit,
        photo_video: a.photo_video,
        maps_at: a.maps_at,
        photo: a.photo,
        landmarks: a.landmarks,
        scene: a.scene,
        seed: Some(a.seed),
        fps: a.fps,
        seconds: a.seconds,
        size: a.size,
        modulation,
        bits: a.bits,
        npy: a.npy,
        no_png: a.no_png,
        encode: a.encode,
        path: a.path,
        table_size: a.table_size,
        preset: a.preset,
        skin_type: a.skin_type.map(SkinType::number),
        skin_level: a.skin_level,
        video: a.video,
        write_landmarks: a.write_landmarks,
    }])
}

fn synthesize(a: SynthesizeArgs, backend: Backend) -> Result<()> {
    let force = a.force;
    for job in &synthesize_jobs(a)? {
        let r = crate::video::synthesize::synthesize(job, force, backend, is_tty())?;
        print_json(&to_json(&r)?)?;
    }
    Ok(())
}

fn pulse(a: PulseArgs, backend: Backend) -> Result<()> {
    use crate::video::pulse::{self, Method};
    let methods: Vec<Method> = match a.method {
        PulseMethod::All => pulse::METHODS.to_vec(),
        PulseMethod::Pos => vec![Method::Pos],
        PulseMethod::Chrom => vec![Method::Chrom],
        PulseMethod::Green => vec![Method::Green],
        PulseMethod::Physnet | PulseMethod::Prn => vec![],
    };
    // A network is opened here and handed to `video::pulse` as a trait object.
    let network: Option<Box<dyn pulse::PulseNetwork>> = match (a.method, &a.checkpoint) {
        (PulseMethod::Physnet | PulseMethod::Prn | PulseMethod::All, Some(c)) => {
            let reader = crate::rppg::read::PhysNetReader::open(c, backend)?;
            let named = match a.method {
                PulseMethod::Physnet => Some(crate::rppg::net::ModelKind::Physnet),
                PulseMethod::Prn => Some(crate::rppg::net::ModelKind::Prn),
                _ => None,
            };
            if let Some(k) = named.filter(|k| *k != reader.kind()) {
                return Err(Error::input(
                    c,
                    format!(
                        "a {} checkpoint for --method {}, got a {} run",
                        k.name(),
                        k.name(),
                        reader.kind().name()
                    ),
                ));
            }
            Some(Box::new(reader))
        }
        (PulseMethod::Physnet | PulseMethod::Prn, None) => {
            return Err(Error::invalid(
                "--checkpoint",
                "a trained rPPG run (or PhysNet .pth) for --method physnet or prn",
            ));
        }
        (_, Some(_)) => {
            return Err(Error::invalid(
                "--checkpoint",
                "no checkpoint unless --method is physnet, prn or all",
            ));
        }
        (_, None) => None,
    };
    let fps = a
        .fps
        .unwrap_or_else(|| crate::rppg::rate::source_fps(&a.video));
    if !(fps.is_finite() && fps > 0.0) {
        return Err(Error::invalid(
            "--fps",
            format!("a positive frame rate, got {fps}"),
        ));
    }
    let video = crate::video::trace::Frames::load(&a.video, a.mask.as_deref())?;
    let rgb = video.mean_rgb()?;
    let gt = match &a.gt {
        Some(p) => Some(
            crate::video::ppg::PpgSource::Csv {
                path: p.clone(),
                rate_hz: None,
            }
            .at_rate(fps, rgb.len())?,
        ),
        None => None,
    };
    let mut results = Vec::new();
    for m in methods {
        results.push(pulse::analyse(&rgb, fps, m, gt.as_deref(), a.hr)?);
    }
    if let Some(net) = &network {
        let trace = net.trace(&video, fps)?;
        results.push(pulse::analyse_trace(
            net.name(),
            &trace,
            fps,
            gt.as_deref(),
            a.hr,
        )?);
    }
    if !a.windows {
        results.iter_mut().for_each(|r| r.windows.clear());
    }
    let signature = match &gt {
        Some(g) => pulse::signature(&rgb, fps, g)?,
        None => None,
    };
    print_json(&serde_json::json!({
        "video": a.video.display().to_string(), "frames": rgb.len(), "fps": fps,
        "signature": signature, "signature_reference": pulse::DE_HAAN_SIGNATURE,
        "band_hz": pulse::BAND_HZ, "hr_window_s": pulse::HR_WINDOW_S, "hr_stride_s": pulse::HR_STRIDE_S,
        "snr": "de Haan & Jeanne 2013 as in rPPG-Toolbox: power within ±0.1 Hz of the ground-truth HR and its 2nd harmonic over the rest of 0.6–3.3 Hz, dB",
        "checkpoint": a.checkpoint, "methods": results, "versions": crate::io::versions(),
    }))
}

fn bench(a: BenchArgs, backend: Backend) -> Result<()> {
    crate::bench::run(
        &crate::bench::Request {
            only: &a.only.name(),
            quick: a.quick,
            checkpoint: a.checkpoint.as_deref(),
            baseline: a.baseline.as_deref(),
            out: &a.out,
            force: a.force,
            preset: a.preset,
        },
        backend,
    )
}

fn unwrap(a: UnwrapArgs) -> Result<()> {
    if !(a.edge_px.is_finite() && (0.0..=64.0).contains(&a.edge_px)) {
        return Err(Error::invalid(
            "--edge-px",
            format!("photo pixels in [0, 64], got {}", a.edge_px),
        ));
    }
    if !(a.min_luminance.is_finite() && (0.0..1.0).contains(&a.min_luminance)) {
        return Err(Error::invalid(
            "--min-luminance",
            format!("a share in [0, 1), got {}", a.min_luminance),
        ));
    }
    if !(a.min_facing.is_finite() && (0.0..1.0).contains(&a.min_facing)) {
        return Err(Error::invalid(
            "--min-facing",
            format!("a number in [0, 1), got {}", a.min_facing),
        ));
    }
    let job = crate::photo::UnwrapJob {
        photo: a.photo,
        landmarks: a.landmarks,
        out: a.out.clone(),
        options: crate::photo::unwrap::UnwrapOptions {
            size: a.size,
            min_facing: a.min_facing,
            fit: a.light_fit,
            normals: a.normals,
            min_luminance: a.min_luminance,
            edge_px: a.edge_px,
        },
        force: a.force,
    };
    let u = crate::photo::run(&job)?;
    print_json(&serde_json::json!({
        "out": a.out, "fit": to_json(&u.fit)?, "stats": to_json(&u.stats)?,
    }))
}
