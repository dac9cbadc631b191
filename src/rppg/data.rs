//! Clips for the networks, preprocessed as rPPG-Toolbox does for PhysNet: one face box from the
//! first frame, enlarged (`box_coef`, the toolbox's `LARGE_BOX_COEF` 1.5), cropped and resized
//! with an area filter (OpenCV's `INTER_AREA`) to `size`², DiffNormalized frames
//! (`(x[t+1] − x[t]) / (x[t+1] + x[t] + 1e-7)`, over the video's standard deviation, a zero last
//! frame) and labels (the PPG's first difference over its standard deviation, a zero last
//! value), cut into non-overlapping chunks of `chunk` frames (the remainder dropped).
//!
//! Videos (`load`): our `synthesize` / `dataset` folders (frames/frame_NNNNN.png, ppg.csv,
//! mask.png, meta.json), the UBFC-rPPG layout (vid.avi, ground_truth.txt line 1) and PURE's
//! (NN-NN/NN-NN/*.png, NN-NN/NN-NN.json). The face box comes
//! from `mask.png` where a video has one (the skin's bounding box); otherwise from the SeetaFace
//! detector on the first frame (`photo::detect`, as the toolbox runs its Haar cascade on the
//! first frame); the whole frame when it finds no face.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
pub use crate::rppg::load::{Video, load_video, load_video_ppg, video_dirs};

/// How videos become clips (user-facing TOML `[data]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PrepConfig {
    /// Frame side after the resize (the toolbox: 72; the CPU default 36).
    pub size: usize,
    /// Frames per chunk (PhysNet: 128).
    pub chunk: usize,
    /// The face box's enlargement (1.5: the toolbox's; the seed enlarged 60 % each way).
    pub box_coef: f64,
    /// The frame rate the network reads: a video filmed at another (beyond 1 %) is resampled
    /// to it, frames and PPG (`rate`).
    pub fps: f64,
}

impl Default for PrepConfig {
    fn default() -> Self {
        Self {
            size: 36,
            chunk: 128,
            box_coef: 1.5,
            fps: crate::rppg::rate::DEFAULT_FPS,
        }
    }
}

impl PrepConfig {
    pub fn validate(&self) -> Result<()> {
        if !(self.fps.is_finite() && (5.0..=240.0).contains(&self.fps)) {
            return Err(Error::invalid(
                "data.fps",
                format!("5..=240 frames/s, got {}", self.fps),
            ));
        }
        if !(16..=256).contains(&self.size) {
            return Err(Error::invalid(
                "data.size",
                format!("16..=256 px, got {}", self.size),
            ));
        }
        if self.chunk < 8 || !self.chunk.is_multiple_of(4) {
            return Err(Error::invalid(
                "data.chunk",
                format!("≥ 8 frames, a multiple of 4, got {}", self.chunk),
            ));
        }
        if !(self.box_coef.is_finite() && (1.0..=3.0).contains(&self.box_coef)) {
            return Err(Error::invalid(
                "data.box_coef",
                format!("1..=3, got {}", self.box_coef),
            ));
        }
        Ok(())
    }

    /// The cache folder's name: every setting that changes a chunk.
    /// The cache folder's name: the settings, the rate only where it is not 30 fps.
    pub fn cache_name(&self) -> String {
        let rate = if self.fps == crate::rppg::rate::DEFAULT_FPS {
            String::new()
        } else {
            format!("_fps{}", self.fps)
        };
        format!(
            "size{}_chunk{}_box{}{rate}_seetaface_diffnorm",
            self.size, self.chunk, self.box_coef
        )
    }
}

/// Where a video's face box came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FaceFrom {
    /// The bounding box of its `mask.png` (our rendered videos).
    Mask,
    /// The SeetaFace detector on its first frame (`photo::detect`; a real video).
    Detector,
    /// Neither: the whole frame.
    WholeFrame,
}

/// The square face box (x0, y0, side) and where it came from: the mask's bounding box, else the
/// largest face the detector finds in the first frame, enlarged by `coef` about its centre
/// (rPPG-Toolbox's `LARGE_BOX_COEF` on its detector's box), clamped inside the frame; the
/// whole frame when there is neither.
pub fn face_box(v: &Video, coef: f64) -> ((usize, usize, usize), FaceFrom) {
    let (w, h) = (v.width, v.height);
    if let Some(b) = v.mask.as_deref().and_then(|m| mask_bbox(m, w, h)) {
        return (enlarged_box(Some(b), w, h, coef), FaceFrom::Mask);
    }
    let first = &v.frames[..(w * h * 3).min(v.frames.len())];
    match crate::photo::detect::largest_face(first, w, h) {
        Some(f) => (
            enlarged_box(Some(f.corners()), w, h, coef),
            FaceFrom::Detector,
        ),
        None => (enlarged_box(None, w, h, coef), FaceFrom::WholeFrame),
    }
}

