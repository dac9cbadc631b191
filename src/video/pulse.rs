//! Remote PPG: recover the pulse from a video's mean skin colour.
//!
//! - GREEN: the green trace (Verkruysse et al. 2008).
//! - CHROM (de Haan & Jeanne 2013): per 1.6 s window, X = 3R − 2G, Y = 1.5R + G − 1.5B on the
//!   window-normalised colour, S = X − (σX/σY)·Y, Hann-weighted overlap-add.
//! - POS (Wang et al. 2017): per 1.6 s window, S1 = G − B, S2 = G + B − 2R on the normalised
//!   colour, h = S1 + (σ1/σ2)·S2, overlap-added (zero-mean).
//!
//! Every trace is then band-passed 0.7–2.5 Hz with a zero-phase Butterworth filter of order 6
//! (a 3rd-order prototype, as scipy's `butter(3, ..., 'bandpass')`, run forward and backward).
//! Heart rate is the peak of a Hann-windowed, zero-padded periodogram in the pass band, refined
//! by parabolic interpolation. SNR follows de Haan & Jeanne (2013) as the rPPG-Toolbox computes
//! it: power within ±0.1 Hz of the reference HR and of its 2nd harmonic, over the rest of
//! 0.6–3.3 Hz, in dB.

use rustfft::{FftPlanner, num_complex::Complex};
use sci_rs::signal::filter::design::{DigitalFilter, FilterBandType, FilterOutputType, butter_dyn};
use sci_rs::signal::filter::sosfiltfilt_dyn;
use serde::Serialize;

use crate::error::{Error, Result};

pub const BAND_HZ: (f64, f64) = (0.7, 2.5);
pub const POS_WINDOW_S: f64 = 1.6;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    Pos,
    Chrom,
    Green,
}

pub const METHODS: [Method; 3] = [Method::Pos, Method::Chrom, Method::Green];

fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len().max(1) as f64
}

fn std(x: &[f64]) -> f64 {
    let m = mean(x);
    (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / x.len().max(1) as f64).sqrt()
}

/// Pearson r (None when either side is constant).
pub fn pearson(a: &[f64], b: &[f64]) -> Option<f64> {
    let n = a.len().min(b.len());
    let (ma, mb) = (mean(&a[..n]), mean(&b[..n]));
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for i in 0..n {
        let (x, y) = (a[i] - ma, b[i] - mb);
        sab += x * y;
        saa += x * x;
        sbb += y * y;
    }
    let d = (saa * sbb).sqrt();
    (d > 1e-300).then(|| sab / d)
}

/// Zero-phase band-pass over [`BAND_HZ`] (order-6 Butterworth, forward-backward).
pub fn bandpass(x: &[f64], fps: f64) -> Result<Vec<f64>> {
    let m = mean(x);
    let centred: Vec<f64> = x.iter().map(|v| v - m).collect();
    butter_filtfilt(&centred, 3, BAND_HZ, fps, "--fps", "video")
}

/// A Butterworth band-pass of `order` (per band edge) over `band` Hz at `fps`, applied forward
/// and backward (second-order sections, odd extension of 3·(2·sections + 1) samples, as scipy's
/// `sosfiltfilt`). `fps_field` and `what` name the frame rate and the signal in errors.
pub fn butter_filtfilt(
    x: &[f64],
    order: usize,
    band: (f64, f64),
    fps: f64,
    fps_field: &str,
    what: &str,
) -> Result<Vec<f64>> {
    if !(fps.is_finite() && fps > 2.0 * band.1) {
        return Err(Error::invalid(
            fps_field,
            format!("a frame rate above {} Hz, got {fps}", 2.0 * band.1),
        ));
    }
    let DigitalFilter::Sos(sos) = butter_dyn(
        order,
        vec![band.0, band.1],
        Some(FilterBandType::Bandpass),
        Some(false),
        Some(FilterOutputType::Sos),
        Some(fps),
    ) else {
        return Err(Error::Internal("Butterworth design gave no SOS".into()));
    };
    let pad = 3 * (2 * sos.sos.len() + 1);
    if x.len() <= pad {
        return Err(Error::invalid(
            what,
            format!(
                "more than {pad} frames for the band-pass filter, got {}",
                x.len()
            ),
        ));
    }
    Ok(sosfiltfilt_dyn(x.iter().copied(), &sos.sos))
}

