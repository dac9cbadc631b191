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

/// Read an uncompressed AVI: (width, height, frames as [T·H·W·3] RGB, top row first).
///
/// It walks the RIFF tree, so it reads what this module writes and what cameras and capture
/// tools write for the UBFC-rPPG layout: top-down or bottom-up rows (the DIB's height sign),
/// 24- or 32-bit BGR(A), `RGBA`, and planar 4:2:0 YUV (`I420`, `IYUV`, `YV12`: what OpenCV's
/// raw writer stores), `NNdb` or `NNdc` frame chunks, `rec ` lists, zero-size chunks (a
/// dropped frame: the previous one repeats), and OpenDML files over 1 GiB (frames continued in
/// `RIFF AVIX` chunks). A compressed stream (MJPG, H.264, …) is refused with its fourcc and how
/// to decode it.
pub fn read_avi(path: &Path) -> Result<(usize, usize, Vec<u8>)> {
    let b = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let mut reader = AviReader {
        path,
        b: &b,
        format: None,
        streams: 0,
        video_stream: None,
        pending_video: false,
        rgb: Vec::new(),
    };
    let mut at = 0;
    while at + 12 <= b.len() {
        let (id, size) = (&b[at..at + 4], reader.u32_at(at + 4)? as usize);
        if id != b"RIFF" {
            if at == 0 {
                return Err(reader.bad("no RIFF AVI header"));
            }
            break; // trailing bytes after the last RIFF chunk
        }
        if at == 0 && &b[8..12] != b"AVI " {
            return Err(reader.bad("no RIFF AVI header"));
        }
        let end = (at + 8 + size).min(b.len());
        reader.walk(at + 12, end)?;
        at += 8 + size + (size & 1);
    }
    if at < 12 {
        return Err(reader.bad("no RIFF AVI header"));
    }
    let f = reader
        .format
        .ok_or_else(|| reader.bad("no video stream format (strf)"))?;
    Ok((f.width, f.height, reader.rgb))
}

/// A video stream's uncompressed frame layout.
#[derive(Clone, Copy)]
struct AviFormat {
    width: usize,
    height: usize,
    bottom_up: bool,
    pixels: Pixels,
}

/// How a frame's bytes hold its pixels.
#[derive(Clone, Copy, PartialEq)]
enum Pixels {
    /// BI_RGB: BGR or BGRX, rows padded to 4 bytes, bottom-up where the height is positive.
    Bgr(usize),
    /// `RGBA` (what OpenCV's FFmpeg writer stores for that fourcc): R, G, B, A, top-down.
    Rgba,
    /// `I420` / `IYUV` (OpenCV's raw writer, fourcc 0) or `YV12`: 8-bit planar 4:2:0 YUV,
    /// BT.601 limited range, top-down; `YV12` has V before U.
    Yuv420 { v_first: bool },
}

impl AviFormat {
    fn row(&self) -> usize {
        match self.pixels {
            Pixels::Bgr(b) => (self.width * b).div_ceil(4) * 4,
            Pixels::Rgba => self.width * 4,
            Pixels::Yuv420 { .. } => self.width,
        }
    }

    /// One frame's bytes.
    fn frame_bytes(&self) -> usize {
        match self.pixels {
            Pixels::Yuv420 { .. } => {
                self.width * self.height + 2 * self.width.div_ceil(2) * self.height.div_ceil(2)
            }
            _ => self.row() * self.height,
        }
    }
}

/// A 4:2:0 frame (`w`×`h` Y, then the two chroma planes) as RGB, top row first: BT.601
/// limited range, each chroma sample spread over its 2×2 pixels (within 3 of OpenCV's decode of
/// the same file, `scripts/avi_yuv_check.py`).
fn yuv420_rgb(px: &[u8], w: usize, h: usize, v_first: bool, out: &mut Vec<u8>) {
    let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
    let (first, second) = (&px[w * h..w * h + cw * ch], &px[w * h + cw * ch..]);
    let (u, v) = if v_first {
        (second, first)
    } else {
        (first, second)
    };
    for y in 0..h {
        for x in 0..w {
            let c = (y / 2) * cw + x / 2;
            let l = 1.164383 * (px[y * w + x] as f64 - 16.0);
            let (cb, cr) = (u[c] as f64 - 128.0, v[c] as f64 - 128.0);
            let q = |v: f64| v.round().clamp(0.0, 255.0) as u8;
            out.extend_from_slice(&[
                q(l + 1.596027 * cr),
                q(l - 0.391762 * cb - 0.812968 * cr),
                q(l + 2.017232 * cb),
            ]);
        }
    }
}