/// The bounding box (x0, y0, x1, y1) of a `w`×`h` mask's set pixels, if any.
pub fn mask_bbox(m: &[bool], w: usize, h: usize) -> Option<(usize, usize, usize, usize)> {
    let (mut x0, mut y0, mut x1, mut y1) = (w, h, 0, 0);
    for y in 0..h {
        for x in 0..w {
            if m[y * w + x] {
                (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x + 1), y1.max(y + 1));
            }
        }
    }
    (x1 > x0 && y1 > y0).then_some((x0, y0, x1, y1))
}

/// The square face box (x0, y0, side) of a `w`×`h` frame, enlarged by `coef` about the mask's
/// bounding box (the whole frame without a mask), clamped inside the frame.
pub fn mask_box(mask: Option<&[bool]>, w: usize, h: usize, coef: f64) -> (usize, usize, usize) {
    enlarged_box(mask.and_then(|m| mask_bbox(m, w, h)), w, h, coef)
}

/// A square of side `coef` × the longer side of `bbox` (x0, y0, x1, y1) about its centre, moved
/// inside the `w`×`h` frame; the whole frame's largest centred square without a box.
pub fn enlarged_box(
    bbox: Option<(usize, usize, usize, usize)>,
    w: usize,
    h: usize,
    coef: f64,
) -> (usize, usize, usize) {
    let (x0, y0, x1, y1) = bbox.unwrap_or((0, 0, w, h));
    let side = (((x1 - x0).max(y1 - y0) as f64 * if bbox.is_some() { coef } else { 1.0 }).round()
        as usize)
        .clamp(1, w.min(h));
    let (cx, cy) = ((x0 + x1) as f64 / 2.0, (y0 + y1) as f64 / 2.0);
    let place =
        |c: f64, len: usize| ((c - side as f64 / 2.0).round().max(0.0) as usize).min(len - side);
    (place(cx, w), place(cy, h), side)
}

/// A crop of `frame` (RGB, `w` wide) at (x0, y0, side) resized to `size`² by area averaging
/// (each output pixel the mean of the input area it covers, fractional pixels weighted).
pub fn area_resize(frame: &[u8], w: usize, b: (usize, usize, usize), size: usize) -> Vec<f32> {
    let (x0, y0, side) = b;
    let scale = side as f64 / size as f64;
    // Per output index, the (input index, weight) pairs along one axis.
    let taps: Vec<Vec<(usize, f64)>> = (0..size)
        .map(|o| {
            let (a, z) = (o as f64 * scale, (o + 1) as f64 * scale);
            let mut v = Vec::new();
            let mut i = a.floor() as usize;
            while (i as f64) < z && i < side {
                let wgt = (z.min(i as f64 + 1.0) - a.max(i as f64)).max(0.0);
                if wgt > 0.0 {
                    v.push((i, wgt / scale));
                }
                i += 1;
            }
            v
        })
        .collect();
    let mut out = vec![0f32; size * size * 3];
    for (oy, ty) in taps.iter().enumerate() {
        for (ox, tx) in taps.iter().enumerate() {
            let mut acc = [0.0f64; 3];
            for &(iy, wy) in ty {
                for &(ix, wx) in tx {
                    let k = ((y0 + iy) * w + x0 + ix) * 3;
                    for c in 0..3 {
                        acc[c] += wy * wx * frame[k + c] as f64;
                    }
                }
            }
            for c in 0..3 {
                out[(oy * size + ox) * 3 + c] = acc[c] as f32;
            }
        }
    }
    out
}

/// DiffNormalized frames `[T·S·S·3]` → the same shape: `(x[t+1] − x[t]) / (x[t+1] + x[t] + 1e-7)`
/// over the whole video's standard deviation, a zero last frame, NaN → 0.
pub fn diff_normalize(frames: &[f32], per_frame: usize) -> Vec<f32> {
    let t = frames.len() / per_frame.max(1);
    let mut d = vec![0f64; frames.len()];
    for j in 0..t.saturating_sub(1) {
        for k in 0..per_frame {
            let (a, b) = (
                frames[j * per_frame + k] as f64,
                frames[(j + 1) * per_frame + k] as f64,
            );
            d[j * per_frame + k] = (b - a) / (b + a + 1e-7);
        }
    }
    let n = ((t.saturating_sub(1)) * per_frame).max(1) as f64;
    let body = &d[..t.saturating_sub(1) * per_frame];
    let mean = body.iter().sum::<f64>() / n;
    let std = (body.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n).sqrt();
    d.iter()
        .map(|v| {
            let x = v / std;
            if x.is_finite() { x as f32 } else { 0.0 }
        })
        .collect()
}

