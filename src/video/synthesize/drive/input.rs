//! What a driven video reads: its frames (one at a time where they are files), one landmarks
//! CSV a frame, and the PPG at the video's rate, all checked before anything is written.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::photo::landmarks::Landmarks;
use crate::video::ppg::PpgSource;
use crate::video::synthesize::plan::Job;
use crate::video::trace::Frames;

/// How far past the frame's edge a landmark after frame 0 may lie, as a share of its side.
pub const OUTSIDE_MARGIN: f64 = 0.25;

/// One landmarks CSV per frame of a `frames`-frame video in `dir`, in name order
/// (`frame_NNNNN.csv` as `scripts/landmarks.py --video` names them); a folder with another
/// count is an error naming the first missing frame.
pub fn landmark_files(dir: &Path, frames: usize) -> Result<Vec<PathBuf>> {
    let listing = std::fs::read_dir(dir).map_err(|e| {
        Error::input(
            dir,
            format!("a folder of per-frame landmark CSVs, frame_NNNNN.csv ({e})"),
        )
    })?;
    let mut files: Vec<PathBuf> = listing
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("csv")))
        .collect();
    files.sort();
    if files.len() == frames {
        return Ok(files);
    }
    let missing = (0..frames)
        .map(|k| format!("frame_{k:05}.csv"))
        .find(|name| !dir.join(name).is_file());
    let which = match missing {
        Some(name) => format!("; {name} is missing"),
        None => String::new(),
    };
    Err(Error::input(
        dir,
        format!(
            "one landmarks CSV per frame of the video ({frames} frames), got {}{which}",
            files.len()
        ),
    ))
}

/// A driving video's frames: read one at a time from PNG files (a frames folder, or an encoded
/// file FFmpeg decoded into scratch), or held in memory (an AVI, a .npy), 8-bit sRGB.
pub enum VideoFrames {
    Files {
        files: Vec<PathBuf>,
        _scratch: Option<crate::video::trace::Scratch>,
    },
    Memory(Vec<Vec<u8>>),
}

/// Everything a driven video reads, checked before anything is written.
pub struct Input {
    pub frames: VideoFrames,
    pub width: usize,
    pub height: usize,
    pub count: usize,
    pub landmarks: Vec<Landmarks>,
    pub landmark_files: Vec<PathBuf>,
    /// The PPG at the video's rate, one value per frame.
    pub ppg: Vec<f64>,
    pub ppg_describe: serde_json::Value,
}

impl Input {
    /// Frame `k`, 8-bit sRGB [H·W·3].
    pub fn frame(&self, k: usize) -> Result<Vec<u8>> {
        match &self.frames {
            VideoFrames::Memory(v) => Ok(v[k].clone()),
            VideoFrames::Files { files, .. } => {
                let f = &files[k];
                let img = image::open(f)
                    .map_err(|e| Error::input(f, format!("a PNG frame ({e})")))?
                    .to_rgb8();
                if (img.width() as usize, img.height() as usize) != (self.width, self.height) {
                    return Err(Error::input(
                        f,
                        format!(
                            "frames of one size ({}×{}); frame {k} differs",
                            self.width, self.height
                        ),
                    ));
                }
                Ok(img.into_raw())
            }
        }
    }
}

/// The frames of `video` and their size: PNG files are listed and their headers checked (read
/// one at a time later); an encoded file is decoded into scratch; an AVI or a .npy is loaded.
fn open_frames(video: &Path) -> Result<(VideoFrames, usize, usize, usize)> {
    let is_avi = video
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("avi"));
    let folder = |dir: &Path, scratch| -> Result<(VideoFrames, usize, usize, usize)> {
        let dir = if dir.join("frames").is_dir() {
            dir.join("frames")
        } else {
            dir.to_path_buf()
        };
        let files = crate::video::trace::png_files(&dir)?;
        let Some(first) = files.first() else {
            return Err(Error::input(&dir, "a folder of PNG frames"));
        };
        let size = |f: &Path| {
            image::image_dimensions(f).map_err(|e| Error::input(f, format!("a PNG frame ({e})")))
        };
        let (w, h) = size(first)?;
        for (k, f) in files.iter().enumerate() {
            if size(f)? != (w, h) {
                return Err(Error::input(
                    f,
                    format!("frames of one size ({w}×{h}); frame {k} differs"),
                ));
            }
        }
        let n = files.len();
        Ok((
            VideoFrames::Files {
                files,
                _scratch: scratch,
            },
            w as usize,
            h as usize,
            n,
        ))
    };
    if video.is_dir() && !video.join("vid.avi").is_file() {
        return folder(video, None);
    }
    if video.is_file() && !is_avi && crate::video::ffmpeg::is_video_file(video) {
        let tmp = crate::video::trace::tempdir_for(video)?;
        crate::video::ffmpeg::decode(video, &tmp.0)?;
        let dir = tmp.0.clone();
        return folder(&dir, Some(tmp));
    }
    let f = Frames::load(video, None)?;
    let bytes = f.frames.iter().map(|v| bytes_of(v)).collect::<Vec<_>>();
    let n = bytes.len();
    Ok((VideoFrames::Memory(bytes), f.width, f.height, n))
}

/// The video, its per-frame landmarks in `lm_dir` and `job`'s PPG at `job.fps`, checked.
pub fn read_input(job: &Job, video: &Path, lm_dir: &Path) -> Result<Input> {
    let (frames, width, height, t) = open_frames(video)?;
    if t < 2 {
        return Err(Error::input(video, "a video of at least 2 frames"));
    }
    let files = landmark_files(lm_dir, t)?;
    // Frame 0 is unwrapped, so its face must be whole; later faces may leave the frame a little.
    let landmarks = files
        .iter()
        .enumerate()
        .map(|(k, f)| {
            let margin = if k == 0 { 0.0 } else { OUTSIDE_MARGIN };
            Landmarks::load_within(f, width as u32, height as u32, margin)
        })
        .collect::<Result<Vec<_>>>()?;
    let ppg = PpgSource::parse(&job.ppg, job.ppg_rate)?;
    Ok(Input {
        ppg: ppg.at_rate(job.fps, t)?,
        ppg_describe: ppg.describe(),
        frames,
        width,
        height,
        count: t,
        landmarks,
        landmark_files: files,
    })
}

/// 8-bit sRGB bytes of values in [0, 1].
fn bytes_of(frame: &[f32]) -> Vec<u8> {
    frame
        .iter()
        .map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_landmark_folder_missing_a_frame_names_it() {
        let tmp = tempfile::tempdir().unwrap();
        for k in [0usize, 1, 3] {
            std::fs::write(
                tmp.path().join(format!("frame_{k:05}.csv")),
                "index,x,y,z\n",
            )
            .unwrap();
        }
        let e = landmark_files(tmp.path(), 4).unwrap_err().to_string();
        assert!(
            e.contains("frame_00002.csv is missing") && e.contains("4 frames"),
            "{e}"
        );
        assert_eq!(landmark_files(tmp.path(), 3).unwrap().len(), 3);
    }
}
