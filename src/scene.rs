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
