//! The spectral loss: what share of a predicted chunk's pulse power lies at the chunk's heart
//! rate, as −ln of that share. The negative Pearson loss asks for the label's waveform, and a
//! PPG whose 2nd harmonic outweighs its fundamental (a peaky pulse with a strong reflected wave)
//! teaches a network to put most of its power at twice the heart rate, which a periodogram then
//! reads as the HR. This term asks for the power at the HR itself, as PhysFormer's frequency
//! loss does (Yu et al. 2022: cross-entropy of the power spectrum against the HR), here as the
//! Gaussian-weighted share of the power rather than a softmax over bins.
//!
//! The prediction is a DiffNormalized signal, as the labels are, so the spectrum is taken of its
//! running sum (the toolbox's post-processing integrates it too), with its mean and linear
//! trend removed and a Hann window, on a fixed grid of frequencies in cycles per frame. All of
//! that is one linear map of the chunk, two [T, F] matrices (cosine and sine), so the loss is
//! two matrix products, a few element-wise operations and a ratio.
//!
//! Each chunk's HR comes from its own label: the same integrated, detrended, windowed
//! spectrum, read with the harmonic rule of `video::pulse` (the peak with the most power at
//! itself plus its 2nd harmonic, among those with at least 15 % of the top power), so a
//! harmonic-dominant PPG is read at its heart rate.

use burn::tensor::{Device, Tensor, TensorData};

/// The frequency grid, cycles per frame: 0.01–0.15 (18–270 BPM at 30 fps), 281 bins.
pub const GRID: (f64, f64, usize) = (0.01, 0.15, 281);
/// The band a chunk's HR is looked for in (rPPG-Toolbox's 0.6–3.3 Hz).
pub const HR_BAND_BPM: (f64, f64) = (36.0, 198.0);
/// The width of the weights about the HR, BPM (the toolbox's SNR counts ±6 BPM as the pulse).
pub const SIGMA_BPM: f64 = 6.0;
/// Peaks below this share of the top one are not candidates for the HR (`video::pulse`'s).
const HARMONIC_RATIO: f64 = crate::video::pulse::HARMONIC_RATIO;
/// A floor under the share and the total power: a flat prediction gives a finite loss.
const EPS: f64 = 1e-6;

/// The grid's frequencies, cycles per frame.
pub fn grid() -> Vec<f64> {
    let (lo, hi, n) = GRID;
    (0..n)
        .map(|k| lo + (hi - lo) * k as f64 / (n - 1) as f64)
        .collect()
}

/// Hann window of `t` samples (numpy's `hanning`).
fn hann(t: usize) -> Vec<f64> {
    (0..t)
        .map(|n| 0.5 - 0.5 * (std::f64::consts::TAU * n as f64 / (t - 1).max(1) as f64).cos())
        .collect()
}

/// The power of a DiffNormalized chunk at `freqs` (cycles per frame): its running sum, less
/// its line, Hann-windowed, then |DFT|² at each frequency. The f64 reference of [`Spectral`].
pub fn power_ref(x: &[f64], freqs: &[f64]) -> Vec<f64> {
    let y: Vec<f64> = crate::rppg::loss::integrated_ref(x)
        .iter()
        .zip(hann(x.len()))
        .map(|(a, b)| a * b)
        .collect();
    freqs
        .iter()
        .map(|f| {
            let (mut re, mut im) = (0.0, 0.0);
            for (n, v) in y.iter().enumerate() {
                let a = std::f64::consts::TAU * f * n as f64;
                re += v * a.cos();
                im += v * a.sin();
            }
            re * re + im * im
        })
        .collect()
}

/// The Gaussian weights about `hr_cpf` (cycles per frame, width `sigma_cpf`) on the grid.
pub fn weights_ref(hr_cpf: f64, sigma_cpf: f64) -> Vec<f64> {
    grid()
        .iter()
        .map(|f| (-0.5 * ((f - hr_cpf) / sigma_cpf).powi(2)).exp())
        .collect()
}

