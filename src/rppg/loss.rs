//! The negative Pearson loss (Wang et al. 2022, eq. 9; Yu et al. 2019): 1 − r between each
//! predicted signal and its label over the clip's frames, averaged over the batch. Scale and
//! offset free, as an rPPG signal's are.

use burn::tensor::{Device, Tensor, TensorData};

/// A small floor under the variances' product: a constant prediction gives r = 0, not NaN.
const EPS: f64 = 1e-12;

/// mean over the batch of 1 − r(pred_b, label_b), [B, T] each.
pub fn neg_pearson(pred: Tensor<2>, label: Tensor<2>) -> Tensor<1> {
    let pc = pred.clone() - pred.mean_dim(1);
    let lc = label.clone() - label.mean_dim(1);
    let cov = (pc.clone() * lc.clone()).sum_dim(1);
    let var = (pc.clone() * pc).sum_dim(1) * (lc.clone() * lc).sum_dim(1);
    let r = cov / (var + EPS).sqrt();
    (r.neg() + 1.0).mean()
}

/// The running sum less its line, as a [T, T] matrix M (x·M for rows x): the domain the
/// toolbox's post-processing reads a DiffNormalized prediction in (it integrates it, then
/// detrends). 1 − r there weighs a prediction's error as the HR read will: noise at low
/// frequencies, which the running sum amplifies by 1/f², costs what it will cost there.
pub fn integrate_matrix(t: usize, device: &Device) -> Tensor<2> {
    let m: Vec<f32> = integrate_f64(t).iter().map(|&v| v as f32).collect();
    Tensor::<2>::from_data(TensorData::new(m, [t, t]), device)
}

/// [`integrate_matrix`] in f64, row-major [T, T].
pub fn integrate_f64(t: usize) -> Vec<f64> {
    let tm = (t as f64 - 1.0) / 2.0;
    let norm = (0..t)
        .map(|n| (n as f64 - tm).powi(2))
        .sum::<f64>()
        .sqrt()
        .max(1e-12);
    let q2: Vec<f64> = (0..t).map(|n| (n as f64 - tm) / norm).collect();
    // y = P·L·x, L the running sum (L[s, j] = 1 for j ≤ s), P = I − q1q1ᵀ − q2q2ᵀ; rows:
    // M = Lᵀ·P, M[j, s] = Σ_{r ≥ j} P[r, s].
    let p = |r: usize, c: usize| (r == c) as u8 as f64 - 1.0 / t as f64 - q2[r] * q2[c];
    let mut m = vec![0.0f64; t * t];
    for c in 0..t {
        let mut acc = 0.0;
        for j in (0..t).rev() {
            acc += p(j, c);
            m[j * t + c] = acc;
        }
    }
    m
}

/// A DiffNormalized signal's running sum less its least-squares line (the f64 reference of
/// [`integrate_matrix`]).
pub fn integrated_ref(x: &[f64]) -> Vec<f64> {
    let mut s = 0.0;
    let sums: Vec<f64> = x
        .iter()
        .map(|v| {
            s += v;
            s
        })
        .collect();
    detrend_linear(&sums)
}

/// `x` less its least-squares line.
fn detrend_linear(x: &[f64]) -> Vec<f64> {
    let n = x.len() as f64;
    let tm = (n - 1.0) / 2.0;
    let xm = x.iter().sum::<f64>() / n;
    let (mut stx, mut stt) = (0.0, 0.0);
    for (i, v) in x.iter().enumerate() {
        let d = i as f64 - tm;
        stx += d * (v - xm);
        stt += d * d;
    }
    let slope = if stt > 0.0 { stx / stt } else { 0.0 };
    x.iter()
        .enumerate()
        .map(|(i, v)| v - xm - slope * (i as f64 - tm))
        .collect()
}

/// 1 − r between the running sums (less their lines) of predictions and labels [B, T].
pub fn neg_pearson_integrated(pred: Tensor<2>, label: Tensor<2>, m: &Tensor<2>) -> Tensor<1> {
    neg_pearson(pred.matmul(m.clone()), label.matmul(m.clone()))
}

/// The f64 reference: 1 − r of two signals.
pub fn neg_pearson_ref(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in x.iter().zip(y) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx) * (a - mx);
        syy += (b - my) * (b - my);
    }
    1.0 - sxy / (sxx * syy + EPS).sqrt()
}

