//! A video read back as the trace rPPG methods take: the per-frame spatial mean RGB over the
//! skin mask, from a frames folder or a (T, H, W, 3) .npy.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// A scratch folder removed on drop.
pub struct Scratch(pub PathBuf);
impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

pub(crate) fn tempdir_for(video: &Path) -> Result<Scratch> {
    let dir = std::env::temp_dir().join(format!(
        "biofacenet-decode-{}-{}",
        std::process::id(),
        video
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default()
    ));
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    Ok(Scratch(dir))
}

/// The PNG files of `dir`, sorted by name.
pub(crate) fn png_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("png")))
        .collect();
    files.sort();
    Ok(files)
}

/// Read a mask PNG that must be `w`×`h`.
fn read_mask(p: &Path, w: usize, h: usize) -> Result<Vec<bool>> {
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
    Ok(img.pixels().map(|p| p[0] > 127).collect())
}

/// The per-frame masks `synthesize` writes for a rendered face (`masks/mask_NNNNN.png` beside
/// the frames), when there is one per frame.
fn frame_masks(video: &Path, frames: usize) -> Result<Option<Vec<PathBuf>>> {
    let dir = if video.is_dir() {
        video.join("masks")
    } else {
        video.with_file_name("masks")
    };
    if !dir.is_dir() {
        return Ok(None);
    }
    let files = png_files(&dir)?;
    if files.len() != frames {
        return Err(Error::input(
            &dir,
            format!("one mask per frame ({frames}), got {}", files.len()),
        ));
    }
    Ok(Some(files))
}

/// Mean RGB of `frame` [H·W·3] over `skin`, times `scale`; `origin` names the mask in an error.
fn mean_over<T: Copy + Into<f64>>(
    frame: &[T],
    skin: &[bool],
    origin: &Path,
    scale: f64,
) -> Result<[f64; 3]> {
    let (mut acc, mut count) = ([0.0; 3], 0usize);
    for (i, _) in skin.iter().enumerate().filter(|(_, s)| **s) {
        for c in 0..3 {
            acc[c] += frame[i * 3 + c].into();
        }
        count += 1;
    }
    if count == 0 {
        return Err(Error::input(origin, "at least one skin pixel in the mask"));
    }
    Ok(acc.map(|v| scale * v / count as f64))
}

/// An uncompressed AVI's frames (`video` itself, or a folder's `vid.avi` where it has no
/// `frames/`: UBFC-rPPG's layout) as (width, height, 8-bit RGB); None where `video` is no such
/// file, or is a compressed AVI (which FFmpeg reads).
fn native_avi(video: &Path) -> Result<Option<(usize, usize, Vec<u8>)>> {
    let avi = |p: &Path| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("avi"));
    let own = if video.is_dir() && !video.join("frames").is_dir() {
        Some(video.join("vid.avi")).filter(|p| p.is_file())
    } else {
        Some(video.to_path_buf()).filter(|p| p.is_file() && avi(p))
    };
    let Some(p) = own else { return Ok(None) };
    match crate::video::avi::read_avi(&p) {
        Ok((_, _, rgb)) if rgb.is_empty() => Err(Error::input(video, "at least one frame")),
        Ok(v) => Ok(Some(v)),
        Err(e) if e.to_string().contains("compressed") && video.is_file() => Ok(None),
        Err(e) => Err(e),
    }
}