/// The loss of one chunk: −ln(Σ w·P / Σ P), the f64 reference.
pub fn loss_ref(x: &[f64], weights: &[f64]) -> f64 {
    let p = power_ref(x, &grid());
    let total: f64 = p.iter().sum();
    let at: f64 = p.iter().zip(weights).map(|(a, b)| a * b).sum();
    -(at / (total + EPS) + EPS).ln()
}

/// A chunk's target: its HR and the weights' width, in cycles per frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Target {
    pub hr_cpf: f64,
    pub sigma_cpf: f64,
}

impl Target {
    /// The target of a DiffNormalized label chunk at `fps`; None where the label has no pulse.
    pub fn of_label(label: &[f32], fps: f64) -> Option<Self> {
        let hr = label_hr_bpm(label, fps)?;
        Some(Self {
            hr_cpf: hr / 60.0 / fps,
            sigma_cpf: SIGMA_BPM / 60.0 / fps,
        })
    }
}

/// The HR (BPM) of a DiffNormalized label chunk: the integrated, detrended, windowed spectrum
/// on a 0.25-BPM grid over [`HR_BAND_BPM`], read with the harmonic rule. None for a flat label.
pub fn label_hr_bpm(label: &[f32], fps: f64) -> Option<f64> {
    let x: Vec<f64> = label.iter().map(|&v| v as f64).collect();
    if x.len() < 8 || !x.iter().all(|v| v.is_finite()) || !(fps.is_finite() && fps > 0.0) {
        return None;
    }
    let step = 0.25;
    let bpm: Vec<f64> = (0..)
        .map(|k| HR_BAND_BPM.0 + step * k as f64)
        .take_while(|b| *b <= HR_BAND_BPM.1)
        .collect();
    let freqs: Vec<f64> = bpm.iter().map(|b| b / 60.0 / fps).collect();
    let p = power_ref(&x, &freqs);
    let top = p.iter().cloned().fold(0.0, f64::max);
    if top.is_nan() || top <= 0.0 {
        return None;
    }
    // The 2nd harmonic's power where it is inside the band (within 3 %), else 0.
    let at_double = |k: usize| {
        let (lo, hi) = (2.0 * bpm[k] * 0.97, 2.0 * bpm[k] * 1.03);
        bpm.iter()
            .zip(&p)
            .filter(|(b, _)| **b >= lo && **b <= hi)
            .map(|(_, v)| *v)
            .fold(0.0, f64::max)
    };
    let mut best: Option<(usize, f64)> = None;
    for k in 1..p.len() - 1 {
        if p[k] >= p[k - 1] && p[k] >= p[k + 1] && p[k] >= HARMONIC_RATIO * top {
            let score = p[k] + at_double(k);
            if best.is_none_or(|(_, s)| score > s) {
                best = Some((k, score));
            }
        }
    }
    best.map(|(k, _)| bpm[k])
}

/// The loss's linear map for chunks of `t` frames, on a device.
pub struct Spectral {
    cos: Tensor<2>,
    sin: Tensor<2>,
    bins: usize,
}

impl Spectral {
    /// The [T, F] matrices M with (x·M)_k the windowed DFT at grid frequency k of x's running
    /// sum less its line: M = Lᵀ·P·H·C, L the running sum, P the projection off {1, n}, H the
    /// Hann window, C the cosines (and S the sines).
    pub fn new(t: usize, device: &Device) -> Self {
        let (f, w) = (grid(), hann(t));
        let lp = crate::rppg::loss::integrate_f64(t);
        // M[j, k] = Σ_s (Lᵀ·P)[j, s] · H[s] · trig(2π f_k s).
        let make = |trig: fn(f64) -> f64| -> Vec<f32> {
            let hc: Vec<f64> = (0..t)
                .flat_map(|s| {
                    let ws = w[s];
                    f.iter()
                        .map(move |fk| ws * trig(std::f64::consts::TAU * fk * s as f64))
                })
                .collect();
            let mut m = vec![0.0f32; t * f.len()];
            for j in 0..t {
                for k in 0..f.len() {
                    let v: f64 = (0..t).map(|s| lp[j * t + s] * hc[s * f.len() + k]).sum();
                    m[j * f.len() + k] = v as f32;
                }
            }
            m
        };
        let to = |v: Vec<f32>| Tensor::<2>::from_data(TensorData::new(v, [t, f.len()]), device);
        Self {
            cos: to(make(f64::cos)),
            sin: to(make(f64::sin)),
            bins: f.len(),
        }
    }

