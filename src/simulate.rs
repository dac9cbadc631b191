//! `biofacenet simulate`: synthetic UV albedo maps with exact ground truth.
//!
//! Each sample draws a Fitzpatrick type (I–VI in equal shares), smooth face-like melanin and
//! blood fields (low-frequency tone variation, freckles and moles, redder cheeks and lips), an
//! illuminant (a softmax mixture dominated by A, a daylight D(T) or one of F1..F12) and a camera
//! (PCA weights b or one of the 28 database cameras), and renders the albedo with the analytic
//! f64 model on a finer spectral grid than the decoder uses, so a model is never tested on its
//! own discretisation.

use std::path::Path;

use ndarray::Array2;
use ndarray_npy::WriteNpyExt;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::io::{StagedDir, write_atomic, write_json};
use crate::physics::camera::{self, CameraPca, PcaVariant, Rgb};
use crate::physics::image::{linear_to_srgb, render_pixel};
use crate::physics::light::{LightBasis, N_ILLUMINANTS};
use crate::physics::skin::{FBLOOD_MAX, Preset, SkinModel};
use crate::scene::{FixedCamera, Scene};
use crate::spectra::{CameraDatabase, Grid};

/// Names of the 14 mixture components, in logit order.
pub const ILLUMINANT_NAMES: [&str; N_ILLUMINANTS] = [
    "A", "D", "F1", "F2", "F3", "F4", "F5", "F6", "F7", "F8", "F9", "F10", "F11", "F12",
];

/// Base melanin fraction ranges per Fitzpatrick type I..VI (within the paper's 1.3–43 %).
pub const FITZPATRICK_FMEL: [(f64, f64); 6] = [
    (0.013, 0.03),
    (0.03, 0.06),
    (0.06, 0.11),
    (0.11, 0.18),
    (0.18, 0.28),
    (0.28, 0.40),
];
/// The `layered` preset's ranges, calibrated so each type's mean colour (D65, CIELAB) lands in
/// measured skin's (`bench --only fidelity`): light I–II, medium III–IV, dark V, darkest VI.
pub const FITZPATRICK_FMEL_LAYERED: [(f64, f64); 6] = [
    (0.028, 0.042),
    (0.042, 0.058),
    (0.058, 0.076),
    (0.076, 0.096),
    (0.15, 0.2),
    (0.22, 0.28),
];
/// Base dermal blood fraction range: `paper`/`bioface`, `layered` (its reticular dermis).
pub const FBLOOD_BASE: (f64, f64) = (0.01, 0.03);
pub const FBLOOD_BASE_LAYERED: (f64, f64) = (0.02, 0.032);

/// The base melanin ranges per type and the base blood range a preset's simulation draws from.
pub fn type_ranges(preset: Preset) -> ([(f64, f64); 6], (f64, f64)) {
    match preset {
        Preset::Layered => (FITZPATRICK_FMEL_LAYERED, FBLOOD_BASE_LAYERED),
        Preset::Paper | Preset::Bioface => (FITZPATRICK_FMEL, FBLOOD_BASE),
    }
}
/// Measured skin colour by group (what `layered`'s type ranges are calibrated to; `bench --only
/// fidelity` checks them): a group's name, the types it holds, L*, a*, b* ranges (Xiao et al. 2017; ISSA
/// summaries; the table).
pub struct Measured {
    pub name: &'static str,
    pub types: &'static [u8],
    pub l: (f64, f64),
    pub a: (f64, f64),
    pub b: (f64, f64),
}

