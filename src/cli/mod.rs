//! The command line: parses arguments and calls the library. Exit codes: 0 ok, 2 bad input,
//! 1 internal failure.

use std::path::{Path, PathBuf};

use clap::{Args, Parser, Subcommand};

use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::learn::config::TrainConfig;
use crate::physics::skin::Preset;
use crate::scene::Scene;
use crate::video::synthesize::plan::{Job, Manifest, Modulation, parse_shard};

mod dataset;
mod inspect;
pub use dataset::{DatasetArgs, RppgCmd};
use dataset::{dataset, rppg};
pub use inspect::InspectCmd;
use inspect::inspect_cmd;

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
#[allow(
    clippy::large_enum_variant,
    reason = "parsed once per process: boxing the arguments would save nothing that matters"
)]
pub enum Command {
    /// Print one piece of the physics as JSON.
    Inspect {
        #[command(subcommand)]
        what: InspectCmd,
    },
    /// Synthetic UV albedo maps with exact ground truth.
    Simulate(SimulateArgs),
    /// Train the encoder through the physics decoder (no --data: on the config's simulated set).
    Train(TrainArgs),
    /// Score a checkpoint against a simulated dataset's ground truth (JSON on stdout).
    Evaluate(EvaluateArgs),
    /// Decompose albedo image(s) into melanin / blood maps, light and camera.
    Decompose(DecomposeArgs),
    /// Export a run's best model to safetensors (PyTorch names and layout).
    Export(ExportArgs),
    /// A face video whose skin pulses with a PPG waveform (or a manifest of them).
    Synthesize(SynthesizeArgs),
    /// Many videos drawn from a config's distributions, in the UBFC-rPPG layout and our own.
    Dataset(DatasetArgs),
    /// rPPG networks (PhysNet): train on videos, evaluate on unseen ones.
    Rppg {
        #[command(subcommand)]
        what: RppgCmd,
    },
    /// Recover the pulse from a video (frames folder or .npy): HR, and metrics against a ground truth (JSON).
    Pulse(PulseArgs),
    /// Measure accuracy against time for the decoder's knobs.
    Bench(BenchArgs),
    /// A face photo unwrapped into the mesh's UV layout, its lighting removed (albedo, mask,
    /// SH estimate and pose), from its MediaPipe landmarks (`scripts/landmarks.py`).
    Unwrap(UnwrapArgs),
}

#[derive(Args, Debug)]
pub struct UnwrapArgs {
    /// The photo (PNG or JPEG, sRGB).
    #[arg(long)]
    pub image: PathBuf,
    /// Its 468 MediaPipe Face Mesh landmarks: CSV `index,x,y,z` in photo pixels.
    #[arg(long)]
    pub landmarks: PathBuf,
    #[arg(long)]
    pub out: PathBuf,
    /// The UV map's side in texels.
    #[arg(long, default_value_t = 256)]
    pub size: usize,
    /// Keep texels whose posed normal points at least this much toward the camera (z).
    #[arg(long, default_value_t = 0.3)]
    pub min_facing: f64,
    /// What the SH light is fitted to: `pigment` (the log RGB this face's own colour variation
    /// moves least), `model` (the log RGB the skin model's melanin and blood do not move) or `red`.
    #[arg(long, value_enum, default_value_t = crate::photo::unwrap::LightFit::Pigment)]
    pub light_fit: crate::photo::unwrap::LightFit,
    /// Whose normals shade the texels: `canonical` (the mesh's, posed) or `landmarks` (the face's own shape).
    #[arg(long, value_enum, default_value_t = crate::photo::unwrap::Normals::Canonical)]
    pub normals: crate::photo::unwrap::Normals,
    /// Drop texels darker than this share of the median skin luminance (hair, brows); 0: none.
    #[arg(long, default_value_t = 0.5)]
    pub min_luminance: f64,
    /// Drop texels within this many photo pixels of a texel not kept (the eyes, mouth, hair or
    /// background mix into the photo's pixels there); 0: none.
    #[arg(long, default_value_t = 0.0)]
    pub edge_px: f64,
    #[arg(long)]
    pub force: bool,
}