struct AviReader<'a> {
    path: &'a Path,
    b: &'a [u8],
    format: Option<AviFormat>,
    /// Stream headers (`strh`) seen so far.
    streams: usize,
    /// The first video stream's number (its frames are `NNdb` / `NNdc`).
    video_stream: Option<usize>,
    /// The last `strh` was a video stream's: its `strf` follows.
    pending_video: bool,
    rgb: Vec<u8>,
}

impl AviReader<'_> {
    fn bad(&self, what: &str) -> Error {
        Error::input(self.path, format!("an uncompressed AVI ({what})"))
    }

    fn u32_at(&self, at: usize) -> Result<u32> {
        self.b
            .get(at..at + 4)
            .map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
            .ok_or_else(|| self.bad("truncated"))
    }

    /// The chunks in `b[from..to]`, lists descended into.
    fn walk(&mut self, mut from: usize, to: usize) -> Result<()> {
        while from + 8 <= to {
            let id: [u8; 4] = self.b[from..from + 4].try_into().expect("4 bytes");
            let size = self.u32_at(from + 4)? as usize;
            let data = from + 8;
            let end = data + size;
            if end > to {
                // A frame cut short by a capture that stopped: drop it, as players do.
                if is_frame(&id) {
                    break;
                }
                return Err(self.bad(&format!(
                    "a `{}` chunk runs past its end",
                    String::from_utf8_lossy(&id)
                )));
            }
            match &id {
                b"LIST" if size >= 4 => {
                    if matches!(
                        &self.b[data..data + 4],
                        b"hdrl" | b"strl" | b"movi" | b"rec "
                    ) {
                        self.walk(data + 4, end)?;
                    }
                }
                b"strh" if size >= 4 => {
                    self.pending_video = &self.b[data..data + 4] == b"vids";
                    if self.pending_video && self.video_stream.is_none() {
                        self.video_stream = Some(self.streams);
                    }
                    self.streams += 1;
                }
                b"strf" if self.pending_video && self.format.is_none() => {
                    self.format = Some(self.bitmap_format(data, size)?);
                }
                _ if is_frame(&id) => self.frame(&id, data, size)?,
                _ => {} // avih, indx, ix00, idx1, JUNK, odml, other streams
            }
            from = end + (size & 1);
        }
        Ok(())
    }

    /// A BITMAPINFOHEADER: its size, compression and bit depth.
    fn bitmap_format(&self, data: usize, size: usize) -> Result<AviFormat> {
        if size < 20 {
            return Err(self.bad("a BITMAPINFOHEADER in strf"));
        }
        let width = self.u32_at(data + 4)? as i32;
        let height = self.u32_at(data + 8)? as i32;
        let bits = u16::from_le_bytes([self.b[data + 14], self.b[data + 15]]);
        let compression = self.u32_at(data + 16)?;
        let tag = &self.b[data + 16..data + 20];
        let pixels = match tag {
            [0, 0, 0, 0] => Pixels::Bgr(bits as usize / 8),
            b"RGBA" if bits == 32 => Pixels::Rgba,
            b"I420" | b"IYUV" if bits == 12 => Pixels::Yuv420 { v_first: false },
            b"YV12" if bits == 12 => Pixels::Yuv420 { v_first: true },
            _ => {
                let fourcc = tag
                    .iter()
                    .map(|&c| if c.is_ascii_graphic() { c as char } else { '?' })
                    .collect::<String>();
                return Err(self.bad(&format!(
                    "its video is compressed ({fourcc}); decode it to PNG frames first, e.g. `ffmpeg -i vid.avi -start_number 0 frames/frame_%05d.png`, and put the PPG in ppg.csv"
                )));
            }
        };
        if (compression == 0 && !(bits == 24 || bits == 32)) || width <= 0 || height == 0 {
            return Err(self.bad(&format!(
                "24- or 32-bit frames of a positive size, got {bits}-bit {width}×{height}"
            )));
        }
        Ok(AviFormat {
            width: width as usize,
            height: height.unsigned_abs() as usize,
            // Only BI_RGB rows run bottom-up (a positive height); RGBA and YUV are top-down.
            bottom_up: compression == 0 && height > 0,
            pixels,
        })
    }

    /// One frame chunk of the video stream, as RGB rows top first.
    fn frame(&mut self, id: &[u8; 4], data: usize, size: usize) -> Result<()> {
        let stream = std::str::from_utf8(&id[..2])
            .ok()
            .and_then(|s| s.parse::<usize>().ok());
        if stream != self.video_stream {
            return Ok(()); // another stream's data
        }
        let f = self
            .format
            .ok_or_else(|| self.bad("frames before the video stream's format"))?;
        let frame_rgb = f.width * f.height * 3;
        if size == 0 {
            // A dropped frame: the previous one repeats.
            if self.rgb.len() >= frame_rgb {
                let last = self.rgb.len() - frame_rgb;
                self.rgb.extend_from_within(last..);
            }
            return Ok(());
        }
        let (row, need) = (f.row(), f.frame_bytes());
        if size < need {
            return Err(self.bad(&format!(
                "frames of {need} bytes ({}×{}), got a chunk of {size}",
                f.width, f.height
            )));
        }
        let px = &self.b[data..data + need];
        self.rgb.reserve(frame_rgb);
        if let Pixels::Yuv420 { v_first } = f.pixels {
            yuv420_rgb(px, f.width, f.height, v_first, &mut self.rgb);
            return Ok(());
        }
        let (bytes, rgba) = match f.pixels {
            Pixels::Bgr(b) => (b, false),
            _ => (4, true),
        };
        for y in 0..f.height {
            let src_y = if f.bottom_up { f.height - 1 - y } else { y };
            let line = &px[src_y * row..src_y * row + f.width * bytes];
            for p in line.chunks_exact(bytes) {
                if rgba {
                    self.rgb.extend_from_slice(&p[..3]);
                } else {
                    self.rgb.extend_from_slice(&[p[2], p[1], p[0]]);
                }
            }
        }
        Ok(())
    }
}