/// Light, medium, dark, darkest (a* "about 10–11 in every group": 9–12 accepted).
pub const MEASURED: [Measured; 4] = [
    Measured {
        name: "light",
        types: &[1, 2],
        l: (60.0, 65.0),
        a: (9.0, 12.0),
        b: (14.0, 15.0),
    },
    Measured {
        name: "medium",
        types: &[3, 4],
        l: (53.0, 59.0),
        a: (9.0, 12.0),
        b: (16.0, 19.0),
    },
    Measured {
        name: "dark",
        types: &[5],
        l: (33.0, 46.0),
        a: (9.0, 12.0),
        b: (10.0, 19.0),
    },
    Measured {
        name: "darkest",
        types: &[6],
        l: (27.0, 46.0),
        a: (9.0, 12.0),
        b: (13.0, 15.0),
    },
];

pub const FITZPATRICK_NAMES: [&str; 6] = ["I", "II", "III", "IV", "V", "VI"];

/// The Fitzpatrick group (I–II, III–IV, V–VI) of a type 1..=6.
pub fn fitzpatrick_group(skin_type: u8) -> &'static str {
    match skin_type {
        1 | 2 => "I-II",
        3 | 4 => "III-IV",
        _ => "V-VI",
    }
}

/// The ground truth of one sample (`truth/ID.json`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Truth {
    pub id: String,
    /// Fitzpatrick type 1..=6.
    pub skin_type: u8,
    pub fmel_base: f64,
    pub fblood_base: f64,
    /// Mixture weights over `ILLUMINANT_NAMES` and the daylight CCT.
    pub light_weights: Vec<f64>,
    pub cct_k: f64,
    /// PCA weights b, when the camera is the PCA model.
    pub camera_b: Option<[f64; 2]>,
    /// Database camera name, when a real camera was drawn.
    pub camera_name: Option<String>,
}

/// One rendered sample: linear sRGB [H·W·3], maps [H·W], mask [H·W].
pub struct Sample {
    pub truth: Truth,
    pub linear_rgb: Vec<f64>,
    pub fmel: Vec<f32>,
    pub fblood: Vec<f32>,
    pub mask: Vec<bool>,
}

pub use crate::random::normal;

/// A smooth random field with unit-order amplitude: a sum of low-frequency plane waves.
struct LowFreq {
    waves: Vec<(f64, f64, f64, f64)>,
}

impl LowFreq {
    fn new(rng: &mut ChaCha8Rng, n: usize, max_cycles: f64) -> Self {
        let waves = (0..n)
            .map(|_| {
                let a = normal(rng) / (n as f64).sqrt();
                let fx = rng.random_range(-max_cycles..max_cycles);
                let fy = rng.random_range(-max_cycles..max_cycles);
                (a, fx, fy, rng.random_range(0.0..std::f64::consts::TAU))
            })
            .collect();
        Self { waves }
    }

    fn at(&self, x: f64, y: f64) -> f64 {
        self.waves
            .iter()
            .map(|&(a, fx, fy, p)| a * (std::f64::consts::TAU * (fx * x + fy * y) + p).cos())
            .sum()
    }
}

fn gauss(dx: f64, dy: f64, sigma: f64) -> f64 {
    (-(dx * dx + dy * dy) / (2.0 * sigma * sigma)).exp()
}

/// The spectral grid simulation renders on: finer than the decoder's step.
pub fn render_step(decoder_step_nm: u32) -> u32 {
    if decoder_step_nm >= 10 && Grid::new(decoder_step_nm / 2).is_ok() {
        decoder_step_nm / 2
    } else {
        1
    }
}

/// Where a sample's face lies in the UV map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Layout {
    /// An ellipse filling the map (the training sets' layout).
    #[default]
    Flat,
    /// The embedded face mesh's UV layout: skin where its triangles are, cheeks, lips and eyes
    /// at its landmarks, so a render on the mesh puts them where they belong.
    Mesh,
}

/// The mesh layout's parts, in UV (v downward; `data/mesh/README.md`'s landmark table):
/// cheek centres (landmarks 205 / 425), the lips' centre between landmarks 0 and 17 and their
/// half-width to the mouth corners (61 / 291); the eyes and mouth opening are
/// `render::mesh::CANONICAL_EYES` and `CANONICAL_MOUTH_OPENING`.
const MESH_CHEEKS: [(f64, f64); 2] = [(0.320, 0.571), (0.680, 0.571)];
const MESH_LIPS: (f64, f64, f64, f64) = (0.5, 0.695, 0.118, 0.042);

