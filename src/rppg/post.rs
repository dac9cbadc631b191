//! rPPG-Toolbox's post-processing (`evaluation/post_process.py`), re-derived: a network's
//! DiffNormalized output is integrated (cumulative sum), detrended by smoothness priors
//! (Tarvainen et al. 2002, λ = 100), band-passed (1st-order Butterworth, 0.6–3.3 Hz, zero
//! phase), and its heart rate read at the periodogram's peak in the band (nfft: the next power
//! of 2); SNR is the power within ±6 BPM of the label's first two harmonics over the rest of
//! the band; MACC the largest |r| over circular lags.

use rustfft::{FftPlanner, num_complex::Complex};
use serde::Serialize;

use crate::error::Result;
use crate::video::pulse::HrEstimator;

/// The band the toolbox filters to and searches for the heart rate in, Hz.
pub const BAND_HZ: (f64, f64) = (0.6, 3.3);
/// The smoothness-priors detrend's λ.
pub const DETREND_LAMBDA: f64 = 100.0;

/// z = (I − (I + λ² DᵀD)⁻¹) x, D the second-difference operator [(n−2)×n]: x minus its
/// smooth trend. I + λ²DᵀD is symmetric positive definite and pentadiagonal: solved by a
/// banded Cholesky factorisation in O(n).
pub fn detrend(x: &[f64], lambda: f64) -> Vec<f64> {
    let n = x.len();
    if n < 3 {
        return vec![0.0; n];
    }
    let l2 = lambda * lambda;
    // DᵀD's bands: main, first and second off-diagonals.
    let mut d0 = vec![6.0; n];
    let mut d1 = vec![-4.0; n - 1];
    let d2 = vec![1.0; n - 2];
    d0[0] = 1.0;
    d0[n - 1] = 1.0;
    d0[1] = 5.0;
    d0[n - 2] = 5.0;
    if n == 3 {
        d0[1] = 4.0;
    }
    d1[0] = -2.0;
    d1[n - 2] = -2.0;
    if n == 3 {
        d1 = vec![-2.0, -2.0];
    }
    // A = I + λ² DᵀD; Cholesky A = L Lᵀ with L lower-banded (bandwidth 2).
    let a0: Vec<f64> = d0.iter().map(|v| 1.0 + l2 * v).collect();
    let a1: Vec<f64> = d1.iter().map(|v| l2 * v).collect();
    let a2: Vec<f64> = d2.iter().map(|v| l2 * v).collect();
    let (mut l0, mut l1, mut l2v) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    for i in 0..n {
        // L[i][i-2], L[i][i-1], L[i][i]
        let li2 = if i >= 2 { a2[i - 2] / l0[i - 2] } else { 0.0 };
        let li1 = if i >= 1 {
            let t = a1[i - 1] - if i >= 2 { li2 * l1[i - 1] } else { 0.0 };
            t / l0[i - 1]
        } else {
            0.0
        };
        let diag = a0[i] - li1 * li1 - li2 * li2;
        l0[i] = diag.max(1e-300).sqrt();
        l1[i] = li1;
        l2v[i] = li2;
    }
    // Solve L y = x, then Lᵀ t = y; z = x − t.
    let mut y = vec![0.0; n];
    for i in 0..n {
        let mut s = x[i];
        if i >= 1 {
            s -= l1[i] * y[i - 1];
        }
        if i >= 2 {
            s -= l2v[i] * y[i - 2];
        }
        y[i] = s / l0[i];
    }
    let mut t = vec![0.0; n];
    for i in (0..n).rev() {
        let mut s = y[i];
        if i + 1 < n {
            s -= l1[i + 1] * t[i + 1];
        }
        if i + 2 < n {
            s -= l2v[i + 2] * t[i + 2];
        }
        t[i] = s / l0[i];
    }
    x.iter().zip(&t).map(|(a, b)| a - b).collect()
}

/// The toolbox's band-pass: `butter(1, [0.6, 3.3], 'bandpass', fs)` applied forward and
/// backward (odd extension of 9 samples, steady-state initial conditions, as scipy's filtfilt).
pub fn bandpass(x: &[f64], fps: f64) -> Result<Vec<f64>> {
    crate::video::pulse::butter_filtfilt(x, 1, BAND_HZ, fps, "fps", "signal")
}

/// How each HR is read off the periodogram: by which rule, and on bins `pad` times finer than
/// the toolbox's (the signal zero-padded to `pad` × the next power of 2 ≥ n; 1 is the
/// toolbox's nfft). A 60-s video at 30 fps has bins of 0.88 BPM at 1 and 0.11 BPM at 8, so the
/// HRs of our videos, whose true HR is known, are not rounded to the toolbox's grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct HrRead {
    pub estimator: HrEstimator,
    pub pad: usize,
}

