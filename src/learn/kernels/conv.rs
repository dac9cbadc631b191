//! The 3×3 convolution (stride 1, zero padding 1, no groups) on plain `f32` slices in NCHW,
//! forward and both gradients: the direct kernels (`direct`, AVX-512 or AVX2 + FMA) where the
//! CPU has them, else per image an im2col matrix `[C_in·9, H·W]` and one GEMM (`gemm` crate). Images run on
//! rayon in fixed chunks, and the weight gradient is summed chunk by chunk in a fixed order, so
//! the result does not depend on the thread count or scheduling.

use rayon::prelude::*;

/// The shapes of one convolution: `x` `[batch, c_in, h, w]`, weight `[c_out, c_in, 3, 3]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Dims {
    pub batch: usize,
    pub c_in: usize,
    pub c_out: usize,
    pub h: usize,
    pub w: usize,
}

impl Dims {
    fn hw(&self) -> usize {
        self.h * self.w
    }
    /// Rows of the im2col matrix: one per (input channel, kernel tap).
    fn k(&self) -> usize {
        self.c_in * 9
    }
    pub fn x_len(&self) -> usize {
        self.batch * self.c_in * self.hw()
    }
    pub fn y_len(&self) -> usize {
        self.batch * self.c_out * self.hw()
    }
    pub fn w_len(&self) -> usize {
        self.c_out * self.k()
    }
}

/// Images of at most this many pixels take the weight gradient as one GEMM over the batch
/// (`weight_grad_batched`): measured with `examples/conv_probe.rs`, it is 1.4–5.7× faster than
/// the per-image kernels at 8² and 4², and 2.6× slower at 16².
const SMALL_IMAGE: usize = 64;

/// Images per parallel task: fixed by the batch alone, so sums never depend on the machine.
pub(super) const CHUNK: usize = 2;

/// A strided read-only matrix view: element (i, j) at `data[i·rs + j·cs]`.
#[derive(Clone, Copy)]
pub(super) struct View<'a> {
    pub(super) data: &'a [f32],
    pub(super) rs: usize,
    pub(super) cs: usize,
}

impl View<'_> {
    fn fits(&self, rows: usize, cols: usize) -> bool {
        rows == 0 || cols == 0 || (rows - 1) * self.rs + (cols - 1) * self.cs < self.data.len()
    }
}

/// Row-major `c[m×n] = (accumulate ? c : 0) + a[m×k] · b[k×n]`, on one thread.
pub(super) fn matmul(
    c: &mut [f32],
    accumulate: bool,
    a: View,
    b: View,
    m: usize,
    n: usize,
    k: usize,
) {
    assert!(
        c.len() >= m * n && a.fits(m, k) && b.fits(k, n),
        "matmul: views out of bounds"
    );
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            c[..m * n].fill(0.0);
        }
        return;
    }
    // SAFETY: every index the GEMM touches is inside the slices: checked by `fits` above for
    // `a` and `b`, and `c` is a dense m×n row-major block of a slice at least m·n long.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            a.data.as_ptr(),
            a.cs as isize,
            a.rs as isize,
            b.data.as_ptr(),
            b.cs as isize,
            b.rs as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// The output columns `lo..hi` of a row of `w` that read inside the row for a horizontal
/// shift `dx` (empty when |dx| ≥ w).
pub(super) fn span(w: usize, dx: isize) -> (usize, usize) {
    let lo = (-dx).max(0) as usize;
    let hi = (w as isize - dx).clamp(0, w as isize) as usize;
    (lo.min(hi), hi)
}

/// `col[(c·9 + tap), p]` = the input at pixel p shifted by the tap, zero outside the image.
fn im2col(x: &[f32], d: &Dims, col: &mut [f32]) {
    im2col_strided(x, d, col, d.hw());
}

/// `im2col` with row r at `col[r·row_stride..]` (several images side by side).
fn im2col_strided(x: &[f32], d: &Dims, col: &mut [f32], row_stride: usize) {
    let (h, w, hw) = (d.h, d.w, d.hw());
    for c in 0..d.c_in {
        let plane = &x[c * hw..(c + 1) * hw];
        for tap in 0..9 {
            let (dy, dx) = (tap as isize / 3 - 1, tap as isize % 3 - 1);
            let at = (c * 9 + tap) * row_stride;
            let row = &mut col[at..at + hw];
            let (lo, hi) = span(w, dx);
            for oy in 0..h {
                let out = &mut row[oy * w..(oy + 1) * w];
                let iy = oy as isize + dy;
                if iy < 0 || iy >= h as isize || lo >= hi {
                    out.fill(0.0);
                    continue;
                }
                let src = &plane[iy as usize * w..(iy as usize + 1) * w];
                out[..lo].fill(0.0);
                out[hi..].fill(0.0);
                let s = (lo as isize + dx) as usize;
                out[lo..hi].copy_from_slice(&src[s..s + (hi - lo)]);
            }
        }
    }
}