/// The raw (unfiltered) pulse trace of `method` from per-frame mean RGB.
pub fn trace(rgb: &[[f64; 3]], fps: f64, method: Method) -> Vec<f64> {
    let n = rgb.len();
    match method {
        Method::Green => rgb.iter().map(|c| c[1]).collect(),
        Method::Pos | Method::Chrom => {
            let l = ((POS_WINDOW_S * fps).ceil() as usize).clamp(2, n.max(2));
            let mut h = vec![0.0; n];
            if n < l {
                return h;
            }
            let step = if method == Method::Chrom { l / 2 } else { 1 };
            let hann: Vec<f64> = (0..l)
                .map(|i| 0.5 - 0.5 * (std::f64::consts::TAU * i as f64 / (l - 1) as f64).cos())
                .collect();
            let mut start = 0;
            while start + l <= n {
                let w = &rgb[start..start + l];
                let mu: [f64; 3] =
                    std::array::from_fn(|c| mean(&w.iter().map(|p| p[c]).collect::<Vec<_>>()));
                if mu.iter().any(|m| *m <= 0.0) {
                    start += step.max(1);
                    continue;
                }
                let cn: Vec<[f64; 3]> = w
                    .iter()
                    .map(|p| [p[0] / mu[0], p[1] / mu[1], p[2] / mu[2]])
                    .collect();
                let (s1, s2): (Vec<f64>, Vec<f64>) = match method {
                    Method::Pos => cn
                        .iter()
                        .map(|c| (c[1] - c[2], c[1] + c[2] - 2.0 * c[0]))
                        .unzip(),
                    _ => cn
                        .iter()
                        .map(|c| (3.0 * c[0] - 2.0 * c[1], 1.5 * c[0] + c[1] - 1.5 * c[2]))
                        .unzip(),
                };
                let (sd1, sd2) = (std(&s1), std(&s2));
                let alpha = if sd2 > 1e-12 { sd1 / sd2 } else { 0.0 };
                let seg: Vec<f64> = match method {
                    Method::Pos => s1.iter().zip(&s2).map(|(a, b)| a + alpha * b).collect(),
                    _ => s1.iter().zip(&s2).map(|(a, b)| a - alpha * b).collect(),
                };
                let ms = mean(&seg);
                for (i, v) in seg.iter().enumerate() {
                    let weight = if method == Method::Chrom {
                        hann[i]
                    } else {
                        1.0
                    };
                    h[start + i] += weight * (v - ms);
                }
                start += step.max(1);
            }
            h
        }
    }
}

/// Power spectrum of `x` (Hann window, zero-padded to ≥ 2^14) as (freq_hz, power).
pub fn spectrum(x: &[f64], fps: f64) -> (Vec<f64>, Vec<f64>) {
    let n = x.len();
    let nfft = n.next_power_of_two().max(1 << 14);
    let m = mean(x);
    let mut buf: Vec<Complex<f64>> = (0..nfft)
        .map(|i| {
            if i < n {
                let w =
                    0.5 - 0.5 * (std::f64::consts::TAU * i as f64 / (n.max(2) - 1) as f64).cos();
                Complex::new((x[i] - m) * w, 0.0)
            } else {
                Complex::new(0.0, 0.0)
            }
        })
        .collect();
    FftPlanner::new().plan_fft_forward(nfft).process(&mut buf);
    let half = nfft / 2 + 1;
    let f = (0..half).map(|k| k as f64 * fps / nfft as f64).collect();
    let p = buf[..half].iter().map(|c| c.norm_sqr()).collect();
    (f, p)
}