/// The UV texels the embedded mesh covers, `size`² (the mesh UV triangles rasterised).
fn mesh_uv_cover(size: usize) -> Result<Vec<bool>> {
    use crate::render::raster::{NONE, rasterize_uv};
    let mesh = crate::render::mesh::Mesh::canonical()?;
    let f = rasterize_uv(&mesh.uvs, &mesh.uv_tris, size);
    Ok(f.tri.iter().map(|&t| t != NONE).collect())
}

/// Everything that stays fixed across samples.
pub struct Simulator {
    pub size: usize,
    pub scene: Scene,
    pub grid: Grid,
    /// The face's UV layout and, for the mesh layout, the texels its triangles cover.
    pub layout: Layout,
    mesh_cover: Option<Vec<bool>>,
    skin: SkinModel,
    light: LightBasis,
    db: CameraDatabase,
    pca: CameraPca,
    cmf: Rgb<Vec<f64>>,
}

/// A light spectrum, camera sensitivities and the camera-to-sRGB matrix.
type LightCamera = (Vec<f64>, Rgb<Vec<f64>>, [[f64; 3]; 3]);

/// A drawn camera: PCA weights b (or None), a database camera's name (or None), sensitivities.
type CameraDraw = (Option<[f64; 2]>, Option<String>, Rgb<Vec<f64>>);

impl Simulator {
    pub fn new(size: usize, scene: &Scene) -> Result<Self> {
        if !(8..=1024).contains(&size) {
            return Err(Error::invalid(
                "size",
                format!("8..=1024 pixels, got {size}"),
            ));
        }
        let grid = Grid::new(render_step(scene.spectral.step_nm))?;
        let db = CameraDatabase::load()?;
        Ok(Self {
            size,
            scene: scene.clone(),
            skin: SkinModel::new(scene.spectral.preset, &grid)?,
            light: LightBasis::new(&grid)?,
            pca: CameraPca::compute(&db, PcaVariant::Biofaces)?,
            cmf: camera::cmf_on_grid(&grid)?,
            db,
            grid,
            layout: Layout::Flat,
            mesh_cover: None,
        })
    }

    /// The same simulator with the face in `layout`.
    pub fn with_layout(mut self, layout: Layout) -> Result<Self> {
        self.mesh_cover = match layout {
            Layout::Flat => None,
            Layout::Mesh => Some(mesh_uv_cover(self.size)?),
        };
        self.layout = layout;
        Ok(self)
    }

    /// Whether texel (x, y) (UV units) is skin, and the cheek, lip centres for the layout.
    fn skin_at(&self, k: usize, x: f64, y: f64, face: (f64, f64, f64, f64), eye_y: f64) -> bool {
        let inside_ell = |(cx, cy, rx, ry): (f64, f64, f64, f64)| {
            ((x - cx) / rx).powi(2) + ((y - cy) / ry).powi(2) <= 1.0
        };
        match &self.mesh_cover {
            Some(cover) => cover[k] && !crate::render::mesh::in_canonical_opening(x, y),
            None => {
                let eye = |ex: f64| ((x - ex) / 0.07).powi(2) + ((y - eye_y) / 0.035).powi(2) < 1.0;
                inside_ell(face) && !eye(0.34) && !eye(0.66)
            }
        }
    }

