//! The driving video's own pulse out of the skin: its HR from POS on the skin's mean colour,
//! then the skin's trace in each cell of a UV grid band-stopped around that HR and its 2nd
//! harmonic (`drive`'s module doc).

use crate::error::Result;

/// Half the width of each stop band around the video's own HR and its 2nd harmonic, Hz
/// (± 12 BPM: a real heart's rate wanders by a few BPM over a clip), and the raised-cosine
/// shoulder beyond it.
pub const STOP_HALF_WIDTH_HZ: f64 = 0.2;
pub(super) const STOP_SHOULDER_HZ: f64 = 0.1;

/// `x` with the bands `centres_hz` ± `STOP_HALF_WIDTH_HZ` taken out (raised-cosine shoulders of
/// `STOP_SHOULDER_HZ`), zero-phase: the linear trend removed, the rest filtered in the Fourier
/// domain, the trend put back.
pub fn band_stop(x: &[f64], fps: f64, centres_hz: &[f64]) -> Vec<f64> {
    use rustfft::{FftPlanner, num_complex::Complex};
    let n = x.len();
    if n < 4 {
        return x.to_vec();
    }
    let tm = (n as f64 - 1.0) / 2.0;
    let xm = x.iter().sum::<f64>() / n as f64;
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for (i, v) in x.iter().enumerate() {
        sxy += (i as f64 - tm) * (v - xm);
        sxx += (i as f64 - tm).powi(2);
    }
    let slope = sxy / sxx;
    let trend = |i: usize| xm + slope * (i as f64 - tm);
    let mut buf: Vec<Complex<f64>> = x
        .iter()
        .enumerate()
        .map(|(i, v)| Complex::new(v - trend(i), 0.0))
        .collect();
    let mut planner = FftPlanner::new();
    planner.plan_fft_forward(n).process(&mut buf);
    for (k, c) in buf.iter_mut().enumerate() {
        let f = k.min(n - k) as f64 * fps / n as f64;
        let gain: f64 = centres_hz
            .iter()
            .map(|&f0| {
                let d = (f - f0).abs() - STOP_HALF_WIDTH_HZ;
                if d <= 0.0 {
                    0.0
                } else if d < STOP_SHOULDER_HZ {
                    0.5 * (1.0 - (std::f64::consts::PI * d / STOP_SHOULDER_HZ).cos())
                } else {
                    1.0
                }
            })
            .product();
        *c *= gain;
    }
    planner.plan_fft_inverse(n).process(&mut buf);
    buf.iter()
        .enumerate()
        .map(|(i, c)| c.re / n as f64 + trend(i))
        .collect()
}

/// The UV grid over which the video's own pulse is taken out, cells per side: each cell's own
/// trace is band-stopped, so a pulse whose strength varies over the face (the cheeks more than
/// the forehead) leaves as a whole, not only its mean.
pub const CELLS: usize = 16;

/// A cell's trace is its own where the frame shows it in at least this share of the frames;
/// elsewhere the whole skin's gain stands in.
const CELL_MIN_SHARE: f64 = 0.5;

/// The skin's colour per frame: the whole skin's weighted mean linear RGB and each UV cell's.
pub struct SkinMeans {
    pub whole: Vec<[f64; 3]>,
    /// `[frame][cell]`: the cell's mean linear RGB, None where no skin of it is in view.
    pub cells: Vec<Vec<Option<[f64; 3]>>>,
}

/// What a driving video's own pulse was, and how it was taken out.
pub struct Removal {
    /// Its HR from POS on the skin's mean colour, BPM (None: no peak in the band).
    pub hr_bpm: Option<f64>,
    /// Per frame and channel, the factor the whole skin's mean was multiplied by: m̂(t) / m(t).
    pub gain: Vec<[f64; 3]>,
    /// `[frame][cell]`: the factor for the skin in that UV cell.
    pub cell_gain: Vec<Vec<[f64; 3]>>,
}

