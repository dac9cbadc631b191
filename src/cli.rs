//! The command line: parses arguments and calls the library. Exit codes: 0 ok, 2 bad input,
//! 1 internal failure.

use std::path::PathBuf;

use clap::{Parser, Subcommand};

use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::inspect::{self, CameraChoice};
use crate::physics::skin::Preset;

#[derive(Parser, Debug)]
#[command(
    name = "biofacenet",
    version,
    about = "Biophysical face appearance: BioFaceNet decomposition and PPG-driven face video synthesis"
)]
pub struct Cli {
    /// Tensor backend.
    #[arg(long, global = true, value_enum, default_value_t = Backend::Flex)]
    pub backend: Backend,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Print one piece of the physics as JSON.
    Inspect {
        #[command(subcommand)]
        what: InspectCmd,
    },
    /// Synthetic UV albedo maps with exact ground truth.
    Simulate {
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = 100)]
        count: usize,
        #[arg(long, default_value_t = 64)]
        size: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Scene TOML (fixes light / camera / preset when it says so).
        #[arg(long)]
        scene: Option<PathBuf>,
        /// Replace an existing output folder.
        #[arg(long)]
        force: bool,
    },
    /// Train the encoder through the physics decoder (no --data: on the config's simulated set).
    Train {
        /// Training config TOML (default: the embedded configs/default.toml; on --resume, the run's own).
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long)]
        data: Option<PathBuf>,
        #[arg(long, default_value = "runs/default")]
        out: PathBuf,
        /// Continue a stopped run from its last checkpoint.
        #[arg(long)]
        resume: bool,
        #[arg(long)]
        force: bool,
        /// Stop after this many epochs (the run can be resumed).
        #[arg(long)]
        stop_after: Option<usize>,
    },
    /// Score a checkpoint against a simulated dataset's ground truth (JSON on stdout).
    Evaluate {
        /// A training run folder.
        #[arg(long)]
        checkpoint: PathBuf,
        /// A simulated dataset (with truth/).
        #[arg(long)]
        data: PathBuf,
        /// Use the last checkpoint instead of the best one.
        #[arg(long)]
        last: bool,
        /// Per-pixel refinement steps (default: the run's `model.refine_steps`).
        #[arg(long)]
        refine: Option<usize>,
        /// Joint map + light + camera refinement steps (default: `model.refine_scene_steps`).
        #[arg(long)]
        refine_scene: Option<usize>,
        /// Decode under this scene TOML instead of the run's (e.g. a fixed, calibrated light
        /// and camera; the encoder's predictions for what it fixes are dropped).
        #[arg(long)]
        scene: Option<PathBuf>,
    },
    /// Decompose albedo image(s) into melanin / blood maps, light and camera.
    Decompose {
        /// A training run folder.
        #[arg(long)]
        checkpoint: PathBuf,
        /// An image file, or a folder of them (a simulated dataset's albedo/ is found).
        #[arg(long)]
        input: PathBuf,
        #[arg(long)]
        out: PathBuf,
        #[arg(long)]
        force: bool,
        /// Per-pixel refinement steps (default: the run's `model.refine_steps`).
        #[arg(long)]
        refine: Option<usize>,
        /// Joint map + light + camera refinement steps (default: `model.refine_scene_steps`).
        #[arg(long)]
        refine_scene: Option<usize>,
    },
    /// Export a run's best model to safetensors (PyTorch names and layout).
    Export {
        #[arg(long)]
        checkpoint: PathBuf,
        /// Default: RUN/model.safetensors.
        #[arg(long)]
        out: Option<PathBuf>,
        #[arg(long)]
        force: bool,
    },
    /// A face video whose skin pulses with a PPG waveform (or a manifest of them).
    Synthesize {
        /// Output folder (frames/, ppg.csv, mask.png, meta.json).
        #[arg(long, required_unless_present = "manifest")]
        out: Option<PathBuf>,
        /// A CSV (`time_s,ppg`, or one column with --ppg-rate) or `synthetic:hr=72[,hrv=0.03,notch=0.4,resp=15,resp_depth=0.1,seed=0]`.
        #[arg(long, required_unless_present = "manifest")]
        ppg: Option<String>,
        /// Sample rate of a single-column PPG CSV, Hz.
        #[arg(long)]
        ppg_rate: Option<f64>,
        /// A simulated sample, SIM_DIR/ID (maps, light and camera from its ground truth).
        #[arg(long, conflicts_with_all = ["albedo", "checkpoint"])]
        truth: Option<PathBuf>,
        /// An albedo image, decomposed with --checkpoint.
        #[arg(long, requires = "checkpoint")]
        albedo: Option<PathBuf>,
        #[arg(long, requires = "albedo")]
        checkpoint: Option<PathBuf>,
        #[arg(long, default_value_t = 30.0)]
        fps: f64,
        #[arg(long, default_value_t = 70.0)]
        seconds: f64,
        /// Scene TOML: fixed light / camera, and the `[video]` effects (noise, quantisation, intensity, motion).
        #[arg(long)]
        scene: Option<PathBuf>,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Resample the maps to this many pixels a side.
        #[arg(long)]
        size: Option<usize>,
        /// `depth` (fblood·(1 + d·p̃), p̃ in [-1, 1]), `ratio` (fblood·p/mean p, the paper's) or `none`.
        #[arg(long, default_value = "depth")]
        modulation: String,
        /// The depth d of `--modulation depth`.
        #[arg(long, default_value_t = crate::video::DEFAULT_DEPTH)]
        depth: f64,
        /// PNG bit depth of the frames.
        #[arg(long, default_value_t = 8)]
        bits: u8,
        /// Also write video.npy (float32 T×H×W×3).
        #[arg(long)]
        npy: bool,
        /// `auto`/`table`: RGB lookup table; `full`: spectral decode per pixel.
        #[arg(long, value_enum, default_value_t = crate::video::RenderPath::Auto)]
        path: crate::video::RenderPath,
        #[arg(long, default_value_t = 128)]
        table_size: usize,
        /// A TOML manifest of `[[job]]` tables (fields as these flags) to run instead.
        #[arg(long, conflicts_with_all = ["out", "ppg", "truth", "albedo"])]
        manifest: Option<PathBuf>,
        /// With --manifest: run jobs whose index % N == I.
        #[arg(long, requires = "manifest")]
        shard: Option<String>,
        #[arg(long)]
        force: bool,
    },
    /// Recover the pulse from a video (frames folder or .npy): HR, and metrics against a ground truth (JSON).
    Pulse {
        #[arg(long)]
        video: PathBuf,
        #[arg(long, default_value_t = 30.0)]
        fps: f64,
        /// Skin mask PNG (default: mask.png beside the video, else non-black pixels).
        #[arg(long)]
        mask: Option<PathBuf>,
        /// Ground-truth PPG CSV (`time_s,ppg`, e.g. a synthesized video's ppg.csv).
        #[arg(long)]
        gt: Option<PathBuf>,
        /// pos, chrom, green or all.
        #[arg(long, default_value = "all")]
        method: String,
        /// Include every 30 s window in the output.
        #[arg(long)]
        windows: bool,
        /// Heart rate from the spectrum: `harmonic` (max P(f) + P(2f)) or `peak`.
        #[arg(long, value_enum, default_value_t = crate::pulse::HrEstimator::Harmonic)]
        hr: crate::pulse::HrEstimator,
    },
    /// Measure accuracy against time for the decoder's knobs.
    Bench {
        /// Which benchmark: `lut` (table size vs analytic reflectance), `train` (step time per model
        /// size), `direct-fit` (per-pixel optimisation of one image's maps, no encoder), `video`
        /// (RGB table vs full spectral decode: error and frames/s) or `pulse` (synthesize → rPPG
        /// per Fitzpatrick group and recording, with a negative control).
        #[arg(long)]
        only: Option<String>,
        /// Fewer repetitions.
        #[arg(long)]
        quick: bool,
        /// `pulse`: also round-trip each albedo through this trained run's `decompose`.
        #[arg(long)]
        checkpoint: Option<PathBuf>,
        /// Without --only: where bench.csv, bench.json, bench.png and training.png go.
        #[arg(long, default_value = "runs/bench")]
        out: PathBuf,
        #[arg(long)]
        force: bool,
    },
}