#[derive(Args, Debug)]
pub struct SimulateArgs {
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value_t = 100)]
    pub count: usize,
    #[arg(long, default_value_t = 64)]
    pub size: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Scene TOML (fixes light / camera / preset when it says so).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Replace an existing output folder.
    #[arg(long)]
    pub force: bool,
    /// Where the face lies in the UV map: `flat` (an ellipse filling it, the training sets'
    /// layout) or `mesh` (the face mesh's UV layout, for videos rendered on the mesh).
    #[arg(long, value_enum, default_value_t = crate::simulate::Layout::Flat)]
    pub layout: crate::simulate::Layout,
    /// Skin model (overrides the scene's): `paper` (the decoder's default), `bioface` or
    /// `layered` (colours calibrated to measured skin: the one for rPPG data).
    #[arg(long)]
    pub preset: Option<Preset>,
}

#[derive(Args, Debug)]
pub struct TrainArgs {
    /// Training config TOML (default: the embedded configs/default.toml; on --resume, the run's own).
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[arg(long)]
    pub data: Option<PathBuf>,
    #[arg(long, default_value = "runs/default")]
    pub out: PathBuf,
    /// Continue a stopped run from its last checkpoint.
    #[arg(long)]
    pub resume: bool,
    #[arg(long)]
    pub force: bool,
    /// Stop after this many epochs (the run can be resumed).
    #[arg(long)]
    pub stop_after: Option<usize>,
    /// Train under this scene TOML instead of the config's `[scene]` (e.g. a calibrated
    /// capture's fixed light and camera; the simulated set is then rendered under it too).
    #[arg(long)]
    pub scene: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct EvaluateArgs {
    /// A training run folder.
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// A simulated dataset (with truth/).
    #[arg(long)]
    pub data: PathBuf,
    /// Use the last checkpoint instead of the best one.
    #[arg(long)]
    pub last: bool,
    #[command(flatten)]
    pub decode: DecodeArgs,
}

#[derive(Args, Debug)]
pub struct DecomposeArgs {
    /// A training run folder.
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// An image file, or a folder of them (a simulated dataset's albedo/ is found).
    #[arg(long)]
    pub input: PathBuf,
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub decode: DecodeArgs,
    /// Rounds of the per-image exposure search (0: none; each round costs two more
    /// decompositions): for real textures, brighter or darker than the decoder's scale.
    #[arg(long)]
    pub exposure: Option<usize>,
    /// The final map steps' weight on each pixel's brightness against its chromaticity, in
    /// [0, 1] (default 1, the paper's L2; 0: a free grey shading per pixel, as BioFaceNet's
    /// photo scene has): for a photo's unwrapped albedo, whose shading the SH light did not
    /// all take out (`synthesize --photo` uses 0). The light and camera fit is unchanged.
    #[arg(long)]
    pub luminance_weight: Option<f64>,
    /// Weight of the camera prior ‖b‖² in the light and camera fit, against the image's
    /// squared colour error (the training loss's w_camera_prior / w_appearance is 0.1 for the
    /// default run). Default 0: the colour alone.
    #[arg(long)]
    pub camera_prior: Option<f64>,
}

/// How `evaluate` and `decompose` decode a run's predictions.
#[derive(Args, Debug)]
pub struct DecodeArgs {
    /// Per-pixel refinement steps (default: the run's `model.refine_steps`).
    #[arg(long)]
    pub refine: Option<usize>,
    /// Joint map + light + camera refinement steps (default: `model.refine_scene_steps`).
    #[arg(long)]
    pub refine_scene: Option<usize>,
    /// Decode under this scene TOML instead of the run's (e.g. a calibrated capture's fixed
    /// light and camera; the encoder's predictions for what it fixes are dropped).
    #[arg(long)]
    pub scene: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct ExportArgs {
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// Default: RUN/model.safetensors.
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long)]
    pub force: bool,
}