/// The adjoint of `im2col`: `dx += ` every tap's row shifted back.
fn col2im(col: &[f32], d: &Dims, dx_img: &mut [f32]) {
    let (h, w, hw) = (d.h, d.w, d.hw());
    dx_img.fill(0.0);
    for c in 0..d.c_in {
        let plane = &mut dx_img[c * hw..(c + 1) * hw];
        for tap in 0..9 {
            let (dy, dxs) = (tap as isize / 3 - 1, tap as isize % 3 - 1);
            let row = &col[(c * 9 + tap) * hw..(c * 9 + tap + 1) * hw];
            let (lo, hi) = span(w, dxs);
            if lo >= hi {
                continue;
            }
            for oy in 0..h {
                let iy = oy as isize + dy;
                if iy < 0 || iy >= h as isize {
                    continue;
                }
                let s = (lo as isize + dxs) as usize;
                let dst = &mut plane[iy as usize * w + s..iy as usize * w + s + (hi - lo)];
                for (o, v) in dst.iter_mut().zip(&row[oy * w + lo..oy * w + hi]) {
                    *o += v;
                }
            }
        }
    }
}

/// The weight gradient as one GEMM over the whole batch, `dW[co, k] = dY[co, b·hw] ·
/// colᵀ[b·hw, k]`, split over blocks of output channels: for small images, where a GEMM per
/// image has too short an inner dimension.
pub fn weight_grad_batched(d: &Dims, x: &[f32], dy: &[f32]) -> Vec<f32> {
    let (hw, k, co) = (d.hw(), d.k(), d.c_out);
    let n = d.batch * hw;
    let mut dw = vec![0.0f32; co * k];
    if n == 0 || co == 0 || k == 0 {
        return dw;
    }
    let mut col = vec![0.0f32; k * n];
    let mut dyt = vec![0.0f32; co * n];
    for (b, (xb, dyb)) in x.chunks(d.c_in * hw).zip(dy.chunks(co * hw)).enumerate() {
        im2col_strided(xb, d, &mut col[b * hw..], n);
        for (o, plane) in dyb.chunks(hw).enumerate() {
            dyt[o * n + b * hw..o * n + (b + 1) * hw].copy_from_slice(plane);
        }
    }
    let rows = co.div_ceil(8).max(1);
    let colt = View {
        data: &col,
        rs: 1,
        cs: n,
    };
    dw.par_chunks_mut(rows * k)
        .zip(dyt.par_chunks(rows * n))
        .for_each(|(dwb, dyb)| {
            let m = dyb.len() / n;
            let a = View {
                data: dyb,
                rs: n,
                cs: 1,
            };
            matmul(dwb, false, a, colt, m, k, n);
        });
    dw
}

fn check(d: &Dims, x: &[f32], weight: &[f32]) {
    assert_eq!(x.len(), d.x_len(), "conv3x3: input length");
    assert_eq!(weight.len(), d.w_len(), "conv3x3: weight length");
}

/// The kernels a convolution runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Path {
    /// Direct AVX-512 or AVX2 + FMA kernels (`direct`).
    Direct,
    /// im2col + GEMM, on any CPU.
    Gemm,
}

impl Path {
    /// The fastest path this CPU runs.
    pub fn best() -> Path {
        #[cfg(target_arch = "x86_64")]
        if super::direct::available() {
            return Path::Direct;
        }
        Path::Gemm
    }
}

/// Add one image's output gradient (`c_out` planes of `hw`) to the bias gradient: each plane's
/// sum.
pub(super) fn add_bias_grad(db: &mut [f32], image_dy: &[f32], hw: usize) {
    for (acc, plane) in db.iter_mut().zip(image_dy.chunks(hw)) {
        *acc += plane.iter().sum::<f32>();
    }
}

/// `y = conv(x, weight) + bias`, `[batch, c_out, h, w]`.
pub fn forward(d: &Dims, x: &[f32], weight: &[f32], bias: Option<&[f32]>) -> Vec<f32> {
    forward_on(Path::best(), d, x, weight, bias)
}

/// The gradients of `sum(dy · conv(x, weight))` to the weight and the bias, and to `x` when
/// `input_grad` (else empty).
pub fn backward(
    d: &Dims,
    x: &[f32],
    weight: &[f32],
    dy: &[f32],
    input_grad: bool,
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    backward_on(Path::best(), d, x, weight, dy, input_grad)
}

