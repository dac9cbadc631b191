//! Where a video's skin comes from: a simulated sample's true maps, light and camera, or an
//! albedo decomposed by a trained run; a scene's fixed light and camera replace them.

use std::path::Path;

use serde_json::json;

use crate::error::{Error, Result};
use crate::physics::camera::{self, CameraPca, PcaVariant, Rgb};
use crate::physics::light::LightBasis;
use crate::scene::{DecompositionCamera, FixedCamera, Scene};
use crate::simulate::Truth;
use crate::spectra::{CameraDatabase, Grid};

/// Where a video's camera comes from; meta.json records it as `truth`, `fitted`, `scene` or
/// the sensor's name.
#[derive(Debug, Clone, PartialEq)]
pub enum CameraFrom {
    /// A simulated truth's own.
    Truth,
    /// The PCA camera a decomposition fitted (`[video] decomposition_camera = "fitted"`).
    Fitted,
    /// `[camera]` fixes it.
    Scene,
    /// The database camera that records a decomposition's video.
    Sensor(String),
}

impl serde::Serialize for CameraFrom {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_str(match self {
            Self::Truth => "truth",
            Self::Fitted => "fitted",
            Self::Scene => "scene",
            Self::Sensor(name) => name,
        })
    }
}

/// Skin maps with the light and camera they are seen under.
#[derive(Clone)]
pub struct Source {
    pub id: String,
    pub size: usize,
    pub fmel: Vec<f64>,
    pub fblood: Vec<f64>,
    pub mask: Vec<bool>,
    pub grid: Grid,
    pub light: Vec<f64>,
    pub camera: Rgb<Vec<f64>>,
    /// Where `camera` comes from (meta.json's `camera`).
    pub camera_from: CameraFrom,
    pub describe: serde_json::Value,
}

fn read_map(path: &Path) -> Result<(usize, Vec<f64>)> {
    use ndarray_npy::ReadNpyExt;
    let f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let arr = ndarray::Array2::<f32>::read_npy(f)
        .map_err(|e| Error::input(path, format!("a float32 [H, W] .npy map ({e})")))?;
    let (h, w) = arr.dim();
    if h != w || h < 8 {
        return Err(Error::input(
            path,
            format!("a square map of at least 8 px, got {h}×{w}"),
        ));
    }
    let v: Vec<f64> = arr.iter().map(|&x| x as f64).collect();
    if let Some(k) = v
        .iter()
        .position(|x| !x.is_finite() || *x < 0.0 || *x > 1.0)
    {
        return Err(Error::input(
            path,
            format!("volume fractions in [0, 1], got {} at pixel {k}", v[k]),
        ));
    }
    Ok((h, v))
}

impl Source {
    /// A simulated sample: `SIM_DIR/ID` → truth/ID_fmel.npy, truth/ID_fblood.npy, truth/ID.json,
    /// mask/ID.png; the scene's spectral grid.
    pub fn from_truth(spec: &Path, scene: &Scene) -> Result<Self> {
        let (dir, id) = match (spec.parent(), spec.file_name()) {
            (Some(d), Some(i)) => (d.to_path_buf(), i.to_string_lossy().to_string()),
            _ => return Err(Error::input(spec, "SIM_DIR/ID (a simulated sample)")),
        };
        let truth_dir = dir.join("truth");
        let (size, fmel) = read_map(&truth_dir.join(format!("{id}_fmel.npy")))?;
        let (size_b, fblood) = read_map(&truth_dir.join(format!("{id}_fblood.npy")))?;
        if size_b != size {
            return Err(Error::input(
                truth_dir.join(format!("{id}_fblood.npy")),
                format!("a {size}×{size} map like its fmel, got {size_b}×{size_b}"),
            ));
        }
        let json_path = truth_dir.join(format!("{id}.json"));
        let text = std::fs::read_to_string(&json_path).map_err(|e| Error::io(&json_path, e))?;
        let truth: Truth = serde_json::from_str(&text)
            .map_err(|e| Error::input(&json_path, format!("a simulate truth record ({e})")))?;
        let mask_path = dir.join("mask").join(format!("{id}.png"));
        let mask = crate::learn::data::load_mask(&mask_path, size, (size as u32, size as u32))?
            .iter()
            .map(|&m| m > 0.5)
            .collect();
        let grid = Grid::new(scene.spectral.step_nm)?;
        let (light, cam) = light_and_camera(&truth, &grid).map_err(|e| match e {
            Error::Invalid { expected, .. } => Error::input(&json_path, expected),
            other => other,
        })?;
        Ok(Self {
            id,
            size,
            fmel,
            fblood,
            mask,
            grid,
            light,
            camera: cam,
            camera_from: CameraFrom::Truth,
            describe: json!({ "truth": spec.display().to_string(), "skin_type": truth.skin_type,
                              "light_weights": truth.light_weights, "cct_k": truth.cct_k,
                              "camera_b": truth.camera_b, "camera_name": truth.camera_name }),
        })
    }

    /// A simulated sample held in memory, seen with its true light and camera.
    pub fn from_sample(
        sample: &crate::simulate::Sample,
        size: usize,
        scene: &Scene,
    ) -> Result<Self> {
        let grid = Grid::new(scene.spectral.step_nm)?;
        let (light, camera) = light_and_camera(&sample.truth, &grid)?;
        Ok(Self {
            id: sample.truth.id.clone(),
            size,
            fmel: sample.fmel.iter().map(|&v| v as f64).collect(),
            fblood: sample.fblood.iter().map(|&v| v as f64).collect(),
            mask: sample.mask.clone(),
            grid,
            light,
            camera,
            camera_from: CameraFrom::Truth,
            describe: json!({ "sample": sample.truth }),
        })
    }