    /// Sample `index` of the dataset with `seed` (independent ChaCha stream per sample).
    pub fn sample(&self, seed: u64, index: usize) -> Result<Sample> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(index as u64);
        let n = self.size;
        let skin_type = (index % 6) as u8 + 1;
        let (fmel_ranges, (blo, bhi)) = type_ranges(self.scene.spectral.preset);
        let (lo, hi) = fmel_ranges[skin_type as usize - 1];
        let fmel_base = rng.random_range(lo..hi);
        let fblood_base = rng.random_range(blo..bhi);
        let tone = LowFreq::new(&mut rng, 6, 2.5);
        let flush = LowFreq::new(&mut rng, 6, 2.5);
        // Freckles (more on light skin) and moles, in pixel units.
        let px = 1.0 / n as f64;
        let n_freckles = rng.random_range(0..if skin_type <= 2 { 40 } else { 12 });
        let freckles: Vec<(f64, f64, f64, f64)> = (0..n_freckles)
            .map(|_| {
                (
                    rng.random_range(0.15..0.85),
                    rng.random_range(0.2..0.8),
                    rng.random_range(0.6..1.5) * px,
                    fmel_base * rng.random_range(0.3..1.0),
                )
            })
            .collect();
        let n_moles = rng.random_range(0..4);
        let moles: Vec<(f64, f64, f64, f64)> = (0..n_moles)
            .map(|_| {
                (
                    rng.random_range(0.15..0.85),
                    rng.random_range(0.2..0.85),
                    rng.random_range(1.0..2.5) * px,
                    rng.random_range(0.05..0.2),
                )
            })
            .collect();
        let cheeks = rng.random_range(0.005..0.02);
        let lips = rng.random_range(0.015..0.03);
        let jitter = |rng: &mut ChaCha8Rng| rng.random_range(-0.02..0.02);
        let (cx, cy, rx, ry) = (
            0.5 + jitter(&mut rng),
            0.52 + jitter(&mut rng),
            0.40 + jitter(&mut rng),
            0.46 + jitter(&mut rng),
        );
        let eye_y = 0.42 + jitter(&mut rng);

        let (light_weights, cct_k, e) = self.draw_light(&mut rng)?;
        let (camera_b, camera_name, s) = self.draw_camera(&mut rng)?;
        let t = camera::t_matrix(&s, &self.cmf)?;