impl From<HrEstimator> for HrRead {
    fn from(estimator: HrEstimator) -> Self {
        HrRead { estimator, pad: 1 }
    }
}

/// The one-sided periodogram's frequencies and powers (boxcar window, nfft = the next power
/// of 2 ≥ n; powers up to a constant factor, which neither the peak nor the SNR sees).
pub fn periodogram(x: &[f64], fps: f64) -> (Vec<f64>, Vec<f64>) {
    periodogram_padded(x, fps, 1)
}

/// [`periodogram`] on `pad` × its nfft (`pad` ≥ 1): the same spectrum sampled more finely.
pub fn periodogram_padded(x: &[f64], fps: f64, pad: usize) -> (Vec<f64>, Vec<f64>) {
    let nfft = x.len().max(1).next_power_of_two() * pad.max(1);
    let mut buf: Vec<Complex<f64>> = (0..nfft)
        .map(|k| Complex::new(x.get(k).copied().unwrap_or(0.0), 0.0))
        .collect();
    FftPlanner::new().plan_fft_forward(nfft).process(&mut buf);
    let bins = nfft / 2 + 1;
    let f = (0..bins).map(|k| k as f64 * fps / nfft as f64).collect();
    let p = (0..bins).map(|k| buf[k].norm_sqr()).collect();
    (f, p)
}

/// HR (BPM) at the periodogram's peak within the band.
pub fn fft_hr(x: &[f64], fps: f64) -> f64 {
    fft_hr_with(x, fps, HrEstimator::Peak)
}

/// HR (BPM) off the same periodogram, read by `est`: `Peak` is the toolbox's highest bin;
/// `Harmonic` is `video::pulse`'s rule (of the band's peaks with at least 15 % of the top
/// power, the one with the most power at itself plus its 2nd harmonic), so a pulse whose 2nd
/// harmonic the detrend and band-pass have lifted above its fundamental is read at its rate.
/// On bins `pad` times finer where `read` says so ([`HrRead`]).
pub fn fft_hr_with(x: &[f64], fps: f64, read: impl Into<HrRead>) -> f64 {
    let read = read.into();
    let (f, p) = periodogram_padded(x, fps, read.pad);
    crate::video::pulse::peak_bin(&f, &p, BAND_HZ, read.estimator).map_or(f64::NAN, |k| 60.0 * f[k])
}

/// SNR (dB): power within ±6 BPM of `hr_label`'s first two harmonics over the rest of the band.
pub fn snr_db(x: &[f64], hr_label: f64, fps: f64) -> f64 {
    let (f, p) = periodogram(x, fps);
    let (h1, h2, dev) = (hr_label / 60.0, 2.0 * hr_label / 60.0, 6.0 / 60.0);
    let near = |v: f64, h: f64| v >= h - dev && v <= h + dev;
    let (mut sig, mut rest) = (0.0, 0.0);
    for k in 0..f.len() {
        if near(f[k], h1) || near(f[k], h2) {
            sig += p[k];
        } else if f[k] >= BAND_HZ.0 && f[k] <= BAND_HZ.1 {
            rest += p[k];
        }
    }
    if rest > 0.0 {
        10.0 * (sig / rest).log10()
    } else {
        0.0
    }
}

/// Pearson r of two signals over their common length (0 when either is constant).
pub fn pearson(a: &[f64], b: &[f64]) -> f64 {
    crate::video::pulse::pearson(a, b).unwrap_or(0.0)
}

/// The maximum |r| between `pred` and `gt` rolled by every lag 0..n−1.
pub fn macc(pred: &[f64], gt: &[f64]) -> f64 {
    let n = pred.len().min(gt.len());
    (0..n.saturating_sub(1))
        .map(|lag| {
            let rolled: Vec<f64> = (0..n).map(|i| gt[(i + n - lag) % n]).collect();
            pearson(&pred[..n], &rolled).abs()
        })
        .fold(0.0, f64::max)
}

/// One video's HR and quality, as `calculate_metric_per_video` reports them.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct VideoHr {
    pub hr_label_bpm: f64,
    pub hr_pred_bpm: f64,
    pub snr_db: f64,
    pub macc: f64,
}

/// The signal an HR is read from: `x` integrated (its running sum) when it is DiffNormalized
/// (`diff`), detrended (λ 100) and band-passed (0.6–3.3 Hz), as the toolbox post-processes it.
pub fn processed(x: &[f64], fps: f64, diff: bool) -> Result<Vec<f64>> {
    let s: Vec<f64> = if diff {
        x.iter()
            .scan(0.0, |acc, v| {
                *acc += v;
                Some(*acc)
            })
            .collect()
    } else {
        x.to_vec()
    };
    bandpass(&detrend(&s, DETREND_LAMBDA), fps)
}