/// How a heart rate is read off the spectrum.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum, Default)]
#[serde(rename_all = "lowercase")]
pub enum HrEstimator {
    /// The highest periodogram bin in the pass band.
    Peak,
    /// Among the pass band's spectral peaks with at least [`HARMONIC_RATIO`] of the highest
    /// one's power, the one with the most power at itself plus its 2nd harmonic: a pulse
    /// whose 2nd harmonic outweighs its fundamental (a peaky wave with a strong reflected
    /// wave) is read at its heart rate, and weak sub-harmonic noise is never chosen.
    #[default]
    Harmonic,
}

pub const HARMONIC_RATIO: f64 = 0.15;

/// Heart rate (BPM) at the spectral peak inside the pass band.
pub fn heart_rate(x: &[f64], fps: f64) -> Option<f64> {
    heart_rate_with(x, fps, HrEstimator::default())
}

/// The bin a heart rate is read at, among bins 1..n−1 of the spectrum (`f` Hz, power `p`)
/// inside `band` (Hz): the highest (`Peak`), or (`Harmonic`) among the band's local peaks with
/// at least [`HARMONIC_RATIO`] of the highest one's power, the one with the most power at itself
/// plus the highest bin within ±3 % of twice its frequency. None where the band holds no bin.
pub fn peak_bin(f: &[f64], p: &[f64], band: (f64, f64), est: HrEstimator) -> Option<usize> {
    let n = f.len().min(p.len());
    let inside = |k: usize| f[k] >= band.0 && f[k] <= band.1;
    let mut best: Option<usize> = None;
    for k in 1..n.saturating_sub(1) {
        if inside(k) && best.is_none_or(|b| p[k] > p[b]) {
            best = Some(k);
        }
    }
    if let (HrEstimator::Harmonic, Some(top)) = (est, best) {
        let score = |k: usize| {
            let (lo, hi) = ((2 * k * 97) / 100, ((2 * k * 103) / 100).min(n - 1));
            p[k] + p
                .get(lo..=hi)
                .map_or(0.0, |s| s.iter().cloned().fold(0.0, f64::max))
        };
        for k in 1..n - 1 {
            if inside(k)
                && p[k] >= p[k - 1]
                && p[k] >= p[k + 1]
                && p[k] >= HARMONIC_RATIO * p[top]
                && best.is_none_or(|b| score(k) > score(b))
            {
                best = Some(k);
            }
        }
    }
    best
}

/// Heart rate (BPM) with a chosen estimator.
pub fn heart_rate_with(x: &[f64], fps: f64, est: HrEstimator) -> Option<f64> {
    let (f, p) = spectrum(x, fps);
    let k = peak_bin(&f, &p, BAND_HZ, est)?;
    if p[k] <= 0.0 || !p[k].is_finite() {
        return None;
    }
    let (a, b, c) = (p[k - 1], p[k], p[k + 1]);
    let denom = a - 2.0 * b + c;
    let shift = if denom.abs() > 0.0 {
        0.5 * (a - c) / denom
    } else {
        0.0
    };
    Some((f[k] + shift.clamp(-0.5, 0.5) * (f[1] - f[0])) * 60.0)
}

/// SNR in dB of `x` against a reference heart rate (see the module docs).
pub fn snr_db(x: &[f64], fps: f64, hr_bpm: f64) -> Option<f64> {
    let (f, p) = spectrum(x, fps);
    let f0 = hr_bpm / 60.0;
    let (mut signal, mut noise) = (0.0, 0.0);
    for (fk, pk) in f.iter().zip(&p) {
        if !(0.6..=3.3).contains(fk) {
            continue;
        }
        if (fk - f0).abs() <= 0.1 || (fk - 2.0 * f0).abs() <= 0.1 {
            signal += pk;
        } else {
            noise += pk;
        }
    }
    (signal > 0.0 && noise > 0.0).then(|| 10.0 * (signal / noise).log10())
}

