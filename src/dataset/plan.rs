//! The dataset's plan: its identities and their splits, and every video's draws, all
//! deterministic from the config's seed and the video's index, so any shard computes the same
//! plan and `dataset.csv` is the same file from every process.

use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::dataset::config::{DatasetConfig, Range};
use crate::error::{Error, Result};
use crate::physics::skin::Preset;
use crate::video::ppg::{Signal, Synthetic, load_csv, resample};

/// Salts that keep the identity, split and video streams apart.
const IDENTITY_SALT: u64 = 0x1de7_1717;
const SPLIT_STREAM: u64 = u64::MAX;

/// Where an identity's face comes from.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum IdentitySource {
    /// `simulate`'s sample `index` (mesh layout) of seed `seed`.
    Simulated { seed: u64, index: usize },
    /// A face photo and its landmarks.
    Photo { image: PathBuf, landmarks: PathBuf },
}

#[derive(Debug, Clone, Serialize)]
pub struct Identity {
    pub name: String,
    pub source: IdentitySource,
    pub split: &'static str,
}

/// A video's PPG.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum PpgDraw {
    Synthetic { spec: String },
    Recording { file: PathBuf, offset_s: f64 },
}

/// Everything drawn for one video.
#[derive(Debug, Clone, Serialize)]
pub struct VideoDraw {
    pub index: usize,
    /// `subjectN` (N = index + 1), its folder name in every layout.
    pub subject: String,
    pub identity: usize,
    pub skin_type: u8,
    /// Where in the type's melanin range the face lands, and the level that is.
    pub skin_level_at: f64,
    pub fmel_level: f64,
    pub ppg: PpgDraw,
    /// The PPG at the video rate's heart rate (band-passed periodogram peak), BPM.
    pub mean_hr_bpm: f64,
    pub illuminant: String,
    pub camera: String,
    /// SH light: directional share, azimuth and elevation (degrees).
    pub sh: [f64; 3],
    /// Intensity flicker amplitude and frequency.
    pub flicker: [f64; 2],
    pub exposure_target: f64,
    pub full_well_e: f64,
    pub read_e: f64,
    pub motion_step_deg: f64,
    pub motion_max_deg: f64,
    /// The head velocity's correlation time, frames (0: the paper's walk).
    pub motion_smooth_frames: f64,
    pub background: f64,
    /// The face's height as a share of the frame's; None: the renderer's default.
    pub fill: Option<f64>,
    /// The skin's highlights: (f0, roughness); None without (`scene.specular_f0` [0, 0], or a
    /// draw of 0).
    pub specular: Option<[f64; 2]>,
    pub crf: Option<u32>,
    pub seed: u64,
}

/// The whole plan.
pub struct Plan {
    pub identities: Vec<Identity>,
    pub videos: Vec<VideoDraw>,
    /// Each recording read once: (path, signal).
    pub recordings: Vec<(PathBuf, Signal)>,
}

fn draw(rng: &mut ChaCha8Rng, r: Range) -> f64 {
    if r[1] > r[0] {
        rng.random_range(r[0]..=r[1])
    } else {
        r[0]
    }
}

/// The photos of `dir`: `NAME.png|jpg|jpeg` with `NAME_landmarks.csv`, sorted by name.
pub fn photos(dir: &Path) -> Result<Vec<(String, PathBuf, PathBuf)>> {
    let field = "identities.photos";
    let entries = std::fs::read_dir(dir).map_err(|e| {
        Error::invalid(
            field,
            format!("a folder of face photos: {} ({e})", dir.display()),
        )
    })?;
    let mut out = Vec::new();
    for e in entries {
        let p = e.map_err(|e| Error::io(dir, e))?.path();
        let ext = p
            .extension()
            .and_then(|x| x.to_str())
            .map(|x| x.to_ascii_lowercase());
        if !matches!(ext.as_deref(), Some("png" | "jpg" | "jpeg")) {
            continue;
        }
        let stem = p
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default();
        let lm = dir.join(format!("{stem}_landmarks.csv"));
        if !lm.is_file() {
            return Err(Error::invalid(
                field,
                format!(
                    "each photo with its landmarks: {} has no {}",
                    p.display(),
                    lm.display()
                ),
            ));
        }
        out.push((stem, p, lm));
    }
    out.sort();
    if out.is_empty() {
        return Err(Error::invalid(
            field,
            format!(
                "a folder with at least one face photo (.png/.jpg with NAME_landmarks.csv): {} has none",
                dir.display()
            ),
        ));
    }
    Ok(out)
}