/// The closed-form gradient of 1 − r with respect to x:
/// −∂r/∂x_i = −[(y_i − ȳ)/√(Sxx·Syy) − r (x_i − x̄)/Sxx].
pub fn neg_pearson_grad_ref(x: &[f64], y: &[f64]) -> Vec<f64> {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let sxx: f64 = x.iter().map(|a| (a - mx) * (a - mx)).sum();
    let syy: f64 = y.iter().map(|b| (b - my) * (b - my)).sum();
    let r = 1.0 - neg_pearson_ref(x, y);
    x.iter()
        .zip(y)
        .map(|(a, b)| -((b - my) / (sxx * syy).sqrt() - r * (a - mx) / sxx))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_integrated_loss_is_the_pearson_loss_of_the_detrended_running_sums() {
        let device = Device::flex();
        let (x, y) = signals();
        let line_less = integrated_ref;
        let want = neg_pearson_ref(&line_less(&x), &line_less(&y));
        let t = |v: &[f64]| row(v, &device);
        let m = integrate_matrix(x.len(), &device);
        let got = crate::decoder::to_vec(neg_pearson_integrated(t(&x), t(&y), &m))[0] as f64;
        assert!((got - want).abs() < 1e-4, "{got} {want}");
        // A constant added to the prediction (a ramp once summed) changes nothing.
        let shifted: Vec<f64> = x.iter().map(|a| a + 0.7).collect();
        let got2 = crate::decoder::to_vec(neg_pearson_integrated(t(&shifted), t(&y), &m))[0] as f64;
        assert!((got2 - want).abs() < 1e-4, "{got2} {want}");
        // And it differs from the loss on the signals themselves.
        assert!((want - neg_pearson_ref(&x, &y)).abs() > 1e-3);
    }

    /// A [1, T] tensor of `v`.
    fn row(v: &[f64], device: &Device) -> Tensor<2> {
        let data: Vec<f32> = v.iter().map(|&a| a as f32).collect();
        Tensor::<2>::from_data(TensorData::new(data, [1, v.len()]), device)
    }

    fn signals() -> (Vec<f64>, Vec<f64>) {
        let x: Vec<f64> = (0..64)
            .map(|i| (i as f64 * 0.3).sin() + 0.1 * (i as f64 * 1.7).cos())
            .collect();
        let y: Vec<f64> = (0..64)
            .map(|i| 3.0 * (i as f64 * 0.3 + 0.4).sin() + 5.0)
            .collect();
        (x, y)
    }

    #[test]
    fn the_loss_and_its_gradient_match_the_closed_form() {
        let device = Device::flex().autodiff();
        let (x, y) = signals();
        let t = |v: &[f64]| row(v, &device);
        let px = t(&x).require_grad();
        let loss = neg_pearson(px.clone(), t(&y));
        let got = crate::decoder::to_vec(loss.clone())[0];
        let want = neg_pearson_ref(&x, &y);
        assert!((got as f64 - want).abs() < 1e-5, "{got} {want}");
        let grads = loss.backward();
        let g = crate::decoder::to_vec(px.grad(&grads).unwrap());
        let gr = neg_pearson_grad_ref(&x, &y);
        for (a, b) in g.iter().zip(&gr) {
            assert!((*a as f64 - b).abs() < 1e-5, "{a} {b}");
        }
        // Finite differences agree with the closed form.
        let h = 1e-6;
        for i in [0, 17, 63] {
            let mut xp = x.clone();
            xp[i] += h;
            let fd = (neg_pearson_ref(&xp, &y) - neg_pearson_ref(&x, &y)) / h;
            assert!((fd - gr[i]).abs() < 1e-5, "{i}: {fd} {}", gr[i]);
        }
        // Identical signals: 0; opposite: 2; a constant prediction: 1 and finite.
        assert!(neg_pearson_ref(&y, &y).abs() < 1e-12);
        assert!(
            (neg_pearson_ref(&y.iter().map(|v| -v).collect::<Vec<_>>(), &y) - 2.0).abs() < 1e-12
        );
        let flat = neg_pearson(t(&[1.0; 64]), t(&y));
        let v = crate::decoder::to_vec(flat)[0];
        assert!((v - 1.0).abs() < 1e-6);
    }
}
