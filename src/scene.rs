//! A `Scene` says which effects the decoder runs (PHYSICS.md §6). It is read from TOML; unknown
//! keys are errors that name the key.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::physics::light::Illuminant;
use crate::physics::skin::Preset;

/// What the input image is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SceneKind {
    /// A UV albedo map: no shading, no specular (the paper's case).
    #[default]
    Albedo,
    /// A face photograph: a shading map multiplies the diffuse term and a specular map adds
    /// light-coloured highlights (BioFaceNet's original case).
    Photo,
}

/// How skin reflectance is evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Reflectance {
    /// A table built once from the analytic model, sampled bilinearly (the original's method).
    #[default]
    Lut,
    /// The exact analytic model per pixel.
    Analytic,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Spectral {
    /// Wavelength step, nm (must divide 320): 10 is the paper's 33 bands.
    pub step_nm: u32,
    pub reflectance: Reflectance,
    /// LUT nodes per side (rows = u_blood, columns = u_mel).
    pub lut_size: usize,
    pub preset: Preset,
}

impl Default for Spectral {
    fn default() -> Self {
        Self {
            step_nm: 10,
            reflectance: Reflectance::Lut,
            lut_size: 256,
            preset: Preset::Paper,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Predicted per image by the encoder.
    #[default]
    Predicted,
    /// Fixed for every image.
    Fixed,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct LightSpec {
    pub mode: Mode,
    /// With `mode = "fixed"`: `a`, `d:<CCT>`, `d65` or `f1`..`f12`.
    pub illuminant: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct CameraSpec {
    pub mode: Mode,
    /// With `mode = "fixed"`: a database camera by name …
    pub name: Option<String>,
    /// … or fixed PCA weights b ∈ [-3, 3]².
    pub b: Option<[f64; 2]>,
}

/// The resolved fixed light / camera of a scene.
#[derive(Debug, Clone, PartialEq)]
pub enum FixedCamera {
    Named(String),
    Pca([f64; 2]),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct Scene {
    pub kind: SceneKind,
    pub spectral: Spectral,
    pub light: LightSpec,
    pub camera: CameraSpec,
    /// Video effects for `synthesize`; each runs only when its table is present.
    pub video: VideoEffects,
    /// `synthesize` renders the face on a mesh (absent: the UV map itself, as before).
    pub render: Option<crate::render::spec::RenderSpec>,
}

/// `[video]`: the effects a synthesized video has. Absent tables cost nothing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct VideoEffects {
    pub noise: Option<Noise>,
    /// Quantise the encoded signal to this many bits (8 or 16) in every output, npy included.
    pub quantize_bits: Option<u8>,
    pub intensity: Option<Intensity>,
    pub motion: Option<Motion>,
    pub exposure: Option<Exposure>,
    /// The camera that records a decomposed face's video (`--albedo` or `--photo` with a
    /// checkpoint) where `[camera]` fixes none: a database camera's name (absent:
    /// [`DEFAULT_DECOMPOSITION_CAMERA`]), or `fitted` for the PCA camera the decomposition
    /// fitted. That camera reproduces the albedo's colour but is not one a camera has (README:
    /// unidentifiable without calibration), and under it a dark skin's sRGB blue can brighten
    /// with blood, which POS cancels; a real sensor records the pulse as a camera would
    /// (README, "The pulse through decompose"). A simulated truth keeps its own camera.
    pub decomposition_camera: Option<String>,
}

/// What [`VideoEffects::decomposition_camera`] resolves to before the database is read.
#[derive(Debug, Clone, PartialEq)]
pub enum DecompositionCamera {
    Fitted,
    Named(String),
}

/// The camera of a decomposition's video unless the scene says (`[video] decomposition_camera`).
pub const DEFAULT_DECOMPOSITION_CAMERA: &str = "Nokia N900";

/// Exposure set once per video (a locked auto-exposure): one gain so the metered linear
/// luminance of the unmodulated frame 0 is `target`, before noise, so a longer exposure
/// collects more photons. At most `max_gain`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Exposure {
    pub target: f64,
    pub max_gain: f64,
    /// What the meter reads: `frame` (the default) or `skin`.
    pub meter: Meter,
}

impl Default for Exposure {
    fn default() -> Self {
        Self {
            target: 0.18,
            max_gain: 64.0,
            meter: Meter::Frame,
        }
    }
}

/// Where a locked auto-exposure meters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Meter {
    /// The whole rendered frame, centre-weighted (a Gaussian of σ = a third of the side
    /// about the centre), as a webcam meters: a dark face in a lit room stays darker than the
    /// room. The mean of an 18 % grey scene renders at 0.18. A UV frame (no `[render]`) has no
    /// scene around the skin and meters on the skin.
    #[default]
    Frame,
    /// The skin's mean luminance (every skin tone rendered at the same brightness: the
    /// exposure before the `meter` field existed).
    Skin,
}

/// Sensor noise in linear camera values: shot (Poisson, as a Gaussian of variance v / full
/// well) and read noise (Gaussian, `read_e` electrons), seeded per frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Noise {
    /// Electrons at a linear value of 1.
    pub full_well_e: f64,
    pub read_e: f64,
    /// How the standard normals are drawn: `table` (default) or `ziggurat` (the generator
    /// before the table; it reproduces those videos' noise exactly).
    pub generator: crate::random::Generator,
}

impl Default for Noise {
    fn default() -> Self {
        Self {
            full_well_e: 10_000.0,
            read_e: 10.0,
            generator: crate::random::Generator::Table,
        }
    }
}

/// Light intensity over time: 1 + flicker·sin(2π·flicker_hz·t) + drift·t / T.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct Intensity {
    pub flicker: f64,
    pub flicker_hz: f64,
    /// Relative change from the first to the last frame.
    pub drift: f64,
}

