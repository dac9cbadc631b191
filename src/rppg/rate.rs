//! Frame rates: the rate a video was filmed at, and the rate the network reads.
//!
//! A PhysNet's temporal filters are learnt at its training videos' rate: a network trained at
//! 30 fps reading a 60-fps video sees each beat take twice the frames, and the post-processing
//! would read its HR off the wrong frequency axis if it took the rate to be 30. rPPG-Toolbox
//! takes the rate from its config (`FS`, 30 for UBFC-rPPG and PURE) and does not resample; here
//! every video's own rate is read (its meta.json's `fps`, else its `vid.avi` header, else 30,
//! UBFC-rPPG's), and a video more than 1 % away from `[data] fps` (30 by default) is resampled
//! to it before its chunks are made, frames and PPG alike ([`taps`]: to a slower rate, the
//! mean over each output frame's interval, as a camera at that rate would integrate; to a
//! faster one, linearly). A video within 1 % keeps its frames and is scored at its own rate.

use std::path::Path;

/// Rates within this share of each other count as the same (29.97 against 30).
pub const SAME_RATE: f64 = 0.01;

/// UBFC-rPPG's rate, and rPPG-Toolbox's `FS` for it: what a folder that says nothing is taken
/// to be filmed at.
pub const DEFAULT_FPS: f64 = 30.0;

/// Whether `a` and `b` are the same rate (within [`SAME_RATE`]).
pub fn same(a: f64, b: f64) -> bool {
    (a / b - 1.0).abs() <= SAME_RATE
}