/// `forward` on a chosen path (`Path::Direct` only where `Path::best()` is).
pub fn forward_on(
    path: Path,
    d: &Dims,
    x: &[f32],
    weight: &[f32],
    bias: Option<&[f32]>,
) -> Vec<f32> {
    check(d, x, weight);
    #[cfg(target_arch = "x86_64")]
    if path == Path::Direct && d.x_len() > 0 && d.c_out > 0 {
        assert!(
            super::direct::available(),
            "conv3x3: this CPU has neither AVX-512F nor AVX2 + FMA"
        );
        return super::direct::forward(d, x, weight, bias);
    }
    let _ = path;
    forward_gemm(d, x, weight, bias)
}

/// `backward` on a chosen path.
pub fn backward_on(
    path: Path,
    d: &Dims,
    x: &[f32],
    weight: &[f32],
    dy: &[f32],
    input_grad: bool,
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    check(d, x, weight);
    assert_eq!(dy.len(), d.y_len(), "conv3x3: output gradient length");
    #[cfg(target_arch = "x86_64")]
    if path == Path::Direct && d.y_len() > 0 && d.c_in > 0 {
        assert!(
            super::direct::available(),
            "conv3x3: this CPU has neither AVX-512F nor AVX2 + FMA"
        );
        let hw = d.h * d.w;
        let dx = if input_grad {
            super::direct::input_grad(d, weight, dy)
        } else {
            Vec::new()
        };
        let dw = if hw > SMALL_IMAGE {
            super::direct::weight_grad(d, x, dy, CHUNK)
        } else {
            weight_grad_batched(d, x, dy)
        };
        let mut db = vec![0.0f32; d.c_out];
        for image in dy.chunks(d.c_out * hw) {
            add_bias_grad(&mut db, image, hw);
        }
        return (dx, dw, db);
    }
    let _ = path;
    let (dx, dw, db) = backward_gemm(d, x, weight, dy);
    let dw = if d.hw() > SMALL_IMAGE {
        dw
    } else {
        weight_grad_batched(d, x, dy)
    };
    (if input_grad { dx } else { Vec::new() }, dw, db)
}

fn forward_gemm(d: &Dims, x: &[f32], weight: &[f32], bias: Option<&[f32]>) -> Vec<f32> {
    let (hw, k) = (d.hw(), d.k());
    let mut y = vec![0.0f32; d.y_len()];
    if hw == 0 || d.c_out == 0 {
        return y;
    }
    let wv = View {
        data: weight,
        rs: k,
        cs: 1,
    };
    y.par_chunks_mut(CHUNK * d.c_out * hw)
        .zip(x.par_chunks(CHUNK * d.c_in * hw))
        .for_each(|(ys, xs)| {
            let mut col = vec![0.0f32; k * hw];
            for (yb, xb) in ys.chunks_mut(d.c_out * hw).zip(xs.chunks(d.c_in * hw)) {
                im2col(xb, d, &mut col);
                if let Some(bias) = bias {
                    for (plane, b) in yb.chunks_mut(hw).zip(bias) {
                        plane.fill(*b);
                    }
                }
                let cv = View {
                    data: &col,
                    rs: hw,
                    cs: 1,
                };
                matmul(yb, bias.is_some(), wv, cv, d.c_out, hw, k);
            }
        });
    y
}

