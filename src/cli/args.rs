//! The command line's arguments: every subcommand's flags, their help and examples, and the
//! fixed sets of values a flag takes (clap value enums, so that `--help` lists them and a wrong
//! one is refused before anything runs).

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

use super::{DatasetArgs, InspectCmd, RppgCmd};
use crate::backend::Backend;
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
#[allow(
    clippy::large_enum_variant,
    reason = "parsed once per process: boxing the arguments would save nothing that matters"
)]
pub enum Command {
    /// Print one piece of the physics as JSON.
    #[command(
        after_help = "Examples:\n  biofacenet inspect skin --fmel 0.05 --fblood 0.02\n  biofacenet inspect pixel --fmel 0.05 --fblood 0.02 --light d65 --name \"Canon 40D\""
    )]
    Inspect {
        #[command(subcommand)]
        what: InspectCmd,
    },
    /// Synthetic UV albedo maps with exact ground truth.
    #[command(
        after_help = "Examples:\n  biofacenet simulate --out sim --count 100 --size 64 --seed 7\n  biofacenet simulate --out sim6 --count 6 --size 128 --seed 7 --layout mesh --preset layered   # for videos"
    )]
    Simulate(SimulateArgs),
    /// Train the encoder through the physics decoder (no --data: on the config's simulated set).
    #[command(
        after_help = "Examples:\n  biofacenet train                                   # the embedded default config into runs/default\n  biofacenet train --config configs/layered.toml --out runs/layered\n  biofacenet train --out runs/layered --resume       # continue a stopped run"
    )]
    Train(TrainArgs),
    /// Score a checkpoint against a simulated dataset's ground truth (JSON on stdout).
    #[command(after_help = "Example:\n  biofacenet evaluate --checkpoint runs/default --data sim")]
    Evaluate(EvaluateArgs),
    /// Decompose albedo image(s) into melanin / blood maps, light and camera.
    #[command(
        after_help = "Examples:\n  biofacenet decompose --checkpoint runs/default --input sim --out maps          # a simulated set (its masks too)\n  biofacenet decompose --checkpoint runs/default --input uv/albedo.png --out maps --exposure 2 --luminance-weight 0"
    )]
    Decompose(DecomposeArgs),
    /// Export a run's best model to safetensors (PyTorch names and layout).
    #[command(
        after_help = "Example:\n  biofacenet export --checkpoint runs/default --out model.safetensors"
    )]
    Export(ExportArgs),
    /// A face video whose skin pulses with a PPG waveform (or a manifest of them).
    #[command(
        after_help = "Examples:\n  biofacenet synthesize --truth sim6/sim_00005 --ppg data/ppg/heartpy_data2_117hz.csv --scene configs/video_face.toml --out videos/vi --seconds 30\n  biofacenet synthesize --truth sim6/sim_00005 --ppg synthetic:hr=72 --out videos/iv --skin-type IV\n  biofacenet synthesize --photo data/samples/astronaut.png --landmarks data/samples/astronaut_landmarks.csv --checkpoint runs/default --ppg synthetic:hr=80 --scene configs/video_face.toml --out videos/photo"
    )]
    Synthesize(SynthesizeArgs),
    /// Many videos drawn from a config's distributions, in the UBFC-rPPG layout and our own.
    Dataset(DatasetArgs),
    /// rPPG networks (PhysNet): train on videos, evaluate on unseen ones.
    #[command(
        after_help = "Examples:\n  biofacenet rppg train --data datasets/train60 --out runs/rppg\n  biofacenet rppg evaluate --checkpoint runs/rppg --data datasets/test24 --baselines"
    )]
    Rppg {
        #[command(subcommand)]
        what: RppgCmd,
    },
    /// Recover the pulse from a video (frames folder or .npy): HR, and metrics against a ground truth (JSON).
    #[command(
        after_help = "Examples:\n  biofacenet pulse --video videos/vi --gt videos/vi/ppg.csv\n  biofacenet pulse --video videos/vi/video.npy --method pos --windows
  biofacenet pulse --video videos/vi --gt videos/vi/ppg.csv --method physnet --checkpoint runs/rppg_main/run"
    )]
    Pulse(PulseArgs),
    /// Measure accuracy against time for the decoder's knobs.
    #[command(
        after_help = "Examples:\n  biofacenet bench --only fidelity\n  biofacenet bench --only curves --checkpoint runs/default --out runs/bench"
    )]
    Bench(BenchArgs),
    /// A face photo unwrapped into the mesh's UV layout, its lighting removed (albedo, mask,
    /// SH estimate and pose), from its MediaPipe landmarks (`scripts/landmarks.py`).
    #[command(
        after_help = "Example:\n  biofacenet unwrap --photo data/samples/astronaut.png --landmarks data/samples/astronaut_landmarks.csv --out uv"
    )]
    Unwrap(UnwrapArgs),
}