/// The PPG recordings `dir` names (a CSV, or a folder's `*.csv`, sorted), each at least
/// `need_s` long.
fn recordings(dir: &Path, need_s: f64) -> Result<Vec<(PathBuf, Signal)>> {
    let field = "ppg.recordings";
    let files: Vec<PathBuf> = if dir.is_file() {
        vec![dir.to_path_buf()]
    } else {
        csv_files(dir, field)?
    };
    files
        .into_iter()
        .map(|f| {
            let s = load_csv(&f, None)?;
            if s.duration_s() < need_s {
                return Err(Error::invalid(
                    field,
                    format!(
                        "recordings at least as long as a video ({need_s:.2} s): {} is {:.2} s",
                        f.display(),
                        s.duration_s()
                    ),
                ));
            }
            Ok((f, s))
        })
        .collect()
}

/// The `*.csv` files of `dir`, sorted (at least one).
fn csv_files(dir: &Path, field: &str) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir).map_err(|e| {
        Error::invalid(
            field,
            format!("a folder of PPG CSVs: {} ({e})", dir.display()),
        )
    })?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().and_then(|x| x.to_str()) == Some("csv"))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(Error::invalid(
            field,
            format!("a folder with PPG CSVs: {} has none", dir.display()),
        ));
    }
    Ok(files)
}

/// The identities: simulated first, then the photos; each assigned a split by a seeded
/// shuffle (train first, then val, the rest test).
fn identities(c: &DatasetConfig) -> Result<Vec<Identity>> {
    let mut ids: Vec<Identity> = (0..c.identities.simulated)
        .map(|index| Identity {
            name: format!("sim_{index:05}"),
            source: IdentitySource::Simulated {
                seed: c.seed ^ IDENTITY_SALT,
                index,
            },
            split: "test",
        })
        .collect();
    if let Some(dir) = &c.identities.photos {
        for (name, image, landmarks) in photos(dir)? {
            ids.push(Identity {
                name: format!("photo_{name}"),
                source: IdentitySource::Photo { image, landmarks },
                split: "test",
            });
        }
    }
    let n = ids.len();
    let mut order: Vec<usize> = (0..n).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(c.seed);
    rng.set_stream(SPLIT_STREAM);
    for i in (1..n).rev() {
        order.swap(i, rng.random_range(0..=i));
    }
    let n_train = (c.split.train * n as f64).round() as usize;
    let n_val = ((c.split.val * n as f64).round() as usize).min(n - n_train.min(n));
    for (rank, &k) in order.iter().enumerate() {
        ids[k].split = if rank < n_train {
            "train"
        } else if rank < n_train + n_val {
            "val"
        } else {
            "test"
        };
    }
    Ok(ids)
}

/// The camera names `scene.cameras` resolves to.
fn cameras(c: &DatasetConfig) -> Result<Vec<String>> {
    let db = crate::spectra::CameraDatabase::load()?;
    if c.scene.cameras.len() == 1 && c.scene.cameras[0] == "all" {
        return Ok(db.names.clone());
    }
    c.scene
        .cameras
        .iter()
        .map(|n| {
            db.find(n).map(|i| db.names[i].clone()).map_err(|_| {
                Error::invalid(
                    "scene.cameras",
                    format!("database camera names (`inspect cameras`) or [\"all\"], got `{n}`"),
                )
            })
        })
        .collect()
}