/// The DiffNormalized label: the PPG's first difference over its standard deviation, a zero
/// last value, NaN → 0.
pub fn diff_normalize_label(ppg: &[f64]) -> Vec<f32> {
    let d: Vec<f64> = ppg.windows(2).map(|w| w[1] - w[0]).collect();
    let n = d.len().max(1) as f64;
    let mean = d.iter().sum::<f64>() / n;
    let std = (d.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n).sqrt();
    d.iter()
        .chain(std::iter::once(&0.0))
        .map(|v| {
            let x = v / std;
            if x.is_finite() { x as f32 } else { 0.0 }
        })
        .collect()
}

/// One chunk: frames `[T·S·S·3]` (time, row, column, channel) and labels `[T]`.
#[derive(Clone)]
pub struct Chunk {
    pub input: Vec<f32>,
    pub label: Vec<f32>,
}

/// 8-bit RGB frames [T·H·W·3] (`w`×`h`) → the network's input: the face box `b` of each frame
/// resized to `size`² (area filter), DiffNormalized over the whole video.
pub fn network_input(
    frames: &[u8],
    w: usize,
    h: usize,
    b: (usize, usize, usize),
    size: usize,
) -> Vec<f32> {
    let n = w * h * 3;
    let per = size * size * 3;
    let t = frames.len() / n.max(1);
    let mut resized = Vec::with_capacity(t * per);
    for k in 0..t {
        resized.extend(area_resize(&frames[k * n..(k + 1) * n], w, b, size));
    }
    diff_normalize(&resized, per)
}

/// A video's chunks.
pub fn chunks(v: &Video, cfg: &PrepConfig) -> Result<Vec<Chunk>> {
    Ok(chunks_and_box(v, cfg)?.0)
}

/// A video's chunks, the face box (x0, y0, side) they were cropped from and where it came from.
type Prepared = (Vec<Chunk>, (usize, usize, usize), FaceFrom);

fn chunks_and_box(v: &Video, cfg: &PrepConfig) -> Result<Prepared> {
    if v.len() < cfg.chunk {
        return Err(Error::input(
            &v.name,
            format!(
                "a video of at least one chunk ({} frames), got {}",
                cfg.chunk,
                v.len()
            ),
        ));
    }
    let (b, from) = face_box(v, cfg.box_coef);
    if from == FaceFrom::WholeFrame {
        eprintln!(
            "warning: {}: no mask.png and no face found in the first frame: the whole frame is cropped",
            v.name
        );
    }
    let per = cfg.size * cfg.size * 3;
    let x = network_input(&v.frames, v.width, v.height, b, cfg.size);
    let y = diff_normalize_label(&v.ppg);
    let cs = (0..v.len() / cfg.chunk)
        .map(|c| Chunk {
            input: x[c * cfg.chunk * per..(c + 1) * cfg.chunk * per].to_vec(),
            label: y[c * cfg.chunk..(c + 1) * cfg.chunk].to_vec(),
        })
        .collect();
    Ok((cs, b, from))
}