#[derive(Subcommand, Debug)]
pub enum InspectCmd {
    /// Skin reflectance spectrum R(λ) for fmel, fblood (analytic, f64).
    Skin {
        #[arg(long)]
        fmel: f64,
        #[arg(long)]
        fblood: f64,
        #[arg(long, default_value = "paper")]
        preset: Preset,
        /// Wavelength step, nm (divides 320).
        #[arg(long, default_value_t = 10)]
        step: u32,
    },
    /// Relative SPD of an illuminant (A and D: 100 at 560 nm; F as tabulated by CIE).
    Light {
        /// a, d, f1..f12.
        #[arg(long)]
        kind: String,
        /// CCT in K for --kind d (4000..25000).
        #[arg(long)]
        cct: Option<f64>,
        #[arg(long, default_value_t = 10)]
        step: u32,
    },
    /// Camera sensitivities as the decoder uses them and T (wb raw → XYZ, row-major).
    Camera {
        /// PCA weights `b1,b2` in [-3, 3].
        #[arg(
            long,
            conflicts_with = "name",
            required_unless_present = "name",
            allow_hyphen_values = true
        )]
        b: Option<String>,
        /// A database camera, e.g. "Canon 40D".
        #[arg(long)]
        name: Option<String>,
        #[arg(long, default_value_t = 10)]
        step: u32,
    },
    /// One pixel through the whole image formation.
    Pixel {
        #[arg(long)]
        fmel: f64,
        #[arg(long)]
        fblood: f64,
        /// d:6500, d65, a, f1..f12.
        #[arg(long)]
        light: String,
        #[arg(
            long,
            conflicts_with = "name",
            required_unless_present = "name",
            allow_hyphen_values = true
        )]
        b: Option<String>,
        #[arg(long)]
        name: Option<String>,
        #[arg(long, default_value = "paper")]
        preset: Preset,
        #[arg(long, default_value_t = 10)]
        step: u32,
    },
}

