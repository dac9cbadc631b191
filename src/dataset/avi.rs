//! Uncompressed AVI (RIFF, one video stream of 24-bit top-down BGR frames, `DIB `, with an
//! `idx1` index): the lossless `vid.avi` of the UBFC-rPPG layout. OpenCV's `VideoCapture`
//! (its FFmpeg back end, as rPPG-Toolbox's UBFC loader uses it) decodes it to exactly the
//! 8-bit frames written. AVI 1.0 caps a file at 1 GiB here (no OpenDML): a video over that is
//! refused with the numbers.

use std::io::Write;
use std::path::Path;

use crate::error::{Error, Result};

/// The largest file written without OpenDML extensions.
pub const MAX_BYTES: u64 = 1 << 30;

fn le32(v: u32) -> [u8; 4] {
    v.to_le_bytes()
}

/// The bytes of an AVI holding `frames` RGB frames `width`×`height`, [T·H·W·3] top row first,
/// at `fps`.
pub fn avi_bytes(rgb: &[u8], width: usize, height: usize, fps: f64) -> Result<Vec<u8>> {
    let frame_rgb = width * height * 3;
    if frame_rgb == 0 || !rgb.len().is_multiple_of(frame_rgb) {
        return Err(Error::Internal(format!(
            "AVI frames: {} bytes is not a whole number of {width}×{height} RGB frames",
            rgb.len()
        )));
    }
    let frames = rgb.len() / frame_rgb;
    let row = (width * 3).div_ceil(4) * 4; // DIB rows pad to 4 bytes
    let frame_bytes = row * height;
    let total = 12
        + 8
        + 4
        + 64
        + 12
        + 64
        + 48
        + 12
        + frames as u64 * (8 + frame_bytes as u64)
        + 8
        + 16 * frames as u64;
    if total > MAX_BYTES {
        return Err(Error::invalid(
            "layout ubfc",
            format!(
                "a video an AVI 1.0 file holds (≤ 1 GiB): {frames} frames of {width}×{height} take {total} bytes; shorten the video or lower the size"
            ),
        ));
    }
    if !(fps.is_finite() && fps > 0.0) {
        return Err(Error::invalid(
            "fps",
            format!("a positive frame rate, got {fps}"),
        ));
    }
    let (scale, rate) = if (fps - fps.round()).abs() < 1e-9 {
        (1u32, fps.round() as u32)
    } else {
        (1000u32, (fps * 1000.0).round() as u32)
    };
    let us_per_frame = (1e6 / fps).round() as u32;
    let mut out = Vec::with_capacity(total as usize);
    let w = |o: &mut Vec<u8>, b: &[u8]| o.extend_from_slice(b);

    // hdrl: avih (56) + strl(strh 56 + strf 40)
    let strl_size = 4 + (8 + 56) + (8 + 40);
    let hdrl_size = 4 + (8 + 56) + (8 + strl_size);
    let movi_size = 4 + frames * (8 + frame_bytes);
    let riff_size = 4 + (8 + hdrl_size) + (8 + movi_size) + (8 + 16 * frames);
    w(&mut out, b"RIFF");
    w(&mut out, &le32(riff_size as u32));
    w(&mut out, b"AVI ");
    w(&mut out, b"LIST");
    w(&mut out, &le32(hdrl_size as u32));
    w(&mut out, b"hdrl");
    w(&mut out, b"avih");
    w(&mut out, &le32(56));
    for v in [
        us_per_frame,
        (frame_bytes as f64 * fps).ceil() as u32,
        0,
        0x10, // AVIF_HASINDEX
        frames as u32,
        0,
        1,
        frame_bytes as u32,
        width as u32,
        height as u32,
        0,
        0,
        0,
        0,
    ] {
        w(&mut out, &le32(v));
    }
    w(&mut out, b"LIST");
    w(&mut out, &le32(strl_size as u32));
    w(&mut out, b"strl");
    w(&mut out, b"strh");
    w(&mut out, &le32(56));
    w(&mut out, b"vids");
    w(&mut out, b"DIB ");
    for v in [
        0u32,
        0,
        0,
        scale,
        rate,
        0,
        frames as u32,
        frame_bytes as u32,
        u32::MAX,
        0,
    ] {
        // flags, priority+language, initial frames, scale, rate, start, length,
        // suggested buffer, quality (-1: default), sample size
        w(&mut out, &le32(v));
    }
    for v in [0u16, 0, width as u16, height as u16] {
        w(&mut out, &v.to_le_bytes());
    }
    w(&mut out, b"strf");
    w(&mut out, &le32(40));
    w(&mut out, &le32(40));
    w(&mut out, &(width as i32).to_le_bytes());
    // Negative: top-down rows. (A positive height means bottom-up rows, which FFmpeg decodes
    // to a negative line stride; OpenCV 5.1's FFmpeg reader crashed on that here.)
    w(&mut out, &(-(height as i32)).to_le_bytes());
    w(&mut out, &1u16.to_le_bytes());
    w(&mut out, &24u16.to_le_bytes());
    for v in [0u32, frame_bytes as u32, 0, 0, 0, 0] {
        w(&mut out, &le32(v));
    }
    w(&mut out, b"LIST");
    w(&mut out, &le32(movi_size as u32));
    let movi_at = out.len();
    w(&mut out, b"movi");
    let mut index = Vec::with_capacity(16 * frames);
    let mut bgr = vec![0u8; frame_bytes];
    for f in 0..frames {
        let src = &rgb[f * frame_rgb..(f + 1) * frame_rgb];
        for y in 0..height {
            let from = &src[y * width * 3..(y + 1) * width * 3];
            let to = &mut bgr[y * row..y * row + width * 3];
            for (t, s) in to.chunks_exact_mut(3).zip(from.chunks_exact(3)) {
                t[0] = s[2];
                t[1] = s[1];
                t[2] = s[0];
            }
        }
        index.extend_from_slice(b"00db");
        index.extend_from_slice(&le32(0x10)); // AVIIF_KEYFRAME
        index.extend_from_slice(&le32((out.len() - movi_at) as u32));
        index.extend_from_slice(&le32(frame_bytes as u32));
        w(&mut out, b"00db");
        w(&mut out, &le32(frame_bytes as u32));
        w(&mut out, &bgr);
    }
    w(&mut out, b"idx1");
    w(&mut out, &le32(index.len() as u32));
    w(&mut out, &index);
    debug_assert_eq!(out.len() as u64, total);
    Ok(out)
}

