//! Video files through ffmpeg, where it is on PATH: `synthesize --encode` writes the frames as
//! a lossless FFV1 video (RGB, every frame intra-coded: lossy codecs erase the pulse), and
//! `pulse --video FILE.mkv|.mp4|.avi` decodes a file to frames first. Without ffmpeg, a clear
//! error names it.

use std::path::Path;
use std::process::Command;

use crate::error::{Error, Result};

/// Whether `path` names a video file ffmpeg should decode.
pub fn is_video_file(path: &Path) -> bool {
    path.is_file()
        && path.extension().and_then(|e| e.to_str()).is_some_and(|e| {
            matches!(
                e.to_ascii_lowercase().as_str(),
                "mkv" | "mp4" | "avi" | "mov"
            )
        })
}

fn run(args: &[&str], what: &Path) -> Result<()> {
    let out = Command::new("ffmpeg")
        .args(["-hide_banner", "-loglevel", "error", "-nostdin", "-y"])
        .args(args)
        .output()
        .map_err(|e| {
            Error::input(
                what,
                format!("ffmpeg on PATH to read or write video files ({e}); install it (e.g. `apt-get install ffmpeg`)"),
            )
        })?;
    if !out.status.success() {
        return Err(Error::input(
            what,
            format!(
                "a video ffmpeg can process: {}",
                String::from_utf8_lossy(&out.stderr).trim()
            ),
        ));
    }
    Ok(())
}

/// `frames_dir/frame_%05d.png` at `fps` → `out` (FFV1 in Matroska, 8-bit RGB, lossless).
pub fn encode(frames_dir: &Path, fps: f64, out: &Path) -> Result<()> {
    let pattern = frames_dir.join("frame_%05d.png");
    run(
        &[
            "-framerate",
            &format!("{fps}"),
            "-i",
            &pattern.to_string_lossy(),
            "-c:v",
            "ffv1",
            "-level",
            "3",
            "-g",
            "1",
            "-pix_fmt",
            "bgr0",
            &out.to_string_lossy(),
        ],
        out,
    )
}

/// `video` → `dir/frame_%05d.png` (RGB), every frame.
pub fn decode(video: &Path, dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let pattern = dir.join("frame_%05d.png");
    run(
        &[
            "-i",
            &video.to_string_lossy(),
            "-start_number",
            "0",
            "-pix_fmt",
            "rgb24",
            &pattern.to_string_lossy(),
        ],
        video,
    )
}
