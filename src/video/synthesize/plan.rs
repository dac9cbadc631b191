//! What a video job asks for: the job and manifest records (CLI flags or `[[job]]` tables),
//! the shard a worker takes, and the per-frame blood scale the PPG implies.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::physics::skin::Preset;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase", tag = "kind")]
pub enum Modulation {
    /// fblood_t = fblood_ref · p_t / mean(p): the paper's; p must be strictly positive.
    Ratio,
    /// fblood_t = fblood_ref · (1 + depth · p̃_t), p̃ = the PPG centred and scaled so its typical
    /// beat spans [-1, 1] (`typical_beat`).
    Depth { depth: f64 },
    /// `Depth` at the skin model's default depth (`default_depth`).
    #[serde(rename = "default_depth")]
    DefaultDepth,
    /// No modulation (a negative control).
    None,
}

/// The default depth of the affine presets (`paper`, `bioface`): their fblood is all the
/// dermis's blood.
pub const DEFAULT_DEPTH: f64 = 0.05;
/// The default depth of `layered`: its fblood is the reticular (arteriolar) blood, and ±1.5 %
/// of it puts green AC/DC in real skin's 0.1–0.5 % (`bench --only fidelity`).
pub const DEFAULT_DEPTH_LAYERED: f64 = 0.015;

/// The default modulation depth for a skin model.
pub fn default_depth(preset: Preset) -> f64 {
    match preset {
        Preset::Layered => DEFAULT_DEPTH_LAYERED,
        Preset::Paper | Preset::Bioface => DEFAULT_DEPTH,
    }
}

impl Modulation {
    /// `DefaultDepth` made concrete for a skin model.
    pub fn resolve(self, preset: Preset) -> Self {
        match self {
            Modulation::DefaultDepth => Modulation::Depth {
                depth: default_depth(preset),
            },
            other => other,
        }
    }
}

/// The window over which `depth` measures a beat: at least one beat at 30 BPM and above.
pub const BEAT_WINDOW_S: f64 = 2.0;

/// The PPG's typical beat, for `depth`: the median peak-to-peak over consecutive
/// `BEAT_WINDOW_S` windows (one window for a shorter clip) and the median of their mid-ranges.
/// Returns (centre, half the peak-to-peak). For a clean periodic PPG every window holds one
/// whole beat and this is the clip's min–max; an artefact (a motion spike, a clipped stretch)
/// no longer shrinks every other beat, as a min–max over the clip would (heartpy_data2's first
/// 70 s at 30 fps: min–max 405, typical beat 172).
pub fn typical_beat(p: &[f64], fps: f64) -> (f64, f64) {
    let w = ((BEAT_WINDOW_S * fps).round() as usize).clamp(1, p.len().max(1));
    let n = (p.len() / w).max(1);
    let (mut spans, mut mids): (Vec<f64>, Vec<f64>) = (0..n)
        .map(|k| {
            let end = if k + 1 == n { p.len() } else { (k + 1) * w };
            let (lo, hi) = p[k * w..end]
                .iter()
                .fold((f64::MAX, f64::MIN), |(l, h), v| (l.min(*v), h.max(*v)));
            (hi - lo, 0.5 * (hi + lo))
        })
        .unzip();
    (median(&mut mids), 0.5 * median(&mut spans))
}