#[derive(Args, Debug)]
pub struct UnwrapArgs {
    /// The photo (PNG or JPEG, sRGB); `--image` is its old name.
    #[arg(long, alias = "image")]
    pub photo: PathBuf,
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
    #[arg(long, value_enum)]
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
    /// The photo's 468 MediaPipe landmarks (`index,x,y,z`, from scripts/landmarks.py); with
    /// --video, a folder of one such CSV per frame (frame_NNNNN.csv, `scripts/landmarks.py --video`).
    #[arg(long)]
    pub landmarks: Option<PathBuf>,
    /// A real face video to drive (a frames folder, an AVI, an encoded file or a .npy), with
    /// --landmarks DIR and --checkpoint RUN: its frames are kept, its own pulse is taken out of
    /// the skin and --ppg put in (frame 0 decomposed as --photo is). --fps is the video's rate;
    /// its length sets the duration.
    #[arg(long, requires_all = ["landmarks", "checkpoint"], conflicts_with_all = ["truth", "albedo", "photo", "skin_type"])]
    pub video: Option<PathBuf>,
    /// Also write each frame's 468 mesh landmarks (landmarks/frame_NNNNN.csv, as
    /// scripts/landmarks.py writes them) for a face video: what --video reads.
    #[arg(long)]
    pub write_landmarks: bool,
    /// Exposure search rounds for the photo's decomposition (see `decompose --exposure`).
    #[arg(long, default_value_t = crate::video::synthesize::photo::DEFAULT_EXPOSURE_ROUNDS)]
    pub exposure: usize,
    /// How the photo's albedo is decomposed: `paper` (default) fits the colour as it is with
    /// the paper's camera prior (`decompose --camera-prior 0.01`); `shading` fits the maps up
    /// to a per-pixel grey shading (`decompose --luminance-weight 0.01`); `colour` fits the
    /// colour as it is (the paper's L2 alone).
    #[arg(long, value_enum, default_value_t = crate::video::synthesize::plan::PhotoFit::Paper)]
    pub photo_fit: crate::video::synthesize::plan::PhotoFit,
    /// What the photo's video is made of: `anchored` (default) keeps the photo's own pixels,
    /// moved by the head motion through the fitted mesh, and changes only the skin's colour by
    /// the pulse; `render` draws the decomposed albedo on the mesh in front of the scene's
    /// background.
    #[arg(long, requires = "photo", value_enum, default_value_t = crate::video::synthesize::plan::PhotoVideo::Anchored)]
    pub photo_video: crate::video::synthesize::plan::PhotoVideo,
    /// At what size the photo's maps are made (and a driving video's frame 0's): `run`
    /// (default), the trained run's size, upsampled; `albedo`, the unwrapped albedo's own, each
    /// texel refitted under the run-size decomposition's light, camera and exposure (finer; a
    /// texel's leftover highlight becomes pigment).
    #[arg(long, value_enum, default_value_t = crate::video::synthesize::plan::MapsAt::Run)]
    pub maps_at: crate::video::synthesize::plan::MapsAt,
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
    #[arg(long, value_enum, default_value_t = ModulationArg::Depth)]
    pub modulation: ModulationArg,
    /// The depth d of `--modulation depth` (default: the skin model's, 0.05 for `paper` and
    /// `bioface`, 0.015 for `layered`, whose fblood is the pulsing reticular blood).
    #[arg(long)]
    pub depth: Option<f64>,
    /// Skin model (default: the simulated truth's, else the scene's).
    #[arg(long, value_enum)]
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
    /// Re-tone the face to a Fitzpatrick type (I–VI, or 1–6): its melanin level moved into the
    /// type's range (its pattern kept, blood untouched; docs/datasets.md).
    #[arg(long, value_enum, ignore_case = true)]
    pub skin_type: Option<SkinType>,
    /// Where in the type's melanin range the face lands, 0–1 (default 0.5).
    #[arg(long, requires = "skin_type")]
    pub skin_level: Option<f64>,
    /// A TOML manifest of `[[job]]` tables (fields as these flags) to run instead.
    #[arg(long, conflicts_with_all = ["out", "ppg", "truth", "albedo", "photo", "video"])]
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
    /// The video's frame rate (default: a folder's meta.json `fps` or `vid.avi` header, an
    /// AVI file's header, else 30).
    #[arg(long)]
    pub fps: Option<f64>,
    /// Skin mask PNG (default: mask.png beside the video, else non-black pixels).
    #[arg(long)]
    pub mask: Option<PathBuf>,
    /// Ground-truth PPG CSV (`time_s,ppg`, e.g. a synthesized video's ppg.csv): adds each
    /// method's HR and waveform scores and the pulse's colour signature (`signature`).
    #[arg(long)]
    pub gt: Option<PathBuf>,
    /// Which rPPG method(s).
    #[arg(long, value_enum, default_value_t = PulseMethod::All)]
    pub method: PulseMethod,
    /// The network `--method physnet` / `prn` (and `all`) runs: a trained `rppg train` run, or
    /// rPPG-Toolbox's PhysNet weights (`.pth`, which you bring).
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// Include every 30 s window in the output.
    #[arg(long)]
    pub windows: bool,
    /// Heart rate from the spectrum: `harmonic` (max P(f) + P(2f)) or `peak`.
    #[arg(long, value_enum, default_value_t = crate::video::pulse::HrEstimator::Harmonic)]
    pub hr: crate::video::pulse::HrEstimator,
}

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Which benchmark (default: `all`, the decoder's knobs into bench.csv/json/png).
    #[arg(long, value_enum, default_value_t = BenchName::All)]
    pub only: BenchName,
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
    #[arg(long, value_enum, default_value_t = Preset::Paper)]
    pub preset: Preset,
    /// `curves`: a second run to draw beside --checkpoint's.
    #[arg(long)]
    pub baseline: Option<PathBuf>,
}