fn backward_gemm(
    d: &Dims,
    x: &[f32],
    weight: &[f32],
    dy: &[f32],
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let (hw, k, co) = (d.hw(), d.k(), d.c_out);
    let mut dx = vec![0.0f32; d.x_len()];
    if hw == 0 || co == 0 || d.batch == 0 {
        return (dx, vec![0.0; d.w_len()], vec![0.0; co]);
    }
    // Wᵀ: element (i, j) = W[j, i].
    let wt = View {
        data: weight,
        rs: 1,
        cs: k,
    };
    let partials: Vec<(Vec<f32>, Vec<f32>)> = dx
        .par_chunks_mut(CHUNK * d.c_in * hw)
        .zip(x.par_chunks(CHUNK * d.c_in * hw))
        .zip(dy.par_chunks(CHUNK * co * hw))
        .map(|((dxs, xs), dys)| {
            let mut col = vec![0.0f32; k * hw];
            let mut dw = vec![0.0f32; co * k];
            let mut db = vec![0.0f32; co];
            let images = dxs.chunks_mut(d.c_in * hw).zip(xs.chunks(d.c_in * hw));
            for (i, ((dxb, xb), dyb)) in images.zip(dys.chunks(co * hw)).enumerate() {
                add_bias_grad(&mut db, dyb, hw);
                let dyv = View {
                    data: dyb,
                    rs: hw,
                    cs: 1,
                };
                im2col(xb, d, &mut col);
                // dW[co, k] += dY[co, hw] · colᵀ[hw, k]
                let colt = View {
                    data: &col,
                    rs: 1,
                    cs: hw,
                };
                matmul(&mut dw, i > 0, dyv, colt, co, k, hw);
                // dcol[k, hw] = Wᵀ[k, co] · dY[co, hw], then scattered back.
                matmul(&mut col, false, wt, dyv, k, hw, co);
                col2im(&col, d, dxb);
            }
            (dw, db)
        })
        .collect();
    let mut parts = partials.into_iter();
    let (mut dw, mut db) = parts.next().expect("at least one image");
    for (pw, pb) in parts {
        dw.iter_mut().zip(&pw).for_each(|(a, b)| *a += b);
        db.iter_mut().zip(&pb).for_each(|(a, b)| *a += b);
    }
    (dx, dw, db)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The definition, one output at a time.
    fn naive(d: &Dims, x: &[f32], wt: &[f32], bias: &[f32]) -> Vec<f32> {
        let (h, w) = (d.h as isize, d.w as isize);
        let mut y = vec![0.0f32; d.y_len()];
        for b in 0..d.batch {
            for o in 0..d.c_out {
                for oy in 0..h {
                    for ox in 0..w {
                        let mut s = bias[o] as f64;
                        for c in 0..d.c_in {
                            for tap in 0..9 {
                                let (iy, ix) = (oy + tap / 3 - 1, ox + tap % 3 - 1);
                                if iy < 0 || ix < 0 || iy >= h || ix >= w {
                                    continue;
                                }
                                let xi = ((b * d.c_in + c) as isize * h + iy) * w + ix;
                                let wi = (o * d.c_in + c) * 9 + tap as usize;
                                s += x[xi as usize] as f64 * wt[wi] as f64;
                            }
                        }
                        y[((b * d.c_out + o) as isize * h * w + oy * w + ox) as usize] = s as f32;
                    }
                }
            }
        }
        y
    }

    use crate::learn::kernels::test_values::{dot, values};

    #[test]
    fn forward_matches_the_definition_and_backward_is_its_adjoint() {
        for d in [
            Dims {
                batch: 3,
                c_in: 2,
                c_out: 3,
                h: 5,
                w: 4,
            },
            Dims {
                batch: 1,
                c_in: 1,
                c_out: 1,
                h: 1,
                w: 1,
            },
            Dims {
                batch: 5,
                c_in: 4,
                c_out: 2,
                h: 2,
                w: 7,
            },
            Dims {
                batch: 3,
                c_in: 9,
                c_out: 17,
                h: 11,
                w: 13,
            },
        ] {
            let (x, wt, bias) = (
                values(d.x_len(), 1),
                values(d.w_len(), 2),
                values(d.c_out, 3),
            );
            for path in [Path::Gemm, Path::best()] {
                let y = forward_on(path, &d, &x, &wt, Some(&bias));
                let want = naive(&d, &x, &wt, &bias);
                let err = y
                    .iter()
                    .zip(&want)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f32::max);
                assert!(err < 1e-5, "{d:?}: forward off by {err}");
                // ⟨dy, J·v⟩ = ⟨Jᵀ·dy, v⟩ for each argument, J the (linear) map of that argument.
                let dy = values(d.y_len(), 4);
                let (gx, gw, gb) = backward_on(path, &d, &x, &wt, &dy, true);
                let zeros = vec![0.0; d.c_out];
                let vx = values(d.x_len(), 5);
                let lhs = dot(&dy, &forward_on(path, &d, &vx, &wt, None));
                assert!(
                    (lhs - dot(&gx, &vx)).abs() < 1e-4 * (1.0 + lhs.abs()),
                    "{d:?}: dx"
                );
                let vw = values(d.w_len(), 6);
                let lhs = dot(&dy, &naive(&d, &x, &vw, &zeros));
                assert!(
                    (lhs - dot(&gw, &vw)).abs() < 1e-4 * (1.0 + lhs.abs()),
                    "{d:?}: dw"
                );
                let ones = vec![1.0f32; d.c_out];
                let lhs = dot(
                    &dy,
                    &naive(&d, &vec![0.0; d.x_len()], &vec![0.0; d.w_len()], &ones),
                );
                assert!(
                    (lhs - gb.iter().map(|v| *v as f64).sum::<f64>()).abs() < 1e-4,
                    "{d:?}: db"
                );
            }
        }
    }
}
