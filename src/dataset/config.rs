//! `dataset --config FILE`: the distributions a dataset's videos are drawn from. Every table
//! refuses unknown fields; every value is checked here, before anything is written, and a bad
//! one names its field. Relative paths are resolved against the config's folder.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::physics::skin::Preset;

/// A closed range [lo, hi] drawn uniformly (lo = hi: a fixed value).
pub type Range = [f64; 2];

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetConfig {
    /// Every draw derives from it and the video's index.
    pub seed: u64,
    #[serde(default = "default_fps")]
    pub fps: f64,
    /// Each video's length.
    pub seconds: f64,
    /// Frame side in pixels.
    #[serde(default = "default_size")]
    pub size: usize,
    /// `ubfc` (rPPG-Toolbox's UBFC-rPPG layout) and/or `biofacenet` (`synthesize`'s folders).
    pub layouts: Vec<LayoutName>,
    /// Also write `video.npy` (float32 [T, H, W, 3]) in the `biofacenet` layout.
    #[serde(default)]
    pub npy: bool,
    /// The skin model simulated identities are made and rendered with (photos: their
    /// checkpoint's).
    #[serde(default = "default_preset")]
    pub preset: Preset,
    pub identities: Identities,
    pub skin: Skin,
    #[serde(default)]
    pub split: Split,
    pub ppg: Ppg,
    #[serde(default)]
    pub scene: SceneDraws,
    /// Lossy H.264 encoding of `vid.avi` (absent: lossless).
    #[serde(default)]
    pub encode: Option<Encode>,
}