/// The rate a video was filmed at: a folder's meta.json `fps`, else its `vid.avi` header's
/// rate; an `.avi` file's header rate; else [`DEFAULT_FPS`].
pub fn source_fps(video: &Path) -> f64 {
    let header = |p: &Path| crate::video::avi::frame_rate(p).ok().flatten();
    let found = if video.is_dir() {
        std::fs::read_to_string(video.join("meta.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .and_then(|m| m.get("fps").and_then(|v| v.as_f64()))
            .or_else(|| {
                Some(video.join("vid.avi"))
                    .filter(|p| p.is_file())
                    .and_then(|p| header(&p))
            })
    } else if video
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("avi"))
    {
        header(video)
    } else {
        None
    };
    found
        .filter(|f| f.is_finite() && *f > 0.0)
        .unwrap_or(DEFAULT_FPS)
}

/// The rate a video filmed at `src` is read at by a network reading at `want`: its own where
/// the two are the same, else `want`.
pub fn read_at(src: f64, want: f64) -> f64 {
    if same(src, want) { src } else { want }
}

/// [`read_at`] for a video folder.
pub fn network_fps(dir: &Path, want: f64) -> f64 {
    read_at(source_fps(dir), want)
}

/// The input frames (of `n`, filmed at `src` fps) that make output frame k at `dst` fps, and
/// their weights, for every k whose time k / dst lies within the input's span. Slower than the
/// input (`dst` < `src`), each output frame is the mean of the input frames its 1 / dst interval
/// covers, weighted by overlap (a camera at `dst` integrates that long: the area filter the
/// frames' resize uses, in time); faster, the two nearest frames, linearly.
pub fn taps(n: usize, src: f64, dst: f64) -> Vec<Vec<(usize, f64)>> {
    if n == 0 {
        return Vec::new();
    }
    let last = (n - 1) as f64;
    let count = (last * dst / src + 1e-9).floor() as usize + 1;
    (0..count)
        .map(|k| {
            let pos = (k as f64 * src / dst).min(last);
            if dst >= src {
                let i = (pos.floor() as usize).min(n - 1);
                let (f, j) = (pos - i as f64, (i + 1).min(n - 1));
                return if f > 0.0 && j != i {
                    vec![(i, 1.0 - f), (j, f)]
                } else {
                    vec![(i, 1.0)]
                };
            }
            // Input frame i covers [i − ½, i + ½); output k covers pos ± ½·src/dst.
            let half = 0.5 * src / dst;
            let (lo, hi) = ((pos - half).max(-0.5), (pos + half).min(last + 0.5));
            let mut w: Vec<(usize, f64)> = ((lo + 0.5).floor().max(0.0) as usize..n)
                .take_while(|&i| (i as f64 - 0.5) < hi)
                .map(|i| {
                    (
                        i,
                        (hi.min(i as f64 + 0.5) - lo.max(i as f64 - 0.5)).max(0.0),
                    )
                })
                .filter(|t| t.1 > 0.0)
                .collect();
            let total: f64 = w.iter().map(|t| t.1).sum();
            w.iter_mut().for_each(|t| t.1 /= total);
            w
        })
        .collect()
}

/// `x` (frames of `per` values) at the output frames `taps` gives, each weighted sum turned
/// back into a value by `back`.
pub fn resample<T: Copy + Into<f64>>(
    x: &[T],
    per: usize,
    taps: &[Vec<(usize, f64)>],
    back: impl Fn(f64) -> T,
) -> Vec<T> {
    let mut out = Vec::with_capacity(taps.len() * per);
    let mut acc = vec![0.0f64; per];
    for t in taps {
        acc.iter_mut().for_each(|a| *a = 0.0);
        for &(i, w) in t {
            let f = &x[i * per..(i + 1) * per];
            acc.iter_mut().zip(f).for_each(|(a, &v)| *a += w * v.into());
        }
        out.extend(acc.iter().map(|&a| back(a)));
    }
    out
}

/// [`resample`] of f64 values.
pub fn resample_f64(x: &[f64], per: usize, taps: &[Vec<(usize, f64)>]) -> Vec<f64> {
    resample(x, per, taps, |v| v)
}

/// A video's 8-bit frames (`per` values each) and PPG, filmed at `src` fps, at `dst` where the
/// two differ (beyond [`SAME_RATE`]): resampled by [`taps`], the frames rounded back to 8
/// bits. Returns whether they were.
pub fn to_rate(frames: &mut Vec<u8>, ppg: &mut Vec<f64>, per: usize, src: f64, dst: f64) -> bool {
    if same(src, dst) || per == 0 {
        return false;
    }
    let at = taps((frames.len() / per).min(ppg.len()), src, dst);
    *frames = resample(frames, per, &at, |v| v.round().clamp(0.0, 255.0) as u8);
    *ppg = resample_f64(ppg, 1, &at);
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_video_at_another_rate_keeps_its_beat_in_seconds() {
        // 4 s of a 1.25-Hz pulse at 60 fps, one grey pixel carrying it and the PPG.
        let (src, dst) = (60.0, 30.0);
        let beat = |t: f64| (std::f64::consts::TAU * 1.25 * t).sin();
        let n = 240;
        let ppg: Vec<f64> = (0..n).map(|k| beat(k as f64 / src)).collect();
        let frames: Vec<u8> = ppg
            .iter()
            .flat_map(|&p| [(128.0 + 50.0 * p).round() as u8; 3])
            .collect();
        let (mut f, mut p) = (frames, ppg);
        assert!(to_rate(&mut f, &mut p, 3, src, dst));
        assert_eq!(p.len(), 120); // 0 … 3.967 s at 30 fps
        assert_eq!(f.len(), 120 * 3);
        // Inside, each is a quarter, half and quarter of three input frames: the beat × g.
        let g = 0.5 + 0.5 * (std::f64::consts::TAU * 1.25 / src).cos();
        for (k, &q) in p.iter().enumerate().skip(1) {
            assert!((q - g * beat(k as f64 / dst)).abs() < 1e-12, "{k}");
            let want = 128.0 + 50.0 * g * beat(k as f64 / dst);
            assert!((f[3 * k] as f64 - want).abs() <= 1.0, "{k}");
        }
        // 25 → 30 fps blends neighbours: frame 1 (1/30 s) lies 5/6 of the way to input 1.
        let up = taps(50, 25.0, 30.0);
        assert_eq!(up.len(), 59); // 0 … 1.96 s
        assert_eq!(up[1].len(), 2);
        assert_eq!(up[1][0].0, 0);
        assert!((up[1][1].1 - 25.0 / 30.0).abs() < 1e-12);
        assert_eq!(
            resample_f64(&[0.0, 6.0, 12.0], 1, &taps(3, 25.0, 30.0))[1],
            5.0
        );
        // 60 → 30 fps: each output frame is the mean of the frames its 1/30 s covers (half of
        // each neighbour, all of the centre one); the first, at the video's edge, of what is there.
        let x: Vec<f64> = (0..9).map(|k| (k * k) as f64).collect();
        let down = resample_f64(&x, 1, &taps(9, 60.0, 30.0));
        assert_eq!(down.len(), 5);
        assert!((down[0] - 0.5 * 1.0 / 1.5).abs() < 1e-12);
        assert!((down[2] - (0.25 * 9.0 + 0.5 * 16.0 + 0.25 * 25.0)).abs() < 1e-12);
        // 50 → 30: the weights are overlaps, at most three, and sum to one.
        for t in taps(100, 50.0, 30.0) {
            assert!((t.iter().map(|w| w.1).sum::<f64>() - 1.0).abs() < 1e-12);
            assert!(t.iter().all(|w| w.1 > 0.0) && t.len() <= 3);
        }
        // Within 1 % nothing moves.
        let before = f.clone();
        assert!(!to_rate(&mut f, &mut p, 3, 30.0, 29.97));
        assert_eq!(f, before);
        assert!(same(29.97, 30.0) && !same(25.0, 30.0));
    }
}