    /// An albedo decomposed with a trained run (maps, light and camera from the encoder).
    pub fn from_decomposition(
        albedo: &Path,
        run: &Path,
        backend: crate::backend::Backend,
    ) -> Result<Self> {
        let d = crate::learn::decompose::Decomposer::open(run, backend)?.image(albedo, None)?;
        let describe = json!({ "albedo": albedo.display().to_string(), "checkpoint": run.display().to_string(),
                               "decomposition": d.params });
        Ok(Self::from_decomposed(&d, describe))
    }

    /// A decomposition's maps, light and camera.
    pub fn from_decomposed(
        d: &crate::learn::decompose::Decomposed,
        describe: serde_json::Value,
    ) -> Self {
        Self {
            id: d.id.clone(),
            size: d.size,
            fmel: d.fmel.iter().map(|&v| v as f64).collect(),
            fblood: d.fblood.iter().map(|&v| v as f64).collect(),
            mask: d.mask.iter().map(|&m| m > 0.5).collect(),
            grid: d.grid.clone(),
            light: d.light.clone(),
            camera: d.sensitivities.clone(),
            camera_from: CameraFrom::Fitted,
            describe,
        }
    }

    /// Replace light and camera with the scene's fixed ones, where it fixes them; where it
    /// fixes no camera, a decomposition's video is recorded by `[video] decomposition_camera`
    /// (a database camera by default, the fitted one with `fitted`). A simulated truth keeps
    /// its own camera.
    pub fn apply_scene(&mut self, scene: &Scene) -> Result<()> {
        if let Some(ill) = scene.fixed_light()? {
            let e = LightBasis::new(&self.grid)?.relative(ill);
            let sum: f64 = e.iter().sum();
            self.light = e.iter().map(|v| v / sum).collect();
        }
        let (cam, field, sensor) = match scene.fixed_camera()? {
            Some(cam) => (cam, "camera", false),
            None if self.camera_from == CameraFrom::Fitted => {
                match scene.video.decomposition_camera()? {
                    DecompositionCamera::Named(n) => {
                        (FixedCamera::Named(n), "video.decomposition_camera", true)
                    }
                    DecompositionCamera::Fitted => return Ok(()),
                }
            }
            None => return Ok(()),
        };
        let db = CameraDatabase::load()?;
        (self.camera, self.camera_from) = match cam {
            FixedCamera::Named(n) => {
                let index = db.find(&n).map_err(|e| match e {
                    Error::Invalid { expected, .. } => Error::invalid(field, expected),
                    other => other,
                })?;
                let from = if sensor {
                    CameraFrom::Sensor(db.names[index].clone())
                } else {
                    CameraFrom::Scene
                };
                (
                    camera::named_sensitivities(&db, index, &self.grid, true),
                    from,
                )
            }
            FixedCamera::Pca(b) => (
                CameraPca::compute(&db, PcaVariant::Biofaces)?.sensitivities(b, &self.grid),
                CameraFrom::Scene,
            ),
        };
        Ok(())
    }

    /// Bilinearly resample the maps (nearest for the mask) to `size`.
    pub fn resize(&mut self, size: usize) {
        if size == self.size {
            return;
        }
        let (n0, s) = (self.size, self.size as f64 / size as f64);
        let sample = |map: &[f64], x: f64, y: f64| bilinear(map, n0, x, y);
        let mut fmel = Vec::with_capacity(size * size);
        let mut fblood = Vec::with_capacity(size * size);
        let mut mask = Vec::with_capacity(size * size);
        for yi in 0..size {
            for xi in 0..size {
                let (x, y) = ((xi as f64 + 0.5) * s - 0.5, (yi as f64 + 0.5) * s - 0.5);
                fmel.push(sample(&self.fmel, x, y));
                fblood.push(sample(&self.fblood, x, y));
                let (xn, yn) = (
                    (x.round().max(0.0) as usize).min(n0 - 1),
                    (y.round().max(0.0) as usize).min(n0 - 1),
                );
                mask.push(self.mask[yn * n0 + xn]);
            }
        }
        (self.fmel, self.fblood, self.mask, self.size) = (fmel, fblood, mask, size);
    }
}

pub use crate::simulate::light_and_camera;

/// Bilinear sample of a square map at pixel coordinates (x, y), clamped at the edges.
pub(crate) fn bilinear(map: &[f64], n: usize, x: f64, y: f64) -> f64 {
    let max = (n - 1) as f64;
    let (x, y) = (x.clamp(0.0, max), y.clamp(0.0, max));
    let (x0, y0) = ((x as usize).min(n - 2), (y as usize).min(n - 2));
    let (tx, ty) = (x - x0 as f64, y - y0 as f64);
    let at = |yy: usize, xx: usize| map[yy * n + xx];
    (1.0 - ty) * ((1.0 - tx) * at(y0, x0) + tx * at(y0, x0 + 1))
        + ty * ((1.0 - tx) * at(y0 + 1, x0) + tx * at(y0 + 1, x0 + 1))
}