/// Per-frame motion: a seeded random walk of the UV map with `step_px` per frame (standard
/// deviation), held within ±`max_px`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Motion {
    pub step_px: f64,
    pub max_px: f64,
}

impl Default for Motion {
    fn default() -> Self {
        Self {
            step_px: 0.1,
            max_px: 1.5,
        }
    }
}

impl VideoEffects {
    /// `decomposition_camera` read: `fitted` or a camera's name (checked against the database
    /// where it is used).
    pub fn decomposition_camera(&self) -> Result<DecompositionCamera> {
        match self.decomposition_camera.as_deref().map(str::trim) {
            None => Ok(DecompositionCamera::Named(
                DEFAULT_DECOMPOSITION_CAMERA.to_string(),
            )),
            Some("fitted") => Ok(DecompositionCamera::Fitted),
            Some("") => Err(Error::invalid(
                "video.decomposition_camera",
                "\"fitted\" or a database camera's name, got an empty string",
            )),
            Some(name) => Ok(DecompositionCamera::Named(name.to_string())),
        }
    }

    pub fn validate(&self) -> Result<()> {
        let bad = |field: &str, expected: String| Err(Error::invalid(field, expected));
        self.decomposition_camera()?;
        if let Some(n) = &self.noise {
            if !(n.full_well_e.is_finite() && n.full_well_e >= 1.0) {
                return bad(
                    "video.noise.full_well_e",
                    format!("at least 1 electron, got {}", n.full_well_e),
                );
            }
            if !(n.read_e.is_finite() && n.read_e >= 0.0) {
                return bad(
                    "video.noise.read_e",
                    format!("a non-negative electron count, got {}", n.read_e),
                );
            }
        }
        if let Some(b) = self.quantize_bits
            && b != 8
            && b != 16
        {
            return bad("video.quantize_bits", format!("8 or 16, got {b}"));
        }
        if let Some(i) = &self.intensity {
            for (k, v, lo, hi) in [
                ("video.intensity.flicker", i.flicker, 0.0, 0.5),
                ("video.intensity.flicker_hz", i.flicker_hz, 0.0, 1000.0),
                ("video.intensity.drift", i.drift, -0.5, 0.5),
            ] {
                if !(v.is_finite() && (lo..=hi).contains(&v)) {
                    return bad(k, format!("a value in [{lo}, {hi}], got {v}"));
                }
            }
        }
        if let Some(e) = &self.exposure
            && !(e.target.is_finite()
                && e.target > 0.0
                && e.target <= 1.0
                && e.max_gain.is_finite()
                && e.max_gain >= 1.0)
        {
            return bad(
                "video.exposure",
                format!(
                    "target in (0, 1] and max_gain ≥ 1, got {} and {}",
                    e.target, e.max_gain
                ),
            );
        }
        if let Some(m) = &self.motion
            && !(m.step_px.is_finite()
                && m.step_px >= 0.0
                && m.max_px.is_finite()
                && (0.0..=32.0).contains(&m.max_px))
        {
            return bad(
                "video.motion",
                format!(
                    "step_px ≥ 0 and max_px in [0, 32], got {} and {}",
                    m.step_px, m.max_px
                ),
            );
        }
        Ok(())
    }
}