/// A video's chunks from the cache `cache/NAME/SETTINGS/` (inputN.npy [T, S, S, 3],
/// labelN.npy `[T]`), made and written there first if absent.
pub fn cached_chunks(
    dir: &Path,
    cache: &Path,
    cfg: &PrepConfig,
) -> Result<(Vec<Chunk>, Option<u8>)> {
    use ndarray_npy::{ReadNpyExt, WriteNpyExt};
    let key = dir
        .canonicalize()
        .unwrap_or_else(|_| dir.to_path_buf())
        .display()
        .to_string()
        .replace(['/', '\\', ':'], "_");
    let root = cache.join(cfg.cache_name()).join(key);
    let done = root.join("done.json");
    let source = fingerprint(dir)?;
    let cached = if done.is_file() {
        let meta: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&done).map_err(|e| Error::io(&done, e))?)
                .map_err(|e| Error::input(&done, e.to_string()))?;
        // Chunks of a video that has changed since (or of a cache from before fingerprints)
        // are made again.
        (meta.get("source") == Some(&source)).then_some(meta)
    } else {
        None
    };
    if let Some(meta) = cached {
        let count = meta["chunks"].as_u64().unwrap_or(0) as usize;
        let skin = meta["skin_type"].as_u64().map(|v| v as u8);
        let mut out = Vec::with_capacity(count);
        for k in 0..count {
            let read = |name: String| -> Result<Vec<f32>> {
                let p = root.join(name);
                let f = std::fs::File::open(&p).map_err(|e| Error::io(&p, e))?;
                Ok(ndarray::ArrayD::<f32>::read_npy(f)
                    .map_err(|e| Error::input(&p, format!("a cached chunk ({e})")))?
                    .into_raw_vec_and_offset()
                    .0)
            };
            out.push(Chunk {
                input: read(format!("input{k}.npy"))?,
                label: read(format!("label{k}.npy"))?,
            });
        }
        return Ok((out, skin));
    }
    let mut v = load_video(dir)?;
    let source_fps = v.fps;
    let per = v.width * v.height * 3;
    if crate::rppg::rate::to_rate(&mut v.frames, &mut v.ppg, per, v.fps, cfg.fps) {
        v.fps = cfg.fps;
    }
    let (cs, face_box, face_from) = chunks_and_box(&v, cfg)?;
    if done.is_file() {
        std::fs::remove_file(&done).map_err(|e| Error::io(&done, e))?;
    }
    std::fs::create_dir_all(&root).map_err(|e| Error::io(&root, e))?;
    let s = cfg.size;
    for (k, c) in cs.iter().enumerate() {
        let write = |name: String, a: ndarray::ArrayD<f32>| -> Result<()> {
            let mut bytes = Vec::new();
            a.write_npy(&mut bytes)
                .map_err(|e| Error::Internal(e.to_string()))?;
            crate::io::write_atomic(&root.join(name), &bytes)
        };
        let shape = ndarray::IxDyn(&[cfg.chunk, s, s, 3]);
        write(
            format!("input{k}.npy"),
            ndarray::ArrayD::from_shape_vec(shape, c.input.clone())
                .map_err(|e| Error::Internal(e.to_string()))?,
        )?;
        write(
            format!("label{k}.npy"),
            ndarray::ArrayD::from_shape_vec(ndarray::IxDyn(&[cfg.chunk]), c.label.clone())
                .map_err(|e| Error::Internal(e.to_string()))?,
        )?;
    }
    crate::io::write_json(
        &done,
        &serde_json::json!({
            "chunks": cs.len(),
            "skin_type": v.skin_type,
            "video": dir.display().to_string(),
            "settings": cfg,
            "face_box": face_box,
            "face_from": face_from,
            "fps": v.fps,
            "source_fps": source_fps,
            "source": source,
        }),
    )?;
    Ok((cs, v.skin_type))
}