        let mut fmel = vec![0f32; n * n];
        let mut fblood = vec![0f32; n * n];
        let mut mask = vec![false; n * n];
        let mut linear_rgb = vec![0f64; n * n * 3];
        for yi in 0..n {
            for xi in 0..n {
                let (x, y) = ((xi as f64 + 0.5) * px, (yi as f64 + 0.5) * px);
                let k = yi * n + xi;
                let mut m = fmel_base * (0.15 * tone.at(x, y)).exp();
                for &(fx, fy, s, a) in freckles.iter().chain(&moles) {
                    m += a * gauss(x - fx, y - fy, s);
                }
                let mut b = fblood_base * (0.15 * flush.at(x, y)).exp();
                let ([(c0x, c0y), (c1x, c1y)], (lx, ly, lrx, lry)) = match self.layout {
                    Layout::Flat => ([(0.3, 0.62), (0.7, 0.62)], (0.5, 0.8, 0.12, 0.035)),
                    Layout::Mesh => (MESH_CHEEKS, MESH_LIPS),
                };
                b += cheeks * (gauss(x - c0x, y - c0y, 0.09) + gauss(x - c1x, y - c1y, 0.09));
                b += lips * (-(((x - lx) / lrx).powi(2) + ((y - ly) / lry).powi(2))).exp();
                let (m, b) = (m.clamp(0.001, 0.42), b.clamp(0.002, FBLOOD_MAX - 0.001));
                fmel[k] = m as f32;
                fblood[k] = b as f32;
                mask[k] = self.skin_at(k, x, y, (cx, cy, rx, ry), eye_y);
                if mask[k] {
                    let p = render_pixel(&self.skin.reflectance(m, b), &e, &s, &t);
                    linear_rgb[k * 3..k * 3 + 3].copy_from_slice(&p.linear_srgb);
                }
            }
        }
        let truth = Truth {
            id: format!("sim_{index:05}"),
            skin_type,
            fmel_base,
            fblood_base,
            light_weights: light_weights.to_vec(),
            cct_k,
            camera_b,
            camera_name,
        };
        Ok(Sample {
            truth,
            linear_rgb,
            fmel,
            fblood,
            mask,
        })
    }

    /// Render samples 0..count on every core (rayon, a chunk of 32 at a time) and hand each,
    /// in order, to `f`.
    pub fn for_each_sample(
        &self,
        seed: u64,
        count: usize,
        mut f: impl FnMut(Sample) -> Result<()>,
    ) -> Result<()> {
        use rayon::prelude::*;
        for start in (0..count).step_by(SAMPLE_CHUNK) {
            let end = (start + SAMPLE_CHUNK).min(count);
            let samples: Vec<Result<Sample>> = (start..end)
                .into_par_iter()
                .map(|i| self.sample(seed, i))
                .collect();
            for sample in samples {
                f(sample?)?;
            }
        }
        Ok(())
    }

    fn draw_light(&self, rng: &mut ChaCha8Rng) -> Result<([f64; N_ILLUMINANTS], f64, Vec<f64>)> {
        if let Some(ill) = self.scene.fixed_light()? {
            let (w, cct) = ill.one_hot();
            return Ok((w, cct, self.light.mixture(&w, cct)));
        }
        let dominant = match rng.random_range(0..3) {
            0 => 0,
            1 => 1,
            _ => rng.random_range(2..N_ILLUMINANTS),
        };
        let mut logits: [f64; N_ILLUMINANTS] = std::array::from_fn(|_| 0.5 * normal(rng));
        logits[dominant] += 3.0;
        let mx = logits.iter().cloned().fold(f64::MIN, f64::max);
        let ex = logits.map(|z| (z - mx).exp());
        let sum: f64 = ex.iter().sum();
        let w = ex.map(|v| v / sum);
        let cct = rng.random_range(4000.0..25000.0);
        Ok((w, cct, self.light.mixture(&w, cct)))
    }

    /// A camera: PCA weights b or a database camera's name, and its sensitivities.
    fn draw_camera(&self, rng: &mut ChaCha8Rng) -> Result<CameraDraw> {
        match self.scene.fixed_camera()? {
            Some(FixedCamera::Named(name)) => {
                let i = self.db.find(&name)?;
                Ok((
                    None,
                    Some(self.db.names[i].clone()),
                    camera::named_sensitivities(&self.db, i, &self.grid, true),
                ))
            }
            Some(FixedCamera::Pca(b)) => Ok((Some(b), None, self.pca.sensitivities(b, &self.grid))),
            None if rng.random_bool(0.5) => {
                let b = [rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0)];
                Ok((Some(b), None, self.pca.sensitivities(b, &self.grid)))
            }
            None => {
                let i = rng.random_range(0..self.db.names.len());
                Ok((
                    None,
                    Some(self.db.names[i].clone()),
                    camera::named_sensitivities(&self.db, i, &self.grid, true),
                ))
            }
        }
    }
}

impl Simulator {
    /// The light spectrum, camera sensitivities and camera-to-sRGB matrix a truth record names.
    fn truth_light_camera(&self, t: &Truth) -> Result<LightCamera> {
        let (e, s) = truth_spectra(t, &self.light, &self.db, &self.pca, &self.grid)?;
        let t_mat = camera::t_matrix(&s, &self.cmf)?;
        Ok((e, s, t_mat))
    }

