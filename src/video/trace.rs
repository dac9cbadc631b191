//! A video read back as the trace rPPG methods take: the per-frame spatial mean RGB over the
//! skin mask, from a frames folder or a (T, H, W, 3) .npy.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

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