#[derive(Args, Debug)]
pub struct SynthesizeArgs {
    /// Output folder (frames/, ppg.csv, mask.png, meta.json).
    #[arg(long, required_unless_present = "manifest")]
    pub out: Option<PathBuf>,
    /// A CSV (`time_s,ppg`, or one column with --ppg-rate) or `synthetic:hr=72[,hrv=0.03,notch=0.4,resp=15,resp_depth=0.1,seed=0]`.
    #[arg(long, required_unless_present = "manifest")]
    pub ppg: Option<String>,
    /// Sample rate of a single-column PPG CSV, Hz.
    #[arg(long)]
    pub ppg_rate: Option<f64>,
    /// A simulated sample, SIM_DIR/ID (maps, light and camera from its ground truth).
    #[arg(long, conflicts_with_all = ["albedo", "checkpoint"])]
    pub truth: Option<PathBuf>,
    /// An albedo image, decomposed with --checkpoint.
    #[arg(long, requires = "checkpoint")]
    pub albedo: Option<PathBuf>,
    /// A training run folder (with --albedo or --photo).
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// A face photo, unwrapped with --landmarks, decomposed with --checkpoint, and rendered from its pose and light.
    #[arg(long, requires_all = ["landmarks", "checkpoint"], conflicts_with_all = ["truth", "albedo"])]
    pub photo: Option<PathBuf>,
    /// The photo's 468 MediaPipe landmarks (`index,x,y,z`, from scripts/landmarks.py).
    #[arg(long, requires = "photo")]
    pub landmarks: Option<PathBuf>,
    /// Exposure search rounds for the photo's decomposition (see `decompose --exposure`).
    #[arg(long, requires = "photo", default_value_t = crate::video::synthesize::photo::DEFAULT_EXPOSURE_ROUNDS)]
    pub exposure: usize,
    /// How the photo's albedo is decomposed: `paper` (default) fits the colour as it is with
    /// the paper's camera prior (`decompose --camera-prior 0.01`); `shading` fits the maps up
    /// to a per-pixel grey shading (`decompose --luminance-weight 0.01`); `colour` fits the
    /// colour as it is (the paper's L2 alone).
    #[arg(long, requires = "photo", value_enum, default_value_t = crate::video::synthesize::plan::PhotoFit::Paper)]
    pub photo_fit: crate::video::synthesize::plan::PhotoFit,
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    #[arg(long, default_value_t = 70.0)]
    pub seconds: f64,
    /// Scene TOML: fixed light / camera, and the `[video]` effects (noise, quantisation, intensity, motion).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Resample the maps to this many pixels a side.
    #[arg(long)]
    pub size: Option<usize>,
    /// `depth` (fblood·(1 + d·p̃), p̃ the PPG with its typical beat, the median over 2 s windows,
    /// spanning [-1, 1]), `ratio` (fblood·p/mean p, the paper's) or `none`.
    #[arg(long, default_value = "depth")]
    pub modulation: String,
    /// The depth d of `--modulation depth` (default: the skin model's, 0.05 for `paper` and
    /// `bioface`, 0.015 for `layered`, whose fblood is the pulsing reticular blood).
    #[arg(long)]
    pub depth: Option<f64>,
    /// Skin model (default: the simulated truth's, else the scene's).
    #[arg(long)]
    pub preset: Option<Preset>,
    /// PNG bit depth of the frames.
    #[arg(long, default_value_t = 8)]
    pub bits: u8,
    /// Also write video.npy (float32 T×H×W×3).
    #[arg(long)]
    pub npy: bool,
    /// Write no frame PNGs (with `--npy`: the frames only in video.npy)
    #[arg(long, requires = "npy", conflicts_with = "encode")]
    pub no_png: bool,
    /// Also write video.mkv: the frames as lossless FFV1 (needs ffmpeg on PATH).
    #[arg(long)]
    pub encode: bool,
    /// `auto`/`table`: RGB lookup table; `full`: spectral decode per pixel.
    #[arg(long, value_enum, default_value_t = crate::video::synthesize::plan::RenderPath::Auto)]
    pub path: crate::video::synthesize::plan::RenderPath,
    #[arg(long, default_value_t = 128)]
    pub table_size: usize,
    /// Re-tone the face to a Fitzpatrick type (I–VI): its melanin level moved into the type's
    /// range (its pattern kept, blood untouched; README, "Datasets").
    #[arg(long)]
    pub skin_type: Option<String>,
    /// Where in the type's melanin range the face lands, 0–1 (default 0.5).
    #[arg(long, requires = "skin_type")]
    pub skin_level: Option<f64>,
    /// A TOML manifest of `[[job]]` tables (fields as these flags) to run instead.
    #[arg(long, conflicts_with_all = ["out", "ppg", "truth", "albedo", "photo"])]
    pub manifest: Option<PathBuf>,
    /// With --manifest: run jobs whose index % N == I.
    #[arg(long, requires = "manifest")]
    pub shard: Option<String>,
    #[arg(long)]
    pub force: bool,
}