    /// How many of `sample`'s skin pixels show a change in their blood: scaling the pixel's
    /// fblood by `factor` under the sample's own light and camera changes its sRGB colour by
    /// more than one 8-bit code in some channel. Returns (such pixels, skin pixels).
    pub fn blood_visible(&self, sample: &Sample, factor: f64) -> Result<(usize, usize)> {
        let (e, s, t) = self.truth_light_camera(&sample.truth)?;
        let (mut visible, mut skin) = (0, 0);
        for k in (0..sample.mask.len()).filter(|&k| sample.mask[k]) {
            skin += 1;
            let (m, b) = (sample.fmel[k] as f64, sample.fblood[k] as f64);
            let other = render_pixel(&self.skin.reflectance(m, b * factor), &e, &s, &t);
            let code = |v: f64| 255.0 * linear_to_srgb(v);
            let changed = (0..3).any(|c| {
                (code(sample.linear_rgb[k * 3 + c]) - code(other.linear_srgb[c])).abs() > 1.0
            });
            visible += changed as usize;
        }
        Ok((visible, skin))
    }
}

/// The light spectrum and camera sensitivities a truth record names, on `grid`.
fn truth_spectra(
    truth: &Truth,
    light: &LightBasis,
    db: &CameraDatabase,
    pca: &CameraPca,
    grid: &Grid,
) -> Result<(Vec<f64>, Rgb<Vec<f64>>)> {
    let weights: [f64; N_ILLUMINANTS] =
        truth.light_weights.clone().try_into().map_err(|_| {
            Error::invalid("light_weights", format!("{N_ILLUMINANTS} light weights"))
        })?;
    let cam = match (&truth.camera_name, truth.camera_b) {
        (Some(n), _) => camera::named_sensitivities(db, db.find(n)?, grid, true),
        (None, Some(b)) => pca.sensitivities(b, grid),
        (None, None) => return Err(Error::invalid("camera", "a camera_name or camera_b")),
    };
    Ok((light.mixture(&weights, truth.cct_k), cam))
}

/// The light spectrum and camera of a simulated truth record, on `grid`.
pub fn light_and_camera(truth: &Truth, grid: &Grid) -> Result<(Vec<f64>, Rgb<Vec<f64>>)> {
    let db = CameraDatabase::load()?;
    let pca = CameraPca::compute(&db, PcaVariant::Biofaces)?;
    truth_spectra(truth, &LightBasis::new(grid)?, &db, &pca, grid)
}

/// The seed, scene, size and layout a simulated set was made with (its `manifest.json`), or
/// None for a folder `simulate` did not write.
pub fn manifest_seed_scene(dir: &Path) -> Result<Option<(u64, Scene, usize, Layout)>> {
    let path = dir.join("manifest.json");
    if !path.is_file() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
    let v: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| Error::input(&path, format!("a JSON manifest ({e})")))?;
    if v["command"] != "simulate" {
        return Ok(None);
    }
    let field = |name: &str| Error::input(&path, format!("a simulate manifest with `{name}`"));
    let seed = v["options"]["seed"]
        .as_u64()
        .ok_or_else(|| field("options.seed"))?;
    let size = v["options"]["size"]
        .as_u64()
        .ok_or_else(|| field("options.size"))? as usize;
    let scene: Scene = serde_json::from_value(v["scene"].clone()).map_err(|_| field("scene"))?;
    let layout: Layout = match v["options"].get("layout") {
        Some(l) => serde_json::from_value(l.clone()).map_err(|_| field("options.layout"))?,
        None => Layout::Flat,
    };
    Ok(Some((seed, scene, size, layout)))
}

/// 16-bit sRGB-encoded RGB PNG bytes of linear values [H·W·3].
pub fn encode_png16(linear_rgb: &[f64], size: usize) -> Result<Vec<u8>> {
    let data: Vec<u16> = linear_rgb
        .iter()
        .map(|&v| (linear_to_srgb(v) * 65535.0).round() as u16)
        .collect();
    let img = image::ImageBuffer::<image::Rgb<u16>, _>::from_raw(size as u32, size as u32, data)
        .ok_or_else(|| Error::Internal("image buffer size".into()))?;
    crate::io::png_bytes(img.into())
}