/// The frame rate an AVI's header gives its first video stream: `dwRate / dwScale` of its
/// `strh`, else 10⁶ / `dwMicroSecPerFrame` of `avih`; None where the header holds neither.
/// Reads only the file's first MiB (the `hdrl` list comes first).
pub fn frame_rate(path: &Path) -> Result<Option<f64>> {
    use std::io::Read;
    let mut b = Vec::new();
    std::fs::File::open(path)
        .and_then(|f| f.take(1 << 20).read_to_end(&mut b))
        .map_err(|e| Error::io(path, e))?;
    if b.len() < 12 || &b[..4] != b"RIFF" || &b[8..12] != b"AVI " {
        return Err(Error::input(path, "an AVI (no RIFF AVI header)"));
    }
    let u32_at = |at: usize| {
        b.get(at..at + 4)
            .map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
    };
    let (mut stream, mut avih) = (None, None);
    // Depth-first over the lists that hold the headers; stops at `movi`.
    let mut stack = vec![(12usize, b.len())];
    while let Some((mut at, end)) = stack.pop() {
        while at + 8 <= end {
            let (id, Some(size)) = (&b[at..at + 4], u32_at(at + 4)) else {
                break;
            };
            let (data, size) = (at + 8, size as usize);
            match id {
                b"LIST"
                    if b.get(data..data + 4)
                        .is_some_and(|t| t == b"hdrl" || t == b"strl") =>
                {
                    stack.push((data + size + (size & 1), end));
                    stack.push((data + 4, (data + size).min(end)));
                    break;
                }
                b"avih" => avih = u32_at(data).filter(|&us| us > 0),
                b"strh" if stream.is_none() && b.get(data..data + 4) == Some(b"vids") => {
                    if let (Some(scale), Some(rate)) = (u32_at(data + 20), u32_at(data + 24))
                        && scale > 0
                        && rate > 0
                    {
                        stream = Some(rate as f64 / scale as f64);
                    }
                }
                _ => {}
            }
            at = data + size + (size & 1);
        }
    }
    Ok(stream.or(avih.map(|us| 1e6 / us as f64)))
}