fn default_fps() -> f64 {
    30.0
}
fn default_size() -> usize {
    128
}
fn default_preset() -> Preset {
    Preset::Layered
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LayoutName {
    Ubfc,
    Biofacenet,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct Identities {
    /// Simulated faces in the mesh UV layout.
    pub simulated: usize,
    /// A folder of face photos (`NAME.png` / `.jpg` with `NAME_landmarks.csv` from
    /// `scripts/landmarks.py`), unwrapped and decomposed once each with `--checkpoint`.
    pub photos: Option<PathBuf>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Skin {
    /// The Fitzpatrick types videos are rendered at (`I`..`VI`).
    pub types: Vec<String>,
    /// How many of them each identity is rendered at (consecutive videos cycle the types, so
    /// every type's count is within one of the others').
    #[serde(default = "one")]
    pub per_identity: usize,
}

fn one() -> usize {
    1
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Split {
    /// Shares of the identities (test: the rest). No identity spans two splits.
    pub train: f64,
    pub val: f64,
}

impl Default for Split {
    fn default() -> Self {
        Self {
            train: 0.7,
            val: 0.15,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct Ppg {
    /// A PPG recording (CSV `time_s,ppg`) or a folder of them, each video from a random start.
    pub recordings: Option<PathBuf>,
    /// Share of videos with a synthetic PPG (when recordings are given too; without
    /// recordings every PPG is synthetic, without `hr_bpm` none is).
    pub synthetic_share: Option<f64>,
    /// Synthetic heart rate and beat-to-beat variability ranges.
    pub hr_bpm: Option<Range>,
    pub hrv: Option<Range>,
}

/// Per-video scene draws. Absent fields keep `configs/video_face.toml`'s value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SceneDraws {
    /// `daylight` (a D-series CCT from `cct_k`), `a`, `d65`, `f1`..`f12`.
    pub illuminants: Vec<String>,
    pub cct_k: Range,
    /// Database camera names, or `["all"]`.
    pub cameras: Vec<String>,
    /// The directional share of the white SH light (the rest is ambient).
    pub sh_strength: Range,
    /// The light's direction: azimuth within ±this, elevation within ±half of it, degrees.
    pub sh_max_deg: f64,
    /// Intensity flicker amplitude and frequency (amplitude 0: none).
    pub flicker: Range,
    pub flicker_hz: Range,
    /// Locked auto-exposure: the metered linear luminance of frame 0.
    pub exposure_target: Range,
    /// Where the exposure meters: `frame` (centre-weighted, as a webcam; the default) or
    /// `skin` (every skin tone at the same brightness).
    pub meter: crate::scene::Meter,
    /// Sensor noise: electrons at full scale, read noise in electrons.
    pub full_well_e: Range,
    pub read_e: Range,
    /// Head motion: per-frame step and bound of the rotations, degrees.
    pub motion_step_deg: Range,
    pub motion_max_deg: Range,
    /// The head's velocity's correlation time in frames (`[render.motion] smooth_frames`; 0:
    /// the paper's walk, a fresh step each frame). Drawn only when the range's top is above 0.
    pub motion_smooth_frames: Range,
    /// Linear grey level behind the face.
    pub background: Range,
    /// The face's height as a share of the frame's (`[render] fill`): [0, 0], the default,
    /// draws nothing and keeps the renderer's 0.9 (the face filling the frame); a webcam
    /// films a face at about 0.4 (200 of UBFC-rPPG's 480 rows).
    pub fill: Range,
    /// The skin surface's highlights (`[render.specular]`): Fresnel reflectance at normal
    /// incidence (0: none; 0.028 is an index of 1.4) and the facets' RMS slope. [0, 0]: none,
    /// and nothing drawn.
    pub specular_f0: Range,
    pub specular_roughness: Range,
}

impl Default for SceneDraws {
    fn default() -> Self {
        Self {
            illuminants: vec!["daylight".into()],
            cct_k: [4000.0, 7500.0],
            cameras: vec!["all".into()],
            sh_strength: [0.3, 0.3],
            sh_max_deg: 0.0,
            flicker: [0.0, 0.0],
            flicker_hz: [1.0, 1.0],
            exposure_target: [0.18, 0.18],
            meter: crate::scene::Meter::Frame,
            full_well_e: [10_000.0, 10_000.0],
            read_e: [10.0, 10.0],
            motion_step_deg: [0.15, 0.15],
            motion_max_deg: [8.0, 8.0],
            motion_smooth_frames: [0.0, 0.0],
            background: [0.05, 0.05],
            fill: [0.0, 0.0],
            specular_f0: [0.0, 0.0],
            specular_roughness: [0.35, 0.35],
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Encode {
    /// H.264 constant rate factor range (0 lossless … 51).
    pub crf: Range,
}

fn check_range(field: &str, r: Range, lo: f64, hi: f64) -> Result<()> {
    if !(r.iter().all(|v| v.is_finite() && (lo..=hi).contains(v)) && r[0] <= r[1]) {
        return Err(Error::invalid(
            field,
            format!("[lo, hi] with {lo} ≤ lo ≤ hi ≤ {hi}, got {r:?}"),
        ));
    }
    Ok(())
}

impl DatasetConfig {
    /// Parse and check a config; relative paths are resolved against `origin`'s folder.
    pub fn from_toml(text: &str, origin: &Path) -> Result<Self> {
        let mut c: DatasetConfig = toml::from_str(text).map_err(|e| Error::Config {
            path: origin.to_path_buf(),
            message: e.to_string(),
        })?;
        let base = origin.parent().unwrap_or(Path::new("."));
        let fix = |p: &Path| {
            if p.is_absolute() {
                p.to_path_buf()
            } else {
                base.join(p)
            }
        };
        c.identities.photos = c.identities.photos.as_deref().map(fix);
        c.ppg.recordings = c.ppg.recordings.as_deref().map(fix);
        c.validate()?;
        Ok(c)
    }

    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::from_toml(&text, path)
    }

    /// The types `skin.types` names, 1..=6.
    pub fn skin_types(&self) -> Result<Vec<u8>> {
        self.skin
            .types
            .iter()
            .map(|t| crate::video::synthesize::retone::parse_skin_type(t, "skin.types"))
            .collect()
    }

    /// Check every field (what files it names are checked when the plan reads them).
    pub fn validate(&self) -> Result<()> {
        if !(self.fps.is_finite() && (6.0..=240.0).contains(&self.fps)) {
            return Err(Error::invalid("fps", format!("6..=240, got {}", self.fps)));
        }
        if !(self.seconds.is_finite() && self.seconds >= 1.0 && self.seconds <= 3600.0) {
            return Err(Error::invalid(
                "seconds",
                format!("1..=3600 s, got {}", self.seconds),
            ));
        }
        if !(16..=1024).contains(&self.size) {
            return Err(Error::invalid(
                "size",
                format!("16..=1024 px, got {}", self.size),
            ));
        }
        if self.npy && !self.layouts.contains(&LayoutName::Biofacenet) {
            return Err(Error::invalid(
                "npy",
                "the `biofacenet` layout in `layouts` (video.npy is written there)",
            ));
        }
        if self.layouts.is_empty() {
            return Err(Error::invalid(
                "layouts",
                "at least one of `ubfc`, `biofacenet`",
            ));
        }
        if self.identities.simulated == 0 && self.identities.photos.is_none() {
            return Err(Error::invalid(
                "identities",
                "`simulated = N` (N ≥ 1) and/or `photos = FOLDER`",
            ));
        }
        let types = self.skin_types()?;
        if types.is_empty() {
            return Err(Error::invalid("skin.types", "at least one type of I–VI"));
        }
        if !(1..=types.len()).contains(&self.skin.per_identity) {
            return Err(Error::invalid(
                "skin.per_identity",
                format!(
                    "1..={} (the types listed), got {}",
                    types.len(),
                    self.skin.per_identity
                ),
            ));
        }
        let s = &self.split;
        if !(s.train.is_finite()
            && s.val.is_finite()
            && s.train >= 0.0
            && s.val >= 0.0
            && s.train + s.val <= 1.0 + 1e-12)
        {
            return Err(Error::invalid(
                "split",
                format!(
                    "train, val ≥ 0 with train + val ≤ 1, got {} and {}",
                    s.train, s.val
                ),
            ));
        }
        self.validate_ppg()?;
        self.validate_scene()?;
        if let Some(e) = &self.encode {
            check_range("encode.crf", e.crf, 0.0, 51.0)?;
        }
        Ok(())
    }

    fn validate_ppg(&self) -> Result<()> {
        let p = &self.ppg;
        if p.recordings.is_none() && p.hr_bpm.is_none() {
            return Err(Error::invalid(
                "ppg",
                "`recordings = FOLDER` and/or synthetic `hr_bpm = [lo, hi]`",
            ));
        }
        if let Some(r) = p.hr_bpm {
            check_range("ppg.hr_bpm", r, 30.0, 240.0)?;
        }
        if let Some(r) = p.hrv {
            check_range("ppg.hrv", r, 0.0, 0.3)?;
        }
        if let Some(s) = p.synthetic_share {
            if !(s.is_finite() && (0.0..=1.0).contains(&s)) {
                return Err(Error::invalid(
                    "ppg.synthetic_share",
                    format!("a share in [0, 1], got {s}"),
                ));
            }
            if (s > 0.0 && p.hr_bpm.is_none()) || (s < 1.0 && p.recordings.is_none()) {
                return Err(Error::invalid(
                    "ppg.synthetic_share",
                    "a share the sources allow: > 0 needs `hr_bpm`, < 1 needs `recordings`",
                ));
            }
        }
        Ok(())
    }

    fn validate_scene(&self) -> Result<()> {
        let d = &self.scene;
        if d.illuminants.is_empty() {
            return Err(Error::invalid(
                "scene.illuminants",
                "at least one illuminant",
            ));
        }
        for i in &d.illuminants {
            if i != "daylight" {
                crate::physics::light::Illuminant::parse(i).map_err(|_| {
                    Error::invalid(
                        "scene.illuminants",
                        format!("`daylight`, `a`, `d65` or `f1`..`f12`, got `{i}`"),
                    )
                })?;
            }
        }
        check_range("scene.cct_k", d.cct_k, 4000.0, 25_000.0)?;
        if d.cameras.is_empty() {
            return Err(Error::invalid(
                "scene.cameras",
                "database camera names or [\"all\"]",
            ));
        }
        check_range("scene.sh_strength", d.sh_strength, 0.0, 0.9)?;
        if !(d.sh_max_deg.is_finite() && (0.0..=80.0).contains(&d.sh_max_deg)) {
            return Err(Error::invalid(
                "scene.sh_max_deg",
                format!("0..=80 degrees, got {}", d.sh_max_deg),
            ));
        }
        check_range("scene.flicker", d.flicker, 0.0, 0.5)?;
        check_range("scene.flicker_hz", d.flicker_hz, 0.0, 120.0)?;
        check_range("scene.exposure_target", d.exposure_target, 0.01, 0.9)?;
        check_range("scene.full_well_e", d.full_well_e, 100.0, 1e7)?;
        check_range("scene.read_e", d.read_e, 0.0, 1000.0)?;
        check_range("scene.motion_step_deg", d.motion_step_deg, 0.0, 10.0)?;
        check_range("scene.motion_max_deg", d.motion_max_deg, 0.0, 45.0)?;
        check_range(
            "scene.motion_smooth_frames",
            d.motion_smooth_frames,
            0.0,
            1000.0,
        )?;
        check_range("scene.background", d.background, 0.0, 1.0)?;
        if d.fill != [0.0, 0.0] {
            check_range("scene.fill", d.fill, 0.1, 2.0)?;
        }
        check_range("scene.specular_f0", d.specular_f0, 0.0, 0.2)?;
        check_range("scene.specular_roughness", d.specular_roughness, 0.05, 1.0)?;
        Ok(())
    }
}