/// `synthesize --modulation`: how the PPG moves the blood.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ModulationArg {
    /// fblood·(1 + d·p̃) at depth `--depth` (default: the skin model's).
    Depth,
    /// fblood·p/mean p (the paper's).
    Ratio,
    /// No pulse (a negative control).
    None,
}

/// A Fitzpatrick skin type, I–VI (1–6 also accepted).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SkinType {
    #[value(name = "I", alias = "1")]
    I,
    #[value(name = "II", alias = "2")]
    Ii,
    #[value(name = "III", alias = "3")]
    Iii,
    #[value(name = "IV", alias = "4")]
    Iv,
    #[value(name = "V", alias = "5")]
    V,
    #[value(name = "VI", alias = "6")]
    Vi,
}

impl SkinType {
    /// 1–6.
    pub fn number(self) -> u8 {
        self as u8 + 1
    }
}

/// `pulse --method`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PulseMethod {
    Pos,
    Chrom,
    Green,
    /// A trained PhysNet (`--checkpoint`: a run or the toolbox's `.pth`).
    Physnet,
    /// A trained PRN (`--checkpoint`: a run trained with `model = "prn"`).
    Prn,
    /// POS, CHROM and GREEN, and the network in `--checkpoint` if given.
    All,
}

/// `bench --only`: one benchmark (docs/benchmarks.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum BenchName {
    /// Every decoder knob: bench.csv, bench.json, bench.png, training.png.
    All,
    /// The presets' colours against measured skin.
    Fidelity,
    /// Reflectance table size against the analytic model.
    Lut,
    /// Training step time per model size.
    Train,
    /// One encoder step, burn's operations against our kernels.
    EncoderStep,
    /// The encoder's operations one by one.
    EncoderOps,
    /// A PhysNet training step and its operations one by one (36², and 72² without --quick).
    RppgStep,
    /// Per-pixel optimisation of one image's maps (no encoder).
    DirectFit,
    /// RGB table against the full spectral decode: error and frames/s.
    Video,
    /// Synthesize → rPPG per Fitzpatrick group and recording, with a negative control.
    Pulse,
    /// Faces on the mesh → rPPG.
    FacePulse,
    /// A face clip's rendering speed, whole and per stage.
    FaceSpeed,
    /// The contact sheet of rendered faces.
    ContactSheet,
    /// A run's validation r against steps and wall time (`--checkpoint`).
    Curves,
}

impl BenchName {
    /// The name `--only` takes.
    pub fn name(self) -> String {
        self.to_possible_value()
            .map(|v| v.get_name().to_string())
            .unwrap_or_default()
    }
}

/// `rppg evaluate --split`: which of a dataset's videos.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Split {
    Test,
    Val,
    Train,
    /// Every video, whatever its split.
    All,
}

impl Split {
    pub fn name(self) -> &'static str {
        match self {
            Split::Test => "test",
            Split::Val => "val",
            Split::Train => "train",
            Split::All => "all",
        }
    }
}