/// Write an AVI at `path` (atomically: a sibling temporary file renamed into place).
pub fn write_avi(path: &Path, rgb: &[u8], width: usize, height: usize, fps: f64) -> Result<()> {
    let bytes = avi_bytes(rgb, width, height, fps)?;
    let tmp = path.with_extension("avi.partial");
    let mut f = std::fs::File::create(&tmp).map_err(|e| Error::io(&tmp, e))?;
    f.write_all(&bytes).map_err(|e| Error::io(&tmp, e))?;
    drop(f);
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

/// Read back an AVI this module wrote: (width, height, frames as [T·H·W·3] RGB, top row first).
/// A reader for tests and checks, not a general AVI parser.
pub fn read_avi(path: &Path) -> Result<(usize, usize, Vec<u8>)> {
    let b = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let bad = |what: &str| {
        Error::input(
            path,
            format!("an uncompressed AVI as `dataset` writes it ({what})"),
        )
    };
    let u32_at = |at: usize| -> Result<u32> {
        b.get(at..at + 4)
            .map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
            .ok_or_else(|| bad("truncated"))
    };
    if b.get(0..4) != Some(b"RIFF") || b.get(8..12) != Some(b"AVI ") {
        return Err(bad("no RIFF AVI header"));
    }
    let find = |tag: &[u8; 4], from: usize| {
        b[from..]
            .windows(4)
            .position(|w| w == tag)
            .map(|p| p + from)
            .ok_or_else(|| bad("missing chunk"))
    };
    let strf = find(b"strf", 12)?;
    let width = u32_at(strf + 12)? as usize;
    let height = (u32_at(strf + 16)? as i32).unsigned_abs() as usize;
    let movi = find(b"movi", strf)?;
    let row = (width * 3).div_ceil(4) * 4;
    let mut rgb = Vec::new();
    let mut at = movi + 4;
    while b.get(at..at + 4) == Some(b"00db") {
        let size = u32_at(at + 4)? as usize;
        let data = b
            .get(at + 8..at + 8 + size)
            .ok_or_else(|| bad("truncated frame"))?;
        if size != row * height {
            return Err(bad("frame size"));
        }
        for y in 0..height {
            for px in data[y * row..y * row + width * 3].chunks_exact(3) {
                rgb.extend_from_slice(&[px[2], px[1], px[0]]);
            }
        }
        at += 8 + size + (size & 1);
    }
    Ok((width, height, rgb))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_avi_round_trips_its_frames_and_sizes_its_chunks() {
        let (w, h, t) = (6, 4, 3);
        let rgb: Vec<u8> = (0..w * h * 3 * t).map(|k| (k * 7 % 251) as u8).collect();
        let bytes = avi_bytes(&rgb, w, h, 30.0).unwrap();
        let riff = u32::from_le_bytes([bytes[4], bytes[5], bytes[6], bytes[7]]) as usize;
        assert_eq!(riff + 8, bytes.len());
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("vid.avi");
        write_avi(&p, &rgb, w, h, 30.0).unwrap();
        assert!(!p.with_extension("avi.partial").exists());
        let (w2, h2, back) = read_avi(&p).unwrap();
        assert_eq!((w2, h2), (w, h));
        assert_eq!(back, rgb);
        assert!(avi_bytes(&rgb[1..], w, h, 30.0).is_err());
        assert!(avi_bytes(&rgb, w, h, f64::NAN).is_err());
    }
}
