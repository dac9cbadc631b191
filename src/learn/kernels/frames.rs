//! A 1×k×k 3D convolution (k odd, stride 1, zero padding (0, k/2, k/2), one group) of
//! `[B, C, T, H, W]` clips, forward and both gradients: every frame convolved on its own, as
//! PhysNet's first layer (1×5×5 over the RGB frames) is. Per block of `FRAMES` frames an im2col
//! matrix `[C·k², frames·H·W]` and one GEMM (`gemm` crate, through `conv::matmul`). Clips of the
//! batch run on rayon, one task each, and the weight gradient is summed over them in batch
//! order, so the result does not depend on the thread count or scheduling.

use rayon::prelude::*;

use super::conv::{View, add_bias_grad, matmul, span};

/// Frames per im2col block: 4 frames of 72² with 3 channels and 25 taps are a 6 MB matrix.
const FRAMES: usize = 4;

/// The shapes: `x` `[batch, c_in, t, h, w]`, weight `[c_out, c_in, 1, k, k]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Dims1 {
    pub batch: usize,
    pub c_in: usize,
    pub c_out: usize,
    pub t: usize,
    pub h: usize,
    pub w: usize,
    pub k: usize,
}

impl Dims1 {
    fn hw(&self) -> usize {
        self.h * self.w
    }
    /// Rows of the im2col matrix: one per (input channel, tap).
    fn rows(&self) -> usize {
        self.c_in * self.k * self.k
    }
    /// One clip's input, `[c_in][t][h·w]`.
    fn clip_in(&self) -> usize {
        self.c_in * self.t * self.hw()
    }
    /// One clip's output, `[c_out][t][h·w]`.
    fn clip_out(&self) -> usize {
        self.c_out * self.t * self.hw()
    }
    /// The tap's shift `(dy, dx)`: taps row by row, centred.
    fn shift(&self, tap: usize) -> (isize, isize) {
        let r = (self.k / 2) as isize;
        ((tap / self.k) as isize - r, (tap % self.k) as isize - r)
    }
}

/// `col[(c·k² + tap)·n + f·hw + p]` = frame `t0 + f` of channel c at pixel p shifted by the tap,
/// zero outside the frame; `n = nt·hw`.
fn im2col(x: &[f32], d: &Dims1, t0: usize, nt: usize, col: &mut [f32]) {
    let (h, w, hw, kk) = (d.h, d.w, d.hw(), d.k * d.k);
    let n = nt * hw;
    for c in 0..d.c_in {
        for tap in 0..kk {
            let (dy, dx) = d.shift(tap);
            let (lo, hi) = span(w, dx);
            for f in 0..nt {
                let plane = &x[(c * d.t + t0 + f) * hw..][..hw];
                let row = &mut col[(c * kk + tap) * n + f * hw..][..hw];
                for oy in 0..h {
                    let out = &mut row[oy * w..(oy + 1) * w];
                    let iy = oy as isize + dy;
                    if iy < 0 || iy >= h as isize || lo >= hi {
                        out.fill(0.0);
                        continue;
                    }
                    let s = (lo as isize + dx) as usize;
                    let src = &plane[iy as usize * w + s..][..hi - lo];
                    out[..lo].fill(0.0);
                    out[hi..].fill(0.0);
                    out[lo..hi].copy_from_slice(src);
                }
            }
        }
    }
}

/// The adjoint of `im2col`: adds every tap's row, shifted back, into frames `t0..t0 + nt`.
fn col2im(col: &[f32], d: &Dims1, t0: usize, nt: usize, dx_clip: &mut [f32]) {
    let (h, w, hw, kk) = (d.h, d.w, d.hw(), d.k * d.k);
    let n = nt * hw;
    for c in 0..d.c_in {
        for tap in 0..kk {
            let (dy, dxs) = d.shift(tap);
            let (lo, hi) = span(w, dxs);
            if lo >= hi {
                continue;
            }
            for f in 0..nt {
                let plane = &mut dx_clip[(c * d.t + t0 + f) * hw..][..hw];
                let row = &col[(c * kk + tap) * n + f * hw..][..hw];
                for oy in 0..h {
                    let iy = oy as isize + dy;
                    if iy < 0 || iy >= h as isize {
                        continue;
                    }
                    let s = (lo as isize + dxs) as usize;
                    let dst = &mut plane[iy as usize * w + s..][..hi - lo];
                    for (o, v) in dst.iter_mut().zip(&row[oy * w + lo..oy * w + hi]) {
                        *o += v;
                    }
                }
            }
        }
    }
}