fn encode_mask(mask: &[bool], size: usize) -> Result<Vec<u8>> {
    let data: Vec<u8> = mask.iter().map(|&m| if m { 255 } else { 0 }).collect();
    let img = image::GrayImage::from_raw(size as u32, size as u32, data)
        .ok_or_else(|| Error::Internal("mask size".into()))?;
    crate::io::png_bytes(img.into())
}

/// f32 .npy bytes of an [H, W] map.
pub fn encode_npy(map: &[f32], size: usize) -> Result<Vec<u8>> {
    let arr = Array2::from_shape_vec((size, size), map.to_vec())
        .map_err(|e| Error::Internal(e.to_string()))?;
    let mut bytes = Vec::new();
    arr.write_npy(&mut bytes)
        .map_err(|e| Error::Internal(e.to_string()))?;
    Ok(bytes)
}

/// Options of `biofacenet simulate`.
#[derive(Debug, Clone, Serialize)]
pub struct SimulateOptions {
    pub count: usize,
    pub size: usize,
    pub seed: u64,
    pub force: bool,
    pub progress: bool,
    /// The face's UV layout (`flat` unless said).
    pub layout: Layout,
}

/// Samples rendered at once by `Simulator::for_each_sample` (memory: 32 samples).
const SAMPLE_CHUNK: usize = 32;

/// Write a simulated dataset to `out` (built aside and moved into place when complete).
pub fn simulate(out: &Path, scene: &Scene, opts: &SimulateOptions) -> Result<Vec<Truth>> {
    if opts.count == 0 {
        return Err(Error::invalid("count", "at least 1 sample"));
    }
    let sim = Simulator::new(opts.size, scene)?.with_layout(opts.layout)?;
    let staged = StagedDir::new(out, opts.force)?;
    let root = staged.path().to_path_buf();
    for sub in ["albedo", "truth", "mask"] {
        std::fs::create_dir_all(root.join(sub)).map_err(|e| Error::io(root.join(sub), e))?;
    }
    let bar = crate::progress::bar(opts.count as u64, "simulate", opts.progress);
    // Every sample is rendered, encoded and written on every core (rayon); order and
    // content depend only on the seed, not on the threads.
    use rayon::prelude::*;
    let truths = (0..opts.count)
        .into_par_iter()
        .map(|i| -> Result<Truth> {
            let sample = sim.sample(opts.seed, i)?;
            let id = &sample.truth.id;
            write_atomic(
                &root.join("albedo").join(format!("{id}.png")),
                &encode_png16(&sample.linear_rgb, opts.size)?,
            )?;
            write_atomic(
                &root.join("mask").join(format!("{id}.png")),
                &encode_mask(&sample.mask, opts.size)?,
            )?;
            write_atomic(
                &root.join("truth").join(format!("{id}_fmel.npy")),
                &encode_npy(&sample.fmel, opts.size)?,
            )?;
            write_atomic(
                &root.join("truth").join(format!("{id}_fblood.npy")),
                &encode_npy(&sample.fblood, opts.size)?,
            )?;
            write_json(
                &root.join("truth").join(format!("{id}.json")),
                &sample.truth,
            )?;
            bar.inc(1);
            Ok(sample.truth)
        })
        .collect::<Result<Vec<Truth>>>()?;
    bar.finish_and_clear();
    let manifest = serde_json::json!({
        "command": "simulate",
        "versions": crate::io::versions(),
        "options": opts,
        "scene": scene,
        "render_step_nm": sim.grid.step_nm(),
        "encoding": "sRGB (IEC 61966-2-1), 16-bit PNG; linear sRGB in the decoder's scale (a perfect white reflector has Y = 0.3425)",
        "illuminant_names": ILLUMINANT_NAMES,
        "samples": truths.iter().map(|t| serde_json::json!({"id": t.id, "skin_type": FITZPATRICK_NAMES[t.skin_type as usize - 1]})).collect::<Vec<_>>(),
    });
    write_json(&root.join("manifest.json"), &manifest)?;
    staged.finish()?;
    Ok(truths)
}