fn camera_choice(b: Option<String>, name: Option<String>) -> Result<CameraChoice> {
    match (b, name) {
        (Some(b), None) => CameraChoice::parse_b(&b),
        (None, Some(n)) => Ok(CameraChoice::Name(n)),
        _ => Err(Error::invalid("camera", "exactly one of --b or --name")),
    }
}

fn is_tty() -> bool {
    use std::io::IsTerminal;
    std::io::stderr().is_terminal()
}

fn print_json(v: &serde_json::Value) -> Result<()> {
    println!(
        "{}",
        serde_json::to_string_pretty(v).map_err(|e| Error::Internal(e.to_string()))?
    );
    Ok(())
}

/// Run a parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Inspect { what } => {
            let v = match what {
                InspectCmd::Skin {
                    fmel,
                    fblood,
                    preset,
                    step,
                } => inspect::skin(fmel, fblood, preset, step)?,
                InspectCmd::Light { kind, cct, step } => inspect::light(&kind, cct, step)?,
                InspectCmd::Camera { b, name, step } => {
                    inspect::camera(&camera_choice(b, name)?, step)?
                }
                InspectCmd::Pixel {
                    fmel,
                    fblood,
                    light,
                    b,
                    name,
                    preset,
                    step,
                } => inspect::pixel(fmel, fblood, &light, &camera_choice(b, name)?, preset, step)?,
            };
            print_json(&v)
        }
        Command::Simulate {
            out,
            count,
            size,
            seed,
            scene,
            force,
        } => {
            let scene = match scene {
                Some(p) => crate::scene::Scene::load(&p)?,
                None => crate::scene::Scene::default(),
            };
            let opts = crate::simulate::SimulateOptions {
                count,
                size,
                seed,
                force,
                progress: is_tty(),
            };
            let truths = crate::simulate::simulate(&out, &scene, &opts)?;
            eprintln!("wrote {} samples to {}", truths.len(), out.display());
            Ok(())
        }
        Command::Train {
            config,
            data,
            out,
            resume,
            force,
            stop_after,
        } => {
            let cfg = match (&config, resume) {
                (Some(path), _) => crate::train::TrainConfig::load(path)?,
                (None, true) => {
                    let path = out.join("config.toml");
                    if !path.is_file() {
                        return Err(Error::input(
                            &out,
                            "a run folder with config.toml to resume (none there: the run never started; run it with --config, or without --resume)",
                        ));
                    }
                    crate::train::TrainConfig::load(&path)?
                }
                (None, false) => crate::train::TrainConfig::embedded_default()?,
            };
            let opts = crate::train::TrainOptions {
                config: cfg,
                data,
                out: out.clone(),
                resume,
                force,
                backend: cli.backend,
                progress: is_tty(),
                stop_after,
            };
            let m = crate::train::train(&opts)?;
            print_json(
                &serde_json::json!({ "run": out.display().to_string(), "final_validation": m }),
            )
        }
        Command::Evaluate {
            checkpoint,
            data,
            last,
            refine,
            refine_scene,
            scene,
        } => {
            let opts = crate::evaluate::EvalOptions {
                last,
                refine,
                refine_scene,
                scene: scene
                    .as_deref()
                    .map(crate::scene::Scene::load)
                    .transpose()?,
            };
            let m = crate::evaluate::evaluate_run(&checkpoint, &data, &opts, cli.backend)?;
            print_json(&serde_json::to_value(m).map_err(|e| Error::Internal(e.to_string()))?)
        }
        Command::Decompose {
            checkpoint,
            input,
            out,
            force,
            refine,
            refine_scene,
        } => {
            let n = crate::decompose::decompose(
                &checkpoint,
                &input,
                &out,
                force,
                crate::decompose::RefineOverride {
                    maps: refine,
                    scene: refine_scene,
                },
                cli.backend,
                is_tty(),
            )?;
            eprintln!("decomposed {n} image(s) into {}", out.display());
            Ok(())
        }
        Command::Export {
            checkpoint,
            out,
            force,
        } => {
            let out = out.unwrap_or_else(|| checkpoint.join("model.safetensors"));
            if out.exists() && !force {
                return Err(Error::invalid(
                    "out",
                    format!(
                        "a new file: {} exists (use --force to replace it)",
                        out.display()
                    ),
                ));
            }
            let paths = crate::train::RunPaths {
                root: checkpoint.clone(),
            };
            let cfg = crate::train::TrainConfig::load(&paths.config())?;
            let model =
                crate::train::load_model(&cfg, &paths.best_model(), &cli.backend.device()?)?;
            crate::export::export(&model, &cfg, &out)?;
            eprintln!("wrote {}", out.display());
            Ok(())
        }
        Command::Synthesize {
            out,
            ppg,
            ppg_rate,
            truth,
            albedo,
            checkpoint,
            fps,
            seconds,
            scene,
            seed,
            size,
            modulation,
            depth,
            bits,
            npy,
            path,
            table_size,
            manifest,
            shard,
            force,
        } => {
            let jobs = match manifest {
                Some(m) => {
                    let (i, n) = match shard {
                        Some(s) => crate::video::parse_shard(&s)?,
                        None => (0, 1),
                    };
                    crate::video::Manifest::load(&m)?
                        .into_iter()
                        .enumerate()
                        .filter(|(k, _)| k % n == i)
                        .map(|(_, j)| j)
                        .collect()
                }
                None => {
                    let modulation = match modulation.as_str() {
                        "depth" => crate::video::Modulation::Depth { depth },
                        "ratio" => crate::video::Modulation::Ratio,
                        "none" => crate::video::Modulation::None,
                        other => {
                            return Err(Error::invalid(
                                "--modulation",
                                format!("depth, ratio or none, got `{other}`"),
                            ));
                        }
                    };
                    vec![crate::video::Job {
                        out: out.ok_or_else(|| Error::invalid("--out", "an output folder"))?,
                        ppg: ppg.ok_or_else(|| Error::invalid("--ppg", "a PPG source"))?,
                        ppg_rate,
                        truth,
                        albedo,
                        checkpoint,
                        scene,
                        seed: Some(seed),
                        fps,
                        seconds,
                        size,
                        modulation,
                        bits,
                        npy,
                        path,
                        table_size,
                    }]
                }
            };
            for job in &jobs {
                let r = crate::video::synthesize(job, force, cli.backend, is_tty())?;
                print_json(&serde_json::to_value(&r).map_err(|e| Error::Internal(e.to_string()))?)?;
            }
            Ok(())
        }
        Command::Pulse {
            video,
            fps,
            mask,
            gt,
            method,
            windows,
            hr,
        } => {
            let methods: Vec<crate::pulse::Method> = match method.as_str() {
                "all" => crate::pulse::METHODS.to_vec(),
                "pos" => vec![crate::pulse::Method::Pos],
                "chrom" => vec![crate::pulse::Method::Chrom],
                "green" => vec![crate::pulse::Method::Green],
                other => {
                    return Err(Error::invalid(
                        "--method",
                        format!("pos, chrom, green or all, got `{other}`"),
                    ));
                }
            };
            if !(fps.is_finite() && fps > 0.0) {
                return Err(Error::invalid(
                    "--fps",
                    format!("a positive frame rate, got {fps}"),
                ));
            }
            let rgb = crate::video::mean_rgb(&video, mask.as_deref())?;
            let gt = match &gt {
                Some(p) => Some(
                    crate::ppg::PpgSource::Csv {
                        path: p.clone(),
                        rate_hz: None,
                    }
                    .at_rate(fps, rgb.len())?,
                ),
                None => None,
            };
            let mut results = Vec::new();
            for m in methods {
                let mut r = crate::pulse::analyse(&rgb, fps, m, gt.as_deref(), hr)?;
                if !windows {
                    r.windows.clear();
                }
                results.push(r);
            }
            print_json(&serde_json::json!({
                "video": video.display().to_string(), "frames": rgb.len(), "fps": fps,
                "band_hz": crate::pulse::BAND_HZ, "hr_window_s": crate::pulse::HR_WINDOW_S, "hr_stride_s": crate::pulse::HR_STRIDE_S,
                "snr": "de Haan & Jeanne 2013 as in rPPG-Toolbox: power within ±0.1 Hz of the ground-truth HR and its 2nd harmonic over the rest of 0.6–3.3 Hz, dB",
                "methods": results, "versions": crate::io::versions(),
            }))
        }
        Command::Bench {
            only,
            quick,
            checkpoint,
            out,
            force,
        } => match only.as_deref().unwrap_or("all") {
            "all" => {
                let s = crate::bench_all::run(quick, &out, force)?;
                print!("{}", crate::bench_all::markdown(&s));
                eprintln!(
                    "wrote bench.csv, bench.json, bench.png, training.png to {}",
                    out.display()
                );
                Ok(())
            }
            "video" => {
                let (by_size, by_table) = crate::bench_video::video_speed(quick)?;
                print!(
                    "{}\n{}",
                    crate::bench_video::speed_markdown(&by_size),
                    crate::bench_video::speed_markdown(&by_table)
                );
                Ok(())
            }
            "pulse" => {
                let rows = crate::bench_video::pulse_round_trip(quick, checkpoint.as_deref())?;
                print!("{}", crate::bench_video::pulse_markdown(&rows));
                Ok(())
            }
            "lut" => {
                let rows = crate::bench::lut_vs_analytic(cli.backend, quick)?;
                print!("{}", crate::bench::lut_table_markdown(&rows));
                Ok(())
            }
            "encoder-step" => {
                let rows = crate::bench::encoder_steps(cli.backend, quick)?;
                print!("{}", crate::bench::steps_table_markdown(&rows));
                Ok(())
            }
            "train" => {
                let rows = crate::bench::train_steps(cli.backend, quick)?;
                print!("{}", crate::bench::steps_table_markdown(&rows));
                Ok(())
            }
            "direct-fit" => {
                println!(
                    "| step | SSE (one 64² image) | fmel r | fblood r | fblood MAE |\n|---|---|---|---|---|"
                );
                for (it, sse, rm, rb, mae) in
                    crate::bench::direct_fit(if quick { 300 } else { 600 })?
                {
                    println!("| {it} | {sse:.2e} | {rm:.4} | {rb:.4} | {mae:.5} |");
                }
                Ok(())
            }
            other => Err(Error::invalid(
                "only",
                format!(
                    "`all`, `lut`, `train`, `encoder-step`, `direct-fit`, `video` or `pulse`, got `{other}`"
                ),
            )),
        },
    }
}