    /// The weights of a batch's targets [B, F] (a chunk without a target weighs nothing: its
    /// loss is a constant with no gradient).
    pub fn weights(&self, targets: &[Option<Target>], device: &Device) -> Tensor<2> {
        let mut w = Vec::with_capacity(targets.len() * self.bins);
        for t in targets {
            match t {
                Some(t) => w.extend(weights_ref(t.hr_cpf, t.sigma_cpf).iter().map(|&v| v as f32)),
                None => w.extend(std::iter::repeat_n(0.0f32, self.bins)),
            }
        }
        Tensor::<2>::from_data(TensorData::new(w, [targets.len(), self.bins]), device)
    }

    /// Mean over the batch of −ln(Σ w·P / Σ P) for predictions [B, T] and weights [B, F].
    pub fn loss(&self, pred: Tensor<2>, weights: Tensor<2>) -> Tensor<1> {
        // The power's scale is the prediction's, which the Pearson loss leaves free: divide by
        // the chunk's own mean square first so EPS means the same at every scale.
        let centred = pred.clone() - pred.clone().mean_dim(1);
        let scale = (centred.clone() * centred).mean_dim(1) + 1e-12;
        let x = pred / scale.sqrt();
        let re = x.clone().matmul(self.cos.clone());
        let im = x.matmul(self.sin.clone());
        let p = re.clone() * re + im.clone() * im;
        let total = p.clone().sum_dim(1);
        let at = (p * weights).sum_dim(1);
        let share = at / (total + EPS) + EPS;
        share.log().neg().mean()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn diff_label(ppg: &[f64]) -> Vec<f32> {
        crate::rppg::data::diff_normalize_label(ppg)
    }

    /// A pulse at `hr` BPM with a 2nd harmonic `h2` times the fundamental's amplitude.
    fn pulse(hr: f64, h2: f64, frames: usize, fps: f64) -> Vec<f64> {
        (0..=frames)
            .map(|n| {
                let ph = std::f64::consts::TAU * hr / 60.0 * n as f64 / fps;
                ph.sin() + h2 * (2.0 * ph + 0.7).sin()
            })
            .collect()
    }

    #[test]
    fn a_harmonic_dominant_label_is_read_at_its_heart_rate() {
        for (hr, h2) in [(48.9, 1.4), (61.0, 1.2), (75.0, 0.3), (146.7, 0.4)] {
            let label = diff_label(&pulse(hr, h2, 128, 30.0));
            let got = label_hr_bpm(&label[..128], 30.0).unwrap();
            assert!((got - hr).abs() < 3.0, "{hr} {h2}: {got}");
            // Where the harmonic outweighs the fundamental, the plain peak is the harmonic.
            let bpm: Vec<f64> = (144..=792).map(|k| k as f64 * 0.25).collect();
            let fr: Vec<f64> = bpm.iter().map(|b| b / 1800.0).collect();
            let label64: Vec<f64> = label[..128].iter().map(|&v| v as f64).collect();
            let p = power_ref(&label64, &fr);
            let k = (0..p.len()).max_by(|&a, &b| p[a].total_cmp(&p[b])).unwrap();
            if h2 > 1.0 {
                assert!((bpm[k] - 2.0 * hr).abs() < 4.0, "{hr}: peak {}", bpm[k]);
            }
        }
        assert_eq!(label_hr_bpm(&[0.0; 128], 30.0), None);
        assert_eq!(label_hr_bpm(&[f32::NAN; 128], 30.0), None);
    }

    #[test]
    fn the_loss_matches_its_reference_and_its_gradient_the_finite_differences() {
        let device = Device::flex().autodiff();
        let t = 128;
        let sp = Spectral::new(t, &device);
        let target = Target {
            hr_cpf: 72.0 / 60.0 / 30.0,
            sigma_cpf: SIGMA_BPM / 60.0 / 30.0,
        };
        let w = weights_ref(target.hr_cpf, target.sigma_cpf);
        let x: Vec<f64> = diff_label(&pulse(80.0, 0.5, t, 30.0))[..t]
            .iter()
            .enumerate()
            .map(|(n, &v)| v as f64 + 0.3 * (n as f64 * 0.9).sin())
            .collect();
        let px = Tensor::<2>::from_data(
            TensorData::new(x.iter().map(|&v| v as f32).collect::<Vec<_>>(), [1, t]),
            &device,
        )
        .require_grad();
        let loss = sp.loss(px.clone(), sp.weights(&[Some(target)], &device));
        let got = crate::decoder::to_vec(loss.clone())[0] as f64;
        // The reference on the same signal scaled to unit mean square about its mean.
        let m = x.iter().sum::<f64>() / t as f64;
        let rms = (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / t as f64).sqrt();
        let xs: Vec<f64> = x.iter().map(|v| v / rms).collect();
        let want = loss_ref(&xs, &w);
        assert!(
            (got - want).abs() < 1e-4 * want.abs().max(1.0),
            "{got} {want}"
        );
        let g = crate::decoder::to_vec(px.grad(&loss.backward()).unwrap());
        let f = |v: &[f64]| {
            let m = v.iter().sum::<f64>() / t as f64;
            let r = (v.iter().map(|a| (a - m).powi(2)).sum::<f64>() / t as f64).sqrt();
            loss_ref(&v.iter().map(|a| a / r).collect::<Vec<_>>(), &w)
        };
        let h = 1e-5;
        for i in [0, 31, 64, 127] {
            let (mut a, mut b) = (x.clone(), x.clone());
            a[i] += h;
            b[i] -= h;
            let fd = (f(&a) - f(&b)) / (2.0 * h);
            let scale = g.iter().map(|v| v.abs()).fold(0.0f32, f32::max) as f64;
            assert!(
                (fd - g[i] as f64).abs() < 1e-3 * scale,
                "{i}: {fd} {}",
                g[i]
            );
        }
    }

    #[test]
    fn power_at_the_heart_rate_costs_less_than_at_its_harmonic_and_hard_cases_stay_finite() {
        let device = Device::flex().autodiff();
        let t = 128;
        let sp = Spectral::new(t, &device);
        let target = Target {
            hr_cpf: 50.0 / 60.0 / 30.0,
            sigma_cpf: SIGMA_BPM / 60.0 / 30.0,
        };
        let as_tensor = |v: Vec<f32>| Tensor::<2>::from_data(TensorData::new(v, [1, t]), &device);
        let w = || sp.weights(&[Some(target)], &device);
        let at_hr = diff_label(&pulse(50.0, 0.0, t, 30.0))[..t].to_vec();
        let at_double = diff_label(&pulse(100.0, 0.0, t, 30.0))[..t].to_vec();
        let l_hr = crate::decoder::to_vec(sp.loss(as_tensor(at_hr), w()))[0];
        let l_double = crate::decoder::to_vec(sp.loss(as_tensor(at_double), w()))[0];
        assert!(l_hr < 1.5 && l_double > 4.0, "{l_hr} {l_double}");
        // Flat, huge and tiny predictions, and a chunk without a target: finite values and
        // gradients; no target means no gradient.
        for (v, tg) in [
            (vec![0.0f32; t], Some(target)),
            (vec![3.0e4f32; t], Some(target)),
            ((0..t).map(|n| 1e-30 * n as f32).collect(), Some(target)),
            (
                (0..t).map(|n| 1e6 * (n as f32 * 0.4).sin()).collect(),
                Some(target),
            ),
            ((0..t).map(|n| (n as f32 * 0.4).sin()).collect(), None),
        ] {
            let x = as_tensor(v).require_grad();
            let l = sp.loss(x.clone(), sp.weights(&[tg], &device));
            let lv = crate::decoder::to_vec(l.clone())[0];
            let g = crate::decoder::to_vec(x.grad(&l.backward()).unwrap());
            assert!(
                lv.is_finite() && g.iter().all(|a| a.is_finite()),
                "{lv} {g:?}"
            );
            if tg.is_none() {
                assert!(g.iter().all(|a| *a == 0.0), "{g:?}");
            }
        }
    }
}