#[derive(Args, Debug)]
pub struct PulseArgs {
    #[arg(long)]
    pub video: PathBuf,
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    /// Skin mask PNG (default: mask.png beside the video, else non-black pixels).
    #[arg(long)]
    pub mask: Option<PathBuf>,
    /// Ground-truth PPG CSV (`time_s,ppg`, e.g. a synthesized video's ppg.csv): adds each
    /// method's HR and waveform scores and the pulse's colour signature (`signature`).
    #[arg(long)]
    pub gt: Option<PathBuf>,
    /// pos, chrom, green or all.
    #[arg(long, default_value = "all")]
    pub method: String,
    /// Include every 30 s window in the output.
    #[arg(long)]
    pub windows: bool,
    /// Heart rate from the spectrum: `harmonic` (max P(f) + P(2f)) or `peak`.
    #[arg(long, value_enum, default_value_t = crate::video::pulse::HrEstimator::Harmonic)]
    pub hr: crate::video::pulse::HrEstimator,
}

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Which benchmark: `lut` (table size vs analytic reflectance), `train` (step time per model
    /// size), `direct-fit` (per-pixel optimisation of one image's maps, no encoder), `video`
    /// (RGB table vs full spectral decode: error and frames/s), `pulse` (synthesize → rPPG
    /// per Fitzpatrick group and recording, with a negative control) or `curves` (a run's
    /// validation r against steps and wall time).
    #[arg(long)]
    pub only: Option<String>,
    /// Fewer repetitions.
    #[arg(long)]
    pub quick: bool,
    /// `pulse`: also round-trip each albedo through this trained run's `decompose`;
    /// `curves`: the run whose curves to draw.
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// Without --only (and with `curves`): where bench.csv, bench.json, bench.png and
    /// training.png (learning_curves.png) go.
    #[arg(long, default_value = "runs/bench")]
    pub out: PathBuf,
    #[arg(long)]
    pub force: bool,
    /// `pulse`: the skin model of its simulated albedos and videos.
    #[arg(long, default_value = "paper")]
    pub preset: Preset,
    /// `curves`: a second run to draw beside --checkpoint's.
    #[arg(long)]
    pub baseline: Option<PathBuf>,
}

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
        Command::Rppg { what } => rppg(what),
        Command::Pulse(a) => pulse(a),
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
    let modulation = match a.modulation.as_str() {
        "depth" => match a.depth {
            Some(depth) => Modulation::Depth { depth },
            None => Modulation::DefaultDepth,
        },
        "ratio" => Modulation::Ratio,
        "none" => Modulation::None,
        other => {
            return Err(Error::invalid(
                "--modulation",
                format!("depth, ratio or none, got `{other}`"),
            ));
        }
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
        exposure: a.photo.is_some().then_some(a.exposure),
        photo_fit: a.photo_fit,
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
        skin_type: a
            .skin_type
            .as_deref()
            .map(|t| crate::video::synthesize::retone::parse_skin_type(t, "--skin-type"))
            .transpose()?,
        skin_level: a.skin_level,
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

fn pulse(a: PulseArgs) -> Result<()> {
    use crate::video::pulse::{self, Method};
    let methods: Vec<Method> = match a.method.as_str() {
        "all" => pulse::METHODS.to_vec(),
        "pos" => vec![Method::Pos],
        "chrom" => vec![Method::Chrom],
        "green" => vec![Method::Green],
        other => {
            return Err(Error::invalid(
                "--method",
                format!("pos, chrom, green or all, got `{other}`"),
            ));
        }
    };
    let fps = a.fps;
    if !(fps.is_finite() && fps > 0.0) {
        return Err(Error::invalid(
            "--fps",
            format!("a positive frame rate, got {fps}"),
        ));
    }
    let rgb = crate::video::trace::mean_rgb(&a.video, a.mask.as_deref())?;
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
        let mut r = pulse::analyse(&rgb, fps, m, gt.as_deref(), a.hr)?;
        if !a.windows {
            r.windows.clear();
        }
        results.push(r);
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
        "methods": results, "versions": crate::io::versions(),
    }))
}

fn bench(a: BenchArgs, backend: Backend) -> Result<()> {
    crate::bench::run(
        &crate::bench::Request {
            only: a.only.as_deref().unwrap_or("all"),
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
        photo: a.image,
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