impl Plan {
    /// Read what the config names and draw every video.
    pub fn new(c: &DatasetConfig, preset_of_photos: Option<Preset>) -> Result<Self> {
        let types = c.skin_types()?;
        let ids = identities(c)?;
        let frames = (c.seconds * c.fps).round() as usize;
        let recs = match &c.ppg.recordings {
            Some(d) => recordings(d, c.seconds + 1.0 / c.fps)?,
            None => Vec::new(),
        };
        let cams = cameras(c)?;
        let share = c
            .ppg
            .synthetic_share
            .unwrap_or(match (recs.is_empty(), c.ppg.hr_bpm) {
                (true, _) => 1.0,
                (false, None) => 0.0,
                (false, Some(_)) => 0.5,
            });
        let k = c.skin.per_identity;
        let mut videos = Vec::with_capacity(ids.len() * k);
        for index in 0..ids.len() * k {
            let identity = index / k;
            let preset = match ids[identity].source {
                IdentitySource::Photo { .. } => preset_of_photos.unwrap_or(c.preset),
                IdentitySource::Simulated { .. } => c.preset,
            };
            let mut rng = ChaCha8Rng::seed_from_u64(c.seed);
            rng.set_stream(index as u64);
            let skin_type = types[index % types.len()];
            let at: f64 = rng.random_range(0.0..=1.0);
            let fmel_level = crate::video::synthesize::retone::target_level(preset, skin_type, at)?;
            let ppg = if rng.random_bool(share) {
                let hr = draw(&mut rng, c.ppg.hr_bpm.unwrap_or([72.0, 72.0]));
                let hrv = draw(&mut rng, c.ppg.hrv.unwrap_or([0.03, 0.03]));
                let seed: u32 = rng.random();
                PpgDraw::Synthetic {
                    spec: format!("synthetic:hr={hr:.3},hrv={hrv:.4},seed={seed}"),
                }
            } else {
                let r = rng.random_range(0..recs.len());
                let spare = (recs[r].1.duration_s() - c.seconds - 1.0 / c.fps).max(0.0);
                let offset = (rng.random_range(0.0..=spare) * 100.0).floor() / 100.0;
                PpgDraw::Recording {
                    file: recs[r].0.clone(),
                    offset_s: offset,
                }
            };
            let illuminant = {
                let i = &c.scene.illuminants[rng.random_range(0..c.scene.illuminants.len())];
                if i == "daylight" {
                    format!("d:{:.0}", draw(&mut rng, c.scene.cct_k))
                } else {
                    i.clone()
                }
            };
            let camera = cams[rng.random_range(0..cams.len())].clone();
            let m = c.scene.sh_max_deg;
            let sh = [
                draw(&mut rng, c.scene.sh_strength),
                draw(&mut rng, [-m, m]),
                draw(&mut rng, [-0.5 * m, 0.5 * m]),
            ];
            let flicker = [
                draw(&mut rng, c.scene.flicker),
                draw(&mut rng, c.scene.flicker_hz),
            ];
            let d = &c.scene;
            let mut v = VideoDraw {
                index,
                subject: format!("subject{}", index + 1),
                identity,
                skin_type,
                skin_level_at: at,
                fmel_level,
                ppg,
                mean_hr_bpm: 0.0,
                illuminant,
                camera,
                sh,
                flicker,
                exposure_target: draw(&mut rng, d.exposure_target),
                full_well_e: draw(&mut rng, d.full_well_e),
                read_e: draw(&mut rng, d.read_e),
                motion_step_deg: draw(&mut rng, d.motion_step_deg),
                motion_max_deg: draw(&mut rng, d.motion_max_deg),
                background: draw(&mut rng, d.background),
                crf: c
                    .encode
                    .as_ref()
                    .map(|e| draw(&mut rng, e.crf).round() as u32),
                seed: rng.random(),
                specular: None,
                motion_smooth_frames: 0.0,
                fill: None,
            };
            // Drawn last, and only when asked for, so a config without highlights draws the
            // same videos as before they existed.
            if d.specular_f0[1] > 0.0 {
                let f0 = draw(&mut rng, d.specular_f0);
                let roughness = draw(&mut rng, d.specular_roughness);
                v.specular = (f0 > 0.0).then_some([f0, roughness]);
            }
            // The same: drawn only when asked for.
            if d.motion_smooth_frames[1] > 0.0 {
                v.motion_smooth_frames = draw(&mut rng, d.motion_smooth_frames);
            }
            if d.fill[1] > 0.0 {
                v.fill = Some(draw(&mut rng, d.fill));
            }
            let p = ppg_at_rate(&v.ppg, &recs, c.fps, frames)?;
            v.mean_hr_bpm =
                crate::video::synthesize::plan::ppg_mean_hr_bpm(&p, c.fps).unwrap_or(f64::NAN);
            videos.push(v);
        }
        Ok(Self {
            identities: ids,
            videos,
            recordings: recs,
        })
    }

    /// `dataset.csv`: one row per video.
    pub fn csv(&self) -> String {
        let mut s = String::from(
            "index,subject,identity,source,skin_type,fmel_level,mean_hr_bpm,ppg_source,ppg_offset_s,camera,light,seed,split,encoding\n",
        );
        for v in &self.videos {
            let id = &self.identities[v.identity];
            let source = match id.source {
                IdentitySource::Simulated { .. } => "simulated",
                IdentitySource::Photo { .. } => "photo",
            };
            let (ppg, offset) = match &v.ppg {
                PpgDraw::Synthetic { spec } => (spec.replace(',', ";"), String::new()),
                PpgDraw::Recording { file, offset_s } => (
                    file.file_name()
                        .map(|f| f.to_string_lossy().to_string())
                        .unwrap_or_default(),
                    format!("{offset_s:.2}"),
                ),
            };
            s.push_str(&format!(
                "{},{},{},{},{},{:.5},{:.2},{},{},\"{}\",{},{},{},{}\n",
                v.index,
                v.subject,
                id.name,
                source,
                crate::simulate::FITZPATRICK_NAMES[v.skin_type as usize - 1],
                v.fmel_level,
                v.mean_hr_bpm,
                ppg,
                offset,
                v.camera,
                v.illuminant,
                v.seed,
                id.split,
                v.crf
                    .map_or("lossless".to_string(), |c| format!("h264 crf {c}"))
            ));
        }
        s
    }
}

