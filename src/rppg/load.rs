//! Video folders as the networks read them: our `synthesize` / `dataset` folders
//! (frames/frame_NNNNN.png, ppg.csv, mask.png, meta.json), the UBFC-rPPG layout (vid.avi,
//! ground_truth.txt line 1) and PURE's (`NN-NN/NN-NN/*.png` frames and `NN-NN/NN-NN.json`, its
//! `/FullPackage` waveform stretched to the frame count as rPPG-Toolbox's `resample_ppg` does).

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// A video in memory: 8-bit RGB frames [T·H·W·3], its PPG one value per frame, the skin
/// mask if it has one, and its Fitzpatrick type if its meta.json says.
pub struct Video {
    pub name: String,
    pub width: usize,
    pub height: usize,
    pub frames: Vec<u8>,
    pub ppg: Vec<f64>,
    pub mask: Option<Vec<bool>>,
    pub skin_type: Option<u8>,
    pub fps: f64,
}

impl Video {
    pub fn len(&self) -> usize {
        self.ppg.len()
    }

    pub fn is_empty(&self) -> bool {
        self.ppg.is_empty()
    }
}

/// The video folders under `dir`: `dir` itself when it is one, else its `videos/*` and
/// `ubfc/subject*` (a `dataset` folder), else its `subject*` (a UBFC-rPPG folder) and other
/// subfolders that are videos.
pub fn video_dirs(dir: &Path) -> Result<Vec<PathBuf>> {
    let is_video = |d: &Path| {
        d.join("vid.avi").is_file()
            || (d.join("frames").is_dir() && d.join("ppg.csv").is_file())
            || pure(d).is_some()
    };
    if is_video(dir) {
        return Ok(vec![dir.to_path_buf()]);
    }
    let mut out = Vec::new();
    // A dataset with both layouts: our own folders only (the same videos).
    let roots: Vec<PathBuf> = if dir.join("videos").is_dir() {
        vec![dir.join("videos")]
    } else if dir.join("ubfc").is_dir() {
        vec![dir.join("ubfc")]
    } else {
        vec![dir.to_path_buf()]
    };
    for root in roots {
        let entries = std::fs::read_dir(&root).map_err(|e| Error::io(&root, e))?;
        for e in entries {
            let p = e.map_err(|e| Error::io(&root, e))?.path();
            if p.is_dir() && is_video(&p) {
                out.push(p);
            }
        }
    }
    out.sort();
    if out.is_empty() {
        return Err(Error::input(
            dir,
            "a video folder (frames/ + ppg.csv, vid.avi + ground_truth.txt, or PURE's NN-NN/ + NN-NN.json) or a folder of them",
        ));
    }
    Ok(out)
}

/// A PURE recording folder `d` (`NN-NN/`): its frames' folder `d/NN-NN/` and its JSON
/// `d/NN-NN.json`, where both are there.
fn pure(d: &Path) -> Option<(PathBuf, PathBuf)> {
    let name = d.file_name()?.to_str()?;
    let (frames, json) = (d.join(name), d.join(format!("{name}.json")));
    (frames.is_dir() && json.is_file()).then_some((frames, json))
}

/// The PNG files of a frames folder, in name order (our frame_NNNNN.png, PURE's
/// Image<timestamp>.png).
fn png_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().and_then(|x| x.to_str()) == Some("png"))
        .collect();
    files.sort();
    Ok(files)
}

/// PURE's contact PPG (`/FullPackage[*].Value.waveform`, 60 Hz) stretched to `frames` values,
/// as rPPG-Toolbox's `resample_ppg` does (`np.interp` of the sample index, first to first and
/// last to last; the timestamps are not used).
fn pure_ppg(json: &Path, frames: usize) -> Result<Vec<f64>> {
    let text = std::fs::read_to_string(json).map_err(|e| Error::io(json, e))?;
    let v: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| Error::input(json, format!("PURE's JSON ({e})")))?;
    let wave: Vec<f64> = v
        .get("/FullPackage")
        .and_then(|p| p.as_array())
        .ok_or_else(|| Error::input(json, "a `/FullPackage` list (PURE's JSON)"))?
        .iter()
        .enumerate()
        .map(|(i, e)| {
            e.pointer("/Value/waveform")
                .and_then(|w| w.as_f64())
                .filter(|w| w.is_finite())
                .ok_or_else(|| {
                    Error::input(json, format!("a finite `/FullPackage[{i}].Value.waveform`"))
                })
        })
        .collect::<Result<_>>()?;
    if wave.is_empty() {
        return Err(Error::input(json, "at least one `/FullPackage` sample"));
    }
    let n = wave.len();
    Ok((0..frames)
        .map(|k| {
            let pos = if frames > 1 {
                k as f64 * (n - 1) as f64 / (frames - 1) as f64
            } else {
                0.0
            };
            let i = (pos.floor() as usize).min(n - 1);
            let j = (i + 1).min(n - 1);
            wave[i] + (wave[j] - wave[i]) * (pos - i as f64)
        })
        .collect())
}