/// m̂ / m per sample of the trace `m` (one channel), band-stopped around `bands`.
fn gains(m: &[f64], fps: f64, bands: &[f64]) -> Vec<f64> {
    let kept = band_stop(m, fps, bands);
    m.iter()
        .zip(&kept)
        .map(|(a, b)| {
            if *a > 1e-9 && b.is_finite() {
                (b / a).clamp(0.5, 2.0)
            } else {
                1.0
            }
        })
        .collect()
}

/// The video's own pulse out of the skin's colour `means`: its HR from POS on the whole skin,
/// then each UV cell's trace (gaps filled from the nearest frames that show it) band-stopped
/// around that HR and its 2nd harmonic.
// A cell's index reads both its traces and its gains, frame by frame.
#[allow(clippy::needless_range_loop)]
pub fn removal(means: &SkinMeans, fps: f64) -> Result<Removal> {
    let t = means.whole.len();
    let pos = crate::video::pulse::trace(&means.whole, fps, crate::video::pulse::Method::Pos);
    let hr_bpm = crate::video::pulse::heart_rate(&crate::video::pulse::bandpass(&pos, fps)?, fps);
    let cells = means.cells.first().map_or(0, Vec::len);
    let Some(hr) = hr_bpm else {
        return Ok(Removal {
            hr_bpm,
            gain: vec![[1.0; 3]; t],
            cell_gain: vec![vec![[1.0; 3]; cells]; t],
        });
    };
    let bands = [hr / 60.0, 2.0 * hr / 60.0];
    let mut gain = vec![[1.0; 3]; t];
    for c in 0..3 {
        let m: Vec<f64> = means.whole.iter().map(|v| v[c]).collect();
        for (g, v) in gain.iter_mut().zip(gains(&m, fps, &bands)) {
            g[c] = v;
        }
    }
    let mut cell_gain: Vec<Vec<[f64; 3]>> = gain.iter().map(|g| vec![*g; cells]).collect();
    for q in 0..cells {
        let seen: Vec<usize> = (0..t).filter(|&k| means.cells[k][q].is_some()).collect();
        if (seen.len() as f64) < CELL_MIN_SHARE * t as f64 {
            continue;
        }
        // The gaps take the nearest shown frame's colour (a hold: no pulse is invented there).
        let mut filled = vec![[0.0; 3]; t];
        let mut next = 0;
        for (k, f) in filled.iter_mut().enumerate() {
            while next + 1 < seen.len() && seen[next + 1] <= k {
                next += 1;
            }
            let near =
                if next + 1 < seen.len() && seen[next] < k && seen[next + 1] - k < k - seen[next] {
                    seen[next + 1]
                } else {
                    seen[next]
                };
            *f = means.cells[near][q].unwrap_or([0.0; 3]);
        }
        for c in 0..3 {
            let m: Vec<f64> = filled.iter().map(|v| v[c]).collect();
            for (k, v) in gains(&m, fps, &bands).into_iter().enumerate() {
                if means.cells[k][q].is_some() {
                    cell_gain[k][q][c] = v;
                }
            }
        }
    }
    Ok(Removal {
        hr_bpm,
        gain,
        cell_gain,
    })
}

/// The UV cell of `uv`.
#[inline]
pub(super) fn cell_of([u, v]: [f64; 2]) -> usize {
    let at = |x: f64| ((x * CELLS as f64) as usize).min(CELLS - 1);
    at(v.clamp(0.0, 1.0)) * CELLS + at(u.clamp(0.0, 1.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_band_stop_takes_out_the_bands_and_keeps_the_rest() {
        let fps = 30.0;
        let n = 900;
        let t = |i: usize| i as f64 / fps;
        let own = |i: usize| 0.01 * (2.0 * std::f64::consts::PI * 1.1 * t(i)).sin();
        let keep = |i: usize| 0.01 * (2.0 * std::f64::consts::PI * 1.9 * t(i)).sin();
        let x: Vec<f64> = (0..n)
            .map(|i| 0.5 + 0.001 * i as f64 / n as f64 + own(i) + keep(i))
            .collect();
        let y = band_stop(&x, fps, &[1.1, 2.2]);
        let err: f64 = (0..n)
            .map(|i| (y[i] - (0.5 + 0.001 * i as f64 / n as f64 + keep(i))).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-3, "{err}");
    }
}