/// The median of `v` (sorted in place; NaN for none).
pub fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The per-frame blood scale s_t from the PPG at the video rate `fps`.
pub fn blood_scale(p: &[f64], fps: f64, m: Modulation) -> Result<Vec<f64>> {
    let (lo, hi) = p
        .iter()
        .fold((f64::MAX, f64::MIN), |(l, h), v| (l.min(*v), h.max(*v)));
    match m {
        Modulation::None => Ok(vec![1.0; p.len()]),
        Modulation::Ratio => {
            let mean = p.iter().sum::<f64>() / p.len() as f64;
            if !(lo > 0.0 && lo > 1e-6 * hi.abs()) {
                return Err(Error::invalid(
                    "--modulation ratio",
                    format!(
                        "a strictly positive PPG (ratio divides by it), got a minimum of {lo:.6} over the clip; use --modulation depth"
                    ),
                ));
            }
            Ok(p.iter().map(|v| v / mean).collect())
        }
        Modulation::Depth { .. } | Modulation::DefaultDepth => {
            // (`DefaultDepth` unresolved: the affine presets' depth.)
            let depth = match m {
                Modulation::Depth { depth } => depth,
                _ => DEFAULT_DEPTH,
            };
            if !(depth.is_finite() && (0.0..1.0).contains(&depth)) {
                return Err(Error::invalid(
                    "--depth",
                    format!("a depth in [0, 1), got {depth}"),
                ));
            }
            let (centre, half) = typical_beat(p, fps);
            if half.is_nan() || half <= 1e-12 * (hi.abs() + lo.abs()).max(1e-300) {
                return Err(Error::invalid(
                    "ppg",
                    format!(
                        "a PPG that varies over its beats: its typical peak-to-peak over {BEAT_WINDOW_S} s windows is {:.3e} (range {lo} to {hi})",
                        2.0 * half
                    ),
                ));
            }
            let scale: Vec<f64> = p
                .iter()
                .map(|v| 1.0 + depth * (v - centre) / half)
                .collect();
            let least = scale.iter().copied().fold(f64::MAX, f64::min);
            if least.is_nan() || least <= 0.0 {
                return Err(Error::invalid(
                    "--depth",
                    format!(
                        "a depth whose blood stays positive: the PPG's lowest point is {:.2} typical half-beats below its centre, so depth {depth} takes the blood to {least:.3}×; lower --depth or clean the PPG",
                        (centre - lo) / half
                    ),
                ));
            }
            Ok(scale)
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum RenderPath {
    /// The RGB table when light and camera are fixed (always, in `synthesize`).
    Auto,
    Table,
    Full,
}

/// One video to make.
/// How `synthesize --photo` decomposes the photo's unwrapped albedo.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum PhotoFit {
    /// The paper's objective: the colour as it is (L2) plus its camera prior ‖b‖² on the light
    /// and camera fit (`Decomposer::paper_photo_fit`).
    #[default]
    Paper,
    /// Up to a free per-pixel grey shading (`Decomposer::photo_fit`).
    Shading,
    /// The colour as it is (the paper's L2), no camera prior.
    Colour,
}

/// What a `synthesize --photo` video is made of.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum PhotoVideo {
    /// The photo's own pixels warped by the head motion through the fitted mesh, the skin's
    /// colour moved by the pulse (`synthesize::anchor`).
    #[default]
    Anchored,
    /// The decomposed albedo rendered on the mesh (a face on the scene's background).
    Render,
}

/// At what size a photo's maps are made.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum MapsAt {
    /// The unwrapped albedo's own size: each texel refitted under the run-size decomposition's
    /// light, camera and exposure (`synthesize::fullres`). Finer, but a texel's leftover
    /// shading or specular highlight becomes pigment (docs/photos.md).
    Albedo,
    /// The trained run's size (64² by default), upsampled where the video needs more.
    #[default]
    Run,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Job {
    pub out: PathBuf,
    /// A CSV path or `synthetic:hr=72,...`.
    pub ppg: String,
    #[serde(default)]
    pub ppg_rate: Option<f64>,
    #[serde(default)]
    pub truth: Option<PathBuf>,
    #[serde(default)]
    pub albedo: Option<PathBuf>,
    #[serde(default)]
    pub checkpoint: Option<PathBuf>,
    /// A face photo (with `landmarks` and `checkpoint`): unwrapped, decomposed and rendered
    /// from its own pose and light.
    #[serde(default)]
    pub photo: Option<PathBuf>,
    #[serde(default)]
    pub landmarks: Option<PathBuf>,
    /// Exposure search rounds for a photo's decomposition (default 4).
    #[serde(default)]
    pub exposure: Option<usize>,
    /// How a photo's albedo is decomposed.
    #[serde(default)]
    pub photo_fit: PhotoFit,
    /// What a photo's video is made of.
    #[serde(default)]
    pub photo_video: PhotoVideo,
    /// At what size a photo's (or a driving video's frame 0's) maps are made.
    #[serde(default)]
    pub maps_at: MapsAt,
    #[serde(default)]
    pub scene: Option<PathBuf>,
    #[serde(default)]
    pub seed: Option<u64>,
    #[serde(default = "default_fps")]
    pub fps: f64,
    #[serde(default = "default_seconds")]
    pub seconds: f64,
    #[serde(default)]
    pub size: Option<usize>,
    #[serde(default = "default_modulation")]
    pub modulation: Modulation,
    #[serde(default = "default_bits")]
    pub bits: u8,
    #[serde(default)]
    pub npy: bool,
    /// Write no frame PNGs (nor per-frame masks): the frames only in `video.npy`.
    #[serde(default)]
    pub no_png: bool,
    /// Also write `video.mkv` (lossless FFV1, through ffmpeg).
    #[serde(default)]
    pub encode: bool,
    #[serde(default = "default_path")]
    pub path: RenderPath,
    #[serde(default = "default_table")]
    pub table_size: usize,
    /// Skin model (default: a simulated truth's, else the scene's).
    #[serde(default)]
    pub preset: Option<Preset>,
    /// Re-tone the face to this Fitzpatrick type 1..=6 (`retone`): its melanin level moved
    /// into the type's range, its pattern kept, its blood untouched.
    #[serde(default)]
    pub skin_type: Option<u8>,
    /// Where in the type's melanin range the level lands, 0..=1 (default 0.5, the middle).
    #[serde(default)]
    pub skin_level: Option<f64>,
    /// A real video to drive (with `landmarks` a folder of per-frame CSVs and `checkpoint`):
    /// its frames are the base, its own pulse removed from the skin and this job's PPG added.
    #[serde(default)]
    pub video: Option<PathBuf>,
    /// Also write each frame's 468 mesh landmarks (`landmarks/frame_NNNNN.csv`, as
    /// `scripts/landmarks.py` writes them) for a face video.
    #[serde(default)]
    pub write_landmarks: bool,
}

impl Job {
    /// A job writing `out` from the PPG `ppg`, every other field at its default (the manifest's
    /// and the CLI's): no source yet, 30 fps, 70 s, depth modulation, 8-bit PNG frames, the
    /// table path.
    pub fn new(out: PathBuf, ppg: String) -> Self {
        Self {
            out,
            ppg,
            ppg_rate: None,
            truth: None,
            albedo: None,
            checkpoint: None,
            photo: None,
            landmarks: None,
            exposure: None,
            photo_fit: PhotoFit::default(),
            photo_video: PhotoVideo::default(),
            maps_at: MapsAt::default(),
            scene: None,
            seed: None,
            fps: default_fps(),
            seconds: default_seconds(),
            size: None,
            modulation: default_modulation(),
            bits: default_bits(),
            npy: false,
            no_png: false,
            encode: false,
            path: default_path(),
            table_size: default_table(),
            preset: None,
            skin_type: None,
            skin_level: None,
            video: None,
            write_landmarks: false,
        }
    }
}

fn default_fps() -> f64 {
    30.0
}
fn default_seconds() -> f64 {
    70.0
}
fn default_modulation() -> Modulation {
    Modulation::DefaultDepth
}
fn default_bits() -> u8 {
    8
}
fn default_path() -> RenderPath {
    RenderPath::Auto
}
fn default_table() -> usize {
    128
}

/// A manifest of jobs (`[[job]]` tables); relative paths are resolved against its folder.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    pub job: Vec<Job>,
}