fn read_png(path: &Path) -> Result<(usize, usize, Vec<u8>)> {
    let img = image::open(path)
        .map_err(|e| Error::input(path, format!("a PNG frame ({e})")))?
        .to_rgb8();
    Ok((img.width() as usize, img.height() as usize, img.into_raw()))
}

/// A video folder's PPG, one value per frame.
pub fn load_video_ppg(dir: &Path) -> Result<Vec<f64>> {
    read_ppg(dir)
}

/// The PPG column of our ppg.csv, line 1 of a UBFC ground_truth.txt, or PURE's waveform
/// stretched to its frame count.
fn read_ppg(dir: &Path) -> Result<Vec<f64>> {
    if !dir.join("ppg.csv").is_file()
        && !dir.join("ground_truth.txt").is_file()
        && let Some((frames, json)) = pure(dir)
    {
        return pure_ppg(&json, png_files(&frames)?.len());
    }
    let csv = dir.join("ppg.csv");
    if csv.is_file() {
        let text = std::fs::read_to_string(&csv).map_err(|e| Error::io(&csv, e))?;
        return text
            .lines()
            .enumerate()
            .skip(1)
            .filter(|(_, l)| !l.trim().is_empty())
            .map(|(i, l)| {
                l.split(',')
                    .nth(2)
                    .and_then(|v| v.trim().parse::<f64>().ok())
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| {
                        Error::data(
                            csv.display().to_string(),
                            i + 1,
                            "frame,time_s,ppg,… with a finite ppg",
                        )
                    })
            })
            .collect();
    }
    let gt = dir.join("ground_truth.txt");
    let text = std::fs::read_to_string(&gt).map_err(|e| {
        Error::input(
            &gt,
            format!("the video's PPG: ppg.csv or ground_truth.txt ({e})"),
        )
    })?;
    text.lines()
        .next()
        .unwrap_or("")
        .split_whitespace()
        .map(|v| {
            v.parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| {
                    Error::data(
                        gt.display().to_string(),
                        1,
                        format!("finite PPG values, got `{v}`"),
                    )
                })
        })
        .collect()
}

/// Load a video folder.
pub fn load_video(dir: &Path) -> Result<Video> {
    let name = dir
        .file_name()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    let meta: Option<serde_json::Value> = std::fs::read_to_string(dir.join("meta.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let fps = crate::rppg::rate::source_fps(dir);
    let skin_type = meta.as_ref().and_then(|m| {
        m.get("skin_type_edit")
            .and_then(|e| e.get("skin_type"))
            .or_else(|| m.get("source").and_then(|s| s.get("skin_type")))
            .and_then(|v| v.as_u64())
            .map(|v| v as u8)
    });
    let folder = if dir.join("frames").is_dir() {
        Some(dir.join("frames"))
    } else {
        pure(dir).map(|p| p.0)
    };
    let (width, height, frames) = if let Some(folder) = folder {
        let files = png_files(&folder)?;
        let mut all = Vec::new();
        let mut dims = (0, 0);
        for f in &files {
            let (w, h, px) = read_png(f)?;
            if all.is_empty() {
                dims = (w, h);
            } else if (w, h) != dims {
                return Err(Error::input(
                    f,
                    format!("a {}×{} frame like the first, got {w}×{h}", dims.0, dims.1),
                ));
            }
            all.extend_from_slice(&px);
        }
        (dims.0, dims.1, all)
    } else {
        crate::video::avi::read_avi(&dir.join("vid.avi"))?
    };
    let ppg = read_ppg(dir)?;
    let n = width * height * 3;
    let t = frames.len().checked_div(n).unwrap_or(0);
    if t != ppg.len() {
        return Err(Error::input(
            dir,
            format!(
                "one PPG value per frame: {t} frames, {} PPG values",
                ppg.len()
            ),
        ));
    }
    let mask = if dir.join("mask.png").is_file() {
        let m = image::open(dir.join("mask.png"))
            .map_err(|e| Error::input(dir.join("mask.png"), e.to_string()))?
            .to_luma8();
        ((m.width() as usize, m.height() as usize) == (width, height))
            .then(|| m.into_raw().iter().map(|&v| v > 127).collect())
    } else {
        None
    };
    Ok(Video {
        name,
        width,
        height,
        frames,
        ppg,
        mask,
        skin_type,
        fps,
    })
}