impl Scene {
    /// Parse and validate TOML; `origin` names the source in errors.
    pub fn from_toml(text: &str, origin: &Path) -> Result<Self> {
        let scene: Scene = toml::from_str(text).map_err(|e| Error::Config {
            path: origin.to_path_buf(),
            message: e.to_string(),
        })?;
        scene.validate().map_err(|e| Error::Config {
            path: origin.to_path_buf(),
            message: e.to_string(),
        })?;
        Ok(scene)
    }

    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::from_toml(&text, path)
    }

    pub fn validate(&self) -> Result<()> {
        crate::spectra::Grid::new(self.spectral.step_nm).map_err(|_| {
            Error::invalid(
                "spectral.step_nm",
                format!("a step that divides 320 nm, got {}", self.spectral.step_nm),
            )
        })?;
        if self.spectral.reflectance == Reflectance::Lut
            && !(2..=4096).contains(&self.spectral.lut_size)
        {
            return Err(Error::invalid(
                "spectral.lut_size",
                format!("2..=4096, got {}", self.spectral.lut_size),
            ));
        }
        self.fixed_light()?;
        self.fixed_camera()?;
        self.video.validate()?;
        if let Some(r) = &self.render {
            r.validate()?;
            if self.video.motion.is_some() {
                return Err(Error::invalid(
                    "video.motion",
                    "no [video.motion] with [render] (it moves the UV map; use [render.motion])",
                ));
            }
        }
        Ok(())
    }

    /// The fixed illuminant, or `None` when the light is predicted.
    pub fn fixed_light(&self) -> Result<Option<Illuminant>> {
        match (self.light.mode, &self.light.illuminant) {
            (Mode::Predicted, None) => Ok(None),
            (Mode::Predicted, Some(_)) => Err(Error::invalid(
                "light.illuminant",
                "no illuminant with mode = \"predicted\" (set mode = \"fixed\")",
            )),
            (Mode::Fixed, None) => Err(Error::invalid(
                "light.illuminant",
                "an illuminant with mode = \"fixed\"",
            )),
            (Mode::Fixed, Some(s)) => Illuminant::parse(s).map(Some),
        }
    }

    /// The fixed camera, or `None` when it is predicted.
    pub fn fixed_camera(&self) -> Result<Option<FixedCamera>> {
        match (self.camera.mode, &self.camera.name, self.camera.b) {
            (Mode::Predicted, None, None) => Ok(None),
            (Mode::Predicted, _, _) => Err(Error::invalid(
                "camera",
                "no name or b with mode = \"predicted\"",
            )),
            (Mode::Fixed, Some(n), None) => Ok(Some(FixedCamera::Named(n.clone()))),
            (Mode::Fixed, None, Some(b)) => {
                if b.iter().all(|v| v.is_finite() && v.abs() <= 3.0) {
                    Ok(Some(FixedCamera::Pca(b)))
                } else {
                    Err(Error::invalid(
                        "camera.b",
                        format!("two values in [-3, 3], got {b:?}"),
                    ))
                }
            }
            (Mode::Fixed, _, _) => Err(Error::invalid(
                "camera",
                "exactly one of `name` or `b` with mode = \"fixed\"",
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_scene_is_the_papers_albedo_case() {
        let s = Scene::from_toml("", Path::new("x.toml")).unwrap();
        assert_eq!(s.kind, SceneKind::Albedo);
        assert_eq!(s.spectral.step_nm, 10);
        assert_eq!(s.fixed_light().unwrap(), None);
    }

    #[test]
    fn unknown_keys_are_named() {
        let e = Scene::from_toml("[spectral]\nstep_mn = 5\n", Path::new("s.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("s.toml") && e.contains("step_mn"), "{e}");
    }

    #[test]
    fn fixed_light_and_camera_are_validated() {
        let s = Scene::from_toml(
            "[light]\nmode = \"fixed\"\nilluminant = \"d:5000\"\n[camera]\nmode = \"fixed\"\nname = \"Canon 40D\"\n",
            Path::new("s.toml"),
        )
        .unwrap();
        assert_eq!(
            s.fixed_light().unwrap(),
            Some(Illuminant::D { cct: 5000.0 })
        );
        let e = Scene::from_toml(
            "[camera]\nmode = \"fixed\"\nb = [0.0, 4.0]\n",
            Path::new("s.toml"),
        )
        .unwrap_err();
        assert!(e.to_string().contains("camera.b"), "{e}");
        let e = Scene::from_toml("[spectral]\nstep_nm = 3\n", Path::new("s.toml")).unwrap_err();
        assert!(e.to_string().contains("spectral.step_nm"), "{e}");
    }
}