impl Manifest {
    pub fn load(path: &Path) -> Result<Vec<Job>> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let m: Manifest = toml::from_str(&text).map_err(|e| Error::Config {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let base = path.parent().unwrap_or(Path::new("."));
        let fix = |p: &Path| {
            if p.is_absolute() {
                p.to_path_buf()
            } else {
                base.join(p)
            }
        };
        Ok(m.job
            .into_iter()
            .enumerate()
            .map(|(i, mut j)| {
                j.out = fix(&j.out);
                j.truth = j.truth.as_deref().map(fix);
                j.albedo = j.albedo.as_deref().map(fix);
                j.checkpoint = j.checkpoint.as_deref().map(fix);
                j.photo = j.photo.as_deref().map(fix);
                j.landmarks = j.landmarks.as_deref().map(fix);
                j.scene = j.scene.as_deref().map(fix);
                if !j.ppg.starts_with("synthetic") {
                    j.ppg = fix(Path::new(&j.ppg)).display().to_string();
                }
                // Deterministic per job: its own seed, or the job's index.
                j.seed = Some(j.seed.unwrap_or(i as u64));
                j
            })
            .collect())
    }
}

/// `I/N`: this worker takes jobs with index % N == I.
pub fn parse_shard(s: &str) -> Result<(usize, usize)> {
    let bad = || Error::invalid("--shard", format!("I/N with 0 ≤ I < N, got `{s}`"));
    let (i, n) = s.split_once('/').ok_or_else(bad)?;
    let (i, n): (usize, usize) = (
        i.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if n == 0 || i >= n {
        return Err(bad());
    }
    Ok((i, n))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ratio_needs_a_positive_signal_and_depth_a_varying_one() {
        assert!(blood_scale(&[1.0, -0.5, 2.0], 30.0, Modulation::Ratio).is_err());
        assert!(blood_scale(&[0.0, 1.0], 30.0, Modulation::Ratio).is_err());
        let s = blood_scale(&[1.0, 2.0, 3.0], 30.0, Modulation::Ratio).unwrap();
        assert!((s[1] - 1.0).abs() < 1e-12);
        let depth = |d| Modulation::Depth { depth: d };
        assert!(blood_scale(&[2.0; 5], 30.0, depth(0.1)).is_err());
        // A clip shorter than one window: its min–max.
        let d = blood_scale(&[-1.0, 0.0, 3.0], 30.0, depth(0.1)).unwrap();
        assert!((d[0] - 0.9).abs() < 1e-12 && (d[2] - 1.1).abs() < 1e-12);
        assert!(blood_scale(&[0.0, 1.0], 30.0, depth(1.5)).is_err());
        for s in [
            &d[..],
            &blood_scale(&[1.0, 2.0, 3.0], 30.0, Modulation::Ratio).unwrap(),
        ] {
            assert!(s.iter().all(|v| v.is_finite() && *v > 0.0));
        }
    }

    #[test]
    fn depth_scales_the_typical_beat_and_an_artefact_does_not_shrink_it() {
        // 20 s of a 1.2 Hz beat at 30 fps, amplitude 1 around 5.
        let fps = 30.0;
        let clean: Vec<f64> = (0..600)
            .map(|i| 5.0 + (2.0 * std::f64::consts::PI * 1.2 * i as f64 / fps).sin())
            .collect();
        let s = blood_scale(&clean, fps, Modulation::Depth { depth: 0.05 }).unwrap();
        let (lo, hi) = s
            .iter()
            .fold((9.0f64, 0.0f64), |(l, h), v| (l.min(*v), h.max(*v)));
        assert!(
            (lo - 0.95).abs() < 1e-3 && (hi - 1.05).abs() < 1e-3,
            "{lo} {hi}"
        );
        // One spike of 6 beat amplitudes: the other beats keep ±5 %, the spike goes to 1.3.
        let mut spiked = clean.clone();
        spiked[300] = 11.0;
        let t = blood_scale(&spiked, fps, Modulation::Depth { depth: 0.05 }).unwrap();
        for (i, (a, b)) in s.iter().zip(&t).enumerate() {
            if i != 300 {
                assert!((a - b).abs() < 2e-3, "frame {i}: {a} against {b}");
            }
        }
        assert!((t[300] - 1.3).abs() < 2e-3, "{}", t[300]);
        // A depth that would take the spike's opposite below zero is refused, naming --depth.
        let mut dip = clean;
        dip[300] = -30.0;
        let e = blood_scale(&dip, fps, Modulation::Depth { depth: 0.05 }).unwrap_err();
        assert!(e.to_string().contains("--depth"), "{e}");
    }

    #[test]
    fn shard_parsing() {
        assert_eq!(parse_shard("1/4").unwrap(), (1, 4));
        for bad in ["4/4", "1", "a/2", "0/0"] {
            assert!(parse_shard(bad).is_err(), "{bad}");
        }
    }
}

/// The PPG's HR over the whole clip, BPM, as `dataset` records a video's true mean HR (the
/// band-passed PPG's periodogram peak); None where it has none.
pub fn ppg_mean_hr_bpm(ppg: &[f64], fps: f64) -> Option<f64> {
    crate::video::pulse::bandpass(ppg, fps)
        .ok()
        .and_then(|b| crate::video::pulse::heart_rate(&b, fps))
}