/// `NNdb` (uncompressed) or `NNdc` (compressed) video data chunks.
fn is_frame(id: &[u8; 4]) -> bool {
    id[0].is_ascii_digit() && id[1].is_ascii_digit() && (&id[2..] == b"db" || &id[2..] == b"dc")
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
        assert_eq!(frame_rate(&p).unwrap(), Some(30.0));
        for fps in [25.0, 59.94, 12.5] {
            write_avi(&p, &rgb, w, h, fps).unwrap();
            let got = frame_rate(&p).unwrap().unwrap();
            assert!((got - fps).abs() < 1e-6, "{fps}: {got}");
        }
        // Without a stream rate, the main header's frame period.
        let mut b = avi_bytes(&rgb, w, h, 25.0).unwrap();
        let strh = find(&b, b"strh");
        b[strh + 8 + 24..strh + 8 + 28].copy_from_slice(&0u32.to_le_bytes());
        std::fs::write(&p, &b).unwrap();
        assert!((frame_rate(&p).unwrap().unwrap() - 25.0).abs() < 1e-6);
        std::fs::write(&p, b"not an avi at all").unwrap();
        assert!(frame_rate(&p).unwrap_err().to_string().contains("RIFF"));
        assert!(avi_bytes(&rgb[1..], w, h, 30.0).is_err());
        assert!(avi_bytes(&rgb, w, h, f64::NAN).is_err());
    }

    fn find(b: &[u8], tag: &[u8; 4]) -> usize {
        b.windows(4).position(|w| w == tag).unwrap()
    }

    /// The layouts cameras write: bottom-up rows and `00dc` chunks, a dropped (empty) frame, an
    /// OpenDML continuation (`RIFF AVIX`), and a compressed stream refused by its fourcc.
    #[test]
    fn reads_bottom_up_opendml_and_dropped_frames_and_refuses_compressed_video() {
        let (w, h, t) = (5, 3, 2);
        let rgb: Vec<u8> = (0..w * h * 3 * t).map(|k| (k * 13 % 241) as u8).collect();
        let mut b = avi_bytes(&rgb, w, h, 30.0).unwrap();
        // Bottom-up: a positive height and each frame's rows reversed; `00dc` tags.
        let strf = find(&b, b"strf");
        b[strf + 16..strf + 20].copy_from_slice(&(h as i32).to_le_bytes());
        let row = (w * 3).div_ceil(4) * 4;
        let mut at = find(&b, b"movi") + 4;
        while &b[at..at + 4] == b"00db" {
            b[at + 2..at + 4].copy_from_slice(b"dc");
            let frame: Vec<u8> = b[at + 8..at + 8 + row * h].to_vec();
            for y in 0..h {
                let dst = at + 8 + y * row;
                b[dst..dst + row].copy_from_slice(&frame[(h - 1 - y) * row..(h - y) * row]);
            }
            at += 8 + row * h;
        }
        // OpenDML: one more frame (frame 0 again) and a dropped frame in a `RIFF AVIX` chunk.
        let first = find(&b, b"movi") + 4;
        let mut movi = b"movi".to_vec();
        movi.extend_from_slice(&b[first..first + 8 + row * h]);
        movi.extend_from_slice(b"00dc");
        movi.extend_from_slice(&0u32.to_le_bytes());
        let mut avix = b"RIFF".to_vec();
        avix.extend_from_slice(&((4 + 8 + movi.len()) as u32).to_le_bytes());
        avix.extend_from_slice(b"AVIX");
        avix.extend_from_slice(b"LIST");
        avix.extend_from_slice(&(movi.len() as u32).to_le_bytes());
        avix.extend_from_slice(&movi);
        b.extend_from_slice(&avix);
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("vid.avi");
        std::fs::write(&p, &b).unwrap();
        let (w2, h2, back) = read_avi(&p).unwrap();
        assert_eq!((w2, h2), (w, h));
        let f0 = &rgb[..w * h * 3];
        let want = [rgb.as_slice(), f0, f0].concat();
        assert_eq!(back, want);
        // A compressed stream: refused, naming its fourcc and ffmpeg.
        b[strf + 24..strf + 28].copy_from_slice(b"MJPG");
        std::fs::write(&p, &b).unwrap();
        let e = read_avi(&p).unwrap_err().to_string();
        assert!(
            e.contains("MJPG") && e.contains("ffmpeg") && e.contains("vid.avi"),
            "{e}"
        );
        // Not an AVI at all.
        std::fs::write(&p, b"RIFF\x04\0\0\0WAVE").unwrap();
        assert!(read_avi(&p).unwrap_err().to_string().contains("RIFF"));
    }

    /// What OpenCV's FFmpeg writer stores for raw video: planar 4:2:0 YUV (fourcc 0 → `I420`,
    /// `IYUV`; `YV12` with V first), BT.601 limited range, and `RGBA`, both top-down.
    #[test]
    fn reads_yuv_420_and_rgba_frames_top_down() {
        // A 4×4 24-bit container, its header made 4×2 of another layout; one frame.
        let mut b = avi_bytes(&[0u8; 4 * 4 * 3], 4, 4, 30.0).unwrap();
        let strf = find(&b, b"strf") + 8;
        let data = find(&b, b"00db") + 8;
        b[strf + 8..strf + 12].copy_from_slice(&2i32.to_le_bytes());
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("vid.avi");
        // Y per pixel, one chroma sample per 2×2 block: white, black, then red-ish.
        let y = [235u8, 16, 81, 145, 235, 16, 81, 145];
        let want = [[255u8, 255, 255], [0, 0, 0], [254, 0, 0], [255, 74, 74]];
        for (tag, u, v) in [
            (b"I420", [128u8, 90], [128u8, 240]),
            (b"YV12", [128, 240], [128, 90]),
        ] {
            let mut f = b.clone();
            f[strf + 14..strf + 16].copy_from_slice(&12u16.to_le_bytes());
            f[strf + 16..strf + 20].copy_from_slice(tag);
            f[data..data + 8].copy_from_slice(&y);
            f[data + 8..data + 10].copy_from_slice(&u);
            f[data + 10..data + 12].copy_from_slice(&v);
            std::fs::write(&p, &f).unwrap();
            let (w, h, rgb) = read_avi(&p).unwrap();
            assert_eq!((w, h, rgb.len()), (4, 2, 24));
            for (k, px) in rgb.chunks_exact(3).enumerate() {
                assert_eq!(
                    px,
                    want[k % 4],
                    "{} pixel {k}",
                    String::from_utf8_lossy(tag)
                );
            }
        }
        // RGBA: R, G, B, A in order, the first row first.
        let mut f = b.clone();
        f[strf + 14..strf + 16].copy_from_slice(&32u16.to_le_bytes());
        f[strf + 16..strf + 20].copy_from_slice(b"RGBA");
        let px: Vec<u8> = (0..32u8).collect();
        f[data..data + 32].copy_from_slice(&px);
        std::fs::write(&p, &f).unwrap();
        let (_, _, rgb) = read_avi(&p).unwrap();
        let expect: Vec<u8> = px.chunks_exact(4).flat_map(|c| c[..3].to_vec()).collect();
        assert_eq!(rgb, expect);
        // A 4:2:0 chunk too short for its frame names the sizes.
        let mut f = b.clone();
        f[strf + 8..strf + 12].copy_from_slice(&40i32.to_le_bytes());
        f[strf + 14..strf + 16].copy_from_slice(&12u16.to_le_bytes());
        f[strf + 16..strf + 20].copy_from_slice(b"I420");
        std::fs::write(&p, &f).unwrap();
        let e = read_avi(&p).unwrap_err().to_string();
        assert!(e.contains("frames of 240 bytes"), "{e}");
    }
}
