//! A video's files: the frames (rendered on all cores), `video.npy`, `ppg.csv`, `mask.png` and
//! `meta.json`, written into a staged folder the caller renames into place.

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::error::{Error, Result};
use crate::io::write_atomic;
use crate::video::synthesize::effects::Plan;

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

fn encode_frame(frame: &[f32], size: usize, bits: u8) -> Result<Vec<u8>> {
    let img: image::DynamicImage = if bits == 16 {
        let data: Vec<u16> = frame.iter().map(|v| (v * 65535.0).round() as u16).collect();
        image::ImageBuffer::<image::Rgb<u16>, _>::from_raw(size as u32, size as u32, data)
            .ok_or_else(|| Error::Internal("frame buffer".into()))?
            .into()
    } else {
        let data = to_rgb8(frame);
        image::RgbImage::from_raw(size as u32, size as u32, data)
            .ok_or_else(|| Error::Internal("frame buffer".into()))?
            .into()
    };
    crate::io::png_bytes(img)
}

/// Which outputs `write_frames` makes of each frame.
#[derive(Debug, Clone, Copy)]
pub struct FrameOutputs {
    /// PNG bit depth (8 or 16).
    pub bits: u8,
    /// Write frame PNGs (and a rendered face's mask PNGs).
    pub png: bool,
    /// Keep the float values for `video.npy`.
    pub npy: bool,
    /// Keep the 8-bit sRGB values (as the 8-bit PNGs hold them), for a video file.
    pub rgb8: bool,
}

/// What `write_frames` hands back, in frame order.
pub struct Kept {
    /// [T·H·W·3] float values (with `npy`; empty otherwise).
    pub values: Vec<f32>,
    /// [T·H·W·3] 8-bit values (with `rgb8`; empty otherwise).
    pub rgb8: Vec<u8>,
    /// The pixels that are skin in every frame (rendered faces only).
    pub every_frame_skin: Option<Vec<bool>>,
}

/// A frame's 8-bit values, as `encode_frame` writes an 8-bit PNG.
pub fn to_rgb8(frame: &[f32]) -> Vec<u8> {
    frame.iter().map(|v| (v * 255.0).round() as u8).collect()
}

/// What one render thread keeps: (index, values, 8-bit values) and the AND of its masks.
type ThreadKept = (Vec<(usize, Vec<f32>, Vec<u8>)>, Option<Vec<bool>>);

/// Pixels in `m` and in `acc` (all of `m` when there is no `acc` yet).
pub(crate) fn and_masks(acc: Option<Vec<bool>>, m: Vec<bool>) -> Vec<bool> {
    match acc {
        None => m,
        Some(a) => a.iter().zip(&m).map(|(x, y)| *x && *y).collect(),
    }
}

/// `frames_dir`'s sibling `masks/`, where a rendered face's per-frame skin masks go.
pub fn masks_dir(frames_dir: &Path) -> PathBuf {
    frames_dir.with_file_name("masks")
}

