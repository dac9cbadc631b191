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
    /// fblood_t = fblood_ref · (1 + depth · p̃_t), p̃ = the PPG min–max normalised to [-1, 1].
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

/// The per-frame blood scale s_t from the PPG at the video rate.
pub fn blood_scale(p: &[f64], m: Modulation) -> Result<Vec<f64>> {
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
            let span = hi - lo;
            if span.is_nan() || span <= 1e-12 * (hi.abs() + lo.abs()).max(1e-300) {
                return Err(Error::invalid(
                    "ppg",
                    format!("a PPG that varies over the clip, got a constant {lo}"),
                ));
            }
            Ok(p.iter()
                .map(|v| 1.0 + depth * (2.0 * (v - lo) / span - 1.0))
                .collect())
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
        assert!(blood_scale(&[1.0, -0.5, 2.0], Modulation::Ratio).is_err());
        assert!(blood_scale(&[0.0, 1.0], Modulation::Ratio).is_err());
        let s = blood_scale(&[1.0, 2.0, 3.0], Modulation::Ratio).unwrap();
        assert!((s[1] - 1.0).abs() < 1e-12);
        assert!(blood_scale(&[2.0; 5], Modulation::Depth { depth: 0.1 }).is_err());
        let d = blood_scale(&[-1.0, 0.0, 3.0], Modulation::Depth { depth: 0.1 }).unwrap();
        assert!((d[0] - 0.9).abs() < 1e-12 && (d[2] - 1.1).abs() < 1e-12);
        assert!(blood_scale(&[0.0, 1.0], Modulation::Depth { depth: 1.5 }).is_err());
    }

    #[test]
    fn shard_parsing() {
        assert_eq!(parse_shard("1/4").unwrap(), (1, 4));
        for bad in ["4/4", "1", "a/2", "0/0"] {
            assert!(parse_shard(bad).is_err(), "{bad}");
        }
    }
}
