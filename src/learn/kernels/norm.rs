//! Training-mode BatchNorm followed by ReLU, fused, on plain `f32` slices in NCHW: one pass for
//! the batch statistics (f64 sums) and one for the output; the backward is two passes too.
//! burn's generic `batch_norm_train` and its backward are built from a dozen tensor operations
//! (swaps, reshapes, means, broadcasts), each a pass over the activation. Channels are summed on
//! rayon one channel per task, images written one image per task, so results do not depend on
//! the thread count.

use rayon::prelude::*;

/// `[batch, channels, hw]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shape {
    pub batch: usize,
    pub channels: usize,
    pub hw: usize,
}

impl Shape {
    pub fn len(&self) -> usize {
        self.batch * self.channels * self.hw
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    fn count(&self) -> f64 {
        (self.batch * self.hw).max(1) as f64
    }
}

/// Per channel, the sum over every image of `plane(channel, offset of that image's plane)`.
fn per_channel(s: &Shape, plane: impl Fn(usize, usize) -> [f64; 2] + Sync) -> Vec<[f64; 2]> {
    (0..s.channels)
        .into_par_iter()
        .map(|c| {
            let mut acc = [0.0f64; 2];
            for b in 0..s.batch {
                let v = plane(c, (b * s.channels + c) * s.hw);
                acc[0] += v[0];
                acc[1] += v[1];
            }
            acc
        })
        .collect()
}

/// `Σ f(a_i, b_i, c_i)` over three equal slices, each of the two sums in eight f32 lanes
/// (one plane's worth: exact enough, and vectorised), then in f64.
fn lane_sums(a: &[f32], b: &[f32], c: &[f32], f: impl Fn(f32, f32, f32) -> [f32; 2]) -> [f64; 2] {
    let (mut s0, mut s1) = ([0.0f32; 8], [0.0f32; 8]);
    let (ca, cb, cc) = (a.chunks_exact(8), b.chunks_exact(8), c.chunks_exact(8));
    let (ra, rb, rc) = (ca.remainder(), cb.remainder(), cc.remainder());
    for ((xa, xb), xc) in ca.zip(cb).zip(cc) {
        for l in 0..8 {
            let [u, v] = f(xa[l], xb[l], xc[l]);
            s0[l] += u;
            s1[l] += v;
        }
    }
    let mut out = [
        s0.iter().map(|v| *v as f64).sum::<f64>(),
        s1.iter().map(|v| *v as f64).sum::<f64>(),
    ];
    for ((xa, xb), xc) in ra.iter().zip(rb).zip(rc) {
        let [u, v] = f(*xa, *xb, *xc);
        out[0] += u as f64;
        out[1] += v as f64;
    }
    out
}

/// `y = relu(γ·(x - mean)/√(var + ε) + β)`, with the batch mean and biased variance per channel.
pub fn forward(
    s: &Shape,
    x: &[f32],
    gamma: &[f32],
    beta: &[f32],
    eps: f64,
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    assert_eq!(x.len(), s.len(), "batch_norm: input length");
    assert!(
        gamma.len() == s.channels && beta.len() == s.channels,
        "batch_norm: parameters"
    );
    let n = s.count();
    // Shifted by each channel's first value: the variance stays exact when |mean| ≫ std.
    let shift: Vec<f32> = (0..s.channels)
        .map(|c| if s.is_empty() { 0.0 } else { x[c * s.hw] })
        .collect();
    let sums = per_channel(s, |c, at| {
        let p = &x[at..at + s.hw];
        let sh = shift[c];
        lane_sums(p, p, p, |v, _, _| {
            let d = v - sh;
            [d, d * d]
        })
    });
    let mean: Vec<f64> = sums
        .iter()
        .zip(&shift)
        .map(|(m, sh)| m[0] / n + *sh as f64)
        .collect();
    let var: Vec<f64> = sums
        .iter()
        .zip(&shift)
        .zip(&mean)
        .map(|((m, sh), mu)| (m[1] / n - (mu - *sh as f64).powi(2)).max(0.0))
        .collect();
    let scale: Vec<f32> = var
        .iter()
        .zip(gamma)
        .map(|(v, g)| (*g as f64 / (v + eps).sqrt()) as f32)
        .collect();
    let offset: Vec<f32> = mean
        .iter()
        .zip(&scale)
        .zip(beta)
        .map(|((m, sc), b)| (*b as f64 - m * *sc as f64) as f32)
        .collect();
    let mut y = vec![0.0f32; s.len()];
    if s.hw > 0 && s.channels > 0 {
        y.par_chunks_mut(s.channels * s.hw)
            .zip(x.par_chunks(s.channels * s.hw))
            .for_each(|(yb, xb)| {
                for (c, (yp, xp)) in yb.chunks_mut(s.hw).zip(xb.chunks(s.hw)).enumerate() {
                    let (a, b) = (scale[c], offset[c]);
                    for (o, v) in yp.iter_mut().zip(xp) {
                        *o = (a * v + b).max(0.0);
                    }
                }
            });
    }
    let to32 = |v: Vec<f64>| v.into_iter().map(|x| x as f32).collect();
    (y, to32(mean), to32(var))
}

/// The gradients of `sum(dy · forward(x))` to x, γ and β, given the forward's output `y` and
/// statistics.
#[allow(clippy::too_many_arguments)]
pub fn backward(
    s: &Shape,
    x: &[f32],
    y: &[f32],
    gamma: &[f32],
    mean: &[f32],
    var: &[f32],
    eps: f64,
    dy: &[f32],
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    assert!(
        x.len() == s.len() && y.len() == s.len() && dy.len() == s.len(),
        "batch_norm: grads"
    );
    let n = s.count();
    let inv: Vec<f32> = var
        .iter()
        .map(|v| (1.0 / (*v as f64 + eps).sqrt()) as f32)
        .collect();
    // ReLU's gate, then BatchNorm's: Σ dz and Σ dz·x̂ per channel.
    let sums = per_channel(s, |c, at| {
        let r = at..at + s.hw;
        let mu = mean[c];
        let [dz, dzx] = lane_sums(&x[r.clone()], &y[r.clone()], &dy[r], |xv, yv, g| {
            let dz = if yv > 0.0 { g } else { 0.0 };
            [dz, dz * (xv - mu)]
        });
        [dz, dzx * inv[c] as f64]
    });
    let dbeta: Vec<f32> = sums.iter().map(|v| v[0] as f32).collect();
    let dgamma: Vec<f32> = sums.iter().map(|v| v[1] as f32).collect();
    let mut dx = vec![0.0f32; s.len()];
    if s.hw > 0 && s.channels > 0 {
        dx.par_chunks_mut(s.channels * s.hw)
            .zip(x.par_chunks(s.channels * s.hw))
            .zip(
                y.par_chunks(s.channels * s.hw)
                    .zip(dy.par_chunks(s.channels * s.hw)),
            )
            .for_each(|((dxb, xb), (yb, dyb))| {
                for c in 0..s.channels {
                    let r = c * s.hw..(c + 1) * s.hw;
                    let k = gamma[c] * inv[c];
                    let (m_dz, m_dzx) = ((sums[c][0] / n) as f32, (sums[c][1] / n) as f32);
                    let (mu, iv) = (mean[c], inv[c]);
                    let it = dxb[r.clone()].iter_mut().zip(&xb[r.clone()]);
                    for ((o, xv), (yv, g)) in it.zip(yb[r.clone()].iter().zip(&dyb[r])) {
                        let dz = if *yv > 0.0 { *g } else { 0.0 };
                        *o = k * (dz - m_dz - (xv - mu) * iv * m_dzx);
                    }
                }
            });
    }
    (dx, dgamma, dbeta)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn values(n: usize, seed: u32, offset: f32) -> Vec<f32> {
        (0..n)
            .map(|i| ((i as u32).wrapping_mul(2654435761).wrapping_add(seed) >> 8) as f32)
            .map(|v| v / (1u32 << 24) as f32 - 0.5 + offset)
            .collect()
    }

    /// The loss `sum(w · forward(x))` for a fixed weight `w`.
    fn loss(s: &Shape, x: &[f32], g: &[f32], b: &[f32], w: &[f32]) -> f64 {
        let (y, _, _) = forward(s, x, g, b, 1e-5);
        y.iter().zip(w).map(|(a, b)| *a as f64 * *b as f64).sum()
    }

    #[test]
    fn statistics_hold_far_from_zero_and_gradients_match_finite_differences() {
        let s = Shape {
            batch: 3,
            channels: 2,
            hw: 13,
        };
        let x = values(s.len(), 1, 1000.0);
        let (g, b) = (vec![1.5, 0.7], vec![0.1, -0.2]);
        let (_, mean, var) = forward(&s, &x, &g, &b, 1e-5);
        for c in 0..2 {
            let vals: Vec<f64> = (0..3)
                .flat_map(|bi| {
                    x[(bi * 2 + c) * 13..(bi * 2 + c + 1) * 13]
                        .iter()
                        .map(|v| *v as f64)
                })
                .collect();
            let mu = vals.iter().sum::<f64>() / 39.0;
            let v = vals.iter().map(|x| (x - mu).powi(2)).sum::<f64>() / 39.0;
            assert!(
                (mean[c] as f64 - mu).abs() < 1e-3
                    && (var[c] as f64 - v).abs() < 1e-4 * v.max(1e-3)
            );
        }
        let x = values(s.len(), 7, 0.0);
        let w = values(s.len(), 9, 0.0);
        let (y, mean, var) = forward(&s, &x, &g, &b, 1e-5);
        let (dx, dg, db) = backward(&s, &x, &y, &g, &mean, &var, 1e-5, &w);
        let h = 1e-3f32;
        for i in [0, 5, 17, 38, 77] {
            let (mut xp, mut xm) = (x.clone(), x.clone());
            xp[i] += h;
            xm[i] -= h;
            let fd = (loss(&s, &xp, &g, &b, &w) - loss(&s, &xm, &g, &b, &w)) / (2.0 * h as f64);
            assert!(
                (fd - dx[i] as f64).abs() < 2e-3,
                "dx[{i}]: {} vs {fd}",
                dx[i]
            );
        }
        for c in 0..2 {
            let (mut gp, mut gm) = (g.clone(), g.clone());
            gp[c] += h;
            gm[c] -= h;
            let fd = (loss(&s, &x, &gp, &b, &w) - loss(&s, &x, &gm, &b, &w)) / (2.0 * h as f64);
            assert!((fd - dg[c] as f64).abs() < 2e-3, "dgamma[{c}]");
            let (mut bp, mut bm) = (b.clone(), b.clone());
            bp[c] += h;
            bm[c] -= h;
            let fd = (loss(&s, &x, &g, &bp, &w) - loss(&s, &x, &g, &bm, &w)) / (2.0 * h as f64);
            assert!((fd - db[c] as f64).abs() < 2e-3, "dbeta[{c}]");
        }
    }
}