/// Render the `frames` frames of `plan` on up to 8 threads; with `out.png`, into `frames_dir`
/// (frame_NNNNN.png, `out.bits` deep; a rendered face's masks into `masks/mask_NNNNN.png`);
/// keep the values `out` asks for, in order, and the pixels that are skin in every frame
/// (rendered faces only).
pub fn write_frames<L: crate::video::synthesize::colour::Colour + ?Sized>(
    plan: &Plan,
    lookup: &L,
    frames: usize,
    out: FrameOutputs,
    frames_dir: &Path,
    bar: &indicatif::ProgressBar,
) -> Result<Kept> {
    let (bits, png) = (out.bits, out.png);
    let n = plan.side();
    let masks = masks_dir(frames_dir);
    if plan.face.is_some() && png {
        std::fs::create_dir_all(&masks).map_err(|e| Error::io(&masks, e))?;
    }
    let masks = &masks;
    let threads = std::thread::available_parallelism()
        .map(|v| v.get())
        .unwrap_or(1)
        .clamp(1, 8);
    let px = n * n * 3;
    let chunks: Vec<Result<ThreadKept>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|w| {
                scope.spawn(move || -> Result<ThreadKept> {
                    let (mut kept, mut every): ThreadKept = (Vec::new(), None);
                    for k in (w..frames).step_by(threads) {
                        let (f, mask) = plan.frame(k, lookup);
                        if png {
                            let path = frames_dir.join(format!("frame_{k:05}.png"));
                            std::fs::write(&path, encode_frame(&f, n, bits)?)
                                .map_err(|e| Error::io(&path, e))?;
                        }
                        if let Some(m) = mask {
                            if png {
                                let path = masks.join(format!("mask_{k:05}.png"));
                                std::fs::write(&path, mask_png(&m, n, n)?)
                                    .map_err(|e| Error::io(&path, e))?;
                            }
                            every = Some(and_masks(every, m));
                        }
                        if out.npy || out.rgb8 {
                            let b = if out.rgb8 { to_rgb8(&f) } else { Vec::new() };
                            let f = if out.npy { f } else { Vec::new() };
                            kept.push((k, f, b));
                        }
                        bar.inc(1);
                    }
                    Ok((kept, every))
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
    let mut result = Kept {
        values: if out.npy {
            vec![0f32; frames * px]
        } else {
            Vec::new()
        },
        rgb8: if out.rgb8 {
            vec![0u8; frames * px]
        } else {
            Vec::new()
        },
        every_frame_skin: None,
    };
    for c in chunks {
        let (kept, mask) = c?;
        for (k, f, b) in kept {
            if out.npy {
                result.values[k * px..(k + 1) * px].copy_from_slice(&f);
            }
            if out.rgb8 {
                result.rgb8[k * px..(k + 1) * px].copy_from_slice(&b);
            }
        }
        if let Some(m) = mask {
            result.every_frame_skin = Some(and_masks(result.every_frame_skin, m));
        }
    }
    Ok(result)
}

/// `video.npy`: float32 [T, H, W, 3], the frames' values.
pub fn write_npy(root: &Path, values: Vec<f32>, frames: usize, n: usize) -> Result<()> {
    use ndarray_npy::WriteNpyExt;
    let arr = ndarray::Array4::from_shape_vec((frames, n, n, 3), values)
        .map_err(|e| Error::Internal(e.to_string()))?;
    let path = root.join("video.npy");
    let file = std::fs::File::create(&path).map_err(|e| Error::io(&path, e))?;
    arr.write_npy(std::io::BufWriter::new(file))
        .map_err(|e| Error::Internal(e.to_string()))
}

/// `ppg.csv`: the ground truth at the video rate and the blood scale of each frame.
pub fn write_ppg_csv(root: &Path, fps: f64, ppg: &[f64], scale: &[f64]) -> Result<()> {
    let mut csv = String::from("frame,time_s,ppg,fblood_scale\n");
    for k in 0..scale.len() {
        csv.push_str(&format!(
            "{k},{:.6},{:.9},{:.9}\n",
            k as f64 / fps,
            ppg[k],
            scale[k]
        ));
    }
    write_atomic(&root.join("ppg.csv"), csv.as_bytes())
}

/// A mask as PNG bytes (255 inside).
/// A mask as a grey PNG, `width`×`height`, 255 where it holds.
pub(crate) fn mask_png(mask: &[bool], width: usize, height: usize) -> Result<Vec<u8>> {
    let mask_img = image::GrayImage::from_raw(
        width as u32,
        height as u32,
        mask.iter().map(|&m| if m { 255 } else { 0 }).collect(),
    )
    .ok_or_else(|| Error::Internal("mask buffer".into()))?;
    crate::io::png_bytes(mask_img.into())
}

/// `mask.png`: the skin pixels a pulse tool should average over.
pub fn write_mask(root: &Path, mask: &[bool], n: usize) -> Result<()> {
    write_atomic(&root.join("mask.png"), &mask_png(mask, n, n)?)
}
