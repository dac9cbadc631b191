//! `biofacenet synthesize`: PPG-driven face videos (Wang et al. 2022).
//!
//! The blood map pulses per frame, fblood_t = fblood_ref · s_t, with s_t from the PPG
//! (`ratio`: p_t / mean p, the paper's; `depth`: 1 + d·p̃_t with p̃ in [-1, 1]); each frame is
//! decoded under the fixed light and camera of the source. With light and camera fixed, the
//! spectral model collapses to an RGB table over (fmel, fblood) built once per video (cube-root
//! axes over exactly the range the video needs); each frame is then a 2-D lookup. `--path full`
//! runs the spectral decode per pixel instead.

use std::path::{Path, PathBuf};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::error::{Error, Result};
use crate::io::{StagedDir, write_atomic, write_json};
use crate::physics::camera::{self, CameraPca, PcaVariant, Rgb};
use crate::physics::image::{linear_to_srgb, render_pixel};
use crate::physics::light::{LightBasis, N_ILLUMINANTS};
use crate::physics::skin::SkinModel;
use crate::ppg::PpgSource;
use crate::scene::{FixedCamera, Scene, VideoEffects};
use crate::simulate::{Truth, normal};
use crate::spectra::{CameraDatabase, Grid};

/// Skin maps with the light and camera they are seen under.
pub struct Source {
    pub id: String,
    pub size: usize,
    pub fmel: Vec<f64>,
    pub fblood: Vec<f64>,
    pub mask: Vec<bool>,
    pub grid: Grid,
    pub light: Vec<f64>,
    pub camera: Rgb<Vec<f64>>,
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
        let mask = crate::data::load_mask(&mask_path, size, (size as u32, size as u32))?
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
            describe: json!({ "sample": sample.truth }),
        })
    }

    /// An albedo decomposed with a trained run (maps, light and camera from the encoder).
    pub fn from_decomposition(
        albedo: &Path,
        run: &Path,
        backend: crate::backend::Backend,
    ) -> Result<Self> {
        let d = crate::decompose::Decomposer::open(run, backend)?.image(albedo, None)?;
        Ok(Self {
            id: d.id,
            size: d.size,
            fmel: d.fmel.iter().map(|&v| v as f64).collect(),
            fblood: d.fblood.iter().map(|&v| v as f64).collect(),
            mask: d.mask.iter().map(|&m| m > 0.5).collect(),
            grid: d.grid,
            light: d.light,
            camera: d.sensitivities,
            describe: json!({ "albedo": albedo.display().to_string(), "checkpoint": run.display().to_string(),
                              "decomposition": d.params }),
        })
    }

    /// Replace light and camera with the scene's fixed ones, where it fixes them.
    pub fn apply_scene(&mut self, scene: &Scene) -> Result<()> {
        if let Some(ill) = scene.fixed_light()? {
            let e = LightBasis::new(&self.grid)?.relative(ill);
            let sum: f64 = e.iter().sum();
            self.light = e.iter().map(|v| v / sum).collect();
        }
        if let Some(cam) = scene.fixed_camera()? {
            let db = CameraDatabase::load()?;
            self.camera = match cam {
                FixedCamera::Named(n) => {
                    camera::named_sensitivities(&db, db.find(&n)?, &self.grid, true)
                }
                FixedCamera::Pca(b) => {
                    CameraPca::compute(&db, PcaVariant::Biofaces)?.sensitivities(b, &self.grid)
                }
            };
        }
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

/// The light spectrum and camera of a simulated truth record, on `grid`.
pub fn light_and_camera(truth: &Truth, grid: &Grid) -> Result<(Vec<f64>, Rgb<Vec<f64>>)> {
    let weights: [f64; N_ILLUMINANTS] =
        truth.light_weights.clone().try_into().map_err(|_| {
            Error::invalid("light_weights", format!("{N_ILLUMINANTS} light weights"))
        })?;
    let light = LightBasis::new(grid)?.mixture(&weights, truth.cct_k);
    let db = CameraDatabase::load()?;
    let cam = match (&truth.camera_name, truth.camera_b) {
        (Some(n), _) => camera::named_sensitivities(&db, db.find(n)?, grid, true),
        (None, Some(b)) => CameraPca::compute(&db, PcaVariant::Biofaces)?.sensitivities(b, grid),
        (None, None) => return Err(Error::invalid("camera", "a camera_name or camera_b")),
    };
    Ok((light, cam))
}

/// Bilinear sample of a square map at pixel coordinates (x, y), clamped at the edges.
fn bilinear(map: &[f64], n: usize, x: f64, y: f64) -> f64 {
    let max = (n - 1) as f64;
    let (x, y) = (x.clamp(0.0, max), y.clamp(0.0, max));
    let (x0, y0) = ((x as usize).min(n - 2), (y as usize).min(n - 2));
    let (tx, ty) = (x - x0 as f64, y - y0 as f64);
    let at = |yy: usize, xx: usize| map[yy * n + xx];
    (1.0 - ty) * ((1.0 - tx) * at(y0, x0) + tx * at(y0, x0 + 1))
        + ty * ((1.0 - tx) * at(y0 + 1, x0) + tx * at(y0 + 1, x0 + 1))
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase", tag = "kind")]
pub enum Modulation {
    /// fblood_t = fblood_ref · p_t / mean(p): the paper's; p must be strictly positive.
    Ratio,
    /// fblood_t = fblood_ref · (1 + depth · p̃_t), p̃ = the PPG min–max normalised to [-1, 1].
    Depth { depth: f64 },
    /// No modulation (a negative control).
    None,
}

pub const DEFAULT_DEPTH: f64 = 0.05;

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
        Modulation::Depth { depth } => {
            if !(depth.is_finite() && (0.0..1.0).contains(&depth)) {
                return Err(Error::invalid(
                    "--depth",
                    format!("a depth in [0, 1), got {depth}"),
                ));
            }
            let span = hi - lo;
            if !(span > 1e-12 * (hi.abs() + lo.abs()).max(1e-300)) {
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

/// The spectral decode of one pixel (linear sRGB).
pub struct Spectral {
    skin: SkinModel,
    light: Vec<f64>,
    camera: Rgb<Vec<f64>>,
    t: [[f64; 3]; 3],
}

impl Spectral {
    pub fn new(source: &Source, preset: crate::physics::skin::Preset) -> Result<Self> {
        let cmf = camera::cmf_on_grid(&source.grid)?;
        Ok(Self {
            skin: SkinModel::new(preset, &source.grid)?,
            t: camera::t_matrix(&source.camera, &cmf)?,
            light: source.light.clone(),
            camera: source.camera.clone(),
        })
    }

    pub fn rgb(&self, fmel: f64, fblood: f64) -> [f64; 3] {
        render_pixel(
            &self.skin.reflectance(fmel, fblood),
            &self.light,
            &self.camera,
            &self.t,
        )
        .linear_srgb
    }
}

/// RGB over (fmel, fblood) on cube-root axes spanning [lo, hi] of each.
pub struct RgbTable {
    pub size: usize,
    u_mel: (f64, f64),
    u_blood: (f64, f64),
    values: Vec<[f64; 3]>,
}

impl RgbTable {
    pub fn build(
        spec: &Spectral,
        size: usize,
        fmel: (f64, f64),
        fblood: (f64, f64),
    ) -> Result<Self> {
        if size < 2 {
            return Err(Error::invalid(
                "--table-size",
                format!("at least 2, got {size}"),
            ));
        }
        let axis = |(lo, hi): (f64, f64)| {
            let (a, b) = (lo.max(0.0).cbrt(), hi.max(0.0).cbrt());
            if b - a < 1e-9 { (a, a + 1e-6) } else { (a, b) }
        };
        let (um, ub) = (axis(fmel), axis(fblood));
        let node = |(a, b): (f64, f64), i: usize| {
            let u = a + (b - a) * i as f64 / (size - 1) as f64;
            u * u * u
        };
        let mut values = Vec::with_capacity(size * size);
        for i in 0..size {
            let b = node(ub, i);
            for j in 0..size {
                values.push(spec.rgb(node(um, j), b));
            }
        }
        Ok(Self {
            size,
            u_mel: um,
            u_blood: ub,
            values,
        })
    }

    #[inline]
    pub fn rgb(&self, fmel: f64, fblood: f64) -> [f64; 3] {
        let n = self.size;
        let pos = |f: f64, (a, b): (f64, f64)| {
            ((f.max(0.0).cbrt() - a) / (b - a) * (n - 1) as f64).clamp(0.0, (n - 1) as f64)
        };
        let (px, py) = (pos(fmel, self.u_mel), pos(fblood, self.u_blood));
        let (x0, y0) = ((px as usize).min(n - 2), (py as usize).min(n - 2));
        let (tx, ty) = (px - x0 as f64, py - y0 as f64);
        let v = &self.values;
        let (a, b, c, d) = (
            v[y0 * n + x0],
            v[y0 * n + x0 + 1],
            v[(y0 + 1) * n + x0],
            v[(y0 + 1) * n + x0 + 1],
        );
        std::array::from_fn(|k| {
            (1.0 - ty) * ((1.0 - tx) * a[k] + tx * b[k]) + ty * ((1.0 - tx) * c[k] + tx * d[k])
        })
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
    #[serde(default = "default_path")]
    pub path: RenderPath,
    #[serde(default = "default_table")]
    pub table_size: usize,
}

fn default_fps() -> f64 {
    30.0
}
fn default_seconds() -> f64 {
    70.0
}
fn default_modulation() -> Modulation {
    Modulation::Depth {
        depth: DEFAULT_DEPTH,
    }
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

/// What one synthesized video reports.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub out: PathBuf,
    pub frames: usize,
    pub size: usize,
    pub seconds_taken: f64,
    pub path: &'static str,
    pub table_max_abs_err: Option<f64>,
}

/// A frame-rendering plan: maps, per-frame scales, effects.
pub struct Plan<'a> {
    pub source: &'a Source,
    pub scale: &'a [f64],
    pub fps: f64,
    pub effects: &'a VideoEffects,
    pub seed: u64,
    pub offsets: Vec<(f64, f64)>,
    pub intensity: Vec<f64>,
    /// The exposure gain (1 without `[video.exposure]`).
    pub exposure_gain: f64,
}

impl<'a> Plan<'a> {
    pub fn new(
        source: &'a Source,
        scale: &'a [f64],
        fps: f64,
        effects: &'a VideoEffects,
        seed: u64,
    ) -> Self {
        let t_frames = scale.len();
        let offsets = match &effects.motion {
            Some(m) => {
                let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x6d6f_7469_6f6e);
                let mut p = (0.0, 0.0);
                (0..t_frames)
                    .map(|_| {
                        let (a, b) = (normal(&mut rng), normal(&mut rng));
                        p.0 = (p.0 + m.step_px * a).clamp(-m.max_px, m.max_px);
                        p.1 = (p.1 + m.step_px * b).clamp(-m.max_px, m.max_px);
                        p
                    })
                    .collect()
            }
            None => Vec::new(),
        };
        let intensity = match &effects.intensity {
            Some(i) => (0..t_frames)
                .map(|k| {
                    let t = k as f64 / fps;
                    let frac = k as f64 / (t_frames.max(2) - 1) as f64;
                    1.0 + i.flicker * (std::f64::consts::TAU * i.flicker_hz * t).sin()
                        + i.drift * frac
                })
                .collect(),
            None => Vec::new(),
        };
        Self {
            source,
            scale,
            fps,
            effects,
            seed,
            offsets,
            intensity,
            exposure_gain: 1.0,
        }
    }

    /// Set the exposure gain from the unmodulated face (a no-op without `[video.exposure]`).
    pub fn expose(&mut self, lookup: &dyn Fn(f64, f64) -> [f64; 3]) {
        if let Some(e) = &self.effects.exposure {
            let src = self.source;
            let (mut y, mut n) = (0.0, 0usize);
            for k in (0..src.fmel.len()).filter(|&k| src.mask[k]) {
                let c = lookup(src.fmel[k], src.fblood[k]);
                y += 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
                n += 1;
            }
            let mean = y / n.max(1) as f64;
            self.exposure_gain = if mean > 0.0 {
                (e.target / mean).min(e.max_gain)
            } else {
                e.max_gain
            };
        }
    }

    /// Frame `k` as encoded sRGB values in [0, 1], [H·W·3].
    pub fn frame(&self, k: usize, lookup: &dyn Fn(f64, f64) -> [f64; 3]) -> Vec<f32> {
        let src = self.source;
        let n = src.size;
        let s = self.scale[k];
        let gain = self.exposure_gain * self.intensity.get(k).copied().unwrap_or(1.0);
        let offset = self.offsets.get(k).copied();
        let mut out = vec![0f32; n * n * 3];
        let mut rng = self.effects.noise.as_ref().map(|_| {
            let mut r = ChaCha8Rng::seed_from_u64(self.seed);
            r.set_stream(k as u64 + 1);
            r
        });
        for y in 0..n {
            for x in 0..n {
                let i = y * n + x;
                let (inside, fm, fb) = match offset {
                    None => (src.mask[i], src.fmel[i], src.fblood[i]),
                    Some((dx, dy)) => {
                        let (sx, sy) = (x as f64 - dx, y as f64 - dy);
                        let (xn, yn) = (sx.round(), sy.round());
                        let inside = xn >= 0.0
                            && yn >= 0.0
                            && (xn as usize) < n
                            && (yn as usize) < n
                            && src.mask[yn as usize * n + xn as usize];
                        (
                            inside,
                            bilinear(&src.fmel, n, sx, sy),
                            bilinear(&src.fblood, n, sx, sy),
                        )
                    }
                };
                let mut rgb = if inside { lookup(fm, fb * s) } else { [0.0; 3] };
                for (c, v) in rgb.iter_mut().enumerate() {
                    *v *= gain;
                    if let (Some(noise), Some(r)) = (&self.effects.noise, rng.as_mut()) {
                        let fw = noise.full_well_e;
                        let shot = (v.max(0.0) / fw).sqrt();
                        *v += shot * normal(r) + noise.read_e / fw * normal(r);
                    }
                    let mut e = linear_to_srgb(v.clamp(0.0, 1.0));
                    if let Some(bits) = self.effects.quantize_bits {
                        let levels = ((1u32 << bits) - 1) as f64;
                        e = (e * levels).round() / levels;
                    }
                    out[i * 3 + c] = e as f32;
                }
            }
        }
        out
    }
}

/// The range of fmel and fblood · scale over the masked pixels (and their neighbours, for
/// motion's bilinear sampling).
pub fn map_ranges(source: &Source, scale: &[f64]) -> ((f64, f64), (f64, f64)) {
    let (slo, shi) = scale
        .iter()
        .fold((f64::MAX, f64::MIN), |(l, h), v| (l.min(*v), h.max(*v)));
    let (mut m, mut b) = ((f64::MAX, f64::MIN), (f64::MAX, f64::MIN));
    for k in 0..source.fmel.len() {
        m = (m.0.min(source.fmel[k]), m.1.max(source.fmel[k]));
        b = (b.0.min(source.fblood[k]), b.1.max(source.fblood[k]));
    }
    (m, (b.0 * slo.min(1.0), b.1 * shi.max(1.0)))
}

fn encode_frame(frame: &[f32], size: usize, bits: u8) -> Result<Vec<u8>> {
    let img: image::DynamicImage = if bits == 16 {
        let data: Vec<u16> = frame.iter().map(|v| (v * 65535.0).round() as u16).collect();
        image::ImageBuffer::<image::Rgb<u16>, _>::from_raw(size as u32, size as u32, data)
            .ok_or_else(|| Error::Internal("frame buffer".into()))?
            .into()
    } else {
        let data: Vec<u8> = frame.iter().map(|v| (v * 255.0).round() as u8).collect();
        image::RgbImage::from_raw(size as u32, size as u32, data)
            .ok_or_else(|| Error::Internal("frame buffer".into()))?
            .into()
    };
    crate::io::png_bytes(img)
}

/// The mask a pulse tool should average over: the source mask, eroded by the motion bound.
fn video_mask(source: &Source, effects: &VideoEffects) -> Vec<bool> {
    let n = source.size;
    let r = effects
        .motion
        .as_ref()
        .map(|m| m.max_px.ceil() as isize + 1)
        .unwrap_or(0);
    (0..n * n)
        .map(|i| {
            let (x, y) = ((i % n) as isize, (i / n) as isize);
            (-r..=r).all(|dy| {
                (-r..=r).all(|dx| {
                    let (xx, yy) = (x + dx, y + dy);
                    xx >= 0
                        && yy >= 0
                        && xx < n as isize
                        && yy < n as isize
                        && source.mask[yy as usize * n + xx as usize]
                })
            })
        })
        .collect()
}

/// Make one video.
pub fn synthesize(
    job: &Job,
    force: bool,
    backend: crate::backend::Backend,
    progress: bool,
) -> Result<Report> {
    let started = std::time::Instant::now();
    let scene = match &job.scene {
        Some(p) => Scene::load(p)?,
        None => Scene::default(),
    };
    if !(job.fps.is_finite() && (6.0..=1000.0).contains(&job.fps)) {
        return Err(Error::invalid(
            "--fps",
            format!("a frame rate in [6, 1000], got {}", job.fps),
        ));
    }
    if !(job.seconds.is_finite() && job.seconds > 0.0 && job.seconds <= 3600.0) {
        return Err(Error::invalid(
            "--seconds",
            format!("a duration in (0, 3600] s, got {}", job.seconds),
        ));
    }
    if job.bits != 8 && job.bits != 16 {
        return Err(Error::invalid(
            "--bits",
            format!("8 or 16, got {}", job.bits),
        ));
    }
    let mut source = match (&job.truth, &job.albedo, &job.checkpoint) {
        (Some(t), None, None) => Source::from_truth(t, &scene)?,
        (None, Some(a), Some(c)) => Source::from_decomposition(a, c, backend)?,
        _ => {
            return Err(Error::invalid(
                "source",
                "either --truth SIM_DIR/ID, or --albedo FILE with --checkpoint RUN",
            ));
        }
    };
    source.apply_scene(&scene)?;
    if let Some(size) = job.size {
        if !(8..=2048).contains(&size) {
            return Err(Error::invalid("--size", format!("8..=2048 px, got {size}")));
        }
        source.resize(size);
    }
    let frames = (job.seconds * job.fps).round() as usize;
    if frames < 2 {
        return Err(Error::invalid("--seconds", "at least 2 frames"));
    }
    let seed = job.seed.unwrap_or(0);
    let ppg = PpgSource::parse(&job.ppg, job.ppg_rate)?;
    let p = ppg.at_rate(job.fps, frames)?;
    let scale = blood_scale(&p, job.modulation)?;
    let spectral = Spectral::new(&source, scene.spectral.preset)?;
    let use_table = job.path != RenderPath::Full;
    let table = if use_table {
        let (m, b) = map_ranges(&source, &scale);
        Some(RgbTable::build(&spectral, job.table_size, m, b)?)
    } else {
        None
    };
    // A spot check of the table against the spectral decode on frame 0's maps.
    let table_err = table.as_ref().map(|t| {
        let mut e: f64 = 0.0;
        for k in (0..source.fmel.len())
            .filter(|&k| source.mask[k])
            .step_by(7)
        {
            let (fm, fb) = (source.fmel[k], source.fblood[k] * scale[0]);
            let (a, b) = (t.rgb(fm, fb), spectral.rgb(fm, fb));
            e = e.max((0..3).map(|c| (a[c] - b[c]).abs()).fold(0.0, f64::max));
        }
        e
    });
    let mut plan = Plan::new(&source, &scale, job.fps, &scene.video, seed);
    let lookup: Box<dyn Fn(f64, f64) -> [f64; 3] + Sync> = match &table {
        Some(t) => Box::new(move |m, b| t.rgb(m, b)),
        None => Box::new(|m, b| spectral.rgb(m, b)),
    };
    plan.expose(lookup.as_ref());

    let staged = StagedDir::new(&job.out, force)?;
    let root = staged.path().to_path_buf();
    let frames_dir = root.join("frames");
    std::fs::create_dir_all(&frames_dir).map_err(|e| Error::io(&frames_dir, e))?;
    let bar = crate::progress::bar(frames as u64, "synthesize", progress);
    let n = source.size;
    let threads = std::thread::available_parallelism()
        .map(|v| v.get())
        .unwrap_or(1)
        .clamp(1, 8);
    let mut npy: Vec<f32> = if job.npy {
        vec![0f32; frames * n * n * 3]
    } else {
        Vec::new()
    };
    let chunks: Vec<Result<Vec<(usize, Vec<f32>)>>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|w| {
                let (plan, lookup, frames_dir, bar) = (&plan, &lookup, &frames_dir, &bar);
                scope.spawn(move || -> Result<Vec<(usize, Vec<f32>)>> {
                    let mut kept = Vec::new();
                    for k in (w..frames).step_by(threads) {
                        let f = plan.frame(k, lookup.as_ref());
                        let path = frames_dir.join(format!("frame_{k:05}.png"));
                        std::fs::write(&path, encode_frame(&f, n, job.bits)?)
                            .map_err(|e| Error::io(&path, e))?;
                        if job.npy {
                            kept.push((k, f));
                        }
                        bar.inc(1);
                    }
                    Ok(kept)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(Error::Internal("a render thread panicked".into())))
            })
            .collect()
    });
    for c in chunks {
        for (k, f) in c? {
            npy[k * n * n * 3..(k + 1) * n * n * 3].copy_from_slice(&f);
        }
    }
    bar.finish_and_clear();
    if job.npy {
        use ndarray_npy::WriteNpyExt;
        let arr = ndarray::Array4::from_shape_vec((frames, n, n, 3), npy)
            .map_err(|e| Error::Internal(e.to_string()))?;
        let path = root.join("video.npy");
        let file = std::fs::File::create(&path).map_err(|e| Error::io(&path, e))?;
        arr.write_npy(std::io::BufWriter::new(file))
            .map_err(|e| Error::Internal(e.to_string()))?;
    }
    let mut csv = String::from("frame,time_s,ppg,fblood_scale\n");
    for k in 0..frames {
        csv.push_str(&format!(
            "{k},{:.6},{:.9},{:.9}\n",
            k as f64 / job.fps,
            p[k],
            scale[k]
        ));
    }
    write_atomic(&root.join("ppg.csv"), csv.as_bytes())?;
    let mask = video_mask(&source, &scene.video);
    let mask_img = image::GrayImage::from_raw(
        n as u32,
        n as u32,
        mask.iter().map(|&m| if m { 255 } else { 0 }).collect(),
    )
    .ok_or_else(|| Error::Internal("mask buffer".into()))?;
    write_atomic(
        &root.join("mask.png"),
        &crate::io::png_bytes(mask_img.into())?,
    )?;
    let path_name = if use_table { "table" } else { "full" };
    write_json(
        &root.join("meta.json"),
        &json!({
            "command": "synthesize",
            "job": job,
            "scene": scene,
            "seed": seed,
            "source": source.describe,
            "ppg": ppg.describe(),
            "frames": frames, "fps": job.fps, "size": n,
            "render_path": path_name,
            "exposure_gain": plan.exposure_gain,
            "table_size": table.as_ref().map(|t| t.size),
            "table_spot_check_max_abs_err_linear": table_err,
            "outputs": { "frames": "frames/frame_NNNNN.png, sRGB-encoded", "ppg.csv": "ground truth at the video rate: the PPG and the blood scale applied to frame k",
                         "mask.png": "skin pixels that stay inside the face under the scene's motion", "video.npy": if job.npy { "float32 [T, H, W, 3], the frames' values in [0, 1]" } else { "not written (--npy)" } },
            "versions": crate::io::versions(),
        }),
    )?;
    let out = staged.finish()?;
    Ok(Report {
        out,
        frames,
        size: n,
        seconds_taken: started.elapsed().as_secs_f64(),
        path: path_name,
        table_max_abs_err: table_err,
    })
}

/// Per-frame mean RGB over a mask, from a frames folder or a (T, H, W, 3) .npy.
pub fn mean_rgb(video: &Path, mask: Option<&Path>) -> Result<Vec<[f64; 3]>> {
    let mut frames: Vec<(usize, usize, Vec<f32>)> = Vec::new(); // (h, w, hwc)
    if video.is_dir() {
        let dir = if video.join("frames").is_dir() {
            video.join("frames")
        } else {
            video.to_path_buf()
        };
        let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
            .map_err(|e| Error::io(&dir, e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("png")))
            .collect();
        files.sort();
        if files.is_empty() {
            return Err(Error::input(&dir, "a folder of PNG frames"));
        }
        for f in files {
            let img =
                image::open(&f).map_err(|e| Error::input(&f, format!("a PNG frame ({e})")))?;
            let rgb = img.to_rgb32f();
            frames.push((rgb.height() as usize, rgb.width() as usize, rgb.into_raw()));
        }
    } else {
        use ndarray_npy::ReadNpyExt;
        let f = std::fs::File::open(video).map_err(|e| Error::io(video, e))?;
        let arr = ndarray::Array4::<f32>::read_npy(f)
            .map_err(|e| Error::input(video, format!("a float32 (T, H, W, 3) .npy video ({e})")))?;
        let (t, h, w, c) = arr.dim();
        if c != 3 {
            return Err(Error::input(
                video,
                format!("3 colour channels last, got {c}"),
            ));
        }
        for k in 0..t {
            frames.push((
                h,
                w,
                arr.index_axis(ndarray::Axis(0), k)
                    .iter()
                    .copied()
                    .collect(),
            ));
        }
    }
    let (h, w) = (frames[0].0, frames[0].1);
    if let Some(k) = frames.iter().position(|f| f.0 != h || f.1 != w) {
        return Err(Error::input(
            video,
            format!("frames of one size ({w}×{h}); frame {k} differs"),
        ));
    }
    let mask_path = mask.map(Path::to_path_buf).or_else(|| {
        let m = if video.is_dir() {
            video.join("mask.png")
        } else {
            video.with_file_name("mask.png")
        };
        m.is_file().then_some(m)
    });
    let mask: Vec<bool> = match &mask_path {
        Some(p) => {
            let img = image::open(p)
                .map_err(|e| Error::input(p, format!("a mask PNG ({e})")))?
                .to_luma8();
            if (img.width() as usize, img.height() as usize) != (w, h) {
                return Err(Error::input(
                    p,
                    format!(
                        "a {w}×{h} mask like the frames, got {}×{}",
                        img.width(),
                        img.height()
                    ),
                ));
            }
            img.pixels().map(|p| p[0] > 127).collect()
        }
        // No mask: every pixel that is not black in the first frame.
        None => (0..h * w)
            .map(|i| frames[0].2[i * 3..i * 3 + 3].iter().any(|v| *v > 0.0))
            .collect(),
    };
    let skin: Vec<usize> = (0..mask.len()).filter(|&i| mask[i]).collect();
    let count = skin.len();
    if count == 0 {
        return Err(Error::input(
            mask_path.as_deref().unwrap_or(video),
            "at least one skin pixel in the mask",
        ));
    }
    Ok(frames
        .iter()
        .map(|(_, _, f)| {
            let mut acc = [0.0; 3];
            for &i in &skin {
                for c in 0..3 {
                    acc[c] += f[i * 3 + c] as f64;
                }
            }
            acc.map(|v| v / count as f64)
        })
        .collect())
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