fn check(d: &Dims1, x: &[f32], weight: &[f32]) {
    assert!(d.k % 2 == 1, "conv 1×k×k: k must be odd, got {}", d.k);
    assert_eq!(x.len(), d.batch * d.clip_in(), "conv 1×k×k: input length");
    assert_eq!(
        weight.len(),
        d.c_out * d.rows(),
        "conv 1×k×k: weight length"
    );
}

/// Frame blocks of a clip: `(t0, nt)`.
fn blocks(t: usize) -> impl Iterator<Item = (usize, usize)> {
    (0..t)
        .step_by(FRAMES)
        .map(move |t0| (t0, FRAMES.min(t - t0)))
}

/// `y = conv(x, weight) + bias` into `[batch, c_out, t, h, w]`.
pub fn forward(d: &Dims1, x: &[f32], weight: &[f32], bias: Option<&[f32]>) -> Vec<f32> {
    check(d, x, weight);
    let (hw, rows, co) = (d.hw(), d.rows(), d.c_out);
    let mut y = vec![0.0f32; d.batch * d.clip_out()];
    if y.is_empty() {
        return y;
    }
    let wv = View {
        data: weight,
        rs: rows,
        cs: 1,
    };
    y.par_chunks_mut(d.clip_out())
        .zip(x.par_chunks(d.clip_in()))
        .for_each(|(yb, xb)| {
            let mut col = vec![0.0f32; rows * FRAMES * hw];
            let mut out = vec![0.0f32; co * FRAMES * hw];
            for (t0, nt) in blocks(d.t) {
                let n = nt * hw;
                im2col(xb, d, t0, nt, &mut col);
                let cv = View {
                    data: &col,
                    rs: n,
                    cs: 1,
                };
                matmul(&mut out, false, wv, cv, co, n, rows);
                for o in 0..co {
                    let b = bias.map_or(0.0, |b| b[o]);
                    let dst = &mut yb[(o * d.t + t0) * hw..][..n];
                    for (v, s) in dst.iter_mut().zip(&out[o * n..(o + 1) * n]) {
                        *v = s + b;
                    }
                }
            }
        });
    y
}