/// What a video's folder holds, cheaply: its files' count, total size and latest modification
/// (nanoseconds since 1970), over the folder and its subfolders. A video rewritten in place
/// (another `synthesize` or `dataset` into the same folder) changes it.
fn fingerprint(dir: &Path) -> Result<serde_json::Value> {
    let (mut files, mut bytes, mut newest) = (0u64, 0u64, 0u128);
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        let listing: Vec<std::path::PathBuf> = if d.is_dir() {
            std::fs::read_dir(&d)
                .map_err(|e| Error::io(&d, e))?
                .map(|e| e.map(|e| e.path()).map_err(|e| Error::io(&d, e)))
                .collect::<Result<_>>()?
        } else {
            vec![d.clone()]
        };
        for path in listing {
            let m = std::fs::metadata(&path).map_err(|e| Error::io(&path, e))?;
            if m.is_dir() {
                todo.push(path);
            } else {
                files += 1;
                bytes += m.len();
                let t = m
                    .modified()
                    .ok()
                    .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
                    .map_or(0, |t| t.as_nanos());
                newest = newest.max(t);
            }
        }
    }
    Ok(serde_json::json!({
        "files": files,
        "bytes": bytes,
        "modified_unix_ns": newest.to_string(),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn diff_normalized_frames_and_labels_match_hand_computed_values() {
        // Two pixels of one channel each (per_frame = 3: one RGB pixel), three frames.
        let frames = [10.0f32, 20.0, 30.0, 12.0, 20.0, 27.0, 12.0, 22.0, 30.0];
        let d = diff_normalize(&frames, 3);
        let raw = [2.0 / 22.0, 0.0, -3.0 / 57.0, 0.0, 2.0 / 42.0, 3.0 / 57.0];
        let mean = raw.iter().sum::<f64>() / 6.0;
        let std = (raw.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / 6.0).sqrt();
        for k in 0..6 {
            assert!(
                (d[k] as f64 - raw[k] / std).abs() < 1e-5,
                "{k}: {} {}",
                d[k],
                raw[k] / std
            );
        }
        assert_eq!(&d[6..], &[0.0, 0.0, 0.0]);
        let l = diff_normalize_label(&[1.0, 3.0, 2.0, 2.0]);
        let dd = [2.0, -1.0, 0.0];
        let m = 1.0 / 3.0;
        let s = (dd.iter().map(|v: &f64| (v - m) * (v - m)).sum::<f64>() / 3.0).sqrt();
        for k in 0..3 {
            assert!((l[k] as f64 - dd[k] / s).abs() < 1e-6);
        }
        assert_eq!(l[3], 0.0);
        // A still video: every difference 0, the std 0: zeros, not NaN.
        assert!(diff_normalize(&[5.0; 12], 3).iter().all(|v| *v == 0.0));
        assert!(diff_normalize_label(&[2.0; 5]).iter().all(|v| *v == 0.0));
    }

    #[test]
    fn the_area_filter_averages_and_the_face_box_stays_inside() {
        // A 4×4 frame to 2×2: each output the mean of a 2×2 block.
        let frame: Vec<u8> = (0..16).flat_map(|k| [k as u8 * 10; 3]).collect();
        let out = area_resize(&frame, 4, (0, 0, 4), 2);
        assert_eq!(out[0], (0.0 + 10.0 + 40.0 + 50.0) / 4.0);
        assert_eq!(out[3 * 3], (100.0 + 110.0 + 140.0 + 150.0) / 4.0);
        // 3 → 2: fractional weights (1, 0.5 | 0.5, 1) / 1.5 per axis.
        let f3: Vec<u8> = (0..9).flat_map(|k| [k as u8 * 10; 3]).collect();
        let o = area_resize(&f3, 3, (0, 0, 3), 2);
        let want = (1.0 * 0.0 + 0.5 * 10.0 + 0.5 * 30.0 + 0.25 * 40.0) / 2.25;
        assert!((o[0] as f64 - want).abs() < 1e-4, "{} {want}", o[0]);
        let mut mask = vec![false; 100];
        for y in 2..6 {
            for x in 6..10 {
                mask[y * 10 + x] = true;
            }
        }
        let v = Video {
            name: "t".into(),
            width: 10,
            height: 10,
            frames: vec![0; 300],
            ppg: vec![0.0],
            mask: Some(mask),
            skin_type: None,
            fps: 30.0,
        };
        let ((x0, y0, side), from) = face_box(&v, 1.5);
        assert_eq!(from, FaceFrom::Mask);
        assert_eq!(side, 6);
        assert!(x0 + side <= 10 && y0 + side <= 10, "{x0} {y0} {side}");
    }

    #[test]
    fn a_video_without_a_mask_is_cropped_about_the_detected_face() {
        // The astronaut photo at half size on a 640×480 grey frame (a real video's framing).
        let p = concat!(env!("CARGO_MANIFEST_DIR"), "/data/samples/astronaut.png");
        let img = image::open(p).expect("astronaut.png").to_rgb8();
        let small = image::imageops::resize(&img, 256, 256, image::imageops::FilterType::Triangle);
        let mut canvas = image::RgbImage::from_pixel(640, 480, image::Rgb([90, 90, 90]));
        image::imageops::overlay(&mut canvas, &small, 300, 150);
        let frame = canvas.into_raw();
        let v = Video {
            name: "astronaut".into(),
            width: 640,
            height: 480,
            frames: [frame.clone(), frame].concat(),
            ppg: vec![0.0, 1.0],
            mask: None,
            skin_type: None,
            fps: 30.0,
        };
        let ((x0, y0, side), from) = face_box(&v, 1.5);
        assert_eq!(from, FaceFrom::Detector);
        // The face (landmarks' box at half size: x 389..436, y 186..238) is inside the crop,
        // which is 1.5× the detector's ~50 px box, not the whole frame.
        let (cx, cy) = (300.0 + 225.0 / 2.0, 150.0 + 124.0 / 2.0);
        assert!(
            (x0 as f64) < cx - 20.0 && (x0 + side) as f64 > cx + 20.0,
            "{x0} {side}"
        );
        assert!(
            (y0 as f64) < cy - 20.0 && (y0 + side) as f64 > cy + 20.0,
            "{y0} {side}"
        );
        assert!((60..=90).contains(&side), "side {side}");
        // Without a face either, the whole frame's centred square.
        let blank = Video {
            frames: vec![90; 640 * 480 * 3 * 2],
            ..v
        };
        assert_eq!(face_box(&blank, 1.5), ((80, 0, 480), FaceFrom::WholeFrame));
    }
}