#[derive(Debug, Clone, Serialize)]
pub struct Window {
    pub start_s: f64,
    pub hr_bpm: Option<f64>,
    pub gt_hr_bpm: Option<f64>,
    pub snr_db: Option<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct Metrics {
    /// Over the 30 s windows: |HR − HR_gt|.
    pub hr_mae_bpm: f64,
    pub hr_rmse_bpm: f64,
    /// Pearson r of windowed HR against ground-truth HR (None if either is constant).
    pub hr_pearson_r: Option<f64>,
    /// Pearson r of the band-passed pulse against the band-passed ground-truth PPG (sign is
    /// method-dependent: more blood darkens the skin).
    pub waveform_pearson_r: Option<f64>,
    pub snr_db_mean: Option<f64>,
    pub clip_snr_db: Option<f64>,
    pub windows: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct MethodResult {
    /// `pos`, `chrom`, `green` or a network's name.
    pub method: String,
    pub hr_estimator: HrEstimator,
    pub clip_hr_bpm: Option<f64>,
    pub windows: Vec<Window>,
    pub metrics: Option<Metrics>,
}

pub const HR_WINDOW_S: f64 = 30.0;
pub const HR_STRIDE_S: f64 = 1.0;

/// A trained network that reads the pulse from a video's frames. `rppg` implements it and the
/// CLI hands it in, so that this stage never imports the one below it.
pub trait PulseNetwork {
    /// Its name in the output (`physnet`).
    fn name(&self) -> String;
    /// The pulse, one value per frame from the first (it may cover fewer frames than the
    /// video: a network that reads whole chunks drops the remainder), before the band-pass.
    fn trace(&self, video: &crate::video::trace::Frames, fps: f64) -> Result<Vec<f64>>;
}

/// Run one method over mean-RGB frames, with an optional ground-truth PPG at the same rate.
pub fn analyse(
    rgb: &[[f64; 3]],
    fps: f64,
    method: Method,
    gt: Option<&[f64]>,
    est: HrEstimator,
) -> Result<MethodResult> {
    let name = serde_json::to_value(method)
        .ok()
        .and_then(|v| v.as_str().map(String::from))
        .unwrap_or_default();
    analyse_trace(name, &trace(rgb, fps, method), fps, gt, est)
}

/// Score a pulse trace (one value per frame, before the band-pass) as `analyse` scores a
/// method's: HR in 30 s windows, and against the ground truth when there is one.
pub fn analyse_trace(
    method: String,
    raw: &[f64],
    fps: f64,
    gt: Option<&[f64]>,
    est: HrEstimator,
) -> Result<MethodResult> {
    let heart_rate = |x: &[f64], fps: f64| heart_rate_with(x, fps, est);
    let pulse = bandpass(raw, fps)?;
    let gt = match gt {
        Some(g) => {
            if g.len() < raw.len() {
                return Err(Error::invalid(
                    "--gt",
                    format!(
                        "a ground truth of at least {} samples at the video rate, got {}",
                        raw.len(),
                        g.len()
                    ),
                ));
            }
            Some(bandpass(&g[..raw.len()], fps)?)
        }
        None => None,
    };
    let win = ((HR_WINDOW_S * fps).round() as usize).min(pulse.len());
    let stride = ((HR_STRIDE_S * fps).round() as usize).max(1);
    let mut windows = Vec::new();
    let mut start = 0;
    while start + win <= pulse.len() {
        let seg = &pulse[start..start + win];
        let gt_hr = gt
            .as_ref()
            .and_then(|g| heart_rate(&g[start..start + win], fps));
        windows.push(Window {
            start_s: start as f64 / fps,
            hr_bpm: heart_rate(seg, fps),
            gt_hr_bpm: gt_hr,
            snr_db: gt_hr.and_then(|h| snr_db(seg, fps, h)),
        });
        start += stride;
    }
    let metrics = gt.as_ref().map(|g| {
        let pairs: Vec<(f64, f64)> = windows
            .iter()
            .map(|w| (w.hr_bpm.unwrap_or(0.0), w.gt_hr_bpm.unwrap_or(0.0)))
            .collect();
        let err: Vec<f64> = pairs.iter().map(|(a, b)| a - b).collect();
        let snrs: Vec<f64> = windows.iter().filter_map(|w| w.snr_db).collect();
        let (a, b): (Vec<f64>, Vec<f64>) = pairs.iter().cloned().unzip();
        let hr_r = pearson(&a, &b).filter(|_| std(&b) > 0.5);
        Metrics {
            hr_mae_bpm: mean(&err.iter().map(|e| e.abs()).collect::<Vec<_>>()),
            hr_rmse_bpm: mean(&err.iter().map(|e| e * e).collect::<Vec<_>>()).sqrt(),
            hr_pearson_r: hr_r,
            waveform_pearson_r: pearson(&pulse, g),
            snr_db_mean: (!snrs.is_empty()).then(|| mean(&snrs)),
            clip_snr_db: heart_rate(g, fps).and_then(|h| snr_db(&pulse, fps, h)),
            windows: windows.len(),
        }
    });
    Ok(MethodResult {
        method,
        hr_estimator: est,
        clip_hr_bpm: heart_rate(&pulse, fps),
        windows,
        metrics,
    })
}

/// The blood-volume-pulse signature of de Haan & van Leest (2014): the normalised per-channel
/// pulsatile amplitude of skin under a white-balanced camera.
pub const DE_HAAN_SIGNATURE: [f64; 3] = [0.33, 0.77, 0.53];

/// `v` scaled to unit length (a zero vector stays zero).
pub fn unit(v: [f64; 3]) -> [f64; 3] {
    let n = v.iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-300);
    v.map(|x| x / n)
}

/// Angle in degrees between two directions.
pub fn angle_deg(a: [f64; 3], b: [f64; 3]) -> f64 {
    let (a, b) = (unit(a), unit(b));
    (a[0] * b[0] + a[1] * b[1] + a[2] * b[2])
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees()
}

/// The pulse's colour direction in a video, against its ground truth.
#[derive(Debug, Clone, Serialize)]
pub struct Signature {
    /// Per channel: the band-passed relative colour (c / mean c − 1) regressed on the
    /// band-passed ground truth, per unit of it.
    pub per_gt_unit: [f64; 3],
    /// `per_gt_unit` normalised and signed so that green is positive: a channel that moves
    /// against green (brighter with more blood where green darkens) is negative.
    pub unit: [f64; 3],
    /// The angle between `unit` and `DE_HAAN_SIGNATURE`, degrees.
    pub angle_deg: f64,
}

/// The pulse signature of mean-RGB frames against a ground truth at the same rate; `None` if a
/// channel's mean is not positive or the truth does not vary in the pass band.
pub fn signature(rgb: &[[f64; 3]], fps: f64, gt: &[f64]) -> Result<Option<Signature>> {
    let n = rgb.len().min(gt.len());
    let g = bandpass(&gt[..n], fps)?;
    let gg: f64 = g.iter().map(|v| v * v).sum();
    if !(gg > 0.0 && gg.is_finite()) {
        return Ok(None);
    }
    let mut a = [0.0; 3];
    for (c, ac) in a.iter_mut().enumerate() {
        let m = mean(&rgb[..n].iter().map(|p| p[c]).collect::<Vec<_>>());
        if !(m > 0.0 && m.is_finite()) {
            return Ok(None);
        }
        let x = bandpass(
            &rgb[..n].iter().map(|p| p[c] / m - 1.0).collect::<Vec<_>>(),
            fps,
        )?;
        *ac = x.iter().zip(&g).map(|(x, g)| x * g).sum::<f64>() / gg;
    }
    let norm = a.iter().map(|v| v * v).sum::<f64>().sqrt();
    if !(norm > 0.0 && norm.is_finite()) {
        return Ok(None);
    }
    let sign = if a[1] < 0.0 { -1.0 } else { 1.0 };
    let u = unit(a.map(|v| sign * v));
    Ok(Some(Signature {
        per_gt_unit: a,
        unit: u,
        angle_deg: angle_deg(u, DE_HAAN_SIGNATURE),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sine_video(hr: f64, fps: f64, n: usize, amp: f64) -> Vec<[f64; 3]> {
        (0..n)
            .map(|i| {
                let s = (std::f64::consts::TAU * hr / 60.0 * i as f64 / fps).sin();
                // The skin pulse signature of de Haan & van Leest (2014): relative amplitudes
                // 0.33 : 0.77 : 0.53 in R : G : B.
                [
                    0.6 * (1.0 + 0.33 * amp * s),
                    0.4 * (1.0 + 0.77 * amp * s),
                    0.3 * (1.0 + 0.53 * amp * s),
                ]
            })
            .collect()
    }

    #[test]
    fn every_method_finds_a_clean_pulse() {
        let (fps, n) = (30.0, 1800);
        let rgb = sine_video(75.0, fps, n, 0.004);
        let gt: Vec<f64> = (0..n)
            .map(|i| (std::f64::consts::TAU * 75.0 / 60.0 * i as f64 / fps).sin())
            .collect();
        for m in METHODS {
            let r = analyse(&rgb, fps, m, Some(&gt), HrEstimator::Peak).unwrap();
            let met = r.metrics.unwrap();
            assert!(met.hr_mae_bpm < 0.5, "{m:?}: {}", met.hr_mae_bpm);
            assert!(met.waveform_pearson_r.unwrap().abs() > 0.95, "{m:?}");
            assert!(met.snr_db_mean.unwrap() > 10.0, "{m:?}");
        }
    }

    #[test]
    fn the_signature_of_a_known_pulse_and_of_a_blue_that_moves_the_wrong_way() {
        let (fps, n) = (30.0, 1800);
        let gt: Vec<f64> = (0..n)
            .map(|i| (std::f64::consts::TAU * 75.0 / 60.0 * i as f64 / fps).sin())
            .collect();
        // More blood darkens: the frames move against the truth.
        let dark: Vec<f64> = gt.iter().map(|v| -v).collect();
        let s = signature(&sine_video(75.0, fps, n, 0.004), fps, &dark)
            .unwrap()
            .unwrap();
        assert!(s.angle_deg < 0.5, "{s:?}");
        assert!(
            s.per_gt_unit[1] < 0.0 && (s.per_gt_unit[1] + 0.77 * 0.004).abs() < 1e-4,
            "{s:?}"
        );
        let mut flipped = sine_video(75.0, fps, n, 0.004);
        for p in flipped.iter_mut() {
            p[2] = 0.6 - p[2];
        }
        let f = signature(&flipped, fps, &gt).unwrap().unwrap();
        assert!(f.unit[2] < 0.0 && f.angle_deg > 60.0, "{f:?}");
        assert!(
            signature(&[[0.0, 0.5, 0.5]; 300], fps, &gt[..300])
                .unwrap()
                .is_none()
        );
    }

    #[test]
    fn bandpass_keeps_the_band_and_removes_drift() {
        let fps = 30.0;
        let x: Vec<f64> = (0..900)
            .map(|i| {
                let t = i as f64 / fps;
                (std::f64::consts::TAU * 1.2 * t).sin()
                    + 5.0 * t
                    + 3.0 * (std::f64::consts::TAU * 6.0 * t).sin()
            })
            .collect();
        let y = bandpass(&x, fps).unwrap();
        let want: Vec<f64> = (0..900)
            .map(|i| (std::f64::consts::TAU * 1.2 * i as f64 / fps).sin())
            .collect();
        let err = y[150..750]
            .iter()
            .zip(&want[150..750])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(err < 0.05, "{err}");
        assert!(bandpass(&x[..10], fps).is_err());
        assert!(bandpass(&x, 4.0).is_err());
    }

    #[test]
    fn zero_crossing_and_constant_traces_stay_finite() {
        let fps = 30.0;
        let flat = vec![[0.0, 0.0, 0.0]; 900];
        for m in METHODS {
            let r = analyse(&flat, fps, m, None, HrEstimator::Harmonic).unwrap();
            assert!(r.clip_hr_bpm.is_none_or(|h| h.is_finite()));
        }
        let zc: Vec<[f64; 3]> = (0..900)
            .map(|i| {
                let s = (i as f64 * 0.3).sin();
                [s, -s, 0.5 * s]
            })
            .collect();
        for m in METHODS {
            let r = analyse(&zc, fps, m, None, HrEstimator::Harmonic).unwrap();
            assert!(r.clip_hr_bpm.is_none_or(|h| h.is_finite()));
        }
    }
}