/// A drawn PPG at `fps`, `frames` samples.
pub fn ppg_at_rate(
    p: &PpgDraw,
    recs: &[(PathBuf, Signal)],
    fps: f64,
    frames: usize,
) -> Result<Vec<f64>> {
    match p {
        PpgDraw::Synthetic { spec } => Ok(Synthetic::parse(spec)?.generate(fps, frames)),
        PpgDraw::Recording { file, offset_s } => {
            let s = &recs
                .iter()
                .find(|(f, _)| f == file)
                .ok_or_else(|| Error::Internal(format!("recording {} not read", file.display())))?
                .1;
            let i0 = ((offset_s * s.rate_hz).round() as usize).min(s.samples.len());
            let cut = Signal {
                rate_hz: s.rate_hz,
                samples: s.samples[i0..].to_vec(),
            };
            resample(&cut, fps, frames).map_err(|e| match e {
                Error::Invalid { expected, .. } => Error::input(file, expected),
                other => other,
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(extra: &str) -> DatasetConfig {
        let text = format!(
            "seed = 5\nseconds = 4.0\nlayouts = [\"biofacenet\"]\n[identities]\nsimulated = 3\n[skin]\ntypes = [\"I\", \"VI\"]\nper_identity = 2\n[ppg]\nhr_bpm = [50.0, 120.0]\n[scene]\nsh_strength = [0.1, 0.5]\nsh_max_deg = 30.0\n{extra}"
        );
        DatasetConfig::from_toml(&text, Path::new("dataset.toml")).unwrap()
    }

    #[test]
    fn highlights_are_drawn_only_when_asked_and_leave_the_other_draws_alone() {
        let plain = Plan::new(&config(""), None).unwrap();
        assert!(plain.videos.iter().all(|v| v.specular.is_none()));
        let glossy = Plan::new(
            &config("specular_f0 = [0.01, 0.04]\nspecular_roughness = [0.25, 0.5]\n"),
            None,
        )
        .unwrap();
        assert_eq!(plain.videos.len(), glossy.videos.len());
        for (a, b) in plain.videos.iter().zip(&glossy.videos) {
            let [f0, m] = b.specular.unwrap();
            assert!(
                (0.01..=0.04).contains(&f0) && (0.25..=0.5).contains(&m),
                "{f0} {m}"
            );
            let mut b = b.clone();
            b.specular = None;
            assert_eq!(format!("{a:?}"), format!("{b:?}"));
        }
    }

    #[test]
    fn smooth_motion_is_drawn_only_when_asked_and_leaves_the_other_draws_alone() {
        let plain = Plan::new(&config(""), None).unwrap();
        assert!(plain.videos.iter().all(|v| v.motion_smooth_frames == 0.0));
        let smooth = Plan::new(&config("motion_smooth_frames = [5.0, 30.0]\n"), None).unwrap();
        for (a, b) in plain.videos.iter().zip(&smooth.videos) {
            assert!((5.0..=30.0).contains(&b.motion_smooth_frames));
            let mut b = b.clone();
            b.motion_smooth_frames = 0.0;
            assert_eq!(format!("{a:?}"), format!("{b:?}"));
        }
    }

    #[test]
    fn framing_is_drawn_only_when_asked_and_leaves_the_other_draws_alone() {
        let plain = Plan::new(&config(""), None).unwrap();
        assert!(plain.videos.iter().all(|v| v.fill.is_none()));
        let framed = Plan::new(&config("fill = [0.35, 0.5]\n"), None).unwrap();
        for (a, b) in plain.videos.iter().zip(&framed.videos) {
            assert!((0.35..=0.5).contains(&b.fill.unwrap()));
            let mut b = b.clone();
            b.fill = None;
            assert_eq!(format!("{a:?}"), format!("{b:?}"));
        }
        for bad in ["[0.05, 0.5]", "[0.5, 0.4]", "[0.5, 3.0]"] {
            let text = format!(
                "seed = 5\nseconds = 4.0\nlayouts = [\"biofacenet\"]\n[identities]\nsimulated = 1\n[skin]\ntypes = [\"I\"]\nper_identity = 1\n[ppg]\nhr_bpm = [50.0, 120.0]\n[scene]\nfill = {bad}\n"
            );
            let e = DatasetConfig::from_toml(&text, Path::new("dataset.toml")).unwrap_err();
            assert!(e.to_string().contains("scene.fill"), "{bad}: {e}");
        }
    }
}