/// The gradients of `Σ dy · conv(x, weight)`: (input, or empty unless `want_dx`; weight; bias).
pub fn backward(
    d: &Dims1,
    x: &[f32],
    weight: &[f32],
    dy: &[f32],
    want_dx: bool,
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    check(d, x, weight);
    assert_eq!(
        dy.len(),
        d.batch * d.clip_out(),
        "conv 1×k×k: gradient length"
    );
    let (hw, rows, co, tt) = (d.hw(), d.rows(), d.c_out, d.t);
    let mut dx = vec![0.0f32; if want_dx { x.len() } else { 0 }];
    let mut dx_chunks: Vec<Option<&mut [f32]>> = if want_dx {
        dx.chunks_mut(d.clip_in().max(1)).map(Some).collect()
    } else {
        (0..d.batch).map(|_| None).collect()
    };
    let per_clip: Vec<(Vec<f32>, Vec<f32>)> = dx_chunks
        .par_iter_mut()
        .zip(x.par_chunks(d.clip_in().max(1)))
        .zip(dy.par_chunks(d.clip_out().max(1)))
        .map(|((dxb, xb), dyb)| {
            let mut dw = vec![0.0f32; co * rows];
            let mut col = vec![0.0f32; rows * FRAMES * hw];
            for (i, (t0, nt)) in blocks(tt).enumerate() {
                let n = nt * hw;
                // This block of frames of every output channel: row o at dyb[(o·t + t0)·hw..].
                let dyv = View {
                    data: &dyb[t0 * hw..],
                    rs: tt * hw,
                    cs: 1,
                };
                im2col(xb, d, t0, nt, &mut col);
                let colt = View {
                    data: &col,
                    rs: 1,
                    cs: n,
                };
                matmul(&mut dw, i > 0, dyv, colt, co, rows, n);
                if let Some(dxb) = dxb.as_deref_mut() {
                    let wt = View {
                        data: weight,
                        rs: 1,
                        cs: rows,
                    };
                    matmul(&mut col, false, wt, dyv, rows, n, co);
                    col2im(&col, d, t0, nt, dxb);
                }
            }
            let mut db = vec![0.0f32; co];
            add_bias_grad(&mut db, dyb, tt * hw);
            (dw, db)
        })
        .collect();
    let mut dw = vec![0.0f32; co * rows];
    let mut db = vec![0.0f32; co];
    for (w, b) in &per_clip {
        dw.iter_mut().zip(w).for_each(|(a, v)| *a += v);
        db.iter_mut().zip(b).for_each(|(a, v)| *a += v);
    }
    drop(dx_chunks);
    (dx, dw, db)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(d: &Dims1, x: &[f32], w: &[f32], b: &[f32]) -> Vec<f32> {
        let (hw, r) = (d.hw(), (d.k / 2) as isize);
        let mut y = vec![0.0f32; d.batch * d.clip_out()];
        for n in 0..d.batch {
            for o in 0..d.c_out {
                for t in 0..d.t {
                    for py in 0..d.h as isize {
                        for px in 0..d.w as isize {
                            let mut s = b[o];
                            for c in 0..d.c_in {
                                for ky in 0..d.k as isize {
                                    for kx in 0..d.k as isize {
                                        let (iy, ix) = (py + ky - r, px + kx - r);
                                        if iy < 0
                                            || ix < 0
                                            || iy >= d.h as isize
                                            || ix >= d.w as isize
                                        {
                                            continue;
                                        }
                                        let xi = ((n * d.c_in + c) * d.t + t) * hw
                                            + (iy as usize) * d.w
                                            + ix as usize;
                                        let wi = (o * d.c_in + c) * d.k * d.k
                                            + (ky as usize) * d.k
                                            + kx as usize;
                                        s += x[xi] * w[wi];
                                    }
                                }
                            }
                            y[((n * d.c_out + o) * d.t + t) * hw
                                + py as usize * d.w
                                + px as usize] = s;
                        }
                    }
                }
            }
        }
        y
    }

    use crate::learn::kernels::test_values::{dot, values};

    #[test]
    fn forward_matches_the_definition_and_backward_is_its_adjoint() {
        // 7 frames: one full block of FRAMES and a short one; frames narrower than the kernel.
        for d in [
            Dims1 {
                batch: 2,
                c_in: 3,
                c_out: 5,
                t: 7,
                h: 6,
                w: 9,
                k: 5,
            },
            Dims1 {
                batch: 1,
                c_in: 2,
                c_out: 3,
                t: 2,
                h: 3,
                w: 2,
                k: 5,
            },
            Dims1 {
                batch: 3,
                c_in: 1,
                c_out: 2,
                t: 5,
                h: 4,
                w: 4,
                k: 3,
            },
        ] {
            let x = values(d.batch * d.clip_in(), 1);
            let w = values(d.c_out * d.rows(), 2);
            let b = values(d.c_out, 3);
            let y = forward(&d, &x, &w, Some(&b));
            let want = naive(&d, &x, &w, &b);
            let err = y
                .iter()
                .zip(&want)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f32::max);
            assert!(err < 1e-4, "{d:?}: forward off by {err}");
            // <dy, conv(x)> is linear in x, w and b: each gradient is its adjoint.
            let dy = values(y.len(), 4);
            let (dx, dw, db) = backward(&d, &x, &w, &dy, true);
            let zero = vec![0.0f32; d.c_out];
            let (v, u) = (values(x.len(), 5), values(w.len(), 6));
            let rel = |a: f64, b: f64| (a - b).abs() / b.abs().max(1.0);
            let along_v = dot(&dy, &forward(&d, &v, &w, Some(&zero)));
            assert!(rel(dot(&dx, &v), along_v) < 1e-4, "{d:?}: input gradient");
            let along_u = dot(&dy, &forward(&d, &x, &u, Some(&zero)));
            assert!(rel(dot(&dw, &u), along_u) < 1e-4, "{d:?}: weight gradient");
            let lin = dot(&dy, &forward(&d, &x, &w, Some(&zero)));
            assert!(
                rel(dot(&db, &b), dot(&dy, &y) - lin) < 1e-4,
                "{d:?}: bias gradient"
            );
            let (none, dw2, _) = backward(&d, &x, &w, &dy, false);
            assert!(
                none.is_empty() && dw2 == dw,
                "{d:?}: the weight gradient alone"
            );
        }
    }
}