/// A video's prediction and label (DiffNormalized when `diff`) → its HR (both read by `est`),
/// SNR and MACC.
pub fn per_video(
    pred: &[f64],
    label: &[f64],
    fps: f64,
    diff: bool,
    read: impl Into<HrRead>,
) -> Result<VideoHr> {
    let read = read.into();
    let (p, l) = (processed(pred, fps, diff)?, processed(label, fps, diff)?);
    let hr_label = fft_hr_with(&l, fps, read);
    Ok(VideoHr {
        hr_label_bpm: hr_label,
        hr_pred_bpm: fft_hr_with(&p, fps, read),
        snr_db: snr_db(&p, hr_label, fps),
        macc: macc(&p, &l),
    })
}

/// MAE, RMSE, MAPE (%), Pearson r of HR over videos, and their mean SNR.
#[derive(Debug, Clone, Serialize)]
pub struct Metrics {
    pub videos: usize,
    pub mae_bpm: f64,
    pub rmse_bpm: f64,
    pub mape_pct: f64,
    pub pearson: f64,
    pub snr_db: f64,
}

pub fn metrics(v: &[VideoHr]) -> Metrics {
    let n = v.len().max(1) as f64;
    let err: Vec<f64> = v.iter().map(|h| h.hr_pred_bpm - h.hr_label_bpm).collect();
    let pred: Vec<f64> = v.iter().map(|h| h.hr_pred_bpm).collect();
    let label: Vec<f64> = v.iter().map(|h| h.hr_label_bpm).collect();
    Metrics {
        videos: v.len(),
        mae_bpm: err.iter().map(|e| e.abs()).sum::<f64>() / n,
        rmse_bpm: (err.iter().map(|e| e * e).sum::<f64>() / n).sqrt(),
        mape_pct: 100.0
            * v.iter()
                .map(|h| ((h.hr_pred_bpm - h.hr_label_bpm) / h.hr_label_bpm).abs())
                .sum::<f64>()
            / n,
        pearson: pearson(&pred, &label),
        snr_db: v.iter().map(|h| h.snr_db).sum::<f64>() / n,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The dense reference: (I − (I + λ²DᵀD)⁻¹) x by Gaussian elimination.
    fn detrend_dense(x: &[f64], lambda: f64) -> Vec<f64> {
        let n = x.len();
        let mut a = vec![vec![0.0; n]; n];
        for (i, row) in a.iter_mut().enumerate() {
            row[i] = 1.0;
        }
        for r in 0..n - 2 {
            let d = [(r, 1.0), (r + 1, -2.0), (r + 2, 1.0)];
            for &(i, di) in &d {
                for &(j, dj) in &d {
                    a[i][j] += lambda * lambda * di * dj;
                }
            }
        }
        let mut b = x.to_vec();
        for c in 0..n {
            let p = a[c][c];
            for r in c + 1..n {
                let f = a[r][c] / p;
                for k in c..n {
                    a[r][k] -= f * a[c][k];
                }
                b[r] -= f * b[c];
            }
        }
        let mut t = vec![0.0; n];
        for r in (0..n).rev() {
            let s: f64 = (r + 1..n).map(|k| a[r][k] * t[k]).sum();
            t[r] = (b[r] - s) / a[r][r];
        }
        x.iter().zip(&t).map(|(a, b)| a - b).collect()
    }

    #[test]
    fn the_banded_detrend_matches_the_dense_solve() {
        for n in [3, 4, 5, 17, 64] {
            let x: Vec<f64> = (0..n)
                .map(|i| 0.01 * (i * i) as f64 + (i as f64 * 0.9).sin())
                .collect();
            for lambda in [1.0, 10.0, 100.0] {
                let (a, b) = (detrend(&x, lambda), detrend_dense(&x, lambda));
                for (p, q) in a.iter().zip(&b) {
                    assert!(
                        (p - q).abs() < 1e-7 * (1.0 + q.abs()),
                        "n {n} λ {lambda}: {p} {q}"
                    );
                }
            }
        }
        // A straight line is all trend.
        let line: Vec<f64> = (0..50).map(|i| 3.0 + 0.5 * i as f64).collect();
        assert!(detrend(&line, 100.0).iter().all(|v| v.abs() < 1e-6));
    }

    #[test]
    fn a_slow_pulse_with_ordinary_harmonics_is_read_at_its_rate_only_by_the_harmonic_rule() {
        // The held-out set's subject21: our synthetic PPG at 48.6 BPM (mean HR 48.9), whose
        // 2nd harmonic has 0.30 of the fundamental's power. The λ = 100 detrend and the 0.6-Hz
        // band edge, applied as the toolbox applies them, lift the harmonic above the
        // fundamental, so the toolbox's peak reads twice the rate.
        let (fps, hr) = (30.0, 48.87);
        let x =
            crate::video::ppg::Synthetic::parse("synthetic:hr=48.633,hrv=0.0124,seed=1105185585")
                .unwrap()
                .generate(fps, 1800);
        let diff: Vec<f64> = x.windows(2).map(|w| w[1] - w[0]).chain([0.0]).collect();
        let peak = per_video(&diff, &diff, fps, true, HrEstimator::Peak).unwrap();
        let harmonic = per_video(&diff, &diff, fps, true, HrEstimator::Harmonic).unwrap();
        // nfft 2048 at 30 fps: bins of 0.88 BPM.
        assert!((peak.hr_pred_bpm - 2.0 * hr).abs() < 1.0, "{peak:?}");
        assert!((harmonic.hr_pred_bpm - hr).abs() < 1.0, "{harmonic:?}");
        assert_eq!(harmonic.hr_label_bpm, harmonic.hr_pred_bpm);
        // A fundamental-dominant pulse at 90 BPM reads the same either way.
        let w = std::f64::consts::TAU * 90.0 / 60.0 / fps;
        let y: Vec<f64> = (0..1800)
            .map(|i| (w * i as f64).sin() + 0.5 * (2.0 * w * i as f64).sin())
            .collect();
        let d: Vec<f64> = y.windows(2).map(|w| w[1] - w[0]).chain([0.0]).collect();
        let (a, b) = (
            per_video(&d, &d, fps, true, HrEstimator::Peak).unwrap(),
            per_video(&d, &d, fps, true, HrEstimator::Harmonic).unwrap(),
        );
        assert_eq!(a.hr_pred_bpm, b.hr_pred_bpm);
        assert!((a.hr_pred_bpm - 90.0).abs() < 1.0, "{a:?}");
    }

    #[test]
    fn a_clean_pulse_gives_its_heart_rate_and_a_high_snr() {
        let fps = 30.0;
        let hr = 72.0;
        let x: Vec<f64> = (0..900)
            .map(|i| (std::f64::consts::TAU * hr / 60.0 * i as f64 / fps).sin() + 0.002 * i as f64)
            .collect();
        let diff: Vec<f64> = x.windows(2).map(|w| w[1] - w[0]).chain([0.0]).collect();
        let v = per_video(&diff, &diff, fps, true, HrEstimator::Peak).unwrap();
        // nfft 1024 at 30 fps: bins of 1.76 BPM.
        assert!((v.hr_pred_bpm - hr).abs() < 1.8, "{v:?}");
        assert_eq!(v.hr_pred_bpm, v.hr_label_bpm);
        assert!(v.snr_db > 10.0 && v.macc > 0.99, "{v:?}");
        let m = metrics(&[v, v]);
        assert_eq!(m.mae_bpm, 0.0);
        assert!(bandpass(&x[..5], fps).is_err());
        assert!(bandpass(&x, 5.0).is_err());
    }

    #[test]
    fn a_padded_periodogram_reads_a_rate_between_the_toolboxs_bins() {
        // 60 s at 30 fps: nfft 2048, bins of 0.879 BPM; 75.23 BPM lies 0.41 of a bin from
        // the nearest, 74.71 … 75.59.
        let (fps, hr) = (30.0, 75.23);
        let x: Vec<f64> = (0..1800)
            .map(|i| (std::f64::consts::TAU * hr / 60.0 * i as f64 / fps).sin())
            .collect();
        let diff: Vec<f64> = x.windows(2).map(|w| w[1] - w[0]).chain([0.0]).collect();
        let bin = 60.0 * fps / 2048.0;
        let at = |pad: usize| {
            let read = HrRead {
                estimator: HrEstimator::Peak,
                pad,
            };
            per_video(&diff, &diff, fps, true, read)
                .unwrap()
                .hr_pred_bpm
        };
        let one = at(1);
        // Pad 1 is the toolbox's nfft, the estimator's own path.
        let plain = per_video(&diff, &diff, fps, true, HrEstimator::Peak).unwrap();
        assert_eq!(one, plain.hr_pred_bpm);
        assert!(
            (one - hr).abs() > 0.3 && (one - hr).abs() <= bin / 2.0,
            "{one}"
        );
        for pad in [8, 16] {
            let v = at(pad);
            // Within half of its own, finer bin (and the detrend's and band-pass's pull).
            assert!((v - hr).abs() < bin / pad as f64, "pad {pad}: {v}");
        }
        let (f1, _) = periodogram(&x, fps);
        let (f8, p8) = periodogram_padded(&x, fps, 8);
        assert_eq!((f1.len(), f8.len()), (1025, 8193));
        assert!((f8[8] - f1[1]).abs() < 1e-12 && p8.iter().all(|v| v.is_finite()));
    }
}