/// A video's frames as (h, w, values [H·W·3]): a folder of PNG frames (or its `frames/`) or a
/// (T, H, W, 3) .npy.
fn load_frames(video: &Path) -> Result<Vec<(usize, usize, Vec<f32>)>> {
    let mut frames: Vec<(usize, usize, Vec<f32>)> = Vec::new(); // (h, w, hwc)
    if video.is_dir() {
        let dir = if video.join("frames").is_dir() {
            video.join("frames")
        } else {
            video.to_path_buf()
        };
        let files = png_files(&dir)?;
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
    Ok(frames)
}

/// A video in memory as the rPPG methods read it: its frames and where the skin is.
pub struct Frames {
    pub width: usize,
    pub height: usize,
    /// sRGB-encoded values in [0, 1], one `[H·W·3]` vector a frame.
    pub frames: Vec<Vec<f32>>,
    /// One skin mask `[H·W]` per frame (a rendered face's `masks/`), else one for every frame.
    pub masks: Vec<Vec<bool>>,
    /// Where the masks came from (named in errors).
    pub mask_origin: PathBuf,
}

impl Frames {
    /// Frame `k`'s skin mask.
    pub fn mask(&self, k: usize) -> &[bool] {
        &self.masks[k.min(self.masks.len() - 1)]
    }

    /// Load a frames folder (or its `frames/`), a (T, H, W, 3) .npy or an encoded video file.
    /// The mask is `mask`, else one mask per frame in `masks/` (a rendered face), else
    /// `mask.png`, else the largest face SeetaFace finds in the first frame (`photo::detect`: a
    /// real video), else every pixel not black in the first frame.
    pub fn load(video: &Path, mask: Option<&Path>) -> Result<Frames> {
        // An uncompressed AVI (a UBFC-rPPG `vid.avi`, or a folder holding one) is read here;
        // compressed ones and other containers go through FFmpeg.
        let frames = if let Some((w, h, rgb)) = native_avi(video)? {
            rgb.chunks_exact(w * h * 3)
                .map(|f| (h, w, f.iter().map(|&v| v as f32 / 255.0).collect()))
                .collect()
        } else if crate::video::ffmpeg::is_video_file(video) {
            // Decoded into a scratch folder; the masks are still looked up beside the file.
            let tmp = tempdir_for(video)?;
            crate::video::ffmpeg::decode(video, &tmp.0)?;
            load_frames(&tmp.0)?
        } else {
            load_frames(video)?
        };
        let (h, w) = (frames[0].0, frames[0].1);
        if let Some(k) = frames.iter().position(|f| f.0 != h || f.1 != w) {
            return Err(Error::input(
                video,
                format!("frames of one size ({w}×{h}); frame {k} differs"),
            ));
        }
        let frames: Vec<Vec<f32>> = frames.into_iter().map(|f| f.2).collect();
        let (masks, mask_origin) = skin_masks(video, mask, &frames[0], (w, h), frames.len())?;
        Ok(Frames {
            width: w,
            height: h,
            frames,
            masks,
            mask_origin,
        })
    }

    /// Per-frame mean RGB over the skin.
    pub fn mean_rgb(&self) -> Result<Vec<[f64; 3]>> {
        (0..self.frames.len())
            .map(|k| mean_over(&self.frames[k], self.mask(k), &self.mask_origin, 1.0))
            .collect()
    }
}

/// The largest face the detector finds in a frame (RGB in [0, 1]) as a mask of its box.
fn detected_face(frame: &[f32], w: usize, h: usize) -> Option<Vec<bool>> {
    let rgb: Vec<u8> = frame
        .iter()
        .map(|&v| (v.clamp(0.0, 1.0) * 255.0).round() as u8)
        .collect();
    let f = crate::photo::detect::largest_face(&rgb, w, h)?;
    let (x0, y0, x1, y1) = f.corners();
    Some(
        (0..h * w)
            .map(|i| (x0..x1).contains(&(i % w)) && (y0..y1).contains(&(i / w)))
            .collect(),
    )
}

/// Where the skin is in a video of `count` frames of `w`×`h` whose first frame is `first`
/// (RGB in [0, 1]): `mask`, else one mask per frame in `masks/` (a rendered face), else
/// `mask.png`, else the largest face SeetaFace finds in the first frame, else every pixel not
/// black in it. With the path the masks came from (named in errors).
fn skin_masks(
    video: &Path,
    mask: Option<&Path>,
    first: &[f32],
    (w, h): (usize, usize),
    count: usize,
) -> Result<(Vec<Vec<bool>>, PathBuf)> {
    if mask.is_none()
        && let Some(files) = frame_masks(video, count)?
    {
        let masks = files
            .iter()
            .map(|m| read_mask(m, w, h))
            .collect::<Result<_>>()?;
        return Ok((masks, files[0].parent().unwrap_or(video).to_path_buf()));
    }
    let mask_path = mask.map(Path::to_path_buf).or_else(|| {
        let m = if video.is_dir() {
            video.join("mask.png")
        } else {
            video.with_file_name("mask.png")
        };
        m.is_file().then_some(m)
    });
    let one: Vec<bool> = match &mask_path {
        Some(p) => read_mask(p, w, h)?,
        None => match detected_face(first, w, h) {
            Some(face) => face,
            // No mask, no face: every pixel that is not black in the first frame.
            None => (0..h * w)
                .map(|i| first[i * 3..i * 3 + 3].iter().any(|v| *v > 0.0))
                .collect(),
        },
    };
    Ok((vec![one], mask_path.unwrap_or_else(|| video.to_path_buf())))
}

/// Per-frame mean RGB over a mask, from a frames folder, a (T, H, W, 3) .npy or a video file
/// (the mask as [`Frames::load`] finds it). An uncompressed AVI is averaged from its 8-bit
/// frames as they are, without the float copy [`Frames`] holds (a quarter of the memory: a
/// 640×480 minute is 1.7 GB of bytes, 6.6 GB of floats).
pub fn mean_rgb(video: &Path, mask: Option<&Path>) -> Result<Vec<[f64; 3]>> {
    if let Some((w, h, rgb)) = native_avi(video)? {
        let per = w * h * 3;
        let first: Vec<f32> = rgb[..per].iter().map(|&v| v as f32 / 255.0).collect();
        let count = rgb.len() / per;
        let (masks, origin) = skin_masks(video, mask, &first, (w, h), count)?;
        return rgb
            .chunks_exact(per)
            .enumerate()
            .map(|(k, f)| mean_over(f, &masks[k.min(masks.len() - 1)], &origin, 1.0 / 255.0))
            .collect();
    }
    Frames::load(video, mask)?.mean_rgb()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_avis_means_from_its_bytes_equal_the_float_frames_means() {
        // 5 frames of 8×6 with varied colours, a UBFC-style folder (`vid.avi`), with and
        // without a `mask.png` beside it.
        let (w, h, t) = (8usize, 6usize, 5usize);
        let rgb: Vec<u8> = (0..w * h * 3 * t).map(|i| (i * 37 % 251) as u8).collect();
        let dir = tempfile::tempdir().unwrap();
        crate::video::avi::write_avi(&dir.path().join("vid.avi"), &rgb, w, h, 30.0).unwrap();
        let check = || {
            let a = mean_rgb(dir.path(), None).unwrap();
            let b = Frames::load(dir.path(), None).unwrap().mean_rgb().unwrap();
            assert_eq!(a.len(), t);
            for (x, y) in a.iter().zip(&b) {
                for c in 0..3 {
                    assert!((x[c] - y[c]).abs() < 1e-6, "{x:?} {y:?}");
                }
            }
            a
        };
        let all = check();
        let mask = image::GrayImage::from_fn(w as u32, h as u32, |x, _| {
            image::Luma([if x < 3 { 255 } else { 0 }])
        });
        mask.save(dir.path().join("mask.png")).unwrap();
        let left = check();
        assert_ne!(all, left);
        // Frame 0's red over the mask's three columns, by hand.
        let rgb = &rgb;
        let red: f64 = (0..h)
            .flat_map(|y| (0..3).map(move |x| rgb[(y * w + x) * 3] as f64 / 255.0))
            .sum::<f64>()
            / (3 * h) as f64;
        assert!((left[0][0] - red).abs() < 1e-12, "{} {red}", left[0][0]);
    }
}
